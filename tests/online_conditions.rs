//! A participant's session in headless Chromium through `texsearch serve`
//! on photograph sets with conditions of their own (2 and 7, made with
//! `texsearch generate --conditions`): the session CSV records the
//! conditions the sidecar's schedule planned, all of them the set's, in the
//! latin square's rotation by subject number; every trial is a hit; and the
//! picture on each stimulus screen is, pixel for pixel, the condition's PNG
//! from the set.

mod conditions_support;
mod online_support;

use std::path::Path;
use std::time::Duration;

use conditions_support::{assert_ok, seven_set, two_set};
use online_support::{read_csv, Browser, Server, BROWSER_LOCK};
use serde_json::Value;
use texsearch::condition::Condition;
use texsearch::stimuli::manifest::{Manifest, Region};

/// What one participant's session left: the images their stimulus screens
/// showed, in order, and the CSV and sidecar of the session.
struct Session {
    subject: String,
    shown: Vec<String>,
    rows: Vec<Vec<String>>,
    header: Vec<String>,
    sidecar: Value,
}

impl Session {
    fn cell<'a>(&self, row: &'a [String], column: &str) -> &'a str {
        let i = self
            .header
            .iter()
            .position(|h| h == column)
            .unwrap_or_else(|| panic!("no column {column}"));
        &row[i]
    }
}

/// Writes an experiment `name` beside the set in `dir` (the minimal
/// experiment of the browser tests: no target preview), serves it to two
/// invited participants and drives each through the whole session in one
/// browser. On every stimulus screen the picture in the stimulus area is
/// compared with the image's PNG.
async fn run_sessions(dir: &Path, name: &str, participants: usize) -> (Manifest, Vec<Session>) {
    let experiment = dir.join(format!("{name}.toml"));
    std::fs::write(
        &experiment,
        format!(
            "name = \"{name}\"\nstimulus_set = \"set\"\nseed = 99\n\n[trial]\ntimeout_s = 20\n\n[preview]\nshow = \"none\"\n"
        ),
    )
    .unwrap();
    let manifest = Manifest::read(&dir.join("set/manifest.json")).unwrap();
    let targets: Vec<(String, Region)> = manifest
        .images
        .iter()
        .map(|i| (i.file.clone(), i.target.clone()))
        .collect();
    let target_of = move |file: &str| -> Region {
        targets
            .iter()
            .find(|(f, _)| f == file)
            .unwrap_or_else(|| panic!("the browser shows {file}, an image the manifest lists not"))
            .1
            .clone()
    };
    let server = Server::start_experiment(&experiment, 0, participants, &[]);
    let browser = Browser::launch().await;
    let data = dir.join(name).join("data");
    let mut sessions = Vec::new();
    for (subject, token) in server.invitations.clone() {
        browser
            .open_and_start(&server.url(&format!("/s/{token}")))
            .await;
        let mut shown = Vec::new();
        loop {
            let screen = browser.screen().await;
            if screen == "end" {
                break;
            }
            browser
                .wait_until(
                    "window.texsearch.framesOfScreen > 2",
                    "frames of the screen",
                    Duration::from_secs(15),
                )
                .await;
            if screen.starts_with("stimulus-") {
                let image = browser
                    .js("return window.texsearch.screen.view.image;")
                    .await
                    .as_str()
                    .unwrap()
                    .to_string();
                assert_shows_png(&browser, &dir.join("set").join(&image)).await;
                shown.push(image);
            }
            let before = browser.js("return window.texsearch.screen.n;").await;
            let answered = browser.answer_with(&target_of).await;
            browser
                .wait_until(
                    &format!(
                        "window.texsearch.screen.n !== {before} && window.texsearch.framesOfScreen > 0"
                    ),
                    &format!("the screen after {answered}"),
                    Duration::from_secs(15),
                )
                .await;
        }
        browser
            .wait_until(
                "document.body.dataset.state === 'ended'",
                "the end",
                Duration::from_secs(15),
            )
            .await;
        let (header, rows) = read_csv(&data.join(format!("sub-{subject}_ses-1.csv")));
        let sidecar: Value = serde_json::from_slice(
            &std::fs::read(data.join(format!("sub-{subject}_ses-1.json"))).unwrap(),
        )
        .unwrap();
        sessions.push(Session {
            subject,
            shown,
            rows,
            header,
            sidecar,
        });
    }
    browser.close().await;
    (manifest, sessions)
}

/// The stimulus area of a screenshot of the viewport equals the PNG in
/// every pixel and channel (the canvas draws it unscaled and unsmoothed),
/// with the background grey around it.
async fn assert_shows_png(browser: &Browser, png: &Path) {
    browser
        .wait_until(
            "window.texsearch.framesOfScreen > 3",
            "a few stimulus frames",
            Duration::from_secs(10),
        )
        .await;
    let (rx, ry, _, _) = browser.layout().await;
    let shot = image::load_from_memory(&browser.client.screenshot().await.unwrap())
        .unwrap()
        .to_rgba8();
    assert_eq!(
        shot.dimensions(),
        browser.canvas().await,
        "screenshot of the whole viewport"
    );
    let expected = image::open(png).unwrap().to_rgb8();
    let (x0, y0) = (rx as u32, ry as u32);
    assert!(
        x0 >= 2
            && y0 >= 2
            && x0 + expected.width() <= shot.width()
            && y0 + expected.height() <= shot.height(),
        "the {}×{} stimulus at ({x0}, {y0}) lies inside the {}×{} viewport",
        expected.width(),
        expected.height(),
        shot.width(),
        shot.height()
    );
    let mut differing = 0;
    let mut max_diff = 0i32;
    for (x, y, p) in expected.enumerate_pixels() {
        let s = shot.get_pixel(x0 + x, y0 + y);
        let d = (0..3)
            .map(|c| (i32::from(s[c]) - i32::from(p[c])).abs())
            .max()
            .unwrap();
        if d != 0 {
            differing += 1;
            max_diff = max_diff.max(d);
        }
    }
    assert_eq!(
        differing,
        0,
        "{differing} pixels of the stimulus area differ from {} (max by {max_diff})",
        png.display()
    );
    let bg = shot.get_pixel(x0 - 2, y0 - 2);
    assert_eq!((bg[0], bg[1], bg[2]), (128, 128, 128), "background grey");
}

