//! `analyze` on sets of other than the thesis's five conditions: 2 and 7
//! conditions against R (car::Anova, emmeans, lme4 + lmerTest + pbkrtest;
//! `tests/fixtures/conditions/make-fixtures.R`), the level order and the
//! trend taken from the sessions' stimulus set, Su's published column only
//! for the thesis's five, and the figures of seven conditions in seven
//! colours, from the command line on session folders with sidecars,
//! cursor files and a stimulus set.

mod lmm_support;
use lmm_support::{compare_numbers, numbers, read_expected};

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use texsearch::analysis::lmm::Structure;
use texsearch::analysis::order::{thesis_colour, ConditionOrder};
use texsearch::analysis::{analyze, data::Trials, report, Analysis, ModelKind, Options};
use texsearch::condition::{Condition, ConditionSet, ConditionSpec, Method, RegionScales};
use texsearch::stimuli::manifest::{ImageEntry, LayoutEntry, Manifest, Region, Transform};

/// The seven conditions in the stimulus set's order (the R fixture's
/// levels).
const SEVEN: [&str; 7] = [
    "Original",
    "Blurriest",
    "Blurry",
    "Blurrier",
    "Sharp",
    "Sharper",
    "Sharpest",
];
/// Their emphasis order, the most hidden target first.
const SEVEN_EMPHASIS: [&str; 7] = [
    "Blurriest",
    "Blurrier",
    "Blurry",
    "Original",
    "Sharp",
    "Sharper",
    "Sharpest",
];
/// The fake set's stimulus size, pixels.
const WIDTH_PX: u32 = 64;
const HEIGHT_PX: u32 = 48;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/conditions")
        .join(name)
}

fn c(name: &str) -> Condition {
    Condition::named(name).unwrap()
}

fn names(conditions: &[Condition]) -> Vec<&'static str> {
    conditions.iter().map(|c| c.name()).collect()
}

/// R's numbers of `expected-<name>.csv`, split into the ANOVA's (keys
/// `anova*`) and the mixed model's (the rest, keyed as
/// `tests/fixtures/lmm` keys them); `trend_weights` apart.
struct Expected {
    anova: BTreeMap<String, f64>,
    lmm: BTreeMap<String, String>,
    trend_weights: Option<Vec<f64>>,
}

fn expected(name: &str) -> Expected {
    let all = read_expected(&fixture(&format!("expected-{name}.csv")));
    let mut e = Expected {
        anova: BTreeMap::new(),
        lmm: BTreeMap::new(),
        trend_weights: None,
    };
    for (k, v) in all {
        if k == "trend_weights" {
            e.trend_weights = Some(v.split(' ').map(|w| w.parse().unwrap()).collect());
        } else if k.starts_with("anova") {
            if !k.ends_with("_version") {
                e.anova.insert(k, v.parse().unwrap());
            }
        } else if k != "car_version" {
            e.lmm.insert(k, v);
        }
    }
    e
}

/// The ANOVA, its marginal means and Holm pairs of `a` against R's, to
/// 1e-8 relative (as `tests/analysis_reference.rs`); every R key must be
/// matched.
fn check_anova(a: &Analysis, want: &BTreeMap<String, f64>) {
    let mut got: BTreeMap<String, f64> = BTreeMap::new();
    for t in &a.anova.terms {
        let key = format!("anova.{}", t.term.name());
        got.insert(format!("{key}.ss"), t.ss);
        got.insert(format!("{key}.df"), t.df as f64);
        got.insert(format!("{key}.f"), t.f);
        got.insert(format!("{key}.p"), t.p);
    }
    got.insert("anova.Residual.ss".into(), a.anova.residual.ss);
    got.insert("anova.Residual.df".into(), a.anova.residual.df as f64);
    for m in &a.emmeans {
        got.insert(format!("anova_emmeans.{}.emmean", m.condition), m.emm);
        got.insert(format!("anova_emmeans.{}.se", m.condition), m.se);
    }
    for p in &a.pairwise {
        let key = format!("anova_pairwise.{} - {}", p.a, p.b);
        got.insert(format!("{key}.estimate"), p.estimate);
        got.insert(format!("{key}.se"), p.se);
        got.insert(format!("{key}.t"), p.t);
        got.insert(format!("{key}.p_holm"), p.p_holm);
    }
    assert!(want.len() > 10, "{want:?}");
    for (key, &w) in want {
        let g = *got
            .get(key)
            .unwrap_or_else(|| panic!("{key}: missing (R: {w}); have {got:?}"));
        let scale = g.abs().max(w.abs());
        assert!(
            (g - w).abs() <= 1e-8 * scale || (g - w).abs() < 1e-12,
            "{key}: got {g:e}, R says {w:e}"
        );
    }
}

