//! Running subjects without a window: the experiment definition, the
//! counterbalanced schedule, the trial state machine and the session data
//! files, and their export to BIDS.
//!
//! - [`definition`]: the experiment file (TOML) and its stimulus set.
//! - [`schedule`]: which layout in which condition, in which order, for a
//!   subject's session; a pure function of seed, subject and session.
//! - [`trial`]: the state machine the presenter, the simulated observers
//!   and the online server drive: events in, actions out.
//! - [`flow`]: the session around the trials (consent, preview, practice,
//!   feedback, breaks) and the cursor-path measures.
//! - [`participant`]: the participant fields and their validation.
//! - [`texts`]: the words of every page around the trials, for the lab
//!   and the browser (the experiment's `[texts]` table, English by default).
//! - [`markdown`]: the consent text's headings, paragraphs, lists and
//!   emphasis.
//! - [`open`]: opening a run — start, resume or already over — for every
//!   driver, and the one place its display geometry is built.
//! - [`session`]: a session's CSV, JSON sidecar, event log and cursor
//!   file; appended and fsync'ed trial by trial; refusing to overwrite;
//!   one process per session (a file lock); resuming. Its [`session::format`]
//!   is what other modules read session files with.
//! - [`subjects`]: who holds each subject id and number of a data folder
//!   (lab, online or pilot), under one lock: the one authority that gives
//!   out and checks subject numbers.
//! - [`bids`]: `texsearch export bids`.
//!
//! A presenter's whole loop, in outline:
//!
//! ```no_run
//! use texsearch::experiment::definition::Experiment;
//! use texsearch::experiment::open::{Display, OpenError, OpenMode, Opened, RunRequest};
//! use texsearch::experiment::participant::ParticipantInfo;
//! use texsearch::experiment::trial::{Action, Event};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let experiment = Experiment::read("experiments/texture-search.toml".as_ref())?;
//! let stimuli = experiment.load_stimuli()?;
//! let request = RunRequest::new(&experiment, &stimuli, "01".parse()?, 1, OpenMode::Start);
//! let display = Display { width_px: 1920, height_px: 1080, refresh_hz: 60.0, facts: serde_json::Value::Null };
//! let Opened::Running(mut session) = request.open::<OpenError>(display, || Ok(ParticipantInfo::new()))? else {
//!     return Ok(()); // only OpenMode::Continue finds a session over
//! };
//! let mut actions = session.begin()?;
//! loop {
//!     for action in &actions {
//!         match action {
//!             Action::Show(_screen) => { /* draw it from the next frame on */ }
//!             Action::WarpCursor { .. } => { /* move the cursor */ }
//!             Action::Finish(_) => return Ok(()),
//!             _ => {}
//!         }
//!     }
//!     let event = Event::FramePresented { t_ns: 0 }; // from the window, really
//!     actions = session.handle(event)?;
//! }
//! # }
//! ```

pub mod bids;
pub mod definition;
pub mod flow;
pub mod markdown;
pub mod open;
pub mod participant;
pub mod schedule;
pub mod session;
pub mod subjects;
pub mod texts;
pub mod trial;

pub use definition::{Assignment, Experiment, ResponsePolicy};
pub use schedule::{Schedule, SubjectId};
pub use session::{RunSetup, Session};
pub use trial::{Action, Event, TrialMachine};
