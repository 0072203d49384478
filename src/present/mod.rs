//! The presenter: runs a subject's session in a fullscreen window with winit
//! and wgpu, driving the trial state machine of [`crate::experiment`] with
//! real input.
//!
//! - [`images`]: the stimulus set read, checked against the manifest's
//!   SHA-256 and decoded before any window opens; the target previews.
//! - [`text`]: the texts of every screen laid out and rasterised with
//!   the bundled DejaVu Sans (`assets/fonts/`).
//! - [`screens`]: what each [`Screen`](crate::experiment::trial::Screen)
//!   looks like: greys, where the text goes, the dot.
//! - [`gpu`]: adapter, device and surface setup in one place, and the choice
//!   of a non-sRGB surface format so grey values reach the screen unchanged.
//! - [`renderer`]: the GPU side: every stimulus uploaded once, one pipeline
//!   (`quad.wgsl`), drawing a screen into any target, offscreen read-back.
//! - [`clock`]: the one monotonic clock all timestamps come from, and frame
//!   pacing.
//! - `frames`: the render thread: pacing, drawing, presenting and
//!   timestamping frames.
//! - [`window`]: the application: window, event translation, the render
//!   thread, and the session it drives ([`run`]).
//!
//! The window thread only translates events (timestamped on arrival) and
//! carries out the state machine's actions; a render thread acquires,
//! draws, presents and timestamps frames, so a click is never held up
//! behind a blocking present.
//!
//! ```no_run
//! use texsearch::experiment::Experiment;
//! use texsearch::present::{run, RunOptions};
//! let experiment = Experiment::read("experiments/texture-search.toml".as_ref())?;
//! let stimuli = experiment.load_stimuli()?;
//! let options = RunOptions {
//!     subject: "01".parse()?,
//!     session: 1,
//!     resume: false,
//!     windowed: false,
//!     monitor: None,
//!     refresh_hz: None,
//!     frame_log: None,
//! };
//! let outcome = run(&experiment, &stimuli, &options)?;
//! println!("{:?}: {}", outcome.status, outcome.paths.csv.display());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod clock;
mod frames;
pub mod gpu;
pub mod images;
pub mod renderer;
pub mod screens;
pub mod text;
pub mod window;

pub use window::{run, run_with_progress, FieldsPrompt, RunOptions, RunOutcome, RunProgress};

/// The refresh rates a user may give for a monitor that reports none
/// (`--refresh-hz`).
pub const REFRESH_HZ_RANGE: crate::range::InRange<f64> =
    crate::range::InRange::above(0.0, "a refresh rate in Hz");

use std::path::PathBuf;

use crate::experiment::definition::DefinitionError;
use crate::experiment::session::SessionError;
use crate::experiment::trial::ScreenTooSmall;

/// Why a session could not be presented.
#[derive(Debug, thiserror::Error)]
pub enum PresentError {
    /// The experiment file or its stimulus set could not be read.
    #[error(transparent)]
    Definition(#[from] DefinitionError),
    /// A stimulus image could not be read.
    #[error("reading stimulus {path}: {source}")]
    ImageIo {
        /// The image file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A stimulus image is not the one the manifest lists.
    #[error("stimulus {path} does not match the manifest: SHA-256 is {found}, the manifest says {expected}; regenerate the set or restore the file")]
    ImageChanged {
        /// The image file.
        path: PathBuf,
        /// SHA-256 in the manifest.
        expected: String,
        /// SHA-256 of the file.
        found: String,
    },
    /// A stimulus image is not an 8-bit grey PNG of the manifest's size.
    #[error("stimulus {path}: {message}")]
    ImageFormat {
        /// The image file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
    /// The experiment shows target previews and the set lacks one.
    #[error(transparent)]
    MissingPreview(#[from] crate::stimuli::set::MissingPreview),
    /// The experiment's `[preview] image` cannot be read, or changed since
    /// the experiment was read.
    #[error("target preview image: {0}")]
    PreviewImage(#[from] crate::experiment::definition::PreviewImageError),
    /// There is no display to open a window on.
    #[error("no display: {0} (is DISPLAY set and the X server running?)")]
    NoDisplay(String),
    /// `--monitor` names a monitor that does not exist.
    #[error("there is no monitor {index}; the monitors are: {available}")]
    NoSuchMonitor {
        /// The index asked for.
        index: usize,
        /// The monitors found, numbered.
        available: String,
    },
    /// The window could not be created or made fullscreen.
    #[error("window: {0}")]
    Window(String),
    /// No GPU adapter (or software renderer) can draw to the window.
    #[error("no usable GPU adapter: {0} (for a software renderer install mesa-vulkan-drivers)")]
    NoAdapter(String),
    /// The GPU device was lost or failed mid-session.
    #[error("GPU: {0}")]
    Gpu(String),
    /// The screen is too small for the stimuli at native size.
    #[error(transparent)]
    ScreenTooSmall(#[from] ScreenTooSmall),
    /// The session files could not be created or written.
    #[error(transparent)]
    Session(#[from] SessionError),
    /// The subject id or its number is another subject's.
    #[error(transparent)]
    Subject(#[from] crate::experiment::subjects::SubjectsError),
    /// The participant fields could not be had (the session stays
    /// resumable; the fields are asked again).
    #[error("participant information: {0}")]
    Participant(String),
    /// The window was closed before the session ended; it can be resumed.
    #[error("the window was closed mid-session after {trials} trials of this run (recorded in {}); the session can be resumed with: {resume}", csv.display())]
    ClosedMidSession {
        /// Trials recorded in this run.
        trials: usize,
        /// The session's trial CSV.
        csv: PathBuf,
        /// The command that resumes it.
        resume: String,
    },
}

impl From<crate::experiment::open::OpenError> for PresentError {
    fn from(e: crate::experiment::open::OpenError) -> PresentError {
        use crate::experiment::open::OpenError;
        match e {
            OpenError::Screen(e) => PresentError::ScreenTooSmall(e),
            OpenError::Session(e) => PresentError::Session(e),
            OpenError::Subject(e) => PresentError::Subject(e),
        }
    }
}
