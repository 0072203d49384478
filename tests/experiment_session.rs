//! Session files: written trial by trial, never overwritten, resumed after a
//! crash with each trial exactly once, torn lines repaired without loss.

mod experiment_support;

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Command, Stdio};

use experiment_support::{read_csv, Lab, Subject};
use texsearch::experiment::session::{
    RunSetup, Session, SessionError, SessionPaths, Sidecar, COLUMNS,
};
use texsearch::experiment::trial::{Action, Event, Screen, SessionStatus};
use texsearch::experiment::{Assignment, SubjectId};

fn subject(id: &str) -> SubjectId {
    id.parse().unwrap()
}

fn setup(lab: &Lab) -> RunSetup {
    RunSetup::new(lab.data_dir(), experiment_support::geometry())
}

fn start(lab: &Lab, id: &str) -> Session {
    Session::start(
        &lab.experiment(),
        &lab.stimuli(),
        &subject(id),
        1,
        setup(lab),
    )
    .unwrap()
}

fn resume(lab: &Lab, id: &str) -> Result<Session, SessionError> {
    Session::resume(
        &lab.experiment(),
        &lab.stimuli(),
        &subject(id),
        1,
        setup(lab),
    )
}

fn events(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// Runs the session until the stimulus of `trial` is asked for; returns then.
fn run_until_stimulus(session: &mut Session, subject: &mut Subject, trial: usize) {
    let first = session.begin().unwrap();
    subject.run(
        session,
        first,
        |s| matches!(s, Screen::Stimulus { trial: t, .. } if *t == trial),
    );
}

fn run_to_end(session: &mut Session, subject: &mut Subject) -> Vec<Action> {
    let first = session.begin().unwrap();
    subject.run(session, first, |_| false)
}

fn trial_column(rows: &[Vec<String>]) -> Vec<usize> {
    rows.iter().map(|r| r[3].parse().unwrap()).collect()
}

#[test]
fn a_complete_session_writes_one_row_per_trial_a_sidecar_and_an_event_log() {
    let lab = Lab::new(5, "");
    let mut session = start(&lab, "07");
    let paths = session.paths().clone();
    let actions = run_to_end(&mut session, &mut Subject::new());
    assert!(actions.contains(&Action::Finish(SessionStatus::Complete)));

    let (header, rows) = read_csv(&paths.csv);
    assert_eq!(header, COLUMNS);
    assert_eq!(trial_column(&rows), vec![1, 2, 3, 4, 5]);
    let sidecar = Sidecar::read(&paths.sidecar).unwrap();
    assert_eq!(sidecar.status, SessionStatus::Complete);
    assert!(sidecar.ended.is_some());
    assert_eq!(sidecar.schedule.len(), 5);
    assert_eq!(sidecar.seed, 99);
    assert_eq!(sidecar.assignment, Assignment::LatinSquare);
    assert_eq!(
        sidecar.experiment.sha256,
        experiment_support::sha256(&std::fs::read(&lab.experiment_path).unwrap())
    );
    let manifest = std::fs::read(lab.dir.path().join("set/manifest.json")).unwrap();
    assert_eq!(
        sidecar.stimulus_set.manifest_sha256,
        experiment_support::sha256(&manifest)
    );
    for (row, entry) in rows.iter().zip(&sidecar.schedule) {
        assert_eq!(row[0], "07");
        assert_eq!(
            (row[4].as_str(), row[5].as_str()),
            (entry.layout.as_str(), entry.condition.name())
        );
        assert_eq!(row[6], entry.image);
        assert_eq!((row[7].as_str(), row[8].as_str()), ("hit", "1"));
        let rt_s: f64 = row[9].parse().unwrap();
        assert!((rt_s - 0.7).abs() < 1e-9, "{rt_s}");
        let calibration_rt_s: f64 = row[13].parse().unwrap();
        assert!((calibration_rt_s - 0.3).abs() < 1e-9);
    }
    let log = events(&paths.events);
    assert!(log.iter().all(|e| e["run"] == 1));
    let onsets = log.iter().filter(|e| e["event"] == "screen_onset").count();
    // Instructions, the target preview (shown once by default),
    // calibration and stimulus per trial, the end screen.
    assert_eq!(onsets, 1 + 1 + 2 * 5 + 1);
    let hits = log
        .iter()
        .filter(|e| e["event"] == "click" && e["kind"] == "hit")
        .count();
    assert_eq!(hits, 5);
    assert_eq!(log.first().unwrap()["event"], "run_start");
    assert!(log
        .iter()
        .any(|e| e["event"] == "run_end" && e["status"] == "complete"));
}

#[test]
fn an_existing_session_is_never_overwritten() {
    let lab = Lab::new(3, "");
    let mut session = start(&lab, "01");
    let paths = session.paths().clone();
    run_until_stimulus(&mut session, &mut Subject::new(), 2);
    drop(session);
    let before: Vec<Vec<u8>> = [&paths.csv, &paths.sidecar, &paths.events]
        .iter()
        .map(|p| std::fs::read(p).unwrap())
        .collect();
    let again = Session::start(
        &lab.experiment(),
        &lab.stimuli(),
        &subject("01"),
        1,
        setup(&lab),
    );
    assert!(
        matches!(again, Err(SessionError::Exists { .. })),
        "{again:?}"
    );
    let after: Vec<Vec<u8>> = [&paths.csv, &paths.sidecar, &paths.events]
        .iter()
        .map(|p| std::fs::read(p).unwrap())
        .collect();
    assert_eq!(before, after);
    // Any one of the three files is enough to refuse.
    let lone = SessionPaths::new(&lab.data_dir(), &subject("02"), 1);
    std::fs::write(&lone.events, b"{}\n").unwrap();
    let err = Session::start(
        &lab.experiment(),
        &lab.stimuli(),
        &subject("02"),
        1,
        setup(&lab),
    )
    .unwrap_err();
    assert!(err.to_string().contains("--resume"), "{err}");
    assert_eq!(std::fs::read(&lone.events).unwrap(), b"{}\n");
    assert!(!lone.csv.exists());
}

/// Not a test on its own: the child process that `a_session_killed_mid_trial_
/// and_resumed_records_each_trial_exactly_once` starts (with `--ignored
/// --exact`) and kills.
#[test]
#[ignore = "the child process of a_session_killed_mid_trial_and_resumed_records_each_trial_exactly_once"]
fn child_session_killed_by_the_parent_test() {
    let experiment = std::env::var("TEXSEARCH_TEST_CHILD_EXPERIMENT")
        .expect("started by the parent test, which sets TEXSEARCH_TEST_CHILD_EXPERIMENT");
    let experiment = texsearch::experiment::Experiment::read(experiment.as_ref()).unwrap();
    let stimuli = experiment.load_stimuli().unwrap();
    let setup = RunSetup::new(experiment.data_dir(), experiment_support::geometry());
    let mut session = Session::start(&experiment, &stimuli, &subject("03"), 1, setup).unwrap();
    let mut subject = Subject::new();
    run_until_stimulus(&mut session, &mut subject, 3);
    // Trial 3's stimulus is up; the subject misclicks, then the power goes.
    session
        .handle(Event::FramePresented { t_ns: subject.t_ns })
        .unwrap();
    session
        .handle(Event::MouseClicked {
            x_px: 1.0,
            y_px: 1.0,
            t_ns: subject.t_ns + 100_000_000,
        })
        .unwrap();
    println!("MID_TRIAL");
    std::io::stdout().flush().unwrap();
    std::thread::sleep(std::time::Duration::from_secs(60));
    panic!("the parent test should have killed this process");
}

#[test]
fn a_session_killed_mid_trial_and_resumed_records_each_trial_exactly_once() {
    let lab = Lab::new(5, "");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--ignored",
            "--exact",
            "child_session_killed_by_the_parent_test",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("TEXSEARCH_TEST_CHILD_EXPERIMENT", &lab.experiment_path)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = BufReader::new(child.stdout.take().unwrap());
    let reached = stdout
        .lines()
        .map_while(Result::ok)
        .any(|line| line.contains("MID_TRIAL"));
    assert!(reached, "the child never reached trial 3");
    // While the child runs the session, a resume is refused, naming it.
    let err = resume(&lab, "03").unwrap_err();
    assert!(
        matches!(err, SessionError::Locked { .. })
            && err.to_string().contains(&format!("pid={}", child.id())),
        "{err}"
    );
    // SIGKILL: the child cannot clean up; its lock is left to the OS.
    child.kill().unwrap();
    child.wait().unwrap();

    let paths = SessionPaths::new(&lab.data_dir(), &subject("03"), 1);
    let (_, rows) = read_csv(&paths.csv);
    assert_eq!(
        trial_column(&rows),
        vec![1, 2],
        "trials 1 and 2 were on disk before the kill"
    );
    let sidecar = Sidecar::read(&paths.sidecar).unwrap();
    assert_eq!(sidecar.status, SessionStatus::Running);

    let child_pid = child.id();
    let mut session = resume(&lab, "03").unwrap();
    assert_eq!(
        session.sidecar().runs[1].took_over_lock_of_pid,
        Some(child_pid),
        "the killed child's stale lock is taken over and recorded"
    );
    assert_eq!(session.run(), 2);
    assert_eq!(session.machine().current_trial().unwrap().trial, 3);
    let actions = run_to_end(&mut session, &mut Subject::new());
    assert!(actions.contains(&Action::Finish(SessionStatus::Complete)));

    let (_, rows) = read_csv(&paths.csv);
    assert_eq!(trial_column(&rows), vec![1, 2, 3, 4, 5]);
    let runs: Vec<&str> = rows.iter().map(|r| r[2].as_str()).collect();
    assert_eq!(runs, ["1", "1", "2", "2", "2"]);
    // The same schedule: each row's layout and condition are the sidecar's.
    let sidecar = Sidecar::read(&paths.sidecar).unwrap();
    for (row, entry) in rows.iter().zip(&sidecar.schedule) {
        assert_eq!(
            (row[4].as_str(), row[5].as_str()),
            (entry.layout.as_str(), entry.condition.name())
        );
    }
    assert_eq!(sidecar.status, SessionStatus::Complete);
    assert_eq!(sidecar.runs.len(), 2);
    assert_eq!(
        sidecar.runs[0].status,
        SessionStatus::Interrupted,
        "run 1 never ended cleanly: marked interrupted when run 2 resumed"
    );
    assert_eq!(sidecar.runs[1].first_trial, 3);
    // The killed run's misclick on trial 3 is still in the event log.
    let log = events(&paths.events);
    assert!(log
        .iter()
        .any(|e| e["run"] == 1 && e["kind"] == "misclick" && e["trial"] == 3));
    assert!(log
        .iter()
        .any(|e| e["run"] == 2 && e["event"] == "run_start"));
}

#[test]
fn a_torn_last_line_is_moved_aside_and_the_trial_run_again() {
    let lab = Lab::new(4, "");
    let mut session = start(&lab, "05");
    let paths = session.paths().clone();
    run_until_stimulus(&mut session, &mut Subject::new(), 3);
    drop(session);
    let torn_row = b"05,1,1,3,L0";
    let torn_event = br#"{"event":"cli"#;
    std::fs::OpenOptions::new()
        .append(true)
        .open(&paths.csv)
        .unwrap()
        .write_all(torn_row)
        .unwrap();
    std::fs::OpenOptions::new()
        .append(true)
        .open(&paths.events)
        .unwrap()
        .write_all(torn_event)
        .unwrap();

    let mut session = resume(&lab, "05").unwrap();
    let csv_side = format!("{}.torn-1", paths.csv.display());
    let events_side = format!("{}.torn-1", paths.events.display());
    assert_eq!(std::fs::read(&csv_side).unwrap(), torn_row);
    assert_eq!(std::fs::read(&events_side).unwrap(), torn_event);
    assert!(session
        .sidecar()
        .repaired
        .iter()
        .any(|p| p.to_string_lossy() == csv_side));
    assert!(std::fs::read(&paths.csv).unwrap().ends_with(b"\n"));
    run_to_end(&mut session, &mut Subject::new());
    let (_, rows) = read_csv(&paths.csv);
    assert_eq!(trial_column(&rows), vec![1, 2, 3, 4]);
    // Every event line parses again.
    assert!(events(&paths.events).len() > 10);
}

#[test]
fn a_second_tear_gets_its_own_side_file() {
    let lab = Lab::new(3, "");
    let mut session = start(&lab, "06");
    let paths = session.paths().clone();
    run_until_stimulus(&mut session, &mut Subject::new(), 2);
    drop(session);
    for (k, torn) in [b"first".as_slice(), b"second".as_slice()]
        .iter()
        .enumerate()
    {
        std::fs::OpenOptions::new()
            .append(true)
            .open(&paths.csv)
            .unwrap()
            .write_all(torn)
            .unwrap();
        drop(resume(&lab, "06").unwrap());
        let side = format!("{}.torn-{}", paths.csv.display(), k + 1);
        assert_eq!(std::fs::read(side).unwrap(), *torn);
    }
}

#[test]
fn resume_refuses_a_changed_experiment_or_stimulus_set() {
    let lab = Lab::new(3, "");
    let mut session = start(&lab, "08");
    run_until_stimulus(&mut session, &mut Subject::new(), 2);
    drop(session);
    let original = std::fs::read(&lab.experiment_path).unwrap();
    let mut changed = original.clone();
    changed.extend_from_slice(b"# an innocent-looking comment\n");
    std::fs::write(&lab.experiment_path, &changed).unwrap();
    let err = resume(&lab, "08").unwrap_err();
    assert!(matches!(err, SessionError::Changed { .. }), "{err}");
    assert!(err.to_string().contains("experiment file"), "{err}");
    std::fs::write(&lab.experiment_path, &original).unwrap();

    let manifest_path = lab.dir.path().join("set/manifest.json");
    let manifest = std::fs::read(&manifest_path).unwrap();
    std::fs::write(&manifest_path, [manifest.as_slice(), b"\n"].concat()).unwrap();
    let err = resume(&lab, "08").unwrap_err();
    assert!(err.to_string().contains("stimulus manifest"), "{err}");
    std::fs::write(&manifest_path, &manifest).unwrap();
    assert!(resume(&lab, "08").is_ok());
}

#[test]
fn resume_refuses_a_complete_or_absent_session() {
    let lab = Lab::new(2, "");
    let mut session = start(&lab, "09");
    run_to_end(&mut session, &mut Subject::new());
    drop(session);
    assert!(matches!(
        resume(&lab, "09"),
        Err(SessionError::AlreadyComplete { .. })
    ));
    assert!(matches!(
        resume(&lab, "10"),
        Err(SessionError::NothingToResume { .. })
    ));
}

#[test]
fn quitting_marks_the_session_aborted_and_it_can_be_resumed() {
    let lab = Lab::new(3, "");
    let mut session = start(&lab, "11");
    let paths = session.paths().clone();
    let mut s = Subject::new();
    run_until_stimulus(&mut session, &mut s, 2);
    session
        .handle(Event::KeyPressed {
            key: texsearch::experiment::trial::Key::Escape,
            t_ns: s.t_ns,
        })
        .unwrap();
    let a = session
        .handle(Event::KeyPressed {
            key: texsearch::experiment::trial::Key::Quit,
            t_ns: s.t_ns + 1,
        })
        .unwrap();
    assert!(a.contains(&Action::Finish(SessionStatus::Aborted)));
    let sidecar = Sidecar::read(&paths.sidecar).unwrap();
    assert_eq!(sidecar.status, SessionStatus::Aborted);
    assert_eq!(trial_column(&read_csv(&paths.csv).1), vec![1]);
    drop(session);
    let mut session = resume(&lab, "11").unwrap();
    run_to_end(&mut session, &mut Subject::new());
    assert_eq!(trial_column(&read_csv(&paths.csv).1), vec![1, 2, 3]);
    assert_eq!(
        Sidecar::read(&paths.sidecar).unwrap().status,
        SessionStatus::Complete
    );
}

#[test]
fn pilot_sessions_are_marked_and_go_where_they_are_sent() {
    let lab = Lab::new(2, "");
    let pilot_dir = lab.dir.path().join("pilot");
    let mut setup = setup(&lab);
    setup.data_dir = pilot_dir.clone();
    setup.pilot = true;
    let session =
        Session::start(&lab.experiment(), &lab.stimuli(), &subject("1"), 1, setup).unwrap();
    assert!(session.paths().csv.starts_with(&pilot_dir));
    assert!(Sidecar::read(&session.paths().sidecar).unwrap().pilot);
    assert!(!lab.data_dir().exists());
}

#[test]
fn a_crash_before_the_first_row_leaves_a_session_that_resumes_from_trial_1() {
    let lab = Lab::new(2, "");
    let session = start(&lab, "12");
    let paths = session.paths().clone();
    drop(session);
    // As if the program died between creating the sidecar and the CSV.
    std::fs::remove_file(&paths.csv).unwrap();
    std::fs::remove_file(&paths.events).unwrap();
    let again = Session::start(
        &lab.experiment(),
        &lab.stimuli(),
        &subject("12"),
        1,
        setup(&lab),
    );
    assert!(matches!(again, Err(SessionError::Exists { .. })));
    let mut session = resume(&lab, "12").unwrap();
    assert_eq!(session.machine().current_trial().unwrap().trial, 1);
    run_to_end(&mut session, &mut Subject::new());
    let (header, rows) = read_csv(&paths.csv);
    assert_eq!(header, COLUMNS);
    assert_eq!(trial_column(&rows), vec![1, 2]);
}

fn gzip(text: &str) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(text.as_bytes()).unwrap();
    e.finish().unwrap()
}

