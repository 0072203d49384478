//! The HTTP server of `texsearch serve` (axum on tokio).
//!
//! Routes:
//!
//! | route | what |
//! |---|---|
//! | `GET /s/<token>` | the client page of a participant's link |
//! | `GET /join?PROLIFIC_PID=…` | the open enrolment link (when the experiment allows it) |
//! | `GET /client.js`, `/client.css` | the client, embedded in the binary |
//! | `GET /stimuli/<file>` | an image the experiment's manifest names; nothing else |
//! | `GET /preview-image` | the experiment's own target preview (`[preview] image`), as an 8-bit grey PNG |
//! | `POST /api/enrol`, `/api/open`, `/api/events` | the session protocol ([`super::protocol`]) |
//! | `GET /admin/data`, `/admin/data/<file>` | the data folder's session files, with `Authorization: Bearer <admin token>` |
//! | `GET /admin/data.zip` | all of them in one zip, with the admin token |
//!
//! Every participant's requests are serialised on that participant's own
//! lock and replayed on a blocking thread (the session writer fsyncs); a
//! token bucket bounds each participant's request rate and another the
//! enrolments. A participant is held by one tab: another tab is refused
//! while the holder sent anything in the last [`TAB_HOLD`].

use std::collections::{BTreeMap, HashMap};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError, TryLockError};
use std::time::{Duration, Instant};

use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, Path as UrlPath, State};
use axum::http::{header, HeaderMap, HeaderValue};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::de::DeserializeOwned;

use super::errors::ApiError;
use super::listener::{serve_connections, stop_signal, Limits, RUNTIME_SHUTDOWN};
use super::protocol::{
    check_id, ClientConfig, ClientEvent, EnrolRequest, EnrolResponse, EventsRequest,
    EventsResponse, OpenRequest, OpenResponse, ScreenMessage, MAX_BODY_BYTES, MAX_EVENTS_PER_BATCH,
};
use super::registry::{new_token, Participant, Registry};
use super::replay::{outcome_url, screen_message, Pages, Replay, ReplayError};
use super::OnlineError;
use crate::experiment::definition::{Experiment, OnlineOutcome, PreviewShow, StimulusSet};
use crate::experiment::open::{Display, OpenError, OpenMode, Opened, RunRequest};
use crate::experiment::participant::ParticipantInfo;
use crate::experiment::session::format::{SessionFile, SessionFileName, SessionPaths};
use crate::experiment::session::Sidecar;
use crate::experiment::subjects::{FileLock, Holder};
use crate::experiment::texts::ClientWords;
use crate::experiment::trial::{Screen, ScreenTooSmall};
use crate::provenance::sha256_hex;
use crate::stimuli::set::verify_file;

/// How long a tab holds its participant after its last request.
pub const TAB_HOLD: Duration = Duration::from_secs(10);
/// Requests a participant may make per second, sustained.
pub const PARTICIPANT_RATE_PER_S: f64 = 25.0;
/// Requests a participant may make at once.
pub const PARTICIPANT_BURST: f64 = 50.0;
/// Enrolments per second, sustained, over everybody.
pub const ENROL_RATE_PER_S: f64 = 20.0;
/// Environment variable that sets the admin token.
pub const ADMIN_TOKEN_ENV: &str = "TEXSEARCH_ADMIN_TOKEN";
/// Where the admin token's SHA-256 is kept, relative to the data folder.
pub const ADMIN_HASH_FILE: &str = "online/admin-token.sha256";
/// The lock a server holds on its data folder while it runs, relative to
/// the data folder: one server per data folder.
pub const SERVER_LOCK_FILE: &str = "online/server.lock";

const PAGE_HTML: &str = include_str!("../../web/index.html");
const CLIENT_JS: &str = include_str!("../../web/client.js");
const CLIENT_CSS: &str = include_str!("../../web/client.css");
const SECURITY_POLICY: &str = "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self'; connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

/// What `texsearch serve` was asked to do.
#[derive(Debug, Clone, PartialEq)]
pub struct ServeOptions {
    /// The experiment file.
    pub experiment: PathBuf,
    /// Address to listen on, e.g. `127.0.0.1:8080`.
    pub listen: SocketAddr,
    /// Session number every participant runs.
    pub session: u32,
    /// Participants to invite (links printed) before serving.
    pub invite: usize,
    /// The address participants reach, for the printed links
    /// (`https://study.example.org`); the listen address when absent.
    pub public_url: Option<String>,
    /// Timeouts and connection bounds ([`Limits::default`] unless told).
    pub limits: Limits,
    /// Bounds on the runs held open and on what one participant may write
    /// ([`RunLimits::default`] unless told).
    pub runs: RunLimits,
}

/// Default of [`RunLimits::idle_timeout`].
pub const RUN_IDLE_TIMEOUT: Duration = Duration::from_secs(300);
/// Default of [`RunLimits::max_open_runs`]: four files each, 400 of the
/// usual 1024 open files a process may have, beside the
/// [`listener::MAX_CONNECTIONS`](super::listener::MAX_CONNECTIONS).
pub const MAX_OPEN_RUNS: usize = 100;
/// Default of [`RunLimits::participant_bytes`], in MiB: some ten times
/// what a long session with its cursor paths writes.
pub const PARTICIPANT_BUDGET_MIB: f64 = 64.0;
/// Default of [`RunLimits::participant_events`]: frames and pointer moves
/// of some five hours at 60 Hz.
pub const PARTICIPANT_BUDGET_EVENTS: u64 = 2_000_000;
/// The most often the runs are looked through for idle ones while only
/// events arrive (opening a run always looks).
const SWEEP_EVERY: Duration = Duration::from_secs(1);

