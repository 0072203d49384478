//! The session files' format, the one place every writer and reader of
//! them takes it from (`src/experiment/session/format.rs`; the session
//! writes through `writer`, the resume repairs through `repair`, and the
//! BIDS export, the analysis, the online server and the pilot read and
//! recognise files through this module).
//!
//! - Names: [`SessionPaths`] builds them, [`SessionFileName::parse`]
//!   recognises them (`sub-<id>_ses-<n>` + [`SessionFile::suffix`], and
//!   the `.torn-<k>` side files of a resume).
//! - Columns: [`COLUMNS`] of the trial CSV, [`CURSOR_COLUMNS`] of the
//!   cursor file.
//! - The JSON sidecar: [`Sidecar`] and the records it holds.
//! - Readers, with one rule for a crash mid-write: a CSV's last line
//!   without a newline is torn and left out ([`CsvLines`], [`complete_len`]);
//!   a cursor file's last gzip member that does not decode is torn and left
//!   out ([`cursor_members`], [`read_cursor_rows`]). Both report the bytes
//!   they left out; the resume moves them into a side file instead.
//!
//! ```
//! use texsearch::experiment::session::format::{read_cursor_rows, CsvLines};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! # let dir = tempfile::tempdir()?;
//! # let csv_path = dir.path().join("sub-1_ses-1.csv");
//! # std::fs::write(&csv_path, "subject,trial\n1,1\n1,2\n1,")?;
//! let mut csv = CsvLines::open(&csv_path)?;
//! let trials = csv.reader().records().count();
//! assert_eq!((trials, csv.torn_bytes()), (2, 2));
//!
//! let cursor_bytes = std::fs::read(dir.path().join("no-such-file")).unwrap_or_default();
//! let read = read_cursor_rows(&cursor_bytes, |row, _line| println!("{}", row.trial))?;
//! assert_eq!(read.rows, 0);
//! # Ok(())
//! # }
//! ```

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom, Take};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::timing::TimingSummary;
use super::{io_error, SessionError};
use crate::condition::Condition;
use crate::experiment::definition::{Assignment, Definition};
use crate::experiment::flow::{CursorSample, CursorScreen};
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
    /// Where the session ran: `lab`, `online` or `pilot` (absent in
    /// sidecars older versions wrote: see [`Sidecar::recorded_mode`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mode: Option<SessionMode>,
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
    /// `running`, `complete`, `aborted` or `declined`.
    pub status: SessionStatus,
    /// Every start and resume.
    pub runs: Vec<RunRecord>,
    /// Torn last lines moved aside on resume, as side-file paths.
    pub repaired: Vec<PathBuf>,
    /// The participant information, given after consent (empty until
    /// then, and in a declined session).
    #[serde(default)]
    pub participant: ParticipantInfo,
    /// When the participant information was given (absent until then).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub participant_given: Option<String>,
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

/// Where a session ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SessionMode {
    /// In the lab (`texsearch run`).
    Lab,
    /// Online, in a participant's browser (`texsearch serve`).
    Online,
    /// A simulated observer (`texsearch pilot`).
    Pilot,
}

impl SessionMode {
    /// Every mode, in report order.
    pub const ALL: [SessionMode; 3] = [SessionMode::Lab, SessionMode::Online, SessionMode::Pilot];

    /// `lab`, `online` or `pilot`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            SessionMode::Lab => "lab",
            SessionMode::Online => "online",
            SessionMode::Pilot => "pilot",
        }
    }
}

impl std::fmt::Display for SessionMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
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
    /// What a declined session keeps: the study it belonged to, who was
    /// asked (the subject number), when, and the declined consent — no
    /// schedule, runs, display or participant information.
    #[must_use]
    pub fn declined(&self) -> Sidecar {
        Sidecar {
            schedule: Vec::new(),
            runs: Vec::new(),
            repaired: Vec::new(),
            participant: ParticipantInfo::new(),
            participant_given: None,
            practice_trials: 0,
            status: SessionStatus::Declined,
            ..self.clone()
        }
    }

    /// The mode the sidecar records, or for a sidecar written before the
    /// field existed what can be told from it alone: `pilot` for a
    /// simulated observer's, else unknown (the analysis then asks the data
    /// folder's ledger).
    #[must_use]
    pub fn recorded_mode(&self) -> Option<SessionMode> {
        self.mode.or(self.pilot.then_some(SessionMode::Pilot))
    }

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

/// A CSV file opened at its complete lines: a line is complete when it
/// ends in `\n`, so a last line without one is a torn write (a crash in
/// the middle of appending a row) and is not read. The one rule for
/// session CSVs, which texsearch writes a whole row at a time: the resume
/// moves such a line aside ([`super::repair_torn_line`]), the BIDS export
/// and the analysis leave it out. `csv` positions (line numbers) are those
/// of the file.
#[derive(Debug)]
pub struct CsvLines {
    reader: csv::Reader<BufReader<Take<File>>>,
    torn_bytes: u64,
}

