//! The real browser client (web/) in headless Chromium, driven through
//! WebDriver with real (trusted) clicks: a whole session of the shipped
//! experiment (consent, participant fields, target previews, practice with
//! feedback, a break), read by `texsearch analyze` and exported to BIDS
//! through the official validator; a screenshot of a stimulus against its
//! PNG; a reload and a server killed with SIGKILL mid-session; leaving
//! fullscreen pausing; a second tab refused; every page legible from its
//! screenshot; a study in German, its screens and the page's own words
//! (start, loading, connection notices, refusals, small screen); and no
//! Chromium left behind by a failing test.

mod online_support;

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use online_support::{
    column, processes_in_group, processes_naming, Browser, Server, Study, BROWSER_LOCK, WINDOW_PX,
};
use serde_json::Value;

fn sidecar(study: &Study, subject: &str) -> Value {
    serde_json::from_slice(
        &std::fs::read(study.data_dir().join(format!("sub-{subject}_ses-1.json"))).unwrap(),
    )
    .unwrap()
}

fn trials(study: &Study, subject: &str) -> Vec<String> {
    column(&study.csv(subject), "trial")
}

/// Opens the participant's link and waits for the start page.
async fn open_start_page(browser: &Browser, server: &Server, token: &str) {
    browser
        .client
        .goto(&server.url(&format!("/s/{token}")))
        .await
        .unwrap();
    browser
        .wait_until(
            "document.body.dataset.state === 'start'",
            "the start page",
            Duration::from_secs(15),
        )
        .await;
}

/// Fills the participant form with an age out of range and waits for the
/// refusal naming the field.
async fn give_age_12(browser: &Browser) {
    browser
        .fill_fields(&[("age", "12"), ("sex", "F"), ("handedness", "right")])
        .await;
    browser
        .wait_until(
            "!!document.getElementById('fields-error')",
            "the refusal of age 12",
            Duration::from_secs(15),
        )
        .await;
}

