//! The experiment file: a TOML definition of one visual-search experiment.
//!
//! An experiment file names the stimulus set, how conditions are assigned to
//! layouts, the seed, the display, calibration and trial settings, the
//! instructions and where session data goes. Unknown keys are rejected with
//! their line, so a misspelt setting never silently falls back to a default.
//! Relative paths are relative to the folder that holds the experiment file.
//!
//! ```
//! use texsearch::experiment::definition::Experiment;
//! let experiment = Experiment::from_toml_str(
//!     "name = \"demo\"\nstimulus_set = \"sets/demo\"\nseed = 7\n",
//!     "experiments/demo.toml".as_ref(),
//! )?;
//! assert_eq!(experiment.data_dir(), std::path::Path::new("experiments/demo/data"));
//! # Ok::<(), texsearch::experiment::definition::DefinitionError>(())
//! ```
//!
//! This module only reads and checks the file; [`super::schedule`] turns it
//! into trials and [`super::trial`] runs them.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use super::texts::TextSettings;
use crate::stimuli::manifest::{ManifestError, MANIFEST_FILE};
use crate::stimuli::set::SetError;
pub use crate::stimuli::set::StimulusSet;

/// The experiment every command uses when none is named.
pub const DEFAULT_EXPERIMENT: &str = "experiments/texture-search.toml";

/// One experiment, as written in its TOML file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Definition {
    /// Name of the experiment: letters, digits, `-` and `_`. It names the
    /// default data folder and, without its `-`/`_`, the BIDS task label.
    pub name: String,
    /// Folder of the stimulus set (with its `manifest.json`).
    pub stimulus_set: PathBuf,
    /// How conditions are assigned to layouts.
    #[serde(default)]
    pub assignment: Assignment,
    /// The seed every random choice of every session derives from.
    pub seed: u64,
    /// Layout ids to use, in this order before shuffling; all of the set's
    /// layouts when absent.
    #[serde(default)]
    pub layouts: Option<Vec<String>>,
    /// Session data folder; `<name>/data` beside the experiment file when absent.
    #[serde(default)]
    pub data: Option<PathBuf>,
    /// How stimuli are drawn.
    #[serde(default)]
    pub display: DisplaySettings,
    /// The calibration screen before every stimulus.
    #[serde(default)]
    pub calibration: CalibrationSettings,
    /// Timeout, response policy and hit testing.
    #[serde(default)]
    pub trial: TrialSettings,
    /// The instruction screen.
    #[serde(default)]
    pub instructions: Instructions,
    /// The consent page shown first, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub consent: Option<ConsentSettings>,
    /// The target preview.
    #[serde(default)]
    pub preview: PreviewSettings,
    /// Practice trials before the main trials.
    #[serde(default)]
    pub practice: PracticeSettings,
    /// Breaks between main trials.
    #[serde(default)]
    pub breaks: BreakSettings,
    /// What is asked about the participant before the window opens.
    #[serde(default)]
    pub participant: ParticipantSettings,
    /// What the BIDS export writes into `dataset_description.json`.
    #[serde(default)]
    pub dataset: DatasetSettings,
    /// Running the experiment in a web browser (`texsearch serve`).
    #[serde(default)]
    pub online: OnlineSettings,
    /// The words of the pages around the trials (English when absent).
    #[serde(default, skip_serializing_if = "TextSettings::is_default")]
    pub texts: TextSettings,
}

/// `[consent]`: a consent page the participant agrees to (A) or declines
/// (D) before anything else is shown.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConsentSettings {
    /// The consent text (plain text or Markdown; paragraphs separated by
    /// blank lines), relative to the experiment file.
    pub text_file: PathBuf,
}

/// When the target preview is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PreviewShow {
    /// Once, after the instructions (one image for the whole session).
    #[default]
    Once,
    /// Before every trial's calibration dot, the trial's own target.
    EveryTrial,
    /// Never.
    None,
}

/// `[preview]`: the screen that shows the subject what to look for.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PreviewSettings {
    /// `once`, `every-trial` or `none`.
    pub show: PreviewShow,
    /// With `once`: the layout whose target is shown; the first trial's
    /// layout (practice included) when absent.
    pub layout: Option<String>,
    /// With `once`, instead of a layout's target: an image file of the
    /// experiment's own (relative to the experiment file), shown in grey
    /// levels like the stimuli.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub image: Option<PathBuf>,
    /// The line of text under the target.
    pub text: Option<String>,
}

/// Largest experiment file read, bytes (a long consent text belongs in its
/// own file).
pub const MAX_EXPERIMENT_FILE_BYTES: u64 = 1 << 20;

/// The preview screen's text when the experiment gives none.
pub const DEFAULT_PREVIEW_TEXT: &str =
    "This is the target. Find it in the picture and click on it.\n\nClick or press space to go on.";

/// `[practice]`: trials before the main trials, recorded with `practice = 1`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PracticeSettings {
    /// Practice layouts, in this order. They may not be main-trial layouts.
    pub layouts: Vec<String>,
    /// Or: this many layouts drawn (with the experiment seed) from the set's
    /// layouts that the main trials do not use.
    pub count: usize,
    /// The practice trials' conditions, used in turn; each must be one of
    /// the stimulus set's. When the file gives none: `[Original]`, or the
    /// set's first condition if it has no `Original`
    /// ([`Experiment::practice_conditions`]).
    pub conditions: Vec<crate::condition::Condition>,
    /// After each practice trial, say how it went ("Found in 2.1 s").
    pub feedback: bool,
    /// Whether the file gave `conditions` (else they are the default).
    #[serde(skip)]
    pub(crate) conditions_given: bool,
}

impl Default for PracticeSettings {
    fn default() -> Self {
        PracticeSettings {
            layouts: Vec::new(),
            count: 0,
            conditions: vec![crate::condition::Condition::ORIGINAL],
            feedback: true,
            conditions_given: false,
        }
    }
}

/// `[breaks]`: a break screen after every `every_trials` main trials.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BreakSettings {
    /// Main trials between breaks; 0: no breaks.
    pub every_trials: usize,
    /// The break lasts at least this long before it can be ended.
    pub min_s: f64,
}

/// The kind of a participant field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FieldKind {
    /// A whole number, within `min`..=`max` when given.
    Integer,
    /// A number, within `min`..=`max` when given.
    Number,
    /// One of `levels`.
    Choice,
    /// Free text (one line, at most 200 characters).
    Text,
}

/// One participant field, e.g. age.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticipantField {
    /// Column name in participants.tsv: lower-case letters, digits, `_`.
    pub name: String,
    /// What kind of value.
    pub kind: FieldKind,
    /// Smallest value (integer, number).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<f64>,
    /// Largest value (integer, number).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<f64>,
    /// The allowed values (choice).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub levels: Vec<String>,
    /// Whether a value must be given.
    #[serde(default)]
    pub required: bool,
    /// What it is, for the prompt and participants.json.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Its unit, for participants.json (e.g. `year`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub units: Option<String>,
}

