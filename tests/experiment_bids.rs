//! `texsearch export bids`: the dataset's layout and contents, and the
//! official BIDS validator's verdict on it.

mod bids_support;
mod experiment_support;

use std::path::Path;
use std::process::Command;

use bids_support::validate;
use experiment_support::{Lab, Subject};
use texsearch::experiment::bids::{export_bids, BidsError};
use texsearch::experiment::session::{RunSetup, Session};
use texsearch::experiment::trial::{Event, Key, Screen};

/// Runs `subjects` through session `session` of the lab's experiment; the
/// last one quits after its first trial.
fn collect(lab: &Lab, subjects: &[&str], session: u32, quit_last: bool) {
    for (i, id) in subjects.iter().enumerate() {
        let setup = RunSetup::new(lab.data_dir(), experiment_support::geometry());
        let mut s = Session::start(
            &lab.experiment(),
            &lab.stimuli(),
            &id.parse().unwrap(),
            session,
            setup,
        )
        .unwrap();
        let mut subject = Subject::new();
        subject.search_ns = 400_000_000 + 100_000_000 * i as u64;
        let first = s.begin().unwrap();
        if quit_last && i + 1 == subjects.len() {
            subject.run(&mut s, first, |screen| {
                matches!(screen, Screen::Stimulus { trial: 2, .. })
            });
            s.handle(Event::KeyPressed {
                key: Key::Escape,
                t_ns: subject.t_ns,
            })
            .unwrap();
            s.handle(Event::KeyPressed {
                key: Key::Quit,
                t_ns: subject.t_ns + 1,
            })
            .unwrap();
        } else {
            subject.run(&mut s, first, |_| false);
        }
    }
}

fn read_tsv(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.split('\t').map(String::from).collect())
        .collect()
}

#[test]
fn the_export_has_the_bids_layout_and_every_trial() {
    let lab = Lab::new(5, "");
    collect(&lab, &["01", "02", "03"], 1, true);
    let out = lab.dir.path().join("bids");
    let summary = export_bids(&lab.data_dir(), &out, &Default::default()).unwrap();
    assert_eq!(
        (summary.subjects, summary.sessions, summary.trials),
        (3, 3, 5 + 5 + 1)
    );

    let description: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("dataset_description.json")).unwrap())
            .unwrap();
    assert!(description["BIDSVersion"].is_string() && description["Name"].is_string());
    let participants = read_tsv(&out.join("participants.tsv"));
    assert_eq!(
        participants,
        [["participant_id"], ["sub-01"], ["sub-02"], ["sub-03"]]
    );

    let beh = out.join("sub-02/beh/sub-02_task-texturesearch_beh.tsv");
    let rows = read_tsv(&beh);
    let header = &rows[0];
    for column in [
        "response_time",
        "trial_type",
        "stim_file",
        "hit",
        "layout",
        "trial",
    ] {
        assert!(
            header.iter().any(|h| h == column),
            "{column} missing from {header:?}"
        );
    }
    assert_eq!(rows.len(), 1 + 5);
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    for row in &rows[1..] {
        let rt: f64 = row[col("response_time")].parse().unwrap();
        assert!((rt - 0.5).abs() < 1e-9, "subject 02 searched 0.5 s: {rt}");
        assert!(["Original", "Blurry", "Blurrier", "Sharp", "Sharper"]
            .contains(&row[col("trial_type")].as_str()));
        // stim_file is relative to the dataset's stimuli folder and exists there.
        let stim = out.join("stimuli").join(&row[col("stim_file")]);
        assert!(stim.exists(), "{}", stim.display());
    }
    let sidecar: serde_json::Value =
        serde_json::from_slice(&std::fs::read(beh.with_extension("json")).unwrap()).unwrap();
    for column in header {
        assert!(
            sidecar[column]["Description"].is_string(),
            "{column} undescribed"
        );
    }
    assert_eq!(sidecar["TaskName"], "texturesearch");
    // The sessions' display says nothing of a measured refresh rate.
    assert!(sidecar["StimulusPresentation"]
        .get("ScreenRefreshRate")
        .is_none());
    // The aborted subject's one trial is exported too.
    assert_eq!(
        read_tsv(&out.join("sub-03/beh/sub-03_task-texturesearch_beh.tsv")).len(),
        2
    );
}

