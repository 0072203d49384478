//! The saliency model on the classic search displays of the visual-search
//! literature (feature singletons pop out, a conjunction does not), its
//! invariance to a global grey offset, and saliency in `texsearch generate`.

use std::path::{Path, PathBuf};

use texsearch::stimuli::generate::{generate, GenerateOptions, LayoutSource};
use texsearch::stimuli::manifest::{Manifest, MANIFEST_FILE};
use texsearch::stimuli::region::{rasterize_polygon, rectangle_polygon, SoftMask};
use texsearch::stimuli::saliency::{rank_by_mean, region_saliency, saliency_map};
use texsearch::texture::Plane;

const W: usize = 1024;
const H: usize = 768;
const FIELD: f32 = 128.0;

/// One item of a display: its centre and how it is drawn.
#[derive(Clone, Copy)]
enum Item {
    /// A bar 48 × 10 px, vertical or horizontal, of this grey.
    Bar { vertical: bool, grey: f32 },
    /// A disc of radius 20 px of this grey.
    Disc { grey: f32 },
}

/// The centres of a 6 × 4 grid of items, 160 px apart.
fn grid() -> Vec<(f64, f64)> {
    let mut centres = Vec::new();
    for row in 0..4 {
        for column in 0..6 {
            centres.push((112.0 + 160.0 * column as f64, 144.0 + 160.0 * row as f64));
        }
    }
    centres
}

/// Index of the target in [`grid`]: an inner place, away from the borders.
const TARGET: usize = 6 + 3;

/// A display: the field grey, `item(i)` at grid place `i`.
fn display(item: impl Fn(usize) -> Item) -> Plane {
    let centres = grid();
    let mut image = Plane::filled(W, H, FIELD);
    for (i, &(cx, cy)) in centres.iter().enumerate() {
        let (x0, y0) = (cx as usize - 24, cy as usize - 24);
        for y in y0..y0 + 48 {
            for x in x0..x0 + 48 {
                let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                let (inside, grey) = match item(i) {
                    Item::Bar { vertical, grey } => {
                        let (along, across) = if vertical { (dy, dx) } else { (dx, dy) };
                        (along.abs() < 24.0 && across.abs() < 5.0, grey)
                    }
                    Item::Disc { grey } => (dx.hypot(dy) < 20.0, grey),
                };
                if inside {
                    image.data_mut()[y * W + x] = grey;
                }
            }
        }
    }
    image
}

/// Every item's annotated region: the 48 × 48 square around it.
fn regions() -> Vec<SoftMask> {
    grid()
        .iter()
        .map(|&(cx, cy)| {
            rasterize_polygon(&rectangle_polygon(cx - 24.0, cy - 24.0, 48.0, 48.0), W, H)
        })
        .collect()
}

/// The mean saliency of every item of `image`, and the target's rank.
fn item_saliency(image: &Plane) -> (Vec<f64>, usize) {
    let map = saliency_map(image).at_size(W, H);
    let means: Vec<f64> = regions()
        .iter()
        .map(|mask| region_saliency(&map, mask).mean)
        .collect();
    let others: Vec<f64> = means
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != TARGET)
        .map(|(_, &m)| m)
        .collect();
    let rank = rank_by_mean(means[TARGET], &others);
    (means, rank)
}

/// The target's mean saliency over the largest distractor's.
fn lead(means: &[f64]) -> f64 {
    let best_other = means
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != TARGET)
        .map(|(_, &m)| m)
        .fold(f64::NEG_INFINITY, f64::max);
    means[TARGET] / best_other
}

#[test]
fn an_orientation_singleton_is_the_most_salient_item() {
    let image = display(|i| Item::Bar {
        vertical: i == TARGET,
        grey: 200.0,
    });
    let (means, rank) = item_saliency(&image);
    assert_eq!(rank, 1, "{means:?}");
    assert!(lead(&means) > 2.0, "{means:?}");
}

#[test]
fn an_intensity_singleton_is_the_most_salient_item() {
    let image = display(|i| Item::Disc {
        grey: if i == TARGET { 230.0 } else { 160.0 },
    });
    let (means, rank) = item_saliency(&image);
    assert_eq!(rank, 1, "{means:?}");
    assert!(lead(&means) > 2.0, "{means:?}");
}

