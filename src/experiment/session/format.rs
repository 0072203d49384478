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
        let path = |file: SessionFile| {
            data_dir.join(format!(
                "{}{}",
                SessionFileName::stem(subject, session),
                file.suffix()
            ))
        };
        SessionPaths {
            csv: path(SessionFile::Csv),
            sidecar: path(SessionFile::Sidecar),
            events: path(SessionFile::Events),
            cursor: path(SessionFile::Cursor),
            lock: path(SessionFile::Lock),
        }
    }

    /// The data files (not the lock file).
    #[must_use]
    pub fn data_files(&self) -> [&PathBuf; 4] {
        [&self.csv, &self.sidecar, &self.events, &self.cursor]
    }
}

/// Which of a session's files a name is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SessionFile {
    /// `.csv`, the trial rows.
    Csv,
    /// `.json`, the sidecar.
    Sidecar,
    /// `_events.jsonl`, the event log.
    Events,
    /// `_cursor.tsv.gz`, the cursor file.
    Cursor,
    /// `.lock`, the lock file.
    Lock,
}

impl SessionFile {
    /// Every kind, in the order [`SessionPaths`] lists them.
    pub const ALL: [SessionFile; 5] = [
        SessionFile::Csv,
        SessionFile::Sidecar,
        SessionFile::Events,
        SessionFile::Cursor,
        SessionFile::Lock,
    ];

    /// What follows `sub-<id>_ses-<n>` in the file's name.
    #[must_use]
    pub fn suffix(self) -> &'static str {
        match self {
            SessionFile::Csv => ".csv",
            SessionFile::Sidecar => ".json",
            SessionFile::Events => "_events.jsonl",
            SessionFile::Cursor => "_cursor.tsv.gz",
            SessionFile::Lock => ".lock",
        }
    }
}

/// A session file's name taken apart: `sub-<id>_ses-<n>` and the file's
/// suffix ([`SessionFile::suffix`]), then `.torn-<k>` for a side file a
/// resume moved a torn tail into. Only names [`SessionPaths`] and the
/// repair write parse, so a parsed name printed again is the same name.
///
/// ```
/// use texsearch::experiment::session::format::{SessionFile, SessionFileName};
/// let name = SessionFileName::parse("sub-P07_ses-2_cursor.tsv.gz").unwrap();
/// assert_eq!((name.subject.as_str(), name.session), ("P07", 2));
/// assert_eq!((name.file, name.torn), (SessionFile::Cursor, None));
/// assert!(SessionFileName::parse("sub-P07_ses-02.csv").is_none());
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SessionFileName {
    /// The subject.
    pub subject: SubjectId,
    /// The session number.
    pub session: u32,
    /// Which file.
    pub file: SessionFile,
    /// `k` of a side file `<name>.torn-<k>`.
    pub torn: Option<u32>,
}

impl SessionFileName {
    /// `sub-<id>_ses-<n>`, the start of every file name of a session.
    #[must_use]
    pub fn stem(subject: &SubjectId, session: u32) -> String {
        format!("sub-{subject}_ses-{session}")
    }

    /// `name` (a file name, not a path) taken apart, or `None` when it is
    /// not the name of a session file or of a side file of one.
    #[must_use]
    pub fn parse(name: &str) -> Option<SessionFileName> {
        let (id, rest) = name.strip_prefix("sub-")?.split_once("_ses-")?;
        let subject = id.parse::<SubjectId>().ok()?;
        let digits = rest.len() - rest.trim_start_matches(|c: char| c.is_ascii_digit()).len();
        let (session, rest) = (canonical_number(&rest[..digits])?, &rest[digits..]);
        SessionFile::ALL.into_iter().find_map(|file| {
            let tail = rest.strip_prefix(file.suffix())?;
            let torn = match tail {
                "" => None,
                _ => Some(canonical_number(tail.strip_prefix(".torn-")?).filter(|&k| k > 0)?),
            };
            Some(SessionFileName {
                subject: subject.clone(),
                session,
                file,
                torn,
            })
        })
    }
}

/// `digits` as a number, when they are written as texsearch writes numbers
/// (no sign, no leading zero).
fn canonical_number(digits: &str) -> Option<u32> {
    let n: u32 = digits.parse().ok()?;
    (n.to_string() == digits).then_some(n)
}

impl std::fmt::Display for SessionFileName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let stem = SessionFileName::stem(&self.subject, self.session);
        write!(f, "{stem}{}", self.file.suffix())?;
        match self.torn {
            Some(k) => write!(f, ".torn-{k}"),
            None => Ok(()),
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn session_file_names_parse_and_print_back_the_same() {
        for name in [
            "sub-01_ses-1.csv",
            "sub-01_ses-1.json",
            "sub-P7_ses-12_events.jsonl",
            "sub-007_ses-3_cursor.tsv.gz",
            "sub-1_ses-1.lock",
            "sub-1_ses-1.csv.torn-2",
            "sub-1_ses-1_cursor.tsv.gz.torn-10",
        ] {
            let parsed = SessionFileName::parse(name).unwrap_or_else(|| panic!("{name}"));
            assert_eq!(parsed.to_string(), name);
        }
        let p = SessionFileName::parse("sub-P7_ses-12_events.jsonl").unwrap();
        assert_eq!(
            (p.subject.as_str(), p.session, p.file, p.torn),
            ("P7", 12, SessionFile::Events, None)
        );
        let p = SessionFileName::parse("sub-1_ses-1.csv.torn-2").unwrap();
        assert_eq!((p.file, p.torn), (SessionFile::Csv, Some(2)));
    }

    #[test]
    fn names_texsearch_does_not_write_are_not_session_files() {
        for name in [
            "sub-01_ses-01.csv",
            "sub-01_ses-+1.csv",
            "sub-01_ses-.csv",
            "sub-_ses-1.csv",
            "sub-0_1_ses-1.csv",
            "sub-01_ses-1.jsonl",
            "sub-01_ses-1.txt",
            "sub-01_ses-1.csv.tmp",
            "sub-01_ses-1.csv.torn-0",
            "sub-01_ses-1.csv.torn-",
            "sub-01-ses-1.csv",
            "sub-01_ses-99999999999.csv",
            "participants.tsv",
            "ses-1_sub-01.csv",
        ] {
            assert_eq!(SessionFileName::parse(name), None, "{name}");
        }
    }

    #[test]
    fn session_paths_are_the_names_the_parser_reads() {
        let subject: SubjectId = "S3".parse().unwrap();
        let paths = SessionPaths::new(Path::new("data"), &subject, 4);
        let all = [
            &paths.csv,
            &paths.sidecar,
            &paths.events,
            &paths.cursor,
            &paths.lock,
        ];
        for (path, file) in all.into_iter().zip(SessionFile::ALL) {
            assert_eq!(path.parent(), Some(Path::new("data")));
            let name = path.file_name().unwrap().to_str().unwrap();
            let parsed = SessionFileName::parse(name).unwrap();
            assert_eq!((parsed.subject.as_str(), parsed.session), ("S3", 4));
            assert_eq!((parsed.file, parsed.torn), (file, None));
        }
        assert_eq!(paths.csv, Path::new("data/sub-S3_ses-4.csv"));
    }
}
