//! Subject identity online, through the real `texsearch serve`: one server
//! per data folder, subject numbers shared with the lab through the data
//! folder's ledger, the participant registry append-only and repaired after
//! a SIGKILL, recruitment ids hashed, screen-outs recorded and retried.

mod online_support;

use std::collections::BTreeSet;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use online_support::{http, Server, Study, ADMIN_TOKEN};
use serde_json::{json, Value};
use texsearch::experiment::open::{Display, OpenError, OpenMode, Opened, RunRequest};
use texsearch::experiment::participant::ParticipantInfo;
use texsearch::experiment::Experiment;
use texsearch::online::registry::hash_param;

fn client(width_px: u32, height_px: u32) -> Value {
    json!({
        "user_agent": "scripted test client",
        "screen_width_css": f64::from(width_px), "screen_height_css": f64::from(height_px),
        "device_pixel_ratio": 1.0,
        "canvas_width_px": width_px, "canvas_height_px": height_px,
        "refresh_hz": 60.0, "fullscreen": true,
    })
}

async fn post(server: &Server, path: &str, body: &Value) -> (u16, Value) {
    let (status, text) = http("POST", &server.url(path), &[], &body.to_string()).await;
    (
        status,
        serde_json::from_str(&text).unwrap_or(Value::String(text)),
    )
}

async fn open(server: &Server, token: &str, size: (u32, u32)) -> (u16, Value) {
    let body = json!({"token": token, "tab": "tab1", "client": client(size.0, size.1)});
    post(server, "/api/open", &body).await
}

async fn enrol(server: &Server, pid: Option<&str>) -> (u16, Value) {
    let params = match pid {
        Some(pid) => json!({"PROLIFIC_PID": pid}),
        None => json!({}),
    };
    post(server, "/api/enrol", &json!({ "params": params })).await
}

/// Starts a lab session of `subject` in the study's data folder exactly as
/// the lab window does (before its first frame), and leaves it unfinished.
fn lab_session(study: &Study, subject: &str) {
    let experiment = Experiment::read(&study.experiment).unwrap();
    let stimuli = experiment.load_stimuli().unwrap();
    let request = RunRequest::new(
        &experiment,
        &stimuli,
        subject.parse().unwrap(),
        1,
        OpenMode::Start,
    );
    let display = Display {
        width_px: 800,
        height_px: 600,
        refresh_hz: 60.0,
        facts: Value::Null,
    };
    let opened = request
        .open::<OpenError>(display, || Ok(ParticipantInfo::new()))
        .unwrap();
    assert!(matches!(opened, Opened::Running(_)));
}

fn registry(study: &Study) -> String {
    std::fs::read_to_string(study.data_dir().join("online/participants.tsv")).unwrap()
}

#[test]
fn a_second_server_on_one_data_folder_is_refused_naming_the_folder_and_the_lock() {
    let study = Study::new(2, "");
    let first = Server::start(&study, 0, 1);
    let before = registry(&study);
    let out = Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .arg("serve")
        .arg(&study.experiment)
        .args(["--listen", "127.0.0.1:0", "--invite", "3"])
        .env("TEXSEARCH_ADMIN_TOKEN", ADMIN_TOKEN)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    let data = study.data_dir();
    assert!(
        stderr.contains(&data.display().to_string())
            && stderr.contains(&data.join("online/server.lock").display().to_string())
            && stderr.contains(&format!("pid={}", first.child.id())),
        "{stderr}"
    );
    assert!(!String::from_utf8_lossy(&out.stdout).contains("subject "));
    assert_eq!(
        registry(&study),
        before,
        "the second server enrolled nobody"
    );
    // Once the first is gone (even by SIGKILL) a server starts again.
    first.kill();
    let again = Server::start(&study, 0, 1);
    assert_eq!(again.invitations[0].0, "002");
}

