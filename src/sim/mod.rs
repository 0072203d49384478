//! Simulated observers for pilot runs and power analysis.
//!
//! Before a lab books subjects it wants to know that the whole chain works
//! and how many subjects it needs. This module simulates subjects:
//!
//! - [`observer`]: the generative model of a subject (search times with
//!   subject and layout effects and right-skewed noise, misclicks,
//!   calibration) and its parameters; the `thesis` and `saliency` models.
//! - [`random`]: the seeded ChaCha20 streams every draw comes from.
//! - [`drive`]: a simulated subject driving a real [`Session`]: the same
//!   trial state machine and session writer as in the lab, on a simulated
//!   clock.
//! - [`memory`]: the same observer model straight into in-memory
//!   [`Trials`], for the thousands of experiments a power analysis needs.
//! - [`pilot`]: `texsearch pilot`: N simulated subjects into the pilot data
//!   folder, then the analysis.
//! - [`power`]: `texsearch power`: Monte-Carlo power of the condition effect
//!   per number of subjects, its table and plot.
//!
//! It drives `experiment` and calls `analysis`; neither knows of it.
//!
//! ```no_run
//! use texsearch::experiment::Experiment;
//! use texsearch::sim::observer::{ObserverKind, ObserverParams};
//! use texsearch::sim::pilot::{run_pilot, PilotOptions};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let experiment = Experiment::read("experiments/texture-search.toml".as_ref())?;
//! let stimuli = experiment.load_stimuli()?;
//! let options = PilotOptions::new(ObserverParams::new(ObserverKind::Thesis));
//! let pilot = run_pilot(&experiment, &stimuli, &options)?;
//! println!("{}", texsearch::analysis::report::terminal(&pilot.analysis));
//! # Ok(()) }
//! ```
//!
//! [`Session`]: crate::experiment::Session
//! [`Trials`]: crate::analysis::data::Trials

pub mod drive;
pub mod memory;
pub mod observer;
pub mod pilot;
pub mod power;
pub mod random;

use std::path::PathBuf;

use crate::analysis::AnalysisError;
use crate::condition::Condition;
use crate::experiment::schedule::{InvalidSubjectId, ScheduleError};
use crate::experiment::session::SessionError;

impl From<crate::experiment::open::OpenError> for SimError {
    fn from(e: crate::experiment::open::OpenError) -> SimError {
        use crate::experiment::open::OpenError;
        match e {
            // The simulated display is never smaller than the stimulus.
            OpenError::Screen(e) => SimError::Invalid(format!("simulated display: {e}")),
            OpenError::Session(e) => SimError::Session(e),
            OpenError::Subject(e) => SimError::Invalid(e.to_string()),
        }
    }
}

/// Why a simulation could not be run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// `--observer` named no model.
    #[error("unknown observer {0:?}: expected thesis or saliency")]
    UnknownObserver(String),
    /// An observer parameter was unknown or out of range.
    #[error("observer parameter {name}: {message}")]
    Parameter {
        /// The parameter as given.
        name: String,
        /// What was wrong.
        message: String,
    },
    /// The saliency model needs the target's texture contrast of every image.
    #[error("the stimulus manifest gives no texture_contrast for layout {layout:?} in condition {condition}; the saliency observer needs it (regenerate the set, or use --observer thesis)")]
    MissingContrast {
        /// Layout.
        layout: String,
        /// Condition.
        condition: Condition,
    },
    /// The thesis model has no mean for a condition: none set, and no
    /// condition with one to interpolate between.
    #[error("the thesis observer has no mean search time for condition {condition} (layout {layout:?}): give it one with --param mean_{condition}_s=SECONDS, or add to the set a condition with a mean and a texture contrast to interpolate from")]
    NoMean {
        /// The condition.
        condition: Condition,
        /// The layout where it was needed.
        layout: String,
    },
    /// A bad number of subjects or runs.
    #[error("{0}")]
    Invalid(String),
    /// A session could not be written.
    #[error(transparent)]
    Session(#[from] SessionError),
    /// The schedule could not be built.
    #[error(transparent)]
    Schedule(#[from] ScheduleError),
    /// A generated subject id was refused.
    #[error(transparent)]
    SubjectId(#[from] InvalidSubjectId),
    /// The analysis failed.
    #[error(transparent)]
    Analysis(#[from] AnalysisError),
    /// The pilot folder holds something that is not pilot data.
    #[error("{}: exists and is not a pilot run folder of texsearch (no pilot.json); move it away", .0.display())]
    NotPilotFolder(PathBuf),
    /// A pilot folder holds a file whose content its `pilot.json` does
    /// not record.
    #[error("{}: holds {}, which texsearch pilot did not write (its pilot.json records no such file with that content); move it away before running this pilot again", dir.display(), file.display())]
    UnknownFile {
        /// The pilot run folder.
        dir: PathBuf,
        /// The first such file, in name order.
        file: PathBuf,
    },
    /// A folder could not be staged or put in place.
    #[error(transparent)]
    Atomic(#[from] crate::atomic::AtomicError),
    /// A file could not be written or removed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The trial machine stopped advancing under simulated input (a bug).
    #[error("the trial machine stopped advancing under simulated input")]
    Stuck,
}

/// Subject ids `01`, `02`, ... `n`, zero-padded to at least two digits, as
/// the latin-square assignment numbers them.
#[must_use]
pub fn subject_ids(n: usize) -> Vec<String> {
    let width = n.to_string().len().max(2);
    (1..=n).map(|i| format!("{i:0width$}")).collect()
}