#[test]
fn a_conjunction_target_does_not_pop_out() {
    // A bright vertical bar among bright horizontal and dark vertical
    // ones: it shares its orientation with half the distractors and its
    // contrast with the field with all of them.
    let image = display(|i| {
        if i == TARGET {
            Item::Bar {
                vertical: true,
                grey: 200.0,
            }
        } else if i % 2 == 0 {
            Item::Bar {
                vertical: false,
                grey: 200.0,
            }
        } else {
            Item::Bar {
                vertical: true,
                grey: 56.0,
            }
        }
    });
    let (means, rank) = item_saliency(&image);
    assert!(rank > 1, "{means:?}");
    assert!(lead(&means) < 1.2, "{means:?}");
}

#[test]
fn a_global_grey_offset_leaves_the_map_unchanged() {
    let image = display(|i| Item::Bar {
        vertical: i == TARGET,
        grey: 200.0,
    });
    let mut brighter = image.clone();
    brighter.data_mut().iter_mut().for_each(|v| *v += 40.0);
    let (a, b) = (saliency_map(&image), saliency_map(&brighter));
    let largest = a.saliency.data().iter().cloned().fold(0.0, f32::max);
    assert!(largest > 0.01, "a map with something in it: {largest}");
    for (x, y) in a.saliency.data().iter().zip(b.saliency.data()) {
        assert!((x - y).abs() <= 1e-6, "{x} vs {y}");
    }
}

fn write_photo(path: &Path, w: u32, h: u32) {
    image::GrayImage::from_fn(w, h, |x, y| {
        let v = 128.0 + 60.0 * ((x as f32 * 0.7).sin() * (y as f32 * 0.4).cos());
        image::Luma([v as u8])
    })
    .save(path)
    .unwrap();
}

/// A folder with two small photographs and a layouts file naming them,
/// with a target and distractors each.
fn tiny_layouts() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    write_photo(&dir.path().join("a.png"), 256, 192);
    write_photo(&dir.path().join("b.png"), 512, 256);
    let text = r#"width_px = 256
height_px = 192
seed = 3

[[layout]]
id = "a"
photo = "a.png"
target = { ellipse = { cx = 70, cy = 60, rx = 30, ry = 20 } }
distractors = [{ rect = { x = 150, y = 100, width = 50, height = 40 } },
               { rect = { x = 30, y = 130, width = 40, height = 40 } }]

[[layout]]
id = "b"
photo = "b.png"
target = { polygon = [[340, 60], [420, 70], [400, 150], [330, 140]] }
distractors = [{ rect = { x = 60, y = 60, width = 80, height = 80 } }]
"#;
    let path = dir.path().join("layouts.toml");
    std::fs::write(&path, text).unwrap();
    (dir, path)
}

/// Options for the tiny set: its "photographs" are one periodic pattern,
/// so the target's texture contrast need not rise (the flat check is off).
fn options(out: PathBuf, saliency: bool) -> GenerateOptions {
    let mut options = GenerateOptions::new(out);
    options.jobs = 2;
    options.allow_flat = true;
    options.saliency = saliency;
    options
}

