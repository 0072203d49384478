//! A subject's session on disk: the trial CSV, the JSON sidecar and the
//! event log, written so that nothing a subject produced is lost or
//! overwritten.
//!
//! Files, in the experiment's data folder, for subject `<id>` and session `<n>`:
//!
//! - `sub-<id>_ses-<n>.csv`: one row per finished trial ([`COLUMNS`]), each
//!   appended, flushed and fsync'ed the moment the trial ends.
//! - `sub-<id>_ses-<n>.json`: the [`Sidecar`]: experiment and manifest
//!   SHA-256, seed and random stream, the full schedule, software version,
//!   display, start and end times and status. Replaced atomically (write,
//!   fsync, rename) whenever it changes.
//! - `sub-<id>_ses-<n>_events.jsonl`: the event log, one JSON object a line:
//!   every screen's onset, every click and key, timeouts, pauses, runs
//!   starting and ending, with the presenter's monotonic `t_ns`.
//!
//! [`Session::start`] refuses when any of the three exists.
//! [`Session::resume`] continues a session that is not complete: it checks
//! that the experiment file and the stimulus manifest are byte-for-byte those
//! the session started with, rebuilds the same schedule, moves a torn last
//! line (a crash mid-write) into a side file `<file>.torn-<k>` instead of
//! dropping it, and runs the remaining trials from the first unfinished one.
//! Each start or resume is a *run*; times in the CSV and event log are on
//! that run's clock.
//!
//! Two processes running the same session at once are not detected.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::definition::{Assignment, Definition, Experiment, StimulusSet};
use super::schedule::{RngRecord, Schedule, ScheduleError, SubjectId};
use super::trial::{
    Action, Event, Geometry, PlannedTrial, SessionStatus, TrialMachine, TrialRecord,
};
use crate::condition::Condition;
use crate::provenance::{software_version, utc_now};
use crate::stimuli::manifest::MANIFEST_FILE;

/// The CSV columns, in order.
pub const COLUMNS: [&str; 21] = [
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
    "flags",
];

/// The three files of one session.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SessionPaths {
    /// The trial CSV.
    pub csv: PathBuf,
    /// The JSON sidecar.
    pub sidecar: PathBuf,
    /// The event log (JSON lines).
    pub events: PathBuf,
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
        }
    }

    fn all(&self) -> [&PathBuf; 3] {
        [&self.csv, &self.sidecar, &self.events]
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
        }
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

/// Writes a session's three files for [`Session`].
#[derive(Debug)]
struct SessionWriter {
    paths: SessionPaths,
    csv: AppendFile,
    events: AppendFile,
    sidecar: Sidecar,
    run: u32,
    /// Words for the `flags` column of trials not yet recorded, by trial.
    flags: std::collections::BTreeMap<usize, std::collections::BTreeSet<String>>,
}

impl SessionWriter {
    /// The files written.
    #[must_use]
    fn paths(&self) -> &SessionPaths {
        &self.paths
    }

    /// The sidecar as last written.
    #[must_use]
    fn sidecar(&self) -> &Sidecar {
        &self.sidecar
    }

    /// The run number (1 for the start, 2 for the first resume, ...).
    #[must_use]
    fn run(&self) -> u32 {
        self.run
    }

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

    /// Appends one trial's row to the CSV and fsyncs it and the event log.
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
        self.csv.append(&row)?;
        self.csv.sync()
    }

    /// Marks the session `status` in the sidecar and fsyncs everything.
    fn finish(&mut self, status: SessionStatus) -> Result<(), SessionError> {
        let now = utc_now();
        self.log(&serde_json::json!({"event": "run_end", "status": status, "wall_time": now}))?;
        self.events.sync()?;
        self.csv.sync()?;
        self.sidecar.status = status;
        self.sidecar.ended = Some(now.clone());
        if let Some(run) = self.sidecar.runs.last_mut() {
            run.status = status;
            run.ended = Some(now);
        }
        write_atomically(&self.paths.sidecar, &self.sidecar)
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
        flags
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>()
            .join(";"),
    ];
    csv_line(&fields)
}

fn csv_line<S: AsRef<[u8]>>(fields: &[S]) -> Vec<u8> {
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    w.write_record(fields)
        .expect("writing to a Vec cannot fail");
    w.into_inner().expect("writing to a Vec cannot fail")
}