fn lmm_options(structure: Structure) -> Options {
    Options {
        model: ModelKind::Lmm,
        random: structure,
        ..Options::default()
    }
}

/// Analyses `paths` with the mixed model of `structure` and compares
/// everything with R's `expected-<name>.csv`.
fn check_against_r(paths: &[PathBuf], structure: Structure, name: &str) -> Analysis {
    let trials = Trials::read(paths).unwrap();
    let a = analyze(&trials, &lmm_options(structure)).unwrap();
    let want = expected(name);
    check_anova(&a, &want.anova);
    let m = a.lmm.as_ref().unwrap();
    assert!(m.converged, "{:?}", m.notes);
    compare_numbers(&numbers(m), &want.lmm);
    match (&m.trend, want.trend_weights) {
        (Some(trend), Some(w)) => {
            // R's weights are per level in the level order; ours sorted
            // by weight with their conditions.
            let levels: Vec<Condition> = a.emmeans.iter().map(|m| m.condition).collect();
            for (level, w) in levels.iter().zip(w) {
                let ours = trend
                    .weights
                    .iter()
                    .find(|t| t.condition == *level)
                    .unwrap();
                assert_eq!(ours.weight, w, "{level}");
            }
        }
        (None, None) => {}
        (got, want) => panic!("trend {got:?}, R's weights {want:?}"),
    }
    a
}

#[test]
fn two_conditions_match_r_and_have_no_trend_without_an_emphasis_order() {
    for (structure, name) in [
        (Structure::Intercepts, "two-intercepts"),
        (Structure::Slopes, "two-slopes"),
    ] {
        let a = check_against_r(&[fixture("two.csv")], structure, name);
        // Without a stimulus set: the names in Ord, no emphasis order.
        let levels: Vec<Condition> = a.emmeans.iter().map(|m| m.condition).collect();
        assert_eq!(names(&levels), ["Hidden", "Plain"]);
        assert!(a.lmm.as_ref().unwrap().trend.is_none());
        let md = report::markdown(&a);
        assert!(
            md.contains("No planned linear trend: the conditions have no known emphasis order"),
            "{md}"
        );
        assert!(!md.contains("Planned linear trend over"), "{md}");
    }
}

#[test]
fn seven_conditions_take_the_sets_order_and_trend_and_match_r() {
    let s = seven_sessions();
    for (structure, name) in [
        (Structure::Intercepts, "seven-intercepts"),
        (Structure::SubjectCondition, "seven-subject-condition"),
    ] {
        let a = check_against_r(std::slice::from_ref(&s.data), structure, name);
        let levels: Vec<Condition> = a.emmeans.iter().map(|m| m.condition).collect();
        assert_eq!(names(&levels), SEVEN);
        let trend = a.lmm.as_ref().unwrap().trend.as_ref().unwrap();
        let along: Vec<Condition> = trend.weights.iter().map(|w| w.condition).collect();
        assert_eq!(names(&along), SEVEN_EMPHASIS);
        assert_eq!(
            trend.weights.iter().map(|w| w.weight).collect::<Vec<_>>(),
            [-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0]
        );
        assert_eq!(
            names(a.figures.order.figure_order().as_slice()),
            SEVEN_EMPHASIS.iter().rev().copied().collect::<Vec<_>>()
        );
    }
}

