//! Fixtures of the online tests: a small textured stimulus set and an
//! experiment beside it, the real `texsearch serve` as a child process
//! (so it can be killed with SIGKILL and restarted), a plain HTTP client,
//! and headless Chromium driven through chromedriver (WebDriver) with
//! fantoccini.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use texsearch::stimuli::manifest::Region;

#[path = "../fake_set/mod.rs"]
mod fake_set;

/// Stimulus size of the fixture set.
pub const WIDTH_PX: u32 = 320;
/// Stimulus size of the fixture set.
pub const HEIGHT_PX: u32 = 240;
/// The admin token the test servers use.
pub const ADMIN_TOKEN: &str = "test-admin-token-0123456789";
/// The browser window (CSS px = device px: the scale factor is forced to 1).
pub const WINDOW_PX: (u32, u32) = (800, 600);

/// The target of layout `i`: a 40×40 square.
pub fn target(i: usize) -> Region {
    let x0 = 30.0 + (i % 4) as f64 * 60.0;
    let y0 = 30.0 + (i % 3) as f64 * 50.0;
    Region::from_polygon(vec![
        [x0, y0],
        [x0 + 40.0, y0],
        [x0 + 40.0, y0 + 40.0],
        [x0, y0 + 40.0],
    ])
}

/// Grey level of pixel `(x, y)` of layout `i` in condition `k`: a texture
/// with every level from 0 to 255, different per image.
pub fn texture(i: usize, k: usize, x: u32, y: u32) -> u8 {
    let v = (x * 7 + y * 13 + (x * y) % 31) as usize + i * 17 + k * 41;
    (v % 256) as u8
}

/// A study on disk: stimulus set and experiment file.
pub struct Study {
    pub dir: tempfile::TempDir,
    pub experiment: PathBuf,
    pub layouts: usize,
}

impl Study {
    /// `layouts` layouts; `extra_toml` is appended to the experiment file
    /// (with no target preview unless it has a `[preview]` table).
    pub fn new(layouts: usize, extra_toml: &str) -> Study {
        let preview = if extra_toml.contains("[preview]") {
            ""
        } else {
            "[preview]\nshow = \"none\"\n\n"
        };
        let study = Study::set_only(layouts);
        std::fs::write(
            &study.experiment,
            format!(
                "name = \"texture-search\"\nstimulus_set = \"set\"\nseed = 99\n\n[trial]\ntimeout_s = 20\n\n{preview}{extra_toml}"
            ),
        )
        .unwrap();
        study
    }

    /// The shipped experiments/texture-search.toml (consent, participant
    /// fields, target previews, practice with feedback, breaks) and its
    /// consent text, unchanged but for the stimulus set: the fixture set of
    /// `layouts` layouts.
    pub fn shipped(layouts: usize) -> Study {
        let study = Study::set_only(layouts);
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments");
        let toml = std::fs::read_to_string(root.join("texture-search.toml")).unwrap();
        let line = toml
            .lines()
            .find(|l| l.starts_with("stimulus_set"))
            .expect("the shipped experiment names its stimulus set");
        std::fs::write(
            &study.experiment,
            toml.replace(line, "stimulus_set = \"set\""),
        )
        .unwrap();
        std::fs::copy(
            root.join("texture-search-consent.md"),
            study.dir.path().join("texture-search-consent.md"),
        )
        .unwrap();
        study
    }

    /// The stimulus set (with target previews) and no experiment file yet.
    fn set_only(layouts: usize) -> Study {
        let dir = tempfile::tempdir().unwrap();
        let set = dir.path().join("set");
        fake_set::FakeSet {
            width_px: WIDTH_PX,
            height_px: HEIGHT_PX,
            generator: "texsearch online tests",
            target,
            grey: texture,
            preview_margin_px: Some(0),
        }
        .write(&set, layouts);
        // A secret file beside the set that no request may reach.
        std::fs::write(dir.path().join("secret.txt"), "not for participants").unwrap();
        let experiment = dir.path().join("exp.toml");
        Study {
            dir,
            experiment,
            layouts,
        }
    }

    pub fn data_dir(&self) -> PathBuf {
        self.dir.path().join("texture-search/data")
    }