/// Writes `value` as pretty JSON to `path` via a temporary file, fsync and
/// rename, so `path` always holds a complete sidecar.
fn write_atomically(path: &Path, value: &impl Serialize) -> Result<(), SessionError> {
    let tmp = write_temporary(path, value)?;
    std::fs::rename(&tmp, path).map_err(|e| io_error(path, e))?;
    sync_dir(path)
}

/// Like [`write_atomically`], but fails with `AlreadyExists` instead of
/// replacing an existing `path` (a hard link is created exclusively).
fn create_atomically(path: &Path, value: &impl Serialize) -> Result<(), SessionError> {
    let tmp = write_temporary(path, value)?;
    let linked = std::fs::hard_link(&tmp, path);
    let removed = std::fs::remove_file(&tmp);
    linked.map_err(|e| io_error(path, e))?;
    removed.map_err(|e| io_error(&tmp, e))?;
    sync_dir(path)
}

/// `value` as pretty JSON in a new fsync'ed file beside `path`; returns its path.
fn write_temporary(path: &Path, value: &impl Serialize) -> Result<PathBuf, SessionError> {
    let mut text = serde_json::to_vec_pretty(value).expect("sidecars serialise");
    text.push(b'\n');
    let tmp = PathBuf::from(format!("{}.{}.tmp", path.display(), std::process::id()));
    let mut file = File::create(&tmp).map_err(|e| io_error(&tmp, e))?;
    file.write_all(&text)
        .and_then(|()| file.sync_all())
        .map_err(|e| io_error(&tmp, e))?;
    Ok(tmp)
}

/// Whether `e` says a file that had to be new already exists.
fn already_exists(e: &SessionError) -> bool {
    matches!(e, SessionError::Io { source, .. } if source.kind() == std::io::ErrorKind::AlreadyExists)
}

fn sync_dir(path: &Path) -> Result<(), SessionError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        File::open(dir)
            .and_then(|d| d.sync_all())
            .map_err(|e| io_error(dir, e))?;
    }
    Ok(())
}

/// If `path` does not end with a newline, moves the bytes after its last
/// newline into a new side file `<path>.torn-<k>` (fsync'ed) and truncates
/// `path` to its last complete line. Returns the side file, if any.
pub fn repair_torn_line(path: &Path) -> Result<Option<PathBuf>, SessionError> {
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
        .map_err(|e| io_error(path, e))?;
    let mut bytes = Vec::new();
    file.read_to_end(&mut bytes)
        .map_err(|e| io_error(path, e))?;
    if bytes.is_empty() || bytes.ends_with(b"\n") {
        return Ok(None);
    }
    let keep = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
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
    Ok(Some(side))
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
}