/// The bounds on the runs whose files the server holds open and on what
/// one participant may write (docs/online.md, "Limits").
///
/// A run's four files (lock, CSV, event log, cursor file) are open while
/// the run goes on; they are closed when the run's end screen was shown,
/// when it is idle for [`RunLimits::idle_timeout`], when opening another
/// run would hold more than [`RunLimits::max_open_runs`] open (the one
/// idle longest is closed), and when writing to them failed. A request of
/// a closed run is answered `run_gone` and the page opens the session
/// again: a new run from what is on disk, at its first unrecorded trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunLimits {
    /// A run whose page sent nothing for this long has its files closed.
    pub idle_timeout: Duration,
    /// Runs whose files are open at once.
    pub max_open_runs: usize,
    /// Bytes one participant's session files may hold, over all their
    /// runs (counted on disk, so a restart does not reset it).
    pub participant_bytes: u64,
    /// Events one participant may send, over all their runs since the
    /// server started.
    pub participant_events: u64,
}

impl Default for RunLimits {
    fn default() -> RunLimits {
        RunLimits {
            idle_timeout: RUN_IDLE_TIMEOUT,
            max_open_runs: MAX_OPEN_RUNS,
            participant_bytes: mib_to_bytes(PARTICIPANT_BUDGET_MIB),
            participant_events: PARTICIPANT_BUDGET_EVENTS,
        }
    }
}

/// `mib` MiB in bytes (rounded down).
#[must_use]
pub fn mib_to_bytes(mib: f64) -> u64 {
    (mib * 1024.0 * 1024.0) as u64
}

/// A token bucket.
#[derive(Debug, Clone)]
struct Bucket {
    level: f64,
    at: Instant,
    rate_per_s: f64,
    burst: f64,
}

impl Bucket {
    fn new(rate_per_s: f64, burst: f64) -> Bucket {
        Bucket {
            level: burst,
            at: Instant::now(),
            rate_per_s,
            burst,
        }
    }

    fn take(&mut self) -> bool {
        let now = Instant::now();
        let dt = now.duration_since(self.at).as_secs_f64();
        self.at = now;
        self.level = (self.level + dt * self.rate_per_s).min(self.burst);
        if self.level >= 1.0 {
            self.level -= 1.0;
            true
        } else {
            false
        }
    }
}

/// A run of the server's: under way with its session's files open, or
/// ended (its end screen shown) with them closed.
#[derive(Debug)]
struct ActiveRun {
    key: String,
    files: RunFiles,
}

#[derive(Debug)]
enum RunFiles {
    Open(Box<Replay>),
    /// What a late batch of the ended run is answered.
    Ended {
        screen: Box<ScreenMessage>,
        next_seq: u64,
        /// The link for how the session ended (never the completion link
        /// for a declined or aborted one).
        outcome_url: Option<String>,
    },
}

impl ActiveRun {
    fn new(key: String, replay: Replay) -> ActiveRun {
        ActiveRun {
            key,
            files: RunFiles::Open(Box::new(replay)),
        }
    }

    /// Whether the session goes on in this run.
    fn running(&self) -> bool {
        matches!(&self.files, RunFiles::Open(r) if r.finished().is_none())
    }

    fn has_open_files(&self) -> bool {
        matches!(self.files, RunFiles::Open(_))
    }
}

/// A participant the server has seen since it started.
#[derive(Debug)]
struct Live {
    participant: Participant,
    tab: Option<(String, Instant)>,
    run: Option<ActiveRun>,
    bucket: Bucket,
    /// When the run's page last sent anything.
    used: Instant,
    /// Events applied in all of this participant's runs since the server
    /// started.
    events_applied: u64,
}

/// Everything the handlers share.
#[derive(Debug)]
pub struct App {
    experiment: Experiment,
    stimuli: StimulusSet,
    data_dir: PathBuf,
    session: u32,
    /// Every file of the stimulus set that may be served, with its SHA-256.
    images: HashMap<String, String>,
    /// The experiment's `[preview] image` as the grey PNG served at
    /// [`PREVIEW_IMAGE_ROUTE`], when it names one.
    preview_png: Option<Vec<u8>>,
    pages: Pages,
    /// The client page, in the study's words ([`client_page`]).
    page_html: String,
    registry: Mutex<Registry>,
    live: Mutex<HashMap<String, Arc<Mutex<Live>>>>,
    admin_sha256: String,
    enrol_bucket: Mutex<Bucket>,
    runs: RunLimits,
    /// The participants who may have a run with open files, by the address
    /// of their live state.
    open_runs: Mutex<HashMap<usize, Arc<Mutex<Live>>>>,
    last_sweep: Mutex<Instant>,
}

/// An invitation made at start: the subject and their link token.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Invitation {
    /// Subject id.
    pub subject: String,
    /// The link token (`/s/<token>`).
    pub token: String,
}

impl App {
    /// Loads the experiment and its stimulus set, opens the registry and
    /// invites `invite` participants. `admin_token` overrides the stored
    /// admin token; a new one is made (and returned) when neither exists.
    pub fn prepare(
        experiment: Experiment,
        stimuli: StimulusSet,
        session: u32,
        invite: usize,
        admin_token: Option<String>,
    ) -> Result<(App, Vec<Invitation>, Option<String>), OnlineError> {
        let data_dir = experiment.data_dir();
        let images = servable_images(&experiment, &stimuli)?;
        let preview_png = servable_preview(&experiment)?;
        let pages = Pages::new(&experiment, &stimuli);
        let page_html = client_page(&ClientWords::new(&experiment.definition.texts));
        let o = &experiment.definition.online;
        let mut registry = Registry::open(&data_dir, &o.id_params)?;
        let mut invitations = Vec::new();
        for _ in 0..invite {
            let (p, token) = registry.enrol("invite", &BTreeMap::new())?;
            invitations.push(Invitation {
                subject: p.subject.to_string(),
                token,
            });
        }
        let (admin_sha256, new_admin) = admin_hash(&data_dir, admin_token)?;
        let app = App {
            experiment,
            stimuli,
            data_dir,
            session,
            images,
            preview_png,
            pages,
            page_html,
            registry: Mutex::new(registry),
            live: Mutex::new(HashMap::new()),
            admin_sha256,
            enrol_bucket: Mutex::new(Bucket::new(ENROL_RATE_PER_S, 2.0 * ENROL_RATE_PER_S)),
            runs: RunLimits::default(),
            open_runs: Mutex::new(HashMap::new()),
            last_sweep: Mutex::new(Instant::now()),
        };
        Ok((app, invitations, new_admin))
    }

