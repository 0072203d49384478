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
//!   first), consent, participant information (only once given, after
//!   consent: [`Session::give_participant`]), software version, display,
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
//! A participant who declines consent leaves only the sidecar, reduced to
//! the study, the subject number, the times and the declined consent
//! ([`Sidecar::declined`]); the CSV, the event log and the cursor file are
//! removed (the lock file, which names the process that ran the session,
//! stays).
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
//!
//! The parts: [`format`](mod@format) (names, columns, sidecar records and
//! the readers every consumer of session files uses), `writer`
//! (appending and fsync'ing while a session runs), `repair` (what a
//! resume does to a crashed session's files), `lock` ([`SessionLock`])
//! and `timing` ([`TimingSummary`]). This file holds [`Session`], which
//! keeps the trial machine and the files in step.

pub mod format;
mod lock;
mod repair;
mod timing;
mod writer;

use std::path::{Path, PathBuf};

pub use format::{
    cursor_members, ConsentRecord, ExperimentRecord, PreviewImageRecord, RunRecord, ScheduleEntry,
    SessionMode, SessionPaths, Sidecar, StimulusSetRecord, COLUMNS, CURSOR_COLUMNS,
};
pub use lock::SessionLock;
pub use repair::{repair_cursor_file, repair_garbage_line, repair_torn_line};
pub use timing::TimingSummary;

use super::definition::ParticipantField;
use super::definition::{Experiment, StimulusSet};
use super::flow::FlowPlan;
use super::participant::{check_complete, parse_value, InfoError, ParticipantInfo};
use super::schedule::{Schedule, ScheduleError, SubjectId};
use super::trial::{Action, Event, Geometry, LogEntry, PlannedTrial, SessionStatus, TrialMachine};
use crate::atomic::{self, AtomicError};
use crate::condition::Condition;
use crate::provenance::{software_version, utc_now};
use crate::stimuli::manifest::MANIFEST_FILE;
use repair::recorded_trials;
use timing::TimingStats;
use writer::{
    create_data_files, csv_line, cursor_header, sidecar_bytes, write_sidecar, AppendFile,
    SessionWriter,
};

/// How a run is set up: where data goes and what the display is.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSetup {
    /// The data folder (the experiment's, or a pilot folder).
    pub data_dir: PathBuf,
    /// Mark the session as produced by a simulated observer.
    pub pilot: bool,
    /// Where the session runs (recorded in the sidecar).
    pub mode: SessionMode,
    /// The display geometry.
    pub geometry: Geometry,
    /// Free-form display facts for the sidecar.
    pub display: serde_json::Value,
    /// Participant values known before the session starts (a simulated
    /// observer's): held in memory, never written before consent, and
    /// stored with the values given at the participant fields screen
    /// ([`Session::give_participant`]).
    pub participant: ParticipantInfo,
}