/// `[participant]`: the fields asked before the window opens.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ParticipantSettings {
    /// The fields, in the order asked.
    pub fields: Vec<ParticipantField>,
}

/// `[dataset]`: the BIDS dataset description.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DatasetSettings {
    /// Dataset name; `texsearch visual search: <name>` when absent.
    pub name: Option<String>,
    /// Authors, as they should be cited.
    pub authors: Vec<String>,
    /// The licence of the data, e.g. `CC0`.
    pub licence: Option<String>,
}

/// Settings of online sessions (`texsearch serve`, docs/online.md).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OnlineSettings {
    /// Query parameters of the study link recorded for each participant, in
    /// addition to `PROLIFIC_PID`, `STUDY_ID` and `SESSION_ID`.
    pub id_params: Vec<String>,
    /// Recruitment parameters are always recorded as SHA-256 hashes; `true`
    /// says so again, `false` (values in clear) is refused. Sessions of
    /// older versions record what they were run with.
    pub hash_id_params: Option<bool>,
    /// Where a participant is sent after the last trial (e.g. Prolific's
    /// completion link); none: the end screen stays. Only a complete
    /// session is sent there.
    pub completion_url: Option<String>,
    /// Where a participant who declines consent, or stops the study from
    /// its pause page, is sent (e.g. a Prolific completion code for
    /// returns); none: a page says what happened.
    pub decline_url: Option<String>,
    /// Where a participant whose screen is too small for the stimuli is
    /// sent (e.g. a Prolific screen-out code); none: a page says what
    /// happened.
    pub screen_out_url: Option<String>,
    /// Whether the open enrolment link (`/join`) assigns subject numbers;
    /// without it only per-participant links work.
    pub open_enrolment: bool,
}

/// The longest outcome link accepted (`completion_url`, `decline_url`,
/// `screen_out_url`).
pub const MAX_URL_CHARS: usize = 2048;

/// Whether `url` may be an outcome link: http(s), bounded, one line.
fn is_outcome_url(url: &str) -> bool {
    (url.starts_with("https://") || url.starts_with("http://"))
        && url.chars().count() <= MAX_URL_CHARS
        && !url.chars().any(|c| c.is_control() || c.is_whitespace())
}

/// How an online participant's visit ended, for the link they are sent to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnlineOutcome {
    /// Every trial recorded.
    Complete,
    /// Consent declined, or the study stopped from its pause page.
    Declined,
    /// The screen is too small for the stimuli.
    ScreenedOut,
}

impl OnlineSettings {
    /// The link a participant whose visit ended `outcome` is sent to: the
    /// completion link only for a complete session, each other outcome its
    /// own link, or none (the page then says what happened).
    #[must_use]
    pub fn outcome_url(&self, outcome: OnlineOutcome) -> Option<&str> {
        match outcome {
            OnlineOutcome::Complete => self.completion_url.as_deref(),
            OnlineOutcome::Declined => self.decline_url.as_deref(),
            OnlineOutcome::ScreenedOut => self.screen_out_url.as_deref(),
        }
    }
}

/// How conditions are assigned to a subject's layouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Assignment {
    /// Rotate conditions over layouts with the subject number, so that every
    /// subject sees each condition equally often and every 5 consecutive
    /// subjects together see every layout in every condition once.
    #[default]
    LatinSquare,
    /// As in Su (2005) §5.1.2: each layout's condition drawn uniformly at
    /// random for each subject.
    Random,
}

impl Assignment {
    /// The name used in the experiment file and the session sidecar.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Assignment::LatinSquare => "latin-square",
            Assignment::Random => "random",
        }
    }
}

/// How the stimulus is put on the screen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DisplaySettings {
    /// Grey level (0–255) of everything around the stimulus and of the
    /// calibration and pause screens.
    pub background_grey: u8,
    /// Native 1:1 pixels, or scaled to fit a smaller screen.
    pub scaling: Scaling,
}

impl DisplaySettings {
    /// The grey of text and of the calibration dot: black on a light
    /// background, white on a dark one.
    #[must_use]
    pub fn ink_grey(&self) -> u8 {
        if self.background_grey >= 128 {
            0
        } else {
            255
        }
    }
}

impl Default for DisplaySettings {
    fn default() -> Self {
        DisplaySettings {
            background_grey: 128,
            scaling: Scaling::Native,
        }
    }
}

/// How a stimulus is mapped to screen pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scaling {
    /// One stimulus pixel per screen pixel, centred; a screen too small for
    /// the stimulus is an error.
    #[default]
    Native,
    /// Centred, scaled down (never up) to fit the screen, aspect kept.
    Fit,
}

/// The calibration screen: a dot at the screen centre that must be clicked
/// before each stimulus (Su 2005 §5.1.2), so every search starts there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationSettings {
    /// Radius of the dot in screen pixels.
    pub dot_radius_px: f64,
    /// A click at most this far from the screen centre (screen pixels) advances.
    pub click_tolerance_px: f64,
    /// Move the cursor to the centre when the calibration screen appears.
    pub warp_cursor: bool,
}

impl Default for CalibrationSettings {
    fn default() -> Self {
        CalibrationSettings {
            dot_radius_px: 8.0,
            click_tolerance_px: 16.0,
            warp_cursor: false,
        }
    }
}

/// What ends a trial and what counts as a hit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrialSettings {
    /// Seconds after stimulus onset at which an unanswered trial ends with `hit = 0`.
    pub timeout_s: f64,
    /// Which click ends a trial.
    pub response: ResponsePolicy,
    /// A click this far outside the target outline (stimulus pixels) still hits.
    pub hit_margin_px: f64,
}

impl Default for TrialSettings {
    fn default() -> Self {
        TrialSettings {
            timeout_s: 60.0,
            response: ResponsePolicy::UntilHit,
            hit_margin_px: 8.0,
        }
    }
}

/// Which click ends a trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ResponsePolicy {
    /// As in the thesis: the trial ends when the target is clicked; clicks
    /// elsewhere are counted as misclicks and logged.
    #[default]
    UntilHit,
    /// Any click ends the trial; `hit` says whether it was on the target.
    FirstClick,
}

impl ResponsePolicy {
    /// The name used in the experiment file.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            ResponsePolicy::UntilHit => "until-hit",
            ResponsePolicy::FirstClick => "first-click",
        }
    }
}

/// The instruction screen shown at the start of every session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Instructions {
    /// The text, paragraphs separated by blank lines.
    pub text: String,
}

