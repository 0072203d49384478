//! A subject's session on disk: the trial CSV, the JSON sidecar, the
//! event log and the cursor file, written so that nothing a subject
//! produced is lost or overwritten.
//!
//! Files, in the experiment's data folder, for subject `<id>` and session `<n>`:
//!
//! - `sub-<id>_ses-<n>.csv`: one row per finished trial ([`COLUMNS`]), each
//!   appended, flushed and fsync'ed the moment the trial ends.
//! - `sub-<id>_ses-<n>.json`: the [`Sidecar`]: experiment and manifest
//!   SHA-256, seed and random stream, the full schedule (practice trials
//!   first), participant information, consent, software version, display,
//!   every run with its timing summary, start and end times and status.
//!   Replaced atomically ([`crate::atomic::write_file`]) whenever it changes.
//! - `sub-<id>_ses-<n>_events.jsonl`: the event log, one JSON object a line:
//!   every screen's onset (the end screen's too), every click and key,
//!   consent, breaks, timeouts, pauses, runs starting and ending, with the
//!   presenter's monotonic `t_ns`.
//! - `sub-<id>_ses-<n>_cursor.tsv.gz`: every cursor position on the
//!   calibration and stimulus screens ([`CURSOR_COLUMNS`]); one gzip member
//!   for the header and one per trial, appended and fsync'ed before the
//!   trial's CSV row (concatenated members are one gzip stream).
//! - `sub-<id>_ses-<n>.lock`: the lock file. A process running the session
//!   holds an exclusive OS lock (`flock`) on it; a second process is refused
//!   at once with the holder's pid. The OS drops the lock when its holder
//!   dies, however it dies, so a killed run's lock is simply taken over.
//!
//! [`Session::start`] refuses when any data file exists.
//! [`Session::resume`] continues a session that is not complete: it checks
//! that the experiment file and the stimulus manifest are byte-for-byte those
//! the session started with, rebuilds the same schedule, moves a torn last
//! line (a crash mid-write) or a last line that is not JSON into a side file
//! `<file>.torn-<k>` instead of dropping it, cuts the cursor file back to
//! the trials the CSV holds (again into a side file), marks runs that never
//! ended `interrupted`, and runs the remaining trials from the first
//! unfinished one (skipping consent once given and practice once done).
//! Each start or resume is a *run*; times in the CSV and event log are on
//! that run's clock.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::definition::{Assignment, Definition, Experiment, StimulusSet};
use super::flow::FlowPlan;
use super::participant::ParticipantInfo;
use super::schedule::{RngRecord, Schedule, ScheduleError, SubjectId};
use super::trial::{
    Action, Event, Geometry, LogEntry, PlannedTrial, SessionStatus, TrialMachine, TrialRecord,
};
use crate::atomic::{self, AtomicError};
use crate::condition::Condition;
use crate::provenance::{sha256_hex, software_version, utc_now};
use crate::stimuli::manifest::MANIFEST_FILE;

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

/// The timing of one run: what a methods section reports and what should
/// make an experimenter look twice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingSummary {
    /// The refresh interval the geometry assumes, seconds.
    pub nominal_refresh_interval_s: f64,
    /// Mean interval between consecutive frames of one screen, seconds.
    pub refresh_interval_mean_s: Option<f64>,
    /// Their standard deviation, seconds.
    pub refresh_interval_sd_s: Option<f64>,
    /// Frame intervals measured.
    pub frame_intervals: u64,
    /// Accepted calibration click to stimulus onset: median, seconds.
    pub onset_latency_median_s: Option<f64>,
    /// And the largest, seconds.
    pub onset_latency_max_s: Option<f64>,
    /// Dropped frames while stimuli were up, over the run's trials.
    pub dropped_frames: u32,
    /// The trial with the most dropped frames, if any dropped.
    pub worst_trial: Option<usize>,
    /// Its dropped frames.
    pub worst_trial_dropped_frames: u32,
    /// Trials in the run.
    pub trials: usize,
}

impl TimingSummary {
    /// The summary as lines for the terminal; the last is a warning when
    /// any stimulus dropped frames.
    #[must_use]
    pub fn lines(&self) -> Vec<String> {
        let ms = |v: Option<f64>| v.map_or("n/a".into(), |v| format!("{:.2} ms", v * 1e3));
        let mut lines = vec![
            format!(
                "refresh interval: mean {}, SD {} over {} intervals (nominal {:.2} ms)",
                ms(self.refresh_interval_mean_s),
                ms(self.refresh_interval_sd_s),
                self.frame_intervals,
                self.nominal_refresh_interval_s * 1e3
            ),
            format!(
                "stimulus onset after the calibration click: median {}, max {} ({} trials)",
                ms(self.onset_latency_median_s),
                ms(self.onset_latency_max_s),
                self.trials
            ),
        ];
        match self.worst_trial {
            Some(trial) => {
                lines.push(format!(
                    "dropped frames: {} in total, most in trial {trial} ({})",
                    self.dropped_frames, self.worst_trial_dropped_frames
                ));
                lines.push(format!(
                    "warning: stimuli dropped {} frames; check the display and the machine's load",
                    self.dropped_frames
                ));
            }
            None => lines.push("dropped frames: none".into()),
        }
        lines
    }
}

/// Frame intervals and trials of one run, for its [`TimingSummary`].
#[derive(Debug, Clone, Default)]
struct TimingStats {
    last_frame_ns: Option<u64>,
    intervals: u64,
    sum_s: f64,
    sum_sq_s2: f64,
    latencies_s: Vec<f64>,
    dropped: Vec<(usize, u32)>,
}