#[test]
fn seven_conditions_without_their_set_are_in_name_order_with_no_trend() {
    let trials = Trials::read(&[fixture("seven.csv")]).unwrap();
    let a = analyze(&trials, &lmm_options(Structure::Intercepts)).unwrap();
    let levels: Vec<Condition> = a.emmeans.iter().map(|m| m.condition).collect();
    assert_eq!(
        names(&levels),
        [
            "Original",
            "Blurry",
            "Blurrier",
            "Sharp",
            "Sharper",
            "Blurriest",
            "Sharpest"
        ]
    );
    assert!(a.lmm.unwrap().trend.is_none());
    // The ANOVA's condition F does not depend on the level order.
    let want = expected("seven-intercepts");
    let f = a
        .anova
        .terms
        .iter()
        .find(|t| t.term.name() == "condition")
        .unwrap()
        .f;
    let r = want.anova["anova.condition.f"];
    assert!((f - r).abs() <= 1e-8 * r, "{f} vs {r}");
}

#[test]
fn su_2005s_column_appears_only_for_the_thesis_five() {
    let published = |path: PathBuf| {
        let trials = Trials::read(&[path]).unwrap();
        let options = Options {
            published: true,
            ..Options::default()
        };
        let a = analyze(&trials, &options).unwrap();
        let md = report::markdown(&a);
        let column = md.contains("Su (2005) (s)");
        let values: Vec<bool> = a
            .conditions
            .iter()
            .map(|r| r.published_mean_s.is_some())
            .collect();
        (column, values, report::conditions_csv(&a))
    };
    // The published_mean_s column of conditions.csv, per row.
    let published_cells = |csv: &str| -> Vec<String> {
        csv.lines()
            .skip(1)
            .map(|l| l.split(',').nth(7).unwrap().to_string())
            .collect()
    };
    let five = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/anova/balanced.csv");
    let (column, values, csv) = published(five);
    assert!(column);
    assert_eq!(values, [true; 5]);
    assert!(published_cells(&csv).iter().all(|c| !c.is_empty()), "{csv}");
    // Seven holds the thesis's five but is not them: no value at all.
    for path in [fixture("two.csv"), fixture("seven.csv")] {
        let (column, values, csv) = published(path.clone());
        assert!(!column, "{}", path.display());
        assert!(values.iter().all(|v| !v), "{}", path.display());
        assert!(published_cells(&csv).iter().all(String::is_empty), "{csv}");
    }
}

/// A session folder of `seven.csv` split per subject (with trial ids),
/// each session with a cursor file and a sidecar recording a stimulus set
/// of the seven conditions (set order [`SEVEN`], emphasis order
/// [`SEVEN_EMPHASIS`]) whose images are each condition's own grey.
struct Sessions {
    _dir: tempfile::TempDir,
    data: PathBuf,
    root: PathBuf,
}

fn seven_set() -> ConditionSet {
    let texture = |target: f32, distractors: f32, rest: f32| {
        Method::Texture(RegionScales {
            target,
            distractors,
            rest,
        })
    };
    let specs = SEVEN
        .iter()
        .map(|&name| {
            let condition = c(name);
            let method = match name {
                "Original" => Method::Original,
                "Blurriest" => texture(-3.0, 3.0, 0.0),
                "Sharpest" => texture(3.0, -3.0, -3.0),
                _ => Method::Texture(condition.thesis_region_scales().unwrap()),
            };
            ConditionSpec { condition, method }
        })
        .collect();
    ConditionSet::new(specs, Some(SEVEN_EMPHASIS.iter().map(|&n| c(n)).collect())).unwrap()
}

/// The grey of condition `k` (index in [`SEVEN`]) at `(x, y)`.
fn grey(k: usize, x: u32, y: u32) -> u8 {
    (40 + 25 * k as u32 + (x + 2 * y) % 9) as u8
}

