//! The application: opens the window, starts the session once the window
//! has its final size, translates window events into trial-machine events
//! and carries out the machine's actions. Drawing happens on the render
//! thread (`super::frames`), so that input is timestamped the moment it
//! arrives even while a present blocks.
//!
//! Order of checks, so that bad input is reported before a subject sits
//! down and before any session file exists: experiment file, stimulus set
//! (manifest, every image's SHA-256, format and size), existing session
//! files, display, monitor, stimulus size against the monitor, window, GPU
//! adapter, fullscreen granted; only then is the session started or resumed.
//!
//! Timestamps, all on one [`Clock`] started with the run:
//! - input: read when winit hands the event to the window thread;
//! - frames: read on the render thread when `present` returns for a frame
//!   whose drawing the GPU has finished. With Fifo presentation and one
//!   frame in flight, that frame reaches a real display at the next
//!   vertical blank: the recorded onset is early by at most one refresh
//!   period (plus the scan-out time to the pixel's line), as long as the
//!   driver honours the one-frame limit (see docs/present.md).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::sync::mpsc::Sender;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use winit::application::ApplicationHandler;
use winit::dpi::{PhysicalPosition, PhysicalSize};
use winit::event::{ElementState, MouseButton, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop, EventLoopProxy};
use winit::keyboard::{KeyCode, PhysicalKey};
use winit::monitor::MonitorHandle;
use winit::window::{Fullscreen, Window, WindowId};

use super::clock::{Clock, FramePacer};
use super::frames::{self, Command, PresentedFrames, RenderTarget, UserEvent};
use super::gpu::{self, Gpu};
use super::images::{load_images, named_preview_image, preview_image, StimulusImage};
use super::renderer::Renderer;
use super::screens::Look;
use super::PresentError;
use crate::experiment::definition::{Experiment, PreviewShow, StimulusSet};
use crate::experiment::open::{Display, OpenMode, Opened, RunRequest};
use crate::experiment::participant::ParticipantInfo;
use crate::experiment::schedule::SubjectId;
use crate::experiment::session::{SessionError, SessionPaths, TimingSummary};
use crate::experiment::texts::{Medium, ScreenTexts};
use crate::experiment::trial::{
    Action, Event, Geometry, Key, Outcome, Screen, SessionStatus, TrialRecord,
};
use crate::experiment::Session;

/// What `texsearch run` was asked to do.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    /// The subject.
    pub subject: SubjectId,
    /// The session number.
    pub session: u32,
    /// Continue an unfinished session instead of starting one.
    pub resume: bool,
    /// A window instead of borderless fullscreen.
    pub windowed: bool,
    /// The monitor, by index in the order the system lists them; the
    /// primary monitor when absent.
    pub monitor: Option<usize>,
    /// The display's refresh rate, when the monitor does not report it (or
    /// reports it wrongly).
    pub refresh_hz: Option<f64>,
    /// Where to write every presented frame's time (a timing diagnostic).
    pub frame_log: Option<PathBuf>,
}

/// Asks the participant fields when the session reaches them (after
/// consent): run on a thread of its own while the window says that the
/// experimenter asks a few questions; returns the validated values, or why
/// there are none (the run then ends with that error, resumable).
pub type FieldsPrompt = Box<dyn FnOnce() -> Result<ParticipantInfo, String> + Send>;

/// What a run reports as it goes (the caller prints it, or not).
#[derive(Debug, Clone, PartialEq)]
pub enum RunProgress {
    /// A trial was recorded.
    Trial {
        /// Trial number.
        trial: usize,
        /// Whether it was a practice trial.
        practice: bool,
        /// Layout.
        layout: String,
        /// Condition.
        condition: crate::condition::Condition,
        /// How it ended.
        outcome: Outcome,
        /// Search time, seconds.
        rt_s: Option<f64>,
    },
}

