//! `texsearch run` and the subject ledger of its data folder: a lab subject
//! whose id or number an online participant holds is refused, naming that
//! participant, before anything is asked and before a window opens.

mod online_support;

use std::process::{Command, Output, Stdio};

use online_support::{http, Server, Study};
use serde_json::json;

/// `texsearch run` of the study with `args`, without a display: a refusal
/// must come before any window would.
fn run(study: &Study, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .arg("run")
        .arg(&study.experiment)
        .args(args)
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

fn session_files(study: &Study, subject: &str) -> Vec<String> {
    std::fs::read_dir(study.data_dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&format!("sub-{subject}_")))
        .collect()
}

#[test]
fn a_lab_subject_is_refused_the_number_of_an_online_participant() {
    let study = Study::new(2, "");
    let server = Server::start(&study, 0, 6);
    assert_eq!(server.invitations[5].0, "006");
    for id in ["06", "6", "P6", "006"] {
        let out = run(&study, &["--subject", id, "--windowed"]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{id}: {stderr}");
        assert!(
            stderr.contains(&format!("subject {id}: ")) && stderr.contains("online subject 006"),
            "{id}: {stderr}"
        );
        assert!(
            !stderr.contains("display"),
            "refused before a window: {stderr}"
        );
        assert!(session_files(&study, id).is_empty(), "{id}");
    }
    let out = run(&study, &["--subject", "06"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("its number 6 (its latin-square row)"),
        "{stderr}"
    );
    assert!(stderr.contains("subjects.tsv"), "{stderr}");
}

#[tokio::test]
async fn a_lab_run_never_resumes_an_online_session() {
    let study = Study::new(2, "");
    let server = Server::start(&study, 0, 1);
    let (subject, token) = server.invitations[0].clone();
    let client = json!({
        "user_agent": "scripted test client",
        "screen_width_css": 800.0, "screen_height_css": 600.0, "device_pixel_ratio": 1.0,
        "canvas_width_px": 800, "canvas_height_px": 600, "refresh_hz": 60.0, "fullscreen": true,
    });
    let body = json!({"token": token, "tab": "t1", "client": client}).to_string();
    let (status, text) = http("POST", &server.url("/api/open"), &[], &body).await;
    assert_eq!(status, 200, "{text}");
    server.kill();
    let sidecar = study.data_dir().join(format!("sub-{subject}_ses-1.json"));
    let before = std::fs::read(&sidecar).unwrap();
    let out = run(&study, &["--subject", &subject, "--resume"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("the id is held by online subject 001"),
        "{stderr}"
    );
    assert_eq!(std::fs::read(&sidecar).unwrap(), before);
}