#[test]
fn the_cursor_file_is_cut_back_to_the_recorded_trials_and_the_rest_kept_aside() {
    use std::io::Read;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sub-01_ses-1_cursor.tsv.gz");
    let header = gzip("trial\tscreen\tt_s\tx_px\ty_px\n");
    let one = gzip("1\tstimulus\t0.100000\t10.00\t20.00\n");
    let two = gzip("2\tstimulus\t0.200000\t30.00\t40.00\n");
    let torn = &gzip("3\tstimulus\t0.3\t1\t2\n")[..12];
    let bytes = [header.clone(), one.clone(), two.clone(), torn.to_vec()].concat();
    std::fs::write(&path, &bytes).unwrap();
    // Trial 1 is in the CSV; trial 2's row never reached the disk.
    let side = texsearch::experiment::session::repair_cursor_file(&path, 1)
        .unwrap()
        .expect("something was cut");
    assert_eq!(std::fs::read(&path).unwrap(), [header, one].concat());
    assert_eq!(
        std::fs::read(&side).unwrap(),
        [two, torn.to_vec()].concat(),
        "nothing is lost"
    );
    let mut text = String::new();
    flate2::read::MultiGzDecoder::new(std::fs::File::open(&path).unwrap())
        .read_to_string(&mut text)
        .unwrap();
    assert_eq!(
        text,
        "trial\tscreen\tt_s\tx_px\ty_px\n1\tstimulus\t0.100000\t10.00\t20.00\n"
    );
    // A whole file is left alone.
    assert_eq!(
        texsearch::experiment::session::repair_cursor_file(&path, 1).unwrap(),
        None
    );
}

