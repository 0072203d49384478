//! Opening a run: the one entry point through which the lab window, the
//! online server and the simulated observers start a session, resume it,
//! or find it over — and the one place a run's display geometry is built.
//!
//! A driver names the session ([`RunRequest`]), says how it wants it
//! opened ([`OpenMode`]) and what its display is ([`Display`]); it gets a
//! running [`Session`] back, or the status of a session that is over. What
//! is refused — a session's files exist already, there is nothing to
//! resume, it is complete or declined, another process holds it, its
//! subject id or number is another subject's (a lab subject's session is
//! never continued online, nor an online one in the lab:
//! [`super::subjects`]), the screen is too small — is decided here and in [`Session::start`] and
//! [`Session::resume`], which this calls; a driver can ask before any
//! window or file exists ([`RunRequest::plan`], [`RunRequest::geometry`]).
//!
//! ```no_run
//! use texsearch::experiment::open::{Display, OpenError, OpenMode, Opened, RunRequest};
//! use texsearch::experiment::participant::ParticipantInfo;
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let experiment = texsearch::experiment::Experiment::read("experiments/texture-search.toml".as_ref())?;
//! let stimuli = experiment.load_stimuli()?;
//! let request = RunRequest::new(&experiment, &stimuli, "01".parse()?, 1, OpenMode::Start);
//! let display = Display { width_px: 1920, height_px: 1080, refresh_hz: 60.0, facts: serde_json::Value::Null };
//! match request.open::<OpenError>(display, || Ok(ParticipantInfo::new()))? {
//!     Opened::Running(mut session) => { let _first_actions = session.begin()?; }
//!     Opened::Over(status) => println!("already {status:?}"),
//! }
//! # Ok(())
//! # }
//! ```

use std::path::PathBuf;

use super::definition::{Experiment, StimulusSet};
use super::participant::ParticipantInfo;
use super::schedule::SubjectId;
use super::session::{
    RunSetup, Session, SessionError, SessionLock, SessionMode, SessionPaths, Sidecar,
};
use super::subjects::{Holder, HolderKind, Ledger, SubjectsError};
use super::trial::{Geometry, ScreenTooSmall, SessionStatus};

/// How a driver wants a session opened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenMode {
    /// Start it; refused when any of its files exists (`texsearch run`,
    /// the simulated observers).
    Start,
    /// Resume it; refused when it does not exist, is complete or was
    /// declined (`texsearch run --resume`).
    Resume,
    /// Start it when it does not exist, resume it when it is unfinished,
    /// report it over when it is complete or declined (an online
    /// participant opening, reloading or coming back to the page).
    Continue,
}

/// The display a run is shown on, as its driver measured it.
#[derive(Debug, Clone, PartialEq)]
pub struct Display {
    /// The drawing area's width, device pixels.
    pub width_px: u32,
    /// The drawing area's height, device pixels.
    pub height_px: u32,
    /// Its refresh rate (reported, measured or assumed; the facts say which).
    pub refresh_hz: f64,
    /// Everything else the driver knows of it, recorded in the sidecar's
    /// run record as it is.
    pub facts: serde_json::Value,
}

/// What opening a session would do, found without touching its files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Plan {
    /// Start it.
    Start,
    /// Resume it.
    Resume,
    /// Nothing: it is over (only with [`OpenMode::Continue`]).
    Over(SessionStatus),
}

/// An opened session.
#[derive(Debug)]
pub enum Opened {
    /// A new run of it, under way: call [`Session::begin`] next.
    Running(Box<Session>),
    /// It is over (complete or declined); nothing was written.
    Over(SessionStatus),
}