#[tokio::test]
async fn online_numbers_go_around_a_lab_subject_and_an_eighteen_digit_id() {
    let study = Study::new(2, "[online]\nopen_enrolment = true\n");
    lab_session(&study, "06");
    lab_session(&study, "999999999999999999");
    let server = Server::start(&study, 0, 6);
    let invited: Vec<&str> = server.invitations.iter().map(|(s, _)| s.as_str()).collect();
    assert_eq!(invited, ["001", "002", "003", "004", "005", "007"]);
    let mut subjects = BTreeSet::new();
    for _ in 0..3 {
        let (status, r) = enrol(&server, None).await;
        assert_eq!(status, 200, "{r}");
        let (status, opened) = open(&server, r["token"].as_str().unwrap(), (800, 600)).await;
        assert_eq!(status, 200, "{opened}");
        subjects.insert(opened["subject"].as_str().unwrap().to_string());
    }
    assert_eq!(
        subjects.into_iter().collect::<Vec<_>>(),
        ["008", "009", "010"],
        "one number each, none the lab's"
    );
    let ledger = std::fs::read_to_string(study.data_dir().join("subjects.tsv")).unwrap();
    assert!(ledger.contains("06\t6\tlab\t06\t"), "{ledger}");
}

#[tokio::test]
async fn an_online_participant_never_continues_a_lab_subjects_session() {
    let study = Study::new(2, "");
    lab_session(&study, "006");
    let csv = study.csv("006");
    let sidecar = study.data_dir().join("sub-006_ses-1.json");
    let before = (
        std::fs::read(&csv).unwrap(),
        std::fs::read(&sidecar).unwrap(),
    );
    // A registry from before the ledger that gave 006 to a link as well.
    let token = "c".repeat(64);
    let sha = texsearch::provenance::sha256_hex(token.as_bytes());
    std::fs::create_dir_all(study.data_dir().join("online")).unwrap();
    std::fs::write(
        study.data_dir().join("online/participants.tsv"),
        format!("subject\tenrolled\tvia\ttoken_sha256\tPROLIFIC_PID\n006\t2026-01-01T00:00:00Z\tlink\t{sha}\t\n"),
    )
    .unwrap();
    let server = Server::start(&study, 0, 0);
    let (status, r) = open(&server, &token, (800, 600)).await;
    assert_eq!(status, 500, "{r}");
    assert_eq!(r["error"], "server", "{r}");
    assert_eq!(
        (
            std::fs::read(&csv).unwrap(),
            std::fs::read(&sidecar).unwrap()
        ),
        before,
        "the lab session is untouched"
    );
}

#[tokio::test]
async fn a_server_killed_mid_enrolment_leaves_a_registry_that_opens_and_loses_no_link() {
    let study = Study::new(2, "[online]\nopen_enrolment = true\n");
    let server = Server::start(&study, 0, 0);
    let url = server.url("/api/enrol");
    // Enrolments in flight from 8 clients while the server is killed.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut clients = Vec::new();
    for c in 0..8 {
        let (url, stop) = (url.clone(), stop.clone());
        clients.push(tokio::spawn(async move {
            let mut tokens = Vec::new();
            let mut i = 0;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let pid = format!("pid-{c}-{i}");
                let body = json!({"params": {"PROLIFIC_PID": &pid}}).to_string();
                // A request the kill cuts off fails (the helper panics in
                // its own task): this client is done.
                let request = tokio::spawn({
                    let url = url.clone();
                    async move { http("POST", &url, &[], &body).await }
                });
                let Ok((status, text)) = request.await else {
                    break;
                };
                if status == 200 {
                    let r: Value = serde_json::from_str(&text).unwrap();
                    tokens.push((r["token"].as_str().unwrap().to_string(), pid));
                }
                i += 1;
                if status == 429 {
                    tokio::time::sleep(Duration::from_millis(20)).await;
                }
            }
            tokens
        }));
    }
    let started = Instant::now();
    while registry(&study).lines().count() < 15 && started.elapsed() < Duration::from_secs(20) {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let port = server.kill();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let mut tokens = Vec::new();
    for c in clients {
        tokens.extend(c.await.unwrap());
    }
    assert!(
        tokens.len() >= 10,
        "{} enrolments before the kill",
        tokens.len()
    );
    // And a line torn half-way, as a kill inside the write leaves it.
    let path = study.data_dir().join("online/participants.tsv");
    let mut bytes = std::fs::read(&path).unwrap();
    bytes.extend_from_slice(b"099\t2026-12-22T07:00:00Z\tenrol");
    std::fs::write(&path, &bytes).unwrap();
    let server = Server::start(&study, port, 0);
    let text = registry(&study);
    assert!(
        text.ends_with('\n') && !text.contains("\tenrol\n"),
        "{text}"
    );
    let side = study.data_dir().join("online/participants.tsv.torn-1");
    assert_eq!(
        std::fs::read_to_string(&side).unwrap(),
        "099\t2026-12-22T07:00:00Z\tenrol"
    );
    let leftovers: Vec<String> = [study.data_dir(), study.data_dir().join("online")]
        .iter()
        .flat_map(|dir| std::fs::read_dir(dir).unwrap())
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    // Every link handed out before the kill still opens its own subject.
    let mut subjects = BTreeSet::new();
    for (token, _) in &tokens {
        let (status, r) = open(&server, token, (800, 600)).await;
        assert_eq!(status, 200, "{r}");
        assert!(subjects.insert(r["subject"].as_str().unwrap().to_string()));
    }
    let (status, r) = enrol(&server, Some("after-the-kill")).await;
    assert_eq!(status, 200, "{r}");
    // Recruitment ids only hashed: every enrolled one, and never as given.
    for (_, pid) in &tokens {
        assert!(!text.contains(pid.as_str()), "{pid} in {text}");
        assert!(
            text.contains(&hash_param(pid)),
            "{pid} not hashed in {text}"
        );
    }
}

