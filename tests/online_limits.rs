//! `texsearch serve`'s bounds on what one process holds and one
//! participant writes, tried as an attacker would: thousands of sessions
//! under a limit of 1024 open files, a participant sending batches of
//! misclicks or frames past their budget, and a disk that fills up in the
//! middle of a batch (a real full tmpfs; this test needs root to mount it
//! and fails, saying so, without).
//!
//! The sessions of the descriptor test are 3,000 by default; set
//! `TEXSEARCH_FD_SESSIONS=10000` for the full count.

mod online_support;

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use online_support::{column, http, Study, ADMIN_TOKEN, HEIGHT_PX, WIDTH_PX};
use serde_json::{json, Value};

const CANVAS: (u32, u32) = (800, 600);

fn client_info() -> Value {
    json!({
        "user_agent": "scripted test client",
        "screen_width_css": 800.0, "screen_height_css": 600.0,
        "device_pixel_ratio": 1.0,
        "canvas_width_px": CANVAS.0, "canvas_height_px": CANVAS.1,
        "refresh_hz": 60.0, "fullscreen": true,
    })
}

/// `texsearch serve` as a child under `ulimit -n <open_files>`.
struct Server {
    child: Child,
    port: u16,
    invitations: Vec<(String, String)>,
}

impl Server {
    fn start(study: &Study, open_files: u32, invite: usize, options: &[&str]) -> Server {
        let mut child = Command::new("sh")
            .arg("-c")
            .arg(format!("ulimit -n {open_files} && exec \"$0\" \"$@\""))
            .arg(env!("CARGO_BIN_EXE_texsearch"))
            .arg("serve")
            .args(options)
            .arg(&study.experiment)
            .args(["--listen", "127.0.0.1:0", "--invite"])
            .arg(invite.to_string())
            .env("TEXSEARCH_ADMIN_TOKEN", ADMIN_TOKEN)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let (mut port, mut invitations) = (None, Vec::new());
        while port.is_none() || invitations.len() < invite {
            let line = lines.next().expect("serve printed its address").unwrap();
            if let Some(addr) = line.strip_prefix("listening on http://") {
                port = Some(addr.rsplit(':').next().unwrap().parse().unwrap());
            }
            if let Some(rest) = line.strip_prefix("subject ") {
                let (subject, link) = rest.split_once(": ").unwrap();
                let token = link.rsplit('/').next().unwrap().to_string();
                invitations.push((subject.to_string(), token));
            }
        }
        std::thread::spawn(move || for _ in lines {});
        Server {
            child,
            port: port.unwrap(),
            invitations,
        }
    }

    fn url(&self, path: &str) -> String {
        format!("http://127.0.0.1:{}{path}", self.port)
    }