    pub fn csv(&self, subject: &str) -> PathBuf {
        self.data_dir().join(format!("sub-{subject}_ses-1.csv"))
    }

    /// The image file of layout `layout` in the condition of `file`.
    pub fn image_path(&self, file: &str) -> PathBuf {
        self.dir.path().join("set").join(file)
    }

    /// The target of the layout an image file shows.
    pub fn target_of(file: &str) -> Region {
        let i: usize = file[1..3].parse().unwrap();
        target(i - 1)
    }
}

/// `texsearch serve` running as a child process.
pub struct Server {
    pub child: Child,
    pub port: u16,
    pub invitations: Vec<(String, String)>,
    pub stdout: Vec<String>,
}

impl Server {
    /// Starts the server on `port` (0: any free port), inviting `invite`.
    pub fn start(study: &Study, port: u16, invite: usize) -> Server {
        Server::start_with(study, port, invite, &[])
    }

    /// [`Server::start`] with more options of `texsearch serve`.
    pub fn start_with(study: &Study, port: u16, invite: usize, options: &[&str]) -> Server {
        Server::start_experiment(&study.experiment, port, invite, options)
    }

    /// Serves the experiment file `experiment` (any stimulus set) on `port`
    /// (0: any free port), inviting `invite`, with more `options`.
    pub fn start_experiment(
        experiment: &Path,
        port: u16,
        invite: usize,
        options: &[&str],
    ) -> Server {
        let mut child = Command::new(env!("CARGO_BIN_EXE_texsearch"))
            .arg("serve")
            .args(options)
            .arg(experiment)
            .arg("--listen")
            .arg(format!("127.0.0.1:{port}"))
            .arg("--invite")
            .arg(invite.to_string())
            .env("TEXSEARCH_ADMIN_TOKEN", ADMIN_TOKEN)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let mut stdout = Vec::new();
        let mut port_seen = None;
        let mut invitations = Vec::new();
        while port_seen.is_none() || invitations.len() < invite {
            let line = lines
                .next()
                .expect("serve printed its address and links")
                .unwrap();
            if let Some(addr) = line.strip_prefix("listening on http://") {
                port_seen = Some(addr.rsplit(':').next().unwrap().parse().unwrap());
            }
            if let Some(rest) = line.strip_prefix("subject ") {
                let (subject, link) = rest.split_once(": ").unwrap();
                let token = link.rsplit('/').next().unwrap().to_string();
                invitations.push((subject.to_string(), token));
            }
            stdout.push(line);
        }
        // Keep draining stdout so the server never blocks on a full pipe.
        std::thread::spawn(move || for _ in lines {});
        Server {
            child,
            port: port_seen.unwrap(),
            invitations,
            stdout,
        }
    }

    pub fn url(&self, path: &str) -> String {
        format!("http://127.0.0.1:{}{path}", self.port)
    }

