//! The timing summary's dropped-frames warning end to end: `texsearch run`
//! on a virtual display (Xvfb + openbox, input from xdotool) is frozen
//! with SIGSTOP for 300 ms while a stimulus is up, as a machine too busy to
//! draw would freeze it. The trial's row counts the missed refreshes, the
//! sidecar's timing summary names the trial, and the summary printed at
//! the end ends with the warning line.
//!
//! Needs `scripts/setup.d/present.sh` (Xvfb, openbox, xdotool, Mesa);
//! never skipped.

mod present_support;

use std::process::{Command, Stdio};
use std::time::Duration;

use present_support::*;

fn signal(pid: u32, name: &str) {
    let status = Command::new("kill")
        .args([&format!("-{name}"), &pid.to_string()])
        .status()
        .unwrap();
    assert!(status.success(), "kill -{name} {pid}");
}

#[test]
fn a_frozen_stimulus_drops_frames_and_the_summary_warns() {
    let mut display = Display::start(800, 600);
    let lab = Lab::new(1, "[preview]\nshow = \"none\"\n");
    let mut child = display
        .texsearch()
        .arg("run")
        .arg(&lab.experiment_path)
        .args(["--subject", "07"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let log = lab.file("07", 1, "_events.jsonl");
    let (_, seen) = wait_event(&log, &mut child, 0, |e| onset(e, "instructions", None));
    let (_, seen) = press_until(&mut display, "space", &log, &mut child, seen, |e| {
        onset(e, "calibration", Some(1))
    });
    display.click(400.0, 300.0);
    let (_, seen) = wait_event(&log, &mut child, seen, |e| onset(e, "stimulus", Some(1)));
    std::thread::sleep(Duration::from_millis(100));
    signal(child.id(), "STOP");
    std::thread::sleep(Duration::from_millis(300));
    signal(child.id(), "CONT");
    std::thread::sleep(Duration::from_millis(200));
    // The stimulus (320×240) is centred on the 800×600 screen.
    let (x, y) = centre(&target(0));
    display.click(240.0 + x, 180.0 + y);
    let (_, _) = wait_event(&log, &mut child, seen, |e| e["event"] == "run_end");
    display.key("space");
    wait_exit(&mut child);
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let rows = csv_rows(&lab.file("07", 1, ".csv"));
    assert_eq!(rows.len(), 1);
    let dropped: u64 = rows[0]["dropped_frames"].parse().unwrap();
    // 300 ms frozen is 18 refreshes at 60 Hz; the pacing may have been
    // mid-period, and a loaded machine drops more, never fewer.
    assert!(dropped >= 12, "dropped_frames {dropped}");
    let max_interval_s: f64 = rows[0]["max_frame_interval_s"].parse().unwrap();
    assert!(
        max_interval_s >= 0.29,
        "max_frame_interval_s {max_interval_s}"
    );

    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(lab.file("07", 1, ".json")).unwrap())
            .unwrap();
    let timing = &side["runs"][0]["timing"];
    assert_eq!(timing["dropped_frames"], dropped, "{timing:#}");
    assert_eq!(timing["worst_trial"], 1, "{timing:#}");
    assert_eq!(timing["worst_trial_dropped_frames"], dropped, "{timing:#}");

    let summary: Vec<&str> = stdout
        .lines()
        .skip_while(|l| !l.starts_with("timing of this run:"))
        .collect();
    assert!(summary.len() > 2, "no timing summary: {stdout}");
    let last = summary.last().unwrap().trim();
    assert!(
        last.starts_with(&format!("warning: stimuli dropped {dropped} frames")),
        "the summary's last line: {last:?}\n{stdout}"
    );
}