    /// This app with `runs` as its bounds on runs and participants.
    #[must_use]
    pub fn with_run_limits(mut self, runs: RunLimits) -> App {
        self.runs = runs;
        self
    }

    /// Runs whose session files are open now.
    #[must_use]
    pub fn open_runs(&self) -> usize {
        close_idle_runs(self, 0);
        self.open_runs
            .lock()
            .expect("no panics under the lock")
            .len()
    }

    /// The axum router of this app.
    pub fn router(self: Arc<App>) -> Router {
        Router::new()
            .route("/", get(home))
            .route("/s/{token}", get(page))
            .route("/join", get(join))
            .route(
                "/client.js",
                get(|| async { asset("text/javascript; charset=utf-8", CLIENT_JS) }),
            )
            .route(
                "/client.css",
                get(|| async { asset("text/css; charset=utf-8", CLIENT_CSS) }),
            )
            .route("/stimuli/{file}", get(stimulus))
            .route(PREVIEW_IMAGE_ROUTE, get(preview_image))
            .route("/api/enrol", post(enrol))
            .route("/api/open", post(open))
            .route("/api/events", post(events))
            .route("/admin/data", get(admin_list))
            .route("/admin/data.zip", get(admin_zip))
            .route("/admin/data/{file}", get(admin_file))
            .fallback(|| async { ApiError::NotFound("no such page") })
            .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
            .layer(axum::middleware::map_response(security_headers))
            .with_state(self)
    }
}

/// The files of the stimulus set a participant may fetch: every image the
/// manifest lists and every target preview, each checked against its
/// SHA-256 now (and again whenever it is served). A preview is needed for
/// every layout when the experiment shows them.
fn servable_images(
    experiment: &Experiment,
    stimuli: &StimulusSet,
) -> Result<HashMap<String, String>, OnlineError> {
    let m = &stimuli.manifest;
    let mut images = HashMap::new();
    for image in &m.images {
        images.insert(image.file.clone(), image.sha256.clone());
    }
    // An experiment showing its own image needs no layout's target.
    let needs_targets = experiment.definition.preview.show != PreviewShow::None
        && experiment.preview_image.is_none();
    for layout in &m.layouts {
        match stimuli.target_preview(&layout.id) {
            Ok(p) => {
                images.insert(p.file.clone(), p.sha256.clone());
            }
            Err(missing) if needs_targets => return Err(missing.into()),
            Err(_) => {}
        }
    }
    for (file, sha256) in &images {
        verify_file(&stimuli.dir, file, sha256)?;
    }
    Ok(images)
}

/// Where the experiment's own preview image is served.
pub const PREVIEW_IMAGE_ROUTE: &str = "/preview-image";

/// The experiment's `[preview] image` as the page shows it: its grey levels
/// (as the lab window shows them: Rec. 709 luma, upright) in an 8-bit grey
/// PNG, made once here from the file checked against the hash taken when
/// the experiment was read. Each request checks the file again.
fn servable_preview(experiment: &Experiment) -> Result<Option<Vec<u8>>, OnlineError> {
    let Some(image) = &experiment.preview_image else {
        return Ok(None);
    };
    if experiment.definition.preview.show != PreviewShow::Once {
        return Ok(None);
    }
    let (w, h, pixels) = image.read_grey_u8()?;
    let png =
        crate::imageio::encode_gray_png(w as usize, h as usize, &pixels).map_err(|message| {
            crate::experiment::definition::PreviewImageError::Read {
                path: image.path.clone(),
                message,
            }
        })?;
    Ok(Some(png))
}

/// The admin token's hash: from `token` (the environment), else the stored
/// one, else a new token (returned so it can be shown once).
fn admin_hash(
    data_dir: &Path,
    token: Option<String>,
) -> Result<(String, Option<String>), OnlineError> {
    if let Some(token) = token {
        return Ok((sha256_hex(token.as_bytes()), None));
    }
    let path = data_dir.join(ADMIN_HASH_FILE);
    match std::fs::read_to_string(&path) {
        Ok(text) if text.trim().len() == 64 => Ok((text.trim().to_string(), None)),
        Ok(_) => Err(OnlineError::Io {
            path,
            source: std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                "expected a SHA-256 in hex",
            ),
        }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let token = new_token()?;
            let hash = sha256_hex(token.as_bytes());
            std::fs::create_dir_all(path.parent().expect("a file in a folder")).map_err(
                |source| OnlineError::Io {
                    path: path.clone(),
                    source,
                },
            )?;
            crate::atomic::create_new(&path, format!("{hash}\n").as_bytes())?;
            Ok((hash, Some(token)))
        }
        Err(source) => Err(OnlineError::Io { path, source }),
    }
}

/// Runs `texsearch serve`: reads the experiment `options` names and its
/// stimulus set, then serves them ([`serve_loaded`]).
pub fn serve(options: &ServeOptions) -> Result<(), OnlineError> {
    let experiment = Experiment::read(&options.experiment)?;
    let stimuli = experiment.load_stimuli()?;
    serve_loaded(options, experiment, stimuli)
}

