//! The whole chain as a lab would run it first, on the shipped experiment
//! (consent, participant fields, target previews, practice, breaks) whose
//! stimulus set does not exist yet: `texsearch pilot` generates the set from
//! the built-in scenes and runs simulated subjects through the whole session
//! flow with no questions asked → `texsearch analyze` on the pilot's
//! session files.

use std::path::Path;
use std::process::{Command, Stdio};

fn texsearch(args: &[&str], dir: &Path) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .args(args)
        .current_dir(dir)
        // No terminal and no input: nothing may be asked.
        .stdin(Stdio::null())
        .output()
        .expect("texsearch runs");
    assert!(
        out.status.success(),
        "texsearch {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn events(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn generate_pilot_and_analyze_chain_together_on_the_shipped_experiment() {
    let dir = tempfile::tempdir().unwrap();
    let experiments = dir.path().join("experiments");
    std::fs::create_dir_all(&experiments).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments");
    for file in ["texture-search.toml", "texture-search-consent.md"] {
        std::fs::copy(root.join(file), experiments.join(file)).unwrap();
    }

    let pilot = texsearch(
        &[
            "pilot",
            "experiments/texture-search.toml",
            "--subjects",
            "5",
        ],
        dir.path(),
    );
    assert!(pilot.contains("ANOVA"), "{pilot}");
    let manifest = dir.path().join("stimuli/sets/default/manifest.json");
    let manifest = texsearch::stimuli::manifest::Manifest::read(&manifest).unwrap();
    // The 20 scenes of the thesis design and the 2 practice scenes.
    assert_eq!(manifest.layouts.len(), 22);
    assert_eq!(manifest.images.len(), 110);
    let practice: Vec<&str> = manifest
        .layouts
        .iter()
        .filter(|l| l.practice)
        .map(|l| l.id.as_str())
        .collect();
    assert_eq!(practice, ["practice01", "practice02"]);

    let data = experiments.join("texture-search/pilot/thesis-seed-20050520/data");
    let mut csvs: Vec<_> = std::fs::read_dir(&data)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    csvs.sort();
    assert_eq!(csvs.len(), 5);
    for csv in &csvs {
        let sidecar: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(csv.with_extension("json")).unwrap())
                .unwrap();
        // The simulated participant agreed and gave valid fields.
        assert_eq!(sidecar["consent"]["agreed"], true);
        assert_eq!(sidecar["participant"]["age"], 59);
        assert_eq!(sidecar["participant"]["sex"], "F");
        assert_eq!(sidecar["participant"]["handedness"], "right");
        assert_eq!(sidecar["practice_trials"], 2);
        let mut reader = csv::Reader::from_path(csv).unwrap();
        let header = reader.headers().unwrap().clone();
        let col = |name: &str| header.iter().position(|h| h == name).unwrap();
        let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
        let practice: Vec<&str> = rows.iter().map(|r| &r[col("practice")]).collect();
        assert_eq!(practice[..2], ["1", "1"]);
        assert!(practice[2..].iter().all(|p| *p == "0"));
        assert_eq!(rows.len(), 22);
        // Practice on the practice scenes only; the main trials on all 20
        // scenes, each once.
        let layouts: Vec<&str> = rows.iter().map(|r| &r[col("layout")]).collect();
        assert!(
            layouts[..2].iter().all(|l| l.starts_with("practice")),
            "{layouts:?}"
        );
        let mut main: Vec<&str> = layouts[2..].to_vec();
        main.sort();
        let scenes: Vec<String> = (1..=20).map(|i| format!("scene{i:02}")).collect();
        assert_eq!(main, scenes);
        // The simulated cursor moved towards the target on every trial.
        for r in &rows {
            let efficiency: f64 = r[col("path_efficiency")].parse().unwrap();
            assert!(efficiency > 0.9 && efficiency <= 1.0 + 1e-9, "{efficiency}");
            assert!(!r[col("movement_onset_s")].is_empty());
        }
        let stem = csv.file_stem().unwrap().to_string_lossy().into_owned();
        let log = events(&data.join(format!("{stem}_events.jsonl")));
        let onsets = |screen: &str| {
            log.iter()
                .filter(|e| e["event"] == "screen_onset" && e["screen"] == screen)
                .count()
        };
        assert_eq!(onsets("consent"), 1);
        assert_eq!(onsets("preview"), 22, "every trial's target is previewed");
        assert_eq!(onsets("feedback"), 2);
        // Breaks after main trials 6, 12 and 18 of 20 (not after the last).
        assert_eq!(onsets("break"), 3);
        assert_eq!(log.iter().filter(|e| e["event"] == "break_end").count(), 3);
        assert_eq!(onsets("end"), 1);
        assert!(data.join(format!("{stem}_cursor.tsv.gz")).is_file());
    }
    // The pilot's report goes where `analyze` puts reports.
    let pilot_report = dir
        .path()
        .join("analysis/texture-search/pilot-thesis-seed-20050520/report.json");
    assert!(pilot_report.is_file(), "{pilot}");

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
    // Practice trials are not data: 5 subjects × 20 main layouts.
    assert_eq!(report["n_trials"], 100);
    let terms: Vec<&str> = report["anova"]["terms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["term"].as_str().unwrap())
        .collect();
    assert_eq!(terms, ["subject", "layout", "condition"]);
    // Latin square over 20 layouts: 5 subjects see each condition 20 times.
    for c in report["conditions"].as_array().unwrap() {
        assert_eq!(c["n"], 20, "{c}");
    }
}
