//! The experiment's own target preview image (`[preview] image`): the
//! trial machine shows it once after the instructions, its onset is logged
//! like every screen's, the sidecar records its path and SHA-256, and a
//! session is not resumed with a different image.

mod experiment_support;

use experiment_support::{geometry, sha256, shows, target, Lab, Subject};
use texsearch::condition::Condition;
use texsearch::experiment::definition::{CalibrationSettings, PreviewShow, TrialSettings};
use texsearch::experiment::flow::FlowPlan;
use texsearch::experiment::session::{RunSetup, Session, SessionError, Sidecar};
use texsearch::experiment::trial::*;
use texsearch::experiment::SubjectId;

const MS: u64 = 1_000_000;

fn machine(flow: FlowPlan) -> TrialMachine {
    let trials = (0..2)
        .map(|i| PlannedTrial {
            trial: i + 1,
            practice: false,
            layout: format!("L{:02}", i + 1),
            condition: Condition::ORIGINAL,
            image: format!("L{:02}_Original.png", i + 1),
            target: target(i),
        })
        .collect();
    TrialMachine::new(
        CalibrationSettings::default(),
        TrialSettings::default(),
        geometry(),
        trials,
        0,
    )
    .with_flow(flow, false)
}

/// The screen shown after the instructions, and the log of its first frame.
fn preview_after_instructions(flow: FlowPlan) -> (Screen, Vec<Action>, TrialMachine) {
    let mut m = machine(flow);
    assert_eq!(shows(&m.start()), vec![Screen::Instructions]);
    m.handle(Event::FramePresented { t_ns: 10 * MS });
    let out = m.handle(Event::MouseClicked {
        x_px: 5.0,
        y_px: 5.0,
        t_ns: 500 * MS,
    });
    let shown = shows(&out);
    assert_eq!(shown.len(), 1, "{out:?}");
    let frame = m.handle(Event::FramePresented { t_ns: 520 * MS });
    (shown[0].clone(), frame, m)
}

#[test]
fn the_named_image_is_previewed_once_instead_of_a_layouts_target() {
    let flow = FlowPlan {
        preview: PreviewShow::Once,
        preview_image: Some("img/target.png".into()),
        ..FlowPlan::default()
    };
    let (screen, frame, mut m) = preview_after_instructions(flow);
    assert_eq!(
        screen,
        Screen::Preview {
            layout: None,
            image: Some("img/target.png".into()),
            trial: None,
        }
    );
    // Its onset is logged, and the log line names the image, not a layout.
    let onset = frame
        .iter()
        .find_map(|a| match a {
            Action::Log(entry @ LogEntry::ScreenOnset { t_ns, .. }) => Some((entry, *t_ns)),
            _ => None,
        })
        .expect("the preview's onset");
    assert_eq!(onset.1, 520 * MS);
    let line = serde_json::to_value(onset.0).unwrap();
    assert_eq!(line["screen"], "preview", "{line}");
    assert_eq!(line["image"], "img/target.png", "{line}");
    assert!(line.get("layout").is_none(), "{line}");
    // A click goes on to the first trial's dot; no preview before it.
    let next = shows(&m.handle(Event::MouseClicked {
        x_px: 5.0,
        y_px: 5.0,
        t_ns: 900 * MS,
    }));
    assert_eq!(next, vec![Screen::Calibration { trial: 1 }]);
}

#[test]
fn without_an_image_the_first_trials_target_is_previewed() {
    let flow = FlowPlan {
        preview: PreviewShow::Once,
        ..FlowPlan::default()
    };
    let (screen, _, _) = preview_after_instructions(flow);
    assert_eq!(
        screen,
        Screen::Preview {
            layout: Some("L01".into()),
            image: None,
            trial: None,
        }
    );
}

fn image_lab(grey: u8) -> Lab {
    let lab = Lab::new(
        3,
        "[preview]\nshow = \"once\"\nimage = \"pics/target.png\"\n",
    );
    write_target(&lab, grey);
    lab
}

fn write_target(lab: &Lab, grey: u8) {
    let dir = lab.dir.path().join("pics");
    std::fs::create_dir_all(&dir).unwrap();
    image::GrayImage::from_pixel(30, 20, image::Luma([grey]))
        .save(dir.join("target.png"))
        .unwrap();
}

fn setup(lab: &Lab) -> RunSetup {
    RunSetup::new(lab.data_dir(), geometry())
}