fn sha256(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn gz(text: &str) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(text.as_bytes()).unwrap();
    e.finish().unwrap()
}

fn write_set(dir: &Path, layouts: &[String]) -> Vec<u8> {
    std::fs::create_dir_all(dir).unwrap();
    let set = seven_set();
    let target = Region::from_polygon(vec![[20.0, 16.0], [36.0, 16.0], [36.0, 32.0], [20.0, 32.0]]);
    let mut manifest = Manifest {
        generator: "analysis_conditions test".into(),
        width_px: WIDTH_PX,
        height_px: HEIGHT_PX,
        seed: 1,
        layouts: vec![],
        images: vec![],
        layouts_file: None,
        conditions: set.records(),
    };
    for (i, id) in layouts.iter().enumerate() {
        manifest.layouts.push(LayoutEntry {
            id: id.clone(),
            source: format!("builtin:test{i}"),
            seed: i as u64,
            target: target.clone(),
            distractors: vec![],
            transform: Transform {
                scale: 1.0,
                offset_x_px: 0.0,
                offset_y_px: 0.0,
            },
            parameters: BTreeMap::default(),
            texture_contrast: BTreeMap::default(),
            target_preview: None,
            source_sha256: None,
            photo_area: None,
            practice: false,
            contact_sheet: None,
        });
        for (k, name) in SEVEN.iter().enumerate() {
            let file = format!("{id}_{name}.png");
            image::GrayImage::from_fn(WIDTH_PX, HEIGHT_PX, |x, y| image::Luma([grey(k, x, y)]))
                .save(dir.join(&file))
                .unwrap();
            manifest.images.push(ImageEntry {
                layout: id.clone(),
                condition: c(name),
                sha256: sha256(&std::fs::read(dir.join(&file)).unwrap()),
                file,
                target: target.clone(),
                clipped: None,
                saliency_map: None,
                target_saliency_mean: None,
                target_saliency_peak: None,
                target_saliency_rank: None,
                matched: None,
            });
        }
    }
    let bytes = serde_json::to_vec_pretty(&manifest).unwrap();
    std::fs::write(dir.join("manifest.json"), &bytes).unwrap();
    bytes
}

fn seven_sessions() -> &'static Sessions {
    static SESSIONS: OnceLock<Sessions> = OnceLock::new();
    SESSIONS.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().to_path_buf();
        let text = std::fs::read_to_string(fixture("seven.csv")).unwrap();
        let mut by_subject: BTreeMap<String, Vec<Vec<String>>> = BTreeMap::new();
        for line in text.lines().skip(1) {
            let f: Vec<String> = line.split(',').map(str::to_string).collect();
            by_subject.entry(f[0].clone()).or_default().push(f);
        }
        let mut layouts: Vec<String> = by_subject
            .values()
            .flatten()
            .map(|f| f[1].clone())
            .collect();
        layouts.sort();
        layouts.dedup();
        let set_dir = root.join("set");
        let manifest = write_set(&set_dir, &layouts);
        let sidecar = serde_json::json!({
            "stimulus_set": {
                "dir": set_dir,
                "manifest_sha256": sha256(&manifest),
                "width_px": WIDTH_PX,
                "height_px": HEIGHT_PX,
            }
        });
        let data = root.join("data");
        std::fs::create_dir(&data).unwrap();
        for (subject, rows) in &by_subject {
            let stem = format!("sub-{subject}_ses-1");
            let mut csv = String::from("subject,trial,layout,condition,rt_s,hit\n");
            let mut cursor = gz("trial\tscreen\tt_s\tx_px\ty_px\n");
            for (t, f) in rows.iter().enumerate() {
                let trial = t + 1;
                csv += &format!("{},{trial},{},{},{},{}\n", f[0], f[1], f[2], f[3], f[4]);
                // From a corner the layout picks towards the target's
                // centre, arriving at the click.
                let rt: f64 = f[3].parse().unwrap();
                let start = if t % 2 == 0 { (4.0, 4.0) } else { (60.0, 44.0) };
                let mut samples = String::new();
                for k in 0..=10 {
                    let u = f64::from(k) / 10.0;
                    let (x, y) = (
                        start.0 + (28.0 - start.0) * u,
                        start.1 + (24.0 - start.1) * u,
                    );
                    samples += &format!("{trial}\tstimulus\t{:.6}\t{x:.2}\t{y:.2}\n", rt * u);
                }
                cursor.extend(gz(&samples));
            }
            std::fs::write(data.join(format!("{stem}.csv")), csv).unwrap();
            std::fs::write(data.join(format!("{stem}_cursor.tsv.gz")), cursor).unwrap();
            std::fs::write(data.join(format!("{stem}.json")), sidecar.to_string()).unwrap();
        }
        Sessions {
            _dir: dir,
            data,
            root,
        }
    })
}