/// Serves `experiment` (read from `options.experiment`) and its `stimuli`:
/// prepares the app, prints the address, the invitations and a new admin
/// token, and serves until interrupted.
pub fn serve_loaded(
    options: &ServeOptions,
    experiment: Experiment,
    stimuli: StimulusSet,
) -> Result<(), OnlineError> {
    // Held until the server stops (or dies): a second server on this data
    // folder is refused before it reads or writes anything of it.
    let data_dir = experiment.data_dir();
    let _server_lock = FileLock::hold(&data_dir, &data_dir.join(SERVER_LOCK_FILE))
        .map_err(super::registry::RegistryError::from)?;
    let admin = std::env::var(ADMIN_TOKEN_ENV)
        .ok()
        .filter(|t| !t.is_empty());
    let (app, invitations, new_admin) =
        App::prepare(experiment, stimuli, options.session, options.invite, admin)?;
    let app = app.with_run_limits(options.runs);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|source| OnlineError::Listen {
            addr: options.listen,
            source,
        })?;
    let served = runtime.block_on(async {
        // Before the address is printed, so that whoever reads it may stop
        // the server at once.
        let stop = stop_signal().map_err(|source| OnlineError::Listen {
            addr: options.listen,
            source,
        })?;
        let listener = tokio::net::TcpListener::bind(options.listen)
            .await
            .map_err(|source| OnlineError::Listen {
                addr: options.listen,
                source,
            })?;
        let addr = listener.local_addr().map_err(|source| OnlineError::Listen {
            addr: options.listen,
            source,
        })?;
        let base = options
            .public_url
            .clone()
            .unwrap_or_else(|| format!("http://{addr}"));
        let base = base.trim_end_matches('/');
        println!("listening on http://{addr}");
        if app.experiment.definition.online.open_enrolment {
            println!("open enrolment link: {base}/join (add ?PROLIFIC_PID={{{{%PROLIFIC_PID%}}}}&STUDY_ID={{{{%STUDY_ID%}}}}&SESSION_ID={{{{%SESSION_ID%}}}} for Prolific)");
        }
        for i in &invitations {
            println!("subject {}: {base}/s/{}", i.subject, i.token);
        }
        if let Some(token) = new_admin {
            println!("admin token (shown once; its SHA-256 is in {}): {token}", app.data_dir.join(ADMIN_HASH_FILE).display());
        }
        use std::io::Write;
        let _ = std::io::stdout().flush();
        let router = Arc::new(app).router();
        let limits = options.limits;
        let stop = async move {
            stop.await;
            eprintln!(
                "stopping: no new connections; waiting up to {:?} for requests in flight",
                limits.shutdown_timeout
            );
        };
        let report = serve_connections(listener, router, &limits, stop).await;
        if report.dropped > 0 {
            eprintln!(
                "stopped: {} of {} open connections dropped at the deadline",
                report.dropped,
                report.drained + report.dropped
            );
        }
        Ok(())
    });
    // A request dropped at the deadline may leave its replay running on a
    // blocking thread; give it a moment to finish its write.
    runtime.shutdown_timeout(RUNTIME_SHUTDOWN);
    served
}

async fn security_headers(mut response: Response) -> Response {
    let h = response.headers_mut();
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    // Links carry the participant's token in the path: never send it on.
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(SECURITY_POLICY),
    );
    h.entry(header::CACHE_CONTROL)
        .or_insert(HeaderValue::from_static("no-store"));
    response
}

fn asset(content_type: &'static str, body: &'static str) -> Response {
    ([(header::CONTENT_TYPE, content_type)], body).into_response()
}

async fn home() -> Response {
    asset(
        "text/plain; charset=utf-8",
        "texsearch study server. Participants open the link they were given.\n",
    )
}

/// Text escaped for HTML, in an element or a quoted attribute.
fn escape_html(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&#39;")
}

/// The client page (`PAGE_HTML`) in the study's words: the start and
/// loading pages' words written into their elements, and every word the
/// script shows of its own in a JSON data block (`#texts`, which a
/// `script-src 'self'` policy lets the script read and never runs). In
/// that block `<`, `>` and `&` are written as JSON escapes, so no text can
/// close it.
#[must_use]
pub fn client_page(words: &ClientWords) -> String {
    let start: String = words
        .start
        .iter()
        .map(|p| format!("<p>{}</p>", escape_html(p)))
        .collect();
    let json = serde_json::to_string(words)
        .expect("strings serialise")
        .replace('<', "\\u003c")
        .replace('>', "\\u003e")
        .replace('&', "\\u0026");
    PAGE_HTML
        .replace("{{language}}", &escape_html(&words.language))
        .replace("{{page_title}}", &escape_html(&words.page_title))
        .replace("{{start}}", &start)
        .replace("{{button_start}}", &escape_html(&words.button_start))
        .replace("{{loading}}", &escape_html(&words.loading))
        .replace("{{texts}}", &json)
}

fn html(body: String) -> Response {
    ([(header::CONTENT_TYPE, "text/html; charset=utf-8")], body).into_response()
}

async fn page(
    State(app): State<Arc<App>>,
    UrlPath(token): UrlPath<String>,
) -> Result<Response, ApiError> {
    check_id("token", &token).map_err(|_| ApiError::NotFound("no such page"))?;
    Ok(html(app.page_html.clone()))
}

async fn join(State(app): State<Arc<App>>) -> Result<Response, ApiError> {
    if !app.experiment.definition.online.open_enrolment {
        return Err(ApiError::Closed);
    }
    Ok(html(app.page_html.clone()))
}

/// A PNG the page may keep for a day.
fn png(bytes: Vec<u8>) -> Response {
    (
        [
            (header::CONTENT_TYPE, "image/png"),
            (header::CACHE_CONTROL, "private, max-age=86400"),
        ],
        bytes,
    )
        .into_response()
}

