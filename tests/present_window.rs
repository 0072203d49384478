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

/// These tests are about the trials; the target preview has its own tests
/// (tests/present_flow.rs).
const NO_PREVIEW: &str = "[preview]\nshow = \"none\"\n";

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
    wait_exit(&mut child);
    child.wait_with_output().unwrap()
}

#[test]
fn a_session_runs_end_to_end_with_injected_clicks() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut display = Display::start(SCREEN_W, SCREEN_H);
    let lab = Lab::new(3, "[preview]\nshow = \"none\"\n[trial]\ntimeout_s = 30\n");
    let frames = lab.dir.path().join("frames.txt");
    let frames_arg = frames.to_str().unwrap().to_string();
    let mut child = start(&display, &lab, "01", &["--frame-log", &frames_arg]);
    let log = lab.file("01", 1, "_events.jsonl");
    let (_, mut seen) = wait_event(&log, &mut child, 0, |e| onset(e, "instructions", None));
    // Space, again until the dot shows: input sent while the window
    // manager is still placing the new window is lost.
    (_, seen) = press_until(&mut display, "space", &log, &mut child, seen, |e| {
        onset(e, "calibration", Some(1))
    });
    let mut waited = Vec::new();
    for trial in 1..=3u64 {
        if trial > 1 {
            (_, seen) = wait_event(&log, &mut child, seen, |e| {
                onset(e, "calibration", Some(trial))
            });
        }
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
    let lab = Lab::new(3, NO_PREVIEW);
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
    let lab = Lab::new(3, NO_PREVIEW);
    let log = lab.file("03", 1, "_events.jsonl");
    let mut child = start(&display, &lab, "03", &[]);
    let (_, mut seen) = wait_event(&log, &mut child, 0, |e| onset(e, "instructions", None));
    (_, seen) = press_until(&mut display, "space", &log, &mut child, seen, |e| {
        onset(e, "calibration", Some(1))
    });
    display.click(CENTRE.0, CENTRE.1);
    (_, seen) = wait_event(&log, &mut child, seen, |e| onset(e, "stimulus", Some(1)));
    let (tx, ty) = target_on_screen(&lab, "03", 1);
    display.click(tx, ty);
    wait_event(&log, &mut child, seen, |e| onset(e, "calibration", Some(2)));
    // Alt+F4: openbox asks the window to close (WM_DELETE_WINDOW).
    display.key("alt+F4");
    let output = finish(child);
    let stderr = String::from_utf8_lossy(&output.stderr);
    // A session cut short is no success: the exit status says so, and the
    // message how to go on.
    assert!(!output.status.success(), "{stderr}");
    assert!(
        stderr.contains("the window was closed mid-session after 1 trials"),
        "{stderr}"
    );
    assert!(
        stderr.contains("--subject 03 --session 1 --resume"),
        "{stderr}"
    );
    assert_eq!(sidecar(&lab, "03")["status"], "running");
    assert_eq!(csv_rows(&lab.file("03", 1, ".csv")).len(), 1);
}

#[test]
fn a_monitor_that_does_not_exist_is_refused_before_any_session_file() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let display = Display::start(SCREEN_W, SCREEN_H);
    let lab = Lab::new(3, NO_PREVIEW);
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
    let lab = Lab::new(3, NO_PREVIEW);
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