impl RunProgress {
    fn of(record: &TrialRecord) -> RunProgress {
        RunProgress::Trial {
            trial: record.trial,
            practice: record.practice,
            layout: record.layout.clone(),
            condition: record.condition,
            outcome: record.outcome,
            rt_s: record.rt_s,
        }
    }
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutcome {
    /// `Complete` or `Aborted`; `None` when the window was closed mid-session
    /// (the session stays `running` and can be resumed).
    pub status: Option<SessionStatus>,
    /// The session's files.
    pub paths: SessionPaths,
    /// Whether the session was started (or resumed): false when the window
    /// was closed before, and no session file was touched.
    pub started: bool,
    /// Trials recorded in this run.
    pub trials_recorded: usize,
    /// The run's timing summary, when the session started.
    pub timing: Option<TimingSummary>,
}

/// How long the window's size must stay unchanged before the session starts.
const SETTLE: Duration = Duration::from_millis(250);
/// How long to wait for the window manager to make the window fullscreen.
const SETTLE_TIMEOUT: Duration = Duration::from_secs(5);
/// The refresh rate assumed when the monitor reports none.
const ASSUMED_REFRESH_HZ: f64 = 60.0;

/// Runs one subject's session of `experiment` with the stimulus set
/// `stimuli` (both loaded by the caller) in a window. See the module
/// documentation. Participant fields, when the experiment has them, are
/// given empty (which only optional fields allow); see
/// [`run_with_progress`].
pub fn run(
    experiment: &Experiment,
    stimuli: &StimulusSet,
    options: &RunOptions,
) -> Result<RunOutcome, PresentError> {
    run_with_progress(experiment, stimuli, options, None, &mut |_| {})
}

/// [`run`], asking the participant fields with `prompt` when the session
/// reaches them, and telling `progress` about every recorded trial.
pub fn run_with_progress(
    experiment: &Experiment,
    stimuli: &StimulusSet,
    options: &RunOptions,
    prompt: Option<FieldsPrompt>,
    progress: &mut dyn FnMut(RunProgress),
) -> Result<RunOutcome, PresentError> {
    let (main, practice) = experiment.split_layouts(&stimuli.manifest)?;
    let layouts: Vec<String> = main.iter().chain(&practice).cloned().collect();
    let images = load_images(stimuli, &layouts)?;
    let previews = load_previews(experiment, stimuli, &layouts)?;
    let request = run_request(experiment, stimuli, options);
    // Refused at once, before a window opens: what opening the session
    // would refuse (its files, another process running it).
    request.plan()?;
    let paths = request.paths();
    let frame_log = match &options.frame_log {
        Some(path) => Some(BufWriter::new(File::create(path).map_err(|source| {
            PresentError::Session(SessionError::Io {
                path: path.clone(),
                source,
            })
        })?)),
        None => None,
    };
    let _runtime_dir = ensure_runtime_dir();
    let event_loop = EventLoop::<UserEvent>::with_user_event()
        .build()
        .map_err(|e| PresentError::NoDisplay(e.to_string()))?;
    let mut app = App {
        options: options.clone(),
        proxy: event_loop.create_proxy(),
        experiment: experiment.clone(),
        stimuli: stimuli.clone(),
        images,
        previews,
        paths,
        frame_log,
        opening: None,
        running: None,
        error: None,
        trials_recorded: 0,
        prompt,
        progress,
    };
    let result = event_loop.run_app(&mut app);
    let outcome = app.stop();
    result.map_err(|e| PresentError::Window(e.to_string()))?;
    outcome
}

/// The target previews the experiment shows: none, its own image, the one
/// layout's, or every layout's.
fn load_previews(
    experiment: &Experiment,
    stimuli: &StimulusSet,
    layouts: &[String],
) -> Result<Vec<StimulusImage>, PresentError> {
    let p = &experiment.definition.preview;
    if let (PreviewShow::Once, Some(image)) = (p.show, &experiment.preview_image) {
        // Read again now and checked against the hash taken when the
        // experiment was read.
        return Ok(vec![named_preview_image(image)?]);
    }
    let wanted: Vec<&String> = match p.show {
        PreviewShow::None => Vec::new(),
        // The layout of the first trial differs between subjects: all of them.
        PreviewShow::Once if p.layout.is_some() => p.layout.iter().collect(),
        PreviewShow::Once | PreviewShow::EveryTrial => layouts.iter().collect(),
    };
    wanted
        .into_iter()
        .map(|layout| preview_image(stimuli, layout))
        .collect()
}

/// When `XDG_RUNTIME_DIR` is unset or not a private folder, points it at a
/// new private (0700) temporary folder for this process, which the
/// returned guard removes: the system libraries the window loads otherwise
/// print an alarming `error: XDG_RUNTIME_DIR is invalid` line. Called
/// before any thread is started, so changing the environment is safe.
fn ensure_runtime_dir() -> Option<tempfile::TempDir> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::{MetadataExt, PermissionsExt};
        let valid = std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| {
            // Our own uid, as the owner of our /proc entry (Linux).
            let uid = std::fs::metadata("/proc/self").map(|m| m.uid()).ok();
            std::fs::metadata(&d).is_ok_and(|m| {
                m.is_dir() && m.mode() & 0o077 == 0 && uid.is_none_or(|u| m.uid() == u)
            })
        });
        if valid {
            return None;
        }
        let dir = tempfile::Builder::new()
            .prefix("texsearch-xdg-")
            .tempdir()
            .ok()?;
        std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o700)).ok()?;
        std::env::set_var("XDG_RUNTIME_DIR", dir.path());
        Some(dir)
    }
    #[cfg(not(unix))]
    None
}