impl CsvLines {
    /// Opens the session CSV at `path`, leaving out a torn last line.
    ///
    /// # Errors
    /// The file cannot be opened or read.
    pub fn open(path: &Path) -> std::io::Result<CsvLines> {
        CsvLines::open_with(path, true)
    }

    /// Opens `path` whole, a last line without `\n` included: for CSVs
    /// other tools wrote, many of which end without one.
    ///
    /// # Errors
    /// The file cannot be opened or read.
    pub fn open_whole(path: &Path) -> std::io::Result<CsvLines> {
        CsvLines::open_with(path, false)
    }

    fn open_with(path: &Path, torn_rule: bool) -> std::io::Result<CsvLines> {
        let mut file = File::open(path)?;
        let len = file.seek(SeekFrom::End(0))?;
        let complete = if torn_rule {
            complete_len_of_file(&mut file, len)?
        } else {
            len
        };
        file.rewind()?;
        let reader = csv::ReaderBuilder::new()
            .buffer_capacity(1 << 16)
            .from_reader(BufReader::with_capacity(1 << 16, file.take(complete)));
        Ok(CsvLines {
            reader,
            torn_bytes: len - complete,
        })
    }

    /// The CSV reader over the complete lines (the header first).
    pub fn reader(&mut self) -> &mut csv::Reader<BufReader<Take<File>>> {
        &mut self.reader
    }

    /// The bytes of the torn last line left out (0 when none).
    #[must_use]
    pub fn torn_bytes(&self) -> u64 {
        self.torn_bytes
    }
}

/// The length of the complete lines at the start of `bytes` (up to and
/// including the last `\n`); what follows is a torn write.
#[must_use]
pub fn complete_len(bytes: &[u8]) -> usize {
    bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1)
}

/// [`complete_len`] of a file of `len` bytes, read backwards from its end
/// so a large file is not read twice.
fn complete_len_of_file(file: &mut File, len: u64) -> std::io::Result<u64> {
    let mut buf = vec![0u8; 1 << 16];
    let mut end = len;
    while end > 0 {
        let start = end.saturating_sub(buf.len() as u64);
        let chunk = &mut buf[..(end - start) as usize];
        file.seek(SeekFrom::Start(start))?;
        file.read_exact(chunk)?;
        let k = complete_len(chunk);
        if k > 0 {
            return Ok(start + k as u64);
        }
        end = start;
    }
    Ok(0)
}

/// The complete gzip members at the start of a cursor file's `bytes`,
/// each as its text and the byte offset just past it; stops at the first
/// torn or undecodable member. The gzip layer under [`read_cursor_rows`]
/// and the resume's [`super::repair_cursor_file`].
#[must_use]
pub fn cursor_members(bytes: &[u8]) -> Vec<(String, usize)> {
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

/// What a gzip member of a cursor file holds, by its first field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CursorMember {
    /// The header ([`CURSOR_COLUMNS`]).
    Header,
    /// The rows of this trial.
    Trial(usize),
    /// Neither.
    Unknown,
}

impl CursorMember {
    /// What the member whose text is `text` holds.
    #[must_use]
    pub fn of(text: &str) -> CursorMember {
        let first = text.split(['\t', '\n']).next().unwrap_or("");
        if first == CURSOR_COLUMNS[0] {
            CursorMember::Header
        } else {
            first
                .parse::<usize>()
                .map_or(CursorMember::Unknown, CursorMember::Trial)
        }
    }
}

/// One row of a cursor file: a cursor position during a trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CursorRow {
    /// The trial (as in the CSV's `trial` column).
    pub trial: usize,
    /// The screen, time since its onset and position.
    pub sample: CursorSample,
}

/// Why a cursor file's contents are not what texsearch writes; the file's
/// path is the caller's to add.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CursorFormatError {
    /// No header member, or a first member that is not the header.
    #[error("not a cursor file: {0}")]
    NotCursorFile(String),
    /// A row is malformed.
    #[error("line {line} (of the decompressed file): {message}")]
    Row {
        /// 1-based line in the decompressed text (1 is the header).
        line: usize,
        /// What was expected.
        message: String,
    },
}

/// What [`read_cursor_rows`] read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CursorRead {
    /// Rows passed on.
    pub rows: usize,
    /// Bytes after the last complete gzip member (a torn member a crash
    /// left, which a resume moves aside), left out.
    pub torn_bytes: usize,
}

