//! Load benchmark of `texsearch serve`: N simulated participants (200 by
//! default, `TEXSEARCH_LOAD_PARTICIPANTS`) at once on 127.0.0.1, each a
//! whole 20-trial session as the browser client runs it in real time: a
//! frame event every 16.7 ms, clicks on the instructions, the calibration
//! dot and the target, the stimulus anticipated after the calibration click,
//! a batch every 200 ms and right after each click, one request in flight.
//! The server runs in this process on a 2-thread tokio runtime (the
//! simulated clients on another 2).
//!
//! Prints events per second, acknowledgement latency (p50, p99, max),
//! the process's peak memory (server and clients together) and the number
//! of lost and duplicated trials found in the session files afterwards.
//!
//! `cargo bench --bench online`

use std::sync::Arc;
use std::time::{Duration, Instant};

use http_body_util::BodyExt;
use serde_json::{json, Value};
use texsearch::experiment::definition::Experiment;
use texsearch::online::server::App;
use texsearch::stimuli::manifest::Region;

#[path = "../tests/fake_set/mod.rs"]
mod fake_set;

const LAYOUTS: usize = 20;
const W: u32 = 64;
const H: u32 = 48;
const CANVAS: (f64, f64) = (800.0, 600.0);
const FRAME_MS: f64 = 1000.0 / 60.0;
const FLUSH_MS: f64 = 200.0;

fn target(i: usize) -> Region {
    let (x0, y0) = (5.0 + (i % 4) as f64 * 12.0, 5.0 + (i % 3) as f64 * 10.0);
    Region::from_polygon(vec![
        [x0, y0],
        [x0 + 10.0, y0],
        [x0 + 10.0, y0 + 10.0],
        [x0, y0 + 10.0],
    ])
}

fn write_study(dir: &std::path::Path) -> std::path::PathBuf {
    fake_set::FakeSet {
        width_px: W,
        height_px: H,
        generator: "texsearch online bench",
        target,
        grey: |i, _, _, _| i as u8 * 9,
        preview_margin_px: None,
    }
    .write(&dir.join("set"), LAYOUTS);
    let exp = dir.join("exp.toml");
    std::fs::write(
        &exp,
        "name = \"load\"\nstimulus_set = \"set\"\nseed = 5\n\n[preview]\nshow = \"none\"\n",
    )
    .unwrap();
    exp
}

type Client = hyper_util::client::legacy::Client<
    hyper_util::client::legacy::connect::HttpConnector,
    http_body_util::Full<hyper::body::Bytes>,
>;

async fn post(client: &Client, url: &str, body: &Value) -> (u16, Value) {
    let request = hyper::Request::post(url)
        .header("content-type", "application/json")
        .body(http_body_util::Full::new(hyper::body::Bytes::from(
            body.to_string(),
        )))
        .unwrap();
    let response = client.request(request).await.unwrap();
    let status = response.status().as_u16();
    let bytes = response.into_body().collect().await.unwrap().to_bytes();
    (
        status,
        serde_json::from_slice(&bytes).unwrap_or(Value::Null),
    )
}