    /// The server's open file descriptors now.
    fn open_files(&self) -> usize {
        std::fs::read_dir(format!("/proc/{}/fd", self.child.id()))
            .unwrap()
            .count()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

async fn post(server: &Server, path: &str, body: &Value) -> (u16, Value) {
    let (status, text) = http("POST", &server.url(path), &[], &body.to_string()).await;
    (
        status,
        serde_json::from_str(&text).unwrap_or(Value::String(text)),
    )
}

/// A scripted participant's run.
struct Run {
    token: String,
    run: String,
    next: u64,
    screen: Value,
    t: f64,
}

impl Run {
    async fn open(server: &Server, token: &str) -> (u16, Value, Option<Run>) {
        let body = json!({"token": token, "tab": "tab1", "client": client_info()});
        let (status, r) = post(server, "/api/open", &body).await;
        let run = (status == 200).then(|| Run {
            token: token.to_string(),
            run: r["run"].as_str().unwrap().to_string(),
            next: r["next_seq"].as_u64().unwrap(),
            screen: r["screen"].clone(),
            t: 1000.0,
        });
        (status, r, run)
    }

    async fn send(&mut self, server: &Server, events: Vec<Value>) -> (u16, Value) {
        let n = events.len() as u64;
        let body = json!({"token": self.token, "tab": "tab1", "run": self.run, "first": self.next, "events": events});
        let (status, r) = post(server, "/api/events", &body).await;
        if status == 200 {
            assert_eq!(r["acked"].as_u64(), Some(self.next + n), "{r}");
            self.next += n;
            self.screen = r["screen"].clone();
        }
        (status, r)
    }

    fn id(&self) -> String {
        self.screen["id"].as_str().unwrap().to_string()
    }

    /// A frame of the screen asked for, `dt_ms` after the last event.
    fn frame(&mut self, dt_ms: f64) -> Value {
        self.t += dt_ms;
        json!({"k": "f", "t": self.t, "n": self.screen["n"], "s": self.screen["id"]})
    }

    fn down(&mut self, x: f64, y: f64) -> Value {
        self.t += 1.0;
        json!({"k": "d", "t": self.t, "x": x, "y": y})
    }

    /// From the instructions to the stimulus of the trial under way.
    async fn reach_stimulus(&mut self, server: &Server) -> Value {
        if self.id() == "instructions" {
            let events = vec![self.frame(16.7), self.frame(300.0), self.down(400.0, 300.0)];
            let (status, r) = self.send(server, events).await;
            assert_eq!(status, 200, "{r}");
        }
        assert!(self.id().starts_with("calibration"), "{}", self.screen);
        let stimulus = self.screen["on_accept"].clone();
        let events = vec![self.frame(16.7), self.frame(300.0), self.down(400.0, 300.0)];
        let (status, r) = self.send(server, events).await;
        assert_eq!(status, 200, "{r}");
        stimulus
    }

    /// A frame of `stimulus` and a click on its target: the trial's end.
    fn hit(&mut self, stimulus: &Value) -> Vec<Value> {
        let b = Study::target_of(stimulus["view"]["image"].as_str().unwrap()).bbox;
        let (rx, ry) = rect();
        self.t += 16.7;
        let frame = json!({"k": "f", "t": self.t, "n": stimulus["n"], "s": stimulus["id"]});
        self.t += 400.0;
        let down = json!({"k": "d", "t": self.t, "x": rx + (b.x0 + b.x1) / 2.0, "y": ry + (b.y0 + b.y1) / 2.0});
        vec![frame, down]
    }

    /// A whole one-trial session from its first screen to its end screen's
    /// onset acknowledged.
    async fn complete(&mut self, server: &Server) {
        let stimulus = self.reach_stimulus(server).await;
        let events = self.hit(&stimulus);
        let (status, r) = self.send(server, events).await;
        assert_eq!((status, r["finished"].as_bool()), (200, Some(true)), "{r}");
        assert_eq!(self.id(), "end");
        let events = vec![self.frame(16.7), self.frame(16.7)];
        let (status, r) = self.send(server, events).await;
        assert_eq!(status, 200, "{r}");
    }
}

/// Where the stimulus is on the 800×600 canvas (native scaling, centred).
fn rect() -> (f64, f64) {
    (
        f64::from((CANVAS.0 - WIDTH_PX) / 2),
        f64::from((CANVAS.1 - HEIGHT_PX) / 2),
    )
}

/// A registry of `n` participants with known tokens, written before the
/// server starts (as `n` enrolments would have left it).
fn seed_registry(study: &Study, n: usize) -> Vec<(String, String)> {
    let dir = study.data_dir().join("online");
    std::fs::create_dir_all(&dir).unwrap();
    let mut text = String::from("subject\tenrolled\tvia\ttoken_sha256\n");
    let mut people = Vec::new();
    for i in 1..=n {
        let subject = format!("{i:03}");
        let token = format!("seeded-token-{i:06}-0123456789abcdef");
        let hash = texsearch::provenance::sha256_hex(token.as_bytes());
        text.push_str(&format!("{subject}\t2026-01-01T00:00:00Z\tlink\t{hash}\n"));
        people.push((subject, token));
    }
    std::fs::write(dir.join("participants.tsv"), text).unwrap();
    people
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn thousands_of_sessions_ended_or_left_idle_stay_within_1024_open_files() {
    let n: usize = std::env::var("TEXSEARCH_FD_SESSIONS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3000);
    let study = Study::new(1, "");
    let people = seed_registry(&study, n);
    let server = std::sync::Arc::new(Server::start(&study, 1024, 0, &[]));
    let started = Instant::now();
    let workers = 8;
    let mut tasks = Vec::new();
    for w in 0..workers {
        let server = server.clone();
        let people: Vec<(usize, String)> = people
            .iter()
            .enumerate()
            .filter(|(i, _)| i % workers == w)
            .map(|(i, (_, token))| (i, token.clone()))
            .collect();
        tasks.push(tokio::spawn(async move {
            let mut idle_runs = Vec::new();
            for (i, token) in people {
                let (status, r, run) = Run::open(&server, &token).await;
                assert_eq!(status, 200, "session {i}: {r}");
                let mut run = run.unwrap();
                if i % 2 == 0 {
                    run.complete(&server).await;
                } else {
                    let events = vec![run.frame(16.7)];
                    let (status, r) = run.send(&server, events).await;
                    assert_eq!(status, 200, "session {i}: {r}");
                    if idle_runs.len() < 3 {
                        idle_runs.push(run);
                    }
                }
            }
            idle_runs
        }));
    }
    let mut idle_runs = Vec::new();
    for t in tasks {
        idle_runs.extend(t.await.unwrap());
    }
    let elapsed = started.elapsed();
    let open_files = server.open_files();
    eprintln!("{n} sessions in {elapsed:.1?}; the server holds {open_files} open files");
    assert!(
        open_files <= 4 * 100 + 64,
        "{open_files} open files: the runs' files are not closed"
    );
    // A run closed while idle: its page's next batch finds it gone, and the
    // session opens again in a new run, at its trial, and ends.
    let mut old = idle_runs.remove(0);
    let events = vec![old.frame(16.7)];
    let (status, r) = old.send(&server, events).await;
    assert_eq!(
        (status, r["error"].as_str()),
        (409, Some("run_gone")),
        "{r}"
    );
    let (status, r, run) = Run::open(&server, &old.token).await;
    assert_eq!((status, r["run_number"].as_u64()), (200, Some(2)), "{r}");
    run.unwrap().complete(&server).await;
    let subject = &people.iter().find(|(_, t)| *t == old.token).unwrap().0;
    assert_eq!(column(&study.csv(subject), "trial"), ["1"]);
    // Every other session ended kept one trial row, and the run files of
    // the ended ones are closed (the registry and the listener aside).
    for (i, (subject, _)) in people.iter().enumerate().step_by(2).take(20) {
        assert_eq!(column(&study.csv(subject), "trial"), ["1"], "session {i}");
    }
}

#[tokio::test]
async fn a_run_idle_for_the_idle_timeout_has_its_files_closed_and_reopens() {
    let study = Study::new(1, "");
    let server = Server::start(&study, 1024, 6, &["--run-idle-timeout-s", "1"]);
    let base = server.open_files();
    let mut runs = Vec::new();
    for (_, token) in &server.invitations[..5] {
        let (status, r, run) = Run::open(&server, token).await;
        assert_eq!(status, 200, "{r}");
        runs.push(run.unwrap());
    }
    let open = server.open_files();
    assert!(open >= base + 5 * 4, "{base} then {open} open files");
    tokio::time::sleep(Duration::from_millis(1200)).await;
    // The next opening looks for idle runs.
    let (status, r, _) = Run::open(&server, &server.invitations[5].1).await;
    assert_eq!(status, 200, "{r}");
    let after = server.open_files();
    assert!(
        after <= base + 4 + 8,
        "{base} at start, {open} with five runs, {after} after they idled"
    );
    let mut old = runs.remove(0);
    let events = vec![old.frame(16.7)];
    let (status, r) = old.send(&server, events).await;
    assert_eq!(
        (status, r["error"].as_str()),
        (409, Some("run_gone")),
        "{r}"
    );
    let (status, r, run) = Run::open(&server, &old.token).await;
    assert_eq!((status, r["run_number"].as_u64()), (200, Some(2)), "{r}");
    run.unwrap().complete(&server).await;
}

#[tokio::test]
async fn batches_of_misclicks_stop_at_the_participant_byte_budget_across_runs() {
    let study = Study::new(2, "");
    let server = Server::start(&study, 1024, 2, &["--participant-budget-mib", "0.05"]);
    let (subject, token) = server.invitations[0].clone();
    let (status, r, run) = Run::open(&server, &token).await;
    assert_eq!(status, 200, "{r}");
    let mut run = run.unwrap();
    let stimulus = run.reach_stimulus(&server).await;
    let (rx, ry) = rect();
    let mut refused = None;
    for batch in 0..20 {
        let mut events =
            vec![json!({"k": "f", "t": run.t + 16.7, "n": stimulus["n"], "s": stimulus["id"]})];
        run.t += 16.7;
        for _ in 0..1999 {
            events.push(run.down(rx + 1.0, ry + 1.0));
        }
        let (status, r) = run.send(&server, events).await;
        if status != 200 {
            refused = Some((batch, status, r));
            break;
        }
    }
    let (batch, status, r) = refused.expect("the budget stopped the misclicks");
    assert_eq!((status, r["error"].as_str()), (413, Some("budget")), "{r}");
    assert!(batch >= 1, "the first batch is within the budget");
    assert!(r["message"].as_str().unwrap().contains("0.05 MiB"), "{r}");
    let log = study
        .data_dir()
        .join(format!("sub-{subject}_ses-1_events.jsonl"));
    let written = std::fs::metadata(&log).unwrap().len();
    assert!(
        written < 2 * 1024 * 1024,
        "{written} bytes of events: at most one batch past the budget"
    );
    // A new run does not reset it.
    let (status, r, _) = Run::open(&server, &token).await;
    assert_eq!((status, r["error"].as_str()), (413, Some("budget")), "{r}");
    // Another participant is served.
    let (status, r, _) = Run::open(&server, &server.invitations[1].1).await;
    assert_eq!(status, 200, "{r}");
}

#[tokio::test]
async fn frames_stop_at_the_participant_event_budget_across_runs() {
    let study = Study::new(2, "");
    let server = Server::start(&study, 1024, 1, &["--participant-budget-events", "2500"]);
    let token = server.invitations[0].1.clone();
    let (_, _, run) = Run::open(&server, &token).await;
    let mut run = run.unwrap();
    let frames = |run: &mut Run, n: usize| (0..n).map(|_| run.frame(16.7)).collect::<Vec<_>>();
    for _ in 0..2 {
        let events = frames(&mut run, 1000);
        let (status, r) = run.send(&server, events).await;
        assert_eq!(status, 200, "{r}");
    }
    // Up to the budget, then one more.
    let events = frames(&mut run, 500);
    let (status, r) = run.send(&server, events).await;
    assert_eq!(status, 200, "{r}");
    let events = frames(&mut run, 1);
    let (status, r) = run.send(&server, events).await;
    assert_eq!((status, r["error"].as_str()), (413, Some("budget")), "{r}");
    assert!(
        r["message"].as_str().unwrap().contains("2500 events"),
        "{r}"
    );
    // A new run may not send them either.
    let (status, r, _) = Run::open(&server, &token).await;
    assert_eq!((status, r["error"].as_str()), (413, Some("budget")), "{r}");
}

/// A tmpfs of `size` mounted on `dir` (created) until dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(dir: &Path, size: &str) -> Tmpfs {
        std::fs::create_dir_all(dir).unwrap();
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .output()
            .expect("running mount");
        assert!(
            out.status.success(),
            "this test fills a real disk: it mounts a tmpfs, which needs root (mount said: {})",
            String::from_utf8_lossy(&out.stderr).trim()
        );
        Tmpfs(dir.to_path_buf())
    }

    /// Fills it up: returns the filler file.
    fn fill(&self) -> PathBuf {
        let path = self.0.join("filler");
        let mut f = std::fs::File::create(&path).unwrap();
        let block = vec![7u8; 4096];
        while f.write_all(&block).is_ok() {}
        let _ = f.sync_all();
        path
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

#[tokio::test]
async fn a_batch_refused_on_a_full_disk_goes_on_in_a_new_run_once_space_returns() {
    let study = Study::new(2, "");
    let disk = Tmpfs::mount(&study.data_dir(), "2m");
    let server = Server::start(&study, 1024, 1, &[]);
    let (subject, token) = server.invitations[0].clone();
    let (_, _, run) = Run::open(&server, &token).await;
    let mut run = run.unwrap();
    let stimulus = run.reach_stimulus(&server).await;
    let filler = disk.fill();
    // Misclicks enough to need new blocks of the event log, then the hit.
    let (rx, ry) = rect();
    let mut events =
        vec![json!({"k": "f", "t": run.t + 16.7, "n": stimulus["n"], "s": stimulus["id"]})];
    run.t += 16.7;
    for _ in 0..300 {
        events.push(run.down(rx + 1.0, ry + 1.0));
    }
    events.extend(run.hit(&stimulus));
    let (status, r) = run.send(&server, events.clone()).await;
    assert_eq!((status, r["error"].as_str()), (500, Some("server")), "{r}");
    // The page's resend: the run is gone (its files closed), not refused
    // for its frame times.
    let (status, r) = run.send(&server, events.clone()).await;
    assert_eq!(
        (status, r["error"].as_str()),
        (409, Some("run_gone")),
        "{r}"
    );
    // Its reopen fails while the disk is full, and works once it is not.
    let (status, r, _) = Run::open(&server, &token).await;
    assert_eq!(status, 500, "{r}");
    std::fs::remove_file(&filler).unwrap();
    let (status, r, run) = Run::open(&server, &token).await;
    assert_eq!((status, r["run_number"].as_u64()), (200, Some(2)), "{r}");
    let mut run = run.unwrap();
    // The trial under way at the failure runs again, and the session ends.
    run.t = 100_000.0;
    run.complete_trials(&server, 2).await;
    let csv = study.csv(&subject);
    assert_eq!(column(&csv, "trial"), ["1", "2"], "each trial once");
    assert_eq!(column(&csv, "run"), ["2", "2"]);
    let sidecar: Value =
        serde_json::from_slice(&std::fs::read(csv.with_extension("json")).unwrap()).unwrap();
    assert_eq!(sidecar["status"], "complete");
    assert_eq!(sidecar["runs"][0]["status"], "interrupted");
    // The event log: whole lines (a torn one was moved aside), none twice.
    let log = std::fs::read_to_string(
        study
            .data_dir()
            .join(format!("sub-{subject}_ses-1_events.jsonl")),
    )
    .unwrap();
    let mut lines: Vec<&str> = log.lines().collect();
    for line in &lines {
        serde_json::from_str::<Value>(line).unwrap_or_else(|e| panic!("{e}: {line}"));
    }
    let total = lines.len();
    lines.sort_unstable();
    lines.dedup();
    assert_eq!(lines.len(), total, "no event logged twice");
    drop(server);
    drop(disk);
}

impl Run {
    /// `trials` trials from the first screen of a run to the end.
    async fn complete_trials(&mut self, server: &Server, trials: usize) {
        for trial in 1..=trials {
            let stimulus = self.reach_stimulus(server).await;
            let events = self.hit(&stimulus);
            let (status, r) = self.send(server, events).await;
            assert_eq!(status, 200, "trial {trial}: {r}");
        }
        assert_eq!(self.id(), "end");
    }
}

#[test]
fn a_manifest_naming_a_file_outside_its_set_is_refused_before_anything_is_served() {
    let study = Study::new(2, "");
    let secret = study.dir.path().join("secret.txt");
    let manifest_path = study.dir.path().join("set/manifest.json");
    let original: Value = serde_json::from_slice(&std::fs::read(&manifest_path).unwrap()).unwrap();
    let sha256 = texsearch::provenance::sha256_hex(&std::fs::read(&secret).unwrap());
    // With the right hash, so that only the name can give it away.
    for (field, name) in [
        ("target_preview", "../secret.txt"),
        ("target_preview", "/etc/passwd"),
        ("image", "../set/L01_Original.png"),
    ] {
        let mut manifest = original.clone();
        if field == "image" {
            manifest["images"][0]["file"] = json!(name);
        } else {
            manifest["layouts"][0]["target_preview"] = json!({"file": name, "sha256": sha256});
        }
        std::fs::write(&manifest_path, manifest.to_string()).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_texsearch"))
            .arg("serve")
            .arg(&study.experiment)
            .args(["--listen", "127.0.0.1:0"])
            .env("TEXSEARCH_ADMIN_TOKEN", ADMIN_TOKEN)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{name}: served");
        assert!(
            stderr.contains("manifest.json")
                && stderr.contains(name)
                && stderr.contains("plain PNG file name"),
            "{name}: {stderr}"
        );
    }
}