    /// SIGKILL, as a crash would.
    pub fn kill(mut self) -> u16 {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
        self.port
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A plain HTTP request; returns (status, body).
pub async fn http(method: &str, url: &str, headers: &[(&str, &str)], body: &str) -> (u16, String) {
    use http_body_util::BodyExt;
    let client = hyper_util::client::legacy::Client::builder(hyper_util::rt::TokioExecutor::new())
        .build_http::<http_body_util::Full<hyper::body::Bytes>>();
    let mut request = hyper::Request::builder().method(method).uri(url);
    for (k, v) in headers {
        request = request.header(*k, *v);
    }
    if !body.is_empty() {
        request = request.header("content-type", "application/json");
    }
    let request = request
        .body(http_body_util::Full::new(hyper::body::Bytes::from(
            body.to_string(),
        )))
        .unwrap();
    let response = client.request(request).await.unwrap();
    let status = response.status().as_u16();
    let bytes = response.into_body().collect().await.unwrap().to_bytes();
    (status, String::from_utf8_lossy(&bytes).into_owned())
}

/// A GET whose body is returned as bytes (status 200 expected).
pub async fn http_bytes(url: &str, headers: &[(&str, &str)]) -> Vec<u8> {
    use http_body_util::BodyExt;
    let client = hyper_util::client::legacy::Client::builder(hyper_util::rt::TokioExecutor::new())
        .build_http::<http_body_util::Full<hyper::body::Bytes>>();
    let mut request = hyper::Request::builder().method("GET").uri(url);
    for (k, v) in headers {
        request = request.header(*k, *v);
    }
    let request = request.body(http_body_util::Full::default()).unwrap();
    let response = client.request(request).await.unwrap();
    assert_eq!(response.status().as_u16(), 200);
    response
        .into_body()
        .collect()
        .await
        .unwrap()
        .to_bytes()
        .to_vec()
}

/// A free TCP port on loopback (bound and released).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Headless Chromium under chromedriver.
pub struct Browser {
    pub client: fantoccini::Client,
    driver: Child,
    _profile: tempfile::TempDir,
}

impl Browser {
    pub async fn launch() -> Browser {
        Browser::launch_with(&[format!("--window-size={},{}", WINDOW_PX.0, WINDOW_PX.1)]).await
    }

    /// A browser whose screen and window are `width × height` CSS pixels
    /// (so its fullscreen is that size too).
    pub async fn launch_on_screen(width: u32, height: u32) -> Browser {
        Browser::launch_with(&[
            format!("--window-size={width},{height}"),
            format!("--screen-info={{{width}x{height}}}"),
        ])
        .await
    }

    async fn launch_with(size_args: &[String]) -> Browser {
        let port = free_port();
        use std::os::unix::process::CommandExt;
        // Its own process group, so that Drop can end chromedriver and every
        // Chromium process it started, whatever state the test left them in.
        let driver = Command::new("chromedriver")
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .process_group(0)
            .spawn()
            .expect("chromedriver on PATH (scripts/setup.d/chromium.sh installs Debian's chromium-driver)");
        let profile = tempfile::tempdir().unwrap();
        let mut args = vec![
            "--headless=new".to_string(),
            "--no-sandbox".into(),
            "--disable-gpu".into(),
            "--disable-quic".into(),
            "--no-first-run".into(),
            "--disable-background-networking".into(),
            "--disable-component-update".into(),
            "--disable-sync".into(),
            "--disable-dev-shm-usage".into(),
            "--force-device-scale-factor=1".into(),
            "--force-color-profile=srgb".into(),
            format!("--user-data-dir={}", profile.path().display()),
        ];
        args.extend_from_slice(size_args);
        let mut caps = serde_json::Map::new();
        caps.insert(
            "goog:chromeOptions".into(),
            serde_json::json!({"args": args, "binary": chromium_binary()}),
        );
        let deadline = Instant::now() + Duration::from_secs(30);
        let client = loop {
            let mut builder = fantoccini::ClientBuilder::new(
                hyper_util::client::legacy::connect::HttpConnector::new(),
            );
            builder.capabilities(caps.clone());
            match builder.connect(&format!("http://127.0.0.1:{port}")).await {
                Ok(c) => break c,
                Err(e) if Instant::now() < deadline => {
                    let _ = e;
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
                Err(e) => panic!("no WebDriver session: {e}"),
            }
        };
        Browser {
            client,
            driver,
            _profile: profile,
        }
    }

    /// Runs `script` (a function body) and returns its value.
    pub async fn js(&self, script: &str) -> serde_json::Value {
        self.client.execute(script, vec![]).await.unwrap()
    }

    /// Waits until `condition` (a JS expression) is true; panics with
    /// `what` and the page's state after `timeout`.
    pub async fn wait_until(&self, condition: &str, what: &str, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        let script = format!("return !!({condition});");
        loop {
            if self
                .client
                .execute(&script, vec![])
                .await
                .map(|v| v == serde_json::Value::Bool(true))
                .unwrap_or(false)
            {
                return;
            }
            if Instant::now() > deadline {
                let state = self.js("const t = window.texsearch; return {state: document.body.dataset.state, screen: t.screen, canvas: [document.getElementById('canvas').width, document.getElementById('canvas').height, innerWidth, innerHeight], frames: t.framesOfScreen, pending: t.events.length, last: t.events.slice(-3), text: document.body.innerText.slice(0, 400)};").await;
                panic!("timed out after {timeout:?} waiting for {what}: {state}");
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    /// Waits for the screen with this id to be drawn.
    pub async fn wait_screen(&self, id: &str) {
        self.wait_until(
            &format!(
                "document.body.dataset.screen === {id:?} && window.texsearch.framesOfScreen > 0"
            ),
            &format!("screen {id}"),
            Duration::from_secs(15),
        )
        .await;
    }

    /// The screen id drawn now.
    pub async fn screen(&self) -> String {
        self.js("return document.body.dataset.screen || '';")
            .await
            .as_str()
            .unwrap_or("")
            .to_string()
    }

    /// A real (trusted) left click at viewport pixel `(x, y)`.
    pub async fn click_at(&self, x: f64, y: f64) {
        use fantoccini::actions::{InputSource, MouseActions, PointerAction, MOUSE_BUTTON_LEFT};
        let mouse = MouseActions::new("mouse".into())
            .then(PointerAction::MoveTo {
                duration: None,
                x: x.round(),
                y: y.round(),
            })
            .then(PointerAction::Down {
                button: MOUSE_BUTTON_LEFT,
            })
            .then(PointerAction::Up {
                button: MOUSE_BUTTON_LEFT,
            });
        self.client.perform_actions(mouse).await.unwrap();
        self.client.release_actions().await.unwrap();
    }

    /// A real (trusted) key press and release: `value` a character, or a
    /// WebDriver key code such as `'\u{E00C}'` (Escape).
    pub async fn key(&self, value: char) {
        use fantoccini::actions::{InputSource, KeyAction, KeyActions};
        let keys = KeyActions::new("keyboard".into())
            .then(KeyAction::Down { value })
            .then(KeyAction::Up { value });
        self.client.perform_actions(keys).await.unwrap();
        self.client.release_actions().await.unwrap();
    }

    /// Opens `url`, clicks Start and waits for the instructions.
    pub async fn open_and_start(&self, url: &str) {
        self.client.goto(url).await.unwrap();
        self.start().await;
    }

    /// Clicks Start on the page shown and waits for the first screen.
    pub async fn start(&self) {
        self.wait_until(
            "document.body.dataset.state === 'start' && !document.getElementById('start').hidden",
            "the start page",
            Duration::from_secs(15),
        )
        .await;
        self.client
            .find(fantoccini::Locator::Id("start-button"))
            .await
            .unwrap()
            .click()
            .await
            .unwrap();
        self.wait_until(
            "document.body.dataset.state === 'running' && window.texsearch.framesOfScreen > 0",
            "the first screen",
            Duration::from_secs(20),
        )
        .await;
    }

    /// The canvas size in device (= CSS) pixels.
    pub async fn canvas(&self) -> (u32, u32) {
        let v = self
            .js("const c = document.getElementById('canvas'); return [c.width, c.height];")
            .await;
        (v[0].as_u64().unwrap() as u32, v[1].as_u64().unwrap() as u32)
    }

    /// The stimulus rectangle and canvas size the client uses.
    pub async fn layout(&self) -> (f64, f64, f64, f64) {
        let v = self.js("const c = window.texsearch.config; return [c.stimulus_rect.x_px, c.stimulus_rect.y_px, canvas_w(), 0]; function canvas_w() { return document.getElementById('canvas').width; }").await;
        let a = v.as_array().unwrap();
        (
            a[0].as_f64().unwrap(),
            a[1].as_f64().unwrap(),
            a[2].as_f64().unwrap(),
            a[3].as_f64().unwrap(),
        )
    }

    /// A real click on the element `css` selects.
    pub async fn click_element(&self, css: &str) {
        self.client
            .find(fantoccini::Locator::Css(css))
            .await
            .unwrap_or_else(|e| panic!("no element {css}: {e}"))
            .click()
            .await
            .unwrap();
    }

    /// Fills the participant form (waits for it) and submits it.
    pub async fn fill_fields(&self, values: &[(&str, &str)]) {
        self.wait_until(
            "!!window.texsearch.screen && window.texsearch.screen.view.kind === 'form' && !!document.getElementById('fields-submit')",
            "the participant form",
            Duration::from_secs(20),
        )
        .await;
        for (name, value) in values {
            self.client
                .execute(
                    "document.getElementById('field-' + arguments[0]).value = arguments[1];",
                    vec![(*name).into(), (*value).into()],
                )
                .await
                .unwrap();
        }
        self.click_element("#fields-submit").await;
    }

    /// Clicks through the screen now up: consent (the agree button), text
    /// pages, previews and feedback (anywhere), a break (until its minimum
    /// is over), the calibration dot (the centre) or the stimulus (the
    /// target's centre). Returns the screen id answered.
    pub async fn answer(&self) -> String {
        self.answer_with(&Study::target_of).await
    }

    /// [`Browser::answer`] on any stimulus set: `target_of` gives the target
    /// of the image file a stimulus screen shows.
    pub async fn answer_with(&self, target_of: &dyn Fn(&str) -> Region) -> String {
        let screen = self.screen().await;
        let (w, h) = self.canvas().await;
        let centre = (f64::from(w) / 2.0, f64::from(h) / 2.0);
        if screen.starts_with("consent-") {
            self.click_element("button[data-key='agree']").await;
        } else if screen == "pause" {
            // A click on the page does nothing here, as in the lab.
            self.click_element("button[data-key='continue']").await;
        } else if screen.starts_with("break-") {
            // Continue is ignored until the break's min_s is over.
            let n = self.js("return window.texsearch.screen.n;").await;
            let deadline = Instant::now() + Duration::from_secs(30);
            while self.js("return window.texsearch.screen.n;").await == n {
                assert!(Instant::now() < deadline, "the break never ended");
                self.click_at(centre.0, centre.1).await;
                tokio::time::sleep(Duration::from_millis(500)).await;
            }
        } else if screen == "instructions"
            || screen == "preview"
            || screen.starts_with("preview-")
            || screen.starts_with("feedback-")
            || screen.starts_with("calibration-")
        {
            // The calibration dot is at the canvas centre.
            self.click_at(centre.0, centre.1).await;
        } else if screen.starts_with("stimulus-") {
            let image = self.js("return window.texsearch.screen.view.image;").await;
            let target = target_of(image.as_str().unwrap());
            let (rx, ry, _, _) = self.layout().await;
            let b = &target.bbox;
            self.click_at(rx + (b.x0 + b.x1) / 2.0, ry + (b.y0 + b.y1) / 2.0)
                .await;
        } else {
            panic!("no answer for screen {screen:?}");
        }
        screen
    }

    /// Answers screens until `stop` is drawn (a screen id).
    pub async fn answer_until(&self, stop: &str) {
        let deadline = Instant::now() + Duration::from_secs(240);
        loop {
            let screen = self.screen().await;
            if screen == stop {
                return;
            }
            assert!(
                Instant::now() < deadline,
                "never reached {stop}; at {screen}"
            );
            self.wait_until(
                "window.texsearch.framesOfScreen > 2",
                "frames of the screen",
                Duration::from_secs(15),
            )
            .await;
            let before = self.js("return window.texsearch.screen.n;").await;
            let answered = self.answer().await;
            self.wait_until(
                &format!(
                    "window.texsearch.screen.n !== {before} && window.texsearch.framesOfScreen > 0"
                ),
                &format!("the screen after {answered}"),
                Duration::from_secs(15),
            )
            .await;
        }
    }

    /// This browser's profile folder (named by its Chromium processes).
    pub fn profile(&self) -> PathBuf {
        self._profile.path().to_path_buf()
    }

    /// chromedriver's process id, also its process group's.
    pub fn driver_pid(&self) -> u32 {
        self.driver.id()
    }

    /// Waits until every event is acknowledged.
    pub async fn wait_acked(&self) {
        self.wait_until(
            "window.texsearch.events.length < 30 && !window.texsearch.inFlight",
            "acknowledgement",
            Duration::from_secs(15),
        )
        .await;
    }

    pub async fn close(self) {
        let _ = self.client.clone().close().await;
        // Drop ends what is left.
    }

    /// Ends chromedriver and every Chromium process of this browser: its
    /// process group, and any process that names this browser's own profile
    /// folder on its command line (a Chromium helper that left the group).
    fn end_processes(&mut self) {
        let pgid = self.driver.id();
        let _ = Command::new("kill")
            .args(["-KILL", "--", &format!("-{pgid}")])
            .stderr(Stdio::null())
            .status();
        let _ = self.driver.wait();
        for pid in processes_naming(self._profile.path()) {
            let _ = Command::new("kill")
                .args(["-KILL", &pid.to_string()])
                .stderr(Stdio::null())
                .status();
        }
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        self.end_processes();
    }
}

/// Processes in process group `pgid`.
pub fn processes_in_group(pgid: u32) -> Vec<u32> {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .filter_map(Result::ok)
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            // Field 5 of stat is the process group; the name (2) is in parentheses.
            std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
                stat.rsplit_once(')')
                    .and_then(|(_, rest)| rest.split_whitespace().nth(2)?.parse::<u32>().ok())
                    == Some(pgid)
            })
        })
        .collect()
}

/// Processes whose command line contains `path`.
pub fn processes_naming(path: &Path) -> Vec<u32> {
    let needle = path.to_string_lossy().into_owned();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .filter_map(Result::ok)
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .is_ok_and(|c| String::from_utf8_lossy(&c).contains(&needle))
        })
        .collect()
}

