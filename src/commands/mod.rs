//! The `texsearch` commands, one module each: a *request* (what the user
//! asked, with the defaults not yet filled in), one step that resolves it
//! into a *plan* (every default filled in, every bound checked), and the
//! entry point that carries the plan out and returns what to print.
//!
//! The binary only turns its arguments into requests, calls these and
//! prints; every decision (which folder, which default, which bound, whether
//! a missing stimulus set is made) is taken here, so it can be tested
//! without running the program. The terminal's part (progress bars, the
//! participant prompt) is reached through [`Event`]s and a reader and
//! writer the caller passes.
//!
//! ```
//! use std::path::Path;
//! use texsearch::commands::generate::GenerateRequest;
//! let plan = GenerateRequest::default().plan()?;
//! assert_eq!(plan.options.out, Path::new("stimuli/sets/default"));
//! let mut too_large = GenerateRequest::default();
//! too_large.max_megapixels = 5000.0;
//! assert_eq!(
//!     too_large.plan().unwrap_err().to_string(),
//!     "--max-megapixels 5000: expected megapixels from 0.01 to 1000"
//! );
//! # Ok::<(), texsearch::commands::CommandError>(())
//! ```
//!
//! What lives elsewhere: the work itself (generating, presenting,
//! analysing, simulating) is in the modules these call.

pub mod analyze;
pub mod emphasize;
pub mod export;
pub mod generate;
pub mod run;
pub mod simulate;
pub mod terminal;

use std::path::PathBuf;

use crate::experiment::definition::{DefinitionError, Experiment, StimulusSet};
use crate::stimuli::generate::{GenerateOptions, LayoutSource, Progress};
use crate::stimuli::scene::DEFAULT_SEED;

/// What a command reports while it works, for the caller to show (or not).
#[derive(Debug)]
pub enum Event<'a> {
    /// The experiment's stimulus set is missing and is being made from the
    /// built-in scenes.
    GeneratingMissingSet {
        /// The set's folder.
        dir: &'a std::path::Path,
    },
    /// Stimulus generation progressed.
    Generate(Progress<'a>),
    /// A trial of a session was recorded.
    Trial(crate::present::RunProgress),
    /// One simulated experiment of a power analysis is done.
    SimulatedExperiment {
        /// Simulated experiments in all.
        total: u64,
    },
}

/// Where a command's [`Event`]s go.
pub type Report<'a> = &'a (dyn Fn(Event<'_>) + Sync);

/// Why a command failed. The variants that add context name what was being
/// done; the error they wrap follows it in the chain.
#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    /// A value outside its range.
    #[error(transparent)]
    Range(#[from] crate::range::OutOfRange),
    /// Arguments that do not go together, or a file argument that cannot be
    /// used; the message names the argument.
    #[error("{0}")]
    Usage(String),
    /// A conditions file that cannot be used.
    #[error(transparent)]
    Conditions(#[from] crate::condition::ConditionsFileError),
    /// The experiment file or its stimulus set.
    #[error(transparent)]
    Definition(#[from] DefinitionError),
    /// Generating a stimulus set.
    #[error("generating the stimulus set {}", dir.display())]
    Generate {
        /// The set's folder.
        dir: PathBuf,
        /// What failed.
        #[source]
        source: crate::stimuli::generate::GenerateError,
    },
    /// The participant information.
    #[error(transparent)]
    Participant(#[from] crate::experiment::participant::InfoError),
    /// Presenting a session.
    #[error("running subject {subject} session {session} of {}", experiment.display())]
    Run {
        /// The subject.
        subject: crate::experiment::SubjectId,
        /// The session number.
        session: u32,
        /// The experiment file.
        experiment: PathBuf,
        /// What failed (boxed: it would make every command's `Result`
        /// large).
        #[source]
        source: Box<crate::present::PresentError>,
    },
    /// Serving the experiment online.
    #[error("serving {}", experiment.display())]
    Serve {
        /// The experiment file.
        experiment: PathBuf,
        /// What failed.
        #[source]
        source: crate::online::OnlineError,
    },
    /// Reading, analysing or reporting trial data.
    #[error(transparent)]
    Analysis(#[from] crate::analysis::AnalysisError),
    /// A simulation.
    #[error(transparent)]
    Sim(#[from] crate::sim::SimError),
    /// The BIDS export.
    #[error("exporting {} as BIDS into {}", data.display(), out.display())]
    Export {
        /// The session data folder.
        data: PathBuf,
        /// The dataset folder.
        out: PathBuf,
        /// What failed.
        #[source]
        source: crate::experiment::bids::BidsError,
    },
    /// Reading or writing an image.
    #[error(transparent)]
    Image(#[from] crate::imageio::ImageIoError),
    /// The power-map pipeline.
    #[error(transparent)]
    Texture(#[from] crate::texture::TextureError),
    /// The power-map analysis of an input image.
    #[error("analysing {input} ({width}×{height})")]
    Analyse {
        /// The input, in words.
        input: String,
        /// Its width, pixels.
        width: usize,
        /// Its height, pixels.
        height: usize,
        /// What failed.
        #[source]
        source: crate::texture::TextureError,
    },
}

/// The experiment's stimulus set, made from the built-in scenes first if it
/// does not exist yet and the experiment uses them
/// ([`Experiment::uses_builtin_stimuli`]).
///
/// # Errors
/// The set cannot be loaded, or generating it failed.
pub fn ensure_stimuli(
    experiment: &Experiment,
    report: Report<'_>,
) -> Result<StimulusSet, CommandError> {
    match experiment.load_stimuli() {
        Err(DefinitionError::StimulusSetMissing { dir, .. })
            if experiment.uses_builtin_stimuli() =>
        {
            report(Event::GeneratingMissingSet { dir: &dir });
            let options = GenerateOptions::new(dir);
            generate::generate_set(
                &LayoutSource::Builtin { seed: DEFAULT_SEED },
                &options,
                report,
            )?;
            Ok(experiment.load_stimuli()?)
        }
        other => Ok(other?),
    }
}
