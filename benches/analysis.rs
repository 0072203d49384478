//! Speed of `texsearch analyze` on its target size: 1,000,000 trials
//! (2,000 subjects × 500 layouts), the main-effects ANOVA and the mixed
//! model.
//!
//! The data are generated once into `target/tmp/analysis-bench-1m.csv`
//! (kept, so the whole command can also be timed with `/usr/bin/time -v`,
//! and R's `lmer` run on the same file: `benches/lmer_1m.R`).

use std::hint::black_box;
use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, SamplingMode};
use texsearch::analysis::data::Source;
use texsearch::analysis::lmm::Structure;
use texsearch::analysis::{analyze, data::Trials, ModelKind, Options};
use texsearch::condition::Condition;

const SUBJECTS: usize = 2000;
const LAYOUTS: usize = 500;

/// SplitMix64: a tiny portable generator, enough for synthetic data.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        // Box–Muller.
        let (u, v) = (self.uniform().max(1e-300), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// Writes a session-like CSV: every subject sees every layout once, in a
/// random order, conditions balanced per subject; about 3% misses.
fn bench_csv() -> PathBuf {
    let path = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("analysis-bench-1m.csv");
    if path.exists() {
        return path;
    }
    let conds = ["Original", "Blurry", "Blurrier", "Sharp", "Sharper"];
    let cond_eff = [0.0, 0.01, 0.16, -0.03, -0.1];
    let mut rng = SplitMix(2005);
    let layout_eff: Vec<f64> = (0..LAYOUTS).map(|_| 0.2 * rng.normal()).collect();
    let tmp = path.with_extension("csv.tmp");
    let mut w = std::io::BufWriter::new(std::fs::File::create(&tmp).unwrap());
    writeln!(
        w,
        "subject,session,trial,layout,image,condition,rt_s,hit,click_x,click_y"
    )
    .unwrap();
    for s in 0..SUBJECTS {
        let subject_eff = 0.15 * rng.normal();
        let mut order: Vec<usize> = (0..LAYOUTS).collect();
        for i in (1..LAYOUTS).rev() {
            order.swap(i, (rng.next() % (i as u64 + 1)) as usize);
        }
        for (trial, &l) in order.iter().enumerate() {
            let c = trial % 5;
            let rt =
                (2.3f64.ln() + subject_eff + layout_eff[l] + cond_eff[c] + 0.35 * rng.normal())
                    .exp();
            let hit = u8::from(rng.uniform() > 0.03);
            writeln!(
                w,
                "sub-{s:04},1,{trial},layout-{l:03},stimuli/sets/default/layout-{l:03}_{}.png,{},{rt:.4},{hit},{},{}",
                conds[c],
                conds[c],
                rng.next() % 1024,
                rng.next() % 768
            )
            .unwrap();
        }
    }
    w.flush().unwrap();
    drop(w);
    std::fs::rename(&tmp, &path).unwrap();
    path
}

fn million_trials(c: &mut Criterion) {
    let path = bench_csv();
    let mut group = c.benchmark_group("analysis_1m_trials");
    group.sample_size(10);
    group.bench_function("read_csv", |b| {
        b.iter(|| black_box(Trials::read(std::slice::from_ref(&path)).unwrap()))
    });
    let trials = Trials::read(std::slice::from_ref(&path)).unwrap();
    group.bench_function("analyze_type3", |b| {
        b.iter(|| black_box(analyze(&trials, &Options::default()).unwrap()))
    });
    group.bench_function("read_and_analyze_type3", |b| {
        b.iter(|| {
            let t = Trials::read(std::slice::from_ref(&path)).unwrap();
            black_box(analyze(&t, &Options::default()).unwrap())
        })
    });
    group.finish();
}

/// In-memory trials: `subjects` × `layouts` × `repeats`, every subject
/// sees every layout `repeats` times, each in a random condition;
/// log-normal times with subject, layout and subject × condition effects.
fn simulated_trials(subjects: usize, layouts: usize, repeats: usize, seed: u64) -> Trials {
    let mut rng = SplitMix(seed);
    let cond_eff = [0.0, 0.01, 0.16, -0.03, -0.1];
    let layout_eff: Vec<f64> = (0..layouts).map(|_| 0.2 * rng.normal()).collect();
    let mut t = Trials {
        files: vec!["<bench>".into()],
        subject_ids: (0..subjects).map(|s| format!("S{s}")).collect(),
        layout_ids: (0..layouts).map(|l| format!("L{l}")).collect(),
        ..Trials::default()
    };
    for s in 0..subjects {
        let subject_eff = 0.15 * rng.normal();
        let sc: Vec<f64> = (0..5).map(|_| 0.08 * rng.normal()).collect();
        for l in (0..layouts).flat_map(|l| std::iter::repeat_n(l, repeats)) {
            let c = (rng.next() % 5) as usize;
            let rt = (2.3f64.ln()
                + subject_eff
                + layout_eff[l]
                + cond_eff[c]
                + sc[c]
                + 0.35 * rng.normal())
            .exp();
            t.subject.push(s as u32);
            t.layout.push(l as u32);
            t.condition.push(Condition::THESIS[c]);
            t.rt_s.push(rt);
            t.hit.push(true);
            t.source.push(Source {
                file: 0,
                line: t.subject.len() as u64 + 1,
            });
        }
    }
    t
}

fn lmm_options(random: Structure) -> Options {
    Options {
        model: ModelKind::Lmm,
        random,
        ..Options::default()
    }
}

/// The targets of the whole mixed-model report (REML fit, Satterthwaite,
/// Kenward–Roger, two ML fits for the LRT, emmeans): the thesis's 21
/// subjects × 20 layouts in ≤ 20 ms; 1,000,000 trials of 1,000 subjects ×
/// 100 layouts (each seen 10 times) in ≤ 10 s, and of 2,000 subjects × 500
/// layouts in ≤ 20 s and ≤ 1 GB.
fn mixed_model(c: &mut Criterion) {
    let mut group = c.benchmark_group("lmm");
    let small = simulated_trials(21, 20, 1, 7);
    for random in [Structure::Intercepts, Structure::SubjectCondition] {
        group.bench_function(format!("analyze_21x20_{}", random.name()), |b| {
            b.iter(|| black_box(analyze(&small, &lmm_options(random)).unwrap()))
        });
    }
    // Ten runs of one iteration each: these take seconds per iteration.
    group.sample_size(10);
    group.sampling_mode(SamplingMode::Flat);
    group.warm_up_time(Duration::from_millis(1));
    group.measurement_time(Duration::from_secs(1));
    let big = simulated_trials(1000, 100, 10, 11);
    group.bench_function("analyze_1m_1000x100_intercepts", |b| {
        b.iter(|| black_box(analyze(&big, &lmm_options(Structure::Intercepts)).unwrap()))
    });
    // The file of `million_trials`: every subject sees every layout once,
    // about 3% misses, so 970,030 hits enter the model (`benches/lmer_1m.R`
    // fits the same with R's lmer). Target ≤ 20 s.
    let path = bench_csv();
    let trials = Trials::read(std::slice::from_ref(&path)).unwrap();
    group.bench_function("analyze_1m_2000x500_intercepts", |b| {
        b.iter(|| black_box(analyze(&trials, &lmm_options(Structure::Intercepts)).unwrap()))
    });
    group.finish();
}

criterion_group!(benches, million_trials, mixed_model);
criterion_main!(benches);
