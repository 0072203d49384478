//! The session files' format: what is written, not how. The file names
//! ([`SessionPaths`]), the CSV and cursor-file columns ([`COLUMNS`],
//! [`CURSOR_COLUMNS`]), the JSON sidecar's records ([`Sidecar`] and the
//! records it holds) and the gzip-member reader of the cursor file
//! ([`cursor_members`]).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::timing::TimingSummary;
use super::{io_error, SessionError};
use crate::condition::Condition;
use crate::experiment::definition::{Assignment, Definition};
use crate::experiment::participant::ParticipantInfo;
use crate::experiment::schedule::{RngRecord, SubjectId};
use crate::experiment::trial::{Geometry, SessionStatus};

/// The columns of the cursor file, in order.
pub const CURSOR_COLUMNS: [&str; 5] = ["trial", "screen", "t_s", "x_px", "y_px"];

/// The CSV columns, in order.
pub const COLUMNS: [&str; 25] = [
    "subject",
    "session",
    "run",
    "trial",
    "layout",
    "condition",
    "image",
    "outcome",
    "hit",
    "rt_s",
    "misclicks",
    "click_x",
    "click_y",
    "calibration_rt_s",
    "calibration_misses",
    "onset_s",
    "offset_s",
    "frames",
    "dropped_frames",
    "max_frame_interval_s",
    "practice",
    "movement_onset_s",
    "path_length_px",
    "path_efficiency",
    "flags",
];

/// The files of one session.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SessionPaths {
    /// The trial CSV.
    pub csv: PathBuf,
    /// The JSON sidecar.
    pub sidecar: PathBuf,
    /// The event log (JSON lines).
    pub events: PathBuf,
    /// The cursor file (gzip'ed TSV).
    pub cursor: PathBuf,
    /// The lock file.
    pub lock: PathBuf,
}

impl SessionPaths {
    /// The files of `subject`'s session `session` in `data_dir`.
    #[must_use]
    pub fn new(data_dir: &Path, subject: &SubjectId, session: u32) -> SessionPaths {
        let stem = format!("sub-{subject}_ses-{session}");
        SessionPaths {
            csv: data_dir.join(format!("{stem}.csv")),
            sidecar: data_dir.join(format!("{stem}.json")),
            events: data_dir.join(format!("{stem}_events.jsonl")),
            cursor: data_dir.join(format!("{stem}_cursor.tsv.gz")),
            lock: data_dir.join(format!("{stem}.lock")),
        }
    }

    /// The data files (not the lock file).
    #[must_use]
    pub fn data_files(&self) -> [&PathBuf; 4] {
        [&self.csv, &self.sidecar, &self.events, &self.cursor]
    }
}

/// One scheduled trial as the sidecar lists it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScheduleEntry {
    /// 1-based trial number.
    pub trial: usize,
    /// Layout id.
    pub layout: String,
    /// Condition.
    pub condition: Condition,
    /// Image file, relative to the stimulus set.
    pub image: String,
    /// SHA-256 of the image as the manifest gives it.
    pub image_sha256: String,
    /// Whether it is a practice trial.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub practice: bool,
}

/// The experiment as the sidecar records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExperimentRecord {
    /// The experiment file (absolute when it could be resolved).
    pub path: PathBuf,
    /// SHA-256 of its bytes.
    pub sha256: String,
    /// Its full contents as parsed.
    pub definition: Definition,
}

/// The stimulus set as the sidecar records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StimulusSetRecord {
    /// The set's folder (absolute when it could be resolved).
    pub dir: PathBuf,
    /// SHA-256 of its `manifest.json`.
    pub manifest_sha256: String,
    /// The program that generated it.
    pub generator: String,
    /// Stimulus width.
    pub width_px: u32,
    /// Stimulus height.
    pub height_px: u32,
}

