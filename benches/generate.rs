//! Benchmarks of stimulus-set generation: the whole default set (20 scenes
//! and 2 practice scenes × 5 conditions with PNG encoding; target ≤ 8 s
//! wall on 2 cores, measure
//! peak memory with `/usr/bin/time -v texsearch generate --out /tmp/set
//! --force`), and one user layout from a 4000×3000 JPEG against the same
//! layout from a 1024×768 PNG (the decoding and fitting of a camera-sized
//! photograph; target ≤ 0.3 s more; the 1024×768 one is also the
//! per-layout time of the thesis's five conditions, which must not grow),
//! and that layout with two matched conditions added.

use criterion::{criterion_group, criterion_main, Criterion};
use texsearch::stimuli::builtin::builtin_layout;
use texsearch::stimuli::generate::{generate, GenerateOptions, LayoutSource};
use texsearch::stimuli::scene::{layout_seed, render_scene, target_positions, DEFAULT_SEED};
use texsearch::texture::EmphasisParams;

fn scenes(c: &mut Criterion) {
    let at = target_positions(DEFAULT_SEED, 1)[0];
    c.bench_function("render one built-in scene (1024×768)", |b| {
        b.iter(|| render_scene(layout_seed(DEFAULT_SEED, 0), at))
    });
    let params = EmphasisParams::default();
    let mut group = c.benchmark_group("built-in layout");
    group.sample_size(10);
    group.bench_function("scene, analysis, distractor choice", |b| {
        b.iter(|| builtin_layout(0, DEFAULT_SEED, &params, 8.0).unwrap())
    });
    group.finish();
}

fn whole_set(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let mut group = c.benchmark_group("default set");
    group.sample_size(10);
    group.bench_function("22 layouts × 5 conditions, PNGs, manifest, sheets", |b| {
        b.iter(|| {
            let mut options = GenerateOptions::new(dir.path().join("set"));
            options.force = true;
            generate(&LayoutSource::default(), &options, &|_| {}).unwrap()
        })
    });
    group.finish();
}

/// A 4000×3000 colour JPEG and a 1024×768 grey PNG of the same scene (a
/// real photograph, scikit-image's chelsea.jpg, stretched), each with a
/// layouts file naming it and the same target in stimulus terms.
fn photo_sources(dir: &std::path::Path) -> [std::path::PathBuf; 2] {
    let fixtures = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/photos");
    let photo = image::open(fixtures.join("chelsea.jpg")).unwrap().to_rgb8();
    let big = image::imageops::resize(&photo, 4000, 3000, image::imageops::FilterType::Triangle);
    let mut jpeg = std::fs::File::create(dir.join("big.jpg")).unwrap();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 90)
        .encode_image(&big)
        .unwrap();
    let small = image::imageops::resize(&photo, 1024, 768, image::imageops::FilterType::Triangle);
    image::DynamicImage::ImageRgb8(small)
        .to_luma8()
        .save(dir.join("small.png"))
        .unwrap();
    // The cat's right eye: (720, 300) at 1024×768.
    let layouts = |name: &str, photo: &str, scale: f64| {
        let path = dir.join(name);
        std::fs::write(
            &path,
            format!(
                "[[layout]]\nid = \"cat\"\nphoto = \"{photo}\"\n\
                 target = {{ ellipse = {{ cx = {}, cy = {}, rx = {}, ry = {} }} }}\n",
                720.0 * scale,
                300.0 * scale,
                50.0 * scale,
                45.0 * scale
            ),
        )
        .unwrap();
        path
    };
    [
        layouts("big.toml", "big.jpg", 4000.0 / 1024.0),
        layouts("small.toml", "small.png", 1.0),
    ]
}

fn camera_photo(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let [big, small] = photo_sources(dir.path());
    let mut group = c.benchmark_group("one user layout");
    group.sample_size(10);
    for (name, layouts) in [
        ("from a 4000×3000 JPEG", big),
        ("from a 1024×768 PNG", small),
    ] {
        group.bench_function(name, |b| {
            b.iter(|| {
                let mut options = GenerateOptions::new(dir.path().join("set"));
                options.jobs = 1;
                options.force = true;
                generate(&LayoutSource::File(layouts.clone()), &options, &|_| {}).unwrap()
            })
        });
    }
    group.finish();
}

/// One layout (the 1024×768 PNG above) in the thesis's five conditions and
/// with two matched conditions added (a Gaussian blur matched to Blurry,
/// an unsharp mask matched to Sharp): the cost of the strength searches.
fn matched_conditions(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let [_, small] = photo_sources(dir.path());
    let conditions = dir.path().join("conditions.toml");
    std::fs::write(
        &conditions,
        "[[condition]]\nname = \"GaussBlurry\"\nmethod = \"gaussian-blur\"\n\
         match_contrast_of = \"Blurry\"\n\
         [[condition]]\nname = \"UsmSharp\"\nmethod = \"unsharp-mask\"\nradius_px = 2.0\n\
         match_contrast_of = \"Sharp\"\n",
    )
    .unwrap();
    let text = std::fs::read_to_string(&conditions).unwrap();
    let set = texsearch::condition::ConditionSet::parse(&text, &conditions).unwrap();
    let mut group = c.benchmark_group("one user layout");
    group.sample_size(10);
    group.bench_function("five thesis conditions and two matched", |b| {
        b.iter(|| {
            let mut options = GenerateOptions::new(dir.path().join("set"));
            options.jobs = 1;
            options.force = true;
            options.conditions = set.clone();
            generate(&LayoutSource::File(small.clone()), &options, &|_| {}).unwrap()
        })
    });
    group.finish();
}

criterion_group!(benches, scenes, whole_set, camera_photo, matched_conditions);
criterion_main!(benches);
