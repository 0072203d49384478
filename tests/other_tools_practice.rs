//! Another tool's data file with more than main trials in it: PsychoPy
//! Builder sessions with an instructions routine, a practice loop, a
//! "ready" routine, the main loop and a thank-you routine
//! (`tests/fixtures/other-tools/psychopy-practice/`, written by
//! `make_fixtures.py` as PsychoPy 2024.2 writes such a file). The main
//! trials are the rows with the main loop's counter (`trials.thisN`); the
//! analysis of the files must equal that of the same main trials in
//! texsearch's own columns (`native.csv`), and every other row is counted.

use std::path::{Path, PathBuf};
use std::process::Command;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/other-tools")
}

/// `texsearch analyze ARGS --out DIR/OUT`: what it printed and its
/// report.json.
fn analyze(dir: &Path, out: &str, args: &[&str]) -> (String, serde_json::Value) {
    let out_dir = dir.join(out);
    let run = Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .arg("analyze")
        .args(args)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let json = std::fs::read(out_dir.join("report.json")).unwrap();
    (
        String::from_utf8(run.stdout).unwrap(),
        serde_json::from_slice(&json).unwrap(),
    )
}

const PSYCHOPY_COLUMNS: [&str; 12] = [
    "--column",
    "subject=participant",
    "--column",
    "layout=scene",
    "--column",
    "condition=cond",
    "--column",
    "rt_s=mouse.time",
    "--column",
    "hit=correct",
    "--condition-map",
    "orig=Original,blur1=Blurry,blur2=Blurrier,sharp1=Sharp,sharp2=Sharper",
];

#[test]
fn psychopy_practice_loop_rows_are_counted_and_left_out_by_the_main_loops_counter() {
    let dir = tempfile::tempdir().unwrap();
    let native = fixtures().join("native.csv");
    let (_, native) = analyze(dir.path(), "native", &[native.to_str().unwrap()]);
    let folder = fixtures().join("psychopy-practice");
    let mut args = vec![folder.to_str().unwrap()];
    args.extend(PSYCHOPY_COLUMNS);
    args.extend(["--column", "trial=trials.thisN"]);
    let (printed, psychopy) = analyze(dir.path(), "psychopy", &args);

    for key in [
        "n_trials",
        "n_analysed",
        "n_subjects",
        "n_layouts",
        "excluded",
    ] {
        assert_eq!(psychopy[key], native[key], "{key}");
    }
    for (x, y) in psychopy["conditions"]
        .as_array()
        .unwrap()
        .iter()
        .zip(native["conditions"].as_array().unwrap())
    {
        assert_eq!(x["condition"], y["condition"]);
        assert_eq!(x["n"], y["n"]);
        assert_eq!(x["mean_s"], y["mean_s"]);
    }
    for (x, y) in psychopy["anova"]["terms"]
        .as_array()
        .unwrap()
        .iter()
        .zip(native["anova"]["terms"].as_array().unwrap())
    {
        let (a, b) = (x["ss"].as_f64().unwrap(), y["ss"].as_f64().unwrap());
        assert!((a - b).abs() <= 1e-12 * a.abs().max(1.0), "{x} {y}");
    }
    // Per file: instructions, two practice searches, ready, thanks.
    assert_eq!(psychopy["non_trial_rows"], 4 * 5);
    assert!(
        printed.starts_with("20 rows without layout and condition or without a trial number"),
        "{printed}"
    );
    let md = std::fs::read_to_string(dir.path().join("psychopy/report.md")).unwrap();
    assert!(md.contains("20 rows without layout and condition or without a trial number"));

    // Without the main loop's counter the practice searches are read as
    // trials on two more layouts: the rule is what keeps them out.
    let mut args = vec![folder.to_str().unwrap()];
    args.extend(PSYCHOPY_COLUMNS);
    let (_, unruled) = analyze(dir.path(), "unruled", &args);
    assert_eq!(unruled["n_trials"], 20 + 4 * 2);
    assert_eq!(unruled["n_layouts"], 7);
    assert_eq!(unruled["non_trial_rows"], 4 * 3);
}
