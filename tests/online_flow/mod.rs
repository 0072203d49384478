//! A simulated participant of `texsearch serve`, driving the whole flow
//! over HTTP as the browser client does: consent (agree), the participant
//! fields, instructions, target previews, calibration
//! (the stimulus anticipated after the click on the dot), the stimulus
//! (a click on the target), practice feedback, breaks (clicked until
//! their minimum is over) and the end, with a frame event every frame, a
//! batch every `flush_ms` and right after each input, one request in
//! flight, and the client's reconciliation of screens. The page clock
//! runs `speed` times faster than real time (1: real time).
//!
//! [`check_on_disk`] then checks that every click and key the server
//! acknowledged is in the event log once and every trial in the CSV once.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use http_body_util::BodyExt;
use serde_json::{json, Value};
use texsearch::stimuli::manifest::Region;

/// The HTTP client the participants share.
pub type Client = hyper_util::client::legacy::Client<
    hyper_util::client::legacy::connect::HttpConnector,
    http_body_util::Full<hyper::body::Bytes>,
>;

/// A client keeping up to `idle` connections open.
pub fn client(idle: usize) -> Client {
    hyper_util::client::legacy::Client::builder(hyper_util::rt::TokioExecutor::new())
        .pool_max_idle_per_host(idle)
        .build_http()
}

/// How a simulated participant paces itself.
#[derive(Debug, Clone, Copy)]
pub struct Pace {
    /// Page clock per frame, ms.
    pub frame_ms: f64,
    /// A batch at least this often (page clock), ms.
    pub flush_ms: f64,
    /// Page clock ms per real ms.
    pub speed: f64,
    /// The canvas, device pixels.
    pub canvas_px: (u32, u32),
}

impl Default for Pace {
    fn default() -> Pace {
        Pace {
            frame_ms: 1000.0 / 60.0,
            flush_ms: 200.0,
            speed: 1.0,
            canvas_px: (800, 600),
        }
    }
}

/// What one participant did.
#[derive(Debug, Default, Clone)]
pub struct Outcome {
    /// Time from sending each batch to its acknowledgement, ms.
    pub latencies_ms: Vec<f64>,
    /// Events acknowledged.
    pub events: u64,
    /// Page times of the clicks acknowledged, ms.
    pub clicks_ms: Vec<f64>,
    /// Page times of the keys acknowledged, ms.
    pub keys_ms: Vec<f64>,
    /// The screens shown, by the id's word before its number (`consent`,
    /// `preview`, `break`, ...), with how many of each.
    pub screens: BTreeMap<String, u32>,
    /// Answers other than 200 that the participant retried (429).
    pub retries: u32,
    /// Whether the participant fields were asked.
    pub asked_fields: bool,
}

async fn post(client: &Client, url: &str, body: &Value) -> Result<(u16, Value), String> {
    let request = hyper::Request::post(url)
        .header("content-type", "application/json")
        .body(http_body_util::Full::new(hyper::body::Bytes::from(
            body.to_string(),
        )))
        .map_err(|e| e.to_string())?;
    let response = client
        .request(request)
        .await
        .map_err(|e| format!("{url}: {e}"))?;
    let status = response.status().as_u16();
    let bytes = response
        .into_body()
        .collect()
        .await
        .map_err(|e| format!("{url}: {e}"))?
        .to_bytes();
    Ok((
        status,
        serde_json::from_slice(&bytes).unwrap_or(Value::Null),
    ))
}

fn client_info(pace: &Pace) -> Value {
    json!({"user_agent": "simulated participant", "screen_width_css": pace.canvas_px.0,
        "screen_height_css": pace.canvas_px.1, "device_pixel_ratio": 1.0,
        "canvas_width_px": pace.canvas_px.0, "canvas_height_px": pace.canvas_px.1,
        "refresh_hz": 1000.0 / pace.frame_ms, "fullscreen": true})
}

/// Values for the participant fields an open asked for: each field's
/// first level, its minimum, or a word.
fn field_values(fields: &Value) -> Value {
    let mut values = serde_json::Map::new();
    for f in fields.as_array().into_iter().flatten() {
        let name = f["name"].as_str().unwrap_or_default().to_string();
        let value = match f["kind"].as_str() {
            Some("choice") => f["levels"][0].as_str().unwrap_or("x").to_string(),
            Some("integer" | "number") => f["min"]
                .as_f64()
                .map_or("30".into(), |m| format!("{}", (m.max(0.0) + 12.0).round())),
            _ => "x".to_string(),
        };
        values.insert(name, Value::String(value));
    }
    Value::Object(values)
}

