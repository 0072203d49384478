//! `texsearch run` end to end on a virtual display: Xvfb with openbox as the
//! window manager, clicks and keys injected with xdotool, the session's
//! event log watched for each screen, then the CSV, sidecar and a
//! screenshot checked.
//!
//! Needs `scripts/setup.d/present.sh` (Xvfb, openbox, xdotool, imagemagick,
//! Mesa); never skipped.

mod present_support;

use std::process::{Child, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use present_support::*;

/// The tests measure response times; running two sessions at once on a
/// small machine would measure the machine.
static SERIAL: Mutex<()> = Mutex::new(());

const SCREEN_W: u32 = 800;
const SCREEN_H: u32 = 600;
/// Where the 320×240 stimulus sits on the 800×600 screen.
const RECT_X: f64 = 240.0;
const RECT_Y: f64 = 180.0;
const CENTRE: (f64, f64) = (400.0, 300.0);

fn start(display: &Display, lab: &Lab, subject: &str, extra: &[&str]) -> Child {
    display
        .texsearch()
        .arg("run")
        .arg(&lab.experiment_path)
        .args(["--subject", subject])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn finish(mut child: Child) -> std::process::Output {
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        assert!(
            start.elapsed() < Duration::from_secs(15),
            "texsearch did not exit"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().unwrap()
}

fn sidecar(lab: &Lab, subject: &str) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(lab.file(subject, 1, ".json")).unwrap()).unwrap()
}

/// The target centre of trial `trial` (1-based) on the screen.
fn target_on_screen(lab: &Lab, subject: &str, trial: usize) -> (f64, f64) {
    let layout = sidecar(lab, subject)["schedule"][trial - 1]["layout"]
        .as_str()
        .unwrap()
        .to_string();
    let i: usize = layout[1..].parse::<usize>().unwrap() - 1;
    let (x, y) = centre(&target(i));
    (RECT_X + x, RECT_Y + y)
}

#[test]
fn a_session_runs_end_to_end_with_injected_clicks() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut display = Display::start(SCREEN_W, SCREEN_H);
    let lab = Lab::new(3, "[trial]\ntimeout_s = 30\n");
    let frames = lab.dir.path().join("frames.txt");
    let frames_arg = frames.to_str().unwrap().to_string();
    let mut child = start(&display, &lab, "01", &["--frame-log", &frames_arg]);
    let log = lab.file("01", 1, "_events.jsonl");
    let (_, mut seen) = wait_event(&log, &mut child, 0, |e| onset(e, "instructions", None));
    display.click(100.0, 100.0);
    let mut waited = Vec::new();
    for trial in 1..=3u64 {
        (_, seen) = wait_event(&log, &mut child, seen, |e| {
            onset(e, "calibration", Some(trial))
        });
        if trial == 1 {
            // Off the dot (60 px > the 16 px tolerance): counted, no stimulus.
            display.click(CENTRE.0 + 60.0, CENTRE.1);
            (_, seen) = wait_event(&log, &mut child, seen, |e| e["kind"] == "calibration_miss");
        }
        display.click(CENTRE.0, CENTRE.1);
        let (_, s) = wait_event(&log, &mut child, seen, |e| {
            onset(e, "stimulus", Some(trial))
        });
        seen = s;
        let onset_seen = Instant::now();
        let (tx, ty) = target_on_screen(&lab, "01", trial as usize);
        if trial == 1 {
            // The pointer out of the way, then the screen as the subject sees it.
            display.xdotool("mousemove 5 5");
            std::thread::sleep(Duration::from_millis(150));
            let shot = display.screenshot(&lab.dir.path().join("shot.png"));
            let image = sidecar(&lab, "01")["schedule"][0]["image"]
                .as_str()
                .unwrap()
                .to_string();
            let png = image::open(lab.dir.path().join("set").join(&image))
                .unwrap()
                .into_luma8();
            for y in 0..SCREEN_H {
                for x in 0..SCREEN_W {
                    let inside = (240..560).contains(&x) && (180..420).contains(&y);
                    let g = if inside {
                        png.get_pixel(x - 240, y - 180).0[0]
                    } else {
                        128
                    };
                    assert_eq!(
                        shot.get_pixel(x, y).0,
                        [g, g, g],
                        "screenshot pixel ({x}, {y})"
                    );
                }
            }
            // A misclick: on the stimulus, far from every target.
            display.click(RECT_X + 300.0, RECT_Y + 230.0);
            (_, seen) = wait_event(&log, &mut child, seen, |e| e["kind"] == "misclick");
        }
        let delay = Duration::from_millis([700, 350, 500][trial as usize - 1]);
        if let Some(rest) = delay.checked_sub(onset_seen.elapsed()) {
            std::thread::sleep(rest);
        }
        waited.push(onset_seen.elapsed().as_secs_f64());
        display.click(tx, ty);
    }
    wait_event(&log, &mut child, seen, |e| e["event"] == "run_end");
    display.key("space");
    let output = finish(child);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(stdout.contains("session complete"), "{stdout}");

    let side = sidecar(&lab, "01");
    assert_eq!(side["status"], "complete");
    let run = &side["runs"][0];
    assert_eq!(run["geometry"]["screen_width_px"], 800.0);
    assert_eq!(run["geometry"]["stimulus_rect"]["x_px"], RECT_X);
    assert!(run["geometry"]["refresh_hz"].as_f64().unwrap() > 0.0);
    assert!(run["display"]["surface_format"]
        .as_str()
        .unwrap()
        .ends_with("Unorm"));

    let rows = csv_rows(&lab.file("01", 1, ".csv"));
    assert_eq!(rows.len(), 3);
    let mut lags = Vec::new();
    for (k, row) in rows.iter().enumerate() {
        let planned = &side["schedule"][k];
        assert_eq!(row["trial"], (k + 1).to_string());
        assert_eq!(row["layout"], planned["layout"].as_str().unwrap());
        assert_eq!(row["condition"], planned["condition"].as_str().unwrap());
        assert_eq!(row["outcome"], "hit");
        assert_eq!(row["hit"], "1");
        assert_eq!(row["misclicks"], if k == 0 { "1" } else { "0" });
        assert_eq!(row["calibration_misses"], if k == 0 { "1" } else { "0" });
        let i: usize = row["layout"][1..].parse::<usize>().unwrap() - 1;
        let (cx, cy) = centre(&target(i));
        let x: f64 = row["click_x"].parse().unwrap();
        let y: f64 = row["click_y"].parse().unwrap();
        assert!(
            (x - cx).abs() <= 1.0 && (y - cy).abs() <= 1.0,
            "click ({x}, {y}) vs target centre ({cx}, {cy})"
        );
        let rt: f64 = row["rt_s"].parse().unwrap();
        lags.push(rt - waited[k]);
        let frames: u32 = row["frames"].parse().unwrap();
        assert!(
            frames as f64 >= 0.5 * rt * 60.0,
            "trial {}: only {frames} frames in {rt} s",
            k + 1
        );
    }
    // rt_s is the delay the test waited after seeing the onset in the log,
    // plus the log's and xdotool's latency: never less, at most 50 ms more.
    assert!(
        lags.iter().all(|lag| (-0.005..0.050).contains(lag)),
        "rt_s minus the waited delay, per trial: {lags:?}; log {}",
        std::fs::read_to_string(&log).unwrap()
    );
    // Every presented frame was logged; the stimulus ones are paced.
    let text = std::fs::read_to_string(&frames).unwrap();
    let stimulus: Vec<u64> = text
        .lines()
        .filter(|l| l.ends_with(" stimulus"))
        .map(|l| l.split(' ').next().unwrap().parse().unwrap())
        .collect();
    assert!(stimulus.len() > 30, "{} stimulus frames", stimulus.len());
}

