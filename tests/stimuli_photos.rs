//! Real photographs through `generate`: the path a lab takes with its own
//! camera's files. The fixtures (tests/fixtures/photos/, made by
//! scripts/fixtures/make_photo_fixtures.py from scikit-image's public-domain
//! photographs) cover a larger and a smaller grey PNG of odd sizes, a colour
//! JPEG, a 16-bit portrait PNG, a palette PNG and a JPEG stored rotated with
//! EXIF Orientation 6. Each fitted Original is compared with Pillow's Lanczos
//! resampling of the same photograph.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use texsearch::condition::Condition;
use texsearch::stimuli::generate::{generate, GenerateOptions, LayoutSource, PREVIEW_MARGIN_PX};
use texsearch::stimuli::manifest::Manifest;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/photos")
}

/// The fixtures' set, generated once for all tests of this file.
fn photo_set() -> &'static (tempfile::TempDir, Manifest) {
    static SET: OnceLock<(tempfile::TempDir, Manifest)> = OnceLock::new();
    SET.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let mut options = GenerateOptions::new(dir.path().join("set"));
        options.jobs = 2;
        let source = LayoutSource::File(fixtures().join("layouts.toml"));
        let manifest = generate(&source, &options, &|_| {}).unwrap();
        (dir, manifest)
    })
}

fn grey(path: &Path) -> image::GrayImage {
    match image::open(path).unwrap() {
        image::DynamicImage::ImageLuma8(g) => g,
        other => panic!("{} is {:?}, not 8-bit grey", path.display(), other.color()),
    }
}

/// Photo area (x0, y0, width, height) of each fixture in the 256×192
/// stimulus, from its upright size.
fn photo_area(id: &str) -> (u32, u32, u32, u32) {
    match id {
        "coins" => (6, 0, 243, 192),            // 384×303 · 0.634
        "camera-small" => (0, 0, 256, 192),     // 151×113 · 1.695
        "chelsea" => (0, 11, 256, 170),         // 451×300 · 0.568
        "astronaut-16bit" => (61, 0, 133, 192), // 161×233 · 0.824, portrait
        "coffee-palette" => (0, 10, 256, 171),  // 301×201 · 0.850
        "rocket-exif6" => (0, 11, 256, 170),    // upright 320×213 · 0.8
        other => panic!("unknown fixture {other}"),
    }
}

#[test]
fn every_photograph_is_fitted_like_pillows_lanczos() {
    let (dir, manifest) = photo_set();
    assert_eq!(manifest.layouts.len(), 6);
    for layout in &manifest.layouts {
        let ours = grey(
            &dir.path()
                .join("set")
                .join(format!("{}_Original.png", layout.id)),
        );
        let reference = grey(&fixtures().join(format!("{}_fitted.png", layout.id)));
        assert_eq!(ours.dimensions(), (256, 192));
        let (x0, y0, w, h) = photo_area(&layout.id);
        assert_eq!(
            (layout.transform.offset_x_px, layout.transform.offset_y_px),
            (f64::from(x0), f64::from(y0)),
            "{}",
            layout.id
        );
        let mut sum = 0.0;
        for y in y0..y0 + h {
            for x in x0..x0 + w {
                let (a, b) = (ours.get_pixel(x, y)[0], reference.get_pixel(x, y)[0]);
                sum += (f64::from(a) - f64::from(b)).abs();
            }
        }
        let mad = sum / f64::from(w * h);
        assert!(mad <= 1.5, "{}: MAD {mad:.3} grey levels", layout.id);
        // The photograph is there: not a flat field (the defect was 0/1 grey
        // levels everywhere), and its mean is Pillow's.
        let mean = |img: &image::GrayImage| {
            let mut s = 0.0;
            for y in y0..y0 + h {
                for x in x0..x0 + w {
                    s += f64::from(img.get_pixel(x, y)[0]);
                }
            }
            s / f64::from(w * h)
        };
        assert!(
            (mean(&ours) - mean(&reference)).abs() < 1.0,
            "{}",
            layout.id
        );
        // The canvas around it is the canvas grey.
        if x0 > 0 {
            assert_eq!(ours.get_pixel(0, 96)[0], 128, "{}", layout.id);
        }
        if y0 > 0 {
            assert_eq!(ours.get_pixel(128, 0)[0], 128, "{}", layout.id);
        }
    }
}

