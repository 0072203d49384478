//! Photographs of another aspect ratio than the stimulus: the emphasis must
//! stay inside the photograph. A real photograph (scikit-image's
//! chelsea.jpg) is cropped to 16:9, 9:16, 1:1 and 4:3 and generated as one
//! set at 512×384; in every condition the letterbox bars are exactly the
//! canvas grey, and the photograph's outermost 16 px change from the
//! Original no more than the photograph's interior does at the same
//! distance from the regions (no halo along the edge, which the pyramid's
//! periodic filters made when they read the bars or the opposite edge).
//! The manifest traces the set to its inputs and counts clipped pixels.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use texsearch::condition::Condition;
use texsearch::stimuli::generate::{generate, GenerateOptions, LayoutSource};
use texsearch::stimuli::manifest::{LayoutEntry, Manifest, PhotoArea};

const WIDTH_PX: u32 = 512;
const HEIGHT_PX: u32 = 384;
/// The canvas grey around a photograph.
const CANVAS: u8 = 128;
/// The edge band whose change is compared with the interior's.
const EDGE_BAND_PX: usize = 16;

/// One cropped photograph: id, crop of chelsea.jpg (x, y, w, h), and the
/// target and distractor ellipses `(cx, cy, r)` in the crop's pixels, away
/// from every edge of the crop.
struct Crop {
    id: &'static str,
    crop: (u32, u32, u32, u32),
    target: (u32, u32, u32),
    distractor: (u32, u32, u32),
}

const CROPS: [Crop; 4] = [
    Crop {
        id: "wide-16x9",
        crop: (1, 24, 448, 252),
        target: (316, 110, 24),
        distractor: (171, 89, 22),
    },
    Crop {
        id: "tall-9x16",
        crop: (240, 0, 168, 299),
        target: (77, 60, 24),
        distractor: (84, 240, 20),
    },
    Crop {
        id: "square-1x1",
        crop: (120, 0, 300, 300),
        target: (215, 134, 24),
        distractor: (52, 113, 22),
    },
    Crop {
        id: "classic-4x3",
        crop: (25, 0, 400, 300),
        target: (292, 134, 24),
        distractor: (147, 113, 22),
    },
];

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/photos")
}

/// The crops written as colour PNGs, their layouts file, and the set made
/// from it: once for every test of this file.
fn letterbox_set() -> &'static (tempfile::TempDir, Manifest) {
    static SET: OnceLock<(tempfile::TempDir, Manifest)> = OnceLock::new();
    SET.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let photo = image::open(fixtures().join("chelsea.jpg"))
            .unwrap()
            .to_rgb8();
        std::fs::create_dir(dir.path().join("photos")).unwrap();
        let mut toml = format!("width_px = {WIDTH_PX}\nheight_px = {HEIGHT_PX}\n");
        for c in &CROPS {
            let (x, y, w, h) = c.crop;
            let cropped = image::imageops::crop_imm(&photo, x, y, w, h).to_image();
            cropped
                .save(dir.path().join(format!("photos/{}.png", c.id)))
                .unwrap();
            let e = |(cx, cy, r): (u32, u32, u32)| {
                format!("{{ ellipse = {{ cx = {cx}, cy = {cy}, rx = {r}, ry = {r} }} }}")
            };
            toml += &format!(
                "\n[[layout]]\nid = \"{}\"\nphoto = \"photos/{}.png\"\ntarget = {}\ndistractors = [{}]\n",
                c.id,
                c.id,
                e(c.target),
                e(c.distractor)
            );
        }
        std::fs::write(dir.path().join("layouts.toml"), toml).unwrap();
        let mut options = GenerateOptions::new(dir.path().join("set"));
        options.jobs = 2;
        let source = LayoutSource::File(dir.path().join("layouts.toml"));
        let manifest = generate(&source, &options, &|_| {}).unwrap();
        (dir, manifest)
    })
}

fn grey(path: &Path) -> image::GrayImage {
    image::open(path).unwrap().into_luma8()
}

fn image_of(layout: &str, condition: Condition) -> image::GrayImage {
    let (dir, _) = letterbox_set();
    grey(&dir.path().join(format!("set/{layout}_{condition}.png")))
}

fn layout<'a>(manifest: &'a Manifest, id: &str) -> &'a LayoutEntry {
    manifest.layouts.iter().find(|l| l.id == id).unwrap()
}

#[test]
fn each_photograph_is_placed_where_its_aspect_ratio_puts_it() {
    let (_, manifest) = letterbox_set();
    let area = |id: &str| layout(manifest, id).photo_area.unwrap();
    // 448×252 · 512/448 = 512×288, centred vertically.
    assert_eq!(
        area("wide-16x9"),
        PhotoArea {
            x_px: 0,
            y_px: 48,
            width_px: 512,
            height_px: 288
        }
    );
    // 168×299 · 384/299 = 216×384, centred horizontally.
    assert_eq!(area("tall-9x16").height_px, 384);
    assert_eq!(area("tall-9x16").width_px, 216);
    assert_eq!(area("square-1x1").width_px, 384);
    assert_eq!(
        area("classic-4x3"),
        PhotoArea {
            x_px: 0,
            y_px: 0,
            width_px: 512,
            height_px: 384
        }
    );
}

#[test]
fn the_bars_are_the_canvas_grey_in_every_condition() {
    let (_, manifest) = letterbox_set();
    for c in &CROPS {
        let area = layout(manifest, c.id).photo_area.unwrap();
        for condition in Condition::THESIS {
            let img = image_of(c.id, condition);
            let mut off = 0;
            let mut bar_px = 0;
            for (x, y, p) in img.enumerate_pixels() {
                if !area.contains(x as usize, y as usize) {
                    bar_px += 1;
                    off += usize::from(p[0] != CANVAS);
                }
            }
            assert_eq!(
                off, 0,
                "{} {condition}: {off} of {bar_px} bar pixels are not {CANVAS}",
                c.id
            );
        }
    }
}

