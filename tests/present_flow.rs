//! The session flow of `texsearch run` end to end on a virtual display
//! (Xvfb + openbox, input injected with xdotool): consent, participant
//! information, target preview, practice with feedback, breaks, the end
//! screen's onset, the timing summary, cursor paths, one process per
//! session, and state that stays true on faults (an interrupted run, a
//! garbage event-log line, a full disk).
//!
//! Needs `scripts/setup.d/present.sh` (Xvfb, openbox, xdotool, imagemagick,
//! Mesa) and root (the full-disk test mounts a small tmpfs); never skipped.

mod present_support;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::Duration;

use present_support::*;

static SERIAL: Mutex<()> = Mutex::new(());

const CONSENT: &str = "Consent to take part.\n\nFirst paragraph of the conditions.\n\nSecond paragraph.\n\nThird paragraph.";

/// Four layouts: L04 for practice, L01–L03 the main trials; consent, one
/// participant field, a preview of the first trial's target, breaks after
/// every 2 main trials of at least 0.5 s.
const FLOW: &str = "layouts = [\"L01\", \"L02\", \"L03\"]\n\
    [trial]\ntimeout_s = 30\n\
    [consent]\ntext_file = \"consent.md\"\n\
    [preview]\nshow = \"once\"\n\
    [practice]\nlayouts = [\"L04\"]\nfeedback = true\n\
    [breaks]\nevery_trials = 2\nmin_s = 0.5\n\
    [participant]\nfields = [{ name = \"age\", kind = \"integer\", min = 18, max = 99, required = true, units = \"year\" }]\n\
    [dataset]\nauthors = [\"A. Tester\"]\n";

fn flow_lab() -> Lab {
    let lab = Lab::new(4, FLOW);
    std::fs::write(lab.dir.path().join("consent.md"), CONSENT).unwrap();
    lab
}

