//! Fixtures for the presenter tests: a stimulus set of textured grey PNGs
//! with known targets, an experiment file, and a virtual X display (Xvfb +
//! openbox) with xdotool to drive `texsearch run` like a subject would.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use texsearch::stimuli::manifest::{Manifest, Region};

/// Stimulus size of the fixture set.
pub const WIDTH_PX: u32 = 320;
/// Stimulus height of the fixture set.
pub const HEIGHT_PX: u32 = 240;

/// The target of layout `i`: a 40×40 square, placed per layout, with its
/// centre on a whole pixel.
pub fn target(i: usize) -> Region {
    let x0 = 30.0 + (i % 3) as f64 * 90.0;
    let y0 = 20.0 + (i % 2) as f64 * 120.0;
    Region::from_polygon(vec![
        [x0, y0],
        [x0 + 40.0, y0],
        [x0 + 40.0, y0 + 40.0],
        [x0, y0 + 40.0],
    ])
}

/// The centre of a region's bounding box, stimulus pixels.
pub fn centre(region: &Region) -> (f64, f64) {
    let b = &region.bbox;
    ((b.x0 + b.x1) / 2.0, (b.y0 + b.y1) / 2.0)
}

/// A textured image: every grey level appears, neighbours differ, and each
/// layout and condition has its own pattern.
pub fn pattern(width_px: u32, height_px: u32, seed: u32) -> image::GrayImage {
    image::GrayImage::from_fn(width_px, height_px, |x, y| {
        image::Luma([pattern_grey(x, y, seed)])
    })
}

/// [`pattern`]'s grey level at `(x, y)`.
pub fn pattern_grey(x: u32, y: u32, seed: u32) -> u8 {
    let v = (x.wrapping_mul(37) ^ y.wrapping_mul(101)).wrapping_add(seed.wrapping_mul(53));
    (v % 256) as u8
}

#[path = "../fake_set/mod.rs"]
mod fake_set;
#[allow(unused_imports)]
pub use fake_set::sha256;

/// Margin of a target preview around the target, as `texsearch generate`
/// cuts it.
pub const PREVIEW_MARGIN_PX: u32 = texsearch::stimuli::generate::PREVIEW_MARGIN_PX as u32;

/// Writes a stimulus set of `layouts` layouts (`L01`, ...) into `dir`,
/// with the target previews `texsearch generate` makes: the target's box
/// plus [`PREVIEW_MARGIN_PX`] cut out of the Original, grey 128 outside the
/// (square) target.
pub fn write_stimulus_set(dir: &Path, layouts: usize) -> Manifest {
    fake_set::FakeSet {
        width_px: WIDTH_PX,
        height_px: HEIGHT_PX,
        generator: "texsearch present tests",
        target,
        grey: |i, k, x, y| pattern_grey(x, y, (i * 5 + k) as u32),
        preview_margin_px: Some(PREVIEW_MARGIN_PX),
    }
    .write(dir, layouts)
}

/// A temporary lab: a stimulus set and an experiment file beside it.
pub struct Lab {
    pub dir: tempfile::TempDir,
    pub experiment_path: PathBuf,
    pub manifest: Manifest,
}

impl Lab {
    /// A lab with `layouts` layouts and extra TOML appended to the experiment.
    pub fn new(layouts: usize, extra_toml: &str) -> Lab {
        let dir = tempfile::tempdir().unwrap();
        let manifest = write_stimulus_set(&dir.path().join("set"), layouts);
        let experiment_path = dir.path().join("exp.toml");
        std::fs::write(
            &experiment_path,
            format!("name = \"texture-search\"\nstimulus_set = \"set\"\nseed = 99\n{extra_toml}"),
        )
        .unwrap();
        Lab {
            dir,
            experiment_path,
            manifest,
        }
    }

    /// The data folder (the experiment's default).
    pub fn data_dir(&self) -> PathBuf {
        self.dir.path().join("texture-search").join("data")
    }

    /// A session's file `sub-<subject>_ses-<session><suffix>`.
    pub fn file(&self, subject: &str, session: u32, suffix: &str) -> PathBuf {
        self.data_dir()
            .join(format!("sub-{subject}_ses-{session}{suffix}"))
    }
}

/// The `texsearch` binary under test.
pub fn texsearch() -> Command {
    Command::new(env!("CARGO_BIN_EXE_texsearch"))
}

