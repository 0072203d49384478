//! Sets of 2, 5 and 7 conditions through the whole chain: `generate
//! --conditions`, an experiment on the set, `pilot` (simulated subjects
//! through the real sessions, counterbalanced by the latin square),
//! `analyze`, `export bids` (checked by the BIDS validator), `power`, and a
//! subject's session in the real lab window on a virtual display (Xvfb,
//! clicks injected with xdotool), the screen compared with the condition's
//! image pixel for pixel.
//!
//! Needs `scripts/setup.d/present.sh` and `scripts/setup.d/bids-validator.sh`;
//! never skipped.

mod bids_support;
mod conditions_support;
mod present_support;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Output, Stdio};
use std::sync::Mutex;

use conditions_support::{assert_ok, five_set, seven_set, texsearch, two_set};
use present_support::{csv_rows, onset, press_until, wait_event, wait_exit, Display, CENTRE};
use texsearch::stimuli::manifest::Manifest;

/// One window session at a time: two would fight over the display's input.
static SERIAL: Mutex<()> = Mutex::new(());

const EXPERIMENT: &str = "name = \"texture-search\"\nstimulus_set = \"set\"\nseed = 7\n\n\
                          [trial]\ntimeout_s = 30\n\n[preview]\nshow = \"none\"\n";

/// The set's folder with an experiment file `exp.toml` on it, and the
/// set's condition names in the set's order.
fn experiment_on(set: &'static (tempfile::TempDir, Output)) -> (&'static Path, Vec<String>) {
    let (dir, generated) = set;
    assert_ok(generated);
    let dir = dir.path();
    let path = dir.join("exp.toml");
    if !path.exists() {
        std::fs::write(&path, EXPERIMENT).unwrap();
    }
    let manifest = Manifest::read(&dir.join("set/manifest.json")).unwrap();
    let names = manifest
        .condition_set()
        .conditions()
        .iter()
        .map(|c| c.name().to_string())
        .collect();
    (dir, names)
}

/// Pilot → analyze → export bids with `2 × K` simulated subjects, the
/// observer's `params` given as `--param` values.
fn chain(set: &'static (tempfile::TempDir, Output), conditions: usize, params: &[&str]) {
    let (dir, names) = experiment_on(set);
    assert_eq!(names.len(), conditions, "{names:?}");
    let subjects = 2 * conditions;
    let seed = format!("{}", 30 + conditions);
    let subjects_arg = subjects.to_string();
    let mut args = vec![
        "pilot",
        "exp.toml",
        "--subjects",
        &subjects_arg,
        "--seed",
        &seed,
    ];
    for p in params {
        args.extend(["--param", p]);
    }
    let out = texsearch(&args, dir);
    assert_ok(&out);
    let data = dir.join(format!("texture-search/pilot/thesis-seed-{seed}/data"));

    // The latin square: 2K consecutive subject numbers see every layout in
    // every condition exactly twice.
    let mut seen: BTreeMap<(String, String), usize> = BTreeMap::new();
    let mut files = 0;
    for entry in std::fs::read_dir(&data).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "csv")
            && !path.to_string_lossy().contains("cursor")
        {
            files += 1;
            for row in csv_rows(&path) {
                *seen
                    .entry((row["layout"].clone(), row["condition"].clone()))
                    .or_default() += 1;
            }
        }
    }
    assert_eq!(files, subjects);
    let layouts = ["wide", "square"];
    for layout in layouts {
        for name in &names {
            assert_eq!(
                seen.get(&(layout.to_string(), name.clone())),
                Some(&2),
                "{layout} in {name}: {seen:?}"
            );
        }
    }
    assert_eq!(seen.len(), layouts.len() * conditions, "{seen:?}");

    // The pilot's analysis: a row per condition, condition df K − 1, and
    // (the experiment has the replication's name) Su's column only for the
    // thesis's five.
    let report = dir.join(format!("analysis/texture-search/pilot-thesis-seed-{seed}"));
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(report.join("report.json")).unwrap()).unwrap();
    let rows: Vec<&str> = json["conditions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["condition"].as_str().unwrap())
        .collect();
    assert_eq!(rows.len(), conditions, "{rows:?}");
    for name in &names {
        assert!(rows.contains(&name.as_str()), "{name} not in {rows:?}");
    }
    let term = json["anova"]["terms"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["term"] == "condition")
        .unwrap();
    assert_eq!(term["df"], (conditions - 1) as f64, "{term}");
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert_eq!(md.contains("Su (2005) (s)"), conditions == 5, "{md}");
    for name in &names {
        assert!(md.contains(&format!("| {name} |")), "{name}: {md}");
    }

    // The BIDS export names every condition and is valid.
    let bids = dir.join(format!("bids-{conditions}"));
    let out = texsearch(
        &[
            "export",
            "bids",
            data.to_str().unwrap(),
            bids.to_str().unwrap(),
        ],
        dir,
    );
    assert_ok(&out);
    let events = events_json(&bids);
    let levels = events["trial_type"]["Levels"].as_object().unwrap();
    let mut listed: Vec<&String> = levels.keys().collect();
    listed.sort();
    let mut wanted: Vec<&String> = names.iter().collect();
    wanted.sort();
    assert_eq!(listed, wanted);
    assert!(levels.values().all(|d| !d.as_str().unwrap().is_empty()));
    validate(&bids);
}