fn start(display: &Display, lab: &Lab, subject: &str, extra: &[&str]) -> Child {
    display
        .texsearch()
        .arg("run")
        .arg(&lab.experiment_path)
        .args(["--subject", subject])
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn finish(mut child: Child) -> (bool, String, String) {
    wait_exit(&mut child);
    let out = child.wait_with_output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Clicks the dot, waits for the stimulus, clicks the target.
fn do_trial(display: &mut Display, lab: &Lab, child: &mut Child, seen: usize, trial: u64) -> usize {
    let log = lab.file("01", 1, "_events.jsonl");
    let (_, seen) = wait_event(&log, child, seen, |e| onset(e, "calibration", Some(trial)));
    display.click(CENTRE.0, CENTRE.1);
    let (_, seen) = wait_event(&log, child, seen, |e| onset(e, "stimulus", Some(trial)));
    let (tx, ty) = target_on_screen(lab, "01", trial as usize);
    display.click(tx, ty);
    seen
}

fn gunzip(path: &Path) -> String {
    let mut text = String::new();
    flate2::read::MultiGzDecoder::new(std::fs::File::open(path).unwrap())
        .read_to_string(&mut text)
        .unwrap();
    text
}

#[test]
fn consent_preview_practice_feedback_breaks_and_the_end_in_one_session() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut display = Display::start(SCREEN_W, SCREEN_H);
    let lab = flow_lab();
    let log = lab.file("01", 1, "_events.jsonl");
    let mut child = start(&display, &lab, "01", &["--info", "age=34"]);

    // Consent: scrolled one paragraph on, then agreed. Nothing personal is
    // on disk before it.
    let (_, mut seen) = wait_event(&log, &mut child, 0, |e| {
        onset(e, "consent", None) && e["paragraph"] == 0
    });
    assert_eq!(sidecar(&lab, "01")["participant"], serde_json::json!({}));
    display.key("Down");
    (_, seen) = wait_event(&log, &mut child, seen, |e| {
        onset(e, "consent", None) && e["paragraph"] == 1
    });
    display.key("a");
    // Then the participant fields (from --info here, so given at once),
    // then the instructions.
    (_, seen) = wait_event(&log, &mut child, seen, |e| {
        e["event"] == "participant_fields"
    });
    (_, seen) = wait_event(&log, &mut child, seen, |e| onset(e, "instructions", None));
    let side = sidecar(&lab, "01");
    assert_eq!(side["participant"]["age"], 34);
    assert!(side["participant_given"].as_str().unwrap() >= side["consent"]["at"].as_str().unwrap());
    display.key("space");

    // The preview: the set's preview of the first trial's (the practice
    // layout L04) target, cut out of its Original, centred at 40% of the
    // height.
    (_, seen) = wait_event(&log, &mut child, seen, |e| {
        onset(e, "preview", None) && e["layout"] == "L04"
    });
    display.xdotool("mousemove 5 5");
    std::thread::sleep(Duration::from_millis(150));
    let shot = display.screenshot(&lab.dir.path().join("preview.png"));
    let original = image::open(lab.dir.path().join("set/L04_Original.png"))
        .unwrap()
        .into_luma8();
    // Layout 4's target is the square x 30..70, y 140..180; with an 8 px
    // margin the cut-out is 56 × 56 px, at x (800 − 56)/2 = 372, y 240 − 28 = 212.
    assert_eq!(PREVIEW_MARGIN_PX, 8);
    for dy in 0..56u32 {
        for dx in 0..56u32 {
            let (sx, sy) = (22 + dx, 132 + dy);
            let inside = (30..70).contains(&sx) && (140..180).contains(&sy);
            let g = if inside {
                original.get_pixel(sx, sy).0[0]
            } else {
                128
            };
            assert_eq!(
                shot.get_pixel(372 + dx, 212 + dy).0,
                [g, g, g],
                "preview pixel ({dx}, {dy})"
            );
        }
    }
    display.click(50.0, 50.0);

    // Practice trial 1, its feedback, then main trials 2 and 3, a break,
    // main trial 4, the end.
    seen = do_trial(&mut display, &lab, &mut child, seen, 1);
    let (feedback, s) = wait_event(&log, &mut child, seen, |e| onset(e, "feedback", None));
    assert!(
        feedback["text"].as_str().unwrap().starts_with("Found in "),
        "{feedback}"
    );
    display.key("space");
    seen = do_trial(&mut display, &lab, &mut child, s, 2);
    // The cursor moves along a path on trial 3's stimulus before the click.
    (_, seen) = wait_event(&log, &mut child, seen, |e| onset(e, "calibration", Some(3)));
    display.click(CENTRE.0, CENTRE.1);
    (_, seen) = wait_event(&log, &mut child, seen, |e| onset(e, "stimulus", Some(3)));
    let (tx, ty) = target_on_screen(&lab, "01", 3);
    for k in 1..=10 {
        let f = f64::from(k) / 10.0;
        display.xdotool(&format!(
            "mousemove {} {}",
            (CENTRE.0 + f * (tx - CENTRE.0)).round(),
            (CENTRE.1 + f * (ty - CENTRE.1) + 30.0 * (f * std::f64::consts::PI).sin()).round()
        ));
        std::thread::sleep(Duration::from_millis(20));
    }
    display.click(tx, ty);
    let (brk, s) = wait_event(&log, &mut child, seen, |e| onset(e, "break", None));
    assert_eq!(brk["after_trial"], 3, "a break after 2 main trials");
    // Too early (min_s = 0.5): ignored.
    display.key("space");
    std::thread::sleep(Duration::from_millis(700));
    display.key("space");
    let (end, s) = wait_event(&log, &mut child, s, |e| e["event"] == "break_end");
    let break_s = (end["t_ns"].as_u64().unwrap() - brk["t_ns"].as_u64().unwrap()) as f64 / 1e9;
    assert!(break_s >= 0.5, "{break_s}");
    seen = do_trial(&mut display, &lab, &mut child, s, 4);
    (_, seen) = wait_event(&log, &mut child, seen, |e| e["event"] == "run_end");
    // The end screen's onset is logged.
    wait_event(&log, &mut child, seen, |e| onset(e, "end", None));
    display.key("space");
    let (ok, stdout, stderr) = finish(child);
    assert!(ok, "{stdout}\n{stderr}");
    assert!(stdout.contains("session complete"), "{stdout}");
    // The timing summary, printed and in the sidecar.
    assert!(stdout.contains("refresh interval: mean"), "{stdout}");
    assert!(
        stdout.contains("stimulus onset after the calibration click: median"),
        "{stdout}"
    );
    assert!(stdout.contains("dropped frames:"), "{stdout}");

    let side = sidecar(&lab, "01");
    assert_eq!(side["status"], "complete");
    assert_eq!(side["consent"]["agreed"], true);
    assert_eq!(side["participant"]["age"], 34);
    assert_eq!(side["practice_trials"], 1);
    let timing = &side["runs"][0]["timing"];
    assert_eq!(timing["trials"], 4);
    let latency = timing["onset_latency_median_s"].as_f64().unwrap();
    assert!(latency > 0.0 && latency < 0.5, "{timing}");
    let mean = timing["refresh_interval_mean_s"].as_f64().unwrap();
    assert!((0.005..0.05).contains(&mean), "{timing}");

    let rows = csv_rows(&lab.file("01", 1, ".csv"));
    let practice: Vec<&str> = rows.iter().map(|r| r["practice"].as_str()).collect();
    assert_eq!(practice, ["1", "0", "0", "0"]);
    assert_eq!(rows[0]["layout"], "L04");
    assert!(rows.iter().all(|r| r["flags"].is_empty()));
    // Trial 3's detour: the path is longer than the straight line.
    let efficiency: f64 = rows[2]["path_efficiency"].parse().unwrap();
    let length: f64 = rows[2]["path_length_px"].parse().unwrap();
    assert!(efficiency < 0.99 && efficiency > 0.3, "{efficiency}");
    assert!(length > 50.0, "{length}");
    assert!(!rows[2]["movement_onset_s"].is_empty());

    // The cursor file: one valid gzip stream, a header, trial 3's moves in
    // stimulus pixels, times from its screen's onset.
    let cursor = gunzip(&lab.file("01", 1, "_cursor.tsv.gz"));
    let mut lines = cursor.lines();
    assert_eq!(lines.next(), Some("trial\tscreen\tt_s\tx_px\ty_px"));
    let samples: Vec<Vec<&str>> = lines.map(|l| l.split('\t').collect()).collect();
    let moves: Vec<&Vec<&str>> = samples
        .iter()
        .filter(|s| s[0] == "3" && s[1] == "stimulus")
        .collect();
    assert!(moves.len() >= 5, "{cursor}");
    let last: Vec<f64> = moves.last().unwrap()[2..]
        .iter()
        .map(|v| v.parse().unwrap())
        .collect();
    let (tx_s, ty_s) = (tx - RECT_X, ty - RECT_Y);
    assert!(
        (last[1] - tx_s).abs() <= 2.0 && (last[2] - ty_s).abs() <= 2.0,
        "{last:?}"
    );
    let times: Vec<f64> = moves.iter().map(|s| s[2].parse().unwrap()).collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]) && times[0] >= 0.0);

    // BIDS: practice left out, participants.tsv with age, the authors.
    let bids = lab.dir.path().join("bids");
    let export = texsearch()
        .args(["export", "bids"])
        .arg(lab.data_dir())
        .arg(&bids)
        .output()
        .unwrap();
    assert!(
        export.status.success(),
        "{}",
        String::from_utf8_lossy(&export.stderr)
    );
    let participants = std::fs::read_to_string(bids.join("participants.tsv")).unwrap();
    assert_eq!(participants, "participant_id\tage\nsub-01\t34\n");
    let described: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(bids.join("participants.json")).unwrap())
            .unwrap();
    assert_eq!(described["age"]["Units"], "year");
    let description: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(bids.join("dataset_description.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(description["Authors"][0], "A. Tester");
    let beh =
        std::fs::read_to_string(bids.join("sub-01/beh/sub-01_task-texturesearch_beh.tsv")).unwrap();
    assert_eq!(beh.lines().count(), 1 + 3, "the 3 main trials only:\n{beh}");
    let cursor_tsv = std::fs::read_to_string(
        bids.join("sub-01/beh/sub-01_task-texturesearch_acq-cursor_beh.tsv"),
    )
    .unwrap();
    assert!(
        cursor_tsv.lines().skip(1).all(|l| !l.starts_with("1\t")),
        "no practice samples"
    );
    assert!(cursor_tsv.lines().any(|l| l.starts_with("3\tstimulus\t")));
}

#[test]
fn declining_consent_ends_the_session_declined_with_no_trial() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let display = Display::start(SCREEN_W, SCREEN_H);
    let mut display = display;
    let lab = flow_lab();
    let log = lab.file("01", 1, "_events.jsonl");
    // No XDG_RUNTIME_DIR: texsearch makes its own, so no alarming line.
    let mut child = display
        .texsearch()
        .env_remove("XDG_RUNTIME_DIR")
        .arg("run")
        .arg(&lab.experiment_path)
        .args(["--subject", "01", "--info", "age=50"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_event(&log, &mut child, 0, |e| onset(e, "consent", None));
    // A click does nothing on the consent page; D declines.
    display.click(400.0, 300.0);
    display.key("d");
    let (ok, stdout, stderr) = finish(child);
    assert!(ok, "{stdout}\n{stderr}");
    assert!(stdout.contains("consent declined"), "{stdout}");
    assert!(!stderr.contains("XDG_RUNTIME_DIR"), "{stderr}");
    // Nothing is left but that it was declined: the sidecar (status, times,
    // the declined consent), the lock file and the subject number's line in
    // the data folder's ledger; no field value, although --info gave one,
    // no display, no event log, no trial file.
    let mut left: Vec<String> = std::fs::read_dir(lab.data_dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(
        left,
        [
            "sub-01_ses-1.json",
            "sub-01_ses-1.lock",
            "subjects.lock",
            "subjects.tsv"
        ]
    );
    // The ledger's line: the id, its number, that a lab subject holds it
    // under that id, and when — no field value.
    let ledger = std::fs::read_to_string(lab.data_dir().join("subjects.tsv")).unwrap();
    let lines: Vec<Vec<&str>> = ledger
        .lines()
        .skip(1)
        .map(|l| l.split('\t').collect())
        .collect();
    assert_eq!(lines.len(), 1, "{ledger}");
    assert_eq!(lines[0][..4], ["01", "1", "lab", "01"], "{ledger}");
    assert_eq!(lines[0].len(), 5, "{ledger}");
    let text = std::fs::read_to_string(lab.file("01", 1, ".json")).unwrap();
    let side = sidecar(&lab, "01");
    assert_eq!(side["status"], "declined");
    assert_eq!(side["consent"]["agreed"], false);
    assert!(side["ended"].is_string());
    assert_eq!(side["participant"], serde_json::json!({}));
    for personal in ["\"age\": 50", "adapter", "refresh_hz_source"] {
        assert!(!text.contains(personal), "{personal} in {text}");
    }
    // A declined session cannot be resumed.
    let out = display
        .texsearch()
        .arg("run")
        .arg(&lab.experiment_path)
        .args(["--subject", "01", "--resume"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("declined consent"));
}

#[test]
fn participant_information_is_validated_before_any_window_or_file() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let display = Display::start(SCREEN_W, SCREEN_H);
    let lab = flow_lab();
    for (info, says) in [
        (vec!["--info", "age=7"], "from 18 to 99"),
        (vec!["--info", "agee=30"], "no participant field \"agee\""),
        (vec![], "participant field age is required"),
    ] {
        let out = display
            .texsearch()
            .arg("run")
            .arg(&lab.experiment_path)
            .args(["--subject", "01"])
            .args(&info)
            .stdin(Stdio::null())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(stderr.contains(says), "{info:?}: {stderr}");
        assert!(!lab.data_dir().exists(), "no session file for {info:?}");
    }
}

/// A tmpfs of `size_kb` KiB mounted at a new folder; unmounted on drop.
struct SmallDisk {
    dir: tempfile::TempDir,
}

impl SmallDisk {
    fn mount(size_kb: u32) -> SmallDisk {
        let dir = tempfile::tempdir().unwrap();
        let status = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size_kb}k"), "tmpfs"])
            .arg(dir.path())
            .status()
            .unwrap();
        assert!(status.success(), "mounting a tmpfs needs root");
        SmallDisk { dir }
    }

    fn path(&self) -> PathBuf {
        self.dir.path().to_path_buf()
    }

    /// Fills the disk: a file grown until the write fails.
    fn fill(&self) {
        use std::io::Write;
        let mut f = std::fs::File::create(self.dir.path().join("filler")).unwrap();
        let block = vec![0u8; 4096];
        while f.write_all(&block).and_then(|()| f.sync_all()).is_ok() {}
        // Whatever partial page is left, take too.
        while f.write_all(&[0]).and_then(|()| f.sync_all()).is_ok() {}
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(self.dir.path()).status();
    }
}

#[test]
fn a_full_disk_while_the_sidecar_is_rewritten_leaves_the_old_one_and_no_temporary() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut display = Display::start(SCREEN_W, SCREEN_H);
    let disk = SmallDisk::mount(256);
    let data = disk.path().join("data");
    let lab = Lab::new(4, &format!("data = \"{}\"\n{FLOW}", data.display()));
    std::fs::write(lab.dir.path().join("consent.md"), CONSENT).unwrap();
    let log = data.join("sub-01_ses-1_events.jsonl");
    let sidecar_path = data.join("sub-01_ses-1.json");
    let mut child = start(&display, &lab, "01", &["--info", "age=40"]);
    wait_event(&log, &mut child, 0, |e| onset(e, "consent", None));
    let before = std::fs::read(&sidecar_path).unwrap();
    // Agreeing rewrites the sidecar (the consent answer); the disk is full.
    disk.fill();
    display.key("a");
    let (ok, stdout, stderr) = finish(child);
    assert!(!ok, "{stdout}");
    assert!(stderr.contains("No space left on device"), "{stderr}");
    assert_eq!(
        stderr.matches("os error 28").count(),
        1,
        "the OS error once: {stderr}"
    );
    assert_eq!(
        std::fs::read(&sidecar_path).unwrap(),
        before,
        "the old sidecar, intact"
    );
    let names: Vec<String> = std::fs::read_dir(&data)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains("tmp")), "{names:?}");
}