/// Reads a cursor file's `bytes`: the header member, then each row of the
/// trials' members, passed to `each` typed and as the line it was read
/// from. The rules every reader of cursor files shares: a torn last
/// member is left out and its bytes counted; an empty file, or one whose
/// only bytes are a torn gzip member (a crash before the header was on
/// disk), has no rows; every row has the five [`CURSOR_COLUMNS`], a trial
/// number, a screen name and finite numbers.
///
/// # Errors
/// [`CursorFormatError`] at the first thing that is not what texsearch writes.
pub fn read_cursor_rows(
    bytes: &[u8],
    mut each: impl FnMut(CursorRow, &str),
) -> Result<CursorRead, CursorFormatError> {
    let members = cursor_members(bytes);
    let header = CURSOR_COLUMNS.join("\t");
    let Some((first, _)) = members.first() else {
        if bytes.is_empty() || bytes.starts_with(&GZIP_MAGIC) {
            return Ok(CursorRead {
                rows: 0,
                torn_bytes: bytes.len(),
            });
        }
        return Err(CursorFormatError::NotCursorFile(format!(
            "no complete gzip member (expected a gzip header member `{}`)",
            header.replace('\t', "\\t")
        )));
    };
    if first.trim_end_matches('\n') != header {
        return Err(CursorFormatError::NotCursorFile(format!(
            "the first line is {:?}, expected {:?}",
            first.lines().next().unwrap_or(""),
            header
        )));
    }
    let mut read = CursorRead {
        rows: 0,
        torn_bytes: bytes.len() - members.last().map_or(0, |m| m.1),
    };
    let mut line = 1;
    for (text, _) in &members[1..] {
        for row in text.lines() {
            line += 1;
            each(parse_cursor_row(row, line)?, row);
            read.rows += 1;
        }
    }
    Ok(read)
}

/// The first bytes of every gzip member (RFC 1952).
const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];