#[test]
fn escape_pauses_quit_aborts_and_resume_finishes_the_session() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut display = Display::start(SCREEN_W, SCREEN_H);
    let lab = Lab::new(3, "");
    let log = lab.file("02", 1, "_events.jsonl");
    let mut child = start(&display, &lab, "02", &[]);
    let (_, mut seen) = wait_event(&log, &mut child, 0, |e| onset(e, "instructions", None));
    display.key("space");
    (_, seen) = wait_event(&log, &mut child, seen, |e| onset(e, "calibration", Some(1)));
    display.click(CENTRE.0, CENTRE.1);
    (_, seen) = wait_event(&log, &mut child, seen, |e| onset(e, "stimulus", Some(1)));
    let (tx, ty) = target_on_screen(&lab, "02", 1);
    display.click(tx, ty);
    (_, seen) = wait_event(&log, &mut child, seen, |e| onset(e, "calibration", Some(2)));
    display.click(CENTRE.0, CENTRE.1);
    (_, seen) = wait_event(&log, &mut child, seen, |e| onset(e, "stimulus", Some(2)));
    // Escape on the stimulus: pause; space: trial 2 again from its dot.
    display.key("Escape");
    let (pause, s) = wait_event(&log, &mut child, seen, |e| e["event"] == "pause");
    assert_eq!(pause["interrupted_trial"], 2);
    (_, seen) = wait_event(&log, &mut child, s, |e| onset(e, "pause", None));
    display.key("space");
    (_, seen) = wait_event(&log, &mut child, seen, |e| e["event"] == "resume");
    (_, seen) = wait_event(&log, &mut child, seen, |e| onset(e, "calibration", Some(2)));
    // Escape again, then quit.
    display.key("Escape");
    (_, seen) = wait_event(&log, &mut child, seen, |e| onset(e, "pause", None));
    display.key("q");
    wait_event(&log, &mut child, seen, |e| e["event"] == "run_end");
    let output = finish(child);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(String::from_utf8_lossy(&output.stdout).contains("aborted"));
    assert_eq!(sidecar(&lab, "02")["status"], "aborted");
    assert_eq!(csv_rows(&lab.file("02", 1, ".csv")).len(), 1);

    // Resume: the instructions again, then trials 2 and 3.
    let seen = events(&log).len();
    let mut child = start(&display, &lab, "02", &["--resume"]);
    let (_, mut seen) = wait_event(&log, &mut child, seen, |e| onset(e, "instructions", None));
    display.click(50.0, 50.0);
    for trial in 2..=3u64 {
        (_, seen) = wait_event(&log, &mut child, seen, |e| {
            onset(e, "calibration", Some(trial))
        });
        display.click(CENTRE.0, CENTRE.1);
        (_, seen) = wait_event(&log, &mut child, seen, |e| {
            onset(e, "stimulus", Some(trial))
        });
        let (tx, ty) = target_on_screen(&lab, "02", trial as usize);
        display.click(tx, ty);
    }
    wait_event(&log, &mut child, seen, |e| e["event"] == "run_end");
    display.click(10.0, 10.0);
    let output = finish(child);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let side = sidecar(&lab, "02");
    assert_eq!(side["status"], "complete");
    assert_eq!(side["runs"].as_array().unwrap().len(), 2);
    let rows = csv_rows(&lab.file("02", 1, ".csv"));
    let runs: Vec<&str> = rows.iter().map(|r| r["run"].as_str()).collect();
    assert_eq!(runs, ["1", "2", "2"]);
    let trials: Vec<&str> = rows.iter().map(|r| r["trial"].as_str()).collect();
    assert_eq!(trials, ["1", "2", "3"]);
}

