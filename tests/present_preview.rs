//! The experiment's own target preview image (`[preview] image`) through
//! the real window on a virtual display (Xvfb + openbox, input injected
//! with xdotool): the named image is on the screen, not a layout's
//! cut-out; at native size when it fits the preview area, scaled down with
//! its aspect ratio kept when it does not; its onset logged with its name;
//! the sidecar records its path and SHA-256.
//!
//! Needs `scripts/setup.d/present.sh` (Xvfb, openbox, xdotool, imagemagick,
//! Mesa); never skipped.

mod present_support;

use std::process::{Child, Stdio};
use std::sync::Mutex;
use std::time::Duration;

use present_support::*;

static SERIAL: Mutex<()> = Mutex::new(());

/// A lab whose experiment previews `image` (written beside it by `write`).
fn image_lab(write: impl FnOnce(&std::path::Path)) -> Lab {
    let lab = Lab::new(
        2,
        "[trial]\ntimeout_s = 30\n[preview]\nshow = \"once\"\nimage = \"pictures/look.png\"\n",
    );
    let dir = lab.dir.path().join("pictures");
    std::fs::create_dir_all(&dir).unwrap();
    write(&dir.join("look.png"));
    lab
}

fn start(display: &Display, lab: &Lab) -> Child {
    display
        .texsearch()
        .arg("run")
        .arg(&lab.experiment_path)
        .args(["--subject", "01"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Starts the session, leaves the instructions, waits for the preview's
/// onset (checking it names the image) and screenshots it.
fn preview_screenshot(display: &mut Display, lab: &Lab, child: &mut Child) -> image::RgbImage {
    let log = lab.file("01", 1, "_events.jsonl");
    let (_, seen) = wait_event(&log, child, 0, |e| onset(e, "instructions", None));
    display.key("space");
    let (e, _) = wait_event(&log, child, seen, |e| onset(e, "preview", None));
    assert_eq!(e["image"], "pictures/look.png", "{e}");
    assert!(e.get("layout").is_none(), "{e}");
    // The cursor out of the way of the picture.
    display.xdotool("mousemove 5 5");
    std::thread::sleep(Duration::from_millis(150));
    display.screenshot(&lab.dir.path().join("preview.png"))
}

fn stop(mut child: Child) {
    let _ = child.kill();
    let _ = child.wait();
}

#[test]
fn the_named_image_is_shown_at_native_size_and_recorded_in_the_sidecar() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut display = Display::start(SCREEN_W, SCREEN_H);
    // 100 × 60 px, every pixel different from its neighbours, nothing like
    // the stimulus set's patterns.
    let grey = |x: u32, y: u32| ((x * 37 + y * 11) % 251) as u8;
    let lab = image_lab(|path| {
        image::GrayImage::from_fn(100, 60, |x, y| image::Luma([grey(x, y)]))
            .save(path)
            .unwrap();
    });
    let mut child = start(&display, &lab);
    let shot = preview_screenshot(&mut display, &lab, &mut child);
    // Centred horizontally, its centre at 40% of the height:
    // x (800 − 100)/2 = 350, y 240 − 30 = 210.
    for y in 0..60u32 {
        for x in 0..100u32 {
            let g = grey(x, y);
            assert_eq!(
                shot.get_pixel(350 + x, 210 + y).0,
                [g, g, g],
                "preview pixel ({x}, {y})"
            );
        }
    }
    // Background just outside it.
    for (x, y) in [(349, 240), (450, 240), (400, 209), (400, 270)] {
        assert_eq!(shot.get_pixel(x, y).0, [128; 3], "({x}, {y})");
    }
    let sidecar = sidecar(&lab, "01");
    let file = lab.dir.path().join("pictures/look.png");
    assert_eq!(
        sidecar["preview_image"]["sha256"],
        sha256(&std::fs::read(&file).unwrap())
    );
    let recorded = std::path::PathBuf::from(sidecar["preview_image"]["path"].as_str().unwrap());
    assert_eq!(
        recorded.canonicalize().unwrap(),
        file.canonicalize().unwrap()
    );
    // A click leaves the preview for the first trial's dot.
    display.click(50.0, 50.0);
    let log = lab.file("01", 1, "_events.jsonl");
    wait_event(&log, &mut child, 0, |e| onset(e, "calibration", Some(1)));
    stop(child);
}

#[test]
fn a_larger_image_is_scaled_down_to_the_preview_area_with_its_aspect_ratio() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut display = Display::start(SCREEN_W, SCREEN_H);
    // 1600 × 400: dark left half, light right half. The preview area on
    // 800 × 600 is 720 × 300; the width binds (0.45), so 720 × 180 at
    // x 40, y 240 − 90 = 150.
    let lab = image_lab(|path| {
        image::GrayImage::from_fn(1600, 400, |x, _| {
            image::Luma([if x < 800 { 40 } else { 220 }])
        })
        .save(path)
        .unwrap();
    });
    let mut child = start(&display, &lab);
    let shot = preview_screenshot(&mut display, &lab, &mut child);
    let at = |x: u32, y: u32| shot.get_pixel(x, y).0;
    // Inside each half, away from the edges: that half's grey.
    for y in [152, 240, 327] {
        for x in [42, 220, 395] {
            assert_eq!(at(x, y), [40; 3], "({x}, {y})");
        }
        for x in [405, 580, 757] {
            assert_eq!(at(x, y), [220; 3], "({x}, {y})");
        }
    }
    // Its extent: background right outside 40..760 × 150..330.
    for (x, y) in [(38, 240), (761, 240), (220, 148), (580, 331)] {
        assert_eq!(at(x, y), [128; 3], "({x}, {y})");
    }
    stop(child);
}
