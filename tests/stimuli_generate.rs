//! Whole stimulus sets: the built-in default set and small user sets.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use sha2::{Digest, Sha256};
use texsearch::condition::Condition;
use texsearch::stimuli::builtin::builtin_layout;
use texsearch::stimuli::generate::{
    contact_sheet_file_name, generate, GenerateError, GenerateOptions, LayoutSource,
};
use texsearch::stimuli::manifest::{Manifest, MANIFEST_FILE};
use texsearch::stimuli::scene::DEFAULT_SEED;
use texsearch::texture::EmphasisParams;

/// The default set, generated once for all tests of this file.
fn default_set() -> &'static (tempfile::TempDir, Manifest) {
    static SET: OnceLock<(tempfile::TempDir, Manifest)> = OnceLock::new();
    SET.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let mut options = GenerateOptions::new(dir.path().join("default"));
        options.jobs = 2;
        let manifest = generate(&LayoutSource::default(), &options, &|_| {}).unwrap();
        (dir, manifest)
    })
}

#[test]
fn texture_contrast_rises_strictly_from_blurrier_to_sharper_on_every_builtin_layout() {
    let (_, manifest) = default_set();
    assert_eq!(manifest.layouts.len(), 22);
    for layout in &manifest.layouts {
        let c: Vec<f64> = Condition::THESIS_EMPHASIS_ORDER
            .iter()
            .map(|c| layout.texture_contrast[c])
            .collect();
        for pair in c.windows(2) {
            assert!(pair[0] < pair[1], "{}: {c:?}", layout.id);
        }
    }
}

#[test]
fn the_default_set_holds_five_grey_images_per_layout_with_their_hashes() {
    let (dir, manifest) = default_set();
    let set = dir.path().join("default");
    let reread = Manifest::read(&set.join(MANIFEST_FILE)).unwrap();
    assert!(
        reread.images == manifest.images,
        "manifest.json holds what generate returned"
    );
    assert_eq!((manifest.width_px, manifest.height_px), (1024, 768));
    assert_eq!(manifest.seed, DEFAULT_SEED);
    assert_eq!(manifest.images.len(), 110);
    for layout in &manifest.layouts {
        for c in Condition::THESIS {
            let entry = manifest.image(&layout.id, c).expect("every condition");
            assert_eq!(entry.file, format!("{}_{c}.png", layout.id));
            let bytes = std::fs::read(set.join(&entry.file)).unwrap();
            let digest: String = Sha256::digest(&bytes)
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect();
            assert_eq!(entry.sha256, digest);
            let image = image::load_from_memory(&bytes).unwrap();
            assert!(
                matches!(image, image::DynamicImage::ImageLuma8(_)),
                "{}",
                entry.file
            );
            assert_eq!((image.width(), image.height()), (1024, 768));
            assert_eq!(entry.target, layout.target);
        }
        assert!(set.join(contact_sheet_file_name(&layout.id)).is_file());
    }
    // Nothing else: no staging folder left beside the set.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn builtin_targets_keep_clear_of_centre_and_border_and_move_between_layouts() {
    let (_, manifest) = default_set();
    let mut centres: Vec<(f64, f64)> = Vec::new();
    for layout in &manifest.layouts {
        let t = &layout.target;
        assert!(!t.contains(512.0, 384.0, 120.0), "{}", layout.id);
        let b = t.bbox;
        assert!(
            b.x0 >= 40.0 && b.y0 >= 40.0 && b.x1 <= 984.0 && b.y1 <= 728.0,
            "{}",
            layout.id
        );
        let c = ((b.x0 + b.x1) / 2.0, (b.y0 + b.y1) / 2.0);
        assert!(
            centres.iter().all(|p| (p.0 - c.0).hypot(p.1 - c.1) > 50.0),
            "{}",
            layout.id
        );
        centres.push(c);
        assert!((3..=5).contains(&layout.distractors.len()), "{}", layout.id);
        for d in &layout.distractors {
            // No distractor vertex comes within the target's ring.
            for &[x, y] in &d.polygon {
                assert!(!t.contains(x, y, 24.0), "{}", layout.id);
            }
        }
    }
}

/// The thesis's target is "of about average salience" (§5.1.2): its
/// texture contrast in the unmodified scene ranks mid-field among the
/// scene's objects, typically.
#[test]
fn the_builtin_target_is_of_about_average_texture_contrast() {
    let mut ranks: Vec<f64> = (0..20)
        .step_by(3)
        .map(|i| {
            let (built, _) =
                builtin_layout(i, DEFAULT_SEED, &EmphasisParams::default(), 8.0).unwrap();
            let c = &built.object_contrast;
            let target = c[c.len() - 1];
            let below = c[..c.len() - 1].iter().filter(|&&v| v < target).count();
            below as f64 / (c.len() - 1) as f64
        })
        .collect();
    ranks.sort_by(f64::total_cmp);
    let median = ranks[ranks.len() / 2];
    assert!((0.25..=0.75).contains(&median), "{ranks:?}");
}

fn write_photo(path: &Path, w: u32, h: u32) {
    image::GrayImage::from_fn(w, h, |x, y| {
        let v = 128.0 + 60.0 * ((x as f32 * 0.7).sin() * (y as f32 * 0.4).cos());
        image::Luma([v as u8])
    })
    .save(path)
    .unwrap();
}