async fn stimulus(
    State(app): State<Arc<App>>,
    UrlPath(file): UrlPath<String>,
) -> Result<Response, ApiError> {
    let sha256 = app
        .images
        .get(&file)
        .cloned()
        .ok_or(ApiError::NotFound("no such image in the stimulus set"))?;
    let dir = app.stimuli.dir.clone();
    let bytes = tokio::task::spawn_blocking(move || verify_file(&dir, &file, &sha256))
        .await?
        .map_err(|e| ApiError::server("serving an image", &e))?;
    Ok(png(bytes))
}

async fn preview_image(State(app): State<Arc<App>>) -> Result<Response, ApiError> {
    let (Some(bytes), Some(image)) = (
        app.preview_png.clone(),
        app.experiment.preview_image.clone(),
    ) else {
        return Err(ApiError::NotFound("this experiment names no preview image"));
    };
    // Refused, not served, when the file changed since the server started.
    tokio::task::spawn_blocking(move || image.verify())
        .await?
        .map_err(|e| ApiError::server("serving the preview image", &e))?;
    Ok(png(bytes))
}

fn parse_body<T: DeserializeOwned>(body: &Bytes) -> Result<T, ApiError> {
    serde_json::from_slice(body).map_err(|e| ApiError::BadRequest(format!("request body: {e}")))
}

async fn enrol(State(app): State<Arc<App>>, body: Bytes) -> Result<Response, ApiError> {
    if !app.experiment.definition.online.open_enrolment {
        return Err(ApiError::Closed);
    }
    let request: EnrolRequest = parse_body(&body)?;
    if request.params.len() > super::protocol::MAX_ID_PARAMS * 2
        || request.params.keys().any(|k| k.len() > 64)
    {
        return Err(ApiError::BadRequest(
            "too many or too long link parameters".into(),
        ));
    }
    if !app
        .enrol_bucket
        .lock()
        .expect("no panics under the lock")
        .take()
    {
        return Err(ApiError::RateLimited(
            "too many enrolments at once; try again in a second",
        ));
    }
    let app2 = app.clone();
    let enrolled = tokio::task::spawn_blocking(move || {
        app2.registry
            .lock()
            .expect("no panics under the lock")
            .enrol("link", &request.params)
    })
    .await?;
    match enrolled {
        Ok((participant, token)) => {
            if participant.via == "retry" {
                // The subject's old link is replaced: its run (and the
                // session's lock) goes, so the new link can resume it.
                app.live
                    .lock()
                    .expect("no panics under the lock")
                    .retain(|sha, live| {
                        *sha == participant.token_sha256
                            || live
                                .lock()
                                .unwrap_or_else(std::sync::PoisonError::into_inner)
                                .participant
                                .subject
                                != participant.subject
                    });
            }
            Ok(Json(EnrolResponse { token }).into_response())
        }
        Err(e @ super::registry::RegistryError::Duplicate { .. }) => {
            Err(ApiError::Duplicate(e.to_string()))
        }
        Err(e @ super::registry::RegistryError::BadParam { .. }) => {
            Err(ApiError::BadRequest(e.to_string()))
        }
        Err(e) => Err(ApiError::server("enrolment", &e)),
    }
}

/// The participant's live state, created on first sight.
fn live(app: &App, token: &str) -> Result<Arc<Mutex<Live>>, ApiError> {
    let participant = app
        .registry
        .lock()
        .expect("no panics under the lock")
        .find(token)
        .cloned()
        .ok_or(ApiError::UnknownToken)?;
    let mut live = app.live.lock().expect("no panics under the lock");
    Ok(live
        .entry(participant.token_sha256.clone())
        .or_insert_with(|| {
            Arc::new(Mutex::new(Live {
                participant,
                tab: None,
                run: None,
                bucket: Bucket::new(PARTICIPANT_RATE_PER_S, PARTICIPANT_BURST),
                used: Instant::now(),
                events_applied: 0,
            }))
        })
        .clone())
}

const RATE_LIMITED: ApiError = ApiError::RateLimited("too many requests; slow down");

async fn open(State(app): State<Arc<App>>, body: Bytes) -> Result<Response, ApiError> {
    let request: OpenRequest = parse_body(&body)?;
    check_id("token", &request.token)
        .and_then(|()| check_id("tab", &request.tab))
        .and_then(|()| request.client.check())?;
    let live = live(&app, &request.token)?;
    let (app2, live2) = (app.clone(), live.clone());
    let answer =
        tokio::task::spawn_blocking(move || open_blocking(&app2, &live2, &request)).await?;
    // Looked through (and dropped when it has no open files) by the next
    // sweep.
    app.open_runs
        .lock()
        .expect("no panics under the lock")
        .insert(Arc::as_ptr(&live) as usize, live);
    match answer {
        Err(ApiError::TooSmall(small)) => Ok(screened_out(&app, small)),
        other => other,
    }
}

/// The refusal of a screen too small for the stimuli, with the
/// experiment's `screen_out_url` for the page to send the participant to
/// (never the completion link), and the sizes the page's words name.
fn screened_out(app: &App, small: ScreenTooSmall) -> Response {
    let too_small = Some((&small).into());
    let body = super::protocol::ErrorBody {
        error: "too_small".into(),
        message: ApiError::TooSmall(small).to_string(),
        next_seq: None,
        fields: Vec::new(),
        link: app
            .experiment
            .definition
            .online
            .outcome_url(OnlineOutcome::ScreenedOut)
            .map(str::to_string),
        too_small,
    };
    (axum::http::StatusCode::UNPROCESSABLE_ENTITY, Json(body)).into_response()
}

