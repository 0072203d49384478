//! The whole chain as a lab would run it first: an experiment whose stimulus
//! set does not exist yet → `texsearch pilot` generates the set from the
//! built-in scenes and runs simulated subjects → `texsearch analyze` on the
//! pilot's session files.

use std::path::Path;
use std::process::Command;

fn texsearch(args: &[&str], dir: &Path) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("texsearch runs");
    assert!(
        out.status.success(),
        "texsearch {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn generate_pilot_and_analyze_chain_together() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("e2e.toml"),
        "name = \"e2e\"\nstimulus_set = \"sets/e2e\"\nseed = 11\n",
    )
    .unwrap();

    let pilot = texsearch(&["pilot", "e2e.toml", "--subjects", "5"], dir.path());
    assert!(pilot.contains("ANOVA"), "{pilot}");
    let manifest = dir.path().join("sets/e2e/manifest.json");
    let manifest = texsearch::stimuli::manifest::Manifest::read(&manifest).unwrap();
    assert_eq!(manifest.layouts.len(), 20);
    assert_eq!(manifest.images.len(), 100);

    let data = dir.path().join("e2e/pilot/thesis-seed-11/data");
    let sessions = std::fs::read_dir(&data).unwrap().filter(|e| {
        e.as_ref()
            .unwrap()
            .path()
            .extension()
            .is_some_and(|x| x == "csv")
    });
    assert_eq!(sessions.count(), 5);

    let out = dir.path().join("report");
    texsearch(
        &[
            "analyze",
            data.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        dir.path(),
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["n_trials"], 100);
    let terms: Vec<&str> = report["anova"]["terms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["term"].as_str().unwrap())
        .collect();
    assert_eq!(terms, ["subject", "layout", "condition"]);
    // Every condition is shown 20 times: 5 subjects × 20 layouts, latin square.
    for c in report["conditions"].as_array().unwrap() {
        assert_eq!(c["n"], 20, "{c}");
    }
}
