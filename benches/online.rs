//! Load benchmark of `texsearch serve`: N simulated participants (1,000 by
//! default, `TEXSEARCH_LOAD_PARTICIPANTS`) at once on 127.0.0.1, each the
//! whole flow of the shipped experiment in real time, as the browser
//! client runs it: the participant fields, consent, instructions, target
//! previews, practice with feedback, breaks (10 s each), the trials and
//! the end; a frame event every 16.7 ms, a batch every 200 ms and right
//! after each input, one request in flight (`tests/online_flow`). The
//! server is the one `texsearch serve` runs: the app behind its own
//! listener ([`serve_connections`]), on a 2-thread tokio runtime (the
//! simulated clients on another 2), with the connection and open-run
//! bounds raised to the participants' number.
//!
//! Prints events per second, acknowledgement latency (p50, p99, max), the
//! process's peak memory (server and clients together) and what the
//! session files lack: trials missing or twice in a CSV, acknowledged
//! clicks and keys missing or twice in an event log.
//!
//! `cargo bench --bench online`

use std::sync::Arc;
use std::time::{Duration, Instant};

use texsearch::experiment::definition::Experiment;
use texsearch::online::listener::{serve_connections, Limits};
use texsearch::online::server::{App, RunLimits};
use texsearch::stimuli::manifest::Region;

#[path = "../tests/fake_set/mod.rs"]
mod fake_set;
#[path = "../tests/online_flow/mod.rs"]
mod online_flow;

use online_flow::{check_on_disk, participant, quantile, Pace};

const LAYOUTS: usize = 9;
const W: u32 = 64;
const H: u32 = 48;

fn target(i: usize) -> Region {
    let (x0, y0) = (5.0 + (i % 4) as f64 * 12.0, 5.0 + (i % 3) as f64 * 10.0);
    Region::from_polygon(vec![
        [x0, y0],
        [x0 + 10.0, y0],
        [x0 + 10.0, y0 + 10.0],
        [x0, y0 + 10.0],
    ])
}

fn target_of(file: &str) -> Region {
    target(file[1..3].parse::<usize>().unwrap() - 1)
}

/// The shipped experiment (consent, fields, previews, practice, breaks)
/// on a small fake set.
fn write_study(dir: &std::path::Path) -> std::path::PathBuf {
    fake_set::FakeSet {
        width_px: W,
        height_px: H,
        generator: "texsearch online bench",
        target,
        grey: |i, k, x, y| ((x * 3 + y * 5) as usize + i * 9 + k * 31) as u8,
        preview_margin_px: Some(0),
    }
    .write(&dir.join("set"), LAYOUTS);
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments");
    let toml = std::fs::read_to_string(root.join("texture-search.toml")).unwrap();
    let line = toml
        .lines()
        .find(|l| l.starts_with("stimulus_set"))
        .unwrap();
    let exp = dir.join("exp.toml");
    std::fs::write(&exp, toml.replace(line, "stimulus_set = \"set\"")).unwrap();
    std::fs::copy(
        root.join("texture-search-consent.md"),
        dir.join("texture-search-consent.md"),
    )
    .unwrap();
    exp
}

fn peak_memory_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn main() {
    // `cargo bench` passes --bench; nothing else is expected.
    let n: usize = std::env::var("TEXSEARCH_LOAD_PARTICIPANTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000);
    let dir = tempfile::tempdir().unwrap();
    let experiment = Experiment::read(&write_study(dir.path())).unwrap();
    let stimuli = experiment.load_stimuli().unwrap();
    let data_dir = experiment.data_dir();
    let (app, invitations, _) =
        App::prepare(experiment, stimuli, 1, n, Some("bench-admin".into())).unwrap();
    let app = app.with_run_limits(RunLimits {
        max_open_runs: 2 * n,
        ..RunLimits::default()
    });
    let limits = Limits {
        max_connections: 4 * n,
        max_connections_per_address: 4 * n,
        ..Limits::default()
    };
    let server_rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let listener = server_rt
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .unwrap();
    let base = format!("http://{}", listener.local_addr().unwrap());
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let router = Arc::new(app).router();
    let served = server_rt.spawn(async move {
        serve_connections(listener, router, &limits, async {
            let _ = stopped.await;
        })
        .await
    });
    let client_rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let started = Instant::now();
    let outcomes = client_rt.block_on(async {
        let client = online_flow::client(n);
        let tasks: Vec<_> = invitations
            .iter()
            .map(|inv| {
                tokio::spawn(participant(
                    client.clone(),
                    base.clone(),
                    inv.token.clone(),
                    Pace::default(),
                    target_of,
                ))
            })
            .collect();
        let mut out = Vec::new();
        for t in tasks {
            out.push(t.await.unwrap());
        }
        out
    });
    let wall_s = started.elapsed().as_secs_f64();
    let _ = stop.send(());
    let _ =
        server_rt.block_on(async { tokio::time::timeout(Duration::from_secs(10), served).await });
    let mut failed = 0usize;
    let mut wrong = 0usize;
    let mut latencies = Vec::new();
    let (mut events, mut retries) = (0u64, 0u32);
    for (inv, outcome) in invitations.iter().zip(&outcomes) {
        match outcome {
            Ok(o) => {
                latencies.extend(o.latencies_ms.iter().copied());
                events += o.events;
                retries += o.retries;
                if let Err(e) = check_on_disk(&data_dir, &inv.subject, o) {
                    eprintln!("  {e}");
                    wrong += 1;
                }
            }
            Err(e) => {
                eprintln!("  {}: {e}", inv.subject);
                failed += 1;
            }
        }
    }
    latencies.sort_by(f64::total_cmp);
    println!(
        "online load: {n} participants × the shipped flow ({LAYOUTS} layouts) on 127.0.0.1, through the server's listener on 2 tokio worker threads"
    );
    println!("  wall time              {wall_s:.1} s");
    println!(
        "  events                 {events} ({:.0} events/s)",
        events as f64 / wall_s
    );
    println!(
        "  requests               {} ({:.0} requests/s), {retries} retried (429)",
        latencies.len(),
        latencies.len() as f64 / wall_s
    );
    if !latencies.is_empty() {
        println!(
            "  ack latency            p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
            quantile(&latencies, 0.5),
            quantile(&latencies, 0.99),
            latencies[latencies.len() - 1]
        );
    }
    if let Some(kib) = peak_memory_kib() {
        println!(
            "  peak memory            {:.1} MiB (VmHWM: server and simulated clients in one process)",
            kib as f64 / 1024.0
        );
    }
    println!("  participants failed    {failed}");
    println!("  session files wrong    {wrong} (a trial missing or twice, an acknowledged click or key not logged once)");
    assert_eq!(
        (failed, wrong),
        (0, 0),
        "every participant, everything once"
    );
}