fn open_blocking(
    app: &App,
    live: &Mutex<Live>,
    request: &OpenRequest,
) -> Result<Response, ApiError> {
    let mut live = live
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if !live.bucket.take() {
        return Err(RATE_LIMITED);
    }
    if let Some((tab, seen)) = &live.tab {
        let running = live.run.as_ref().is_some_and(ActiveRun::running);
        if *tab != request.tab && seen.elapsed() < TAB_HOLD && running {
            return Err(ApiError::OtherTab(
                "this study is open in another tab or window; go on there (or close it, wait ten seconds and reload)",
            ));
        }
    }
    let c = &request.client;
    let d = &app.experiment.definition;
    let subject = live.participant.subject.clone();
    let run = RunRequest {
        data_dir: app.data_dir.clone(),
        holder: Holder::online(&live.participant.token_sha256),
        ..RunRequest::new(
            &app.experiment,
            &app.stimuli,
            subject.clone(),
            app.session,
            OpenMode::Continue,
        )
    };
    // A new run must have room for one event at least.
    check_budget(app, live.events_applied + 1, &run.paths())?;
    let geometry = match run.geometry(c.canvas_width_px, c.canvas_height_px, c.refresh_hz) {
        Ok(geometry) => geometry,
        Err(small) => {
            // Recorded, so the experimenter sees who was turned away; the
            // link and the recruitment id may try again on a larger screen.
            let recorded = app
                .registry
                .lock()
                .expect("no panics under the lock")
                .screen_out(
                    &live.participant.token_sha256,
                    &small.to_string(),
                    c.canvas_width_px,
                    c.canvas_height_px,
                );
            if let Err(e) = recorded {
                eprintln!("texsearch serve: recording a screen-out: {e}");
            }
            return Err(OpenError::from(small).into());
        }
    };
    let m = &app.stimuli.manifest;
    let config = ClientConfig {
        background_grey: d.display.background_grey,
        ink_grey: d.display.ink_grey(),
        dot_radius_px: d.calibration.dot_radius_px,
        click_tolerance_px: d.calibration.click_tolerance_px,
        stimulus_rect: geometry.stimulus_rect,
        stimulus_width_px: m.width_px,
        stimulus_height_px: m.height_px,
    };
    // A reload or a server restart: the old run ends here, as a closed
    // window ends a lab run, and the session resumes in a new run.
    live.run = None;
    live.tab = Some((request.tab.clone(), Instant::now()));
    live.used = Instant::now();
    close_idle_runs(app, 1);
    let recruitment = serde_json::to_value(&live.participant.params).expect("strings serialise");
    let display = Display {
        width_px: c.canvas_width_px,
        height_px: c.canvas_height_px,
        refresh_hz: c.refresh_hz,
        facts: Replay::display_record(c, &recruitment),
    };
    // Nothing personal before consent: the participant fields are asked
    // on their own screen after it, and sent as an event.
    let session = match run.open(display, || Ok::<_, ApiError>(ParticipantInfo::new()))? {
        Opened::Running(session) => *session,
        Opened::Over(status) => {
            return Ok(Json(OpenResponse {
                run: String::new(),
                run_number: 0,
                subject: subject.to_string(),
                config,
                screen: screen_message(1, &Screen::End, &app.pages, Some(status)),
                images: Vec::new(),
                next_seq: 0,
                finished: true,
                outcome_url: outcome_url(&d.online, Some(status)),
            })
            .into_response())
        }
    };
    let replay = Replay::begin(session, &app.pages)
        .map_err(|e| ApiError::server("opening the session", &e))?;
    let key =
        new_token().map_err(|e| ApiError::server("opening the session", &e))?[..32].to_string();
    let response = OpenResponse {
        run: key.clone(),
        run_number: replay.session().run(),
        subject: subject.to_string(),
        config,
        screen: replay.screen().clone(),
        images: preload_images(app, replay.session().sidecar()),
        next_seq: replay.next_seq(),
        finished: replay.finished().is_some(),
        outcome_url: replay.outcome_url(&d.online),
    };
    live.run = Some(ActiveRun::new(key, replay));
    Ok(Json(response).into_response())
}

/// Every image the session can show: its stimuli and, when the
/// experiment shows them, its layouts' target previews.
fn preload_images(app: &App, sidecar: &Sidecar) -> Vec<String> {
    let mut images: Vec<String> = sidecar.schedule.iter().map(|e| e.image.clone()).collect();
    if let Some(route) = app.pages.preview_image() {
        images.push(route.to_string());
    } else if app.experiment.definition.preview.show != PreviewShow::None {
        images.extend(
            sidecar
                .schedule
                .iter()
                .filter_map(|e| app.pages.preview_file(&e.layout))
                .map(str::to_string),
        );
    }
    images.sort();
    images.dedup();
    images
}

async fn events(State(app): State<Arc<App>>, body: Bytes) -> Result<Response, ApiError> {
    let request: EventsRequest = parse_body(&body)?;
    check_id("token", &request.token)
        .and_then(|()| check_id("tab", &request.tab))
        .and_then(|()| check_id("run", &request.run))?;
    if request.events.len() > MAX_EVENTS_PER_BATCH {
        return Err(ApiError::BadRequest(format!(
            "at most {MAX_EVENTS_PER_BATCH} events per batch"
        )));
    }
    let live = live(&app, &request.token)?;
    tokio::task::spawn_blocking(move || events_blocking(&app, &live, &request)).await?
}