impl Session {
    /// Starts session `session` of `subject`: creates its three files and
    /// refuses if any exists. Call [`Session::begin`] next.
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
        if let Some(path) = paths.all().into_iter().find(|p| p.exists()) {
            return Err(SessionError::Exists {
                path: path.clone(),
                subject: subject.clone(),
                session,
            });
        }
        let started = utc_now();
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
            }],
            repaired: Vec::new(),
        };
        // The sidecar first, exclusively: of two starts racing, one fails
        // here, and a crash before the CSV exists leaves a session that
        // `resume` can continue.
        let exists = |path: &PathBuf| SessionError::Exists {
            path: path.clone(),
            subject: subject.clone(),
            session,
        };
        create_atomically(&paths.sidecar, &sidecar).map_err(|e| {
            if already_exists(&e) {
                exists(&paths.sidecar)
            } else {
                e
            }
        })?;
        let (csv, events) = create_data_files(&paths).map_err(|e| {
            if already_exists(&e) {
                exists(&paths.csv)
            } else {
                e
            }
        })?;
        let writer = SessionWriter {
            paths,
            csv,
            events,
            sidecar,
            run: 1,
            flags: Default::default(),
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
    /// trial. Refuses when the session does not exist or is complete, or
    /// when the experiment file or stimulus manifest changed. Repairs a torn
    /// last line of the CSV and the event log (keeping the torn bytes).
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
        let mut sidecar = Sidecar::read(&paths.sidecar)?;
        if sidecar.status == SessionStatus::Complete {
            return Err(SessionError::AlreadyComplete {
                path: paths.sidecar.clone(),
            });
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
        let (_, planned, entries) = plan(experiment, stimuli, subject, session)?;
        if entries != sidecar.schedule {
            return Err(SessionError::ScheduleChanged {
                path: paths.sidecar.clone(),
            });
        }
        // A crash right after the sidecar was created leaves no CSV or log.
        if !paths.csv.exists() {
            AppendFile::create_new(&paths.csv)?.sync()?;
        }
        if !paths.events.exists() {
            AppendFile::create_new(&paths.events)?.sync()?;
        }
        for path in [&paths.csv, &paths.events] {
            if let Some(side) = repair_torn_line(path)? {
                sidecar.repaired.push(side);
            }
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
        });
        write_atomically(&paths.sidecar, &sidecar)?;
        let events = AppendFile::open_existing(&paths.events)?;
        let writer = SessionWriter {
            paths,
            csv,
            events,
            sidecar,
            run,
            flags: Default::default(),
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
        let machine = TrialMachine::new(
            d.calibration.clone(),
            d.trial.clone(),
            geometry,
            planned,
            first,
        );
        Session { machine, writer }
    }

    /// Logs the run's start and returns the first actions (the instructions).
    pub fn begin(&mut self) -> Result<Vec<Action>, SessionError> {
        let first_trial = self.machine.current_trial().map(|t| t.trial);
        self.writer.log(&serde_json::json!({
            "event": "run_start",
            "wall_time": utc_now(),
            "first_trial": first_trial,
            "software": software_version(),
        }))?;
        let actions = self.machine.start();
        self.carry_out(actions)
    }

    /// Feeds an event to the trial machine, writes what it records and logs,
    /// and returns the actions left for the caller (`Show`, `WarpCursor`,
    /// `Record` for information, `Finish`). Once this returns, a recorded
    /// trial is on disk.
    pub fn handle(&mut self, event: Event) -> Result<Vec<Action>, SessionError> {
        let actions = self.machine.handle(event);
        self.carry_out(actions)
    }

    fn carry_out(&mut self, actions: Vec<Action>) -> Result<Vec<Action>, SessionError> {
        let mut left = Vec::with_capacity(actions.len());
        for action in actions {
            match &action {
                Action::Log(entry) => {
                    self.writer.log(entry)?;
                    continue;
                }
                Action::Record(record) => self.writer.record(record)?,
                Action::Finish(status) => self.writer.finish(*status)?,
                Action::Show(_) | Action::WarpCursor { .. } => {}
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
        self.writer.paths()
    }

    /// The sidecar as last written.
    #[must_use]
    pub fn sidecar(&self) -> &Sidecar {
        self.writer.sidecar()
    }

    /// The run number.
    #[must_use]
    pub fn run(&self) -> u32 {
        self.writer.run()
    }
}

/// Creates the CSV (with its header) and the event log, both new.
fn create_data_files(paths: &SessionPaths) -> Result<(AppendFile, AppendFile), SessionError> {
    let mut csv = AppendFile::create_new(&paths.csv)?;
    csv.append(&csv_line(&COLUMNS))?;
    csv.sync()?;
    let events = AppendFile::create_new(&paths.events)?;
    sync_dir(&paths.csv)?;
    Ok((csv, events))
}

/// The schedule, the trials as the machine runs them, and the sidecar's list.
fn plan(
    experiment: &Experiment,
    stimuli: &StimulusSet,
    subject: &SubjectId,
    session: u32,
) -> Result<(Schedule, Vec<PlannedTrial>, Vec<ScheduleEntry>), SessionError> {
    let d = &experiment.definition;
    let schedule = Schedule::build(d.seed, subject, session, &stimuli.layouts, d.assignment)?;
    let mut planned = Vec::with_capacity(schedule.trials.len());
    let mut entries = Vec::with_capacity(schedule.trials.len());
    for t in &schedule.trials {
        let image = stimuli
            .manifest
            .image(&t.layout, t.condition)
            .ok_or_else(|| SessionError::MissingImage {
                dir: stimuli.dir.clone(),
                layout: t.layout.clone(),
                condition: t.condition,
            })?;
        planned.push(PlannedTrial {
            trial: t.trial,
            layout: t.layout.clone(),
            condition: t.condition,
            image: image.file.clone(),
            target: image.target.clone(),
        });
        entries.push(ScheduleEntry {
            trial: t.trial,
            layout: t.layout.clone(),
            condition: t.condition,
            image: image.file.clone(),
            image_sha256: image.sha256.clone(),
        });
    }
    Ok((schedule, planned, entries))
}

fn absolute(path: &Path) -> PathBuf {
    std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
}