fn texsearch(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .args(args)
        .output()
        .unwrap()
}

fn rgb(path: &Path) -> image::RgbImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8()
}

/// How many pixels of `img` have each colour of `colours`.
fn pixel_counts(img: &image::RgbImage, colours: &[[u8; 3]]) -> Vec<usize> {
    colours
        .iter()
        .map(|c| img.pixels().filter(|p| p.0 == *c).count())
        .collect()
}

#[test]
fn the_command_line_reports_and_draws_seven_conditions_in_seven_colours() {
    let s = seven_sessions();
    let out = s.root.join("report-seven");
    let o = texsearch(&[
        "analyze".as_ref(),
        s.data.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--model".as_ref(),
        "lmm".as_ref(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("Planned linear trend over the emphasis order Blurriest < Blurrier < Blurry < Original < Sharp < Sharper < Sharpest (weights −3, −2, −1, 0, 1, 2, 3)"),
        "{md}"
    );
    assert!(!md.contains("Su (2005)"), "{md}");
    assert!(!md.contains("five"), "{md}");
    assert!(
        md.contains("per layout its seven conditions side by side, Sharpest to Blurriest"),
        "{md}"
    );
    let csv = std::fs::read_to_string(out.join("conditions.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 7, "{csv}");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(json["lmm"]["trend"]["weights"].as_array().unwrap().len(), 7);
    assert_eq!(json["pairwise"].as_array().unwrap().len(), 21);

    // Every figure is drawn, one heat map per condition.
    for name in SEVEN {
        assert!(out.join(format!("heatmap-{name}.png")).is_file(), "{name}");
    }
    for name in [
        "conditions.png",
        "conditions.svg",
        "distribution.png",
        "scanpath-L01.png",
        "layout-L01_dwell.png",
        "layout-L01_scanpaths.png",
    ] {
        assert!(out.join(name).is_file(), "{name}");
    }

    // Seven distinct colours, each of them drawn in the distribution
    // figure, the scan paths' key and the per-layout panels' captions;
    // the thesis's five in their own colours.
    let trials = Trials::read(std::slice::from_ref(&s.data)).unwrap();
    let order = analyze(&trials, &Options::default()).unwrap().figures.order;
    let colours: Vec<[u8; 3]> = SEVEN
        .iter()
        .map(|&n| {
            let plotters::style::RGBColor(r, g, b) = order.colour(c(n));
            [r, g, b]
        })
        .collect();
    for (i, a) in colours.iter().enumerate() {
        assert!(!colours[i + 1..].contains(a), "{colours:?}");
    }
    for name in ["Original", "Blurry", "Blurrier", "Sharp", "Sharper"] {
        assert_eq!(Some(order.colour(c(name))), thesis_colour(c(name)));
    }
    for figure in [
        "distribution.png",
        "scanpath-L01.png",
        "layout-L01_scanpaths.png",
        "layout-L01_dwell.png",
    ] {
        let counts = pixel_counts(&rgb(&out.join(figure)), &colours);
        assert!(counts.iter().all(|&n| n >= 20), "{figure}: {counts:?}");
    }
    // Seven panels in two rows of four.
    let panels = rgb(&out.join("layout-L01_dwell.png"));
    assert!(panels.width() < 5 * 330, "{}", panels.width());
}

#[test]
fn the_command_line_reports_two_conditions_without_a_trend_and_in_two_colours() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report-two");
    let o = texsearch(&[
        "analyze".as_ref(),
        fixture("two.csv").as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--model".as_ref(),
        "lmm".as_ref(),
        "--random".as_ref(),
        "slopes".as_ref(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("No planned linear trend"), "{md}");
    assert!(md.contains("| Hidden − Plain |"), "{md}");
    assert!(!md.contains("five") && !md.contains("Su (2005)"), "{md}");
    let order = ConditionOrder::without_set(&[c("Hidden"), c("Plain")]);
    let img = rgb(&out.join("distribution.png"));
    for name in ["Hidden", "Plain"] {
        let plotters::style::RGBColor(r, g, b) = order.colour(c(name));
        assert!(pixel_counts(&img, &[[r, g, b]])[0] >= 20, "{name}");
    }
    assert_ne!(order.colour(c("Hidden")), order.colour(c("Plain")));
}

#[test]
fn a_caller_may_give_the_set_when_the_trials_have_no_sidecars() {
    let trials = Trials::read(&[fixture("seven.csv")]).unwrap();
    let options = Options {
        conditions: Some(seven_set()),
        ..lmm_options(Structure::Intercepts)
    };
    let a = analyze(&trials, &options).unwrap();
    let levels: Vec<Condition> = a.emmeans.iter().map(|m| m.condition).collect();
    assert_eq!(names(&levels), SEVEN);
    let want = expected("seven-intercepts");
    check_anova(&a, &want.anova);
    compare_numbers(&numbers(a.lmm.as_ref().unwrap()), &want.lmm);
}

#[test]
fn twelve_conditions_are_analysed_and_drawn_in_twelve_colours() {
    // A 12 x 12 latin square, condition k slower by 0.1 s per step, with
    // a deterministic spread.
    let names12: Vec<String> = (1..=12).map(|k| format!("Level{k:02}")).collect();
    let mut csv = String::from("subject,layout,condition,rt_s,hit\n");
    for s in 0..12u32 {
        for l in 0..12u32 {
            let k = ((s + l) % 12) as usize;
            let rt = 1.5 + 0.1 * k as f64 + 0.05 * f64::from((s * 7 + l * 3) % 11);
            csv += &format!("S{s:02},L{l:02},{},{rt:.4},1\n", names12[k]);
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("twelve.csv");
    std::fs::write(&data, csv).unwrap();
    let out = dir.path().join("out");
    let a = texsearch::analysis::run(
        std::slice::from_ref(&data),
        &lmm_options(Structure::Intercepts),
        &out,
    )
    .unwrap();
    assert_eq!(a.conditions.len(), 12);
    assert_eq!(a.pairwise.len(), 66);
    let condition = a
        .anova
        .terms
        .iter()
        .find(|t| t.term.name() == "condition")
        .unwrap();
    assert_eq!(condition.df, 11);
    assert!(condition.p < 1e-10, "{}", condition.p);
    assert!(a.lmm.unwrap().trend.is_none());
    let order = a.figures.order;
    let colours: Vec<[u8; 3]> = names12
        .iter()
        .map(|n| {
            let plotters::style::RGBColor(r, g, b) = order.colour(c(n));
            [r, g, b]
        })
        .collect();
    for (i, x) in colours.iter().enumerate() {
        assert!(!colours[i + 1..].contains(x), "{colours:?}");
    }
    let counts = pixel_counts(&rgb(&out.join("distribution.png")), &colours);
    assert!(counts.iter().all(|&n| n >= 20), "{counts:?}");
}