/// Opens the session: asks again with the fields when they are asked for.
async fn open(
    client: &Client,
    base: &str,
    token: &str,
    pace: &Pace,
    outcome: &mut Outcome,
) -> Result<Value, String> {
    let mut body = json!({"token": token, "tab": "t", "client": client_info(pace)});
    for _ in 0..100 {
        let (status, r) = post(client, &format!("{base}/api/open"), &body).await?;
        match (status, r["error"].as_str()) {
            (200, _) => return Ok(r),
            (422, Some("participant_fields")) => {
                outcome.asked_fields = true;
                body["participant"] = field_values(&r["fields"]);
            }
            (429, _) => {
                outcome.retries += 1;
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            _ => return Err(format!("open: HTTP {status}: {r}")),
        }
    }
    Err("open: refused 100 times".into())
}

/// Runs one participant's whole session; `target_of` gives the target of
/// an image file of the set.
pub async fn participant(
    client: Client,
    base: String,
    token: String,
    pace: Pace,
    target_of: fn(&str) -> Region,
) -> Result<Outcome, String> {
    let mut outcome = Outcome::default();
    let opened = open(&client, &base, &token, &pace, &mut outcome).await?;
    if opened["finished"] == true {
        return Ok(outcome);
    }
    let run = opened["run"].as_str().unwrap_or_default().to_string();
    let stimulus_rect = (
        opened["config"]["stimulus_rect"]["x_px"]
            .as_f64()
            .unwrap_or(0.0),
        opened["config"]["stimulus_rect"]["y_px"]
            .as_f64()
            .unwrap_or(0.0),
    );
    let centre = (
        f64::from(pace.canvas_px.0) / 2.0,
        f64::from(pace.canvas_px.1) / 2.0,
    );
    let mut screen = opened["screen"].clone();
    let mut first = opened["next_seq"].as_u64().unwrap_or(0);
    let real_start = Instant::now();
    let page_start_ms = 1000.0;
    let mut t = page_start_ms;
    let mut events: Vec<Value> = Vec::new();
    let mut clicks: Vec<f64> = Vec::new();
    let mut keys: Vec<f64> = Vec::new();
    let mut last_flush = t;
    let mut shown_at = t;
    let mut frames_of_screen = 0u32;
    let mut end_seq: Option<u64> = None;
    let mut screen_key = String::new();
    let deadline = Instant::now() + Duration::from_secs(600);
    loop {
        if Instant::now() > deadline {
            return Err(format!("{token}: not finished after 600 s, at {screen}"));
        }
        let real = Duration::from_secs_f64((t - page_start_ms) / pace.speed / 1000.0);
        tokio::time::sleep_until(tokio::time::Instant::from_std(real_start + real)).await;
        let id = screen["id"].as_str().unwrap_or_default().to_string();
        let key = format!("{}:{id}", screen["n"]);
        if key != screen_key {
            screen_key = key;
            shown_at = t;
            frames_of_screen = 0;
            *outcome
                .screens
                .entry(id.split('-').next().unwrap_or_default().to_string())
                .or_default() += 1;
        }
        let seq = first + events.len() as u64;
        if id == "end" && end_seq.is_none() {
            end_seq = Some(seq);
        }
        events.push(json!({"k": "f", "t": t, "n": screen["n"], "s": id}));
        frames_of_screen += 1;
        let wait_ms = if id.starts_with("stimulus") {
            600.0
        } else {
            300.0
        };
        let mut urgent = false;
        // Answered after `wait_ms` and again every second until the screen
        // changes (a break takes clicks only after its minimum).
        if id != "end" && frames_of_screen >= 2 && t - shown_at >= wait_ms {
            let at = t + 1.0;
            if id.starts_with("consent") {
                events.push(json!({"k": "k", "t": at, "key": "agree"}));
                keys.push(at);
            } else if screen["view"]["kind"] == "form" {
                // The participant fields, after consent: one event with
                // every value, as the page's form sends them.
                outcome.asked_fields = true;
                let values = field_values(&screen["view"]["fields"]);
                events.push(json!({"k": "p", "t": at, "values": values}));
            } else {
                let (x, y) = if id.starts_with("stimulus") {
                    let image = screen["view"]["image"].as_str().unwrap_or_default();
                    let b = target_of(image).bbox;
                    (
                        stimulus_rect.0 + (b.x0 + b.x1) / 2.0,
                        stimulus_rect.1 + (b.y0 + b.y1) / 2.0,
                    )
                } else {
                    centre
                };
                events.push(json!({"k": "d", "t": at, "x": x, "y": y}));
                clicks.push(at);
                if let Some(next) = screen.get("on_accept").filter(|v| !v.is_null()) {
                    screen = next.clone();
                }
            }
            shown_at = t + 1000.0 - wait_ms;
            urgent = true;
        }
        t += pace.frame_ms;
        if !(urgent || t - last_flush >= pace.flush_ms) {
            continue;
        }
        last_flush = t;
        let n = events.len() as u64;
        let body =
            json!({"token": token, "tab": "t", "run": run, "first": first, "events": events});
        let sent = Instant::now();
        let (status, ack) = post(&client, &format!("{base}/api/events"), &body).await?;
        if status == 429 {
            outcome.retries += 1;
            continue;
        }
        if status != 200 {
            return Err(format!("{token}: events: HTTP {status}: {ack}"));
        }
        outcome
            .latencies_ms
            .push(sent.elapsed().as_secs_f64() * 1000.0);
        if ack["acked"].as_u64() != Some(first + n) {
            return Err(format!("{token}: acked {ack}, sent up to {}", first + n));
        }
        first += n;
        outcome.events += n;
        events.clear();
        outcome.clicks_ms.append(&mut clicks);
        outcome.keys_ms.append(&mut keys);
        let server = &ack["screen"];
        let (sn, mn) = (server["n"].as_u64(), screen["n"].as_u64());
        let ahead = sn > mn || (sn == mn && server["id"] != screen["id"]);
        if ahead || (sn < mn && !screen_was_anticipated(server, &screen)) {
            screen = server.clone();
        }
        let end_acked = end_seq.is_some_and(|e| first > e);
        if ack["finished"] == true && end_acked {
            return Ok(outcome);
        }
    }
}

/// Whether `mine` is the stimulus the client shows by itself after a
/// calibration click on `server`'s dot.
fn screen_was_anticipated(server: &Value, mine: &Value) -> bool {
    server["on_accept"]["n"] == mine["n"] && server["on_accept"]["id"] == mine["id"]
}

/// Checks `subject`'s session files in `data_dir` against what the server
/// acknowledged: the session complete in one run, every trial of its
/// schedule in the CSV once, every acknowledged click and key in the event
/// log once. Returns what was wrong, if anything.
pub fn check_on_disk(data_dir: &Path, subject: &str, outcome: &Outcome) -> Result<(), String> {
    let stem = data_dir.join(format!("sub-{subject}_ses-1"));
    let sidecar: Value = serde_json::from_slice(
        &std::fs::read(stem.with_extension("json")).map_err(|e| format!("{subject}: {e}"))?,
    )
    .map_err(|e| format!("{subject}: {e}"))?;
    if sidecar["status"] != "complete" {
        return Err(format!("{subject}: status {}", sidecar["status"]));
    }
    let trials = sidecar["schedule"].as_array().map_or(0, Vec::len);
    let mut reader = csv::Reader::from_path(stem.with_extension("csv"))
        .map_err(|e| format!("{subject}: {e}"))?;
    let mut seen = vec![0u32; trials + 1];
    for row in reader.records() {
        let row = row.map_err(|e| format!("{subject}: {e}"))?;
        let trial: usize = row[3].parse().map_err(|_| format!("{subject}: trial"))?;
        *seen
            .get_mut(trial)
            .ok_or(format!("{subject}: trial {trial}"))? += 1;
    }
    if trials == 0 || seen[1..].iter().any(|&c| c != 1) {
        return Err(format!("{subject}: trial rows {:?}", &seen[1..]));
    }
    let log = std::fs::read_to_string(format!("{}_events.jsonl", stem.display()))
        .map_err(|e| format!("{subject}: {e}"))?;
    let mut logged_clicks = Vec::new();
    let mut logged_keys = Vec::new();
    for line in log.lines() {
        let v: Value = serde_json::from_str(line).map_err(|e| format!("{subject}: {e}"))?;
        match v["event"].as_str() {
            Some("click") => logged_clicks.push(v["t_ns"].as_u64().unwrap_or(0)),
            Some("key") => logged_keys.push(v["t_ns"].as_u64().unwrap_or(0)),
            _ => {}
        }
    }
    let ns = |ms: &[f64]| {
        let mut v: Vec<u64> = ms.iter().map(|t| (t * 1e6).round() as u64).collect();
        v.sort_unstable();
        v
    };
    logged_clicks.sort_unstable();
    logged_keys.sort_unstable();
    if logged_clicks != ns(&outcome.clicks_ms) {
        return Err(format!(
            "{subject}: {} clicks acknowledged, {} logged",
            outcome.clicks_ms.len(),
            logged_clicks.len()
        ));
    }
    if logged_keys != ns(&outcome.keys_ms) {
        return Err(format!(
            "{subject}: keys acknowledged {:?}, logged {logged_keys:?}",
            outcome.keys_ms
        ));
    }
    Ok(())
}

/// The `p`-quantile (0..=1) of sorted `values`.
pub fn quantile(values: &[f64], p: f64) -> f64 {
    values[((values.len() - 1) as f64 * p).round() as usize]
}