fn parse_cursor_row(row: &str, line: usize) -> Result<CursorRow, CursorFormatError> {
    let error = |message: String| CursorFormatError::Row { line, message };
    let fields: Vec<&str> = row.split('\t').collect();
    if fields.len() != CURSOR_COLUMNS.len() {
        return Err(error(format!(
            "{} fields, expected {} ({})",
            fields.len(),
            CURSOR_COLUMNS.len(),
            CURSOR_COLUMNS.join(", ")
        )));
    }
    let expected = |k: usize, what: &str| {
        error(format!(
            "column {}: expected {what}, got {:?}",
            CURSOR_COLUMNS[k], fields[k]
        ))
    };
    let trial = fields[0]
        .parse::<usize>()
        .map_err(|_| expected(0, "a trial number"))?;
    let screen = [CursorScreen::Calibration, CursorScreen::Stimulus]
        .into_iter()
        .find(|s| s.name() == fields[1])
        .ok_or_else(|| expected(1, "calibration or stimulus"))?;
    let number = |k: usize| {
        fields[k]
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| expected(k, "a finite number"))
    };
    Ok(CursorRow {
        trial,
        sample: CursorSample {
            screen,
            t_s: number(2)?,
            x_px: number(3)?,
            y_px: number(4)?,
        },
    })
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

    fn rows(csv: &mut CsvLines) -> Vec<Vec<String>> {
        csv.reader()
            .records()
            .map(|r| r.unwrap().iter().map(str::to_string).collect())
            .collect()
    }

    #[test]
    fn a_torn_last_csv_line_is_left_out_and_counted() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub-1_ses-1.csv");
        std::fs::write(&p, "trial,layout\n1,L0\n2,L1\n3,L").unwrap();
        let mut csv = CsvLines::open(&p).unwrap();
        assert_eq!(csv.torn_bytes(), 3);
        assert_eq!(csv.reader().headers().unwrap(), vec!["trial", "layout"]);
        assert_eq!(rows(&mut csv), [["1", "L0"], ["2", "L1"]]);
        // Another tool's file ending without a newline keeps its last row.
        let mut whole = CsvLines::open_whole(&p).unwrap();
        assert_eq!(whole.torn_bytes(), 0);
        assert_eq!(rows(&mut whole).last().unwrap(), &["3", "L"]);
        // A tear right before the newline leaves every field whole; the
        // row is still not on disk as written.
        std::fs::write(&p, "trial,layout\n1,L0\n2,L1").unwrap();
        let mut csv = CsvLines::open(&p).unwrap();
        assert_eq!((csv.torn_bytes(), rows(&mut csv).len()), (4, 1));
    }

    #[test]
    fn crlf_lines_are_complete_and_a_torn_header_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.csv");
        std::fs::write(&p, "trial,layout\r\n1,L0\r\n2,L1\r\n").unwrap();
        let mut csv = CsvLines::open(&p).unwrap();
        assert_eq!(csv.torn_bytes(), 0);
        assert_eq!(rows(&mut csv), [["1", "L0"], ["2", "L1"]]);
        std::fs::write(&p, "trial,lay").unwrap();
        let mut csv = CsvLines::open(&p).unwrap();
        assert_eq!(csv.torn_bytes(), 9);
        assert!(csv.reader().headers().unwrap().is_empty());
        assert!(rows(&mut csv).is_empty());
    }

    #[test]
    fn the_last_newline_is_found_however_long_the_torn_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.csv");
        // The torn tail spans several of the backward reads.
        let tail = "x".repeat(200_000);
        let head = format!("a\n{}\n", "1\n".repeat(50_000));
        std::fs::write(&p, format!("{head}{tail}")).unwrap();
        let mut csv = CsvLines::open(&p).unwrap();
        assert_eq!(csv.torn_bytes(), 200_000);
        assert_eq!(rows(&mut csv).len(), 50_000);
        assert_eq!(complete_len(b"a\nb"), 2);
        assert_eq!(complete_len(b"ab"), 0);
        assert_eq!(complete_len(b""), 0);
    }

    fn gz(text: &str) -> Vec<u8> {
        use std::io::Write as _;
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        e.write_all(text.as_bytes()).unwrap();
        e.finish().unwrap()
    }

    fn read(bytes: &[u8]) -> Result<(Vec<(CursorRow, String)>, CursorRead), CursorFormatError> {
        let mut rows = Vec::new();
        let read = read_cursor_rows(bytes, |row, line| rows.push((row, line.to_string())))?;
        Ok((rows, read))
    }

    #[test]
    fn cursor_rows_are_typed_and_a_torn_member_is_left_out() {
        let mut bytes = gz("trial\tscreen\tt_s\tx_px\ty_px\n");
        bytes.extend(gz(
            "1\tcalibration\t0.016667\t512.00\t384.00\n1\tstimulus\t0.000000\t-3.50\t20.25\n",
        ));
        let torn = gz("2\tstimulus\t0.1\t1\t1\n");
        bytes.extend(&torn[..torn.len() - 4]);
        let (rows, read) = read(&bytes).unwrap();
        assert_eq!(
            read,
            CursorRead {
                rows: 2,
                torn_bytes: torn.len() - 4
            }
        );
        assert_eq!(rows[1].1, "1\tstimulus\t0.000000\t-3.50\t20.25");
        let (r0, r1) = (rows[0].0, rows[1].0);
        assert_eq!((r0.trial, r0.sample.screen), (1, CursorScreen::Calibration));
        assert_eq!(
            (
                r1.sample.screen,
                r1.sample.t_s,
                r1.sample.x_px,
                r1.sample.y_px
            ),
            (CursorScreen::Stimulus, 0.0, -3.5, 20.25)
        );
        let members = cursor_members(&bytes);
        assert_eq!(members.len(), 2);
        assert_eq!(CursorMember::of(&members[0].0), CursorMember::Header);
        assert_eq!(CursorMember::of(&members[1].0), CursorMember::Trial(1));
        assert_eq!(CursorMember::of("x\t1\n"), CursorMember::Unknown);
    }

    #[test]
    fn empty_and_header_torn_cursor_files_have_no_rows_but_garbage_is_refused() {
        assert_eq!(read(b"").unwrap().1, CursorRead::default());
        let header = gz("trial\tscreen\tt_s\tx_px\ty_px\n");
        let (rows, r) = read(&header[..header.len() - 3]).unwrap();
        assert!(rows.is_empty());
        assert_eq!(r.torn_bytes, header.len() - 3);
        let e = read(b"trial\tscreen\n").unwrap_err();
        assert!(matches!(e, CursorFormatError::NotCursorFile(_)), "{e}");
        let e = read(&gz("1\tstimulus\t0\t0\t0\n")).unwrap_err().to_string();
        assert!(e.starts_with("not a cursor file: the first line is"), "{e}");
    }

    #[test]
    fn malformed_cursor_rows_name_their_line_and_column() {
        let header = gz("trial\tscreen\tt_s\tx_px\ty_px\n");
        let cases = [
            (
                "1\tstimulus\t0\t0\n",
                "line 3 (of the decompressed file): 4 fields, expected 5",
            ),
            (
                "x\tstimulus\t0\t0\t0\n",
                "line 3 (of the decompressed file): column trial",
            ),
            (
                "1\tpreview\t0\t0\t0\n",
                "line 3 (of the decompressed file): column screen",
            ),
            (
                "1\tcalibration\tNaN\t0\t0\n",
                "column t_s: expected a finite number, got \"NaN\"",
            ),
            ("1\tstimulus\t0\t0\tinf\n", "column y_px"),
        ];
        for (row, want) in cases {
            let mut bytes = header.clone();
            bytes.extend(gz(&format!("1\tstimulus\t0\t0\t0\n{row}")));
            let e = read(&bytes).unwrap_err().to_string();
            assert!(e.contains(want), "{e:?} should contain {want:?}");
        }
    }
}