/// The behavioural sidecar (`sub-*/beh/*_beh.json`) of the first subject
/// of a BIDS folder.
fn events_json(bids: &Path) -> serde_json::Value {
    let mut subjects: Vec<_> = std::fs::read_dir(bids)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with("sub-"))
        .collect();
    subjects.sort();
    let beh = subjects[0].join("beh");
    let sidecar = std::fs::read_dir(&beh)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            name.ends_with("_beh.json") && !name.contains("acq-cursor")
        })
        .unwrap_or_else(|| panic!("no *_beh.json in {}", beh.display()));
    serde_json::from_slice(&std::fs::read(sidecar).unwrap()).unwrap()
}

/// Runs the official BIDS validator on `dir`; fails on any error.
fn validate(dir: &Path) {
    let (errors, _) = bids_support::validate(dir);
    assert!(errors.is_empty(), "{errors:#?}");
}

/// One subject's session in the lab window: every stimulus screen equals
/// the scheduled condition's image, every trial a hit in the set's
/// conditions.
fn window_session(set: &'static (tempfile::TempDir, Output), subject: &str) {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (dir, names) = experiment_on(set);
    let manifest = Manifest::read(&dir.join("set/manifest.json")).unwrap();
    let (sw, sh) = (800u32, 600u32);
    let (w, h) = (manifest.width_px, manifest.height_px);
    let (rx, ry) = ((sw - w) / 2, (sh - h) / 2);
    let mut display = Display::start(sw, sh);
    let mut child = display
        .texsearch()
        .arg("run")
        .arg(dir.join("exp.toml"))
        .args(["--subject", subject])
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stem = dir.join(format!("texture-search/data/sub-{subject}_ses-1"));
    let log = stem.with_file_name(format!("sub-{subject}_ses-1_events.jsonl"));
    let (_, mut seen) = wait_event(&log, &mut child, 0, |e| onset(e, "instructions", None));
    (_, seen) = press_until(&mut display, "space", &log, &mut child, seen, |e| {
        onset(e, "calibration", Some(1))
    });
    let sidecar_path = stem.with_file_name(format!("sub-{subject}_ses-1.json"));
    let sidecar: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&sidecar_path).unwrap()).unwrap();
    let schedule = sidecar["schedule"].as_array().unwrap().clone();
    for (k, planned) in schedule.iter().enumerate() {
        let trial = k as u64 + 1;
        if trial > 1 {
            (_, seen) = wait_event(&log, &mut child, seen, |e| {
                onset(e, "calibration", Some(trial))
            });
        }
        display.click(CENTRE.0, CENTRE.1);
        (_, seen) = wait_event(&log, &mut child, seen, |e| {
            onset(e, "stimulus", Some(trial))
        });
        display.xdotool("mousemove 5 5");
        std::thread::sleep(std::time::Duration::from_millis(150));
        let shot = display.screenshot(&dir.join(format!("shot-{subject}-{trial}.png")));
        let file = planned["image"].as_str().unwrap();
        let png = image::open(dir.join("set").join(file))
            .unwrap()
            .into_luma8();
        let mut differing = 0usize;
        for y in 0..h {
            for x in 0..w {
                let g = png.get_pixel(x, y).0[0];
                if shot.get_pixel(rx + x, ry + y).0 != [g, g, g] {
                    differing += 1;
                }
            }
        }
        assert_eq!(differing, 0, "trial {trial}: {file} vs the screen");
        let layout = planned["layout"].as_str().unwrap();
        let condition: texsearch::condition::Condition =
            planned["condition"].as_str().unwrap().parse().unwrap();
        let bbox = manifest.image(layout, condition).unwrap().target.bbox;
        display.click(
            f64::from(rx) + (bbox.x0 + bbox.x1) / 2.0,
            f64::from(ry) + (bbox.y0 + bbox.y1) / 2.0,
        );
    }
    wait_event(&log, &mut child, seen, |e| e["event"] == "run_end");
    display.key("space");
    wait_exit(&mut child);
    let output = child.wait_with_output().unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let rows = csv_rows(&stem.with_file_name(format!("sub-{subject}_ses-1.csv")));
    assert_eq!(rows.len(), schedule.len());
    for (row, planned) in rows.iter().zip(&schedule) {
        assert_eq!(row["condition"], planned["condition"].as_str().unwrap());
        assert!(names.contains(&row["condition"]), "{names:?}");
        assert_eq!(row["hit"], "1", "{row:?}");
    }
}