/// Why a run could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// The display is too small for the stimuli.
    #[error(transparent)]
    Screen(#[from] ScreenTooSmall),
    /// The session refused, or its files could not be read or written.
    #[error(transparent)]
    Session(#[from] SessionError),
    /// The subject id or its number is another subject's, or the data
    /// folder's ledger of subjects could not be read or written.
    #[error(transparent)]
    Subject(#[from] SubjectsError),
}

/// A session to open: whose, which, where its files go, and how.
#[derive(Debug, Clone)]
pub struct RunRequest<'a> {
    /// The experiment.
    pub experiment: &'a Experiment,
    /// Its stimulus set, loaded and checked.
    pub stimuli: &'a StimulusSet,
    /// The data folder: the experiment's, or a pilot's.
    pub data_dir: PathBuf,
    /// The subject.
    pub subject: SubjectId,
    /// The session number.
    pub session: u32,
    /// Whether a simulated observer runs it (recorded in the sidecar).
    pub pilot: bool,
    /// Who runs it: only its holder may start, resume or continue a
    /// subject's session ([`super::subjects`]).
    pub holder: Holder,
    /// How to open it.
    pub mode: OpenMode,
}

impl<'a> RunRequest<'a> {
    /// Session `session` of `subject` in the experiment's own data folder,
    /// run by a person in the lab.
    #[must_use]
    pub fn new(
        experiment: &'a Experiment,
        stimuli: &'a StimulusSet,
        subject: SubjectId,
        session: u32,
        mode: OpenMode,
    ) -> RunRequest<'a> {
        RunRequest {
            experiment,
            stimuli,
            data_dir: experiment.data_dir(),
            holder: Holder::lab(&subject),
            subject,
            session,
            pilot: false,
            mode,
        }
    }

    /// The session's files.
    #[must_use]
    pub fn paths(&self) -> SessionPaths {
        SessionPaths::new(&self.data_dir, &self.subject, self.session)
    }

    /// The geometry of a `width_px × height_px` display refreshing at
    /// `refresh_hz`, the stimuli placed as the experiment's
    /// `display.scaling` says: the only way a run's geometry is made.
    ///
    /// # Errors
    /// [`ScreenTooSmall`] when the stimuli do not fit (native scaling).
    pub fn geometry(
        &self,
        width_px: u32,
        height_px: u32,
        refresh_hz: f64,
    ) -> Result<Geometry, ScreenTooSmall> {
        let m = &self.stimuli.manifest;
        Geometry::for_screen(
            &self.experiment.definition.display,
            (width_px, height_px),
            (m.width_px, m.height_px),
            refresh_hz,
        )
    }

    /// What [`RunRequest::open`] would do now, without writing anything:
    /// the refusals of the subject's holder, the session's files and its
    /// lock, ahead of a window.
    ///
    /// # Errors
    /// [`SubjectsError::Taken`] (the id or its number is another
    /// subject's: a lab subject's, an online participant's, a pilot's),
    /// [`SessionError::Exists`] (starting over existing files),
    /// [`SessionError::NothingToResume`], [`SessionError::AlreadyComplete`]
    /// and [`SessionError::Declined`] (resuming), [`SessionError::Locked`]
    /// (another process runs it), or reading its sidecar failed.
    pub fn plan(&self) -> Result<Plan, OpenError> {
        Ledger::check(&self.data_dir, &self.subject, &self.holder)?;
        Ok(self.plan_files()?)
    }

    /// [`RunRequest::plan`] of the session's own files and lock.
    fn plan_files(&self) -> Result<Plan, SessionError> {
        let paths = self.paths();
        let plan = match self.mode {
            OpenMode::Start => Plan::Start,
            OpenMode::Resume | OpenMode::Continue if paths.sidecar.exists() => {
                match (Sidecar::read(&paths.sidecar)?.status, self.mode) {
                    (
                        status @ (SessionStatus::Complete | SessionStatus::Declined),
                        OpenMode::Continue,
                    ) => return Ok(Plan::Over(status)),
                    (SessionStatus::Complete, _) => {
                        return Err(SessionError::AlreadyComplete {
                            path: paths.sidecar,
                        })
                    }
                    (SessionStatus::Declined, _) => {
                        return Err(SessionError::Declined {
                            path: paths.sidecar,
                        })
                    }
                    _ => Plan::Resume,
                }
            }
            OpenMode::Resume => {
                return Err(SessionError::NothingToResume {
                    path: paths.sidecar,
                })
            }
            OpenMode::Continue => Plan::Start,
        };
        if plan == Plan::Start {
            if let Some(path) = paths.data_files().into_iter().find(|p| p.exists()) {
                return Err(SessionError::Exists {
                    path: path.clone(),
                    subject: self.subject.clone(),
                    session: self.session,
                });
            }
        }
        SessionLock::check(&paths)?;
        Ok(plan)
    }

    /// Opens the session on `display`: starts it (asking `participant` for
    /// the participant's values, which only a start stores), resumes it,
    /// or finds it over, as [`RunRequest::plan`] says.
    ///
    /// # Errors
    /// What [`RunRequest::plan`], [`RunRequest::geometry`],
    /// [`Session::start`] and [`Session::resume`] refuse, as an
    /// [`OpenError`] in the caller's error type; or `participant`'s error.
    pub fn open<E: From<OpenError>>(
        &self,
        display: Display,
        participant: impl FnOnce() -> Result<ParticipantInfo, E>,
    ) -> Result<Opened, E> {
        let geometry = self
            .geometry(display.width_px, display.height_px, display.refresh_hz)
            .map_err(OpenError::from)?;
        let plan = self.plan()?;
        // An online participant's id was given out when they enrolled, a
        // pilot's ids before its subjects run; a lab subject takes theirs
        // now, under the ledger's lock (a check is not a claim).
        if plan == Plan::Start && self.holder.kind == HolderKind::Lab {
            Ledger::open(&self.data_dir)
                .and_then(|mut ledger| ledger.claim(&self.subject, &self.holder))
                .map_err(OpenError::from)?;
        }
        let mode = match self.holder.kind {
            _ if self.pilot => SessionMode::Pilot,
            HolderKind::Lab => SessionMode::Lab,
            HolderKind::Online => SessionMode::Online,
            HolderKind::Pilot => SessionMode::Pilot,
        };
        let setup = |participant| RunSetup {
            data_dir: self.data_dir.clone(),
            pilot: self.pilot,
            mode,
            geometry,
            display: display.facts.clone(),
            participant,
        };
        let (e, s) = (self.experiment, self.stimuli);
        let session = match plan {
            Plan::Over(status) => return Ok(Opened::Over(status)),
            Plan::Start => {
                let values = participant()?;
                Session::start(e, s, &self.subject, self.session, setup(values))
            }
            Plan::Resume => Session::resume(
                e,
                s,
                &self.subject,
                self.session,
                setup(ParticipantInfo::new()),
            ),
        };
        Ok(Opened::Running(Box::new(session.map_err(OpenError::from)?)))
    }
}