/// The change from the Original over the photograph's pixels at a
/// distance in `band` (pixels, from its nearest edge) and farther than
/// 48 px from the regions' boxes, relative to the Original's texture there:
/// the sum of absolute differences over the sum of gradient magnitudes
/// (central differences). Away from the regions a condition scales the
/// photograph's texture, so its change follows the texture the pixels hold;
/// the ratio makes the edge band and the interior comparable whatever each
/// shows.
fn relative_change_in_band(
    layout: &LayoutEntry,
    original: &image::GrayImage,
    modified: &image::GrayImage,
    band: std::ops::Range<usize>,
) -> f64 {
    let a = layout.photo_area.unwrap();
    let boxes: Vec<_> = std::iter::once(&layout.target)
        .chain(&layout.distractors)
        .map(|r| r.bbox)
        .collect();
    let px = |img: &image::GrayImage, x: usize, y: usize| {
        f64::from(img.get_pixel(x as u32, y as u32)[0])
    };
    let (mut change, mut texture, mut n) = (0.0, 0.0, 0usize);
    for y in a.y_px + 1..a.y_px + a.height_px - 1 {
        for x in a.x_px + 1..a.x_px + a.width_px - 1 {
            let edge = (x - a.x_px)
                .min(a.x_px + a.width_px - 1 - x)
                .min(y - a.y_px)
                .min(a.y_px + a.height_px - 1 - y);
            if !band.contains(&edge) {
                continue;
            }
            let (fx, fy) = (x as f64 + 0.5, y as f64 + 0.5);
            let near = boxes.iter().any(|b| {
                fx > b.x0 - 48.0 && fx < b.x1 + 48.0 && fy > b.y0 - 48.0 && fy < b.y1 + 48.0
            });
            if near {
                continue;
            }
            change += (px(original, x, y) - px(modified, x, y)).abs();
            let gx = (px(original, x + 1, y) - px(original, x - 1, y)) / 2.0;
            let gy = (px(original, x, y + 1) - px(original, x, y - 1)) / 2.0;
            texture += gx.hypot(gy);
            n += 1;
        }
    }
    assert!(n > 500, "{}: only {n} pixels in band {band:?}", layout.id);
    change / texture
}

#[test]
fn the_photographs_edge_changes_no_more_than_its_interior() {
    let (_, manifest) = letterbox_set();
    for c in &CROPS {
        let l = layout(manifest, c.id);
        let original = image_of(c.id, Condition::ORIGINAL);
        for condition in [Condition::SHARP, Condition::SHARPER] {
            // The conditions that change the rest of the image (ks −1, −2
            // there); Blurry and Blurrier leave it alone.
            let modified = image_of(c.id, condition);
            let edge = relative_change_in_band(l, &original, &modified, 1..EDGE_BAND_PX);
            let interior =
                relative_change_in_band(l, &original, &modified, EDGE_BAND_PX..3 * EDGE_BAND_PX);
            assert!(
                edge <= interior * 1.25,
                "{} {condition}: the outermost {EDGE_BAND_PX} px change by {edge:.4} of their \
                 texture, the interior by {interior:.4}",
                c.id
            );
        }
        for condition in [Condition::BLURRY, Condition::BLURRIER] {
            // Far from the regions these change nothing but rounding.
            let modified = image_of(c.id, condition);
            let a = l.photo_area.unwrap();
            let (x, y) = (a.x_px + 2, a.y_px + a.height_px - 3);
            let d = i16::from(original.get_pixel(x as u32, y as u32)[0])
                - i16::from(modified.get_pixel(x as u32, y as u32)[0]);
            assert!(d.abs() <= 1, "{} {condition}: corner changed by {d}", c.id);
        }
    }
}

#[test]
fn the_manifest_traces_every_photograph_and_the_layouts_file_by_hash() {
    let (dir, manifest) = letterbox_set();
    let sha = |p: &Path| texsearch::provenance::sha256_hex(&std::fs::read(p).unwrap());
    let file = manifest.layouts_file.as_ref().expect("the layouts file");
    assert_eq!(file.sha256, sha(&dir.path().join("layouts.toml")));
    for c in &CROPS {
        let l = layout(manifest, c.id);
        // Relative to the layouts file, not to the working directory.
        assert_eq!(l.source, format!("photos/{}.png", c.id));
        assert_eq!(
            l.source_sha256.as_deref(),
            Some(sha(&dir.path().join(&l.source)).as_str())
        );
    }
}

#[test]
fn clipped_pixels_are_counted_per_part_of_every_image() {
    let (_, manifest) = letterbox_set();
    for image in &manifest.images {
        let k = image.clipped.expect("clipped pixels recorded");
        let png = image_of(&image.layout, image.condition);
        // A clipped pixel is drawn at 0 or 255.
        let extreme = png.pixels().filter(|p| p[0] == 0 || p[0] == 255).count();
        assert!(k.image.pixels <= extreme, "{}: {k:?}", image.file);
        assert!(k.target.pixels + k.distractors.pixels <= k.image.pixels);
        let total = (WIDTH_PX * HEIGHT_PX) as f64;
        assert!((k.image.fraction - k.image.pixels as f64 / total).abs() <= 5e-10);
        assert!((0.0..=1.0).contains(&k.target.fraction));
        if image.condition == Condition::ORIGINAL {
            assert_eq!(k.image.pixels, 0, "{}", image.file);
        }
    }
}