#[test]
fn the_export_refuses_a_non_empty_folder_and_a_changed_image() {
    let lab = Lab::new(5, "");
    collect(&lab, &["01"], 1, false);
    let out = lab.dir.path().join("bids");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("keep.txt"), b"mine").unwrap();
    assert!(matches!(
        export_bids(&lab.data_dir(), &out, &Default::default()),
        Err(BidsError::OutputNotEmpty(_))
    ));
    assert_eq!(std::fs::read(out.join("keep.txt")).unwrap(), b"mine");
    let image = lab.dir.path().join("set/L01_Original.png");
    std::fs::write(&image, b"not the image that was shown").unwrap();
    let err = export_bids(
        &lab.data_dir(),
        &lab.dir.path().join("bids2"),
        &Default::default(),
    )
    .unwrap_err();
    assert!(matches!(err, BidsError::Stimulus { .. }), "{err}");
}

#[test]
fn the_export_passes_the_official_bids_validator_with_no_errors() {
    let lab = Lab::new(5, "");
    collect(&lab, &["01", "02"], 1, true);
    let out = lab.dir.path().join("bids");
    export_bids(&lab.data_dir(), &out, &Default::default()).unwrap();
    let (errors, warnings) = validate(&out);
    assert!(
        errors.is_empty(),
        "validator errors:\n{}",
        errors.join("\n")
    );
    eprintln!("validator warnings:\n{}", warnings.join("\n"));
}

#[test]
fn a_multi_session_export_passes_the_validator_with_no_errors() {
    let lab = Lab::new(5, "");
    collect(&lab, &["01", "02"], 1, false);
    collect(&lab, &["01"], 2, false);
    let out = lab.dir.path().join("bids");
    export_bids(&lab.data_dir(), &out, &Default::default()).unwrap();
    assert!(out
        .join("sub-01/ses-2/beh/sub-01_ses-2_task-texturesearch_beh.tsv")
        .exists());
    assert!(out
        .join("sub-02/ses-1/beh/sub-02_ses-1_task-texturesearch_beh.tsv")
        .exists());
    let (errors, _) = validate(&out);
    assert!(
        errors.is_empty(),
        "validator errors:\n{}",
        errors.join("\n")
    );
}

#[test]
fn the_validator_harness_reports_errors_in_a_broken_dataset() {
    // A negative control: if this fails, the zero-error checks above prove nothing.
    let lab = Lab::new(5, "");
    collect(&lab, &["01"], 1, false);
    let out = lab.dir.path().join("bids");
    export_bids(&lab.data_dir(), &out, &Default::default()).unwrap();
    let beh = out.join("sub-01/beh/sub-01_task-texturesearch_beh.tsv");
    let mut text = std::fs::read_to_string(&beh).unwrap();
    text.push_str("1\t2\n");
    std::fs::write(&beh, text).unwrap();
    std::fs::write(out.join("sub-01/beh/notes.txt"), b"not BIDS").unwrap();
    let (errors, _) = validate(&out);
    assert!(
        errors.iter().any(|e| e.contains("TSV_EQUAL_ROWS")),
        "{errors:?}"
    );
    assert!(
        errors.iter().any(|e| e.contains("NOT_INCLUDED")),
        "{errors:?}"
    );
}

#[test]
fn the_export_command_writes_the_dataset_and_fails_clearly_on_an_empty_folder() {
    let lab = Lab::new(5, "");
    collect(&lab, &["04"], 1, false);
    let out = lab.dir.path().join("bids");
    let run = |data: &Path, out: &Path| {
        Command::new(env!("CARGO_BIN_EXE_texsearch"))
            .args(["export", "bids"])
            .arg(data)
            .arg(out)
            .output()
            .unwrap()
    };
    let ok = run(&lab.data_dir(), &out);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("1 subjects, 1 sessions, 5 trials"));
    assert!(out
        .join("sub-04/beh/sub-04_task-texturesearch_beh.json")
        .exists());
    let empty = lab.dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let failed = run(&empty, &lab.dir.path().join("bids2"));
    assert!(!failed.status.success());
    assert!(String::from_utf8_lossy(&failed.stderr).contains("no session sidecars"));
}

