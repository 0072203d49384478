//! The analysis's figures: within-subject intervals against R, the
//! search-time distribution with an absurd value, and the scan paths and
//! dwell heat maps drawn from pilot sessions' cursor files (a known
//! synthetic path, corrupt, missing and torn cursor files).

#[path = "experiment_support/mod.rs"]
mod support;

use std::collections::HashMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use support::{read_csv, Lab, HEIGHT_PX, WIDTH_PX};
use texsearch::analysis::figures::{condition_colour, distribution_png, CiKind};
use texsearch::analysis::{analyze, data::Trials, run, Options};
use texsearch::condition::Condition;
use texsearch::sim::observer::{ObserverKind, ObserverParams};
use texsearch::sim::pilot::{run_pilot, Pilot, PilotOptions};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/figures")
        .join(name)
}

fn colour_of(c: Condition) -> [u8; 3] {
    let plotters::style::RGBColor(r, g, b) = condition_colour(c);
    [r, g, b]
}

fn within() -> Options {
    Options {
        ci: CiKind::Within,
        ..Options::default()
    }
}

#[test]
fn within_subject_intervals_agree_with_r() {
    let (header, rows) = read_csv(&fixture("expected_within_ci.csv"));
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let trials = Trials::read(&[fixture("within.csv")]).unwrap();
    // --log-rt changes the model, not the figure: the plot is in seconds.
    for log_rt in [false, true] {
        let a = analyze(&trials, &Options { log_rt, ..within() }).unwrap();
        assert_eq!(a.figures.within_ci_subjects, 7);
        assert_eq!(a.figures.within_ci.len(), 5);
        for row in &rows {
            let w = a
                .figures
                .within_ci
                .iter()
                .find(|w| w.condition.name() == row[col("condition")])
                .unwrap();
            assert_eq!(row[col("n_subjects")], "7");
            let ci = w.ci95_s.unwrap();
            for (ours, name) in [(w.mean_s, "mean_s"), (ci[0], "lower_s"), (ci[1], "upper_s")] {
                let r: f64 = row[col(name)].parse().unwrap();
                assert!(
                    (ours - r).abs() <= 1e-12 * r.abs(),
                    "{} {name}: {ours} vs R {r}",
                    w.condition
                );
            }
        }
    }
    // The default draws the table's interval and computes none.
    let a = analyze(&trials, &Options::default()).unwrap();
    assert!(a.figures.within_ci.is_empty());
}

#[test]
fn the_report_and_the_plot_name_the_interval_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let data = [fixture("within.csv")];
    let (b, w) = (dir.path().join("b"), dir.path().join("w"));
    run(&data, &Options::default(), &b).unwrap();
    run(&data, &within(), &w).unwrap();
    let md_b = std::fs::read_to_string(b.join("report.md")).unwrap();
    let md_w = std::fs::read_to_string(w.join("report.md")).unwrap();
    assert!(
        md_b.contains("pooled trials (between-subject; `--ci between`)"),
        "{md_b}"
    );
    assert!(!md_b.contains("Cousineau"));
    assert!(
        md_w.contains("95% within-subject confidence intervals (Cousineau–Morey, `--ci within`; 7 subjects with every condition)"),
        "{md_w}"
    );
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(w.join("report.json")).unwrap()).unwrap();
    assert_eq!(json["options"]["ci"], "within");
    assert_eq!(json["figures"]["within_ci"].as_array().unwrap().len(), 5);
    let svg_w = std::fs::read_to_string(w.join("conditions.svg")).unwrap();
    assert!(svg_w.contains("within-subject CI (Cousineau–Morey)"));
    let svg_b = std::fs::read_to_string(b.join("conditions.svg")).unwrap();
    assert!(svg_b.contains("95% CI (pooled trials)"));
    // Other tools' data: no cursor figures, and one line saying why.
    assert!(md_b.contains(
        "No scan paths or dwell heat maps: the data files have no texsearch cursor files"
    ));
    assert!(!std::fs::read_dir(&b).unwrap().any(|e| e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .starts_with("scanpath")));
    for name in ["distribution.png", "distribution.svg"] {
        assert!(b.join(name).is_file(), "{name}");
    }
}

