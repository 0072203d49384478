//! Benchmarks of the saliency model (`stimuli::saliency`) on the default
//! set's images (20 scenes and 2 practice scenes × 5 conditions, 1024×768):
//! one image (with the model kept for the image size, and planned anew),
//! and all 110 on a pool of two threads (target ≤ 2 s on 2 cores). The
//! set is generated once, before the timings.

use criterion::{criterion_group, criterion_main, Criterion};
use rayon::prelude::*;
use texsearch::imageio::{read_luma, ReadLimits};
use texsearch::stimuli::generate::{generate, GenerateOptions, LayoutSource};
use texsearch::stimuli::saliency::{saliency_map, SaliencyModel};
use texsearch::texture::Plane;

/// The default set's 110 images.
fn default_set_images() -> Vec<Plane> {
    let dir = tempfile::tempdir().unwrap();
    let set = dir.path().join("set");
    let manifest = generate(
        &LayoutSource::default(),
        &GenerateOptions::new(&set),
        &|_| {},
    )
    .unwrap();
    manifest
        .images
        .iter()
        .map(|i| read_luma(&set.join(&i.file), &ReadLimits::default()).unwrap())
        .collect()
}

fn saliency(c: &mut Criterion) {
    let images = default_set_images();
    assert_eq!(images.len(), 110);
    let (w, h) = images[0].size();
    let mut group = c.benchmark_group("saliency");
    group.sample_size(10);
    group.bench_function("one image (1024×768), map at image size", |b| {
        b.iter(|| saliency_map(&images[0]).at_size(w, h))
    });
    // The same with the model planned for every image, as before models
    // were kept per size: the cost of the blurs' plans and the carriers.
    group.bench_function("one image (1024×768), model planned anew", |b| {
        b.iter(|| SaliencyModel::new(w, h).maps(&images[0]).at_size(w, h))
    });
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    group.bench_function("default set, 110 images, 2 threads", |b| {
        b.iter(|| {
            pool.install(|| {
                images
                    .par_iter()
                    .map(|image| saliency_map(image).at_size(w, h))
                    .collect::<Vec<_>>()
            })
        })
    });
    group.finish();
}

criterion_group!(benches, saliency);
criterion_main!(benches);