fn chromium_binary() -> String {
    for p in [
        "/usr/bin/chromium",
        "/usr/bin/chromium-browser",
        "/usr/bin/google-chrome",
    ] {
        if Path::new(p).exists() {
            return p.to_string();
        }
    }
    panic!("no chromium binary: run scripts/setup.d/chromium.sh");
}

/// The rows of a session CSV as (header, rows).
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut reader = csv::Reader::from_path(path).unwrap();
    let header = reader.headers().unwrap().iter().map(String::from).collect();
    let rows = reader
        .records()
        .map(|r| r.unwrap().iter().map(String::from).collect())
        .collect();
    (header, rows)
}

/// The value of `column` in every row.
pub fn column(path: &Path, column: &str) -> Vec<String> {
    let (header, rows) = read_csv(path);
    let i = header
        .iter()
        .position(|h| h == column)
        .unwrap_or_else(|| panic!("no column {column}"));
    rows.into_iter().map(|r| r[i].clone()).collect()
}

/// Browser tests run one at a time: each starts a browser, and the machine has two cores.
pub static BROWSER_LOCK: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// A raw TCP connection to `port` on 127.0.0.1 from the loopback address
/// `from` (any of 127.0.0.0/8 on Linux), for requests the HTTP client
/// would not send: half-sent, stalled, kept open.
pub async fn connect_from(from: &str, port: u16) -> tokio::net::TcpStream {
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.bind(format!("{from}:0").parse().unwrap()).unwrap();
    socket
        .connect(format!("127.0.0.1:{port}").parse().unwrap())
        .await
        .unwrap()
}