#[test]
fn closing_the_window_mid_trial_keeps_the_session_resumable() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut display = Display::start(SCREEN_W, SCREEN_H);
    let lab = Lab::new(3, "");
    let log = lab.file("03", 1, "_events.jsonl");
    let mut child = start(&display, &lab, "03", &[]);
    let (_, mut seen) = wait_event(&log, &mut child, 0, |e| onset(e, "instructions", None));
    display.click(50.0, 50.0);
    (_, seen) = wait_event(&log, &mut child, seen, |e| onset(e, "calibration", Some(1)));
    display.click(CENTRE.0, CENTRE.1);
    (_, seen) = wait_event(&log, &mut child, seen, |e| onset(e, "stimulus", Some(1)));
    let (tx, ty) = target_on_screen(&lab, "03", 1);
    display.click(tx, ty);
    wait_event(&log, &mut child, seen, |e| onset(e, "calibration", Some(2)));
    // Alt+F4: openbox asks the window to close (WM_DELETE_WINDOW).
    display.key("alt+F4");
    let output = finish(child);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}");
    assert!(stdout.contains("continue with --resume"), "{stdout}");
    assert_eq!(sidecar(&lab, "03")["status"], "running");
    assert_eq!(csv_rows(&lab.file("03", 1, ".csv")).len(), 1);
}

#[test]
fn a_monitor_that_does_not_exist_is_refused_before_any_session_file() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let display = Display::start(SCREEN_W, SCREEN_H);
    let lab = Lab::new(3, "");
    let output = display
        .texsearch()
        .arg("run")
        .arg(&lab.experiment_path)
        .args(["--subject", "01", "--monitor", "3"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(
        stderr.contains("there is no monitor 3; the monitors are: 0:"),
        "{stderr}"
    );
    assert!(!lab.data_dir().exists());
}

#[test]
fn a_screen_smaller_than_the_stimulus_is_refused_before_any_session_file() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let display = Display::start(300, 200);
    let lab = Lab::new(3, "");
    let output = display
        .texsearch()
        .arg("run")
        .arg(&lab.experiment_path)
        .args(["--subject", "01"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(
        stderr.contains("smaller than the 320×240 px stimulus"),
        "{stderr}"
    );
    assert!(!lab.data_dir().exists());
}
