//! The lab window and the browser behave the same: one scripted sequence
//! of inputs — keys that do something and keys that do not, a calibration
//! miss, a practice trial with its feedback, a click on a break before its
//! `min_s` and one after, a pause with a click and a key it ignores — is
//! driven through `texsearch run` on a virtual display (Xvfb, xdotool) and
//! through `texsearch serve` in headless Chromium (WebDriver), on the same
//! experiment and stimulus set, and the two event logs must list the same
//! entries in the same order (screen onsets, clicks and what they meant,
//! keys, break end, pause and resume; not their times), and the two CSVs
//! the same trials with the same outcomes.
//!
//! The one input that differs in form is the pause: Escape in the lab,
//! leaving fullscreen in the browser (where Escape is the browser's own
//! way out of fullscreen, and leaving it pauses).
//!
//! Needs `scripts/setup.d/present.sh` and `scripts/setup.d/chromium.sh`;
//! never skipped.

// Both drivers' support modules build their sets with the one fake-set
// builder, so it is compiled into this test twice.
#![allow(clippy::duplicate_mod)]

mod online_support;
mod present_support;

use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use online_support::{Browser, Server, Study, BROWSER_LOCK};
use present_support::{events, wait_event, wait_exit, Display};
use serde_json::Value;

/// The experiment: one practice trial with feedback, two main trials with
/// a break between them that can be ended after 1.5 s.
const EXPERIMENT: &str = "[practice]\ncount = 1\nfeedback = true\n\n\
    [breaks]\nevery_trials = 1\nmin_s = 1.5\n";

/// The screen size of both: the Xvfb screen and the browser window.
const SCREEN: (u32, u32) = online_support::WINDOW_PX;