/// Writes all of `bytes` to `stream`.
pub async fn send_raw(stream: &tokio::net::TcpStream, mut bytes: &[u8]) {
    while !bytes.is_empty() {
        stream.writable().await.unwrap();
        match stream.try_write(bytes) {
            Ok(n) => bytes = &bytes[n..],
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
            Err(e) => panic!("writing to the server: {e}"),
        }
    }
}

/// Reads from `stream` until the server closes it (EOF or reset) or
/// `timeout` passes; returns what was read and whether it was closed.
pub async fn read_until_closed(
    stream: &tokio::net::TcpStream,
    timeout: Duration,
) -> (Vec<u8>, bool) {
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    let deadline = tokio::time::Instant::now() + timeout;
    loop {
        if tokio::time::timeout_at(deadline, stream.readable())
            .await
            .is_err()
        {
            return (got, false);
        }
        match stream.try_read(&mut buf) {
            Ok(0) => return (got, true),
            Ok(n) => got.extend_from_slice(&buf[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
            Err(_) => return (got, true),
        }
    }
}

/// Waits up to `timeout` for the child to exit; its status, if it did.
pub async fn wait_exit(child: &mut Child, timeout: Duration) -> Option<std::process::ExitStatus> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return Some(status);
        }
        if Instant::now() > deadline {
            return None;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}
/// Sends `signal` (`"INT"`, `"TERM"`) to the process with `kill`.
pub fn signal(pid: u32, signal: &str) {
    let status = Command::new("kill")
        .arg(format!("-{signal}"))
        .arg(pid.to_string())
        .status()
        .unwrap();
    assert!(status.success(), "kill -{signal} {pid}");
}