#[tokio::test]
async fn a_screened_out_participant_is_recorded_and_may_try_again_by_link_or_by_pid() {
    let study = Study::new(2, "[online]\nopen_enrolment = true\n");
    let server = Server::start(&study, 0, 0);
    let (status, r) = enrol(&server, Some("5f0c0ffee")).await;
    assert_eq!(status, 200, "{r}");
    let first = r["token"].as_str().unwrap().to_string();
    let (status, r) = open(&server, &first, (200, 150)).await;
    assert_eq!(
        (status, r["error"].as_str()),
        (422, Some("too_small")),
        "{r}"
    );
    let text = registry(&study);
    let line = text.lines().last().unwrap();
    let fields: Vec<&str> = line.split('\t').collect();
    assert_eq!(
        (fields[0], fields[2], fields[6], fields[7]),
        ("001", "screened-out", "200", "150"),
        "{text}"
    );
    assert!(
        fields[5].contains("too small") || fields[5].contains("smaller"),
        "{line}"
    );
    assert!(!text.contains("5f0c0ffee"), "{text}");
    // The same PROLIFIC_PID from another browser: a new link, the same
    // subject; the old link is replaced.
    let (status, r) = enrol(&server, Some("5f0c0ffee")).await;
    assert_eq!(status, 200, "{r}");
    let second = r["token"].as_str().unwrap().to_string();
    assert_eq!(open(&server, &first, (800, 600)).await.0, 404);
    // That link turned away too, on another small screen: recorded again.
    let (status, r) = open(&server, &second, (300, 200)).await;
    assert_eq!(status, 422, "{r}");
    let text = registry(&study);
    assert!(
        text.lines().last().unwrap().contains("\t300\t200\t"),
        "{text}"
    );
    // The same link on a larger screen.
    let (status, r) = open(&server, &second, (800, 600)).await;
    assert_eq!(status, 200, "{r}");
    assert_eq!(r["subject"], "001");
    // Once their session started, the PID is one enrolment as any other's:
    // nobody takes over the session with a new link.
    assert_eq!(enrol(&server, Some("5f0c0ffee")).await.0, 409);
    let (status, r) = open(&server, &second, (800, 600)).await;
    assert_eq!((status, r["subject"].as_str()), (200, Some("001")), "{r}");
    // A PID that was never screened out is still one enrolment only.
    assert_eq!(enrol(&server, Some("other")).await.0, 200);
    assert_eq!(enrol(&server, Some("other")).await.0, 409);
}