#[test]
fn a_resumed_session_knows_practice_was_finished_and_skips_consent_once_given() {
    let lab = Lab::new(
        5,
        "layouts = [\"L01\", \"L02\", \"L03\"]\n[consent]\ntext_file = \"consent.txt\"\n[practice]\nlayouts = [\"L04\", \"L05\"]\nfeedback = false\n",
    );
    std::fs::write(lab.dir.path().join("consent.txt"), "Agree?\n").unwrap();
    let mut session = start(&lab, "21");
    let paths = session.paths().clone();
    let mut s = Subject::new();
    // Consent given; both practice trials and main trial 3 done; the
    // program dies on trial 4.
    run_until_stimulus(&mut session, &mut s, 4);
    drop(session);
    let (_, rows) = read_csv(&paths.csv);
    let practice: Vec<&str> = rows.iter().map(|r| r[20].as_str()).collect();
    assert_eq!(practice, ["1", "1", "0"]);
    let sidecar = Sidecar::read(&paths.sidecar).unwrap();
    assert_eq!(sidecar.practice_trials, 2);
    assert!(sidecar.consent.as_ref().unwrap().agreed);

    let mut session = resume(&lab, "21").unwrap();
    let first = session.begin().unwrap();
    // No consent page again: the instructions, then main trial 4.
    assert!(
        first.contains(&Action::Show(Screen::Instructions)),
        "{first:?}"
    );
    let next = session.machine().current_trial().unwrap();
    assert_eq!((next.trial, next.practice), (4, false));
    let log = events(&paths.events);
    let start = log
        .iter()
        .rev()
        .find(|e| e["event"] == "run_start")
        .unwrap();
    assert_eq!(start["practice_done"], true);
    assert_eq!(start["first_trial"], 4);
}