/// The session `options` name, to start or to resume.
fn run_request<'a>(
    experiment: &'a Experiment,
    stimuli: &'a StimulusSet,
    options: &RunOptions,
) -> RunRequest<'a> {
    let mode = if options.resume {
        OpenMode::Resume
    } else {
        OpenMode::Start
    };
    RunRequest::new(
        experiment,
        stimuli,
        options.subject.clone(),
        options.session,
        mode,
    )
}

/// The window and GPU before the session starts (waiting for the size).
struct Opening {
    window: Arc<Window>,
    monitor: MonitorHandle,
    gpu: Gpu,
    surface: wgpu::Surface<'static>,
    opened: Instant,
    size: PhysicalSize<u32>,
    stable_since: Instant,
}

/// A session under way.
struct Running {
    window: Arc<Window>,
    session: Session,
    clock: Clock,
    /// Bumped for every `Show`; frames of older generations are not reported.
    generation: u64,
    screen_name: &'static str,
    commands: Option<Sender<Command>>,
    presented: PresentedFrames,
    thread: Option<JoinHandle<()>>,
    cursor: Option<(f64, f64)>,
    finished: Option<SessionStatus>,
    /// Leave the event loop at the next chance (quit from the pause).
    exit_now: bool,
}

struct App<'p> {
    options: RunOptions,
    proxy: EventLoopProxy<UserEvent>,
    experiment: Experiment,
    stimuli: StimulusSet,
    images: Vec<StimulusImage>,
    previews: Vec<StimulusImage>,
    paths: SessionPaths,
    frame_log: Option<BufWriter<File>>,
    opening: Option<Opening>,
    running: Option<Running>,
    error: Option<PresentError>,
    trials_recorded: usize,
    /// Asks the participant fields (taken when they are asked).
    prompt: Option<FieldsPrompt>,
    progress: &'p mut dyn FnMut(RunProgress),
}