#[test]
fn one_process_per_session_a_killed_runs_lock_is_taken_over_and_its_run_marked_interrupted() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut display = Display::start(SCREEN_W, SCREEN_H);
    let lab = Lab::new(3, "[preview]\nshow = \"none\"\n");
    let log = lab.file("01", 1, "_events.jsonl");
    let mut first = start(&display, &lab, "01", &[]);
    let (_, mut seen) = wait_event(&log, &mut first, 0, |e| onset(e, "instructions", None));
    // Space, again until the dot shows: a key sent while the window
    // manager is still placing the new window is lost.
    press_until(&mut display, "space", &log, &mut first, seen, |e| {
        onset(e, "calibration", Some(1))
    });
    seen = do_trial(&mut display, &lab, &mut first, seen, 1);
    wait_event(&log, &mut first, seen, |e| onset(e, "calibration", Some(2)));

    // A second process on the same session is refused at once, naming the first.
    let second = display
        .texsearch()
        .arg("run")
        .arg(&lab.experiment_path)
        .args(["--subject", "01", "--resume"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success());
    assert!(
        stderr.contains("in use by another process")
            && stderr.contains(&format!("pid={}", first.id())),
        "{stderr}"
    );

    // kill -9: the lock is left behind for the OS to drop; a garbage line
    // lands at the end of the event log.
    let first_pid = first.id();
    first.kill().unwrap();
    first.wait().unwrap();
    {
        use std::io::Write;
        let mut f = std::fs::OpenOptions::new().append(true).open(&log).unwrap();
        f.write_all(b"\x00\x00garbage from a dying disk\n").unwrap();
    }
    let seen = events(&log).len();
    let mut again = start(&display, &lab, "01", &["--resume"]);
    let (_, mut seen) = wait_event(&log, &mut again, seen, |e| onset(e, "instructions", None));
    // Space, again until the dot shows: a key sent while the window
    // manager is still placing the new window is lost.
    press_until(&mut display, "space", &log, &mut again, seen, |e| {
        onset(e, "calibration", Some(2))
    });
    for trial in 2..=3 {
        seen = do_trial(&mut display, &lab, &mut again, seen, trial);
    }
    wait_event(&log, &mut again, seen, |e| e["event"] == "run_end");
    display.key("space");
    let (ok, stdout, stderr) = finish(again);
    assert!(ok, "{stdout}\n{stderr}");
    let side = sidecar(&lab, "01");
    assert_eq!(side["status"], "complete");
    assert_eq!(side["runs"][0]["status"], "interrupted");
    assert_eq!(side["runs"][1]["took_over_lock_of_pid"], first_pid);
    let repaired: Vec<String> = side["repaired"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_str().unwrap().to_string())
        .collect();
    assert_eq!(repaired.len(), 1, "{repaired:?}");
    let moved = std::fs::read(&repaired[0]).unwrap();
    assert_eq!(moved, b"\x00\x00garbage from a dying disk\n");
    // Every line left in the log is JSON.
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(text
        .lines()
        .all(|l| serde_json::from_str::<serde_json::Value>(l).is_ok()));
    let trials: Vec<String> = csv_rows(&lab.file("01", 1, ".csv"))
        .iter()
        .map(|r| r["trial"].clone())
        .collect();
    assert_eq!(trials, ["1", "2", "3"]);
}