const CONSENT_AND_FIELDS: &str = "[consent]\ntext_file = \"consent.txt\"\n\
    [participant]\nfields = [\n\
    { name = \"age\", kind = \"integer\", min = 18, max = 99, required = true },\n\
    { name = \"handedness\", kind = \"choice\", levels = [\"right\", \"left\"], required = true },\n\
    ]\n";

fn lab_with_consent_and_fields() -> Lab {
    let lab = Lab::new(3, CONSENT_AND_FIELDS);
    std::fs::write(
        lab.dir.path().join("consent.txt"),
        "You may stop at any time.\n",
    )
    .unwrap();
    lab
}

fn values(age: i64, hand: &str) -> texsearch::experiment::participant::ParticipantInfo {
    use texsearch::experiment::participant::ParticipantValue;
    [
        ("age".to_string(), ParticipantValue::Integer(age)),
        (
            "handedness".to_string(),
            ParticipantValue::Text(hand.to_string()),
        ),
    ]
    .into_iter()
    .collect()
}

/// Every file in `dir` with its bytes, by name.
fn folder(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect()
}

#[test]
fn the_participant_fields_are_asked_after_consent_and_stored_only_then() {
    let lab = lab_with_consent_and_fields();
    let mut session = start(&lab, "31");
    let paths = session.paths().clone();
    let first = session.begin().unwrap();
    assert!(first.contains(&Action::Show(Screen::Consent { paragraph: 0 })));
    // Nothing personal on disk before consent: the sidecar has no values.
    assert!(Sidecar::read(&paths.sidecar)
        .unwrap()
        .participant
        .is_empty());
    session
        .handle(Event::FramePresented { t_ns: 1_000 })
        .unwrap();
    // Values handed over before the fields screen are not taken.
    assert!(session
        .give_participant(values(30, "left"), 2_000)
        .unwrap()
        .is_empty());
    let agreed = session
        .handle(Event::KeyPressed {
            key: texsearch::experiment::trial::Key::Agree,
            t_ns: 3_000,
        })
        .unwrap();
    assert!(
        agreed.contains(&Action::Show(Screen::ParticipantFields)),
        "{agreed:?}"
    );
    assert!(session.awaits_participant());
    let sidecar = Sidecar::read(&paths.sidecar).unwrap();
    assert!(sidecar.consent.as_ref().unwrap().agreed);
    assert!(sidecar.participant.is_empty() && sidecar.participant_given.is_none());

    // A value out of range is refused, naming the field; nothing is stored.
    let err = session
        .give_participant(values(12, "left"), 4_000)
        .unwrap_err();
    assert!(err.to_string().contains("age"), "{err}");
    assert!(Sidecar::read(&paths.sidecar)
        .unwrap()
        .participant
        .is_empty());
    assert!(session.awaits_participant());

    let given = session.give_participant(values(30, "left"), 5_000).unwrap();
    assert!(
        given.contains(&Action::Show(Screen::Instructions)),
        "{given:?}"
    );
    let sidecar = Sidecar::read(&paths.sidecar).unwrap();
    assert_eq!(sidecar.participant, values(30, "left"));
    assert!(sidecar.participant_given.is_some());
    // The sidecar was replaced whole: no temporary file beside it.
    let names: Vec<String> = folder(paths.sidecar.parent().unwrap())
        .into_keys()
        .collect();
    assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");
    // The log says when, never what.
    let log = std::fs::read_to_string(&paths.events).unwrap();
    let entry = log
        .lines()
        .find(|l| l.contains("\"participant_fields\"") && l.contains("\"event\""))
        .unwrap();
    assert!(entry.contains("5000") && !log.contains("left"), "{log}");
}