impl TimingStats {
    /// A frame at `t_ns`; `new_screen` when a screen was asked for since
    /// the last frame (the render thread restarts pacing then).
    fn frame(&mut self, t_ns: u64, new_screen: bool) {
        if let (Some(last), false) = (self.last_frame_ns, new_screen) {
            let i = t_ns.saturating_sub(last) as f64 / 1e9;
            self.intervals += 1;
            self.sum_s += i;
            self.sum_sq_s2 += i * i;
        }
        self.last_frame_ns = Some(t_ns);
    }

    fn summary(&self, refresh_hz: f64) -> TimingSummary {
        let n = self.intervals as f64;
        let mean = (self.intervals > 0).then(|| self.sum_s / n);
        let sd = mean
            .filter(|_| self.intervals > 1)
            .map(|m| ((self.sum_sq_s2 - n * m * m) / (n - 1.0)).max(0.0).sqrt());
        let mut lat = self.latencies_s.clone();
        lat.sort_by(f64::total_cmp);
        let median = (!lat.is_empty()).then(|| {
            let k = lat.len();
            if k % 2 == 1 {
                lat[k / 2]
            } else {
                (lat[k / 2 - 1] + lat[k / 2]) / 2.0
            }
        });
        let worst = self
            .dropped
            .iter()
            .filter(|d| d.1 > 0)
            .max_by_key(|d| (d.1, std::cmp::Reverse(d.0)));
        TimingSummary {
            nominal_refresh_interval_s: 1.0 / refresh_hz,
            refresh_interval_mean_s: mean,
            refresh_interval_sd_s: sd,
            frame_intervals: self.intervals,
            onset_latency_median_s: median,
            onset_latency_max_s: lat.last().copied(),
            dropped_frames: self.dropped.iter().map(|d| d.1).sum(),
            worst_trial: worst.map(|d| d.0),
            worst_trial_dropped_frames: worst.map_or(0, |d| d.1),
            trials: self.dropped.len(),
        }
    }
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

/// How a run is set up: where data goes and what the display is.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSetup {
    /// The data folder (the experiment's, or a pilot folder).
    pub data_dir: PathBuf,
    /// Mark the session as produced by a simulated observer.
    pub pilot: bool,
    /// The display geometry.
    pub geometry: Geometry,
    /// Free-form display facts for the sidecar.
    pub display: serde_json::Value,
    /// The participant information (validated by the caller; stored on start).
    pub participant: ParticipantInfo,
}

impl RunSetup {
    /// A setup for a real subject with no extra display facts.
    #[must_use]
    pub fn new(data_dir: PathBuf, geometry: Geometry) -> RunSetup {
        RunSetup {
            data_dir,
            pilot: false,
            geometry,
            display: serde_json::Value::Null,
            participant: ParticipantInfo::new(),
        }
    }
}

/// The exclusive OS lock on a session's lock file, held while the session
/// runs; released when dropped (or when the process dies).
#[derive(Debug)]
pub struct SessionLock {
    _file: File,
    /// The pid a lock file named when it was taken over (its process was gone).
    pub took_over_pid: Option<u32>,
}

impl SessionLock {
    /// Takes the lock of the session whose files are `paths` (creating the
    /// data folder and the lock file), or says which process holds it.
    pub fn acquire(paths: &SessionPaths) -> Result<SessionLock, SessionError> {
        Self::take(paths, true)
    }

    /// Refuses, naming the holder, when another process holds the lock;
    /// takes it only for the check, leaves the lock file as it was and
    /// creates nothing (no lock file: nobody holds it).
    pub fn check(paths: &SessionPaths) -> Result<(), SessionError> {
        if !paths.lock.exists() {
            return Ok(());
        }
        Self::take(paths, false).map(drop)
    }

    fn take(paths: &SessionPaths, record: bool) -> Result<SessionLock, SessionError> {
        use fs4::fs_std::FileExt;
        let path = &paths.lock;
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| io_error(dir, e))?;
        }
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(|e| io_error(path, e))?;
        let mut previous = String::new();
        if !file.try_lock_exclusive().map_err(|e| io_error(path, e))? {
            let _ = file.read_to_string(&mut previous);
            return Err(SessionError::Locked {
                path: path.clone(),
                holder: previous.trim().to_string(),
            });
        }
        let _ = file.read_to_string(&mut previous);
        if !record {
            return Ok(SessionLock {
                _file: file,
                took_over_pid: None,
            });
        }
        let took_over_pid = previous
            .split_whitespace()
            .find_map(|w| w.strip_prefix("pid="))
            .and_then(|p| p.parse::<u32>().ok())
            .filter(|&p| p != std::process::id());
        let holder = format!(
            "pid={} program={} started={}\n",
            std::process::id(),
            std::env::args()
                .next()
                .unwrap_or_default()
                .rsplit('/')
                .next()
                .unwrap_or(""),
            utc_now()
        );
        file.set_len(0)
            .and_then(|()| file.seek(SeekFrom::Start(0)).map(drop))
            .and_then(|()| file.write_all(holder.as_bytes()))
            .and_then(|()| file.sync_data())
            .map_err(|e| io_error(path, e))?;
        Ok(SessionLock {
            _file: file,
            took_over_pid,
        })
    }
}

