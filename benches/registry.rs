//! Enrolment into a registry of 60,000 online participants: what one more
//! participant costs (the registry line and the subject ledger line, each
//! appended and fsync'ed), which the target bounds at p99 ≤ 20 ms.
//!
//! The registry is written once into a temporary folder, then opened as
//! the server opens it (building the subject ledger from it); 1,000
//! enrolments are timed one by one and their p50, p99 and max printed,
//! then criterion times more.
//!
//! `cargo bench --bench registry`

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use texsearch::online::registry::{hash_param, Registry, COLUMNS, DEFAULT_ID_PARAMS};
use texsearch::provenance::sha256_hex;

const PARTICIPANTS: usize = 60_000;
const TIMED: usize = 1_000;

/// A registry of `PARTICIPANTS` enrolled participants in `dir`.
fn write_registry(dir: &std::path::Path) {
    let mut text = COLUMNS.join("\t");
    for p in DEFAULT_ID_PARAMS {
        text.push('\t');
        text.push_str(p);
    }
    text.push('\n');
    for i in 1..=PARTICIPANTS {
        let token = sha256_hex(format!("token {i}").as_bytes());
        let pid = hash_param(&format!("pid{i}"));
        writeln!(
            text,
            "{i:03}\t2026-12-22T07:00:00Z\tenrolled\t{token}\tlink\t\t\t\t{pid}\t\t"
        )
        .unwrap();
    }
    std::fs::create_dir_all(dir.join("online")).unwrap();
    std::fs::write(dir.join("online/participants.tsv"), text).unwrap();
}

fn params(n: usize) -> BTreeMap<String, String> {
    [("PROLIFIC_PID".to_string(), format!("new{n}"))]
        .into_iter()
        .collect()
}

fn enrolment(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    write_registry(dir.path());
    let opened = Instant::now();
    let mut registry = Registry::open(dir.path(), &[]).unwrap();
    println!(
        "opened a registry of {PARTICIPANTS} participants (ledger built) in {:.0} ms",
        opened.elapsed().as_secs_f64() * 1e3
    );
    let mut times: Vec<Duration> = (0..TIMED)
        .map(|n| {
            let t = Instant::now();
            registry.enrol("link", &params(n)).unwrap();
            t.elapsed()
        })
        .collect();
    times.sort();
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    println!(
        "enrolment at {PARTICIPANTS}+: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms ({TIMED} enrolments)",
        ms(times[TIMED / 2]),
        ms(times[TIMED * 99 / 100]),
        ms(times[TIMED - 1])
    );
    let mut n = TIMED;
    c.bench_function("enrol into 60000 participants", |b| {
        b.iter(|| {
            n += 1;
            registry.enrol("link", &params(n)).unwrap()
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(Duration::from_secs(5));
    targets = enrolment
}
criterion_main!(benches);