/// A virtual X display with a window manager, torn down on drop.
pub struct Display {
    pub name: String,
    pub width_px: u32,
    pub height_px: u32,
    xvfb: Child,
    wm: Child,
    /// `xdotool -`: one xdotool reading commands from its stdin, so an
    /// injected event costs a pipe write, not a process start (which
    /// takes 40–130 ms on a loaded machine).
    driver: Child,
    pub runtime_dir: tempfile::TempDir,
}

impl Display {
    /// Starts Xvfb (`width × height`, 24-bit) on a free display number and
    /// openbox on it; waits until both answer.
    pub fn start(width_px: u32, height_px: u32) -> Display {
        let base = 100 + std::process::id() % 400;
        let (number, xvfb) = (0..200)
            .map(|k| (base + k * 7) % 900 + 100)
            .find_map(|n| {
                if Path::new(&format!("/tmp/.X{n}-lock")).exists() {
                    return None;
                }
                let child = Command::new("Xvfb")
                    .arg(format!(":{n}"))
                    .args(["-screen", "0", &format!("{width_px}x{height_px}x24")])
                    .args(["-nolisten", "tcp", "-noreset"])
                    .stdout(Stdio::null())
                    .stderr(Stdio::null())
                    .spawn()
                    .expect("Xvfb runs (scripts/setup.d/present.sh installs it)");
                Some((n, child))
            })
            .expect("a free X display number");
        let name = format!(":{number}");
        wait_for(Duration::from_secs(10), "Xvfb to answer", || {
            Command::new("xdpyinfo")
                .args(["-display", &name])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success())
        });
        let runtime_dir = tempfile::tempdir().unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(runtime_dir.path(), std::fs::Permissions::from_mode(0o700))
            .unwrap();
        let wm = Command::new("openbox")
            .env("DISPLAY", &name)
            .env("XDG_RUNTIME_DIR", runtime_dir.path())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("openbox runs");
        wait_for(
            Duration::from_secs(10),
            "openbox to manage the screen",
            || {
                Command::new("xprop")
                    .args(["-display", &name, "-root", "_NET_SUPPORTING_WM_CHECK"])
                    .output()
                    .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains("window id"))
            },
        );
        let driver = Command::new("xdotool")
            .arg("-")
            .env("DISPLAY", &name)
            .stdin(Stdio::piped())
            .spawn()
            .expect("xdotool runs");
        Display {
            name,
            width_px,
            height_px,
            xvfb,
            wm,
            driver,
            runtime_dir,
        }
    }

    /// `texsearch` with this display in its environment.
    pub fn texsearch(&self) -> Command {
        let mut c = texsearch();
        c.env("DISPLAY", &self.name)
            .env("XDG_RUNTIME_DIR", self.runtime_dir.path())
            .env_remove("WAYLAND_DISPLAY");
        c
    }

    /// Sends one xdotool command line (e.g. `key Escape`); it runs at once.
    pub fn xdotool(&mut self, command: &str) {
        use std::io::Write;
        let stdin = self.driver.stdin.as_mut().expect("xdotool's stdin");
        stdin
            .write_all(format!("{command}\n").as_bytes())
            .and_then(|()| stdin.flush())
            .expect("xdotool is running");
    }

    /// Moves the pointer to screen pixel `(x, y)` and clicks the left button.
    pub fn click(&mut self, x: f64, y: f64) {
        self.xdotool(&format!("mousemove {} {} click 1", x.round(), y.round()));
    }

    /// Presses and releases a key (xdotool key name, e.g. `Escape`, `space`, `q`).
    pub fn key(&mut self, key: &str) {
        self.xdotool(&format!("key {key}"));
    }

    /// A screenshot of the whole screen.
    pub fn screenshot(&self, path: &Path) -> image::RgbImage {
        let status = Command::new("import")
            .args(["-display", &self.name, "-window", "root"])
            .arg(path)
            .status()
            .expect("imagemagick import runs");
        assert!(status.success());
        image::open(path).unwrap().to_rgb8()
    }
}

impl Drop for Display {
    fn drop(&mut self) {
        drop(self.driver.stdin.take());
        let _ = self.driver.kill();
        let _ = self.driver.wait();
        let _ = self.wm.kill();
        let _ = self.wm.wait();
        let _ = self.xvfb.kill();
        let _ = self.xvfb.wait();
    }
}

