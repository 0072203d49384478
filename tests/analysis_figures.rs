//! The analysis's figures: within-subject intervals against R, the
//! search-time distribution with an absurd value, the scan paths and
//! dwell heat maps drawn from pilot sessions' cursor files (a known
//! synthetic path, corrupt, missing and torn cursor files), and the
//! per-layout figures over the stimulus images: the set found after the
//! data were moved (`--stimuli`, matched by its manifest's hash), the
//! panels' pixels against the stimulus images, a pause's dwell and circle.

#[path = "experiment_support/mod.rs"]
mod support;

use std::collections::HashMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use support::{read_csv, sha256, Lab, HEIGHT_PX, WIDTH_PX};
use texsearch::analysis::figures::{distribution_png, CiKind};
use texsearch::analysis::layout_figures::{
    pause_circle_radius_px, LayoutFigureOptions, PanelGrid, PAUSE_CIRCLE_PX_PER_SQRT_S,
};
use texsearch::analysis::order::{thesis_colour, ConditionOrder};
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
    let plotters::style::RGBColor(r, g, b) = thesis_colour(c).unwrap();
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
    let rt = vec![(Condition::ORIGINAL, v.clone()), (Condition::SHARP, v)];
    let order = ConditionOrder::without_set(&[Condition::ORIGINAL, Condition::SHARP]);
    let png = distribution_png(&rt, &order).unwrap();
    let img = image::load_from_memory(&png).unwrap().to_rgb8();
    // The Original line rises across the plot, not in one column
    // at its left edge: its pixels span most of the width.
    let xs: Vec<u32> = img
        .enumerate_pixels()
        .filter(|(_, _, p)| p.0 == colour_of(Condition::ORIGINAL))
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
            let c = Condition::THESIS[(l + s) % 5];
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
    // The set is where the sidecars say: the per-layout figures too.
    assert!(
        md.contains("`layout-<id>_dwell.png` and `layout-<id>_scanpaths.png` (10 layouts, from the stimulus set in"),
        "{md}"
    );
    for i in 1..=10 {
        for kind in ["dwell", "scanpaths"] {
            assert!(p
                .analysis_dir
                .join(format!("layout-L{i:02}_{kind}.png"))
                .is_file());
        }
    }
    for c in Condition::THESIS {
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
            let condition = Condition::THESIS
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

    let other = Condition::THESIS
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

/// The panels' order: Sharper to Blurrier, as every figure of the report.
const PANEL_ORDER: [Condition; 5] = [
    Condition::SHARPER,
    Condition::SHARP,
    Condition::ORIGINAL,
    Condition::BLURRY,
    Condition::BLURRIER,
];

/// A grey pattern of its own per condition: a sinusoid of another
/// frequency (orthogonal over the image), shifted per layout; 38 to 218.
fn pattern(layout: usize, condition: usize, x: u32, y: u32) -> u8 {
    let (fx, fy) = [(1.0, 0.0), (0.0, 1.0), (2.0, 0.0), (0.0, 2.0), (1.0, 1.0)][condition];
    let phase = 0.7 * layout as f64
        + std::f64::consts::TAU
            * (fx * f64::from(x) / f64::from(WIDTH_PX) + fy * f64::from(y) / f64::from(HEIGHT_PX));
    (128.0 + 90.0 * phase.sin()).round() as u8
}

fn patterned_set(dir: &Path, layouts: usize, grey: fn(usize, usize, u32, u32) -> u8) {
    support::FakeSet {
        width_px: WIDTH_PX,
        height_px: HEIGHT_PX,
        generator: "texsearch tests",
        target: support::target,
        grey,
        preview_margin_px: None,
    }
    .write(dir, layouts);
}

/// A pilot of 5 subjects on a patterned set of 5 layouts whose set was then
/// moved (the sidecars' path no longer exists), and a second set of the
/// same folder name with other images: shared by the tests below.
struct MovedPilot {
    lab: Lab,
    pilot: Pilot,
    moved_set: PathBuf,
    other_set: PathBuf,
}

fn moved_pilot() -> &'static MovedPilot {
    static PILOT: OnceLock<MovedPilot> = OnceLock::new();
    PILOT.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        patterned_set(&dir.path().join("set"), 5, pattern);
        let experiment_path = dir.path().join("exp.toml");
        std::fs::write(
            &experiment_path,
            "name = \"texture-search\"\nstimulus_set = \"set\"\nseed = 99\n",
        )
        .unwrap();
        let lab = Lab {
            dir,
            experiment_path,
        };
        let pilot = pilot(&lab, 5);
        let moved_set = lab.dir.path().join("downloaded/set");
        std::fs::create_dir_all(moved_set.parent().unwrap()).unwrap();
        std::fs::rename(lab.dir.path().join("set"), &moved_set).unwrap();
        let other_set = lab.dir.path().join("other/set");
        patterned_set(&other_set, 5, |i, k, x, y| pattern(i + 1, k, x, y));
        MovedPilot {
            lab,
            pilot,
            moved_set,
            other_set,
        }
    })
}