#[test]
fn a_resumed_session_asks_the_fields_only_when_they_were_never_given() {
    let lab = lab_with_consent_and_fields();
    let mut session = start(&lab, "32");
    let first = session.begin().unwrap();
    assert!(first.contains(&Action::Show(Screen::Consent { paragraph: 0 })));
    session
        .handle(Event::FramePresented { t_ns: 1_000 })
        .unwrap();
    session
        .handle(Event::KeyPressed {
            key: texsearch::experiment::trial::Key::Agree,
            t_ns: 2_000,
        })
        .unwrap();
    // The program dies while the fields are asked.
    drop(session);
    let mut session = resume(&lab, "32").unwrap();
    let first = session.begin().unwrap();
    assert_eq!(
        experiment_support::shows(&first),
        [Screen::ParticipantFields],
        "consent is not asked again, the fields are"
    );
    session
        .give_participant(values(40, "right"), 1_000)
        .unwrap();
    drop(session);
    let mut session = resume(&lab, "32").unwrap();
    let first = session.begin().unwrap();
    assert_eq!(experiment_support::shows(&first), [Screen::Instructions]);
    let paths = session.paths().clone();
    drop(session);
    assert_eq!(
        Sidecar::read(&paths.sidecar).unwrap().participant,
        values(40, "right")
    );
}