impl RunSetup {
    /// A setup for a real subject with no extra display facts.
    #[must_use]
    pub fn new(data_dir: PathBuf, geometry: Geometry) -> RunSetup {
        RunSetup {
            data_dir,
            pilot: false,
            mode: SessionMode::Lab,
            geometry,
            display: serde_json::Value::Null,
            participant: ParticipantInfo::new(),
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
    /// The participant information given does not fit the experiment's
    /// fields.
    #[error(transparent)]
    Participant(#[from] InfoError),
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

pub(super) fn io_error(path: &Path, source: std::io::Error) -> SessionError {
    SessionError::Io {
        path: path.to_path_buf(),
        source,
    }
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
    /// The experiment's participant fields.
    fields: Vec<ParticipantField>,
    /// Values known before the session started ([`RunSetup::participant`]).
    known: ParticipantInfo,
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
            mode: Some(setup.mode),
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
            // Nothing personal before consent: given at the fields screen.
            participant: ParticipantInfo::new(),
            participant_given: None,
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
            declined: false,
            _lock: lock,
        };
        Ok(Session::assemble(
            experiment,
            setup.geometry,
            planned,
            0,
            writer,
            setup.participant,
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
            declined: false,
            _lock: lock,
        };
        Ok(Session::assemble(
            experiment,
            setup.geometry,
            planned,
            done,
            writer,
            setup.participant,
        ))
    }

    fn assemble(
        experiment: &Experiment,
        geometry: Geometry,
        planned: Vec<PlannedTrial>,
        first: usize,
        writer: SessionWriter,
        known: ParticipantInfo,
    ) -> Session {
        let d = &experiment.definition;
        let flow = FlowPlan::from_definition(d, experiment.consent_text.as_deref());
        let ask_consent = writer.sidecar.consent.as_ref().is_none_or(|c| !c.agreed);
        // Sessions written before the fields followed consent stored them
        // at the start, with no time.
        let fields_given =
            writer.sidecar.participant_given.is_some() || !writer.sidecar.participant.is_empty();
        let machine = TrialMachine::new(
            d.calibration.clone(),
            d.trial.clone(),
            geometry,
            planned,
            first,
        )
        .with_flow(flow, ask_consent)
        .with_fields_given(fields_given);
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
            fields: d.participant.fields.clone(),
            known,
        }
    }

    /// Whether the session waits for the participant fields
    /// ([`Screen::ParticipantFields`](super::trial::Screen::ParticipantFields)
    /// is up).
    #[must_use]
    pub fn awaits_participant(&self) -> bool {
        self.machine.awaits_fields()
    }

    /// The experiment's participant fields.
    #[must_use]
    pub fn participant_fields(&self) -> &[ParticipantField] {
        &self.fields
    }

    /// The participant fields were given at `t_ns`: `info` (with any values
    /// known before the start, [`RunSetup::participant`]) is checked against
    /// the experiment's fields, stored in the sidecar (atomically: this is
    /// the first time it holds anything personal, after consent), and the
    /// session goes on to the instructions. Does nothing unless the fields
    /// screen is up.
    ///
    /// # Errors
    /// [`SessionError::Participant`] when a value does not fit its field or
    /// a required one is missing (nothing is written; the screen stays);
    /// the sidecar or the event log could not be written.
    pub fn give_participant(
        &mut self,
        info: ParticipantInfo,
        t_ns: u64,
    ) -> Result<Vec<Action>, SessionError> {
        if !self.machine.awaits_fields() {
            return Ok(Vec::new());
        }
        let mut all = self.known.clone();
        all.extend(info);
        for (name, value) in &all {
            let field = self
                .fields
                .iter()
                .find(|f| &f.name == name)
                .ok_or_else(|| InfoError::UnknownField {
                    name: name.clone(),
                    fields: self
                        .fields
                        .iter()
                        .map(|f| f.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", "),
                })?;
            parse_value(field, &value.to_string()).map_err(|message| InfoError::Invalid {
                name: name.clone(),
                message,
            })?;
        }
        check_complete(&self.fields, &all)?;
        self.writer.participant(all)?;
        let actions = self.machine.participant_given(t_ns);
        self.carry_out(actions)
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

/// The schedule, the trials as the machine runs them (practice first), and
/// the sidecar's list.
fn plan(
    experiment: &Experiment,
    stimuli: &StimulusSet,
    subject: &SubjectId,
    session: u32,
) -> Result<(Schedule, Vec<PlannedTrial>, Vec<ScheduleEntry>), SessionError> {
    let d = &experiment.definition;
    let conditions = stimuli.manifest.condition_set().conditions();
    let schedule = Schedule::build(
        d.seed,
        subject,
        session,
        &stimuli.layouts,
        &conditions,
        d.assignment,
    )?;
    let practice_layouts = experiment
        .split_layouts(&stimuli.manifest)
        .map_err(|e| SessionError::Practice(e.to_string()))?
        .1;
    let practice_conditions = experiment
        .practice_conditions(&stimuli.manifest.condition_set())
        .map_err(|e| SessionError::Practice(e.to_string()))?;
    let practice = practice_layouts.iter().enumerate().map(|(i, layout)| {
        let condition = practice_conditions[i % practice_conditions.len()];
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