impl Default for Instructions {
    fn default() -> Self {
        Instructions {
            text:
                "Find the target object in each picture and click on it as quickly as you can.\n\n\
                   Before each picture, click the dot in the centre of the screen.\n\n\
                   Click or press space to start."
                    .to_string(),
        }
    }
}

/// An experiment definition together with the file it was read from.
#[derive(Debug, Clone, PartialEq)]
pub struct Experiment {
    /// The experiment file's path as given.
    pub path: PathBuf,
    /// SHA-256 of the experiment file's bytes, lower-case hex.
    pub sha256: String,
    /// What the file says.
    pub definition: Definition,
    /// The consent text, read from `[consent] text_file`.
    pub consent_text: Option<String>,
    /// The image `[preview] image` names, checked and hashed when the
    /// experiment was read.
    pub preview_image: Option<PreviewImage>,
}

/// The experiment's own target preview image (`[preview] image`): where it
/// is and what it was when the experiment was read. Whoever shows it reads
/// it again with [`PreviewImage::read_grey`], which refuses a file changed
/// since.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PreviewImage {
    /// The path as the experiment file writes it.
    pub file: PathBuf,
    /// The path from the working folder (the experiment file's folder joined).
    pub path: PathBuf,
    /// SHA-256 of the file's bytes when the experiment was read, lower-case hex.
    pub sha256: String,
    /// Width, pixels, upright (after its EXIF orientation).
    pub width_px: u32,
    /// Height, pixels, upright.
    pub height_px: u32,
}

/// Largest `[preview] image` file, bytes: room for a 64-megapixel
/// photograph as a JPEG or an 8-bit grey PNG.
pub const MAX_PREVIEW_IMAGE_BYTES: u64 = 128 << 20;

/// Why a preview image could not be read, or is no longer the one read
/// when the experiment was loaded.
#[derive(Debug, thiserror::Error)]
pub enum PreviewImageError {
    /// The file could not be read, is too large, or is not an image.
    #[error("{path}: {message}")]
    Read {
        /// The image file.
        path: PathBuf,
        /// What went wrong and what was expected.
        message: String,
    },
    /// Its bytes differ from those hashed when the experiment was read.
    #[error("{path} changed since the experiment was read (SHA-256 was {expected}, is {found}); restart with the image the experiment was checked with")]
    Changed {
        /// The image file.
        path: PathBuf,
        /// SHA-256 when the experiment was read.
        expected: String,
        /// SHA-256 now.
        found: String,
    },
}

/// What [`PreviewImage`] expects of a file, for error messages.
fn preview_image_expectation() -> String {
    let limits = crate::imageio::ReadLimits::default();
    format!(
        "expected a readable image file (PNG, JPEG, …) of at most {MAX_PREVIEW_IMAGE_BYTES} bytes, \
         {:.0} megapixels and {} pixels a side",
        limits.max_pixels as f64 / 1e6,
        limits.max_side_px
    )
}

/// The bytes of `path`, at most [`MAX_PREVIEW_IMAGE_BYTES`] of them.
fn read_preview_bytes(path: &Path) -> Result<Vec<u8>, PreviewImageError> {
    let read_error = |message: String| PreviewImageError::Read {
        path: path.to_path_buf(),
        message: format!("{message}; {}", preview_image_expectation()),
    };
    crate::bounded::read_file(path, MAX_PREVIEW_IMAGE_BYTES).map_err(read_error)
}

/// `bytes`, the content of the preview image `path`, decoded as
/// [`crate::imageio::read_luma`] decodes photographs.
fn decode_preview(path: &Path, bytes: &[u8]) -> Result<crate::texture::Plane, PreviewImageError> {
    use crate::imageio::ImageIoError;
    crate::imageio::decode_luma(path, bytes, &crate::imageio::ReadLimits::default()).map_err(|e| {
        PreviewImageError::Read {
            path: path.to_path_buf(),
            message: match e {
                ImageIoError::Read { message, .. } => format!(
                    "not a readable image ({message}); {}",
                    preview_image_expectation()
                ),
                ImageIoError::TooLarge {
                    width_px,
                    height_px,
                    ..
                } => format!(
                    "{width_px}×{height_px} pixels is too large; {}",
                    preview_image_expectation()
                ),
                other => other.to_string(),
            },
        }
    })
}

impl PreviewImage {
    /// Reads the image `file` names (relative to `base_dir`) once, at most
    /// [`MAX_PREVIEW_IMAGE_BYTES`] of it, then hashes and decodes those
    /// bytes with the bounds [`crate::imageio::read_luma`] applies to
    /// photographs.
    ///
    /// # Errors
    /// [`PreviewImageError::Read`] for a missing, too large or undecodable
    /// file.
    pub fn load(base_dir: &Path, file: &Path) -> Result<PreviewImage, PreviewImageError> {
        let path = base_dir.join(file);
        let bytes = read_preview_bytes(&path)?;
        let plane = decode_preview(&path, &bytes)?;
        let (w, h) = plane.size();
        Ok(PreviewImage {
            file: file.to_path_buf(),
            sha256: crate::provenance::sha256_hex(&bytes),
            path,
            // read_luma admits at most MAX_MAX_SIDE_PX a side, so these fit.
            width_px: u32::try_from(w).unwrap_or(u32::MAX),
            height_px: u32::try_from(h).unwrap_or(u32::MAX),
        })
    }

    /// The image's grey levels (Rec. 709 luma, 0–255, upright), read now
    /// and checked to be the file hashed when the experiment was read: the
    /// bytes decoded are the bytes hashed, so a file replaced meanwhile is
    /// refused, not shown.
    ///
    /// # Errors
    /// [`PreviewImageError::Changed`] if the file's bytes differ;
    /// [`PreviewImageError::Read`] if it can no longer be read.
    pub fn read_grey(&self) -> Result<crate::texture::Plane, PreviewImageError> {
        let bytes = self.verify()?;
        decode_preview(&self.path, &bytes)
    }

    /// The image as 8-bit grey pixels (row-major): [`PreviewImage::read_grey`] rounded.
    ///
    /// # Errors
    /// As [`PreviewImage::read_grey`].
    pub fn read_grey_u8(&self) -> Result<(u32, u32, Vec<u8>), PreviewImageError> {
        let plane = self.read_grey()?;
        let (w, h) = plane.size();
        let pixels = plane
            .data()
            .iter()
            .map(|&v| v.round().clamp(0.0, 255.0) as u8)
            .collect();
        Ok((
            u32::try_from(w).unwrap_or(u32::MAX),
            u32::try_from(h).unwrap_or(u32::MAX),
            pixels,
        ))
    }

