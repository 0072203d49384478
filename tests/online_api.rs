//! `texsearch serve` over plain HTTP: a scripted client's event stream
//! recorded exactly, mismatches flagged, resends applied once, and every
//! kind of forged or out-of-bounds request refused.

mod online_support;

use std::time::{Duration, Instant};

use online_support::{
    column, connect_from, http, read_until_closed, send_raw, signal, wait_exit, Server, Study,
    ADMIN_TOKEN, HEIGHT_PX, WIDTH_PX,
};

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

async fn post(server: &Server, path: &str, body: &Value) -> (u16, Value) {
    let (status, text) = http("POST", &server.url(path), &[], &body.to_string()).await;
    (
        status,
        serde_json::from_str(&text).unwrap_or(Value::String(text)),
    )
}

async fn open(server: &Server, token: &str, tab: &str) -> (u16, Value) {
    post(
        server,
        "/api/open",
        &json!({"token": token, "tab": tab, "client": client_info()}),
    )
    .await
}

/// A scripted participant: numbered events on a made-up page clock.
struct Script<'a> {
    server: &'a Server,
    token: String,
    tab: String,
    run: String,
    next: u64,
    screen: Value,
}

impl<'a> Script<'a> {
    async fn open(server: &'a Server, token: &str) -> Script<'a> {
        let (status, r) = open(server, token, "tab1").await;
        assert_eq!(status, 200, "{r}");
        Script {
            server,
            token: token.into(),
            tab: "tab1".into(),
            run: r["run"].as_str().unwrap().into(),
            next: r["next_seq"].as_u64().unwrap(),
            screen: r["screen"].clone(),
        }
    }

    async fn send(&mut self, events: Vec<Value>) -> (u16, Value) {
        let n = events.len() as u64;
        let body = json!({"token": self.token, "tab": self.tab, "run": self.run, "first": self.next, "events": events});
        let (status, r) = post(self.server, "/api/events", &body).await;
        if status == 200 {
            assert_eq!(r["acked"].as_u64().unwrap(), self.next + n, "{r}");
            self.next += n;
            self.screen = r["screen"].clone();
        }
        (status, r)
    }

    fn n(&self) -> u64 {
        self.screen["n"].as_u64().unwrap()
    }

    fn id(&self) -> String {
        self.screen["id"].as_str().unwrap().to_string()
    }

    /// A frame of the screen the server asks for now.
    fn frame(&self, t: f64) -> Value {
        json!({"k": "f", "t": t, "n": self.n(), "s": self.id()})
    }
}

fn down(t: f64, x: f64, y: f64) -> Value {
    json!({"k": "d", "t": t, "x": x, "y": y})
}

/// Where the stimulus is on the 800×600 canvas (native scaling, centred).
fn rect() -> (f64, f64) {
    (
        f64::from((CANVAS.0 - WIDTH_PX) / 2),
        f64::from((CANVAS.1 - HEIGHT_PX) / 2),
    )
}

#[tokio::test]
async fn a_scripted_session_is_recorded_with_search_times_on_the_page_clock() {
    let study = Study::new(3, "");
    let server = Server::start(&study, 0, 1);
    let token = server.invitations[0].1.clone();
    let mut s = Script::open(&server, &token).await;
    assert_eq!(s.id(), "instructions");
    let (cx, cy) = (400.0, 300.0);
    let mut t = 1000.0;
    s.send(vec![s.frame(t), down(t + 500.0, 10.0, 10.0)]).await;
    let mut expected_rt = Vec::new();
    for trial in 1..=3 {
        assert_eq!(s.id(), format!("calibration-{trial}"));
        t += 1000.0;
        // The anticipated stimulus, as the client draws it from the next frame.
        let stimulus = s.screen["on_accept"].clone();
        assert_eq!(stimulus["id"], format!("stimulus-{trial}"));
        let onset = t + 316.0 + 16.7;
        let image = stimulus["view"]["image"].as_str().unwrap().to_string();
        let b = Study::target_of(&image).bbox;
        let (rx, ry) = rect();
        let click = onset + 250.0 * f64::from(trial);
        let events = vec![
            s.frame(t),
            s.frame(t + 16.7),
            down(t + 316.0, cx + 3.0, cy - 2.0),
            json!({"k": "f", "t": onset, "n": stimulus["n"], "s": stimulus["id"]}),
            json!({"k": "f", "t": onset + 16.7, "n": stimulus["n"], "s": stimulus["id"]}),
            // A misclick in the image's corner, then the target.
            down(onset + 20.0, rx + 1.0, ry + 1.0),
            down(click, rx + (b.x0 + b.x1) / 2.0, ry + (b.y0 + b.y1) / 2.0),
        ];
        let (status, r) = s.send(events).await;
        assert_eq!(status, 200, "{r}");
        expected_rt.push((click - onset) / 1000.0);
        t = click + 100.0;
    }
    assert_eq!(s.id(), "end");
    let csv = study.csv(&server.invitations[0].0);
    let rts: Vec<f64> = column(&csv, "rt_s")
        .iter()
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(rts.len(), 3);
    for (rt, want) in rts.iter().zip(&expected_rt) {
        assert!(
            (rt - want).abs() < 1e-6,
            "rt_s {rt}, the page's clock says {want}"
        );
    }
    assert_eq!(column(&csv, "misclicks"), ["1", "1", "1"]);
    assert_eq!(column(&csv, "hit"), ["1", "1", "1"]);
    assert_eq!(column(&csv, "flags"), ["", "", ""]);
    let cal: Vec<f64> = column(&csv, "calibration_rt_s")
        .iter()
        .map(|v| v.parse().unwrap())
        .collect();
    assert!(cal.iter().all(|c| (c - 0.316).abs() < 1e-6), "{cal:?}");
    let sidecar: Value =
        serde_json::from_slice(&std::fs::read(csv.with_extension("json")).unwrap()).unwrap();
    assert_eq!(sidecar["status"], "complete");
    let display = &sidecar["runs"][0]["display"];
    assert_eq!(display["online"], true);
    assert_eq!(display["user_agent"], "scripted test client");
    assert_eq!(display["refresh_hz_estimate"], 60.0);
    assert_eq!(sidecar["runs"][0]["geometry"]["screen_width_px"], 800.0);
    // The finished session opens on its end screen, with no new run.
    let (status, r) = open(&server, &token, "tab9").await;
    assert_eq!((status, r["finished"].as_bool()), (200, Some(true)), "{r}");
}

#[tokio::test]
async fn a_stimulus_the_server_did_not_ask_for_flags_the_trial_and_resends_apply_once() {
    let study = Study::new(2, "");
    let server = Server::start(&study, 0, 1);
    let (subject, token) = server.invitations[0].clone();
    let mut s = Script::open(&server, &token).await;
    s.send(vec![s.frame(100.0), down(200.0, 5.0, 5.0)]).await;
    let calibration = s.screen.clone();
    let stimulus = calibration["on_accept"].clone();
    // The client wrongly shows the stimulus after a click far off the dot.
    let events = vec![
        s.frame(300.0),
        down(400.0, 700.0, 500.0),
        json!({"k": "f", "t": 416.7, "n": stimulus["n"], "s": stimulus["id"]}),
    ];
    let (status, r) = s.send(events.clone()).await;
    assert_eq!(status, 200, "{r}");
    assert_eq!(s.id(), "calibration-1", "the server's screen stands");
    // The same batch again (a lost acknowledgement): applied once.
    let body =
        json!({"token": token, "tab": "tab1", "run": s.run, "first": s.next - 3, "events": events});
    let (status, r) = post(&server, "/api/events", &body).await;
    assert_eq!((status, r["acked"].as_u64()), (200, Some(s.next)), "{r}");
    // A batch that skips events is refused with the number expected.
    let body = json!({"token": token, "tab": "tab1", "run": s.run, "first": s.next + 5, "events": [s.frame(500.0)]});
    let (status, r) = post(&server, "/api/events", &body).await;
    assert_eq!(
        (status, r["error"].as_str(), r["next_seq"].as_u64()),
        (409, Some("gap"), Some(s.next)),
        "{r}"
    );
    // Then the trial is done properly.
    let b = Study::target_of(stimulus["view"]["image"].as_str().unwrap()).bbox;
    let (rx, ry) = rect();
    let events = vec![
        s.frame(500.0),
        down(600.0, 400.0, 300.0),
        json!({"k": "f", "t": 616.7, "n": stimulus["n"], "s": stimulus["id"]}),
        down(900.0, rx + b.x0 + 5.0, ry + b.y0 + 5.0),
    ];
    let (status, r) = s.send(events).await;
    assert_eq!(status, 200, "{r}");
    assert_eq!(s.id(), "calibration-2");
    let csv = study.csv(&subject);
    assert_eq!(column(&csv, "flags"), ["client-mismatch"]);
    assert_eq!(column(&csv, "calibration_misses"), ["1"]);
    assert_eq!(column(&csv, "trial"), ["1"]);
    let log =
        std::fs::read_to_string(csv.with_file_name(format!("sub-{subject}_ses-1_events.jsonl")))
            .unwrap();
    assert_eq!(
        log.matches("\"calibration_miss\"").count(),
        1,
        "the resent miss is logged once"
    );
}

#[tokio::test]
async fn forged_out_of_bounds_and_unauthorised_requests_are_refused() {
    let study = Study::new(2, "");
    let server = Server::start(&study, 0, 2);
    let (a_subject, a) = server.invitations[0].clone();
    let (b_subject, b) = server.invitations[1].clone();
    let mut sa = Script::open(&server, &a).await;
    sa.send(vec![sa.frame(10.0)]).await;

    // B's token with A's run: B has no run, and A's run is not B's.
    let forged = json!({"token": b, "tab": "tab1", "run": sa.run, "first": 1, "events": [down(20.0, 5.0, 5.0)]});
    let (status, r) = post(&server, "/api/events", &forged).await;
    assert_eq!(
        (status, r["error"].as_str()),
        (409, Some("run_gone")),
        "{r}"
    );
    assert!(!study.csv(&b_subject).exists(), "nothing was written for B");
    // A made-up token.
    let (status, r) = open(&server, &"f".repeat(64), "tab1").await;
    assert_eq!(
        (status, r["error"].as_str()),
        (404, Some("unknown_token")),
        "{r}"
    );
    // A second tab of A while A's first tab is active.
    let (status, r) = open(&server, &a, "tab2").await;
    assert_eq!(
        (status, r["error"].as_str()),
        (409, Some("other_tab")),
        "{r}"
    );
    let events = json!({"token": a, "tab": "tab2", "run": sa.run, "first": 1, "events": [down(20.0, 5.0, 5.0)]});
    assert_eq!(post(&server, "/api/events", &events).await.0, 409);

    // Out of bounds: time going back, a click off the canvas, NaN as a string,
    // too many events, a body too large, unknown fields.
    for (events, words) in [
        (json!([sa.frame(5.0)]), "before the previous frame"),
        (
            json!([down(30.0, 900.0, 10.0)]),
            "outside the 800×600 canvas",
        ),
        (
            json!([{"k": "d", "t": "NaN", "x": 1, "y": 1}]),
            "request body",
        ),
        (
            json!([{"k": "f", "t": 30.0, "n": 1, "s": "instructions", "who": "B"}]),
            "unknown field",
        ),
    ] {
        let body =
            json!({"token": a, "tab": "tab1", "run": sa.run, "first": sa.next, "events": events});
        let (status, r) = post(&server, "/api/events", &body).await;
        assert_eq!(status, 400, "{r}");
        assert!(
            r["message"].as_str().unwrap().contains(words),
            "{words}: {r}"
        );
    }
    let many: Vec<Value> = (0..2001).map(|i| sa.frame(100.0 + f64::from(i))).collect();
    let body = json!({"token": a, "tab": "tab1", "run": sa.run, "first": sa.next, "events": many});
    assert_eq!(post(&server, "/api/events", &body).await.0, 400);
    let huge = format!("{{\"pad\": \"{}\"}}", "x".repeat(300 * 1024));
    assert_eq!(
        http("POST", &server.url("/api/events"), &[], &huge).await.0,
        413
    );

    // Files: only the manifest's images; never the manifest, the data or the experiment.
    assert_eq!(
        http("GET", &server.url("/stimuli/L01_Original.png"), &[], "")
            .await
            .0,
        200
    );
    for path in [
        "/stimuli/manifest.json",
        "/stimuli/..%2Fsecret.txt",
        "/stimuli/../secret.txt",
        "/secret.txt",
        "/exp.toml",
        "/texture-search/data/",
        &format!("/stimuli/..%2Ftexture-search%2Fdata%2Fsub-{a_subject}_ses-1.csv"),
    ] {
        assert_eq!(
            http("GET", &server.url(path), &[], "").await.0,
            404,
            "{path}"
        );
    }
    // The data needs the admin token; a participant's token is not one.
    assert_eq!(
        http("GET", &server.url("/admin/data"), &[], "").await.0,
        401
    );
    let bearer_a = format!("Bearer {a}");
    assert_eq!(
        http(
            "GET",
            &server.url("/admin/data"),
            &[("authorization", &bearer_a)],
            ""
        )
        .await
        .0,
        401
    );
    let admin = format!("Bearer {ADMIN_TOKEN}");
    let (status, list) = http(
        "GET",
        &server.url("/admin/data"),
        &[("authorization", &admin)],
        "",
    )
    .await;
    assert_eq!(status, 200);
    let file = format!("sub-{a_subject}_ses-1.csv");
    assert!(list.contains(&file), "{list}");
    let (status, csv) = http(
        "GET",
        &server.url(&format!("/admin/data/{file}")),
        &[("authorization", &admin)],
        "",
    )
    .await;
    assert_eq!(status, 200);
    assert!(csv.starts_with("subject,session,run,trial"), "{csv}");
    assert_eq!(
        http(
            "GET",
            &server.url("/admin/data/..%2F..%2Fexp.toml"),
            &[("authorization", &admin)],
            ""
        )
        .await
        .0,
        404
    );

    // The request rate of one participant is bounded.
    let body = json!({"token": a, "tab": "tab1", "run": sa.run, "first": 0, "events": []});
    let mut limited = 0;
    for _ in 0..120 {
        if post(&server, "/api/events", &body).await.0 == 429 {
            limited += 1;
        }
    }
    assert!(limited > 0, "120 requests at once were all served");
}

#[tokio::test]
async fn the_open_link_enrols_the_next_subjects_and_records_recruitment_ids() {
    let study = Study::new(2, "[online]\nopen_enrolment = true\nid_params = [\"SONA_ID\"]\nhash_id_params = true\ncompletion_url = \"https://app.prolific.com/submissions/complete?cc=TEST\"\n");
    std::fs::create_dir_all(study.data_dir()).unwrap();
    let server = Server::start(&study, 0, 0);
    let mut tokens = Vec::new();
    for pid in ["p1", "p2"] {
        let body =
            json!({"params": {"PROLIFIC_PID": pid, "STUDY_ID": "s", "SONA_ID": "9", "other": "x"}});
        let (status, r) = post(&server, "/api/enrol", &body).await;
        assert_eq!(status, 200, "{r}");
        tokens.push(r["token"].as_str().unwrap().to_string());
    }
    let again = json!({"params": {"PROLIFIC_PID": "p1"}});
    assert_eq!(post(&server, "/api/enrol", &again).await.0, 409);
    let registry =
        std::fs::read_to_string(study.data_dir().join("online/participants.tsv")).unwrap();
    let lines: Vec<&str> = registry.lines().collect();
    assert_eq!(lines.len(), 3, "{registry}");
    assert!(lines[0].contains("PROLIFIC_PID") && lines[0].contains("SONA_ID"));
    assert!(
        lines[1].starts_with("001\t") && lines[2].starts_with("002\t"),
        "{registry}"
    );
    assert!(
        !registry.contains("p1") && registry.contains("sha256:"),
        "hashed: {registry}"
    );
    assert!(!registry.contains(&tokens[0]));
    let s = Script::open(&server, &tokens[1]).await;
    let sidecar: Value = serde_json::from_slice(
        &std::fs::read(study.data_dir().join("sub-002_ses-1.json")).unwrap(),
    )
    .unwrap();
    let recruitment = &sidecar["runs"][0]["display"]["recruitment"];
    assert!(
        recruitment["PROLIFIC_PID"]
            .as_str()
            .unwrap()
            .starts_with("sha256:"),
        "{recruitment}"
    );
    assert!(recruitment.get("other").is_none());
    assert_eq!(s.id(), "instructions");
}

fn texsearch(args: &[&std::ffi::OsStr]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .args(args)
        .output()
        .unwrap()
}

#[tokio::test]
async fn recruitment_ids_go_into_the_bids_participants_table_and_are_described() {
    let study = Study::new(
        2,
        "[online]\nopen_enrolment = true\nid_params = [\"SONA_ID\"]\n",
    );
    std::fs::create_dir_all(study.data_dir()).unwrap();
    let server = Server::start(&study, 0, 0);
    let body = json!({"params": {"PROLIFIC_PID": "pp1", "STUDY_ID": "st9", "SESSION_ID": "se3", "SONA_ID": "77"}});
    let (status, r) = post(&server, "/api/enrol", &body).await;
    assert_eq!(status, 200, "{r}");
    let mut s = Script::open(&server, r["token"].as_str().unwrap()).await;
    // The instructions, then each trial: the dot, then the target.
    let (x0, y0) = rect();
    s.send(vec![s.frame(10.0)]).await;
    s.send(vec![down(20.0, 400.0, 300.0)]).await;
    let mut t = 30.0;
    for trial in 1..=2 {
        assert_eq!(s.id(), format!("calibration-{trial}"));
        s.send(vec![s.frame(t)]).await;
        s.send(vec![down(t + 10.0, 400.0, 300.0)]).await;
        assert_eq!(s.id(), format!("stimulus-{trial}"));
        let image = s.screen["view"]["image"].as_str().unwrap().to_string();
        let b = Study::target_of(&image).bbox;
        s.send(vec![
            s.frame(t + 20.0),
            down(
                t + 500.0,
                x0 + (b.x0 + b.x1) / 2.0,
                y0 + (b.y0 + b.y1) / 2.0,
            ),
        ])
        .await;
        t += 1000.0;
    }
    assert_eq!(column(&study.csv("001"), "trial"), ["1", "2"]);
    let bids = study.dir.path().join("bids");
    let out = texsearch(&[
        "export".as_ref(),
        "bids".as_ref(),
        study.data_dir().as_os_str(),
        bids.as_os_str(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let tsv = std::fs::read_to_string(bids.join("participants.tsv")).unwrap();
    let rows: Vec<Vec<&str>> = tsv.lines().map(|l| l.split('\t').collect()).collect();
    let at = |name: &str| {
        rows[0]
            .iter()
            .position(|c| *c == name)
            .unwrap_or_else(|| panic!("no {name}: {tsv}"))
    };
    assert_eq!(rows[1][0], "sub-001");
    // Recruitment ids are only ever kept hashed, in the export too.
    let hashed = texsearch::online::registry::hash_param;
    assert_eq!(rows[1][at("PROLIFIC_PID")], hashed("pp1"));
    assert_eq!(rows[1][at("STUDY_ID")], hashed("st9"));
    assert_eq!(rows[1][at("SESSION_ID")], hashed("se3"));
    assert_eq!(rows[1][at("SONA_ID")], hashed("77"));
    assert!(!tsv.contains("pp1"), "{tsv}");
    let described: Value =
        serde_json::from_slice(&std::fs::read(bids.join("participants.json")).unwrap()).unwrap();
    for name in ["PROLIFIC_PID", "STUDY_ID", "SESSION_ID", "SONA_ID"] {
        let d = described[name]["Description"].as_str().unwrap_or_default();
        assert!(
            d.contains(name) && d.contains("SHA-256"),
            "{name}: {described}"
        );
    }
}

/// The shipped experiment with its three outcome links.
fn shipped_with_links(layouts: usize) -> Study {
    let study = Study::shipped(layouts);
    let mut toml = std::fs::read_to_string(&study.experiment).unwrap();
    toml.push_str(
        "\n[online]\n\
         completion_url = \"https://app.prolific.com/submissions/complete?cc=C1COMPLT\"\n\
         decline_url = \"https://app.prolific.com/submissions/complete?cc=C2NOCONS\"\n\
         screen_out_url = \"https://app.prolific.com/submissions/complete?cc=C3SCREEN\"\n",
    );
    std::fs::write(&study.experiment, toml).unwrap();
    study
}

/// Every file name in `dir` (not recursing), sorted.
fn names_in(dir: &std::path::Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[tokio::test]
async fn the_shipped_experiment_asks_for_the_fields_after_consent_and_validates_them() {
    let study = shipped_with_links(4);
    let server = Server::start(&study, 0, 1);
    let (subject, token) = server.invitations[0].clone();
    // Consent comes first: no field is asked before the session opens.
    let mut s = Script::open(&server, &token).await;
    assert_eq!(s.id(), "consent-0");
    let side = study.data_dir().join(format!("sub-{subject}_ses-1.json"));
    let stored = || -> Value { serde_json::from_slice(&std::fs::read(&side).unwrap()).unwrap() };
    assert_eq!(
        stored()["participant"],
        json!({}),
        "nothing personal before consent"
    );
    let buttons: Vec<&str> = s.screen["view"]["buttons"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["key"].as_str().unwrap())
        .collect();
    assert_eq!(buttons, ["scroll_down", "agree", "decline"]);
    s.send(vec![
        s.frame(10.0),
        json!({"k": "k", "t": 20.0, "key": "agree"}),
    ])
    .await;
    // Then the fields, as a form the state machine asks for.
    assert_eq!(s.id(), "participant-fields");
    assert_eq!(s.screen["view"]["kind"], "form");
    let names: Vec<&str> = s.screen["view"]["fields"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["age", "sex", "handedness"]);
    assert!(stored()["consent"]["agreed"].as_bool().unwrap());
    // Wrong values: refused with the field named, as --info refuses them;
    // nothing stored, the form again.
    let mut t = 30.0;
    for (values, words) in [
        (
            json!({"age": "12", "sex": "F", "handedness": "right"}),
            "age",
        ),
        (
            json!({"age": "30", "sex": "X", "handedness": "right"}),
            "sex",
        ),
        (
            json!({"age": "30", "sex": "F", "handedness": ""}),
            "handedness: please give a value",
        ),
        (
            json!({"age": "30", "sex": "F", "handedness": "right", "shoe": "9"}),
            "shoe",
        ),
    ] {
        let (status, r) = s
            .send(vec![
                s.frame(t),
                json!({"k": "p", "t": t + 5.0, "values": values}),
            ])
            .await;
        t += 10.0;
        assert_eq!(status, 200, "{r}");
        assert_eq!(s.id(), "participant-fields", "{r}");
        let message = s.screen["view"]["message"].as_str().unwrap();
        assert!(message.contains(words), "{words}: {message}");
        assert_eq!(stored()["participant"], json!({}));
    }
    s.send(vec![
        s.frame(t),
        json!({"k": "p", "t": t + 5.0, "values": {"age": "30", "sex": "F", "handedness": "left"}}),
    ])
    .await;
    assert_eq!(s.id(), "instructions");
    let sidecar = stored();
    assert_eq!(
        sidecar["participant"],
        json!({"age": 30, "sex": "F", "handedness": "left"}),
        "stored as --info stores them"
    );
    assert!(sidecar["participant_given"].is_string());
    // The event log says when, never what.
    let log = std::fs::read_to_string(
        study
            .data_dir()
            .join(format!("sub-{subject}_ses-1_events.jsonl")),
    )
    .unwrap();
    assert!(log.contains("\"participant_fields\""), "{log}");
    assert!(!log.contains("left") && !log.contains("\"age\""), "{log}");
}

#[tokio::test]
async fn a_declined_consent_leaves_only_its_status_and_is_sent_to_the_decline_link() {
    let study = shipped_with_links(4);
    let server = Server::start(&study, 0, 1);
    let (subject, token) = server.invitations[0].clone();
    let mut s = Script::open(&server, &token).await;
    assert_eq!(s.id(), "consent-0");
    let paragraphs = s.screen["view"]["paragraphs"].as_array().unwrap().len();
    s.send(vec![
        s.frame(10.0),
        json!({"k": "k", "t": 20.0, "key": "scroll_down"}),
    ])
    .await;
    assert_eq!(s.id(), "consent-1");
    assert_eq!(
        s.screen["view"]["paragraphs"].as_array().unwrap().len(),
        paragraphs - 1
    );
    let (status, r) = s
        .send(vec![
            s.frame(30.0),
            down(35.0, 400.0, 300.0),
            json!({"k": "k", "t": 40.0, "key": "decline"}),
        ])
        .await;
    assert_eq!(status, 200, "{r}");
    assert_eq!(r["finished"], true);
    assert_eq!(s.id(), "end");
    assert_eq!(
        r["outcome_url"], "https://app.prolific.com/submissions/complete?cc=C2NOCONS",
        "the decline link, never the completion link"
    );
    let end = s.screen["view"]["paragraphs"][0].as_str().unwrap();
    assert!(end.contains("nothing was recorded"), "{end}");
    // The end page's frame is acknowledged and recorded nowhere.
    s.send(vec![s.frame(50.0)]).await;

    // Nothing was recorded: the sidecar keeps the status and the times.
    let sub = format!("sub-{subject}_ses-1");
    let session_files: Vec<String> = names_in(&study.data_dir())
        .into_iter()
        .filter(|n| n.starts_with("sub-"))
        .collect();
    assert_eq!(
        session_files,
        [format!("{sub}.json"), format!("{sub}.lock")]
    );
    let text = std::fs::read_to_string(study.data_dir().join(format!("{sub}.json"))).unwrap();
    let sidecar: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(sidecar["status"], "declined");
    assert_eq!(sidecar["consent"]["agreed"], false);
    assert!(sidecar["started"].is_string() && sidecar["ended"].is_string());
    assert_eq!(sidecar["participant"], json!({}));
    assert_eq!(sidecar["runs"], json!([]));
    for personal in [
        "user_agent",
        "scripted test client",
        "device_pixel_ratio",
        "recruitment",
    ] {
        assert!(!text.contains(personal), "{personal} in {text}");
    }
    // The zip download holds the same: the declined sidecar, no more.
    let bearer = format!("Bearer {ADMIN_TOKEN}");
    let bytes = online_support::http_bytes(
        &server.url("/admin/data.zip"),
        &[("authorization", &bearer)],
    )
    .await;
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes)).unwrap();
    let names: Vec<String> = (0..zip.len())
        .map(|i| zip.by_index(i).unwrap().name().to_string())
        .filter(|n| n.starts_with("sub-"))
        .collect();
    assert_eq!(names, [format!("{sub}.json")]);
    let mut inside = String::new();
    std::io::Read::read_to_string(
        &mut zip.by_name(&format!("{sub}.json")).unwrap(),
        &mut inside,
    )
    .unwrap();
    assert_eq!(inside, text);
    // Reopening shows the end again, with the decline link, and starts nothing.
    let (status, r) = open(&server, &token, "tab1").await;
    assert_eq!((status, r["finished"].as_bool()), (200, Some(true)), "{r}");
    assert_eq!(
        r["outcome_url"],
        "https://app.prolific.com/submissions/complete?cc=C2NOCONS"
    );
    assert!(r["screen"]["view"]["paragraphs"][0]
        .as_str()
        .unwrap()
        .contains("did not agree"));
    // export bids and analyze leave the declined session out and say so.
    let bids = study.dir.path().join("bids");
    let export = texsearch(&[
        "export".as_ref(),
        "bids".as_ref(),
        study.data_dir().as_os_str(),
        bids.as_os_str(),
    ]);
    let said = String::from_utf8_lossy(&export.stderr).into_owned()
        + &String::from_utf8_lossy(&export.stdout);
    assert!(
        !export.status.success(),
        "no session left to export: {said}"
    );
    assert!(!bids.join("participants.tsv").exists());
}

#[tokio::test]
async fn a_screen_too_small_is_sent_to_the_screen_out_link_and_an_abort_to_the_decline_link() {
    let study = Study::new(
        2,
        "[online]\n\
         completion_url = \"https://example.org/done\"\n\
         decline_url = \"https://example.org/declined\"\n\
         screen_out_url = \"https://example.org/screened-out\"\n",
    );
    let server = Server::start(&study, 0, 2);
    let (_, small) = server.invitations[0].clone();
    let mut client = client_info();
    client["canvas_width_px"] = json!(200);
    client["canvas_height_px"] = json!(150);
    let (status, r) = post(
        &server,
        "/api/open",
        &json!({"token": small, "tab": "tab1", "client": client}),
    )
    .await;
    assert_eq!(
        (status, r["error"].as_str()),
        (422, Some("too_small")),
        "{r}"
    );
    assert_eq!(r["link"], "https://example.org/screened-out");
    assert!(!r.to_string().contains("example.org/done"), "{r}");

    // Stopped from the pause page: aborted, the decline link.
    let (_, token) = server.invitations[1].clone();
    let mut s = Script::open(&server, &token).await;
    assert_eq!(s.id(), "instructions");
    let (_, r) = s
        .send(vec![
            s.frame(10.0),
            json!({"k": "k", "t": 20.0, "key": "escape"}),
        ])
        .await;
    assert_eq!(s.id(), "pause", "{r}");
    assert!(r["outcome_url"].is_null(), "no link while it runs: {r}");
    let (_, r) = s
        .send(vec![
            s.frame(30.0),
            json!({"k": "k", "t": 40.0, "key": "quit"}),
        ])
        .await;
    assert_eq!(r["finished"], true, "{r}");
    assert_eq!(r["outcome_url"], "https://example.org/declined");
}

#[tokio::test]
async fn the_data_zip_needs_the_admin_token_and_holds_the_session_files() {
    let study = Study::new(2, "");
    let server = Server::start(&study, 0, 1);
    let (subject, token) = server.invitations[0].clone();
    let mut s = Script::open(&server, &token).await;
    s.send(vec![s.frame(10.0), down(20.0, 400.0, 300.0)]).await;
    let url = server.url("/admin/data.zip");
    assert_eq!(http("GET", &url, &[], "").await.0, 401);
    let wrong = [("authorization", "Bearer not-the-token")];
    assert_eq!(http("GET", &url, &wrong, "").await.0, 401);
    let bearer = format!("Bearer {ADMIN_TOKEN}");
    let (status, _) = http("GET", &url, &[("authorization", &bearer)], "").await;
    assert_eq!(status, 200);
    // The body as bytes (http() returns text): fetch it again raw.
    let bytes = online_support::http_bytes(&url, &[("authorization", &bearer)]).await;
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes)).unwrap();
    let mut names: Vec<String> = (0..zip.len())
        .map(|i| zip.by_index(i).unwrap().name().to_string())
        .collect();
    names.sort();
    let sub = format!("sub-{subject}_ses-1");
    assert_eq!(
        names,
        [
            "online/participants.tsv".to_string(),
            format!("{sub}.csv"),
            format!("{sub}.json"),
            format!("{sub}_cursor.tsv.gz"),
            format!("{sub}_events.jsonl"),
        ]
    );
    for name in [format!("{sub}.json"), format!("{sub}_events.jsonl")] {
        let mut inside = Vec::new();
        std::io::Read::read_to_end(&mut zip.by_name(&name).unwrap(), &mut inside).unwrap();
        assert_eq!(
            inside,
            std::fs::read(study.data_dir().join(&name)).unwrap(),
            "{name}"
        );
    }
    assert!(
        !names.iter().any(|n| n.contains("admin")),
        "the admin token's hash stays out"
    );
}

#[tokio::test]
async fn the_temporaries_of_an_enrolment_killed_half_way_are_removed_at_start() {
    let study = Study::new(3, "");
    let online = study.data_dir().join("online");
    std::fs::create_dir_all(&online).unwrap();
    let old = std::time::SystemTime::now() - std::time::Duration::from_secs(600);
    for name in [".participants.tsv.Zq81kP.tmp", ".participants.tsv.mine"] {
        let f = std::fs::File::create(online.join(name)).unwrap();
        f.set_modified(old).unwrap();
    }
    let server = Server::start(&study, 0, 1);
    // The server enrolled its invitation (the registry is written) and
    // removed the killed write's temporary, and nothing else.
    assert!(online.join("participants.tsv").is_file());
    assert!(!online.join(".participants.tsv.Zq81kP.tmp").exists());
    assert!(online.join(".participants.tsv.mine").exists());
    drop(server);
}

/// A request line and one header, then nothing: the slowloris request.
const HALF_SENT: &[u8] = b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n";

#[tokio::test]
async fn an_address_holding_its_maximum_of_stalled_requests_leaves_a_participant_served() {
    let study = Study::new(2, "");
    let header_timeout = Duration::from_secs(2);
    let server = Server::start_with(
        &study,
        0,
        0,
        &[
            "--max-connections-per-address",
            "20",
            "--header-timeout-s",
            "2",
            "--body-timeout-s",
            "1",
        ],
    );
    // A body that stops short of its length, from a fourth address.
    let slow_body = connect_from("127.0.0.4", server.port).await;
    send_raw(
        &slow_body,
        b"POST /api/events HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{\"token\":",
    )
    .await;
    let slow_since = Instant::now();
    let slow_body = tokio::spawn(async move {
        let (got, closed) = read_until_closed(&slow_body, Duration::from_secs(5)).await;
        (got, closed, slow_since.elapsed())
    });
    // An idle keep-alive connection from a third address, after one answer.
    let idle = connect_from("127.0.0.3", server.port).await;
    send_raw(&idle, b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n").await;
    let idle_since = Instant::now();
    let idle = tokio::spawn(async move {
        let (got, closed) = read_until_closed(&idle, Duration::from_secs(5)).await;
        (got, closed, idle_since.elapsed())
    });
    // The attacker: its maximum of half-sent requests from 127.0.0.1.
    let mut stalled = Vec::new();
    for _ in 0..20 {
        let stream = connect_from("127.0.0.1", server.port).await;
        send_raw(&stream, HALF_SENT).await;
        let opened = Instant::now();
        stalled.push(tokio::spawn(async move {
            let (_, closed) = read_until_closed(&stream, Duration::from_secs(5)).await;
            (closed, opened.elapsed())
        }));
    }
    // One more from the same address is over its bound: closed at once.
    let over = connect_from("127.0.0.1", server.port).await;
    let over_since = Instant::now();
    let (got, closed) = read_until_closed(&over, Duration::from_secs(1)).await;
    let over_s = over_since.elapsed();
    assert!(
        closed && got.is_empty(),
        "the 21st connection was not closed"
    );
    assert!(over_s < header_timeout / 2, "closed after {over_s:?}");
    // A participant from another address is served, promptly.
    let asked = Instant::now();
    let participant = connect_from("127.0.0.2", server.port).await;
    send_raw(
        &participant,
        b"GET /client.css HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n",
    )
    .await;
    let (got, closed) = read_until_closed(&participant, Duration::from_secs(1)).await;
    let answered = asked.elapsed();
    let text = String::from_utf8_lossy(&got);
    assert!(closed && text.starts_with("HTTP/1.1 200"), "{text}");
    assert!(
        answered < Duration::from_millis(500),
        "answered after {answered:?}"
    );
    // The stalled requests are closed at the header timeout, not before.
    let mut stalled_s = (f64::INFINITY, 0.0_f64);
    for task in stalled {
        let (closed, after) = task.await.unwrap();
        stalled_s = (
            stalled_s.0.min(after.as_secs_f64()),
            stalled_s.1.max(after.as_secs_f64()),
        );
        assert!(closed, "a stalled request was still open after {after:?}");
        assert!(
            after > header_timeout - Duration::from_millis(100)
                && after < header_timeout + Duration::from_secs(1),
            "a stalled request closed after {after:?}"
        );
    }
    let (got, closed, after) = idle.await.unwrap();
    assert!(String::from_utf8_lossy(&got).starts_with("HTTP/1.1 200"));
    assert!(
        closed && after < header_timeout + Duration::from_secs(1),
        "the idle connection was closed: {closed}, after {after:?}"
    );
    let (got, closed, body_after) = slow_body.await.unwrap();
    let text = String::from_utf8_lossy(&got);
    assert!(closed && text.starts_with("HTTP/1.1 400"), "{text}");
    assert!(
        body_after > Duration::from_millis(900) && body_after < Duration::from_secs(2),
        "the slow body was refused after {body_after:?}"
    );
    // Their slots are given back: the attacker's address is served again.
    let (status, _) = http("GET", &server.url("/"), &[], "").await;
    assert_eq!(status, 200);
    eprintln!(
        "over the bound closed after {over_s:?}; participant answered in {answered:?}; stalled closed after {:.3} to {:.3} s; idle closed after {after:?}; slow body refused after {body_after:?}",
        stalled_s.0, stalled_s.1
    );
}

#[tokio::test]
async fn ctrl_c_stops_the_server_within_5_s_while_connections_stay_open_and_keeps_acknowledged_trials(
) {
    let study = Study::new(2, "");
    let mut server = Server::start(&study, 0, 1);
    let (subject, token) = server.invitations[0].clone();
    let mut s = Script::open(&server, &token).await;
    let t = 1000.0;
    s.send(vec![s.frame(t), down(t + 500.0, 10.0, 10.0)]).await;
    let t = t + 1000.0;
    let stimulus = s.screen["on_accept"].clone();
    let onset = t + 316.0 + 16.7;
    let b = Study::target_of(stimulus["view"]["image"].as_str().unwrap()).bbox;
    let (rx, ry) = rect();
    let events = vec![
        s.frame(t),
        down(t + 316.0, 400.0, 300.0),
        json!({"k": "f", "t": onset, "n": stimulus["n"], "s": stimulus["id"]}),
        down(
            onset + 400.0,
            rx + (b.x0 + b.x1) / 2.0,
            ry + (b.y0 + b.y1) / 2.0,
        ),
    ];
    let (status, r) = s.send(events).await;
    assert_eq!((status, s.id()), (200, "calibration-2".to_string()), "{r}");
    // A keep-alive connection left idle after its answer, and a request
    // half sent.
    let idle = connect_from("127.0.0.1", server.port).await;
    send_raw(&idle, b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n").await;
    let (got, closed) = read_until_closed(&idle, Duration::from_millis(300)).await;
    assert!(!closed && String::from_utf8_lossy(&got).starts_with("HTTP/1.1 200"));
    let half = connect_from("127.0.0.1", server.port).await;
    send_raw(&half, HALF_SENT).await;
    tokio::time::sleep(Duration::from_millis(100)).await;

    let signalled = Instant::now();
    signal(server.child.id(), "INT");
    let idle = tokio::spawn(async move {
        let (_, closed) = read_until_closed(&idle, Duration::from_secs(6)).await;
        (closed, signalled.elapsed())
    });
    let exit = wait_exit(&mut server.child, Duration::from_secs(5)).await;
    let stopped = signalled.elapsed();
    let status = exit.unwrap_or_else(|| panic!("still running {stopped:?} after SIGINT"));
    assert!(status.success(), "{status}");
    let (closed, idle_after) = idle.await.unwrap();
    assert!(
        closed && idle_after < Duration::from_secs(1),
        "idle connection closed after {idle_after:?}"
    );
    let (_, closed) = read_until_closed(&half, Duration::from_millis(100)).await;
    assert!(
        closed,
        "the half-sent request's connection outlived the server"
    );
    eprintln!("stopped {stopped:?} after SIGINT; the idle connection closed after {idle_after:?}");

    let csv = study.csv(&subject);
    assert_eq!(column(&csv, "hit"), ["1"]);
    let sidecar: Value =
        serde_json::from_slice(&std::fs::read(csv.with_extension("json")).unwrap()).unwrap();
    assert_eq!(sidecar["runs"].as_array().unwrap().len(), 1, "{sidecar}");
    let log = std::fs::read_to_string(
        study
            .data_dir()
            .join(format!("sub-{subject}_ses-1_events.jsonl")),
    )
    .unwrap();
    assert!(log.ends_with('\n'));
    for line in log.lines() {
        serde_json::from_str::<Value>(line).unwrap_or_else(|e| panic!("{e}: {line}"));
    }
    // And the session opens again after a restart.
    let server = Server::start(&study, 0, 0);
    let (status, r) = open(&server, &token, "tab2").await;
    assert_eq!(status, 200, "{r}");
}