/// Polls `ready` every 5 ms until it holds; panics after `timeout`.
pub fn wait_for(timeout: Duration, what: &str, mut ready: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ready() {
        assert!(start.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Waits for `child` (a `texsearch` process) to exit; panics after 15 s.
pub fn wait_exit(child: &mut std::process::Child) {
    wait_for(Duration::from_secs(15), "texsearch to exit", || {
        child.try_wait().unwrap().is_some()
    });
}

/// The event log's lines as JSON values (a torn last line is skipped).
pub fn events(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// How long [`wait_event`] and [`press_until`] wait in all.
const EVENT_TIMEOUT: Duration = Duration::from_secs(20);

/// Waits until the event log has an event matching `wanted` beyond the
/// first `seen` events; returns it and the new count. Panics (with the log)
/// after 20 s, or at once if `child` exited.
pub fn wait_event(
    path: &Path,
    child: &mut Child,
    seen: usize,
    wanted: impl Fn(&serde_json::Value) -> bool,
) -> (serde_json::Value, usize) {
    poll_event(path, child, seen, &wanted, EVENT_TIMEOUT)
        .unwrap_or_else(|| panic!("timed out waiting for an event; log: {:#?}", events(path)))
}

/// Presses `key` on `display` until an event that `wanted` accepts is
/// logged after the first `seen`, again every half second: a key pressed
/// while the window manager is still giving the new window the focus is
/// lost. Only for keys the next screen ignores (Space at the calibration
/// dot, D once the session has ended). Returns as [`wait_event`].
pub fn press_until(
    display: &mut Display,
    key: &str,
    path: &Path,
    child: &mut Child,
    seen: usize,
    wanted: impl Fn(&serde_json::Value) -> bool,
) -> (serde_json::Value, usize) {
    let start = Instant::now();
    loop {
        display.key(key);
        if let Some(found) = poll_event(path, child, seen, &wanted, Duration::from_millis(500)) {
            return found;
        }
        assert!(
            start.elapsed() < EVENT_TIMEOUT,
            "timed out pressing {key}; log: {:#?}",
            events(path)
        );
    }
}

/// The first event beyond the first `seen` that `wanted` accepts, and the
/// new count, if one is logged `within` the given time. Panics (with the
/// log) if `child` exits meanwhile.
fn poll_event(
    path: &Path,
    child: &mut Child,
    seen: usize,
    wanted: &impl Fn(&serde_json::Value) -> bool,
    within: Duration,
) -> Option<(serde_json::Value, usize)> {
    let start = Instant::now();
    loop {
        let all = events(path);
        if let Some((i, e)) = all.iter().enumerate().skip(seen).find(|(_, e)| wanted(e)) {
            return Some((e.clone(), i + 1));
        }
        if let Ok(Some(status)) = child.try_wait() {
            panic!("texsearch exited ({status}) while waiting; log: {all:#?}");
        }
        if start.elapsed() >= within {
            return None;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// Whether `e` is the onset of screen `screen` (and trial `trial`, if given).
pub fn onset(e: &serde_json::Value, screen: &str, trial: Option<u64>) -> bool {
    e["event"] == "screen_onset" && e["screen"] == screen && trial.is_none_or(|t| e["trial"] == t)
}

/// The rows of a CSV as maps from column to value.
pub fn csv_rows(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let mut reader = csv::Reader::from_path(path).unwrap();
    let header: Vec<String> = reader.headers().unwrap().iter().map(String::from).collect();
    reader
        .records()
        .map(|r| {
            header
                .iter()
                .cloned()
                .zip(r.unwrap().iter().map(String::from))
                .collect()
        })
        .collect()
}

/// The virtual screen of the window tests.
pub const SCREEN_W: u32 = 800;
/// See [`SCREEN_W`].
pub const SCREEN_H: u32 = 600;
/// Where the 320×240 stimulus sits on the 800×600 screen.
pub const RECT_X: f64 = 240.0;
/// See [`RECT_X`].
pub const RECT_Y: f64 = 180.0;
/// The screen's centre (the fixation dot).
pub const CENTRE: (f64, f64) = (400.0, 300.0);

/// The sidecar of `subject`'s session 1.
pub fn sidecar(lab: &Lab, subject: &str) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(lab.file(subject, 1, ".json")).unwrap()).unwrap()
}

/// The target centre of trial `trial` (1-based) on the screen, from the
/// sidecar's schedule.
pub fn target_on_screen(lab: &Lab, subject: &str, trial: usize) -> (f64, f64) {
    let layout = sidecar(lab, subject)["schedule"][trial - 1]["layout"]
        .as_str()
        .unwrap()
        .to_string();
    let i: usize = layout[1..].parse::<usize>().unwrap() - 1;
    let (x, y) = centre(&target(i));
    (RECT_X + x, RECT_Y + y)
}