fn validator() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tools/bids-validator/node_modules/.bin/bids-validator")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_shipped_experiment_clicked_through_is_recorded_analysed_and_exports_to_valid_bids() {
    let _one = BROWSER_LOCK.lock().await;
    // 9 layouts: 2 practice trials and 7 main ones, a break after the 6th.
    let study = Study::shipped(9);
    let server = Server::start(&study, 0, 1);
    let browser = Browser::launch().await;
    let (subject, token) = server.invitations[0].clone();
    open_start_page(&browser, &server, &token).await;
    browser.click_element("#start-button").await;
    // Consent first, scrolled and agreed; nothing personal stored before it.
    browser.wait_screen("consent-0").await;
    assert_eq!(
        sidecar(&study, &subject)["participant"],
        serde_json::json!({})
    );
    browser
        .click_element("button[data-key='scroll_down']")
        .await;
    browser.wait_screen("consent-1").await;
    browser.click_element("button[data-key='agree']").await;
    // Then the fields: a wrong value is refused with the field named; then
    // the form again.
    give_age_12(&browser).await;
    let error = browser
        .js("return document.getElementById('fields-error').textContent;")
        .await;
    assert!(error.as_str().unwrap().starts_with("age"), "{error}");
    assert_eq!(
        sidecar(&study, &subject)["participant"],
        serde_json::json!({})
    );
    browser
        .fill_fields(&[("age", "23"), ("sex", "F"), ("handedness", "right")])
        .await;
    browser.wait_screen("instructions").await;
    browser.answer_until("end").await;
    browser
        .wait_until(
            "document.body.dataset.state === 'ended'",
            "the end",
            Duration::from_secs(15),
        )
        .await;
    browser.close().await;

    let csv = study.csv(&subject);
    let numbers: Vec<String> = (1..=9).map(|t| t.to_string()).collect();
    assert_eq!(trials(&study, &subject), numbers);
    assert_eq!(
        column(&csv, "practice"),
        ["1", "1", "0", "0", "0", "0", "0", "0", "0"]
    );
    assert!(column(&csv, "hit").iter().all(|h| h == "1"));
    assert!(
        column(&csv, "flags").iter().all(String::is_empty),
        "client and replay agreed"
    );
    for rt in column(&csv, "rt_s") {
        let rt: f64 = rt.parse().unwrap();
        assert!(rt > 0.0 && rt < 30.0, "rt_s {rt}");
    }
    // The pointer moved from the dot to the target: the path columns are
    // filled from the browser's pointer events, as from the lab's window.
    for length in column(&csv, "path_length_px") {
        let length: f64 = length.parse().unwrap();
        assert!(length > 10.0, "path_length_px {length}");
    }
    let cursor = std::fs::read(
        study
            .data_dir()
            .join(format!("sub-{subject}_ses-1_cursor.tsv.gz")),
    )
    .unwrap();
    let members = texsearch::experiment::session::cursor_members(&cursor);
    assert!(members.len() >= 2, "cursor file members: {}", members.len());
    let s = sidecar(&study, &subject);
    assert_eq!(s["status"], "complete");
    assert_eq!(s["consent"]["agreed"], true);
    assert_eq!(
        s["participant"],
        serde_json::json!({"age": 23, "sex": "F", "handedness": "right"})
    );
    let display = &s["runs"][0]["display"];
    assert_eq!(display["online"], true);
    assert!(
        display["user_agent"].as_str().unwrap().contains("Chrome"),
        "{display}"
    );
    assert_eq!(display["device_pixel_ratio"], 1.0);
    let hz = display["refresh_hz_estimate"].as_f64().unwrap();
    assert!((20.0..=250.0).contains(&hz), "refresh estimate {hz}");
    assert_eq!(
        s["runs"][0]["geometry"]["screen_width_px"],
        f64::from(WINDOW_PX.0),
        "the canvas spans the window"
    );
    // Every screen of the flow was shown, and the stimulus appeared on the
    // frame after the accepted calibration click: onset − click is at most
    // about one frame (plus scheduling).
    let log = std::fs::read_to_string(
        study
            .data_dir()
            .join(format!("sub-{subject}_ses-1_events.jsonl")),
    )
    .unwrap();
    let mut click_ns = None;
    let mut latencies_ms = Vec::new();
    let mut onsets = std::collections::BTreeMap::<String, usize>::new();
    let mut break_ends = 0;
    for line in log.lines() {
        let v: Value = serde_json::from_str(line).unwrap();
        if v["kind"] == "calibration_hit" {
            click_ns = v["t_ns"].as_u64();
        }
        if v["event"] == "break_end" {
            break_ends += 1;
        }
        if v["event"] == "screen_onset" {
            *onsets
                .entry(v["screen"].as_str().unwrap().into())
                .or_default() += 1;
            if v["screen"] == "stimulus" {
                let onset = v["t_ns"].as_u64().unwrap();
                latencies_ms.push((onset as f64 - click_ns.unwrap() as f64) / 1e6);
            }
        }
    }
    for (screen, n) in [
        ("consent", 2),
        ("instructions", 1),
        ("preview", 9),
        ("calibration", 9),
        ("stimulus", 9),
        ("feedback", 2),
        ("break", 1),
        ("end", 1),
    ] {
        assert_eq!(onsets.get(screen), Some(&n), "{screen}: {onsets:?}");
    }
    assert_eq!(break_ends, 1);
    eprintln!("calibration click to stimulus onset, ms: {latencies_ms:?}");
    assert!(
        latencies_ms.iter().all(|&l| l > -20.0 && l < 60.0),
        "{latencies_ms:?}"
    );

    // texsearch analyze reads the online session like a lab session, the
    // practice trials left out: its 7 main trials of subject 001 (one
    // subject is too few for the ANOVA, which it says).
    let analyze = Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .arg("analyze")
        .arg(study.data_dir())
        .arg("--out")
        .arg(study.dir.path().join("analysis"))
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&analyze.stderr);
    assert!(
        said.contains(&format!(
            "only one subject ({subject}) among the 7 analysed trials"
        )),
        "{said}"
    );
    let bids = study.dir.path().join("bids");
    let export = Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .args(["export", "bids"])
        .arg(study.data_dir())
        .arg(&bids)
        .output()
        .unwrap();
    assert!(
        export.status.success(),
        "{}",
        String::from_utf8_lossy(&export.stderr)
    );
    let beh = std::fs::read_to_string(bids.join(format!(
        "sub-{subject}/beh/sub-{subject}_task-texturesearch_beh.tsv"
    )))
    .unwrap();
    assert_eq!(beh.lines().count(), 8, "7 main trials: {beh}");
    assert!(beh
        .lines()
        .next()
        .unwrap()
        .split('\t')
        .any(|c| c == "flags"));
    let participants = std::fs::read_to_string(bids.join("participants.tsv")).unwrap();
    assert_eq!(
        participants.lines().collect::<Vec<_>>(),
        [
            "participant_id\tage\tsex\thandedness".to_string(),
            format!("sub-{subject}\t23\tF\tright")
        ]
    );
    let bin = validator();
    assert!(
        bin.exists(),
        "the BIDS validator is not installed at {}: run scripts/setup.d/bids-validator.sh",
        bin.display()
    );
    let output = Command::new(&bin)
        .arg(&bids)
        .arg("--json")
        .output()
        .unwrap();
    let report: Value =
        serde_json::from_str(String::from_utf8_lossy(&output.stdout).trim()).unwrap();
    let errors = report["issues"]["errors"].as_array().unwrap();
    assert!(errors.is_empty(), "validator errors: {errors:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_screenshot_of_a_stimulus_has_the_png_grey_levels() {
    let _one = BROWSER_LOCK.lock().await;
    let study = Study::new(2, "");
    let server = Server::start(&study, 0, 1);
    let browser = Browser::launch().await;
    let token = server.invitations[0].1.clone();
    browser
        .open_and_start(&server.url(&format!("/s/{token}")))
        .await;
    browser.answer_until("stimulus-1").await;
    browser
        .wait_until(
            "window.texsearch.framesOfScreen > 3",
            "a few stimulus frames",
            Duration::from_secs(10),
        )
        .await;
    let image = browser
        .js("return window.texsearch.screen.view.image;")
        .await
        .as_str()
        .unwrap()
        .to_string();
    let (rx, ry, _, _) = browser.layout().await;
    let shot = image::load_from_memory(&browser.client.screenshot().await.unwrap())
        .unwrap()
        .to_rgba8();
    let png = image::open(study.image_path(&image)).unwrap().to_luma8();
    assert_eq!(
        shot.dimensions(),
        browser.canvas().await,
        "screenshot of the whole viewport"
    );
    let (x0, y0) = (rx as u32, ry as u32);
    let mut differing = 0;
    let mut max_diff = 0i32;
    for (x, y, p) in png.enumerate_pixels() {
        let s = shot.get_pixel(x0 + x, y0 + y);
        let d = (i32::from(s[0]) - i32::from(p[0]))
            .abs()
            .max((i32::from(s[1]) - i32::from(p[0])).abs())
            .max((i32::from(s[2]) - i32::from(p[0])).abs());
        if d != 0 {
            differing += 1;
            max_diff = max_diff.max(d);
        }
    }
    assert_eq!(
        differing, 0,
        "{differing} pixels differ from the PNG (max by {max_diff})"
    );
    // Around the stimulus: the background grey.
    let bg = shot.get_pixel(x0 - 2, y0 - 2);
    assert_eq!((bg[0], bg[1], bg[2]), (128, 128, 128));
    browser.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_reload_mid_session_resumes_at_the_first_unfinished_trial() {
    let _one = BROWSER_LOCK.lock().await;
    let study = Study::new(4, "");
    let server = Server::start(&study, 0, 1);
    let browser = Browser::launch().await;
    let (subject, token) = server.invitations[0].clone();
    browser
        .open_and_start(&server.url(&format!("/s/{token}")))
        .await;
    browser.answer_until("stimulus-3").await;
    browser.client.refresh().await.unwrap();
    browser.start().await;
    browser.wait_screen("instructions").await;
    browser.answer_until("end").await;
    browser
        .wait_until(
            "document.body.dataset.state === 'ended'",
            "the end",
            Duration::from_secs(15),
        )
        .await;
    assert_eq!(
        trials(&study, &subject),
        ["1", "2", "3", "4"],
        "each trial once"
    );
    assert_eq!(column(&study.csv(&subject), "run"), ["1", "1", "2", "2"]);
    let s = sidecar(&study, &subject);
    assert_eq!(s["status"], "complete");
    assert_eq!(s["runs"][1]["first_trial"], 3);
    browser.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_server_killed_mid_session_and_restarted_resumes_it() {
    let _one = BROWSER_LOCK.lock().await;
    let study = Study::new(4, "");
    let server = Server::start(&study, 0, 1);
    let browser = Browser::launch().await;
    let (subject, token) = server.invitations[0].clone();
    browser
        .open_and_start(&server.url(&format!("/s/{token}")))
        .await;
    browser.answer_until("calibration-3").await;
    browser.wait_acked().await;
    let port = server.kill();
    // The page keeps drawing and keeping its events while the server is down.
    tokio::time::sleep(Duration::from_millis(700)).await;
    let server = Server::start(&study, port, 0);
    browser.wait_until("document.body.dataset.screen === 'instructions' && window.texsearch.framesOfScreen > 0", "the resumed run's instructions", Duration::from_secs(20)).await;
    browser.answer_until("end").await;
    browser
        .wait_until(
            "document.body.dataset.state === 'ended'",
            "the end",
            Duration::from_secs(15),
        )
        .await;
    assert_eq!(
        trials(&study, &subject),
        ["1", "2", "3", "4"],
        "each trial once"
    );
    assert_eq!(column(&study.csv(&subject), "run"), ["1", "1", "2", "2"]);
    assert_eq!(sidecar(&study, &subject)["status"], "complete");
    drop(server);
    browser.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_tab_of_the_same_participant_is_refused() {
    let _one = BROWSER_LOCK.lock().await;
    let study = Study::new(2, "");
    let server = Server::start(&study, 0, 1);
    let browser = Browser::launch().await;
    let url = server.url(&format!("/s/{}", server.invitations[0].1));
    browser.open_and_start(&url).await;
    browser.wait_screen("instructions").await;
    let first = browser.client.window().await.unwrap();
    let second = browser.client.new_window(true).await.unwrap();
    browser
        .client
        .switch_to_window(second.handle)
        .await
        .unwrap();
    browser.client.goto(&url).await.unwrap();
    browser
        .wait_until(
            "document.body.dataset.state === 'start'",
            "the start page",
            Duration::from_secs(15),
        )
        .await;
    browser
        .client
        .find(fantoccini::Locator::Id("start-button"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    browser
        .wait_until(
            "document.body.dataset.state === 'refused'",
            "the refusal",
            Duration::from_secs(20),
        )
        .await;
    let text = browser.js("return document.body.innerText;").await;
    assert!(text.as_str().unwrap().contains("another tab"), "{text}");
    // The first tab goes on.
    browser.client.switch_to_window(first).await.unwrap();
    browser.answer_until("end").await;
    assert_eq!(trials(&study, &server.invitations[0].0), ["1", "2"]);
    browser.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn leaving_fullscreen_pauses_the_trial_and_it_starts_again_at_its_dot() {
    let _one = BROWSER_LOCK.lock().await;
    let study = Study::new(2, "");
    let server = Server::start(&study, 0, 1);
    let browser = Browser::launch().await;
    let (subject, token) = server.invitations[0].clone();
    browser
        .open_and_start(&server.url(&format!("/s/{token}")))
        .await;
    browser.answer_until("stimulus-1").await;
    let fullscreen = browser.js("return !!document.fullscreenElement;").await;
    assert_eq!(fullscreen, true, "the study runs in fullscreen");
    browser.js("document.exitFullscreen(); return null;").await;
    browser.wait_screen("pause").await;
    browser.answer_until("calibration-1").await;
    browser.answer_until("end").await;
    browser.wait_acked().await;
    assert_eq!(trials(&study, &subject), ["1", "2"], "each trial once");
    let log = std::fs::read_to_string(
        study
            .data_dir()
            .join(format!("sub-{subject}_ses-1_events.jsonl")),
    )
    .unwrap();
    let pauses: Vec<Value> = log
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .filter(|v| v["event"] == "pause")
        .collect();
    assert_eq!(pauses.len(), 1, "{log}");
    assert_eq!(pauses[0]["interrupted_trial"], 1);
    browser.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failing_browser_test_leaves_no_chromium_or_chromedriver_behind() {
    let _one = BROWSER_LOCK.lock().await;
    let (tx, rx) = std::sync::mpsc::channel();
    let task = tokio::spawn(async move {
        let browser = Browser::launch().await;
        browser.client.goto("about:blank").await.unwrap();
        let profile = browser.profile();
        tx.send((profile.clone(), browser.driver_pid())).unwrap();
        assert!(
            !processes_naming(&profile).is_empty(),
            "Chromium runs with this profile"
        );
        panic!("a deliberately failing browser test");
    });
    let failed = task.await.unwrap_err();
    assert!(failed.is_panic());
    let (profile, pgid) = rx.recv().unwrap();
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    loop {
        let left: Vec<u32> = processes_naming(&profile)
            .into_iter()
            .chain(processes_in_group(pgid))
            .collect();
        if left.is_empty() {
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "processes left behind by the failed test: {left:?}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// WCAG relative luminance of an sRGB pixel.
fn luminance(p: &image::Rgb<u8>) -> f64 {
    let lin = |c: u8| {
        let c = f64::from(c) / 255.0;
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    };
    0.2126 * lin(p[0]) + 0.7152 * lin(p[1]) + 0.0722 * lin(p[2])
}

/// The contrast of the text in `rect` (viewport pixels) of `shot`, as a
/// reader meets it: the ratio between the rectangle's most common colour
/// (its background) and its 0.5 % of pixels farthest from it (the cores
/// of the glyphs), with the number of pixels that differ from the
/// background by a ratio of 3 or more (so that a blank rectangle cannot
/// pass for legible text).
fn text_contrast(shot: &image::RgbImage, rect: (u32, u32, u32, u32)) -> (f64, usize) {
    let (x0, y0, w, h) = rect;
    let mut counts = std::collections::HashMap::new();
    let mut pixels = Vec::new();
    for y in y0..(y0 + h).min(shot.height()) {
        for x in x0..(x0 + w).min(shot.width()) {
            let p = *shot.get_pixel(x, y);
            *counts.entry(p.0).or_insert(0usize) += 1;
            pixels.push(p);
        }
    }
    let background = counts.into_iter().max_by_key(|&(_, n)| n).unwrap().0;
    let lb = luminance(&image::Rgb(background));
    let ratio = |l: f64| (l.max(lb) + 0.05) / (l.min(lb) + 0.05);
    let mut ratios: Vec<f64> = pixels.iter().map(|p| ratio(luminance(p))).collect();
    ratios.sort_by(f64::total_cmp);
    let inked = ratios.iter().filter(|&&r| r >= 3.0).count();
    let core = ratios[ratios.len() - 1 - ratios.len() / 200];
    (core, inked)
}

/// Screenshots the page and checks every visible text block on it.
async fn check_legible(browser: &Browser, page: &str, shots: &Path) {
    let rects = browser
        .js("return [...document.querySelectorAll('#page > *')]
                .filter(e => !e.hidden && getComputedStyle(e).display !== 'none'
                             && e.textContent.trim() !== '')
                .map(e => { const r = e.getBoundingClientRect();
                            return [r.left, r.top, r.width, r.height]; });")
        .await;
    let rects = rects.as_array().expect("rectangles").clone();
    assert!(!rects.is_empty(), "{page}: no text on the page");
    let png = browser.client.screenshot().await.unwrap();
    std::fs::write(shots.join(format!("{page}.png")), &png).unwrap();
    let shot = image::load_from_memory(&png).unwrap().to_rgb8();
    for r in rects {
        let v: Vec<u32> = r
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_f64().unwrap().max(0.0) as u32)
            .collect();
        // A page taller than the window starts at its top, where its
        // scrolling starts: no text begins out of reach above it.
        let top = r[1].as_f64().unwrap();
        assert!(top >= 0.0, "{page}: text starts {top} px above the window");
        let (contrast, inked) = text_contrast(&shot, (v[0], v[1], v[2], v[3]));
        assert!(
            contrast >= 7.0 && inked >= 30,
            "{page}: text at {v:?} reads at {contrast:.2}:1 ({inked} inked pixels); \
             expected at least 7:1 (screenshot {}/{page}.png)",
            shots.display()
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_text_page_a_participant_meets_reads_at_seven_to_one_or_more() {
    let _one = BROWSER_LOCK.lock().await;
    let study = Study::shipped(9);
    let server = Server::start(&study, 0, 1);
    let browser = Browser::launch().await;
    // TEXSEARCH_SHOTS_DIR keeps the screenshots, to look at them.
    let shots = std::env::var_os("TEXSEARCH_SHOTS_DIR")
        .map_or_else(|| study.dir.path().join("shots"), std::path::PathBuf::from);
    std::fs::create_dir_all(&shots).unwrap();
    let (_, token) = server.invitations[0].clone();
    open_start_page(&browser, &server, &token).await;
    check_legible(&browser, "start", &shots).await;
    browser.click_element("#start-button").await;
    // Consent comes first, then the participant form.
    let mut seen = std::collections::BTreeSet::new();
    browser.wait_screen("consent-0").await;
    browser
        .wait_until(
            "window.texsearch.framesOfScreen > 2",
            "frames of the consent",
            Duration::from_secs(15),
        )
        .await;
    check_legible(&browser, "consent", &shots).await;
    seen.insert("consent".to_string());
    browser.click_element("button[data-key='agree']").await;
    browser
        .wait_until(
            "!!document.querySelector('#page input, #page select')",
            "the participant form",
            Duration::from_secs(15),
        )
        .await;
    check_legible(&browser, "form", &shots).await;
    give_age_12(&browser).await;
    check_legible(&browser, "form-error", &shots).await;
    browser
        .fill_fields(&[("age", "23"), ("sex", "F"), ("handedness", "right")])
        .await;
    browser.wait_screen("instructions").await;
    // Then every other kind of screen of the session once: the
    // instructions, a target preview, practice feedback, a break, the end.
    let deadline = std::time::Instant::now() + Duration::from_secs(240);
    loop {
        assert!(
            std::time::Instant::now() < deadline,
            "the session never ended"
        );
        browser
            .wait_until(
                "window.texsearch.framesOfScreen > 2",
                "frames of the screen",
                Duration::from_secs(15),
            )
            .await;
        let screen = browser.screen().await;
        let kind = screen.split('-').next().unwrap_or("").to_string();
        if [
            "consent",
            "instructions",
            "preview",
            "feedback",
            "break",
            "end",
        ]
        .contains(&kind.as_str())
            && seen.insert(kind.clone())
        {
            check_legible(&browser, &kind, &shots).await;
        }
        if kind == "end" {
            break;
        }
        let before = browser.js("return window.texsearch.screen.n;").await;
        browser.answer().await;
        browser
            .wait_until(
                &format!(
                    "window.texsearch.screen.n !== {before} && window.texsearch.framesOfScreen > 0"
                ),
                "the next screen",
                Duration::from_secs(15),
            )
            .await;
    }
    assert_eq!(seen.len(), 6, "{seen:?}");
    browser.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn declining_in_the_browser_leaves_only_the_status_and_never_shows_the_completion_link() {
    let _one = BROWSER_LOCK.lock().await;
    let study = Study::shipped(4);
    let mut toml = std::fs::read_to_string(&study.experiment).unwrap();
    toml.push_str(
        "\n[online]\n\
         completion_url = \"https://app.prolific.com/submissions/complete?cc=C1COMPLT\"\n\
         decline_url = \"https://app.prolific.com/submissions/complete?cc=C2NOCONS\"\n",
    );
    std::fs::write(&study.experiment, toml).unwrap();
    let server = Server::start(&study, 0, 1);
    let browser = Browser::launch().await;
    let (subject, token) = server.invitations[0].clone();
    open_start_page(&browser, &server, &token).await;
    browser.click_element("#start-button").await;
    browser.wait_screen("consent-0").await;
    browser.click_element("button[data-key='decline']").await;
    browser.wait_screen("end").await;
    browser
        .wait_until(
            "!!document.querySelector('#page a')",
            "the end page's link",
            Duration::from_secs(15),
        )
        .await;
    let text = browser.js("return document.body.innerText;").await;
    assert!(
        text.as_str().unwrap().contains("nothing was recorded"),
        "{text}"
    );
    let href = browser
        .js("return document.querySelector('#page a').getAttribute('href');")
        .await;
    assert_eq!(
        href, "https://app.prolific.com/submissions/complete?cc=C2NOCONS",
        "the decline link, never the completion link"
    );
    assert_eq!(browser.js("return document.body.innerText.includes('C1COMPLT') || document.documentElement.outerHTML.includes('C1COMPLT');").await, false);
    browser.close().await;
    drop(server);
    // "Nothing was recorded" is true: the sidecar says declined, and no
    // other file of the session is left (but its lock).
    let mut left: Vec<String> = std::fs::read_dir(study.data_dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("sub-"))
        .collect();
    left.sort();
    assert_eq!(
        left,
        [
            format!("sub-{subject}_ses-1.json"),
            format!("sub-{subject}_ses-1.lock")
        ]
    );
    let s = sidecar(&study, &subject);
    assert_eq!(s["status"], "declined");
    assert_eq!(s["participant"], serde_json::json!({}));
    assert_eq!(s["runs"], serde_json::json!([]));
    let raw = std::fs::read_to_string(study.data_dir().join(format!("sub-{subject}_ses-1.json")))
        .unwrap();
    assert!(
        !raw.contains("Chrome") && !raw.contains("user_agent"),
        "{raw}"
    );
}

/// Where a test keeps its screenshots: `TEXSEARCH_SHOTS_DIR`, or the
/// study's folder.
fn shots_dir(study: &Study) -> std::path::PathBuf {
    let shots = std::env::var_os("TEXSEARCH_SHOTS_DIR")
        .map_or_else(|| study.dir.path().join("shots"), std::path::PathBuf::from);
    std::fs::create_dir_all(&shots).unwrap();
    shots
}

/// The words of the page's text panel as the participant reads them.
async fn page_text(browser: &Browser) -> String {
    browser
        .js("return document.getElementById('text').innerText;")
        .await
        .as_str()
        .unwrap()
        .to_string()
}

/// Clicks Start on the page shown and waits for `state` (the page's
/// `data-state`: `refused`, `error`, `screened-out`).
async fn start_and_expect(browser: &Browser, state: &str) {
    browser
        .wait_until(
            "document.body.dataset.state === 'start'",
            "the start page",
            Duration::from_secs(15),
        )
        .await;
    browser.click_element("#start-button").await;
    browser
        .wait_until(
            &format!("document.body.dataset.state === {state:?}"),
            state,
            Duration::from_secs(20),
        )
        .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_pause_refusals_errors_and_the_small_screen_page_read_at_seven_to_one_or_more() {
    let _one = BROWSER_LOCK.lock().await;
    let study = Study::new(2, "[online]\nopen_enrolment = true\n");
    let server = Server::start(&study, 0, 2);
    let shots = shots_dir(&study);
    let browser = Browser::launch().await;
    let url = server.url(&format!("/s/{}", server.invitations[0].1));
    // The pause: leaving fullscreen mid-trial.
    browser.open_and_start(&url).await;
    browser.answer_until("stimulus-1").await;
    browser.js("document.exitFullscreen(); return null;").await;
    browser.wait_screen("pause").await;
    browser
        .wait_until(
            "window.texsearch.framesOfScreen > 2",
            "frames of the pause",
            Duration::from_secs(15),
        )
        .await;
    check_legible(&browser, "pause", &shots).await;
    // A second tab of the same participant.
    let second = browser.client.new_window(true).await.unwrap();
    browser
        .client
        .switch_to_window(second.handle)
        .await
        .unwrap();
    browser.client.goto(&url).await.unwrap();
    start_and_expect(&browser, "refused").await;
    check_legible(&browser, "refused", &shots).await;
    // A link the server does not know.
    browser
        .client
        .goto(&server.url("/s/no-such-token-0123456789"))
        .await
        .unwrap();
    start_and_expect(&browser, "error").await;
    check_legible(&browser, "error", &shots).await;
    // The open enrolment link of a recruitment id enrolled already, from a
    // browser that forgot its link.
    let join = server.url("/join?PROLIFIC_PID=5f0c0ffee");
    browser.client.goto(&join).await.unwrap();
    browser
        .wait_until(
            "document.body.dataset.state === 'start'",
            "the first enrolment",
            Duration::from_secs(15),
        )
        .await;
    browser.js("localStorage.clear(); return null;").await;
    browser.client.goto(&join).await.unwrap();
    browser
        .wait_until(
            "document.body.dataset.state === 'error'",
            "the refusal of a second enrolment",
            Duration::from_secs(15),
        )
        .await;
    let text = browser.js("return document.body.innerText;").await;
    assert!(
        text.as_str().unwrap().contains("enrolled already"),
        "{text}"
    );
    check_legible(&browser, "enrolled-already", &shots).await;
    browser.close().await;
    // A screen smaller than the stimulus (320 × 240).
    let small = Browser::launch_on_screen(300, 200).await;
    small
        .client
        .goto(&server.url(&format!("/s/{}", server.invitations[1].1)))
        .await
        .unwrap();
    start_and_expect(&small, "screened-out").await;
    check_legible(&small, "small-screen", &shots).await;
    small.close().await;
}

/// The German words of [`a_study_in_german_shows_its_own_words_and_renders_its_consent_markdown`].
const GERMAN: &str = "[consent]\ntext_file = \"einwilligung.md\"\n\n\
    [practice]\ncount = 1\n\n[breaks]\nevery_trials = 1\n\n\
    [texts]\n\
    break = \"Kurze Pause. Weiter mit Klick oder Leertaste.\"\n\
    break_title = \"Pause\"\n\
    feedback_hit = \"Gefunden in {rt_s} s.\"\n\
    feedback_next = \"Weiter: noch ein Übungsbild.\"\n\
    feedback_last = \"Das war das letzte Übungsbild; jetzt beginnt das Experiment.\"\n\
    feedback_go_on = \"Weiter mit Klick oder Leertaste.\"\n\
    feedback_title = \"Übung\"\n\
    pause_online = \"Die Studie ist angehalten.\"\n\
    pause_title = \"Angehalten\"\n\
    button_go_on = \"Weiter (Leertaste)\"\n\
    button_stop = \"Studie beenden (Q)\"\n\
    end_online = \"Die Studie ist beendet. Vielen Dank!\"\n\
    consent_title = \"Einwilligung\"\n\
    button_agree = \"Ich stimme zu (A)\"\n\
    button_decline = \"Ich stimme nicht zu (D)\"\n\
    button_more = \"Mehr (Pfeil runter)\"\n";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_study_in_german_shows_its_own_words_and_renders_its_consent_markdown() {
    let _one = BROWSER_LOCK.lock().await;
    let study = Study::new(3, GERMAN);
    std::fs::write(
        study.dir.path().join("einwilligung.md"),
        "# Teilnahme an der Studie\n\nSie können **jederzeit** und *ohne Angabe von Gründen* aufhören.\n\n\
         - Ihre Daten bleiben anonym.\n- Die Studie dauert etwa zehn Minuten.\n",
    )
    .unwrap();
    let server = Server::start(&study, 0, 1);
    let shots = shots_dir(&study);
    let browser = Browser::launch().await;
    browser
        .open_and_start(&server.url(&format!("/s/{}", server.invitations[0].1)))
        .await;
    browser.wait_screen("consent-0").await;
    let page = browser
        .js("const t = document.getElementById('text'); return {
                h1: t.querySelector('h1').textContent,
                h2: [...t.querySelectorAll('h2')].map(e => e.textContent),
                items: [...t.querySelectorAll('ul > li')].map(e => e.textContent),
                strong: [...t.querySelectorAll('strong')].map(e => e.textContent),
                em: [...t.querySelectorAll('em')].map(e => e.textContent),
                buttons: [...t.querySelectorAll('button')].map(e => e.textContent) };")
        .await;
    assert_eq!(page["h1"], "Einwilligung", "{page}");
    assert_eq!(page["h2"], serde_json::json!(["Teilnahme an der Studie"]));
    assert_eq!(
        page["items"],
        serde_json::json!([
            "Ihre Daten bleiben anonym.",
            "Die Studie dauert etwa zehn Minuten."
        ])
    );
    assert_eq!(page["strong"], serde_json::json!(["jederzeit"]));
    assert_eq!(page["em"], serde_json::json!(["ohne Angabe von Gründen"]));
    assert_eq!(
        page["buttons"],
        serde_json::json!([
            "Mehr (Pfeil runter)",
            "Ich stimme zu (A)",
            "Ich stimme nicht zu (D)"
        ])
    );
    let consent = page_text(&browser).await;
    assert!(
        !consent.contains('#') && !consent.contains('*'),
        "{consent}"
    );
    check_legible(&browser, "de-consent", &shots).await;
    browser.click_element("button[data-key='agree']").await;
    browser.wait_screen("instructions").await;
    browser.answer_until("feedback-1").await;
    let feedback = page_text(&browser).await;
    assert!(
        feedback.starts_with("Übung\n") && feedback.contains("Gefunden in "),
        "{feedback}"
    );
    assert!(
        feedback.contains("jetzt beginnt das Experiment"),
        "{feedback}"
    );
    browser.answer_until("break-2").await;
    let pause_break = page_text(&browser).await;
    assert!(
        pause_break.starts_with("Pause\n") && pause_break.contains("Kurze Pause."),
        "{pause_break}"
    );
    browser.answer_until("calibration-3").await;
    browser.js("document.exitFullscreen(); return null;").await;
    browser.wait_screen("pause").await;
    let pause = page_text(&browser).await;
    for words in [
        "Angehalten",
        "Die Studie ist angehalten.",
        "Weiter (Leertaste)",
        "Studie beenden (Q)",
    ] {
        assert!(pause.contains(words), "{words:?} on {pause}");
    }
    browser.answer_until("end").await;
    browser.wait_screen("end").await;
    let end = page_text(&browser).await;
    assert!(end.contains("Vielen Dank!"), "{end}");
    browser.close().await;
}

/// The page's own words of [`a_study_in_german_shows_its_own_words_on_the_start_loading_notice_and_refusal_pages`].
const GERMAN_PAGE: &str = "[participant]\n\
    fields = [{ name = \"alter\", kind = \"integer\", min = 18, max = 99, required = true, description = \"Alter in Jahren\" }]\n\n\
    [online]\nscreen_out_url = \"https://app.prolific.com/submissions/complete?cc=C3KLEIN\"\n\n\
    [texts]\n\
    language = \"de\"\n\
    page_title = \"Studie zur visuellen Suche\"\n\
    start = \"Diese Studie läuft im Vollbild.\\n\\nBitte benutzen Sie eine Maus.\"\n\
    button_start = \"Beginnen\"\n\
    loading = \"Die Bilder werden geladen…\"\n\
    connection_retrying = \"Keine Verbindung zum Server; neuer Versuch…\"\n\
    connection_lost = \"Verbindung unterbrochen; Ihre Antworten bleiben erhalten.\"\n\
    screened_out = \"Der Bildschirm ({screen_width_px}×{screen_height_px}) ist kleiner als die Bilder ({stimulus_width_px}×{stimulus_height_px}).\"\n\
    button_link = \"Weiter zu Prolific\"\n\
    unknown_link = \"Dieser Link gehört zu keiner Teilnahme.\"\n\
    field_invalid = \"{field}: bitte eine ganze Zahl von 18 bis 99.\"\n\
    fields_title = \"Über Sie\"\n\
    button_submit = \"Weiter\"\n";

/// The text of the element `css` as the participant reads it.
async fn text_of(browser: &Browser, css: &str) -> String {
    browser
        .client
        .execute(
            "const e = document.querySelector(arguments[0]); return e ? e.innerText : '';",
            vec![css.into()],
        )
        .await
        .unwrap()
        .as_str()
        .unwrap()
        .to_string()
}

/// Swaps the page's `fetch` for one that handles the requests whose path
/// starts with one of `paths` as `how` says: `fail` (as without a
/// network), `hold` (answered when [`RELEASE`] runs) or `pass`.
async fn network(browser: &Browser, paths: &[&str], how: &str) {
    browser
        .client
        .execute(
            "const [paths, how] = arguments;
             window.__fetch = window.__fetch || window.fetch;
             window.__held = window.__held || [];
             window.fetch = (url, options) => {
               const u = new URL(String(url), location.href).pathname;
               if (!paths.some((p) => u.startsWith(p)) || how === 'pass') return window.__fetch(url, options);
               if (how === 'fail') return Promise.reject(new TypeError('Failed to fetch'));
               return new Promise((resolve) => window.__held.push(() => resolve(window.__fetch(url, options))));
             };
             return null;",
            vec![serde_json::json!(paths), how.into()],
        )
        .await
        .unwrap();
}

/// Lets every held request go on, and the page fetch as before.
const RELEASE: &str = "window.fetch = window.__fetch; window.__held.forEach((go) => go()); window.__held = []; return null;";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_study_in_german_shows_its_own_words_on_the_start_loading_notice_and_refusal_pages() {
    let _one = BROWSER_LOCK.lock().await;
    let study = Study::new(2, GERMAN_PAGE);
    let server = Server::start(&study, 0, 2);
    let shots = shots_dir(&study);
    let browser = Browser::launch().await;
    let url = server.url(&format!("/s/{}", server.invitations[0].1));
    // The start page, in German before the server is asked anything.
    browser.client.goto(&url).await.unwrap();
    browser
        .wait_until(
            "document.body.dataset.state === 'start'",
            "the start page",
            Duration::from_secs(15),
        )
        .await;
    assert_eq!(
        browser.js("return document.title;").await,
        "Studie zur visuellen Suche"
    );
    assert_eq!(
        browser.js("return document.documentElement.lang;").await,
        "de"
    );
    let start = text_of(&browser, "#start").await;
    let lines: Vec<&str> = start.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(
        lines,
        [
            "Studie zur visuellen Suche",
            "Diese Studie läuft im Vollbild.",
            "Bitte benutzen Sie eine Maus.",
            "Beginnen"
        ],
        "{start}"
    );
    check_legible(&browser, "de-start", &shots).await;
    // No connection while the session opens: the notice says so.
    network(&browser, &["/api/open"], "fail").await;
    browser.click_element("#start-button").await;
    browser
        .wait_until(
            "!document.getElementById('notice').hidden",
            "the notice of no connection",
            Duration::from_secs(15),
        )
        .await;
    assert_eq!(
        text_of(&browser, "#notice").await,
        "Keine Verbindung zum Server; neuer Versuch…"
    );
    check_legible(&browser, "de-retrying", &shots).await;
    // The connection back, the pictures slow: the loading page.
    network(&browser, &["/stimuli/", "/preview-image"], "hold").await;
    browser
        .wait_until(
            "document.body.dataset.state === 'loading' && window.__held.length > 0",
            "the loading page",
            Duration::from_secs(20),
        )
        .await;
    assert_eq!(text_of(&browser, "#notice").await, "", "the notice went");
    assert_eq!(
        text_of(&browser, "#loading").await.trim(),
        "Die Bilder werden geladen…"
    );
    check_legible(&browser, "de-loading", &shots).await;
    browser.js(RELEASE).await;
    // The form refuses a value in German.
    browser.fill_fields(&[("alter", "12")]).await;
    browser
        .wait_until(
            "!!document.getElementById('fields-error')",
            "the refusal of alter 12",
            Duration::from_secs(15),
        )
        .await;
    assert_eq!(
        text_of(&browser, "#fields-error").await,
        "alter: bitte eine ganze Zahl von 18 bis 99."
    );
    assert!(text_of(&browser, "#text").await.starts_with("Über Sie\n"));
    // Answers that cannot be sent: the notice says so, and goes when they
    // are. The answer is given as the connection drops: the notice,
    // appearing mid-click, must not move the form under the pointer.
    network(&browser, &["/api/events"], "fail").await;
    browser.fill_fields(&[("alter", "30")]).await;
    browser
        .wait_until(
            "!document.getElementById('notice').hidden",
            "the notice of a lost connection",
            Duration::from_secs(15),
        )
        .await;
    assert_eq!(
        text_of(&browser, "#notice").await,
        "Verbindung unterbrochen; Ihre Antworten bleiben erhalten."
    );
    check_legible(&browser, "de-connection-lost", &shots).await;
    browser.js(RELEASE).await;
    browser.wait_screen("instructions").await;
    browser
        .wait_until(
            "document.getElementById('notice').hidden",
            "the notice to go",
            Duration::from_secs(15),
        )
        .await;
    // A link the study does not know.
    browser
        .client
        .goto(&server.url("/s/no-such-token-0123456789"))
        .await
        .unwrap();
    start_and_expect(&browser, "error").await;
    assert_eq!(
        page_text(&browser).await.trim(),
        "Dieser Link gehört zu keiner Teilnahme."
    );
    check_legible(&browser, "de-unknown-link", &shots).await;
    browser.close().await;
    // A screen smaller than the stimulus (320 × 240): the page names both
    // sizes and links to the study's screen-out address. The page goes
    // there after 3 s; the test keeps it, to read it.
    let small = Browser::launch_on_screen(300, 200).await;
    small
        .client
        .goto(&server.url(&format!("/s/{}", server.invitations[1].1)))
        .await
        .unwrap();
    small
        .wait_until(
            "document.body.dataset.state === 'start'",
            "the start page",
            Duration::from_secs(15),
        )
        .await;
    small
        .js("const later = window.setTimeout;
             window.setTimeout = (f, ms, ...rest) => ms === 3000 ? 0 : later(f, ms, ...rest);
             return null;")
        .await;
    start_and_expect(&small, "screened-out").await;
    let (w, h) = small.canvas().await;
    let text = page_text(&small).await;
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(
        lines,
        [
            format!(
                "Der Bildschirm ({w}×{h}) ist kleiner als die Bilder ({}×{}).",
                online_support::WIDTH_PX,
                online_support::HEIGHT_PX
            )
            .as_str(),
            "Weiter zu Prolific"
        ],
        "{text}"
    );
    assert_eq!(
        small
            .js("return document.querySelector('#text a').getAttribute('href');")
            .await,
        "https://app.prolific.com/submissions/complete?cc=C3KLEIN"
    );
    check_legible(&small, "de-small-screen", &shots).await;
    small.close().await;
}