/// Why a session could not be started, resumed or written.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// A file operation failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Starting a session whose files exist.
    #[error("{path} exists: subject {subject} session {session} has data; use --resume to continue it or another --session number")]
    Exists {
        /// The existing file.
        path: PathBuf,
        /// Subject.
        subject: SubjectId,
        /// Session.
        session: u32,
    },
    /// Resuming a session that was never started.
    #[error("{path} does not exist: there is no session to resume")]
    NothingToResume {
        /// The missing file.
        path: PathBuf,
    },
    /// Resuming a session that is complete.
    #[error("{path}: the session is complete; nothing to resume")]
    AlreadyComplete {
        /// The sidecar.
        path: PathBuf,
    },
    /// The experiment file or the stimulus set changed since the session started.
    #[error("{what} changed since the session started (SHA-256 was {expected}, is {found}); resume with the original {what}")]
    Changed {
        /// `experiment file ...` or `stimulus manifest ...`.
        what: String,
        /// SHA-256 recorded in the sidecar.
        expected: String,
        /// SHA-256 now.
        found: String,
    },
    /// The schedule derived now differs from the one the session recorded.
    #[error("{path}: the recorded schedule differs from the one this texsearch derives from the same seed, subject and session; resume with the version that started the session")]
    ScheduleChanged {
        /// The sidecar.
        path: PathBuf,
    },
    /// A data file is not what this program writes.
    #[error("{path}: line {line}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What was wrong and what was expected.
        message: String,
    },
    /// The schedule could not be built.
    #[error(transparent)]
    Schedule(#[from] ScheduleError),
    /// Another live process runs this session.
    #[error("{path}: the session is in use by another process ({holder}); wait for it to end, or end it")]
    Locked {
        /// The lock file.
        path: PathBuf,
        /// What the lock file says about its holder (pid, program, start).
        holder: String,
    },
    /// The participant declined consent; the session cannot be resumed.
    #[error("{path}: the participant declined consent; nothing to resume")]
    Declined {
        /// The sidecar.
        path: PathBuf,
    },
    /// The practice layouts could not be chosen.
    #[error("{0}")]
    Practice(String),
    /// An atomic write failed (the old file is intact).
    #[error(transparent)]
    Atomic(#[from] AtomicError),
    /// The stimulus set lacks an image the schedule needs.
    #[error("stimulus set {}: no image of layout {layout:?} in condition {condition}", dir.display())]
    MissingImage {
        /// The set's folder.
        dir: PathBuf,
        /// Layout.
        layout: String,
        /// Condition.
        condition: Condition,
    },
}

fn io_error(path: &Path, source: std::io::Error) -> SessionError {
    SessionError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Appends lines to a file, fsync'ing on request.
#[derive(Debug)]
struct AppendFile {
    path: PathBuf,
    file: File,
}

impl AppendFile {
    fn create_new(path: &Path) -> Result<AppendFile, SessionError> {
        let file = OpenOptions::new()
            .append(true)
            .create_new(true)
            .open(path)
            .map_err(|e| io_error(path, e))?;
        Ok(AppendFile {
            path: path.to_path_buf(),
            file,
        })
    }

    fn open_existing(path: &Path) -> Result<AppendFile, SessionError> {
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| io_error(path, e))?;
        Ok(AppendFile {
            path: path.to_path_buf(),
            file,
        })
    }

    /// Writes `bytes` in one call (so a crash tears at most this line).
    fn append(&mut self, bytes: &[u8]) -> Result<(), SessionError> {
        self.file
            .write_all(bytes)
            .and_then(|()| self.file.flush())
            .map_err(|e| io_error(&self.path, e))
    }

    fn sync(&mut self) -> Result<(), SessionError> {
        self.file.sync_data().map_err(|e| io_error(&self.path, e))
    }
}

/// Writes a session's files for [`Session`].
#[derive(Debug)]
struct SessionWriter {
    paths: SessionPaths,
    csv: AppendFile,
    events: AppendFile,
    cursor: AppendFile,
    sidecar: Sidecar,
    run: u32,
    /// Words for the `flags` column of trials not yet recorded, by trial.
    flags: std::collections::BTreeMap<usize, std::collections::BTreeSet<String>>,
    _lock: SessionLock,
}

impl SessionWriter {
    /// Appends one line to the event log (flushed, not fsync'ed: the next
    /// recorded trial fsyncs it). `entry` must serialise to a JSON object;
    /// `run` is added to it.
    fn log(&mut self, entry: &impl Serialize) -> Result<(), SessionError> {
        let mut value = serde_json::to_value(entry).expect("log entries serialise");
        if let serde_json::Value::Object(map) = &mut value {
            map.insert("run".into(), self.run.into());
        }
        let mut line = serde_json::to_vec(&value).expect("JSON values serialise");
        line.push(b'\n');
        self.events.append(&line)
    }

    /// Appends one trial's cursor member and CSV row, fsyncing the event
    /// log, the cursor file and the CSV (in that order, so a row on disk
    /// always has its events and cursor path).
    fn record(&mut self, record: &TrialRecord) -> Result<(), SessionError> {
        let flags = self.flags.remove(&record.trial).unwrap_or_default();
        let row = csv_row(
            &self.sidecar.subject,
            self.sidecar.session,
            self.run,
            record,
            &flags,
        );
        self.events.sync()?;
        if !record.cursor.is_empty() {
            self.cursor.append(&cursor_member(record))?;
            self.cursor.sync()?;
        }
        self.csv.append(&row)?;
        self.csv.sync()
    }

    /// Stores the consent answer in the sidecar.
    fn consent(
        &mut self,
        agreed: bool,
        experiment_consent: &(PathBuf, String),
    ) -> Result<(), SessionError> {
        self.sidecar.consent = Some(ConsentRecord {
            agreed,
            at: utc_now(),
            text_sha256: sha256_hex(experiment_consent.1.as_bytes()),
            text_file: experiment_consent.0.clone(),
        });
        write_sidecar(&self.paths.sidecar, &self.sidecar)
    }

    /// Marks the session `status` in the sidecar and fsyncs everything.
    fn finish(&mut self, status: SessionStatus, timing: TimingSummary) -> Result<(), SessionError> {
        let now = utc_now();
        self.log(&serde_json::json!({"event": "run_end", "status": status, "wall_time": now, "timing": timing}))?;
        self.events.sync()?;
        self.csv.sync()?;
        self.sidecar.status = status;
        self.sidecar.ended = Some(now.clone());
        if let Some(run) = self.sidecar.runs.last_mut() {
            run.status = status;
            run.ended = Some(now);
            run.timing = Some(timing);
        }
        write_sidecar(&self.paths.sidecar, &self.sidecar)
    }
}

/// One CSV row, newline-terminated.
fn csv_row(
    subject: &SubjectId,
    session: u32,
    run: u32,
    r: &TrialRecord,
    flags: &std::collections::BTreeSet<String>,
) -> Vec<u8> {
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
    let fields = [
        subject.to_string(),
        session.to_string(),
        run.to_string(),
        r.trial.to_string(),
        r.layout.clone(),
        r.condition.to_string(),
        r.image.clone(),
        r.outcome.name().to_string(),
        u8::from(r.hit()).to_string(),
        opt(r.rt_s),
        r.misclicks.to_string(),
        opt(r.click_x_px),
        opt(r.click_y_px),
        r.calibration_rt_s.to_string(),
        r.calibration_misses.to_string(),
        r.onset_s.to_string(),
        r.offset_s.to_string(),
        r.frames.to_string(),
        r.dropped_frames.to_string(),
        opt(r.max_frame_interval_s),
        u8::from(r.practice).to_string(),
        opt(r.movement_onset_s),
        opt(r.path_length_px),
        opt(r.path_efficiency),
        join_flags(&r.flags, flags),
    ];
    csv_line(&fields)
}

/// The `flags` column: the trial machine's words and the session's
/// (`Session::flag_trial`), sorted, once each, `;`-separated.
fn join_flags(machine: &[String], session: &std::collections::BTreeSet<String>) -> String {
    let all: std::collections::BTreeSet<&str> = machine
        .iter()
        .map(String::as_str)
        .chain(session.iter().map(String::as_str))
        .collect();
    all.into_iter().collect::<Vec<_>>().join(";")
}

fn csv_line<S: AsRef<[u8]>>(fields: &[S]) -> Vec<u8> {
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    w.write_record(fields)
        .expect("writing to a Vec cannot fail");
    w.into_inner().expect("writing to a Vec cannot fail")
}

/// `text` as one complete gzip member.
fn gzip_member(text: &str) -> Vec<u8> {
    use flate2::write::GzEncoder;
    let mut e = GzEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(text.as_bytes())
        .expect("writing to a Vec cannot fail");
    e.finish().expect("writing to a Vec cannot fail")
}

/// The cursor file's header as a gzip member.
fn cursor_header() -> Vec<u8> {
    gzip_member(&format!("{}\n", CURSOR_COLUMNS.join("\t")))
}

/// One trial's cursor samples as a gzip member of TSV rows.
fn cursor_member(r: &TrialRecord) -> Vec<u8> {
    let mut text = String::with_capacity(r.cursor.len() * 32);
    for c in &r.cursor {
        text.push_str(&format!(
            "{}\t{}\t{:.6}\t{:.2}\t{:.2}\n",
            r.trial,
            c.screen.name(),
            c.t_s,
            c.x_px,
            c.y_px
        ));
    }
    gzip_member(&text)
}

/// The sidecar as pretty JSON, atomically replacing the old one (which is
/// left intact if the write fails, e.g. on a full disk).
fn write_sidecar(path: &Path, sidecar: &Sidecar) -> Result<(), SessionError> {
    Ok(atomic::write_file(path, &sidecar_bytes(sidecar))?)
}

fn sidecar_bytes(sidecar: &Sidecar) -> Vec<u8> {
    let mut text = serde_json::to_vec_pretty(sidecar).expect("sidecars serialise");
    text.push(b'\n');
    text
}

/// Moves `bytes[keep..]` of `path` into a new side file `<path>.torn-<k>`
/// (fsync'ed) and truncates `path` to `keep` bytes. Returns the side file.
fn move_tail_aside(
    path: &Path,
    file: &mut File,
    bytes: &[u8],
    keep: usize,
) -> Result<PathBuf, SessionError> {
    let (side, mut side_file) = (1..)
        .map(|k| PathBuf::from(format!("{}.torn-{k}", path.display())))
        .find_map(
            |side| match OpenOptions::new().write(true).create_new(true).open(&side) {
                Ok(f) => Some(Ok((side, f))),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => None,
                Err(e) => Some(Err(io_error(&side, e))),
            },
        )
        .expect("some side-file name is free")?;
    side_file
        .write_all(&bytes[keep..])
        .and_then(|()| side_file.sync_all())
        .map_err(|e| io_error(&side, e))?;
    sync_dir(&side)?;
    file.set_len(keep as u64)
        .and_then(|()| file.seek(SeekFrom::End(0)).map(drop))
        .and_then(|()| file.sync_all())
        .map_err(|e| io_error(path, e))?;
    Ok(side)
}

fn sync_dir(path: &Path) -> Result<(), SessionError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    Ok(atomic::sync_folder(dir)?)
}