fn texsearch(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn a_moved_set_is_found_with_stimuli_by_its_manifest_hash_and_another_is_refused() {
    let m = moved_pilot();
    let data = m.pilot.data_dir.as_os_str();
    let out = m.lab.dir.path().join("cli");
    let (out_a, out_b, out_c) = (out.join("a"), out.join("b"), out.join("c"));

    // Without --stimuli: no per-layout figures and a note; the rest stays.
    let o = texsearch(&[
        "analyze".as_ref(),
        data,
        "--out".as_ref(),
        out_a.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out_a.join("report.md")).unwrap();
    assert!(
        md.contains("- No per-layout figures (`layout-<id>_dwell.png`, `layout-<id>_scanpaths.png`): the stimulus set the sessions used is not where their sidecars say ("),
        "{md}"
    );
    assert!(
        md.contains("name the set's folder with `--stimuli DIR`"),
        "{md}"
    );
    let names: Vec<String> = std::fs::read_dir(&out_a)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!names.iter().any(|n| n.starts_with("layout-")), "{names:?}");
    assert!(names.contains(&"heatmap-Original.png".to_string()));

    // With --stimuli: every layout's two figures.
    let o = texsearch(&[
        "analyze".as_ref(),
        data,
        "--out".as_ref(),
        out_b.as_os_str(),
        "--stimuli".as_ref(),
        m.moved_set.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out_b.join("report.md")).unwrap();
    assert!(md.contains("(5 layouts, from the stimulus set in"), "{md}");
    for i in 1..=5 {
        for kind in ["dwell", "scanpaths"] {
            let img = rgb(&out_b.join(format!("layout-L{i:02}_{kind}.png")));
            let grid = PanelGrid::new(WIDTH_PX, HEIGHT_PX, 5);
            assert_eq!((img.width(), img.height()), grid.figure_size());
        }
    }
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out_b.join("report.json")).unwrap()).unwrap();
    assert_eq!(
        json["options"]["layout_figures"]["stimuli_dir"],
        m.moved_set.to_str().unwrap()
    );

    // A set of the same name with another manifest: refused, both hashes named.
    let o = texsearch(&[
        "analyze".as_ref(),
        data,
        "--out".as_ref(),
        out_c.as_os_str(),
        "--stimuli".as_ref(),
        m.other_set.as_os_str(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    let recorded = sha256(&std::fs::read(m.moved_set.join("manifest.json")).unwrap());
    let found = sha256(&std::fs::read(m.other_set.join("manifest.json")).unwrap());
    assert_ne!(recorded, found);
    assert!(
        err.contains(&format!(
            "{}: this stimulus set is not the one the sessions used: its manifest.json has SHA-256 {found}, the sessions' sidecars record {recorded}",
            m.other_set.display()
        )),
        "{err}"
    );
    assert!(!out_c.exists(), "nothing is written on an error");

    // --layout-figures bounds the output.
    let o = texsearch(&[
        "analyze".as_ref(),
        data,
        "--out".as_ref(),
        out_c.as_os_str(),
        "--stimuli".as_ref(),
        m.moved_set.as_os_str(),
        "--layout-figures".as_ref(),
        "2".as_ref(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out_c.join("report.md")).unwrap();
    assert!(
        md.contains("only the first 2 of 5 layouts (by id) are drawn"),
        "{md}"
    );
    assert!(out_c.join("layout-L02_dwell.png").is_file());
    assert!(!out_c.join("layout-L03_dwell.png").exists());
}

fn options_with(set: &Path) -> Options {
    Options {
        layout_figures: LayoutFigureOptions {
            stimuli_dir: Some(set.to_path_buf()),
            ..LayoutFigureOptions::default()
        },
        ..Options::default()
    }
}

/// Pearson's correlation of two equally long series.
fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma).powi(2);
        sbb += (y - mb).powi(2);
    }
    sab / (saa * sbb).sqrt()
}

/// The correlation of the grey pixels of panel `k` of `img` with each
/// condition's image of `layout` (0-based) at the same stimulus place.
fn panel_correlation(img: &image::RgbImage, layout: usize, k: u32) -> [f64; 5] {
    let grid = PanelGrid::new(WIDTH_PX, HEIGHT_PX, 5);
    std::iter::once(k)
        .map(|k| {
            let (ox, oy) = grid.panel_origin(k);
            let mut ours = Vec::new();
            let mut theirs: [Vec<f64>; 5] = Default::default();
            for y in 0..grid.panel_height_px {
                for x in 0..grid.panel_width_px {
                    let p = img.get_pixel(ox + x, oy + y);
                    if !is_grey(p) {
                        continue;
                    }
                    ours.push(f64::from(p.0[0]));
                    let sx = ((f64::from(x) + 0.5) / grid.scale) as u32;
                    let sy = ((f64::from(y) + 0.5) / grid.scale) as u32;
                    for (c, v) in theirs.iter_mut().enumerate() {
                        v.push(f64::from(pattern(layout, c, sx, sy)));
                    }
                }
            }
            assert!(ours.len() > 10_000, "panel {k}: {} grey pixels", ours.len());
            theirs.map(|v| correlation(&ours, &v))
        })
        .next()
        .unwrap()
}

#[test]
fn each_panel_shows_its_conditions_image_in_condition_order() {
    let m = moved_pilot();
    let out = m.lab.dir.path().join("order");
    run(
        std::slice::from_ref(&m.pilot.data_dir),
        &options_with(&m.moved_set),
        &out,
    )
    .unwrap();
    for layout in [0, 3] {
        let img = rgb(&out.join(format!("layout-L{:02}_scanpaths.png", layout + 1)));
        for (k, condition) in PANEL_ORDER.iter().enumerate() {
            let r = panel_correlation(&img, layout, k as u32);
            let shown = Condition::THESIS
                .iter()
                .position(|c| c == condition)
                .unwrap();
            for (c, &rho) in r.iter().enumerate() {
                if c == shown {
                    assert!(rho > 0.9, "panel {k} vs its image: r = {rho}");
                } else {
                    assert!(rho.abs() < 0.3, "panel {k} vs condition {c}: r = {rho}");
                }
            }
        }
    }
}

/// A copy of the pilot's session files, to rewrite.
fn copy_of_data(m: &MovedPilot, name: &str) -> PathBuf {
    let to = m.lab.dir.path().join(name);
    std::fs::create_dir_all(&to).unwrap();
    for entry in std::fs::read_dir(&m.pilot.data_dir).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
    }
    to
}

#[test]
fn a_pause_is_the_hottest_place_and_a_circle_growing_with_its_duration() {
    let m = moved_pilot();
    let data = copy_of_data(m, "pause-data");
    // Two trials of L01 in two conditions: a pause of 1.6 s and one of
    // 0.4 s at (40, 30) (the target is at 5..15 × 5..15) after a quick
    // start from (5, 30), then off the image's right edge (left out of the
    // dwell map, drawn at the edge) until the click. No other trial has a
    // path.
    let mut l01: Vec<(String, Condition)> = m
        .pilot
        .analysis
        .figures
        .cursor_trials
        .iter()
        .filter(|t| t.layout == "L01")
        .map(|t| (t.subject.clone(), t.condition))
        .collect();
    l01.sort_by_key(|(s, _)| s.clone());
    let (long, short) = (l01[0].clone(), l01[1].clone());
    assert_ne!(long.1, short.1, "{l01:?}");
    let pause_s = |subject: &str| {
        if subject == long.0 {
            Some(1.6)
        } else if subject == short.0 {
            Some(0.4)
        } else {
            None
        }
    };
    rewrite_cursor_files(&data, |subject, layout, _, _| {
        let d = pause_s(subject).filter(|_| layout == "L01")?;
        Some(vec![
            (0.0, 5.0, 30.0),
            (0.05, 40.0, 30.0),
            (0.05 + d, 80.0, 45.0),
        ])
    });
    let out = m.lab.dir.path().join("pause");
    run(&[data], &options_with(&m.moved_set), &out).unwrap();
    let grid = PanelGrid::new(WIDTH_PX, HEIGHT_PX, 5);
    let panel_of = |c: Condition| PANEL_ORDER.iter().position(|x| *x == c).unwrap() as u32;

    // The dwell overlay: its colour's saturation (max − min channel, 0 on
    // the grey image) is highest at the pause, in the long pause's panel.
    let dwell = rgb(&out.join("layout-L01_dwell.png"));
    let saturation = |x: u32, y: u32| {
        let p = dwell.get_pixel(x, y).0;
        i32::from(*p.iter().max().unwrap()) - i32::from(*p.iter().min().unwrap())
    };
    let hottest = |k: u32| {
        let (ox, oy) = grid.panel_origin(k);
        (0..grid.panel_width_px)
            .flat_map(|x| (0..grid.panel_height_px).map(move |y| (ox + x, oy + y)))
            .max_by_key(|&(x, y)| saturation(x, y))
            .unwrap()
    };
    let (hx, hy) = hottest(panel_of(long.1));
    let (px, py) = grid.to_figure(panel_of(long.1), (40.0, 30.0));
    assert!(
        (f64::from(hx) - px).abs() <= 4.0 * grid.scale
            && (f64::from(hy) - py).abs() <= 4.0 * grid.scale,
        "hottest at ({hx}, {hy}), the pause at ({px}, {py})"
    );
    let (sx, sy) = hottest(panel_of(short.1));
    assert!(
        saturation(hx, hy) > saturation(sx, sy) + 50,
        "{} at ({hx}, {hy}) vs {} at ({sx}, {sy})",
        saturation(hx, hy),
        saturation(sx, sy)
    );
    // A panel without paths is the plain image.
    let empty = PANEL_ORDER
        .iter()
        .position(|c| *c != long.1 && *c != short.1)
        .unwrap();
    let r = panel_correlation(&dwell, 0, empty as u32);
    let shown = Condition::THESIS
        .iter()
        .position(|c| *c == PANEL_ORDER[empty])
        .unwrap();
    assert!(r[shown] > 0.9, "{r:?}");

    // The scan paths: a pause circle centred on the pause, its radius
    // (measured straight up from the centre, where no path runs) growing
    // as √duration; the click marked white at the path's end; the
    // target outlined.
    let paths = rgb(&out.join("layout-L01_scanpaths.png"));
    let mut radii = Vec::new();
    for (condition, d) in [(long.1, 1.6), (short.1, 0.4)] {
        let k = panel_of(condition);
        let colour = colour_of(condition);
        let (cx, cy) = grid.to_figure(k, (40.0, 30.0));
        let (cx, cy) = (cx.round() as u32, cy.round() as u32);
        let top = (cy - 60..cy - 2)
            .find(|&y| paths.get_pixel(cx, y).0 == colour)
            .expect("a circle above the pause");
        let bottom = (cy + 3..cy + 60)
            .rev()
            .find(|&y| paths.get_pixel(cx, y).0 == colour)
            .expect("a circle below the pause");
        let r = f64::from(bottom - top) / 2.0;
        let expect = pause_circle_radius_px(d);
        assert!(
            (r - expect).abs() <= 1.5,
            "{condition}: radius {r}, expected {expect}"
        );
        assert!(((f64::from(top + bottom) / 2.0) - f64::from(cy)).abs() <= 1.0);
        radii.push(r);
        let (_, ky) = grid.to_figure(k, (80.0, 45.0));
        let kx = grid.panel_origin(k).0 + grid.panel_width_px - 1;
        assert_eq!(
            paths.get_pixel(kx, ky.round() as u32).0,
            [255, 255, 255],
            "the click's cross"
        );
        let (tx, ty) = grid.to_figure(k, (10.0, 5.0));
        let edge = paths.get_pixel(tx.round() as u32, ty.round() as u32).0;
        assert!(
            edge == [255, 255, 255] || edge == [0, 0, 0],
            "target outline: {edge:?}"
        );
    }
    // Four times the duration: twice the radius (within the stroke).
    assert!(radii[0] > radii[1] + 3.0, "{radii:?}");
    assert!(radii[0] > PAUSE_CIRCLE_PX_PER_SQRT_S);
}