#[test]
fn target_contrast_rises_from_blurrier_to_sharper_on_every_photograph() {
    let (_, manifest) = photo_set();
    for layout in &manifest.layouts {
        let c: Vec<f64> = Condition::THESIS_EMPHASIS_ORDER
            .iter()
            .map(|c| layout.texture_contrast[c])
            .collect();
        assert!(c.windows(2).all(|p| p[0] < p[1]), "{}: {c:?}", layout.id);
    }
}

#[test]
fn the_exif_rotated_jpeg_is_used_upright() {
    let (_, manifest) = photo_set();
    let rocket = manifest
        .layouts
        .iter()
        .find(|l| l.id == "rocket-exif6")
        .unwrap();
    // Upright 320×213 is landscape: letterboxed at scale 0.8, not a
    // pillarboxed 213×320 portrait at 0.6.
    assert_eq!(rocket.transform.scale, 0.8);
    assert_eq!(rocket.transform.offset_x_px, 0.0);
}

#[test]
fn every_layout_has_a_target_preview_listed_with_its_hash() {
    let (dir, manifest) = photo_set();
    for layout in &manifest.layouts {
        let preview = layout.target_preview.as_ref().expect("a preview");
        assert_eq!(preview.file, format!("{}_target.png", layout.id));
        let path = dir.path().join("set").join(&preview.file);
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(texsearch::provenance::sha256_hex(&bytes), preview.sha256);
        let image = grey(&path);
        let b = layout.target.bbox;
        // Bounding box plus the margin on each side (no side is clipped here).
        let expected_w = ((b.x1 + PREVIEW_MARGIN_PX).ceil() - (b.x0 - PREVIEW_MARGIN_PX).floor())
            .min(256.0 - (b.x0 - PREVIEW_MARGIN_PX).floor().max(0.0));
        assert!(
            (f64::from(image.width()) - expected_w).abs() <= 1.0,
            "{}: {} vs {expected_w}",
            layout.id,
            image.width()
        );
        // Outside the (elliptical) target, at the corners: background grey.
        let (w, h) = image.dimensions();
        for (x, y) in [(0, 0), (w - 1, 0), (0, h - 1), (w - 1, h - 1)] {
            assert_eq!(image.get_pixel(x, y)[0], 128, "{} at {x},{y}", layout.id);
        }
        // Inside, the Original's pixels.
        let original = grey(
            &dir.path()
                .join("set")
                .join(format!("{}_Original.png", layout.id)),
        );
        let (cx, cy) = ((b.x0 + b.x1) / 2.0, (b.y0 + b.y1) / 2.0);
        let x0 = (b.x0 - PREVIEW_MARGIN_PX).floor().max(0.0);
        let y0 = (b.y0 - PREVIEW_MARGIN_PX).floor().max(0.0);
        assert_eq!(
            image.get_pixel((cx - x0) as u32, (cy - y0) as u32)[0],
            original.get_pixel(cx as u32, cy as u32)[0],
            "{}",
            layout.id
        );
    }
}

#[test]
fn a_labelme_file_given_directly_is_a_set_of_one_layout() {
    let (_, from_toml) = photo_set();
    let dir = tempfile::tempdir().unwrap();
    let mut options = GenerateOptions::new(dir.path().join("coins"));
    options.jobs = 1;
    let source = LayoutSource::File(fixtures().join("coins.json"));
    let manifest = generate(&source, &options, &|_| {}).unwrap();
    assert_eq!(manifest.layouts.len(), 1);
    let direct = &manifest.layouts[0];
    assert_eq!(direct.id, "coins");
    // 1024×768 by default: a bigger fit of the same photograph and regions.
    assert_eq!((manifest.width_px, manifest.height_px), (1024, 768));
    let small = from_toml.layouts.iter().find(|l| l.id == "coins").unwrap();
    let ratio = direct.transform.scale / small.transform.scale;
    assert!((ratio - 4.0).abs() < 0.02, "{ratio}");
    assert_eq!(direct.distractors.len(), 1);
}