fn events_blocking(
    app: &App,
    live: &Mutex<Live>,
    request: &EventsRequest,
) -> Result<Response, ApiError> {
    sweep_now_and_then(app);
    let mut guard = live.lock().unwrap_or_else(PoisonError::into_inner);
    let live = &mut *guard;
    if !live.bucket.take() {
        return Err(RATE_LIMITED);
    }
    match &live.tab {
        Some((tab, _)) if *tab == request.tab => {}
        None => {
            return Err(ApiError::RunGone(
                "the server restarted; reopen the session",
            ))
        }
        Some(_) => {
            return Err(ApiError::OtherTab(
                "this study went on in another tab or window",
            ))
        }
    }
    let Some(run) = live.run.as_mut().filter(|r| r.key == request.run) else {
        return Err(ApiError::RunGone("this run has ended (the page was reopened, the server restarted or the page was away too long); reopen the session"));
    };
    let replay = match &mut run.files {
        RunFiles::Open(replay) => replay,
        RunFiles::Ended {
            screen,
            next_seq,
            outcome_url,
        } => {
            let acked = ended_batch(*next_seq, request)?;
            *next_seq = acked;
            live.tab = Some((request.tab.clone(), Instant::now()));
            return Ok(Json(EventsResponse {
                acked,
                screen: (**screen).clone(),
                finished: true,
                outcome_url: outcome_url.clone(),
            })
            .into_response());
        }
    };
    let before = replay.next_seq();
    let fresh = (request.events.len() as u64)
        .saturating_sub(before.saturating_sub(request.first))
        .min(request.events.len() as u64);
    if let Err(e) = check_budget(app, live.events_applied + fresh, replay.session().paths()) {
        // Nothing more of this participant is recorded: free the files.
        live.run = None;
        return Err(e);
    }
    match replay.apply(request.first, &request.events) {
        Ok(acked) => {
            live.events_applied += acked.saturating_sub(before);
            let response = EventsResponse {
                acked,
                screen: replay.screen().clone(),
                finished: replay.finished().is_some(),
                outcome_url: replay.outcome_url(&app.experiment.definition.online),
            };
            if end_screen_drawn(replay, &request.events) {
                // Its onset is logged: nothing more is written in this run.
                run.files = RunFiles::Ended {
                    screen: Box::new(replay.screen().clone()),
                    next_seq: acked,
                    outcome_url: response.outcome_url.clone(),
                };
            }
            live.tab = Some((request.tab.clone(), Instant::now()));
            live.used = Instant::now();
            Ok(Json(response).into_response())
        }
        Err(ReplayError::Invalid(e)) if request.first > replay.next_seq() => Err(ApiError::Gap {
            message: e.to_string(),
            next_seq: replay.next_seq(),
        }),
        Err(ReplayError::Invalid(e)) => Err(e.into()),
        Err(e @ ReplayError::Session(_)) => {
            // The replay is ahead of what reached the disk (a full disk,
            // say): close the files, so that the page's resend finds the
            // run gone and the session opens again from what is on disk.
            live.run = None;
            Err(ApiError::server("recording events", &e))
        }
    }
}

/// The acknowledgement of a batch sent to a run that ended: everything,
/// as the replay takes only the end screen's first frame after the end.
fn ended_batch(next_seq: u64, request: &EventsRequest) -> Result<u64, ApiError> {
    if request.first > next_seq {
        return Err(ApiError::Gap {
            message: format!("the next event expected is {next_seq}"),
            next_seq,
        });
    }
    Ok(next_seq.max(request.first + request.events.len() as u64))
}

/// Whether the session is over and `events` hold a frame that drew its end
/// screen (whose onset the replay then logged).
fn end_screen_drawn(replay: &Replay, events: &[ClientEvent]) -> bool {
    let end = replay.screen();
    replay.finished().is_some()
        && events
            .iter()
            .any(|e| matches!(e, ClientEvent::Frame { n, s, .. } if *n == end.n && *s == end.id))
}

/// Refuses a participant who sent more than `events` or whose session
/// files at `paths` hold the byte budget already.
fn check_budget(app: &App, events: u64, paths: &SessionPaths) -> Result<(), ApiError> {
    let limits = &app.runs;
    if events > limits.participant_events {
        return Err(ApiError::OverBudget(format!(
            "this study records at most {} events of one participant, and yours are there; nothing more can be recorded",
            limits.participant_events
        )));
    }
    if session_bytes(paths) >= limits.participant_bytes {
        let mib = format!("{:.3}", limits.participant_bytes as f64 / (1024.0 * 1024.0));
        return Err(ApiError::OverBudget(format!(
            "this study records at most {} MiB of one participant, and yours are there; nothing more can be recorded",
            mib.trim_end_matches('0').trim_end_matches('.')
        )));
    }
    Ok(())
}

/// Bytes of a session's files on disk (those missing count 0).
fn session_bytes(paths: &SessionPaths) -> u64 {
    [&paths.csv, &paths.events, &paths.cursor, &paths.sidecar]
        .into_iter()
        .filter_map(|p| std::fs::metadata(p).ok())
        .map(|m| m.len())
        .sum()
}

/// [`close_idle_runs`], at most every [`SWEEP_EVERY`].
fn sweep_now_and_then(app: &App) {
    {
        let mut last = app.last_sweep.lock().expect("no panics under the lock");
        if last.elapsed() < SWEEP_EVERY {
            return;
        }
        *last = Instant::now();
    }
    close_idle_runs(app, 0);
}

/// Closes the files of the runs idle for the idle timeout, then of those
/// idle longest while more than the bound less `room` are open. A
/// participant whose request is under way (its live state locked, the
/// caller's own among them) is left alone, and counts as open.
fn close_idle_runs(app: &App, room: usize) {
    let mut index = app.open_runs.lock().expect("no panics under the lock");
    let mut idle = Vec::new();
    index.retain(|&at, live| {
        let mut live = match live.try_lock() {
            Ok(live) => live,
            Err(TryLockError::Poisoned(p)) => p.into_inner(),
            Err(TryLockError::WouldBlock) => return true,
        };
        if !live.run.as_ref().is_some_and(ActiveRun::has_open_files) {
            return false;
        }
        let for_s = live.used.elapsed();
        if for_s >= app.runs.idle_timeout {
            live.run = None;
            return false;
        }
        idle.push((for_s, at));
        true
    });
    let over = (index.len() + room).saturating_sub(app.runs.max_open_runs);
    idle.sort_by_key(|&(for_s, _)| std::cmp::Reverse(for_s));
    for (_, at) in idle.into_iter().take(over) {
        let closed = index.get(&at).is_some_and(|live| {
            let mut live = match live.try_lock() {
                Ok(live) => live,
                Err(TryLockError::Poisoned(p)) => p.into_inner(),
                Err(TryLockError::WouldBlock) => return false,
            };
            live.run = None;
            true
        });
        if closed {
            index.remove(&at);
        }
    }
}