/// Each session: one row per layout, each the sidecar's planned trial
/// (layout, condition, image), a condition of the set, the image the
/// browser showed, and a hit; the conditions rotate as the latin square
/// says: layout at square position `p` gets condition `(p + s) mod K` of
/// the set's order for subject number `s`, the positions a permutation of
/// the layouts. Returns each session's condition per layout.
fn assert_planned_hits_in_latin_square(
    manifest: &Manifest,
    sessions: &[Session],
) -> Vec<Vec<(String, Condition)>> {
    let conditions = manifest.condition_set().conditions();
    let k = conditions.len();
    let layouts: Vec<&str> = manifest.layout_ids().collect();
    let mut per_session = Vec::new();
    for session in sessions {
        let subject = &session.subject;
        let schedule = session.sidecar["schedule"].as_array().unwrap();
        assert_eq!(session.sidecar["status"], "complete", "subject {subject}");
        assert_eq!(session.rows.len(), layouts.len(), "one row per layout");
        assert_eq!(
            schedule.len(),
            layouts.len(),
            "one planned trial per layout"
        );
        assert_eq!(
            session.shown.len(),
            layouts.len(),
            "one stimulus per layout"
        );
        let number: usize = subject
            .trim_start_matches(|c: char| !c.is_ascii_digit())
            .parse()
            .unwrap();
        let mut seen = Vec::new();
        let mut positions = Vec::new();
        for ((row, planned), shown) in session.rows.iter().zip(schedule).zip(&session.shown) {
            let cell = |column| session.cell(row, column);
            assert_eq!(cell("subject"), subject);
            assert_eq!(cell("layout"), planned["layout"].as_str().unwrap());
            assert_eq!(cell("condition"), planned["condition"].as_str().unwrap());
            assert_eq!(cell("image"), planned["image"].as_str().unwrap());
            assert_eq!(cell("image"), shown, "the image the browser showed");
            assert_eq!((cell("outcome"), cell("hit")), ("hit", "1"), "{row:?}");
            let condition = Condition::named(cell("condition")).unwrap();
            let index = conditions
                .iter()
                .position(|c| *c == condition)
                .unwrap_or_else(|| panic!("{condition} is a condition of the set {conditions:?}"));
            assert!(
                manifest.images.iter().any(|i| i.file == cell("image")
                    && i.layout == cell("layout")
                    && i.condition == condition),
                "{} is the set's image of layout {} in {condition}",
                cell("image"),
                cell("layout")
            );
            positions.push((index + k - number % k) % k);
            seen.push((cell("layout").to_string(), condition));
        }
        positions.sort_unstable();
        assert_eq!(
            positions,
            (0..layouts.len()).collect::<Vec<_>>(),
            "subject {subject}: conditions {seen:?} are (position + {number}) mod {k} of {conditions:?}"
        );
        let mut played: Vec<&str> = seen.iter().map(|(l, _)| l.as_str()).collect();
        played.sort_unstable();
        let mut all = layouts.clone();
        all.sort_unstable();
        assert_eq!(played, all, "each layout once");
        per_session.push(seen);
    }
    per_session
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_participants_on_a_two_condition_set_see_its_pngs_and_both_conditions_on_every_layout()
{
    let _one = BROWSER_LOCK.lock().await;
    let (dir, out) = two_set();
    assert_ok(out);
    let (manifest, sessions) = run_sessions(dir.path(), "two-conditions", 2).await;
    let numbers: Vec<u32> = sessions
        .iter()
        .map(|s| s.subject.parse().unwrap())
        .collect();
    assert_eq!(numbers, [1, 2], "subject numbers 1 and 2");
    let seen = assert_planned_hits_in_latin_square(&manifest, &sessions);
    let plain = Condition::named("Plain").unwrap();
    let blurred = Condition::named("Blurred_surround-2").unwrap();
    for layout in manifest.layout_ids() {
        let mut got: Vec<Condition> = seen
            .iter()
            .flatten()
            .filter(|(l, _)| l == layout)
            .map(|(_, c)| *c)
            .collect();
        got.sort();
        let mut want = vec![plain, blurred];
        want.sort();
        assert_eq!(
            got, want,
            "layout {layout}: both conditions over the two subjects"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_participant_on_a_seven_condition_set_sees_its_pngs_in_the_latin_squares_conditions() {
    let _one = BROWSER_LOCK.lock().await;
    let (dir, out) = seven_set();
    assert_ok(out);
    let (manifest, sessions) = run_sessions(dir.path(), "seven-conditions", 1).await;
    assert_eq!(manifest.condition_set().conditions().len(), 7);
    let seen = assert_planned_hits_in_latin_square(&manifest, &sessions);
    let mut conditions: Vec<Condition> = seen[0].iter().map(|(_, c)| *c).collect();
    conditions.sort();
    conditions.dedup();
    assert_eq!(conditions.len(), 2, "two layouts, two conditions: {seen:?}");
}