    /// Checks that the file's bytes are still the ones hashed when the
    /// experiment was read; returns them.
    ///
    /// # Errors
    /// [`PreviewImageError::Changed`] or [`PreviewImageError::Read`].
    pub fn verify(&self) -> Result<Vec<u8>, PreviewImageError> {
        let bytes = read_preview_bytes(&self.path)?;
        let found = crate::provenance::sha256_hex(&bytes);
        if found != self.sha256 {
            return Err(PreviewImageError::Changed {
                path: self.path.clone(),
                expected: self.sha256.clone(),
                found,
            });
        }
        Ok(bytes)
    }
}

/// Why an experiment could not be read or its stimulus set not loaded.
#[derive(Debug, thiserror::Error)]
pub enum DefinitionError {
    /// The experiment file could not be read.
    #[error("reading {path}: {source}")]
    Io {
        /// The experiment file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file is not valid TOML or not a valid experiment.
    #[error("{path}: line {line}, column {column}: {message}")]
    Parse {
        /// The experiment file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What was wrong and what was expected.
        message: String,
    },
    /// The file parses but a value is not allowed.
    #[error("{path}: {key}: {message}")]
    Invalid {
        /// The experiment file.
        path: PathBuf,
        /// The offending key, e.g. `trial.timeout_s`.
        key: &'static str,
        /// What was expected.
        message: String,
    },
    /// The stimulus set folder has no manifest: it has not been generated yet.
    #[error(
        "{}: stimulus_set: {} has no {MANIFEST_FILE} (no stimulus set there); make one with \
         `texsearch generate LAYOUTS --out {}`, or write stimulus_set = \"{BUILTIN_STIMULUS_SET}\" \
         for the built-in scenes",
        experiment.display(), dir.display(), dir.display()
    )]
    StimulusSetMissing {
        /// The experiment file.
        experiment: PathBuf,
        /// The stimulus set folder.
        dir: PathBuf,
    },
    /// The stimulus set's manifest could not be read.
    #[error(transparent)]
    Manifest(#[from] ManifestError),
    /// The experiment names a layout the stimulus set lacks, or the set lacks
    /// an image of a layout in some condition.
    #[error("{path}: {message}")]
    StimulusSetMismatch {
        /// The experiment file.
        path: PathBuf,
        /// What is missing.
        message: String,
    },
}

impl Experiment {
    /// Reads and checks the experiment file at `path`.
    pub fn read(path: &Path) -> Result<Experiment, DefinitionError> {
        let bytes = crate::bounded::read(path, MAX_EXPERIMENT_FILE_BYTES).map_err(|source| {
            DefinitionError::Io {
                path: path.to_path_buf(),
                source,
            }
        })?;
        let text = String::from_utf8(bytes).map_err(|e| DefinitionError::Parse {
            path: path.to_path_buf(),
            line: 1,
            column: 1,
            message: format!("not UTF-8 text: {e}"),
        })?;
        Experiment::from_toml_str(&text, path)
    }

    /// Parses and checks experiment text as if read from `path` (which
    /// anchors relative paths and names the file in errors).
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Experiment, DefinitionError> {
        let definition: Definition = toml::from_str(text).map_err(|e| {
            let (line, column) = e
                .span()
                .map_or((1, 1), |span| line_column(text, span.start));
            DefinitionError::Parse {
                path: path.to_path_buf(),
                line,
                column,
                message: e.message().trim_end().to_string(),
            }
        })?;
        let mut definition = definition;
        definition.practice.conditions_given = toml::from_str::<toml::Table>(text)
            .ok()
            .and_then(|t| t.get("practice")?.get("conditions").cloned())
            .is_some();
        let mut experiment = Experiment {
            path: path.to_path_buf(),
            sha256: crate::provenance::sha256_hex(text.as_bytes()),
            definition,
            consent_text: None,
            preview_image: None,
        };
        experiment.check()?;
        if let Some(file) = &experiment.definition.preview.image {
            let image = PreviewImage::load(experiment.base_dir(), file).map_err(|e| {
                DefinitionError::Invalid {
                    path: experiment.path.clone(),
                    key: "preview.image",
                    message: e.to_string(),
                }
            })?;
            experiment.preview_image = Some(image);
        }
        if let Some(consent) = &experiment.definition.consent {
            let file = experiment.base_dir().join(&consent.text_file);
            let text = crate::bounded::read_text(&file, MAX_CONSENT_BYTES).map_err(|message| {
                DefinitionError::Invalid {
                    path: experiment.path.clone(),
                    key: "consent.text_file",
                    message: format!("{}: {message}", file.display()),
                }
            })?;
            if text.trim().is_empty() {
                return Err(DefinitionError::Invalid {
                    path: experiment.path.clone(),
                    key: "consent.text_file",
                    message: format!("{} is empty", file.display()),
                });
            }
            experiment.consent_text = Some(text);
        }
        Ok(experiment)
    }