/// One start or resume of the session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// 1 for the start, 2 for the first resume, ...
    pub run: u32,
    /// Wall-clock start, ISO 8601 UTC.
    pub started: String,
    /// Wall-clock end, if the run ended cleanly.
    pub ended: Option<String>,
    /// How the run ended (`running` if it did not end cleanly).
    pub status: SessionStatus,
    /// The first trial this run presented.
    pub first_trial: usize,
    /// The display geometry the trial machine used.
    pub geometry: Geometry,
    /// Whatever else the presenter reports about the display (monitor,
    /// adapter, scale factor, ...).
    pub display: serde_json::Value,
    /// The run's timing summary, once it ended cleanly.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timing: Option<TimingSummary>,
    /// A lock left by a process that no longer runs, taken over: its pid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub took_over_lock_of_pid: Option<u32>,
}

/// Consent as the sidecar records it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConsentRecord {
    /// Whether the participant agreed.
    pub agreed: bool,
    /// Wall-clock time of the answer, ISO 8601 UTC.
    pub at: String,
    /// SHA-256 of the consent text shown.
    pub text_sha256: String,
    /// The consent file (as the experiment names it).
    pub text_file: PathBuf,
}

/// The session's JSON sidecar.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sidecar {
    /// Program and version that wrote the session.
    pub software: String,
    /// Whether the subject was a simulated observer.
    pub pilot: bool,
    /// Subject id.
    pub subject: SubjectId,
    /// Session number.
    pub session: u32,
    /// The experiment.
    pub experiment: ExperimentRecord,
    /// The stimulus set.
    pub stimulus_set: StimulusSetRecord,
    /// The experiment seed.
    pub seed: u64,
    /// How conditions were assigned to layouts.
    pub assignment: Assignment,
    /// The random stream the schedule was drawn from.
    pub rng: RngRecord,
    /// Every trial, in order.
    pub schedule: Vec<ScheduleEntry>,
    /// Wall-clock start of the first run.
    pub started: String,
    /// Wall-clock end of the last run, once the session is complete or aborted.
    pub ended: Option<String>,
    /// `running`, `complete` or `aborted`.
    pub status: SessionStatus,
    /// Every start and resume.
    pub runs: Vec<RunRecord>,
    /// Torn last lines moved aside on resume, as side-file paths.
    pub repaired: Vec<PathBuf>,
    /// The participant information given before the first run.
    #[serde(default)]
    pub participant: ParticipantInfo,
    /// The consent answer, when the experiment asks for consent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub consent: Option<ConsentRecord>,
    /// How many of the scheduled trials are practice trials (the first ones).
    #[serde(default)]
    pub practice_trials: usize,
    /// The experiment's own target preview image (`[preview] image`), when it names one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preview_image: Option<PreviewImageRecord>,
}

/// The `[preview] image` file as the sidecar records it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PreviewImageRecord {
    /// The image file (absolute when it could be resolved).
    pub path: PathBuf,
    /// SHA-256 of its bytes when the experiment was read.
    pub sha256: String,
}

impl Sidecar {
    /// Reads a sidecar.
    pub fn read(path: &Path) -> Result<Sidecar, SessionError> {
        let text = std::fs::read_to_string(path).map_err(|e| io_error(path, e))?;
        serde_json::from_str(&text).map_err(|e| SessionError::Parse {
            path: path.to_path_buf(),
            line: e.line(),
            message: e.to_string(),
        })
    }
}

/// The complete gzip members at the start of a cursor file's `bytes`,
/// each as its text and the byte offset just past it; stops at the first
/// torn or undecodable member. The one reader of the member-per-trial
/// format, for resume's repair and for the BIDS export.
#[must_use]
pub fn cursor_members(bytes: &[u8]) -> Vec<(String, usize)> {
    use std::io::Read;
    let mut members = Vec::new();
    let mut rest = bytes;
    while !rest.is_empty() {
        let mut decoder = flate2::bufread::GzDecoder::new(rest);
        let mut text = String::new();
        if decoder.read_to_string(&mut text).is_err() {
            break;
        }
        rest = decoder.into_inner();
        members.push((text, bytes.len() - rest.len()));
    }
    members
}