/// One input of the script.
#[derive(Debug, Clone, Copy)]
enum Input {
    /// A key: its xdotool name and its WebDriver character.
    Key(&'static str, char),
    /// A click at the screen centre (the calibration dot).
    Centre,
    /// A click 100 px right of the centre (off the dot, on no target).
    OffCentre,
    /// A click near the top left corner (on no button of a page).
    Corner,
    /// A click on the target of the stimulus shown.
    Target,
    /// Wait this long.
    Wait(u64),
    /// The pause: Escape in the lab, leaving fullscreen in the browser.
    Pause,
}

/// The script: each screen (as the browser names it) and the inputs made
/// once it is drawn.
const SCRIPT: &[(&str, &[Input])] = &[
    (
        "instructions",
        &[Input::Key("x", 'x'), Input::Key("space", ' ')],
    ),
    ("calibration-1", &[Input::OffCentre, Input::Centre]),
    ("stimulus-1", &[Input::Target]),
    ("feedback-1", &[Input::Key("x", 'x'), Input::OffCentre]),
    ("calibration-2", &[Input::Centre]),
    ("stimulus-2", &[Input::Target]),
    // A click before min_s is early; one after it ends the break.
    (
        "break-2",
        &[Input::Centre, Input::Wait(1_800), Input::Centre],
    ),
    ("calibration-3", &[Input::Pause]),
    // A click and another key do nothing on the pause; space goes on.
    (
        "pause",
        &[
            Input::Corner,
            Input::Key("x", 'x'),
            Input::Key("space", ' '),
        ],
    ),
    ("calibration-3", &[Input::Centre]),
    ("stimulus-3", &[Input::Target]),
];

/// A screen id of the browser (`kind` or `kind-number`) as a test of an
/// event log line.
fn is_onset(e: &Value, id: &str) -> bool {
    let (kind, number) = match id.split_once('-') {
        Some((k, n)) => (k, n.parse::<u64>().ok()),
        None => (id, None),
    };
    let field = if kind == "break" {
        "after_trial"
    } else {
        "trial"
    };
    e["event"] == "screen_onset" && e["screen"] == kind && number.is_none_or(|n| e[field] == n)
}

/// The target centre on the screen of the stimulus image `file` drawn
/// 1:1 at the centre of the screen.
fn target_on_screen(file: &str) -> (f64, f64) {
    let b = Study::target_of(file).bbox;
    let x0 = f64::from(SCREEN.0 - online_support::WIDTH_PX) / 2.0;
    let y0 = f64::from(SCREEN.1 - online_support::HEIGHT_PX) / 2.0;
    (x0 + (b.x0 + b.x1) / 2.0, y0 + (b.y0 + b.y1) / 2.0)
}

const CENTRE: (f64, f64) = (SCREEN.0 as f64 / 2.0, SCREEN.1 as f64 / 2.0);

/// The event log's entries of the trial machine, without times: what
/// must be the same in the lab and online.
fn entries(log: &[Value]) -> Vec<String> {
    log.iter()
        .filter_map(|e| {
            let event = e["event"].as_str()?;
            Some(match event {
                "screen_onset" => format!(
                    "onset {} {}",
                    e["screen"].as_str()?,
                    e.get("trial")
                        .or(e.get("after_trial"))
                        .unwrap_or(&Value::Null)
                ),
                "click" => format!("click {} trial {}", e["kind"].as_str()?, e["trial"]),
                "key" => format!("key {}", e["key"].as_str()?),
                "pause" => format!("pause trial {}", e["interrupted_trial"]),
                "break_end" => format!("break_end {}", e["after_trial"]),
                "timeout" | "resume" | "quit" | "consent" | "participant_fields" => {
                    event.to_string()
                }
                _ => return None,
            })
        })
        .collect()
}

/// The trials of a CSV: number, practice, outcome, hit.
fn trials(csv: &std::path::Path) -> Vec<String> {
    present_support::csv_rows(csv)
        .iter()
        .map(|r| {
            format!(
                "{} practice={} {} hit={}",
                r["trial"], r["practice"], r["outcome"], r["hit"]
            )
        })
        .collect()
}

fn run_in_the_lab(study: &Study) -> (Vec<Value>, Vec<String>) {
    let mut display = Display::start(SCREEN.0, SCREEN.1);
    let mut child: Child = display
        .texsearch()
        .arg("run")
        .arg(&study.experiment)
        .args(["--subject", "01"])
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let log = study.data_dir().join("sub-01_ses-1_events.jsonl");
    let mut seen = 0;
    for (screen, inputs) in SCRIPT {
        let (onset, s) = wait_event(&log, &mut child, seen, |e| is_onset(e, screen));
        seen = s;
        for input in *inputs {
            match *input {
                Input::Key(name, _) => display.key(name),
                Input::Centre => display.click(CENTRE.0, CENTRE.1),
                Input::OffCentre => display.click(CENTRE.0 + 100.0, CENTRE.1),
                Input::Corner => display.click(20.0, 20.0),
                Input::Target => {
                    let (x, y) = target_on_screen(onset["image"].as_str().unwrap());
                    display.click(x, y);
                }
                Input::Wait(ms) => std::thread::sleep(Duration::from_millis(ms)),
                Input::Pause => display.key("Escape"),
            }
            // One input at a time, each handled before the next.
            std::thread::sleep(Duration::from_millis(150));
        }
    }
    wait_event(&log, &mut child, seen, |e| e["event"] == "run_end");
    display.click(10.0, 10.0);
    wait_exit(&mut child);
    (events(&log), trials(&study.csv("01")))
}

async fn run_in_the_browser(study: &Study) -> (Vec<Value>, Vec<String>) {
    let server = Server::start(study, 0, 1);
    let (subject, token) = server.invitations[0].clone();
    let browser = Browser::launch().await;
    browser
        .open_and_start(&server.url(&format!("/s/{token}")))
        .await;
    // The canvas may be smaller than the window (headless Chromium's
    // fullscreen keeps some of the screen): the same inputs are at the
    // same places of the canvas.
    let (w, h) = browser.canvas().await;
    let centre = (f64::from(w) / 2.0, f64::from(h) / 2.0);
    for (screen, inputs) in SCRIPT {
        browser.wait_screen(screen).await;
        for input in *inputs {
            match *input {
                Input::Key(_, value) => browser.key(value).await,
                Input::Centre => browser.click_at(centre.0, centre.1).await,
                Input::OffCentre => browser.click_at(centre.0 + 100.0, centre.1).await,
                Input::Corner => browser.click_at(20.0, 20.0).await,
                Input::Target => {
                    let image = browser
                        .js("return window.texsearch.screen.view.image;")
                        .await;
                    let b = Study::target_of(image.as_str().unwrap()).bbox;
                    let (rx, ry, _, _) = browser.layout().await;
                    browser
                        .click_at(rx + (b.x0 + b.x1) / 2.0, ry + (b.y0 + b.y1) / 2.0)
                        .await;
                }
                Input::Wait(ms) => tokio::time::sleep(Duration::from_millis(ms)).await,
                Input::Pause => {
                    browser.js("document.exitFullscreen(); return null;").await;
                }
            }
            tokio::time::sleep(Duration::from_millis(150)).await;
        }
    }
    browser.wait_screen("end").await;
    // The page ends once the server has the end screen's first frame (its
    // onset, the log's last entry, as in the lab).
    browser
        .wait_until(
            "document.body.dataset.state === 'ended'",
            "the end",
            Duration::from_secs(15),
        )
        .await;
    let log = study
        .data_dir()
        .join(format!("sub-{subject}_ses-1_events.jsonl"));
    let deadline = Instant::now() + Duration::from_secs(10);
    while !events(&log)
        .iter()
        .any(|e| e["event"] == "screen_onset" && e["screen"] == "end")
    {
        assert!(Instant::now() < deadline, "the online session never ended");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    browser.close().await;
    drop(server);
    (events(&log), trials(&study.csv(&subject)))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_same_inputs_in_the_lab_window_and_the_browser_log_the_same_events() {
    let _one = BROWSER_LOCK.lock().await;
    let lab_study = Study::new(3, EXPERIMENT);
    let online_study = Study::new(3, EXPERIMENT);
    let (lab_log, lab_trials) = tokio::task::spawn_blocking(move || {
        let result = run_in_the_lab(&lab_study);
        drop(lab_study);
        result
    })
    .await
    .unwrap();
    let (online_log, online_trials) = run_in_the_browser(&online_study).await;
    let (lab, online) = (entries(&lab_log), entries(&online_log));
    assert_eq!(
        lab, online,
        "lab and online event logs differ\nlab:    {lab:#?}\nonline: {online:#?}"
    );
    assert_eq!(lab_trials, online_trials);
    // What the script was meant to show, so that two equally wrong drivers
    // cannot pass.
    let count = |what: &str| lab.iter().filter(|e| e.starts_with(what)).count();
    assert_eq!(count("key other"), 3, "{lab:#?}");
    assert_eq!(count("click calibration_miss trial 1"), 1, "{lab:#?}");
    assert_eq!(count("click early "), 1, "a click before min_s: {lab:#?}");
    assert_eq!(count("break_end 2"), 1, "{lab:#?}");
    assert_eq!(count("pause trial 3"), 1, "{lab:#?}");
    assert_eq!(count("click ignored "), 1, "a click on the pause: {lab:#?}");
    assert_eq!(count("resume"), 1, "{lab:#?}");
    assert_eq!(
        lab_trials,
        [
            "1 practice=1 hit hit=1",
            "2 practice=0 hit hit=1",
            "3 practice=0 hit hit=1"
        ]
    );
}