fn read_for_repair(path: &Path) -> Result<(File, Vec<u8>), SessionError> {
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
        .map_err(|e| io_error(path, e))?;
    let mut bytes = Vec::new();
    file.read_to_end(&mut bytes)
        .map_err(|e| io_error(path, e))?;
    Ok((file, bytes))
}

/// If `path` does not end with a newline, moves the bytes after its last
/// newline into a new side file `<path>.torn-<k>` (fsync'ed) and truncates
/// `path` to its last complete line. Returns the side file, if any.
pub fn repair_torn_line(path: &Path) -> Result<Option<PathBuf>, SessionError> {
    let (mut file, bytes) = read_for_repair(path)?;
    if bytes.is_empty() || bytes.ends_with(b"\n") {
        return Ok(None);
    }
    let keep = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    move_tail_aside(path, &mut file, &bytes, keep).map(Some)
}

/// For the event log: if its last line is not a JSON object (garbage
/// written by a dying process or a disk error), moves it into a side file
/// like a torn line. Call after [`repair_torn_line`].
pub fn repair_garbage_line(path: &Path) -> Result<Option<PathBuf>, SessionError> {
    let (mut file, bytes) = read_for_repair(path)?;
    let body = bytes.strip_suffix(b"\n").unwrap_or(&bytes);
    if body.is_empty() {
        return Ok(None);
    }
    let start = body.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let parses =
        serde_json::from_slice::<serde_json::Map<String, serde_json::Value>>(&body[start..])
            .is_ok();
    if parses {
        return Ok(None);
    }
    move_tail_aside(path, &mut file, &bytes, start).map(Some)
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

/// Cuts the cursor file back to its complete gzip members that belong to
/// trials `1..=recorded` (plus the header member), moving the rest (a torn
/// member, or the path of a trial whose CSV row never reached the disk)
/// into a side file. Returns the side file, if any.
pub fn repair_cursor_file(path: &Path, recorded: usize) -> Result<Option<PathBuf>, SessionError> {
    let (mut file, bytes) = read_for_repair(path)?;
    let mut keep = 0;
    for (text, end) in cursor_members(&bytes) {
        let first = text.split(['\t', '\n']).next().unwrap_or("");
        let belongs = first == "trial" || first.parse::<usize>().is_ok_and(|t| t <= recorded);
        if !belongs {
            break;
        }
        keep = end;
    }
    if keep == bytes.len() {
        return Ok(None);
    }
    move_tail_aside(path, &mut file, &bytes, keep).map(Some)
}

/// The trials recorded in a session CSV, checked against the schedule:
/// rows must be trials 1, 2, ... in order with the scheduled layout and
/// condition. Returns how many there are.
fn recorded_trials(path: &Path, schedule: &[ScheduleEntry]) -> Result<usize, SessionError> {
    let file = File::open(path).map_err(|e| io_error(path, e))?;
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(file);
    let parse_error = |line: usize, message: String| SessionError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let header = reader
        .headers()
        .map_err(|e| parse_error(1, e.to_string()))?
        .clone();
    if header.iter().ne(COLUMNS) {
        return Err(parse_error(
            1,
            format!(
                "header {:?}, expected {}",
                header.iter().collect::<Vec<_>>(),
                COLUMNS.join(",")
            ),
        ));
    }
    let mut n = 0;
    for (i, row) in reader.records().enumerate() {
        let line = i + 2;
        let row = row.map_err(|e| parse_error(line, e.to_string()))?;
        let Some(expected) = schedule.get(n) else {
            return Err(parse_error(
                line,
                format!("more rows than the {} scheduled trials", schedule.len()),
            ));
        };
        let (trial, layout, condition) = (&row[3], &row[4], &row[5]);
        if trial != expected.trial.to_string()
            || layout != expected.layout
            || condition != expected.condition.name()
        {
            return Err(parse_error(
                line,
                format!(
                    "trial {trial} layout {layout} condition {condition}, but the schedule has trial {} layout {} condition {}",
                    expected.trial, expected.layout, expected.condition
                ),
            ));
        }
        n += 1;
    }
    Ok(n)
}

/// A session being run: its trial machine and its files, kept in step.
#[derive(Debug)]
pub struct Session {
    machine: TrialMachine,
    writer: SessionWriter,
    timing: TimingStats,
    /// A screen was asked for since the last frame.
    new_screen: bool,
    consent: Option<(PathBuf, String)>,
}

impl Session {
    /// Starts session `session` of `subject`: takes the session's lock,
    /// creates its files and refuses if any exists. Call
    /// [`Session::begin`] next.
    pub fn start(
        experiment: &Experiment,
        stimuli: &StimulusSet,
        subject: &SubjectId,
        session: u32,
        setup: RunSetup,
    ) -> Result<Session, SessionError> {
        let (schedule, planned, entries) = plan(experiment, stimuli, subject, session)?;
        let paths = SessionPaths::new(&setup.data_dir, subject, session);
        std::fs::create_dir_all(&setup.data_dir).map_err(|e| io_error(&setup.data_dir, e))?;
        let exists = |path: &PathBuf| SessionError::Exists {
            path: path.clone(),
            subject: subject.clone(),
            session,
        };
        if let Some(path) = paths.data_files().into_iter().find(|p| p.exists()) {
            return Err(exists(path));
        }
        let lock = SessionLock::acquire(&paths)?;
        let started = utc_now();
        let practice_trials = entries.iter().filter(|e| e.practice).count();
        let sidecar = Sidecar {
            software: software_version(),
            pilot: setup.pilot,
            subject: subject.clone(),
            session,
            experiment: ExperimentRecord {
                path: absolute(&experiment.path),
                sha256: experiment.sha256.clone(),
                definition: experiment.definition.clone(),
            },
            stimulus_set: StimulusSetRecord {
                dir: absolute(&stimuli.dir),
                manifest_sha256: stimuli.manifest_sha256.clone(),
                generator: stimuli.manifest.generator.clone(),
                width_px: stimuli.manifest.width_px,
                height_px: stimuli.manifest.height_px,
            },
            seed: schedule.seed,
            assignment: schedule.assignment,
            rng: schedule.rng,
            schedule: entries,
            started: started.clone(),
            ended: None,
            status: SessionStatus::Running,
            runs: vec![RunRecord {
                run: 1,
                started,
                ended: None,
                status: SessionStatus::Running,
                first_trial: 1,
                geometry: setup.geometry,
                display: setup.display,
                timing: None,
                took_over_lock_of_pid: lock.took_over_pid,
            }],
            repaired: Vec::new(),
            participant: setup.participant,
            consent: None,
            practice_trials,
            preview_image: experiment
                .preview_image
                .as_ref()
                .map(|p| PreviewImageRecord {
                    path: absolute(&p.path),
                    sha256: p.sha256.clone(),
                }),
        };
        // The sidecar first, exclusively: of two starts racing past the
        // lock (they cannot, but a copied folder might), one fails here,
        // and a crash before the CSV exists leaves a session that `resume`
        // can continue.
        atomic::create_new(&paths.sidecar, &sidecar_bytes(&sidecar)).map_err(|e| {
            if e.is_already_exists() {
                exists(&paths.sidecar)
            } else {
                e.into()
            }
        })?;
        let (csv, events, cursor) = create_data_files(&paths).map_err(|e| match e {
            SessionError::Io { source, .. }
                if source.kind() == std::io::ErrorKind::AlreadyExists =>
            {
                exists(&paths.csv)
            }
            e => e,
        })?;
        let writer = SessionWriter {
            paths,
            csv,
            events,
            cursor,
            sidecar,
            run: 1,
            flags: Default::default(),
            _lock: lock,
        };
        Ok(Session::assemble(
            experiment,
            setup.geometry,
            planned,
            0,
            writer,
        ))
    }

    /// Resumes session `session` of `subject` at its first unfinished
    /// trial. Refuses when another process holds the session, when it does
    /// not exist, is complete or was declined, or when the experiment file
    /// or stimulus manifest changed. Repairs a torn or garbage last line of
    /// the CSV and the event log and the cursor file (keeping the cut bytes
    /// in side files) and marks unfinished earlier runs `interrupted`.
    pub fn resume(
        experiment: &Experiment,
        stimuli: &StimulusSet,
        subject: &SubjectId,
        session: u32,
        setup: RunSetup,
    ) -> Result<Session, SessionError> {
        let paths = SessionPaths::new(&setup.data_dir, subject, session);
        if !paths.sidecar.exists() {
            return Err(SessionError::NothingToResume {
                path: paths.sidecar.clone(),
            });
        }
        let lock = SessionLock::acquire(&paths)?;
        let mut sidecar = Sidecar::read(&paths.sidecar)?;
        match sidecar.status {
            SessionStatus::Complete => {
                return Err(SessionError::AlreadyComplete {
                    path: paths.sidecar.clone(),
                })
            }
            SessionStatus::Declined => {
                return Err(SessionError::Declined {
                    path: paths.sidecar.clone(),
                })
            }
            _ => {}
        }
        if sidecar.experiment.sha256 != experiment.sha256 {
            return Err(SessionError::Changed {
                what: format!("experiment file {}", experiment.path.display()),
                expected: sidecar.experiment.sha256,
                found: experiment.sha256.clone(),
            });
        }
        if sidecar.stimulus_set.manifest_sha256 != stimuli.manifest_sha256 {
            return Err(SessionError::Changed {
                what: format!(
                    "stimulus manifest {}",
                    stimuli.dir.join(MANIFEST_FILE).display()
                ),
                expected: sidecar.stimulus_set.manifest_sha256,
                found: stimuli.manifest_sha256.clone(),
            });
        }
        let now = experiment.preview_image.as_ref().map(|p| p.sha256.as_str());
        if let (Some(was), Some(now)) = (&sidecar.preview_image, now) {
            if was.sha256 != now {
                return Err(SessionError::Changed {
                    what: format!("preview image {}", was.path.display()),
                    expected: was.sha256.clone(),
                    found: now.to_string(),
                });
            }
        }
        let (_, planned, entries) = plan(experiment, stimuli, subject, session)?;
        if entries != sidecar.schedule {
            return Err(SessionError::ScheduleChanged {
                path: paths.sidecar.clone(),
            });
        }
        // A crash right after the sidecar was created leaves no CSV or log.
        for path in [&paths.csv, &paths.events] {
            if !path.exists() {
                AppendFile::create_new(path)?.sync()?;
            }
        }
        if !paths.cursor.exists() {
            let mut cursor = AppendFile::create_new(&paths.cursor)?;
            cursor.sync()?;
        }
        for path in [&paths.csv, &paths.events] {
            if let Some(side) = repair_torn_line(path)? {
                sidecar.repaired.push(side);
            }
        }
        if let Some(side) = repair_garbage_line(&paths.events)? {
            sidecar.repaired.push(side);
        }
        let mut csv = AppendFile::open_existing(&paths.csv)?;
        if std::fs::metadata(&paths.csv)
            .map_err(|e| io_error(&paths.csv, e))?
            .len()
            == 0
        {
            // No header yet: the CSV was never written or the crash tore the header.
            csv.append(&csv_line(&COLUMNS))?;
            csv.sync()?;
        }
        let done = recorded_trials(&paths.csv, &sidecar.schedule)?;
        let last_recorded = done.checked_sub(1).map_or(0, |i| sidecar.schedule[i].trial);
        if let Some(side) = repair_cursor_file(&paths.cursor, last_recorded)? {
            sidecar.repaired.push(side);
        }
        let mut cursor = AppendFile::open_existing(&paths.cursor)?;
        if std::fs::metadata(&paths.cursor)
            .map_err(|e| io_error(&paths.cursor, e))?
            .len()
            == 0
        {
            cursor.append(&cursor_header())?;
            cursor.sync()?;
        }
        for run in &mut sidecar.runs {
            if run.status == SessionStatus::Running {
                run.status = SessionStatus::Interrupted;
            }
        }
        let run = sidecar.runs.iter().map(|r| r.run).max().unwrap_or(0) + 1;
        sidecar.status = SessionStatus::Running;
        sidecar.ended = None;
        sidecar.runs.push(RunRecord {
            run,
            started: utc_now(),
            ended: None,
            status: SessionStatus::Running,
            first_trial: done + 1,
            geometry: setup.geometry,
            display: setup.display,
            timing: None,
            took_over_lock_of_pid: lock.took_over_pid,
        });
        write_sidecar(&paths.sidecar, &sidecar)?;
        let events = AppendFile::open_existing(&paths.events)?;
        let writer = SessionWriter {
            paths,
            csv,
            events,
            cursor,
            sidecar,
            run,
            flags: Default::default(),
            _lock: lock,
        };
        Ok(Session::assemble(
            experiment,
            setup.geometry,
            planned,
            done,
            writer,
        ))
    }

    fn assemble(
        experiment: &Experiment,
        geometry: Geometry,
        planned: Vec<PlannedTrial>,
        first: usize,
        writer: SessionWriter,
    ) -> Session {
        let d = &experiment.definition;
        let flow = FlowPlan::from_definition(d, experiment.consent_text.as_deref());
        let ask_consent = writer.sidecar.consent.as_ref().is_none_or(|c| !c.agreed);
        let machine = TrialMachine::new(
            d.calibration.clone(),
            d.trial.clone(),
            geometry,
            planned,
            first,
        )
        .with_flow(flow, ask_consent);
        let consent = match (&d.consent, &experiment.consent_text) {
            (Some(c), Some(text)) => Some((c.text_file.clone(), text.clone())),
            _ => None,
        };
        Session {
            machine,
            writer,
            timing: TimingStats::default(),
            new_screen: true,
            consent,
        }
    }

    /// Logs the run's start and returns the first actions (the consent
    /// page or the instructions).
    pub fn begin(&mut self) -> Result<Vec<Action>, SessionError> {
        let first_trial = self.machine.current_trial().map(|t| t.trial);
        let practice_done = self.machine.current_trial().is_none_or(|t| !t.practice);
        self.writer.log(&serde_json::json!({
            "event": "run_start",
            "wall_time": utc_now(),
            "first_trial": first_trial,
            "practice_done": practice_done,
            "software": software_version(),
        }))?;
        let actions = self.machine.start();
        self.carry_out(actions)
    }

    /// Feeds an event to the trial machine, writes what it records and logs,
    /// and returns the actions left for the caller (`Show`, `WarpCursor`,
    /// `Record` for information, `Finish`). Once this returns, a recorded
    /// trial is on disk. After the session finished, only the end screen's
    /// first frame is still logged.
    pub fn handle(&mut self, event: Event) -> Result<Vec<Action>, SessionError> {
        if self.machine.is_finished() {
            if let Event::FramePresented { t_ns } = event {
                let actions = self.machine.end_frame(t_ns);
                if !actions.is_empty() {
                    let actions = self.carry_out(actions)?;
                    self.writer.events.sync()?;
                    return Ok(actions);
                }
            }
            return Ok(Vec::new());
        }
        if let Event::FramePresented { t_ns } = event {
            self.timing.frame(t_ns, self.new_screen);
            self.new_screen = false;
        }
        let actions = self.machine.handle(event);
        self.carry_out(actions)
    }

    fn carry_out(&mut self, actions: Vec<Action>) -> Result<Vec<Action>, SessionError> {
        let mut left = Vec::with_capacity(actions.len());
        for action in actions {
            match &action {
                Action::Log(entry) => {
                    self.writer.log(entry)?;
                    if let (LogEntry::Consent { agreed, .. }, Some(consent)) =
                        (entry, &self.consent)
                    {
                        self.writer.consent(*agreed, consent)?;
                    }
                    continue;
                }
                Action::Record(record) => {
                    self.writer.record(record)?;
                    self.timing.latencies_s.push(record.onset_latency_s);
                    self.timing
                        .dropped
                        .push((record.trial, record.dropped_frames));
                }
                Action::Finish(status) => {
                    let summary = self.timing.summary(self.machine.geometry().refresh_hz);
                    self.writer.finish(*status, summary)?;
                }
                Action::Show(_) => self.new_screen = true,
                Action::WarpCursor { .. } => {}
            }
            left.push(action);
        }
        Ok(left)
    }

    /// Adds `word` (letters, digits and `-`) to the `flags` column of trial
    /// `trial` when it is recorded in this run, e.g. `client-mismatch` when
    /// an online client showed what the trial machine did not ask for.
    /// Words are written sorted, once each, `;`-separated.
    pub fn flag_trial(&mut self, trial: usize, word: &str) {
        debug_assert!(word.chars().all(|c| c.is_ascii_alphanumeric() || c == '-'));
        self.writer
            .flags
            .entry(trial)
            .or_default()
            .insert(word.to_string());
    }

    /// The trial machine (for its deadline, current trial and geometry).
    #[must_use]
    pub fn machine(&self) -> &TrialMachine {
        &self.machine
    }

    /// Tells the trial machine the display changed.
    pub fn set_geometry(&mut self, geometry: Geometry) {
        self.machine.set_geometry(geometry);
    }

    /// The session's files.
    #[must_use]
    pub fn paths(&self) -> &SessionPaths {
        &self.writer.paths
    }

    /// The sidecar as last written.
    #[must_use]
    pub fn sidecar(&self) -> &Sidecar {
        &self.writer.sidecar
    }

    /// The run number.
    #[must_use]
    pub fn run(&self) -> u32 {
        self.writer.run
    }

    /// The timing summary of this run so far.
    #[must_use]
    pub fn timing(&self) -> TimingSummary {
        self.timing.summary(self.machine.geometry().refresh_hz)
    }
}

/// Creates the CSV (with its header), the event log and the cursor file
/// (with its header member), all new.
fn create_data_files(
    paths: &SessionPaths,
) -> Result<(AppendFile, AppendFile, AppendFile), SessionError> {
    let mut csv = AppendFile::create_new(&paths.csv)?;
    csv.append(&csv_line(&COLUMNS))?;
    csv.sync()?;
    let events = AppendFile::create_new(&paths.events)?;
    let mut cursor = AppendFile::create_new(&paths.cursor)?;
    cursor.append(&cursor_header())?;
    cursor.sync()?;
    sync_dir(&paths.csv)?;
    Ok((csv, events, cursor))
}

/// The schedule, the trials as the machine runs them (practice first), and
/// the sidecar's list.
fn plan(
    experiment: &Experiment,
    stimuli: &StimulusSet,
    subject: &SubjectId,
    session: u32,
) -> Result<(Schedule, Vec<PlannedTrial>, Vec<ScheduleEntry>), SessionError> {
    let d = &experiment.definition;
    let schedule = Schedule::build(d.seed, subject, session, &stimuli.layouts, d.assignment)?;
    let practice_layouts = experiment
        .split_layouts(&stimuli.manifest)
        .map_err(|e| SessionError::Practice(e.to_string()))?
        .1;
    let practice = practice_layouts.iter().enumerate().map(|(i, layout)| {
        let condition = d.practice.conditions[i % d.practice.conditions.len()];
        (true, layout.clone(), condition)
    });
    let main = schedule
        .trials
        .iter()
        .map(|t| (false, t.layout.clone(), t.condition));
    let mut planned = Vec::with_capacity(schedule.trials.len() + practice_layouts.len());
    let mut entries = Vec::with_capacity(planned.capacity());
    for (i, (is_practice, layout, condition)) in practice.chain(main).enumerate() {
        let image = stimuli.manifest.image(&layout, condition).ok_or_else(|| {
            SessionError::MissingImage {
                dir: stimuli.dir.clone(),
                layout: layout.clone(),
                condition,
            }
        })?;
        planned.push(PlannedTrial {
            trial: i + 1,
            practice: is_practice,
            layout: layout.clone(),
            condition,
            image: image.file.clone(),
            target: image.target.clone(),
        });
        entries.push(ScheduleEntry {
            trial: i + 1,
            layout,
            condition,
            image: image.file.clone(),
            image_sha256: image.sha256.clone(),
            practice: is_practice,
        });
    }
    Ok((schedule, planned, entries))
}

fn absolute(path: &Path) -> PathBuf {
    std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_timing_summary_measures_intervals_within_screens_and_names_the_worst_trial() {
        let mut t = TimingStats::default();
        // Screen 1: frames 10 ms apart; screen 2 starts after a 500 ms gap
        // that is not a frame interval; then 20 ms.
        for (ns, new) in [
            (0, true),
            (10, false),
            (20, false),
            (520, true),
            (540, false),
        ] {
            t.frame(ns * 1_000_000, new);
        }
        t.latencies_s = vec![0.03, 0.01, 0.02, 0.05];
        t.dropped = vec![(1, 0), (2, 3), (3, 3), (4, 1)];
        let s = t.summary(100.0);
        assert_eq!(s.frame_intervals, 3);
        assert!((s.refresh_interval_mean_s.unwrap() - 0.04 / 3.0).abs() < 1e-12);
        // SD of 10, 10, 20 ms: sqrt(((−10/3)² · 2 + (20/3)²) / 2) ms = 5.7735 ms.
        assert!((s.refresh_interval_sd_s.unwrap() - 0.005_773_5).abs() < 1e-7);
        assert_eq!(s.onset_latency_median_s, Some(0.025));
        assert_eq!(s.onset_latency_max_s, Some(0.05));
        assert_eq!(
            (
                s.dropped_frames,
                s.worst_trial,
                s.worst_trial_dropped_frames
            ),
            (7, Some(2), 3)
        );
        assert!((s.nominal_refresh_interval_s - 0.01).abs() < 1e-15);
        let lines = s.lines();
        assert!(lines.last().unwrap().starts_with("warning:"), "{lines:?}");

        let clean = TimingStats {
            dropped: vec![(1, 0)],
            ..TimingStats::default()
        }
        .summary(60.0);
        assert_eq!(clean.worst_trial, None);
        assert!(clean.lines().iter().all(|l| !l.starts_with("warning")));
    }
}
