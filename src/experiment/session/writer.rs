//! Writing a session's files as it runs: lines appended in one write call
//! each and fsync'ed in an order that keeps a CSV row's events and cursor
//! path on disk before the row ([`SessionWriter`]); the CSV row, the
//! cursor file's gzip members and the sidecar's atomic replacement.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::format::{ConsentRecord, SessionPaths, Sidecar, COLUMNS, CURSOR_COLUMNS};
use super::lock::SessionLock;
use super::timing::TimingSummary;
use super::{io_error, SessionError};
use crate::atomic;
use crate::experiment::participant::ParticipantInfo;
use crate::experiment::schedule::SubjectId;
use crate::experiment::trial::{SessionStatus, TrialRecord};
use crate::provenance::{sha256_hex, utc_now};

/// Appends lines to a file, fsync'ing on request.
#[derive(Debug)]
pub(super) struct AppendFile {
    path: PathBuf,
    file: File,
}

impl AppendFile {
    pub(super) fn create_new(path: &Path) -> Result<AppendFile, SessionError> {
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

    pub(super) fn open_existing(path: &Path) -> Result<AppendFile, SessionError> {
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
    pub(super) fn append(&mut self, bytes: &[u8]) -> Result<(), SessionError> {
        self.file
            .write_all(bytes)
            .and_then(|()| self.file.flush())
            .map_err(|e| io_error(&self.path, e))
    }

    pub(super) fn sync(&mut self) -> Result<(), SessionError> {
        self.file.sync_data().map_err(|e| io_error(&self.path, e))
    }
}

/// Writes a session's files for [`Session`].
#[derive(Debug)]
pub(super) struct SessionWriter {
    pub(super) paths: SessionPaths,
    pub(super) csv: AppendFile,
    pub(super) events: AppendFile,
    pub(super) cursor: AppendFile,
    pub(super) sidecar: Sidecar,
    pub(super) run: u32,
    /// Words for the `flags` column of trials not yet recorded, by trial.
    pub(super) flags: BTreeMap<usize, BTreeSet<String>>,
    /// The participant declined: the session's files are gone but the
    /// sidecar, and nothing more is written.
    pub(super) declined: bool,
    pub(super) _lock: SessionLock,
}

impl SessionWriter {
    /// Appends one line to the event log (flushed, not fsync'ed: the next
    /// recorded trial fsyncs it). `entry` must serialise to a JSON object;
    /// `run` is added to it.
    pub(super) fn log(&mut self, entry: &impl Serialize) -> Result<(), SessionError> {
        if self.declined {
            return Ok(());
        }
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
    pub(super) fn record(&mut self, record: &TrialRecord) -> Result<(), SessionError> {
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
    pub(super) fn consent(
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

    /// Stores the participant information in the sidecar (atomically).
    pub(super) fn participant(&mut self, info: ParticipantInfo) -> Result<(), SessionError> {
        self.sidecar.participant = info;
        self.sidecar.participant_given = Some(utc_now());
        write_sidecar(&self.paths.sidecar, &self.sidecar)
    }

    /// Marks the session `status` in the sidecar and fsyncs everything; a
    /// declined session keeps only that ([`SessionWriter::decline`]).
    pub(super) fn finish(
        &mut self,
        status: SessionStatus,
        timing: TimingSummary,
    ) -> Result<(), SessionError> {
        if status == SessionStatus::Declined {
            return self.decline();
        }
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

impl SessionWriter {
    /// A declined session keeps only that it was declined: the sidecar is
    /// replaced by [`Sidecar::declined`] (the consent answer and times), and
    /// the CSV, the event log, the cursor file and any side file a resume
    /// made are removed — files this session created, holding nothing a
    /// declined participant agreed to give.
    fn decline(&mut self) -> Result<(), SessionError> {
        let mut kept = self.sidecar.declined();
        kept.ended = Some(utc_now());
        write_sidecar(&self.paths.sidecar, &kept)?;
        let removed: Vec<PathBuf> = [&self.paths.csv, &self.paths.events, &self.paths.cursor]
            .into_iter()
            .cloned()
            .chain(self.sidecar.repaired.iter().cloned())
            .collect();
        self.sidecar = kept;
        self.declined = true;
        for path in &removed {
            match std::fs::remove_file(path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(io_error(path, e)),
            }
        }
        sync_dir(&self.paths.sidecar)
    }
}

/// One CSV row, newline-terminated.
fn csv_row(
    subject: &SubjectId,
    session: u32,
    run: u32,
    r: &TrialRecord,
    flags: &BTreeSet<String>,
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
fn join_flags(machine: &[String], session: &BTreeSet<String>) -> String {
    let all: BTreeSet<&str> = machine
        .iter()
        .map(String::as_str)
        .chain(session.iter().map(String::as_str))
        .collect();
    all.into_iter().collect::<Vec<_>>().join(";")
}

pub(super) fn csv_line<S: AsRef<[u8]>>(fields: &[S]) -> Vec<u8> {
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
pub(super) fn cursor_header() -> Vec<u8> {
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
pub(super) fn write_sidecar(path: &Path, sidecar: &Sidecar) -> Result<(), SessionError> {
    Ok(atomic::write_file(path, &sidecar_bytes(sidecar))?)
}

pub(super) fn sidecar_bytes(sidecar: &Sidecar) -> Vec<u8> {
    let mut text = serde_json::to_vec_pretty(sidecar).expect("sidecars serialise");
    text.push(b'\n');
    text
}

pub(super) fn sync_dir(path: &Path) -> Result<(), SessionError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    Ok(atomic::sync_folder(dir)?)
}

/// Creates the CSV (with its header), the event log and the cursor file
/// (with its header member), all new.
pub(super) fn create_data_files(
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