    fn check(&self) -> Result<(), DefinitionError> {
        let d = &self.definition;
        let invalid = |key, message: String| DefinitionError::Invalid {
            path: self.path.clone(),
            key,
            message,
        };
        if d.name.is_empty()
            || !d
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(invalid(
                "name",
                format!("{:?}: expected letters, digits, '-' or '_'", d.name),
            ));
        }
        if !d.name.chars().any(|c| c.is_ascii_alphanumeric()) {
            return Err(invalid(
                "name",
                "expected at least one letter or digit".into(),
            ));
        }
        if let Some(layouts) = &d.layouts {
            if layouts.is_empty() {
                return Err(invalid("layouts", "expected at least one layout id".into()));
            }
            let mut seen = std::collections::BTreeSet::new();
            if let Some(twice) = layouts.iter().find(|l| !seen.insert(l.as_str())) {
                return Err(invalid(
                    "layouts",
                    format!("layout {twice:?} is listed twice; no subject may see a layout twice"),
                ));
            }
        }
        // Finite ranges: a huge value would pass every comparison and turn
        // into inf or NaN in the data.
        let positive = |v: f64, max: f64| v > 0.0 && v <= max;
        let non_negative = |v: f64, max: f64| (0.0..=max).contains(&v);
        if !positive(d.trial.timeout_s, MAX_TIMEOUT_S) {
            return Err(invalid(
                "trial.timeout_s",
                format!(
                    "{}: expected a number of seconds above 0 and at most {MAX_TIMEOUT_S}",
                    d.trial.timeout_s
                ),
            ));
        }
        if !non_negative(d.trial.hit_margin_px, MAX_GEOMETRY_PX) {
            return Err(invalid(
                "trial.hit_margin_px",
                format!(
                    "{}: expected pixels from 0 to {MAX_GEOMETRY_PX}",
                    d.trial.hit_margin_px
                ),
            ));
        }
        if !positive(d.calibration.dot_radius_px, MAX_GEOMETRY_PX) {
            return Err(invalid(
                "calibration.dot_radius_px",
                format!(
                    "{}: expected pixels above 0 and at most {MAX_GEOMETRY_PX}",
                    d.calibration.dot_radius_px
                ),
            ));
        }
        if !non_negative(d.calibration.click_tolerance_px, MAX_GEOMETRY_PX) {
            return Err(invalid(
                "calibration.click_tolerance_px",
                format!(
                    "{}: expected pixels from 0 to {MAX_GEOMETRY_PX}",
                    d.calibration.click_tolerance_px
                ),
            ));
        }
        let o = &d.online;
        if let Some(bad) = o.id_params.iter().find(|p| {
            p.is_empty()
                || p.len() > 64
                || !p.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        }) {
            return Err(invalid(
                "online.id_params",
                format!("{bad:?}: expected 1 to 64 letters, digits or '_'"),
            ));
        }
        if o.hash_id_params == Some(false) {
            return Err(invalid(
                "online.hash_id_params",
                "false: recruitment ids are only ever stored as SHA-256 hashes; remove the key"
                    .into(),
            ));
        }
        for (key, url) in [
            ("online.completion_url", &o.completion_url),
            ("online.decline_url", &o.decline_url),
            ("online.screen_out_url", &o.screen_out_url),
        ] {
            if let Some(url) = url.as_deref().filter(|u| !is_outcome_url(u)) {
                return Err(invalid(
                    key,
                    format!(
                        "{url:?}: expected an http:// or https:// URL of at most {MAX_URL_CHARS} characters"
                    ),
                ));
            }
        }
        self.check_practice_and_breaks()?;
        super::texts::check_texts(&d.texts, d.preview.text.as_deref())
            .map_err(|(key, message)| invalid(key, message))?;
        super::participant::check_fields(&d.participant.fields)
            .map_err(|(key, message)| invalid(key, message))
    }

    fn check_practice_and_breaks(&self) -> Result<(), DefinitionError> {
        let d = &self.definition;
        let invalid = |key, message: String| DefinitionError::Invalid {
            path: self.path.clone(),
            key,
            message,
        };
        let p = &d.practice;
        if !p.layouts.is_empty() && p.count != 0 {
            return Err(invalid(
                "practice.count",
                "give practice.layouts or practice.count, not both".into(),
            ));
        }
        if p.count > MAX_PRACTICE_TRIALS || p.layouts.len() > MAX_PRACTICE_TRIALS {
            return Err(invalid(
                "practice.layouts",
                format!("at most {MAX_PRACTICE_TRIALS} practice trials"),
            ));
        }
        let mut seen = std::collections::BTreeSet::new();
        if let Some(twice) = p.layouts.iter().find(|l| !seen.insert(l.as_str())) {
            return Err(invalid(
                "practice.layouts",
                format!("layout {twice:?} is listed twice"),
            ));
        }
        if let Some(main) = &d.layouts {
            if let Some(both) = p.layouts.iter().find(|l| main.contains(l)) {
                return Err(invalid(
                    "practice.layouts",
                    format!("layout {both:?} is also a main-trial layout; no subject may see a layout twice"),
                ));
            }
        }
        if p.conditions.is_empty() {
            return Err(invalid(
                "practice.conditions",
                "expected at least one condition".into(),
            ));
        }
        let b = &d.breaks;
        if !(b.min_s.is_finite() && (0.0..=3600.0).contains(&b.min_s)) {
            return Err(invalid(
                "breaks.min_s",
                format!("{}: expected seconds from 0 to 3600", b.min_s),
            ));
        }
        if d.preview.show != PreviewShow::Once && d.preview.layout.is_some() {
            return Err(invalid(
                "preview.layout",
                "only with preview.show = \"once\"".into(),
            ));
        }
        if let Some(image) = &d.preview.image {
            if d.preview.show != PreviewShow::Once {
                return Err(invalid(
                    "preview.image",
                    "only with preview.show = \"once\" (every-trial previews show each trial's own target)".into(),
                ));
            }
            if d.preview.layout.is_some() {
                return Err(invalid(
                    "preview.image",
                    "give preview.image or preview.layout, not both".into(),
                ));
            }
            if image.as_os_str().is_empty() {
                return Err(invalid(
                    "preview.image",
                    "expected the path of an image file".into(),
                ));
            }
        }
        if let Some(a) = d.dataset.authors.iter().find(|a| a.trim().is_empty()) {
            return Err(invalid(
                "dataset.authors",
                format!("{a:?}: expected a name"),
            ));
        }
        Ok(())
    }

    /// The folder holding the experiment file; relative paths start here.
    #[must_use]
    pub fn base_dir(&self) -> &Path {
        self.path.parent().unwrap_or(Path::new(""))
    }

    /// The stimulus set folder: `stimulus_set` relative to the experiment
    /// file, or for `stimulus_set = "builtin"` the experiment's own
    /// `<name>/stimuli` beside its data folder.
    #[must_use]
    pub fn stimulus_dir(&self) -> PathBuf {
        if self.definition.stimulus_set == Path::new(BUILTIN_STIMULUS_SET) {
            self.base_dir().join(&self.definition.name).join("stimuli")
        } else {
            self.base_dir().join(&self.definition.stimulus_set)
        }
    }

    /// Whether a missing stimulus set is to be made from the built-in
    /// scenes: only when the experiment asks for them (`stimulus_set =
    /// "builtin"`) or names the shipped default set's folder
    /// (`…/stimuli/sets/default`, so the quick start works on a fresh
    /// checkout). Any other missing folder is an error, never a silent
    /// substitute: a mistyped path must not run subjects on other pictures.
    #[must_use]
    pub fn uses_builtin_stimuli(&self) -> bool {
        let set = &self.definition.stimulus_set;
        set == Path::new(BUILTIN_STIMULUS_SET)
            || set.ends_with(crate::stimuli::generate::DEFAULT_SET_DIR)
    }

    /// The stimulus set's `manifest.json`.
    #[must_use]
    pub fn manifest_path(&self) -> PathBuf {
        self.stimulus_dir().join(MANIFEST_FILE)
    }

    /// The session data folder: `data` if given, else `<name>/data` beside
    /// the experiment file.
    #[must_use]
    pub fn data_dir(&self) -> PathBuf {
        match &self.definition.data {
            Some(dir) => self.base_dir().join(dir),
            None => self.base_dir().join(&self.definition.name).join("data"),
        }
    }

    /// Reads the stimulus set's manifest and checks that it has every image
    /// the experiment needs. A set that has not been generated yet gives
    /// [`DefinitionError::StimulusSetMissing`], which the caller can act on.
    pub fn load_stimuli(&self) -> Result<StimulusSet, DefinitionError> {
        let mut set = StimulusSet::open(&self.stimulus_dir(), self.definition.layouts.as_deref())
            .map_err(|e| match e {
            SetError::Missing { dir } => DefinitionError::StimulusSetMissing {
                experiment: self.path.clone(),
                dir,
            },
            SetError::Manifest(e) => DefinitionError::Manifest(e),
            SetError::Incomplete { message, .. } => DefinitionError::StimulusSetMismatch {
                path: self.path.clone(),
                message,
            },
        })?;
        self.practice_conditions(&set.manifest.condition_set())?;
        // The main trials leave out the layouts drawn for practice.
        set.layouts = self.split_layouts(&set.manifest)?.0;
        if set.layouts.is_empty() {
            return Err(DefinitionError::StimulusSetMismatch {
                path: self.path.clone(),
                message: format!(
                    "stimulus set {} has no main-trial layouts",
                    set.dir.display()
                ),
            });
        }
        Ok(set)
    }
}