#[test]
fn the_sidecar_records_the_preview_images_path_and_sha256() {
    let lab = image_lab(90);
    let subject: SubjectId = "01".parse().unwrap();
    let mut session =
        Session::start(&lab.experiment(), &lab.stimuli(), &subject, 1, setup(&lab)).unwrap();
    let first = session.begin().unwrap();
    let actions = Subject::new().run(&mut session, first, |_| false);
    assert!(shows(&actions).contains(&Screen::Preview {
        layout: None,
        image: Some("pics/target.png".into()),
        trial: None,
    }));
    let paths = session.paths().clone();
    drop(session);
    let sidecar = Sidecar::read(&paths.sidecar).unwrap();
    let record = sidecar.preview_image.expect("the preview image record");
    let file = lab.dir.path().join("pics/target.png");
    assert_eq!(record.sha256, sha256(&std::fs::read(&file).unwrap()));
    assert_eq!(
        record.path.canonicalize().unwrap(),
        file.canonicalize().unwrap()
    );
    assert!(record.path.is_absolute(), "{}", record.path.display());
    // The event log has the preview's onset with the image's name.
    let log = std::fs::read_to_string(&paths.events).unwrap();
    let onsets: Vec<serde_json::Value> = log
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|e| e["event"] == "screen_onset" && e["screen"] == "preview")
        .collect();
    assert_eq!(onsets.len(), 1, "{log}");
    assert_eq!(onsets[0]["image"], "pics/target.png");
}

#[test]
fn a_session_is_not_resumed_with_a_changed_preview_image() {
    let lab = image_lab(90);
    let subject: SubjectId = "02".parse().unwrap();
    let session =
        Session::start(&lab.experiment(), &lab.stimuli(), &subject, 1, setup(&lab)).unwrap();
    drop(session);
    write_target(&lab, 91);
    let again = Session::resume(&lab.experiment(), &lab.stimuli(), &subject, 1, setup(&lab));
    match again {
        Err(SessionError::Changed { what, .. }) => {
            assert!(what.contains("preview image"), "{what}")
        }
        other => panic!("expected a changed preview image, got {other:?}"),
    }
    // With the original image back, it resumes.
    write_target(&lab, 90);
    assert!(Session::resume(&lab.experiment(), &lab.stimuli(), &subject, 1, setup(&lab)).is_ok());
}

#[test]
fn an_image_changed_after_the_experiment_was_read_is_not_shown() {
    let lab = image_lab(90);
    let experiment = lab.experiment();
    let image = experiment.preview_image.clone().unwrap();
    let shown = texsearch::present::images::named_preview_image(&image).unwrap();
    assert_eq!((shown.width_px, shown.height_px), (30, 20));
    assert!(shown.pixels.iter().all(|&g| g == 90));
    write_target(&lab, 200);
    let err = texsearch::present::images::named_preview_image(&image).unwrap_err();
    assert!(
        err.to_string()
            .contains("changed since the experiment was read"),
        "{err}"
    );
}

#[test]
fn a_pilot_runs_through_the_named_preview_with_no_questions_asked() {
    use texsearch::sim::observer::{ObserverKind, ObserverParams};
    use texsearch::sim::pilot::{run_pilot, PilotOptions};
    let lab = Lab::new(
        10,
        "[preview]\nshow = \"once\"\nimage = \"pics/target.png\"\n",
    );
    write_target(&lab, 60);
    let options = PilotOptions {
        subjects: 10,
        seed: Some(5),
        report_dir: Some(lab.dir.path().join("analysis")),
        ..PilotOptions::new(ObserverParams::new(ObserverKind::Thesis))
    };
    let pilot = run_pilot(&lab.experiment(), &lab.stimuli(), &options).unwrap();
    let want = sha256(&std::fs::read(lab.dir.path().join("pics/target.png")).unwrap());
    let mut sessions = 0;
    for entry in std::fs::read_dir(&pilot.data_dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "json") {
            let sidecar = Sidecar::read(&path).unwrap();
            assert!(sidecar.pilot);
            assert_eq!(sidecar.preview_image.unwrap().sha256, want);
            let events = std::fs::read_to_string(
                path.with_file_name(
                    path.file_name()
                        .unwrap()
                        .to_str()
                        .unwrap()
                        .replace(".json", "_events.jsonl"),
                ),
            )
            .unwrap();
            assert!(
                events.contains("\"screen\":\"preview\"") && events.contains("pics/target.png"),
                "{events}"
            );
            sessions += 1;
        }
    }
    assert_eq!(sessions, 10);
}