fn sha256(bytes: &[u8]) -> String {
    use sha2::{Digest, Sha256};
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

#[test]
fn generate_with_saliency_writes_a_map_per_image_and_the_targets_saliency() {
    let (dir, path) = tiny_layouts();
    let source = LayoutSource::File(path);
    let out = dir.path().join("with");
    let manifest = generate(&source, &options(out.clone(), true), &|_| {}).unwrap();
    let reread = Manifest::read(&out.join(MANIFEST_FILE)).unwrap();
    for (a, b) in reread.images.iter().zip(&manifest.images) {
        assert_eq!(a.saliency_map, b.saliency_map);
        assert_eq!(a.target_saliency_mean, b.target_saliency_mean);
        assert_eq!(a.target_saliency_peak, b.target_saliency_peak);
        assert_eq!(a.target_saliency_rank, b.target_saliency_rank);
    }
    assert_eq!(manifest.images.len(), 10);
    for image in &manifest.images {
        let map = image.saliency_map.as_ref().expect("a saliency map");
        assert_eq!(map.file, format!("saliency/{}", image.file));
        let bytes = std::fs::read(out.join(&map.file)).unwrap();
        assert_eq!(map.sha256, sha256(&bytes));
        let png = image::load_from_memory(&bytes).unwrap();
        assert!(matches!(png, image::DynamicImage::ImageLuma8(_)));
        assert_eq!((png.width(), png.height()), (256, 192));

        // The manifest's numbers are the model's on the image as written,
        // over the regions as the manifest gives them.
        let layout = manifest
            .layouts
            .iter()
            .find(|l| l.id == image.layout)
            .unwrap();
        let shown = texsearch::imageio::read_luma(
            &out.join(&image.file),
            &texsearch::imageio::ReadLimits::default(),
        )
        .unwrap();
        let saliency = saliency_map(&shown).at_size(256, 192);
        let mask =
            |r: &texsearch::stimuli::manifest::Region| rasterize_polygon(&r.polygon, 256, 192);
        let target = region_saliency(&saliency, &mask(&layout.target));
        let others: Vec<f64> = layout
            .distractors
            .iter()
            .map(|d| region_saliency(&saliency, &mask(d)).mean)
            .collect();
        let mean = image.target_saliency_mean.unwrap();
        let peak = image.target_saliency_peak.unwrap();
        assert!(
            (mean - target.mean).abs() < 1e-6,
            "{mean} vs {}",
            target.mean
        );
        assert!(
            (peak - target.peak).abs() < 1e-6,
            "{peak} vs {}",
            target.peak
        );
        assert!((0.0..=1.0).contains(&mean) && mean <= peak && peak <= 1.0);
        assert_eq!(
            image.target_saliency_rank,
            Some(rank_by_mean(target.mean, &others)),
            "{}",
            image.file
        );
    }

    // Saliency is computed on the images; it changes none of them, and a
    // set without it records none of it.
    let plain_out = dir.path().join("without");
    let plain = generate(&source, &options(plain_out.clone(), false), &|_| {}).unwrap();
    assert!(!plain_out.join("saliency").exists());
    let json = std::fs::read_to_string(plain_out.join(MANIFEST_FILE)).unwrap();
    assert!(!json.contains("saliency"), "{json}");
    for (a, b) in plain.images.iter().zip(&manifest.images) {
        assert_eq!(a.sha256, b.sha256, "{}", a.file);
    }
}

#[test]
fn a_set_with_saliency_maps_is_replaced_with_force_unless_its_folder_holds_a_foreign_file() {
    let (dir, path) = tiny_layouts();
    let source = LayoutSource::File(path);
    let out = dir.path().join("set");
    generate(&source, &options(out.clone(), true), &|_| {}).unwrap();
    let mut again = options(out.clone(), true);
    again.force = true;
    generate(&source, &again, &|_| {}).unwrap();
    std::fs::write(out.join("saliency/notes.txt"), b"mine").unwrap();
    let err = generate(&source, &again, &|_| {}).unwrap_err().to_string();
    assert!(err.contains("notes.txt"), "{err}");
    assert_eq!(
        std::fs::read(out.join("saliency/notes.txt")).unwrap(),
        b"mine"
    );
}

#[test]
fn the_command_line_writes_saliency_only_when_asked() {
    let (dir, path) = tiny_layouts();
    let run = |out: &Path, extra: &[&str]| {
        let status = std::process::Command::new(env!("CARGO_BIN_EXE_texsearch"))
            .arg("generate")
            .arg(&path)
            .arg("--out")
            .arg(out)
            .args(["--allow-flat", "--jobs", "2"])
            .args(extra)
            .output()
            .unwrap();
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stderr)
        );
        let stdout = String::from_utf8(status.stdout).unwrap();
        (Manifest::read(&out.join(MANIFEST_FILE)).unwrap(), stdout)
    };
    let (with, printed) = run(&dir.path().join("with"), &["--saliency"]);
    assert!(printed.contains("target saliency rank"), "{printed}");
    assert!(with
        .images
        .iter()
        .all(|i| i.target_saliency_rank.is_some() && i.saliency_map.is_some()));
    let (without, printed) = run(&dir.path().join("without"), &[]);
    assert!(!printed.contains("saliency"), "{printed}");
    assert!(without
        .images
        .iter()
        .all(|i| i.target_saliency_rank.is_none() && i.saliency_map.is_none()));
}