/// The largest value of a geometry key (pixels): the largest stimulus side.
pub const MAX_GEOMETRY_PX: f64 = 16_384.0;
/// The longest trial timeout, seconds.
pub const MAX_TIMEOUT_S: f64 = 3_600.0;

/// The `stimulus_set` that names the built-in scenes.
pub const BUILTIN_STIMULUS_SET: &str = "builtin";

/// At most this many practice trials.
pub const MAX_PRACTICE_TRIALS: usize = 50;
/// The consent text may be at most this long.
pub const MAX_CONSENT_BYTES: u64 = 256 * 1024;

impl Experiment {
    /// The practice trials' conditions on a stimulus set with the
    /// conditions `set`, used in turn: `[practice] conditions` as the file
    /// gives them, each checked to be one of the set's; when the file gives
    /// none, `Original`, or the set's first condition if it has no
    /// `Original`.
    ///
    /// # Errors
    /// [`DefinitionError::Invalid`] (key `practice.conditions`) naming a
    /// condition the set does not have, and the set's conditions.
    pub fn practice_conditions(
        &self,
        set: &crate::condition::ConditionSet,
    ) -> Result<Vec<crate::condition::Condition>, DefinitionError> {
        let p = &self.definition.practice;
        let conditions = set.conditions();
        if !p.conditions_given {
            let original = crate::condition::Condition::ORIGINAL;
            let first = if conditions.contains(&original) {
                original
            } else {
                conditions.first().copied().unwrap_or(original)
            };
            return Ok(vec![first]);
        }
        if let Some(missing) = p.conditions.iter().find(|c| !conditions.contains(c)) {
            let names: Vec<&str> = conditions.iter().map(|c| c.name()).collect();
            return Err(DefinitionError::Invalid {
                path: self.path.clone(),
                key: "practice.conditions",
                message: format!(
                    "the stimulus set has no condition {missing}; its conditions are {}",
                    names.join(", ")
                ),
            });
        }
        Ok(p.conditions.clone())
    }

    /// The main-trial layouts and the practice layouts of this experiment
    /// in the set `manifest` describes.
    ///
    /// Main: `layouts` if given, else every layout of the set that is not
    /// reserved for practice (the manifest's `practice` mark) nor drawn
    /// for it. Practice: `practice.layouts`, or `practice.count` layouts
    /// drawn with the experiment seed: from the set's practice layouts when
    /// it has any (the built-in set has two), else from the layouts the
    /// main trials do not use (from the whole set when `layouts` is absent;
    /// the main trials then use the rest).
    ///
    /// # Errors
    /// A practice layout the set lacks, or too few layouts to draw from.
    pub fn split_layouts(
        &self,
        manifest: &crate::stimuli::manifest::Manifest,
    ) -> Result<(Vec<String>, Vec<String>), DefinitionError> {
        let d = &self.definition;
        let all: Vec<String> = manifest.layout_ids().map(str::to_string).collect();
        let reserved: Vec<String> = manifest
            .layouts
            .iter()
            .filter(|l| l.practice)
            .map(|l| l.id.clone())
            .collect();
        let mismatch = |message: String| DefinitionError::StimulusSetMismatch {
            path: self.path.clone(),
            message,
        };
        let practice = if d.practice.layouts.is_empty() {
            let unused = |ids: &[String]| -> Vec<String> {
                match &d.layouts {
                    Some(main) => ids.iter().filter(|l| !main.contains(l)).cloned().collect(),
                    None => ids.to_vec(),
                }
            };
            let (pool, what) = if reserved.is_empty() {
                (unused(&all), "layouts the main trials do not use")
            } else {
                (unused(&reserved), "layouts reserved for practice")
            };
            if pool.len() < d.practice.count {
                return Err(mismatch(format!(
                    "practice.count = {} but the stimulus set has only {} {what}; no subject may \
                     see a layout twice (ask for fewer, list them in practice.layouts, or \
                     generate more)",
                    d.practice.count,
                    pool.len()
                )));
            }
            // A seeded draw: the pool ordered by a hash of seed and id.
            let mut keyed: Vec<(String, String)> = pool
                .iter()
                .map(|l| {
                    let key = format!("texsearch/practice/v1|{}|{l}", d.seed);
                    (crate::provenance::sha256_hex(key.as_bytes()), l.clone())
                })
                .collect();
            keyed.sort();
            keyed
                .into_iter()
                .take(d.practice.count)
                .map(|(_, l)| l)
                .collect()
        } else {
            if let Some(missing) = d.practice.layouts.iter().find(|l| !all.contains(l)) {
                return Err(mismatch(format!(
                    "practice.layouts: the stimulus set has no layout {missing:?}"
                )));
            }
            d.practice.layouts.clone()
        };
        let main = match &d.layouts {
            Some(main) => main.clone(),
            None => all
                .into_iter()
                .filter(|l| !practice.contains(l) && !reserved.contains(l))
                .collect(),
        };
        Ok((main, practice))
    }
}

/// `text` without the characters a BIDS label may not hold.
#[must_use]
pub fn bids_label(text: &str) -> String {
    text.chars().filter(char::is_ascii_alphanumeric).collect()
}

