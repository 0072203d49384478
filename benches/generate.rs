//! Benchmarks of stimulus-set generation (issue 3's speed target: the whole
//! default set, 20 layouts × 5 conditions with PNG encoding, in at most 8 s
//! on 2 cores and 500 MB; measure peak memory with
//! `/usr/bin/time -v texsearch generate --out /tmp/set --force`).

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
    group.bench_function("20 layouts × 5 conditions, PNGs, manifest, sheets", |b| {
        b.iter(|| {
            let options = GenerateOptions {
                out: dir.path().join("set"),
                jobs: 0,
                force: true,
            };
            generate(&LayoutSource::default(), &options, &|_| {}).unwrap()
        })
    });
    group.finish();
}

criterion_group!(benches, scenes, whole_set);
criterion_main!(benches);