impl App<'_> {
    fn fail(&mut self, event_loop: &ActiveEventLoop, error: PresentError) {
        if self.error.is_none() {
            self.error = Some(error);
        }
        event_loop.exit();
    }

    /// Opens the window on the chosen monitor and sets up the GPU for it.
    fn open(&mut self, event_loop: &ActiveEventLoop) -> Result<Opening, PresentError> {
        let monitors: Vec<MonitorHandle> = event_loop.available_monitors().collect();
        let describe = |monitors: &[MonitorHandle]| {
            monitors
                .iter()
                .enumerate()
                .map(|(i, m)| {
                    let s = m.size();
                    format!(
                        "{i}: {} {}×{}",
                        m.name().unwrap_or_else(|| "unnamed".into()),
                        s.width,
                        s.height
                    )
                })
                .collect::<Vec<_>>()
                .join(", ")
        };
        let monitor = match self.options.monitor {
            Some(index) => {
                monitors
                    .get(index)
                    .cloned()
                    .ok_or_else(|| PresentError::NoSuchMonitor {
                        index,
                        available: if monitors.is_empty() {
                            "none".into()
                        } else {
                            describe(&monitors)
                        },
                    })?
            }
            None => event_loop
                .primary_monitor()
                .or_else(|| monitors.first().cloned())
                .ok_or_else(|| PresentError::NoDisplay("the display reports no monitor".into()))?,
        };
        let m = &self.stimuli.manifest;
        if !self.options.windowed {
            // Refused now, before a window flashes up, if the stimulus
            // cannot be shown at native size on this monitor.
            let screen = monitor.size();
            self.request()
                .geometry(screen.width, screen.height, ASSUMED_REFRESH_HZ)?;
        }
        let mut attributes = Window::default_attributes()
            .with_title("texsearch")
            .with_resizable(self.options.windowed);
        if self.options.windowed {
            let screen = monitor.size();
            let width = (m.width_px + 128).max(800).min(screen.width);
            let height = (m.height_px + 128).max(600).min(screen.height);
            attributes = attributes.with_inner_size(PhysicalSize::new(width, height));
        } else {
            attributes = attributes
                .with_inner_size(monitor.size())
                .with_position(monitor.position())
                .with_fullscreen(Some(Fullscreen::Borderless(Some(monitor.clone()))));
        }
        let window = Arc::new(
            event_loop
                .create_window(attributes)
                .map_err(|e| PresentError::Window(e.to_string()))?,
        );
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_with_display_handle_from_env(
                Box::new(event_loop.owned_display_handle()),
            ));
        let surface = instance
            .create_surface(window.clone())
            .map_err(|e| PresentError::NoAdapter(format!("creating the window surface: {e}")))?;
        let gpu = Gpu::request(&instance, Some(&surface))?;
        let now = Instant::now();
        Ok(Opening {
            size: window.inner_size(),
            window,
            monitor,
            gpu,
            surface,
            opened: now,
            stable_since: now,
        })
    }

    /// Starts the session once the window's size has settled (and is the
    /// monitor's, in fullscreen). Returns whether it started.
    fn settle(&mut self, event_loop: &ActiveEventLoop) -> Result<bool, PresentError> {
        let Some(opening) = &mut self.opening else {
            return Ok(false);
        };
        let now = Instant::now();
        let size = opening.window.inner_size();
        if size != opening.size {
            opening.size = size;
            opening.stable_since = now;
        }
        let wanted = opening.monitor.size();
        let right_size = self.options.windowed || size == wanted;
        if right_size && now - opening.stable_since >= SETTLE {
            let opening = self.opening.take().expect("checked above");
            self.start(opening)?;
            return Ok(true);
        }
        if now - opening.opened > SETTLE_TIMEOUT {
            return Err(PresentError::Window(format!(
                "the window is {}×{} px, not fullscreen on the monitor's {}×{} px; is a window manager running? (or use --windowed)",
                size.width, size.height, wanted.width, wanted.height
            )));
        }
        event_loop.set_control_flow(ControlFlow::WaitUntil(now + Duration::from_millis(20)));
        Ok(false)
    }

    /// The refresh rate and where it came from: `--refresh-hz`, the
    /// monitor, or the assumed 60 Hz.
    fn refresh_rate(&self, monitor: &MonitorHandle) -> (f64, &'static str, Option<u32>) {
        let millihertz = monitor.refresh_rate_millihertz().filter(|&mhz| mhz > 0);
        let (hz, source) = match (self.options.refresh_hz, millihertz) {
            (Some(hz), _) => (hz, "given with --refresh-hz"),
            (None, Some(mhz)) => (f64::from(mhz) / 1000.0, "monitor"),
            (None, None) => (ASSUMED_REFRESH_HZ, "assumed: the monitor reports none"),
        };
        (hz, source, millihertz)
    }

    /// The display facts the sidecar records for the run.
    #[allow(clippy::too_many_arguments)]
    fn display_facts(
        &self,
        window: &Window,
        monitor: &MonitorHandle,
        gpu: &Gpu,
        config: &wgpu::SurfaceConfiguration,
        view_format: wgpu::TextureFormat,
        pacer: &FramePacer,
        (refresh_hz, refresh_source, millihertz): (f64, &'static str, Option<u32>),
    ) -> serde_json::Value {
        let position = monitor.position();
        serde_json::json!({
            "presenter": "winit + wgpu",
            "window": if self.options.windowed { "windowed" } else { "borderless fullscreen" },
            "monitor": {
                "index": self.options.monitor,
                "name": monitor.name(),
                "width_px": monitor.size().width,
                "height_px": monitor.size().height,
                "x_px": position.x,
                "y_px": position.y,
                "refresh_millihertz": millihertz,
                "scale_factor": monitor.scale_factor(),
            },
            "refresh_hz": refresh_hz,
            "refresh_hz_source": refresh_source,
            "window_scale_factor": window.scale_factor(),
            "adapter": gpu.describe(),
            "surface_format": format!("{:?}", config.format),
            "view_format": format!("{view_format:?}"),
            "present_mode": format!("{:?}", config.present_mode),
            "max_frame_latency": config.desired_maximum_frame_latency,
            "pacing_step_s": pacer.step().as_secs_f64(),
            "operating_system": std::env::consts::OS,
            "onset": "time present() returned for the first frame showing the screen, after the GPU finished drawing it",
        })
    }

    /// The session this run opens.
    fn request(&self) -> RunRequest<'_> {
        run_request(&self.experiment, &self.stimuli, &self.options)
    }

    /// Starts or resumes the session (this is when its files are touched).
    fn open_session(&self, display: Display) -> Result<Session, PresentError> {
        match self
            .request()
            .open::<PresentError>(display, || Ok(ParticipantInfo::new()))?
        {
            Opened::Running(session) => Ok(*session),
            // Only `OpenMode::Continue` finds a session over.
            Opened::Over(status) => Err(PresentError::Window(format!(
                "the session is already {status:?}"
            ))),
        }
    }

    /// The renderer with every stimulus, preview and text of the session.
    fn renderer(
        &self,
        gpu: &Gpu,
        view_format: wgpu::TextureFormat,
        size: PhysicalSize<u32>,
        geometry: &Geometry,
    ) -> Renderer {
        let d = &self.experiment.definition;
        let mut renderer = Renderer::new(
            gpu,
            view_format,
            Look::new(&d.display, &d.calibration),
            ScreenTexts::new(&self.experiment, Medium::Lab),
            &self.images,
            size.width,
            size.height,
            geometry.stimulus_rect,
            geometry.centre(),
        );
        renderer.add_images(&self.previews);
        renderer
    }

    /// Uploads everything, starts (or resumes) the session and the render
    /// thread.
    fn start(&mut self, opening: Opening) -> Result<(), PresentError> {
        let Opening {
            window,
            monitor,
            gpu,
            surface,
            ..
        } = opening;
        let size = window.inner_size();
        let refresh = self.refresh_rate(&monitor);
        let geometry = self
            .request()
            .geometry(size.width, size.height, refresh.0)?;
        let (config, view_format) = gpu::surface_config(&gpu, &surface, size.width, size.height)?;
        surface.configure(&gpu.device, &config);
        let renderer = self.renderer(&gpu, view_format, size, &geometry);
        let pacer = FramePacer::new(refresh.0);
        let display = self.display_facts(
            &window,
            &monitor,
            &gpu,
            &config,
            view_format,
            &pacer,
            refresh,
        );
        let mut session = self.open_session(Display {
            width_px: size.width,
            height_px: size.height,
            refresh_hz: refresh.0,
            facts: display,
        })?;
        let proxy = self.proxy.clone();
        gpu.device.set_device_lost_callback(move |reason, message| {
            let _ = proxy.send_event(UserEvent::RenderFailed(format!(
                "device lost ({reason:?}): {message}"
            )));
        });
        let clock = Clock::start();
        let target = RenderTarget {
            surface,
            config,
            view_format,
            gpu,
            renderer,
        };
        let (commands, presented, thread) = frames::spawn(target, clock, pacer, self.proxy.clone())
            .map_err(|e| PresentError::Gpu(format!("starting the render thread: {e}")))?;
        let actions = session.begin()?;
        self.running = Some(Running {
            window,
            session,
            clock,
            generation: 0,
            screen_name: "",
            commands: Some(commands),
            presented,
            thread: Some(thread),
            cursor: None,
            finished: None,
            exit_now: false,
        });
        self.carry_out(actions);
        Ok(())
    }

    /// Feeds one event to the session and carries out what it asks.
    fn handle(&mut self, event_loop: &ActiveEventLoop, event: Event) {
        let Some(running) = &mut self.running else {
            return;
        };
        // After the end, only frames (the end screen's onset) go in.
        if running.finished.is_some() && !matches!(event, Event::FramePresented { .. }) {
            return;
        }
        match running.session.handle(event) {
            Ok(actions) => self.carry_out(actions),
            Err(e) => self.fail(event_loop, e.into()),
        }
    }

    fn carry_out(&mut self, actions: Vec<Action>) {
        let Some(running) = &mut self.running else {
            return;
        };
        let mut ask_fields = false;
        for action in actions {
            match action {
                Action::Show(screen) => {
                    ask_fields |= screen == Screen::ParticipantFields;
                    running.generation += 1;
                    running.screen_name = screen.name();
                    if let Some(commands) = &running.commands {
                        // A closed channel means the render thread ended; its
                        // RenderFailed event says why.
                        let _ = commands.send(Command::Show {
                            generation: running.generation,
                            screen,
                        });
                    }
                }
                Action::WarpCursor { x_px, y_px } => {
                    // Not every platform can warp; the subject moves the cursor then.
                    let _ = running
                        .window
                        .set_cursor_position(PhysicalPosition::new(x_px, y_px));
                }
                Action::Record(record) => {
                    self.trials_recorded += 1;
                    (self.progress)(RunProgress::of(&record));
                }
                Action::Finish(status) => {
                    running.finished = Some(status);
                    // The experimenter quit or consent was declined: no end
                    // screen to dismiss.
                    if matches!(status, SessionStatus::Aborted | SessionStatus::Declined) {
                        running.exit_now = true;
                    }
                }
                Action::Log(_) => {}
            }
        }
        if ask_fields {
            self.ask_fields();
        }
    }

    /// Asks the participant fields on a thread of its own (the terminal
    /// prompt blocks); the answer comes back as a [`UserEvent::Participant`].
    /// Without a prompt the fields are given empty.
    fn ask_fields(&mut self) {
        let proxy = self.proxy.clone();
        match self.prompt.take() {
            Some(prompt) => {
                let spawned = std::thread::Builder::new()
                    .name("participant fields".into())
                    .spawn(move || {
                        let _ = proxy.send_event(UserEvent::Participant(prompt()));
                    });
                if let Err(e) = spawned {
                    let _ = self.proxy.send_event(UserEvent::Participant(Err(format!(
                        "starting the prompt: {e}"
                    ))));
                }
            }
            None => {
                let _ = proxy.send_event(UserEvent::Participant(Ok(ParticipantInfo::new())));
            }
        }
    }

    /// The participant fields were answered: the session stores them and
    /// goes on, or the run ends with why there are none.
    fn fields_answered(
        &mut self,
        event_loop: &ActiveEventLoop,
        answer: Result<ParticipantInfo, String>,
    ) {
        let Some(running) = &self.running else {
            return;
        };
        let t_ns = running.clock.now_ns();
        match answer {
            Ok(info) => {
                self.feed_frames(event_loop, t_ns);
                let Some(running) = &mut self.running else {
                    return;
                };
                match running.session.give_participant(info, t_ns) {
                    Ok(actions) => self.carry_out(actions),
                    Err(e) => self.fail(event_loop, e.into()),
                }
            }
            Err(message) => self.fail(event_loop, PresentError::Participant(message)),
        }
    }

    fn resized(&mut self, event_loop: &ActiveEventLoop, size: PhysicalSize<u32>) {
        let Some(running) = &mut self.running else {
            return;
        };
        let refresh_hz = running.session.machine().geometry().refresh_hz;
        let request = run_request(&self.experiment, &self.stimuli, &self.options);
        match request.geometry(size.width, size.height, refresh_hz) {
            Ok(geometry) => {
                running.session.set_geometry(geometry);
                if let Some(commands) = &running.commands {
                    let _ = commands.send(Command::Resize {
                        width_px: size.width,
                        height_px: size.height,
                        stimulus_rect: geometry.stimulus_rect,
                        dot_centre: geometry.centre(),
                    });
                }
            }
            Err(e) => self.fail(event_loop, e.into()),
        }
    }

    /// Ends the render thread and reports how the run ended.
    fn stop(&mut self) -> Result<RunOutcome, PresentError> {
        let mut status = None;
        let mut timing = None;
        if let Some(running) = &mut self.running {
            running.commands = None;
            if let Some(thread) = running.thread.take() {
                let _ = thread.join();
            }
            status = running.finished;
            timing = Some(running.session.timing());
        }
        if let Some(log) = &mut self.frame_log {
            let _ = log.flush();
        }
        if let Some(error) = self.error.take() {
            return Err(error);
        }
        Ok(RunOutcome {
            status,
            paths: self.paths.clone(),
            started: self.running.is_some(),
            trials_recorded: self.trials_recorded,
            timing,
        })
    }

    /// Feeds the trial machine every queued frame presented at or before
    /// `up_to_ns`, in order; frames drawn for an older screen are logged
    /// (with `--frame-log`) but not fed.
    fn feed_frames(&mut self, event_loop: &ActiveEventLoop, up_to_ns: u64) {
        loop {
            let Some(running) = &self.running else {
                return;
            };
            let next = {
                let mut queue = running.presented.lock().unwrap_or_else(|e| e.into_inner());
                match queue.front() {
                    Some(&(_, t_ns)) if t_ns <= up_to_ns => queue.pop_front(),
                    _ => None,
                }
            };
            let Some((generation, t_ns)) = next else {
                return;
            };
            let current = generation == running.generation;
            if let Some(log) = &mut self.frame_log {
                let screen = if current {
                    running.screen_name
                } else {
                    "stale"
                };
                let _ = writeln!(log, "{t_ns} {generation} {screen}");
            }
            if current {
                self.handle(event_loop, Event::FramePresented { t_ns });
            }
        }
    }

    /// Sends a `Tick` when a timeout is due and sleeps until the next one.
    fn schedule_timeout(&mut self, event_loop: &ActiveEventLoop) {
        let Some(running) = &self.running else {
            return;
        };
        if running.finished.is_some() {
            event_loop.set_control_flow(ControlFlow::Wait);
            return;
        }
        let clock = running.clock;
        let Some(deadline) = running.session.machine().deadline_ns() else {
            event_loop.set_control_flow(ControlFlow::Wait);
            return;
        };
        let now = clock.now_ns();
        if now >= deadline {
            self.feed_frames(event_loop, now);
            self.handle(event_loop, Event::Tick { t_ns: now });
            self.schedule_timeout(event_loop);
        } else {
            event_loop.set_control_flow(ControlFlow::WaitUntil(clock.instant(deadline)));
        }
    }
}