/// One session of subject `id` with `display` as its display facts; a
/// participant with age `age` who declines when `decline`.
fn one_session(lab: &Lab, id: &str, display: serde_json::Value, age: i64, decline: bool) {
    let mut setup = RunSetup::new(lab.data_dir(), experiment_support::geometry());
    setup.display = display;
    let mut s = Session::start(
        &lab.experiment(),
        &lab.stimuli(),
        &id.parse().unwrap(),
        1,
        setup,
    )
    .unwrap();
    let first = s.begin().unwrap();
    if decline {
        s.handle(Event::FramePresented { t_ns: 1_000 }).unwrap();
        s.handle(Event::KeyPressed {
            key: Key::Decline,
            t_ns: 2_000,
        })
        .unwrap();
        return;
    }
    let mut subject = Subject::new();
    subject.search_ns = 300_000_000 + 10_000_000 * age as u64;
    subject.participant = [(
        "age".to_string(),
        texsearch::experiment::participant::ParticipantValue::Integer(age),
    )]
    .into_iter()
    .collect();
    subject.run(&mut s, first, |_| false);
}

#[test]
fn declined_sessions_are_left_out_and_the_refresh_rate_is_written_only_when_measured() {
    let lab = Lab::new(
        3,
        "[consent]\ntext_file = \"consent.txt\"\n\
         [participant]\nfields = [{ name = \"age\", kind = \"integer\", required = true }]\n",
    );
    std::fs::write(lab.dir.path().join("consent.txt"), "Agree?\n").unwrap();
    let monitor = serde_json::json!({"refresh_hz_source": "monitor", "refresh_hz": 60.0});
    let assumed = serde_json::json!({"refresh_hz_source": "assumed: the monitor reports none", "refresh_hz": 60.0});
    one_session(&lab, "01", monitor, 31, false);
    one_session(&lab, "02", assumed, 32, false);
    one_session(
        &lab,
        "03",
        serde_json::json!({"refresh_hz_source": "monitor"}),
        77,
        true,
    );
    let out = lab.dir.path().join("bids");
    let summary = export_bids(&lab.data_dir(), &out, &Default::default()).unwrap();
    assert_eq!((summary.subjects, summary.declined), (2, 1));
    let participants = read_tsv(&out.join("participants.tsv"));
    assert_eq!(
        participants,
        [
            ["participant_id", "age"],
            ["sub-01", "31"],
            ["sub-02", "32"]
        ],
        "the decliner is no participant"
    );
    assert!(!out.join("sub-03").exists());
    let presentation = |id: &str| -> serde_json::Value {
        let path = out.join(format!("sub-{id}/beh/sub-{id}_task-texturesearch_beh.json"));
        serde_json::from_slice::<serde_json::Value>(&std::fs::read(path).unwrap()).unwrap()
            ["StimulusPresentation"]
            .clone()
    };
    assert_eq!(
        presentation("01")["ScreenRefreshRate"],
        60.0,
        "the monitor's"
    );
    assert!(
        presentation("02").get("ScreenRefreshRate").is_none(),
        "an assumed 60 Hz is not written"
    );

    // The command says how many it left out; so does analyze.
    let export = Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .args(["export", "bids"])
        .arg(lab.data_dir())
        .arg(lab.dir.path().join("bids2"))
        .output()
        .unwrap();
    assert!(export.status.success());
    let said = String::from_utf8_lossy(&export.stdout);
    assert!(said.contains("1 declined sessions left out"), "{said}");
    // analyze: a folder of analysable trials (the ANOVA fixture) with the
    // declined session's sidecar beside them.
    let folder = lab.dir.path().join("to-analyze");
    std::fs::create_dir(&folder).unwrap();
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/anova/replicated.csv"),
        folder.join("replicated.csv"),
    )
    .unwrap();
    std::fs::copy(
        lab.data_dir().join("sub-03_ses-1.json"),
        folder.join("sub-03_ses-1.json"),
    )
    .unwrap();
    let analyze = Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .arg("analyze")
        .arg(&folder)
        .arg("--out")
        .arg(lab.dir.path().join("analysis"))
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&analyze.stdout).into_owned()
        + &String::from_utf8_lossy(&analyze.stderr);
    assert!(said.contains("1 declined session left out"), "{said}");
    assert!(analyze.status.success(), "{said}");
    let report = std::fs::read_to_string(lab.dir.path().join("analysis/report.md")).unwrap();
    assert!(report.contains("1 declined session left out"), "{report}");
}