#[test]
fn two_conditions_through_pilot_analysis_and_bids() {
    // No thesis condition to take a mean from or interpolate between: the
    // experimenter gives the observer's means.
    chain(
        two_set(),
        2,
        &["mean_Plain_s=2.3", "mean_Blurred_surround-2_s=2.0"],
    );
}

#[test]
fn five_conditions_through_pilot_analysis_and_bids() {
    chain(five_set(), 5, &[]);
}

#[test]
fn seven_conditions_through_pilot_analysis_and_bids() {
    // GaussBlurry and UsmSharp take their means from their texture
    // contrasts, between the thesis's conditions.
    chain(seven_set(), 7, &[]);
}

#[test]
fn two_conditions_in_the_lab_window() {
    window_session(two_set(), "01");
    window_session(two_set(), "02");
}

#[test]
fn five_conditions_in_the_lab_window() {
    window_session(five_set(), "03");
}

#[test]
fn seven_conditions_in_the_lab_window() {
    window_session(seven_set(), "04");
}

#[test]
fn power_on_seven_conditions_makes_every_condition_mean_equal_under_the_null() {
    let (dir, _) = experiment_on(seven_set());
    let out = texsearch(
        &[
            "power",
            "exp.toml",
            "--subjects",
            "14,28",
            "--runs",
            "8",
            "--out",
            "power-7",
        ],
        dir,
    );
    assert_ok(&out);
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("power-7/power.json")).unwrap()).unwrap();
    let null = &json["null_params"];
    let mut means: Vec<f64> = null["thesis_means_s"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    means.extend(
        null["means_s"]
            .as_object()
            .unwrap()
            .values()
            .map(|v| v.as_f64().unwrap()),
    );
    // The five and GaussBlurry and UsmSharp, all at the set's average.
    assert_eq!(means.len(), 7, "{null}");
    assert!(
        means.iter().all(|m| (m - means[0]).abs() < 1e-12),
        "{means:?}"
    );
    assert!((2.12..=2.76).contains(&means[0]), "{means:?}");
    let rows = json["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    for row in rows {
        let p = row["power"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&p), "{row}");
        assert_eq!(row["runs"], 8);
    }
}