#[test]
fn an_absurd_search_time_does_not_break_the_distribution_axis() {
    let mut v: Vec<f64> = (1..=60).map(|k| 1.0 + f64::from(k) * 0.05).collect();
    v.push(1e200);
    let rt = vec![(Condition::Original, v.clone()), (Condition::Sharp, v)];
    let png = distribution_png(&rt).unwrap();
    let img = image::load_from_memory(&png).unwrap().to_rgb8();
    // The Original line rises across the plot, not in one column
    // at its left edge: its pixels span most of the width.
    let xs: Vec<u32> = img
        .enumerate_pixels()
        .filter(|(_, _, p)| p.0 == colour_of(Condition::Original))
        .map(|(x, _, _)| x)
        .collect();
    let span = xs.iter().max().unwrap() - xs.iter().min().unwrap();
    assert!(span > img.width() / 2, "{span}");

    // Through the report: a 3000 s trial is kept but left off the axis,
    // and the report says so.
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("t.csv");
    let mut text = String::from("subject,layout,condition,rt_s,hit\n");
    for s in 1..=4 {
        for l in 0..5 {
            let c = Condition::ALL[(l + s) % 5];
            let rt = if s == 1 && l == 0 {
                3000.0
            } else {
                2.0 + 0.1 * (s + l) as f64
            };
            text += &format!("S{s},L{l},{c},{rt},1\n");
        }
    }
    std::fs::write(&csv, text).unwrap();
    run(&[csv], &Options::default(), &dir.path().join("out")).unwrap();
    let md = std::fs::read_to_string(dir.path().join("out/report.md")).unwrap();
    assert!(md.contains("1 trial beyond 2.800 s"), "{md}");
}

fn pilot(lab: &Lab, subjects: usize) -> Pilot {
    let options = PilotOptions {
        subjects,
        seed: Some(3),
        report_dir: Some(lab.dir.path().join("report")),
        ..PilotOptions::new(ObserverParams::new(ObserverKind::Thesis))
    };
    run_pilot(&lab.experiment(), &lab.stimuli(), &options).unwrap()
}

fn rgb(path: &Path) -> image::RgbImage {
    image::open(path).unwrap().to_rgb8()
}

fn is_grey(p: &image::Rgb<u8>) -> bool {
    p.0[0] == p.0[1] && p.0[1] == p.0[2]
}

#[test]
fn pilot_sessions_get_scan_paths_and_heat_maps() {
    let lab = Lab::new(10, "");
    let p = pilot(&lab, 10);
    let md = std::fs::read_to_string(p.analysis_dir.join("report.md")).unwrap();
    assert!(md.contains("`scanpath-<layout>.png` (10 figures)"), "{md}");
    assert!(
        md.contains("Cursor paths: 100 of the 100 analysed trials have one, from 10 sessions."),
        "{md}"
    );
    for i in 1..=10 {
        let img = rgb(&p.analysis_dir.join(format!("scanpath-L{i:02}.png")));
        assert_eq!((img.width(), img.height() > HEIGHT_PX), (WIDTH_PX, true));
        let coloured = (0..WIDTH_PX)
            .flat_map(|x| (0..HEIGHT_PX).map(move |y| (x, y)))
            .filter(|&(x, y)| !is_grey(img.get_pixel(x, y)))
            .count();
        assert!(coloured > 50, "layout {i}: {coloured} coloured pixels");
    }
    for c in Condition::ALL {
        let img = rgb(&p.analysis_dir.join(format!("heatmap-{c}.png")));
        let first = *img.get_pixel(0, 0);
        assert!(
            (0..WIDTH_PX).any(|x| *img.get_pixel(x, HEIGHT_PX / 2) != first),
            "{c}: a flat heat map"
        );
    }
}

/// Rewrites every cursor file of the pilot with `path(subject, layout,
/// condition, rt_s)` for each of its trials (no member where `None`).
fn rewrite_cursor_files(
    data_dir: &Path,
    path: impl Fn(&str, &str, Condition, f64) -> Option<Vec<(f64, f64, f64)>>,
) {
    for entry in std::fs::read_dir(data_dir).unwrap() {
        let csv = entry.unwrap().path();
        if csv.extension().is_none_or(|e| e != "csv") {
            continue;
        }
        let (header, rows) = read_csv(&csv);
        let col = |name: &str| header.iter().position(|h| h == name).unwrap();
        let mut bytes = gz("trial\tscreen\tt_s\tx_px\ty_px\n");
        for row in &rows {
            let condition = Condition::ALL
                .into_iter()
                .find(|c| c.name() == row[col("condition")])
                .unwrap();
            let rt: f64 = row[col("rt_s")].parse().unwrap();
            if let Some(samples) = path(&row[col("subject")], &row[col("layout")], condition, rt) {
                let mut text = String::new();
                for (t, x, y) in samples {
                    text += &format!("{}\tstimulus\t{t:.6}\t{x:.2}\t{y:.2}\n", row[col("trial")]);
                }
                bytes.extend(gz(&text));
            }
        }
        let stem = csv.file_stem().unwrap().to_string_lossy().into_owned();
        std::fs::write(csv.with_file_name(format!("{stem}_cursor.tsv.gz")), bytes).unwrap();
    }
}

