//! One layout's texture work at the thesis's display size (1024×768): the
//! power-map analysis and the four modified conditions' syntheses.
//!
//! `cargo bench --bench texture`

use criterion::{criterion_group, criterion_main, Criterion};
use texsearch::condition::Condition;
use texsearch::texture::{
    example, quantize_u8, EmphasisParams, Plane, PowerMapAnalysis, SteerablePyramid,
};

/// A ks map per modified condition: the example's patch as target, the rest
/// of the image as "rest" (no distractors in the example).
fn ks_maps(mask: &Plane) -> Vec<Plane> {
    Condition::THESIS
        .into_iter()
        .filter(|&c| c != Condition::ORIGINAL)
        .map(|c| {
            let s = c.thesis_region_scales().expect("a thesis condition");
            let mut ks = mask.clone();
            ks.data_mut()
                .iter_mut()
                .for_each(|m| *m = *m * s.target + (1.0 - *m) * s.rest);
            ks
        })
        .collect()
}

fn layout(c: &mut Criterion) {
    let (image, mask) = example::two_textures(1024, 768);
    let maps = ks_maps(&mask);
    let params = EmphasisParams::default();
    let mut group = c.benchmark_group("texture_1024x768");
    group.sample_size(20);
    group.bench_function("layout: analysis + 4 syntheses", |b| {
        b.iter(|| {
            let analysis = PowerMapAnalysis::new(&image, &params).unwrap();
            maps.iter()
                .map(|ks| quantize_u8(&analysis.synthesize(ks).unwrap()).clipped)
                .sum::<usize>()
        });
    });
    group.bench_function("analysis", |b| {
        b.iter(|| PowerMapAnalysis::new(&image, &params).unwrap());
    });
    let analysis = PowerMapAnalysis::new(&image, &params).unwrap();
    group.bench_function("synthesis", |b| {
        b.iter(|| analysis.synthesize(&maps[3]).unwrap())
    });
    group.bench_function("pyramid build", |b| {
        b.iter(|| SteerablePyramid::build(&image, None).unwrap())
    });
    let pyramid = SteerablePyramid::build(&image, None).unwrap();
    group.bench_function("pyramid reconstruct", |b| b.iter(|| pyramid.reconstruct()));
    group.finish();
}

criterion_group!(benches, layout);
criterion_main!(benches);