impl ApplicationHandler<UserEvent> for App<'_> {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.opening.is_some() || self.running.is_some() {
            return;
        }
        match self.open(event_loop) {
            Ok(opening) => {
                self.opening = Some(opening);
                event_loop.set_control_flow(ControlFlow::WaitUntil(
                    Instant::now() + Duration::from_millis(20),
                ));
            }
            Err(e) => self.fail(event_loop, e),
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        // The timestamp first, as the event arrives.
        let t_ns = self.running.as_ref().map_or(0, |r| r.clock.now_ns());
        let finished = self.running.as_ref().is_some_and(|r| r.finished.is_some());
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => self.resized(event_loop, size),
            WindowEvent::CursorMoved { position, .. } => {
                if let Some(running) = &mut self.running {
                    running.cursor = Some((position.x, position.y));
                    self.handle(
                        event_loop,
                        Event::MouseMoved {
                            x_px: position.x,
                            y_px: position.y,
                            t_ns,
                        },
                    );
                }
            }
            WindowEvent::MouseInput {
                state: ElementState::Pressed,
                button: MouseButton::Left,
                ..
            } => {
                if finished {
                    event_loop.exit();
                } else if let Some((x_px, y_px)) = self.running.as_ref().and_then(|r| r.cursor) {
                    self.feed_frames(event_loop, t_ns);
                    self.handle(event_loop, Event::MouseClicked { x_px, y_px, t_ns });
                }
            }
            WindowEvent::KeyboardInput { event, .. }
                if event.state == ElementState::Pressed && !event.repeat =>
            {
                if finished {
                    event_loop.exit();
                } else if let PhysicalKey::Code(code) = event.physical_key {
                    self.feed_frames(event_loop, t_ns);
                    self.handle(
                        event_loop,
                        Event::KeyPressed {
                            key: key_of(code),
                            t_ns,
                        },
                    );
                }
            }
            _ => {}
        }
    }

    fn user_event(&mut self, event_loop: &ActiveEventLoop, event: UserEvent) {
        match event {
            UserEvent::Presented => self.feed_frames(event_loop, u64::MAX),
            UserEvent::RenderFailed(message) => self.fail(event_loop, PresentError::Gpu(message)),
            UserEvent::Participant(answer) => self.fields_answered(event_loop, answer),
        }
    }

    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        if self.running.as_ref().is_some_and(|r| r.exit_now) {
            event_loop.exit();
            return;
        }
        if self.opening.is_some() {
            if let Err(e) = self.settle(event_loop) {
                self.fail(event_loop, e);
                return;
            }
        }
        self.schedule_timeout(event_loop);
    }
}