/// A folder with two small photos and a layouts file naming them.
fn user_layouts(extra: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    write_photo(&dir.path().join("a.png"), 256, 192);
    write_photo(&dir.path().join("b.png"), 512, 256);
    let text = format!(
        r#"width_px = 256
height_px = 192
seed = 3

[[layout]]
id = "a"
photo = "a.png"
target = {{ ellipse = {{ cx = 70, cy = 60, rx = 30, ry = 20 }} }}
distractors = [{{ rect = {{ x = 150, y = 100, width = 50, height = 40 }} }}]

[[layout]]
id = "b"
photo = "b.png"
target = {{ polygon = [[340, 60], [420, 70], [400, 150], [330, 140]] }}
{extra}"#
    );
    let path = dir.path().join("layouts.toml");
    std::fs::write(&path, text).unwrap();
    (dir, path)
}

/// Options for the user sets of these tests. Their "photographs" are one
/// periodic pattern everywhere, so the target's texture contrast need not
/// rise over the conditions (layout "b" dips at the Original); these tests
/// are about fitting, checking and replacing, so the flat check is off
/// (it is tested on real photographs in stimuli_photos.rs and stimuli_cli.rs).
fn options(out: PathBuf, force: bool) -> GenerateOptions {
    let mut options = GenerateOptions::new(out);
    options.jobs = 2;
    options.force = force;
    options.allow_flat = true;
    options
}

#[test]
fn a_user_set_records_the_fit_transform_and_is_reproducible() {
    let (dir, path) = user_layouts("");
    let source = LayoutSource::File(path);
    let one = generate(&source, &options(dir.path().join("one"), false), &|_| {}).unwrap();
    let two = generate(&source, &options(dir.path().join("two"), false), &|_| {}).unwrap();
    assert_eq!(one.images, two.images, "same layouts, same bytes");
    let b = &one.layouts[1];
    assert_eq!(b.transform.scale, 0.5);
    assert_eq!(b.transform.offset_y_px, 32.0);
    assert_eq!(b.target.bbox.x0, 165.0);
    assert_eq!(b.target.bbox.y0, 62.0);
    assert_eq!(one.seed, 3);
}

#[test]
fn one_worker_and_two_make_the_same_set() {
    // Layouts, conditions and contrast probes run in parallel; the bytes
    // and the measured contrasts must not depend on how they are spread.
    let (dir, path) = user_layouts("");
    let source = LayoutSource::File(path);
    let two = generate(&source, &options(dir.path().join("two"), false), &|_| {}).unwrap();
    let mut single = options(dir.path().join("one"), false);
    single.jobs = 1;
    let one = generate(&source, &single, &|_| {}).unwrap();
    assert_eq!(one.images, two.images);
    assert_eq!(one.layouts, two.layouts);
}

#[test]
fn a_bad_layout_stops_the_run_before_anything_is_written() {
    let (dir, path) =
        user_layouts("distractors = [{ rect = { x = 350, y = 100, width = 40, height = 40 } }]\n");
    let out = dir.path().join("set");
    let err = generate(
        &LayoutSource::File(path),
        &options(out.clone(), false),
        &|_| {},
    )
    .unwrap_err();
    assert!(matches!(err, GenerateError::Layout(_)), "{err}");
    let text = err.to_string();
    assert!(
        text.contains("layout \"b\"") && text.contains("overlaps the target"),
        "{text}"
    );
    assert!(!out.exists());
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left.len(), 3, "{left:?}");
}

#[test]
fn an_existing_set_is_replaced_only_with_force() {
    let (dir, path) = user_layouts("");
    let source = LayoutSource::File(path);
    let out = dir.path().join("set");
    generate(&source, &options(out.clone(), false), &|_| {}).unwrap();
    let before = std::fs::read(out.join(MANIFEST_FILE)).unwrap();
    let err = generate(&source, &options(out.clone(), false), &|_| {}).unwrap_err();
    assert!(err.to_string().contains("--force"), "{err}");
    assert_eq!(std::fs::read(out.join(MANIFEST_FILE)).unwrap(), before);
    generate(&source, &options(out.clone(), true), &|_| {}).unwrap();
    assert!(out.join("a_Sharper.png").is_file());
}

#[test]
fn a_pipeline_height_the_stimulus_cannot_hold_is_refused_up_front() {
    let (dir, path) = user_layouts("");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(
        &path,
        text.replacen("seed = 3", "seed = 3\n[pipeline]\nheight = 9", 1),
    )
    .unwrap();
    let out = dir.path().join("set");
    let err = generate(
        &LayoutSource::File(path),
        &options(out.clone(), false),
        &|_| {},
    )
    .unwrap_err();
    assert!(err.to_string().contains("height = 9"), "{err}");
    assert!(!out.exists());
}

#[test]
fn a_layouts_own_pipeline_settings_and_practice_mark_reach_its_manifest_entry() {
    let (dir, path) = user_layouts("pipeline = { clamp = 0.25 }\npractice = true\n");
    let source = LayoutSource::File(path);
    let set = generate(&source, &options(dir.path().join("set"), false), &|_| {}).unwrap();
    let (a, b) = (&set.layouts[0], &set.layouts[1]);
    assert_eq!(a.parameters["clamp"], 0.5, "the thesis's default for a");
    assert_eq!(b.parameters["clamp"], 0.25, "b's own");
    assert_eq!(a.parameters["sigma_high_px"], b.parameters["sigma_high_px"]);
    assert!(b.practice && !a.practice);
    // A layout's own setting is checked like the set's, naming the layout.
    let (dir, path) = user_layouts("pipeline = { clamp = -1.0 }\n");
    let err = generate(
        &LayoutSource::File(path),
        &options(dir.path().join("set"), false),
        &|_| {},
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("layout \"b\"") && err.contains("clamp"),
        "{err}"
    );
    assert!(!dir.path().join("set").exists());
}