fn gz(text: &str) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(text.as_bytes()).unwrap();
    e.finish().unwrap()
}

#[test]
fn a_known_cursor_path_is_drawn_where_it_went_and_dwell_peaks_where_it_stayed() {
    let lab = Lab::new(10, "");
    let p = pilot(&lab, 4);
    let l01_condition: HashMap<String, Condition> = p
        .analysis
        .figures
        .cursor_trials
        .iter()
        .filter(|t| t.layout == "L01")
        .map(|t| (t.subject.clone(), t.condition))
        .collect();
    // Subject 01 on L01: a horizontal segment from (8, 24) to (56, 24).
    // Subject 02 elsewhere: 0.05 s at (10, 10), then at (50, 30) until the
    // click. Nobody else has a path.
    rewrite_cursor_files(&p.data_dir, |subject, layout, _, rt| {
        match (subject, layout) {
            ("01", "L01") => Some(
                (0..=48)
                    .map(|k| (f64::from(k) * 0.01, 8.0 + f64::from(k), 24.0))
                    .collect(),
            ),
            ("02", l) if l != "L01" => Some(vec![
                (0.0, 10.0, 10.0),
                (0.05, 50.0, 30.0),
                (rt - 0.01, 50.0, 30.0),
            ]),
            _ => None,
        }
    });
    let out = lab.dir.path().join("again");
    run(std::slice::from_ref(&p.data_dir), &Options::default(), &out).unwrap();

    let img = rgb(&out.join("scanpath-L01.png"));
    let colour = colour_of(l01_condition["01"]);
    for x in 12..=52 {
        assert!(
            (23..=25).any(|y| img.get_pixel(x, y).0 == colour),
            "no path colour at x = {x}"
        );
    }
    for y in 0..HEIGHT_PX {
        for x in 0..WIDTH_PX {
            let dx = f64::from(x).clamp(8.0, 56.0) - f64::from(x);
            let far = dx.hypot(f64::from(y) - 24.0) > 9.0;
            if far {
                assert!(is_grey(img.get_pixel(x, y)), "colour at ({x}, {y})");
            }
        }
    }

    let other = Condition::ALL
        .into_iter()
        .find(|c| *c != l01_condition["01"] && *c != l01_condition["02"])
        .unwrap();
    let map = rgb(&out.join(format!("heatmap-{other}.png")));
    // Viridis' green channel rises with the value: the brightest cell.
    let (bx, by) = (0..WIDTH_PX)
        .flat_map(|x| (0..HEIGHT_PX).map(move |y| (x, y)))
        .max_by_key(|&(x, y)| map.get_pixel(x, y).0[1])
        .unwrap();
    assert_eq!((bx / 4, by / 4), (50 / 4, 30 / 4), "peak at ({bx}, {by})");
}

#[test]
fn corrupt_missing_and_torn_cursor_files() {
    let lab = Lab::new(10, "");
    let p = pilot(&lab, 3);
    let cursor = |s: &str| p.data_dir.join(format!("sub-{s}_ses-1_cursor.tsv.gz"));
    let good = std::fs::read(cursor("01")).unwrap();
    let out = lab.dir.path().join("out");
    let data = std::slice::from_ref(&p.data_dir);

    std::fs::write(cursor("01"), b"this is not gzip").unwrap();
    let e = run(data, &Options::default(), &out)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(&format!("{}: not a cursor file", cursor("01").display())),
        "{e}"
    );
    assert!(!out.exists(), "nothing is written on an error");

    std::fs::write(cursor("01"), &good).unwrap();
    let moved = lab.dir.path().join("moved.tsv.gz");
    std::fs::rename(cursor("02"), &moved).unwrap();
    let e = run(data, &Options::default(), &out)
        .unwrap_err()
        .to_string();
    assert!(e.starts_with(&cursor("02").display().to_string()), "{e}");
    std::fs::rename(&moved, cursor("02")).unwrap();

    // A torn last member (a crash mid-write) is left out, as resume does.
    let mut torn = good.clone();
    let member = gz("99\tstimulus\t0.1\t1\t1\n");
    torn.extend(&member[..member.len() - 5]);
    std::fs::write(cursor("01"), &torn).unwrap();
    run(data, &Options::default(), &out).unwrap();
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains(&format!(
            "A torn last gzip member (a crash while writing) was left out, as `run --resume` would cut it: {} ({} bytes)",
            cursor("01").display(),
            member.len() - 5
        )),
        "{md}"
    );
}