/// What a key means to the experiment: Escape pauses, Space or Enter
/// continues, Q quits from the pause, A and D agree and decline on the
/// consent page, the arrows and Page Up/Down scroll it.
#[must_use]
pub fn key_of(code: KeyCode) -> Key {
    match code {
        KeyCode::Escape => Key::Escape,
        KeyCode::Space | KeyCode::Enter | KeyCode::NumpadEnter => Key::Continue,
        KeyCode::KeyQ => Key::Quit,
        KeyCode::KeyA => Key::Agree,
        KeyCode::KeyD => Key::Decline,
        KeyCode::ArrowUp | KeyCode::PageUp => Key::ScrollUp,
        KeyCode::ArrowDown | KeyCode::PageDown => Key::ScrollDown,
        _ => Key::Other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_map_to_the_experiments_words() {
        assert_eq!(key_of(KeyCode::Escape), Key::Escape);
        assert_eq!(key_of(KeyCode::Space), Key::Continue);
        assert_eq!(key_of(KeyCode::Enter), Key::Continue);
        assert_eq!(key_of(KeyCode::KeyQ), Key::Quit);
        assert_eq!(key_of(KeyCode::KeyA), Key::Agree);
        assert_eq!(key_of(KeyCode::KeyD), Key::Decline);
        assert_eq!(key_of(KeyCode::PageDown), Key::ScrollDown);
        assert_eq!(key_of(KeyCode::KeyX), Key::Other);
    }
}