/// 1-based line and column of byte `offset` in `text`.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Experiment, DefinitionError> {
        Experiment::from_toml_str(text, Path::new("experiments/x.toml"))
    }

    #[test]
    fn defaults_fill_everything_but_name_set_and_seed() {
        let e = parse("name = \"x\"\nstimulus_set = \"s\"\nseed = 3\n").unwrap();
        assert_eq!(e.definition.assignment, Assignment::LatinSquare);
        assert_eq!(e.definition.trial.response, ResponsePolicy::UntilHit);
        assert_eq!(e.data_dir(), Path::new("experiments/x/data"));
        assert_eq!(e.stimulus_dir(), Path::new("experiments/s"));
        assert_eq!(e.sha256.len(), 64);
    }

    /// A manifest of `ids`, those in `practice` marked as practice layouts.
    fn manifest_of(ids: &[&str], practice: &[&str]) -> crate::stimuli::manifest::Manifest {
        let layouts: Vec<String> = ids
            .iter()
            .map(|id| {
                format!(
                    r#"{{"id":"{id}","source":"builtin:{id}","seed":0,
                    "target":{{"polygon":[[1,1],[5,1],[5,5]],"bbox":{{"x0":1,"y0":1,"x1":5,"y1":5}}}},
                    "distractors":[],"transform":{{"scale":1,"offset_x_px":0,"offset_y_px":0}},
                    "parameters":{{}},"texture_contrast":{{}},"practice":{}}}"#,
                    practice.contains(id)
                )
            })
            .collect();
        let json = format!(
            r#"{{"generator":"t","width_px":64,"height_px":48,"seed":1,"layouts":[{}],"images":[]}}"#,
            layouts.join(",")
        );
        crate::stimuli::manifest::Manifest::parse(Path::new("m.json"), json.as_bytes()).unwrap()
    }

    #[test]
    fn practice_comes_from_the_sets_practice_layouts_which_are_never_main_trials() {
        let set = manifest_of(&["a", "b", "c", "p1", "p2"], &["p1", "p2"]);
        let head = "name = \"x\"\nstimulus_set = \"s\"\nseed = 3\n";
        let e = parse(&format!("{head}[practice]\ncount = 2\n")).unwrap();
        let (main, practice) = e.split_layouts(&set).unwrap();
        assert_eq!(main, ["a", "b", "c"]);
        let mut drawn = practice.clone();
        drawn.sort();
        assert_eq!(drawn, ["p1", "p2"]);
        // Without practice trials the reserved layouts are still not main.
        let e = parse(head).unwrap();
        assert_eq!(
            e.split_layouts(&set).unwrap(),
            (vec!["a".into(), "b".into(), "c".into()], vec![])
        );
        // More practice than the set reserves: refused, saying so.
        let e = parse(&format!("{head}[practice]\ncount = 3\n")).unwrap();
        let err = e.split_layouts(&set).unwrap_err().to_string();
        assert!(
            err.contains("only 2 layouts reserved for practice"),
            "{err}"
        );
        // A set without reserved layouts draws practice from the others.
        let plain = manifest_of(&["a", "b", "c"], &[]);
        let e = parse(&format!("{head}[practice]\ncount = 1\n")).unwrap();
        let (main, practice) = e.split_layouts(&plain).unwrap();
        assert_eq!((main.len(), practice.len()), (2, 1));
        assert!(!main.contains(&practice[0]));
    }

    #[test]
    fn only_the_built_in_set_is_made_when_missing() {
        let head = "name = \"x\"\nseed = 3\n";
        let with = |set: &str| parse(&format!("{head}stimulus_set = \"{set}\"\n")).unwrap();
        assert!(with("../stimuli/sets/default").uses_builtin_stimuli());
        assert!(with("builtin").uses_builtin_stimuli());
        assert_eq!(
            with("builtin").stimulus_dir(),
            Path::new("experiments/x/stimuli")
        );
        assert!(!with("../stimuli/sets/my-photos").uses_builtin_stimuli());
        assert!(!with("../stimuli/sets/default-2").uses_builtin_stimuli());
    }

    #[test]
    fn unknown_keys_are_rejected_with_their_line() {
        let text = "name = \"x\"\nstimulus_set = \"s\"\nseed = 3\n\n[trial]\ntimeout_s = 5\nhit_margn_px = 3\n";
        match parse(text).unwrap_err() {
            DefinitionError::Parse { line, message, .. } => {
                assert_eq!(line, 7, "{message}");
                assert!(message.contains("hit_margn_px"), "{message}");
            }
            other => panic!("expected a parse error, got {other}"),
        }
    }

    #[test]
    fn a_wrong_enum_value_names_the_line_and_the_choices() {
        let text = "name = \"x\"\nstimulus_set = \"s\"\nseed = 3\nassignment = \"balanced\"\n";
        let err = parse(text).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("line 4") && msg.contains("latin-square"),
            "{msg}"
        );
    }

    #[test]
    fn bad_values_are_rejected_with_their_key() {
        let text = "name = \"x\"\nstimulus_set = \"s\"\nseed = 3\n[trial]\ntimeout_s = 0\n";
        let msg = parse(text).unwrap_err().to_string();
        assert!(msg.contains("trial.timeout_s"), "{msg}");
        let text = "name = \"a b\"\nstimulus_set = \"s\"\nseed = 3\n";
        assert!(parse(text).unwrap_err().to_string().contains("name"));
        let text = "name = \"x\"\nstimulus_set = \"s\"\nseed = 3\nlayouts = [\"a\", \"a\"]\n";
        assert!(parse(text).unwrap_err().to_string().contains("twice"));
    }

    #[test]
    fn geometry_and_timeout_keys_have_finite_ranges() {
        let head = "name = \"x\"\nstimulus_set = \"s\"\nseed = 3\n";
        for (table, key, value) in [
            ("calibration", "click_tolerance_px", "1e308"),
            ("calibration", "dot_radius_px", "16385"),
            ("trial", "hit_margin_px", "1e9"),
            ("trial", "timeout_s", "1e300"),
            ("trial", "timeout_s", "nan"),
        ] {
            let text = format!("{head}[{table}]\n{key} = {value}\n");
            match parse(&text).unwrap_err() {
                DefinitionError::Invalid {
                    key: k, message, ..
                } => {
                    assert_eq!(k, format!("{table}.{key}"));
                    assert!(
                        message.contains("at most") || message.contains(" to "),
                        "{message}"
                    );
                }
                other => panic!("{key} = {value}: {other}"),
            }
        }
        let ok = format!("{head}[calibration]\nclick_tolerance_px = 16384\n");
        assert!(parse(&ok).is_ok());
    }

    #[test]
    fn a_consent_file_that_is_not_a_regular_file_is_refused() {
        // /proc/self/environ reports a length of 0 and would show the
        // server's environment; /dev/zero never ends.
        for file in ["/proc/self/environ", "/dev/zero"] {
            let text = format!(
                "name = \"x\"\nstimulus_set = \"s\"\nseed = 3\n[consent]\ntext_file = \"{file}\"\n"
            );
            match parse(&text).unwrap_err() {
                DefinitionError::Invalid { key, message, .. } => {
                    assert_eq!(key, "consent.text_file");
                    assert!(
                        message.contains("not a regular file")
                            || message.contains("not a file on disk"),
                        "{message}"
                    );
                }
                other => panic!("{file}: {other}"),
            }
        }
    }

    #[test]
    fn a_missing_stimulus_set_is_reported_as_such() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.toml");
        std::fs::write(
            &path,
            "name = \"x\"\nstimulus_set = \"nowhere\"\nseed = 3\n",
        )
        .unwrap();
        let e = Experiment::read(&path).unwrap();
        assert!(matches!(
            e.load_stimuli(),
            Err(DefinitionError::StimulusSetMissing { .. })
        ));
    }

    #[test]
    fn the_shipped_experiment_is_the_thesis_experiment() {
        let e = Experiment::from_toml_str(
            include_str!("../../experiments/texture-search.toml"),
            Path::new("experiments/texture-search.toml"),
        )
        .unwrap();
        let d = &e.definition;
        assert_eq!(d.name, "texture-search");
        assert_eq!(d.assignment, Assignment::LatinSquare);
        assert_eq!(d.trial.response, ResponsePolicy::UntilHit);
        assert_eq!(d.display.scaling, Scaling::Native);
        assert_eq!(e.data_dir(), Path::new("experiments/texture-search/data"));
        assert_eq!(
            e.stimulus_dir(),
            Path::new("experiments/../stimuli/sets/default")
        );
        assert!(d.instructions.text.contains("click"));
    }

    /// An experiment file in a fresh folder with `preview` as its
    /// `[preview]` table; `image` (if any) written beside it as `t.png`.
    fn with_preview(
        preview: &str,
        image: Option<&[u8]>,
    ) -> (tempfile::TempDir, Result<Experiment, DefinitionError>) {
        let dir = tempfile::tempdir().unwrap();
        if let Some(bytes) = image {
            std::fs::write(dir.path().join("t.png"), bytes).unwrap();
        }
        let path = dir.path().join("x.toml");
        std::fs::write(
            &path,
            format!("name = \"x\"\nstimulus_set = \"s\"\nseed = 3\n[preview]\n{preview}\n"),
        )
        .unwrap();
        let result = Experiment::read(&path);
        (dir, result)
    }

    fn png(image: image::DynamicImage) -> Vec<u8> {
        let mut out = std::io::Cursor::new(Vec::new());
        image.write_to(&mut out, image::ImageFormat::Png).unwrap();
        out.into_inner()
    }

    fn preview_error(preview: &str, image: Option<&[u8]>) -> String {
        let (_dir, result) = with_preview(preview, image);
        let err = result.expect_err("an invalid [preview]");
        assert!(
            matches!(
                &err,
                DefinitionError::Invalid {
                    key: "preview.image",
                    ..
                }
            ),
            "{err}"
        );
        let msg = err.to_string();
        assert!(
            msg.contains("x.toml") && msg.contains("preview.image"),
            "{msg}"
        );
        msg
    }

    #[test]
    fn a_preview_image_is_read_hashed_and_sized_relative_to_the_experiment() {
        let grey = image::GrayImage::from_fn(7, 3, |x, y| image::Luma([(x * 30 + y) as u8]));
        let bytes = png(image::DynamicImage::ImageLuma8(grey.clone()));
        let (dir, result) = with_preview("image = \"t.png\"", Some(&bytes));
        let e = result.unwrap();
        let p = e.preview_image.as_ref().expect("the preview image");
        assert_eq!(p.file, Path::new("t.png"));
        assert_eq!(p.path, dir.path().join("t.png"));
        assert_eq!(p.sha256, crate::provenance::sha256_hex(&bytes));
        assert_eq!((p.width_px, p.height_px), (7, 3));
        assert_eq!(p.read_grey_u8().unwrap(), (7, 3, grey.into_raw()));
        // Without the key there is none.
        let (_d, result) = with_preview("show = \"once\"", None);
        assert!(result.unwrap().preview_image.is_none());
    }

    #[test]
    fn a_preview_image_with_a_layout_or_without_once_is_refused() {
        let ok = png(image::DynamicImage::ImageLuma8(image::GrayImage::new(2, 2)));
        let msg = preview_error("image = \"t.png\"\nlayout = \"L01\"", Some(&ok));
        assert!(msg.contains("not both"), "{msg}");
        for show in ["every-trial", "none"] {
            let msg = preview_error(&format!("show = \"{show}\"\nimage = \"t.png\""), Some(&ok));
            assert!(msg.contains("only with preview.show = \"once\""), "{msg}");
        }
    }

    #[test]
    fn a_missing_undecodable_or_too_large_preview_image_is_refused() {
        let msg = preview_error("image = \"t.png\"", None);
        assert!(
            msg.contains("t.png") && msg.contains("expected a readable image"),
            "{msg}"
        );
        let msg = preview_error("image = \"t.png\"", Some(b"this is text, not a PNG"));
        assert!(
            msg.contains("not a readable image") && msg.contains("t.png"),
            "{msg}"
        );
        // One pixel wider than any photograph the reader admits: refused
        // from the header, before decoding.
        let side = crate::imageio::ReadLimits::default().max_side_px + 1;
        let wide = png(image::DynamicImage::ImageLuma8(image::GrayImage::new(
            side, 1,
        )));
        let msg = preview_error("image = \"t.png\"", Some(&wide));
        assert!(
            msg.contains(&format!("{side}×1 pixels is too large")),
            "{msg}"
        );
        // A file above the byte bound (sparse: no disk used) is refused unread.
        let dir = tempfile::tempdir().unwrap();
        let big = dir.path().join("big.png");
        std::fs::File::create(&big)
            .unwrap()
            .set_len(MAX_PREVIEW_IMAGE_BYTES + 1)
            .unwrap();
        let err = PreviewImage::load(dir.path(), Path::new("big.png")).unwrap_err();
        assert!(
            err.to_string()
                .contains(&format!("larger than {MAX_PREVIEW_IMAGE_BYTES} bytes")),
            "{err}"
        );
    }

    #[test]
    fn a_preview_image_changed_after_loading_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("t.png");
        std::fs::write(
            &file,
            png(image::DynamicImage::ImageLuma8(image::GrayImage::new(4, 4))),
        )
        .unwrap();
        let image = PreviewImage::load(dir.path(), Path::new("t.png")).unwrap();
        assert!(image.read_grey().is_ok());
        std::fs::write(
            &file,
            png(image::DynamicImage::ImageLuma8(
                image::GrayImage::from_pixel(4, 4, image::Luma([255])),
            )),
        )
        .unwrap();
        let err = image.read_grey().unwrap_err();
        assert!(matches!(err, PreviewImageError::Changed { .. }), "{err}");
        assert!(
            err.to_string()
                .contains("changed since the experiment was read"),
            "{err}"
        );
    }

    #[test]
    fn task_labels_are_alphanumeric() {
        assert_eq!(bids_label("texture-search_2"), "texturesearch2");
    }
}