/// One participant's whole session; returns (acknowledgement latencies ms, events sent).
async fn participant(
    client: Client,
    base: String,
    token: String,
    targets: Arc<Vec<Region>>,
) -> (Vec<f64>, u64) {
    let info = json!({"user_agent": "load", "screen_width_css": 800.0, "screen_height_css": 600.0,
        "device_pixel_ratio": 1.0, "canvas_width_px": 800, "canvas_height_px": 600, "refresh_hz": 60.0, "fullscreen": true});
    let (status, open) = post(
        &client,
        &format!("{base}/api/open"),
        &json!({"token": token, "tab": "t", "client": info}),
    )
    .await;
    assert_eq!(status, 200, "{open}");
    let run = open["run"].as_str().unwrap().to_string();
    let rect = (
        open["config"]["stimulus_rect"]["x_px"].as_f64().unwrap(),
        open["config"]["stimulus_rect"]["y_px"].as_f64().unwrap(),
    );
    let mut screen = open["screen"].clone();
    let page = Instant::now();
    let now_ms = || page.elapsed().as_secs_f64() * 1000.0 + 1000.0;
    let mut events: Vec<Value> = Vec::new();
    let (mut first, mut sent) = (0u64, 0u64);
    let mut latencies = Vec::new();
    let mut onset_ms = now_ms();
    let mut last_flush = now_ms();
    let mut next_frame = now_ms();
    let mut frames_of_screen = 0u32;
    loop {
        tokio::time::sleep_until(tokio::time::Instant::from_std(
            page + Duration::from_secs_f64((next_frame - 1000.0).max(0.0) / 1000.0),
        ))
        .await;
        let t = now_ms();
        next_frame += FRAME_MS;
        events.push(json!({"k": "f", "t": t, "n": screen["n"], "s": screen["id"]}));
        frames_of_screen += 1;
        if frames_of_screen == 1 {
            onset_ms = t;
        }
        let id = screen["id"].as_str().unwrap().to_string();
        let wait_ms = if id.starts_with("stimulus") {
            600.0
        } else {
            300.0
        };
        let mut urgent = false;
        if id != "end" && t - onset_ms >= wait_ms && frames_of_screen >= 2 {
            let (x, y) = if id.starts_with("stimulus") {
                let image = screen["view"]["image"].as_str().unwrap();
                let i: usize = image[1..3].parse().unwrap();
                let b = &targets[i - 1].bbox;
                (rect.0 + (b.x0 + b.x1) / 2.0, rect.1 + (b.y0 + b.y1) / 2.0)
            } else {
                (CANVAS.0 / 2.0, CANVAS.1 / 2.0)
            };
            events.push(json!({"k": "d", "t": t + 1.0, "x": x, "y": y}));
            if let Some(next) = screen.get("on_accept").filter(|v| !v.is_null()) {
                screen = next.clone();
                frames_of_screen = 0;
            }
            onset_ms = f64::INFINITY;
            urgent = true;
        }
        if (urgent || t - last_flush >= FLUSH_MS) && !events.is_empty() {
            last_flush = t;
            let n = events.len() as u64;
            let body =
                json!({"token": token, "tab": "t", "run": run, "first": first, "events": events});
            let started = Instant::now();
            let (status, ack) = post(&client, &format!("{base}/api/events"), &body).await;
            latencies.push(started.elapsed().as_secs_f64() * 1000.0);
            assert_eq!(status, 200, "{ack}");
            assert_eq!(ack["acked"].as_u64(), Some(first + n));
            first += n;
            sent += n;
            events.clear();
            let server = &ack["screen"];
            if server["n"].as_u64() > screen["n"].as_u64() {
                screen = server.clone();
                frames_of_screen = 0;
            }
            if ack["finished"] == true {
                return (latencies, sent);
            }
        }
    }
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
        .unwrap_or(200);
    let dir = tempfile::tempdir().unwrap();
    let experiment = Experiment::read(&write_study(dir.path())).unwrap();
    let stimuli = experiment.load_stimuli().unwrap();
    let targets: Arc<Vec<Region>> = Arc::new((0..LAYOUTS).map(target).collect());
    let data_dir = experiment.data_dir();
    let (app, invitations, _) =
        App::prepare(experiment, stimuli, 1, n, Some("bench-admin".into())).unwrap();
    let server_rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let listener = server_rt
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .unwrap();
    let base = format!("http://{}", listener.local_addr().unwrap());
    let router = Arc::new(app).router();
    server_rt.spawn(async move {
        axum::serve(listener, router.into_make_service())
            .await
            .unwrap()
    });
    let client_rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let started = Instant::now();
    let results = client_rt.block_on(async {
        let client: Client =
            hyper_util::client::legacy::Client::builder(hyper_util::rt::TokioExecutor::new())
                .pool_max_idle_per_host(n)
                .build_http();
        let tasks: Vec<_> = invitations
            .iter()
            .map(|inv| {
                tokio::spawn(participant(
                    client.clone(),
                    base.clone(),
                    inv.token.clone(),
                    targets.clone(),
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
    let mut latencies: Vec<f64> = results
        .iter()
        .flat_map(|(l, _)| l.iter().copied())
        .collect();
    latencies.sort_by(f64::total_cmp);
    let events: u64 = results.iter().map(|(_, e)| e).sum();
    let pct = |p: f64| latencies[((latencies.len() - 1) as f64 * p).round() as usize];
    let (mut lost, mut duplicated) = (0usize, 0usize);
    for inv in &invitations {
        let csv = data_dir.join(format!("sub-{}_ses-1.csv", inv.subject));
        let mut reader = csv::Reader::from_path(&csv).unwrap();
        let mut seen = [0u32; LAYOUTS + 1];
        for row in reader.records() {
            let trial: usize = row.unwrap()[3].parse().unwrap();
            seen[trial] += 1;
        }
        lost += seen[1..].iter().filter(|&&c| c == 0).count();
        duplicated += seen[1..]
            .iter()
            .map(|&c| c.saturating_sub(1) as usize)
            .sum::<usize>();
    }
    println!("online load: {n} participants × {LAYOUTS} trials on 127.0.0.1, server on 2 tokio worker threads");
    println!("  wall time          {wall_s:.1} s");
    println!(
        "  events             {events} ({:.0} events/s)",
        events as f64 / wall_s
    );
    println!(
        "  requests           {} ({:.0} requests/s)",
        latencies.len(),
        latencies.len() as f64 / wall_s
    );
    println!(
        "  ack latency        p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        pct(0.5),
        pct(0.99),
        latencies[latencies.len() - 1]
    );
    if let Some(kib) = peak_memory_kib() {
        println!(
            "  peak memory        {:.1} MiB (VmHWM: server and simulated clients in one process)",
            kib as f64 / 1024.0
        );
    }
    println!("  trials lost        {lost}");
    println!("  trials duplicated  {duplicated}");
    assert_eq!((lost, duplicated), (0, 0), "every trial exactly once");
}