fn admin_allowed(app: &App, headers: &HeaderMap) -> bool {
    headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .is_some_and(|token| sha256_hex(token.trim().as_bytes()) == app.admin_sha256)
}

/// Refuses a request to the data without the admin token.
fn check_admin(app: &App, headers: &HeaderMap) -> Result<(), ApiError> {
    if admin_allowed(app, headers) {
        Ok(())
    } else {
        Err(ApiError::Unauthorised)
    }
}

/// Session files of the data folder (and the side files a resume moved
/// torn lines into): plain files but lock files, by name.
fn data_files(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .filter_map(Result::ok)
                .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
                .map(|e| e.file_name().to_string_lossy().into_owned())
                // The lock file is not data (and is held by a live run).
                .filter(|n| {
                    SessionFileName::parse(n).is_some_and(|n| n.file != SessionFile::Lock)
                        && check_file_name(n)
                })
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

fn check_file_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 255
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        && !name.starts_with('.')
}

async fn admin_list(State(app): State<Arc<App>>, headers: HeaderMap) -> Result<Response, ApiError> {
    check_admin(&app, &headers)?;
    let mut files = data_files(&app.data_dir);
    files.push(super::registry::REGISTRY_FILE.replace('/', "_"));
    Ok(Json(files).into_response())
}

async fn admin_file(
    State(app): State<Arc<App>>,
    headers: HeaderMap,
    UrlPath(file): UrlPath<String>,
) -> Result<Response, ApiError> {
    check_admin(&app, &headers)?;
    let path = if file == super::registry::REGISTRY_FILE.replace('/', "_") {
        app.data_dir.join(super::registry::REGISTRY_FILE)
    } else if data_files(&app.data_dir).contains(&file) {
        app.data_dir.join(&file)
    } else {
        return Err(ApiError::NotFound("no such session file"));
    };
    let bytes = tokio::task::spawn_blocking(move || std::fs::read(path))
        .await?
        .map_err(|_| ApiError::NotFound("the file could not be read"))?;
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{file}\""),
            ),
        ],
        bytes,
    )
        .into_response())
}

/// Most bytes the data download packs (far above any study's CSVs, logs
/// and cursor files).
pub const MAX_ZIP_BYTES: u64 = 4 << 30;

/// The session files and the participant registry as one zip (deflated),
/// named as in the data folder.
fn data_zip(dir: &Path) -> Result<Vec<u8>, String> {
    use std::io::Write;
    let mut names = data_files(dir);
    if dir.join(super::registry::REGISTRY_FILE).is_file() {
        names.push(super::registry::REGISTRY_FILE.to_string());
    }
    let options = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let mut total = 0u64;
    for name in names {
        let path = dir.join(&name);
        let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        total += bytes.len() as u64;
        if total > MAX_ZIP_BYTES {
            return Err(format!(
                "the data folder holds more than {MAX_ZIP_BYTES} bytes; copy it from the server instead"
            ));
        }
        zip.start_file(name.as_str(), options)
            .and_then(|()| zip.write_all(&bytes).map_err(zip::result::ZipError::Io))
            .map_err(|e| format!("packing {name}: {e}"))?;
    }
    zip.finish()
        .map(std::io::Cursor::into_inner)
        .map_err(|e| format!("packing the zip: {e}"))
}

async fn admin_zip(State(app): State<Arc<App>>, headers: HeaderMap) -> Result<Response, ApiError> {
    check_admin(&app, &headers)?;
    let dir = app.data_dir.clone();
    let bytes = tokio::task::spawn_blocking(move || data_zip(&dir))
        .await?
        .map_err(|e| ApiError::server("packing the data", &e))?;
    Ok((
        [
            (header::CONTENT_TYPE, "application/zip".to_string()),
            (
                header::CONTENT_DISPOSITION,
                "attachment; filename=\"data.zip\"".to_string(),
            ),
        ],
        bytes,
    )
        .into_response())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::texts::TextSettings;

    #[test]
    fn the_default_page_says_what_the_page_said_in_english() {
        let page = client_page(&ClientWords::new(&TextSettings::default()));
        assert!(!page.contains("{{"), "a placeholder left: {page}");
        assert!(page.contains("<html lang=\"en\">"));
        assert!(page.contains("<title>Visual search study</title>"));
        assert!(page.contains(
            "<p>This study runs in fullscreen. Please use a computer with a mouse, \
             close other tabs and keep this window open until the end.</p>"
        ));
        assert!(page.contains(">Start</button>"));
        assert!(page.contains("<p>Loading the pictures…</p>"));
    }

    #[test]
    fn a_study_s_words_cannot_close_the_data_block_or_add_markup() {
        let texts = TextSettings {
            page_title: Some("<b>Studie</b> & \"Suche\"".into()),
            loading: Some("</script><script>alert(1)</script>".into()),
            ..TextSettings::default()
        };
        let words = ClientWords::new(&texts);
        let page = client_page(&words);
        assert!(page.contains("<title>&lt;b&gt;Studie&lt;/b&gt; &amp; &quot;Suche&quot;</title>"));
        assert_eq!(page.matches("</script>").count(), 2, "{page}");
        assert!(!page.contains("<b>") && !page.contains("alert(1)</"));
        let open = "<script id=\"texts\" type=\"application/json\">";
        let block = &page[page.find(open).unwrap() + open.len()..];
        let block = &block[..block.find("</script>").unwrap()];
        let read: ClientWords = serde_json::from_str(block).unwrap();
        assert_eq!(read, words);
    }
}