/// Median of `values` (sorted in place).
fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// Timing figures for docs/present.md: onset latency (accepted calibration
/// click to the stimulus's first presented frame), frame intervals while
/// stimuli are up, and injected click to its line in the event log. Run
/// with `--nocapture` to see them; the bounds asserted are the issue's
/// targets, on medians, so a busy machine does not fail the suite.
#[test]
fn timing_onset_frame_intervals_and_click_latency() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut display = Display::start(SCREEN_W, SCREEN_H);
    let lab = Lab::new(10, NO_PREVIEW);
    let frames = lab.dir.path().join("frames.txt");
    let frames_arg = frames.to_str().unwrap().to_string();
    let mut child = start(&display, &lab, "04", &["--frame-log", &frames_arg]);
    let log = lab.file("04", 1, "_events.jsonl");
    let (_, mut seen) = wait_event(&log, &mut child, 0, |e| onset(e, "instructions", None));
    // Space, again until the dot shows: a key sent while the window
    // manager is still placing the new window is lost.
    press_until(&mut display, "space", &log, &mut child, seen, |e| {
        onset(e, "calibration", Some(1))
    });
    let mut click_to_log_s = Vec::new();
    for trial in 1..=10u64 {
        (_, seen) = wait_event(&log, &mut child, seen, |e| {
            onset(e, "calibration", Some(trial))
        });
        display.click(CENTRE.0, CENTRE.1);
        (_, seen) = wait_event(&log, &mut child, seen, |e| {
            onset(e, "stimulus", Some(trial))
        });
        std::thread::sleep(Duration::from_millis(300));
        let (tx, ty) = target_on_screen(&lab, "04", trial as usize);
        let sent = Instant::now();
        display.click(tx, ty);
        (_, seen) = wait_event(&log, &mut child, seen, |e| e["kind"] == "hit");
        click_to_log_s.push(sent.elapsed().as_secs_f64());
    }
    wait_event(&log, &mut child, seen, |e| e["event"] == "run_end");
    display.key("space");
    assert!(finish(child).status.success());

    let side = sidecar(&lab, "04");
    let refresh_hz = side["runs"][0]["geometry"]["refresh_hz"].as_f64().unwrap();
    let refresh_source = side["runs"][0]["display"]["refresh_hz_source"].clone();
    let period_s = 1.0 / refresh_hz;
    let all = events(&log);
    let mut onset_latency_s = Vec::new();
    let mut accepted = None;
    for e in &all {
        if e["kind"] == "calibration_hit" {
            accepted = e["t_ns"].as_u64();
        }
        if onset(e, "stimulus", None) {
            let click = accepted.take().unwrap();
            onset_latency_s.push((e["t_ns"].as_u64().unwrap() - click) as f64 * 1e-9);
        }
    }
    let text = std::fs::read_to_string(&frames).unwrap();
    let mut intervals_s = Vec::new();
    let mut last: Option<(u64, u64)> = None;
    for line in text.lines() {
        let mut f = line.split(' ');
        let t: u64 = f.next().unwrap().parse().unwrap();
        let generation: u64 = f.next().unwrap().parse().unwrap();
        if f.next() == Some("stimulus") {
            if let Some((t0, _)) = last.filter(|&(_, g)| g == generation) {
                intervals_s.push((t - t0) as f64 * 1e-9);
            }
            last = Some((t, generation));
        }
    }
    let n = intervals_s.len() as f64;
    let mean = intervals_s.iter().sum::<f64>() / n;
    let sd = (intervals_s.iter().map(|i| (i - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let long = intervals_s.iter().filter(|&&i| i > 1.5 * period_s).count();
    let max_interval = intervals_s.iter().copied().fold(0.0, f64::max);
    let max_onset = onset_latency_s.iter().copied().fold(0.0, f64::max);
    let max_click = click_to_log_s.iter().copied().fold(0.0, f64::max);
    let onset_median = median(&mut onset_latency_s);
    let interval_median = median(&mut intervals_s);
    let click_median = median(&mut click_to_log_s);
    println!(
        "refresh {refresh_hz} Hz ({refresh_source}); onset latency median {:.2} ms, max {:.2} ms (n = 10); \
         stimulus frame intervals n = {} mean {:.2} ms, median {:.2} ms, SD {:.3} ms, max {:.2} ms, {} over 1.5 periods; \
         injected click to event log median {:.2} ms, max {:.2} ms",
        onset_median * 1e3,
        max_onset * 1e3,
        intervals_s.len(),
        mean * 1e3,
        interval_median * 1e3,
        sd * 1e3,
        max_interval * 1e3,
        long,
        click_median * 1e3,
        max_click * 1e3,
    );
    assert!(
        onset_median <= period_s + 0.001,
        "onset latency median {onset_median} s"
    );
    assert!(
        (interval_median / period_s - texsearch::present::clock::PACING_FRACTION).abs() < 0.1,
        "median frame interval {interval_median} s at {refresh_hz} Hz"
    );
    assert!(click_median < 0.050, "click to log median {click_median} s");
}

#[test]
fn the_cursor_is_warped_to_the_dot_and_an_unanswered_trial_times_out() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut display = Display::start(SCREEN_W, SCREEN_H);
    let lab = Lab::new(
        3,
        "[preview]\nshow = \"none\"\n[calibration]\nwarp_cursor = true\n[trial]\ntimeout_s = 0.5\n",
    );
    let log = lab.file("05", 1, "_events.jsonl");
    let mut child = start(&display, &lab, "05", &[]);
    let (_, mut seen) = wait_event(&log, &mut child, 0, |e| onset(e, "instructions", None));
    (_, seen) = press_until(&mut display, "space", &log, &mut child, seen, |e| {
        onset(e, "calibration", Some(1))
    });
    wait_for(Duration::from_secs(5), "the cursor at the dot", || {
        let out = std::process::Command::new("xdotool")
            .arg("getmouselocation")
            .env("DISPLAY", &display.name)
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout).starts_with("x:400 y:300 ")
    });
    display.click(CENTRE.0, CENTRE.1);
    let (onset_event, s) = wait_event(&log, &mut child, seen, |e| onset(e, "stimulus", Some(1)));
    let (timeout, _) = wait_event(&log, &mut child, s, |e| e["event"] == "timeout");
    let waited_ns = timeout["t_ns"].as_u64().unwrap() - onset_event["t_ns"].as_u64().unwrap();
    assert_eq!(
        waited_ns, 500_000_000,
        "the timeout is exactly timeout_s after onset"
    );
    wait_event(&log, &mut child, s, |e| onset(e, "calibration", Some(2)));
    display.key("Escape");
    wait_event(&log, &mut child, s, |e| onset(e, "pause", None));
    display.key("q");
    assert!(finish(child).status.success());
    let rows = csv_rows(&lab.file("05", 1, ".csv"));
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0]["outcome"], "timeout");
    assert_eq!(rows[0]["hit"], "0");
    assert_eq!(rows[0]["rt_s"], "");
    let span_s =
        rows[0]["offset_s"].parse::<f64>().unwrap() - rows[0]["onset_s"].parse::<f64>().unwrap();
    assert!((span_s - 0.5).abs() < 1e-6, "offset − onset = {span_s} s");
}

#[test]
fn no_usable_gpu_adapter_is_refused_before_any_session_file() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let display = Display::start(SCREEN_W, SCREEN_H);
    let lab = Lab::new(3, NO_PREVIEW);
    // DirectX 12 is not built in on Linux: asking only for it leaves no adapter.
    let output = display
        .texsearch()
        .arg("run")
        .arg(&lab.experiment_path)
        .args(["--subject", "01"])
        .env("WGPU_BACKEND", "dx12")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(stderr.contains("no usable GPU adapter"), "{stderr}");
    assert!(!lab.data_dir().exists());
}