#[test]
fn without_a_consent_page_the_fields_come_first() {
    let lab = Lab::new(
        3,
        "[participant]\nfields = [{ name = \"age\", kind = \"integer\", required = true }]\n",
    );
    let mut session = start(&lab, "33");
    let first = session.begin().unwrap();
    assert_eq!(
        experiment_support::shows(&first),
        [Screen::ParticipantFields]
    );
    let mut s = Subject::new();
    s.participant = [(
        "age".to_string(),
        texsearch::experiment::participant::ParticipantValue::Integer(50),
    )]
    .into_iter()
    .collect();
    let actions = s.run(&mut session, first, |_| false);
    assert!(actions.contains(&Action::Finish(SessionStatus::Complete)));
    let sidecar = Sidecar::read(&session.paths().sidecar).unwrap();
    assert_eq!(sidecar.participant["age"].to_string(), "50");
}

#[test]
fn a_declined_session_leaves_only_that_it_was_declined() {
    let lab = lab_with_consent_and_fields();
    let data_dir = lab.data_dir();
    let mut session = start(&lab, "34");
    let paths = session.paths().clone();
    session.begin().unwrap();
    for (t_ns, event) in [
        (1_000, Event::FramePresented { t_ns: 1_000 }),
        (
            2_000,
            Event::MouseMoved {
                x_px: 5.0,
                y_px: 5.0,
                t_ns: 2_000,
            },
        ),
        (
            3_000,
            Event::MouseClicked {
                x_px: 5.0,
                y_px: 5.0,
                t_ns: 3_000,
            },
        ),
    ] {
        assert_eq!(event.t_ns(), t_ns);
        session.handle(event).unwrap();
    }
    let out = session
        .handle(Event::KeyPressed {
            key: texsearch::experiment::trial::Key::Decline,
            t_ns: 4_000,
        })
        .unwrap();
    assert!(out.contains(&Action::Finish(SessionStatus::Declined)));
    assert!(!out.contains(&Action::Show(Screen::ParticipantFields)));
    // The end screen's frame is not recorded anywhere either.
    session
        .handle(Event::FramePresented { t_ns: 5_000 })
        .unwrap();
    drop(session);

    let files = folder(&data_dir);
    let names: Vec<&str> = files.keys().map(String::as_str).collect();
    assert_eq!(
        names,
        ["sub-34_ses-1.json", "sub-34_ses-1.lock"],
        "only the sidecar and the lock file are left"
    );
    let lock = String::from_utf8(files["sub-34_ses-1.lock"].clone()).unwrap();
    assert!(lock.starts_with("pid="), "{lock}");
    let sidecar: serde_json::Value = serde_json::from_slice(&files["sub-34_ses-1.json"]).unwrap();
    assert_eq!(sidecar["status"], "declined");
    assert_eq!(sidecar["consent"]["agreed"], false);
    assert!(sidecar["ended"].is_string() && sidecar["started"].is_string());
    for emptied in ["schedule", "runs", "repaired"] {
        assert_eq!(sidecar[emptied], serde_json::json!([]), "{emptied}");
    }
    assert_eq!(sidecar["participant"], serde_json::json!({}));
    assert!(sidecar.get("participant_given").is_none());
    let text = String::from_utf8(files["sub-34_ses-1.json"].clone()).unwrap();
    // No run, so no geometry or display facts of the participant's screen.
    assert!(
        !text.contains("screen_width_px") && !text.contains("first_trial"),
        "{text}"
    );
    // Still known as declined: it cannot be resumed, nor started again.
    assert!(matches!(
        resume(&lab, "34"),
        Err(SessionError::Declined { .. })
    ));
    assert!(paths.sidecar.exists() && !paths.csv.exists() && !paths.events.exists());
}
