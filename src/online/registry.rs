//! Who may take part: participants, their link tokens and recruitment
//! parameters, kept in `<data>/online/participants.tsv`.
//!
//! A participant is a subject id and the SHA-256 of an unguessable token
//! (32 random bytes from the operating system, hex). The token itself is
//! never stored: it is printed once (invitations) or handed to the browser
//! (open enrolment), so reading the data folder gives nobody a link.
//! Subject numbers come from the data folder's ledger
//! ([`crate::experiment::subjects`]): the lowest number no lab, online or
//! pilot subject holds, so enrolled participants fill the latin square's
//! rotation in turn.
//!
//! Recruitment parameters (`PROLIFIC_PID`, …) are stored only as SHA-256
//! hashes ([`hash_param`]), enough to refuse a second enrolment and
//! nothing more; a registry an older version wrote with values in clear
//! is rewritten once, atomically, with them hashed when it is opened.
//!
//! The file is append-only: a header, then one line per record, each
//! appended and fsync'ed before the token is handed out:
//!
//! - `enrolled`: a participant's subject, token hash, how they came
//!   (`invite`, `link`, or `retry`: a screened-out participant's new link,
//!   which replaces their old one for the same subject) and parameters;
//! - `screened-out`: the participant was refused for a too-small screen,
//!   with the reason and the screen's size. Their link keeps working, and
//!   until a session of theirs starts their `PROLIFIC_PID` may enrol
//!   again from another browser (a `retry`).
//!
//! Opening repairs what a killed server left: a torn last line is moved
//! into a side file `participants.tsv.torn-<k>` (as a session's torn line
//! is), and the temporaries of older versions' whole-file rewrites are
//! removed.

use std::collections::{BTreeMap, HashMap};
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::atomic::{self, AtomicError};
use crate::experiment::schedule::SubjectId;
use crate::experiment::session::format::{complete_len, SessionFileName};
use crate::experiment::session::{repair_torn_line, SessionError};
use crate::experiment::subjects::{self, Holder, HolderKind, Ledger, SubjectsError};
use crate::provenance::{hex, sha256_hex, utc_now};

/// Recruitment parameters always recorded when a link carries them.
pub const DEFAULT_ID_PARAMS: [&str; 3] = ["PROLIFIC_PID", "STUDY_ID", "SESSION_ID"];
/// The registry's file, relative to the data folder.
pub const REGISTRY_FILE: &str = subjects::ONLINE_REGISTRY_FILE;
/// Longest recruitment value accepted, bytes.
pub const MAX_PARAM_BYTES: usize = 128;
/// Age after which a temporary of the registry file is a killed write's.
const STALE_TEMPORARY_AGE: std::time::Duration = std::time::Duration::from_secs(60);
/// Most participants one registry holds.
pub const MAX_PARTICIPANTS: usize = 100_000;
/// Most screen-out records one registry holds.
pub const MAX_SCREEN_OUTS: usize = 4 * MAX_PARTICIPANTS;
/// The columns every registry line has, before one per recruitment
/// parameter.
pub const COLUMNS: [&str; 8] = [
    "subject",
    "time",
    "record",
    "token_sha256",
    "via",
    "reason",
    "screen_width_px",
    "screen_height_px",
];
/// The first columns of the registry older versions wrote (rewritten in
/// [`COLUMNS`] when opened).
const OLD_COLUMNS: [&str; 4] = ["subject", "enrolled", "via", "token_sha256"];
/// The `record` of an enrolment.
const ENROLLED: &str = "enrolled";
/// The `record` of a screen-out.
const SCREENED_OUT: &str = "screened-out";

/// Why a participant was turned away before their session started.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScreenOut {
    /// When, ISO 8601 UTC.
    pub time: String,
    /// Why, in words.
    pub reason: String,
    /// The screen's drawing area, device pixels.
    pub width_px: u32,
    /// The screen's drawing area, device pixels.
    pub height_px: u32,
}

/// One participant.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Participant {
    /// Subject id, e.g. `007`.
    pub subject: SubjectId,
    /// SHA-256 of the link token, hex.
    pub token_sha256: String,
    /// When they were enrolled, ISO 8601 UTC.
    pub enrolled: String,
    /// `invite` (a link made by the experimenter), `link` (open
    /// enrolment) or `retry` (a new link after a screen-out).
    pub via: String,
    /// Recruitment parameters, each as [`hash_param`] of the value.
    pub params: BTreeMap<String, String>,
    /// Their last screen-out, if they were turned away.
    pub screened_out: Option<ScreenOut>,
}

/// Why the registry could not be read, written or added to.
#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    /// Reading or appending to the file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Rewriting it failed (the old file is intact).
    #[error(transparent)]
    Write(#[from] AtomicError),
    /// Moving a torn last line aside failed.
    #[error(transparent)]
    Repair(#[from] Box<SessionError>),
    /// The data folder's subject ledger refused or failed.
    #[error(transparent)]
    Subjects(#[from] SubjectsError),
    /// The file is not what this program writes.
    #[error("{path}: line {line}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What was expected.
        message: String,
    },
    /// A recruitment value is too long or holds control characters.
    #[error("link parameter {name}: expected at most {MAX_PARAM_BYTES} bytes without tabs or control characters")]
    BadParam {
        /// The parameter.
        name: String,
    },
    /// This recruitment id is enrolled already.
    #[error("{name} {value:?} is enrolled already; continue with the link of the first enrolment (the same browser keeps it)")]
    Duplicate {
        /// The parameter.
        name: String,
        /// Its value as given.
        value: String,
    },
    /// No such participant.
    #[error("no participant has this link")]
    UnknownToken,
    /// No more room.
    #[error("the registry holds {MAX_PARTICIPANTS} participants (or {MAX_SCREEN_OUTS} screen-outs), the most it may")]
    Full,
    /// The operating system's random source failed.
    #[error("no random bytes for a token: {0}")]
    Random(String),
}

/// The participants of one experiment's online study.
#[derive(Debug)]
pub struct Registry {
    /// The data folder.
    data_dir: PathBuf,
    path: PathBuf,
    /// The recruitment columns of the file, in order.
    id_params: Vec<String>,
    participants: Vec<Participant>,
    /// The current participant of each link (a retry replaces one).
    by_token: HashMap<String, usize>,
    /// The participant of each hashed `PROLIFIC_PID`.
    by_pid: HashMap<String, usize>,
    screen_outs: usize,
    /// The file, open for appending.
    file: File,
    /// Its length: what a failed append is cut back to.
    len: u64,
    subjects: Ledger,
}

/// A new unguessable token: 32 bytes of the OS's randomness, hex.
pub fn new_token() -> Result<String, RegistryError> {
    let mut bytes = [0u8; 32];
    getrandom::fill(&mut bytes).map_err(|e| RegistryError::Random(e.to_string()))?;
    Ok(hex(&bytes))
}

/// SHA-256 of a recruitment value, as the registry and the sessions
/// record it: `sha256:<hex>`.
#[must_use]
pub fn hash_param(value: &str) -> String {
    format!(
        "sha256:{}",
        sha256_hex(format!("texsearch/id-param/v1\0{value}").as_bytes())
    )
}

/// Whether `value` is a [`hash_param`] (and not a value in clear).
fn is_hashed(value: &str) -> bool {
    value
        .strip_prefix("sha256:")
        .is_some_and(|h| h.len() == 64 && h.bytes().all(|b| b.is_ascii_hexdigit()))
}

/// One line of the file.
#[derive(Debug, Clone)]
enum Record {
    Enrolled(Participant),
    ScreenedOut {
        subject: SubjectId,
        token_sha256: String,
        out: ScreenOut,
    },
}

impl Record {
    fn line(&self, id_params: &[String]) -> String {
        let (subject, time, record, token, via, out, params) = match self {
            Record::Enrolled(p) => (
                &p.subject,
                &p.enrolled,
                ENROLLED,
                &p.token_sha256,
                p.via.as_str(),
                None,
                Some(&p.params),
            ),
            Record::ScreenedOut {
                subject,
                token_sha256,
                out,
            } => (
                subject,
                &out.time,
                SCREENED_OUT,
                token_sha256,
                "",
                Some(out),
                None,
            ),
        };
        let mut line = format!("{subject}\t{time}\t{record}\t{token}\t{via}");
        match out {
            Some(o) => line.push_str(&format!("\t{}\t{}\t{}", o.reason, o.width_px, o.height_px)),
            None => line.push_str("\t\t\t"),
        }
        for name in id_params {
            line.push('\t');
            line.push_str(params.and_then(|p| p.get(name)).map_or("", String::as_str));
        }
        line.push('\n');
        line
    }
}

/// Words safe in a line of the file: no tabs, newlines or control
/// characters, at most 200 bytes.
fn plain(text: &str) -> String {
    let mut out: String = text
        .chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect();
    if out.len() > 200 {
        let mut end = 200;
        while !out.is_char_boundary(end) {
            end -= 1;
        }
        out.truncate(end);
    }
    out
}

impl Registry {
    /// Opens (or starts) the registry of `data_dir`, recording the default
    /// recruitment parameters and `extra_params`, and the folder's subject
    /// ledger it takes subject numbers from.
    ///
    /// # Errors
    /// The file cannot be read, repaired or written, or is not what this
    /// program writes; the ledger refused.
    pub fn open(data_dir: &Path, extra_params: &[String]) -> Result<Registry, RegistryError> {
        let path = data_dir.join(REGISTRY_FILE);
        // Older versions rewrote the whole file through a temporary; a
        // server killed mid-write left it behind.
        atomic::remove_stale_temporaries(&path, STALE_TEMPORARY_AGE)?;
        let io = |source| RegistryError::Io {
            path: path.clone(),
            source,
        };
        let mut wanted: Vec<String> = DEFAULT_ID_PARAMS.iter().map(|s| s.to_string()).collect();
        for p in extra_params {
            if !wanted.contains(p) {
                wanted.push(p.clone());
            }
        }
        let (records, file_params, rewrite) = match std::fs::read(&path) {
            Ok(bytes) => {
                let bytes = if complete_len(&bytes) < bytes.len() {
                    repair_torn_line(&path).map_err(Box::new)?;
                    std::fs::read(&path).map_err(io)?
                } else {
                    bytes
                };
                let text = String::from_utf8(bytes).map_err(|_| RegistryError::Parse {
                    path: path.clone(),
                    line: 0,
                    message: "not UTF-8 text".into(),
                })?;
                parse(&path, &text)?
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => (Vec::new(), Vec::new(), true),
            Err(source) => return Err(io(source)),
        };
        // The file's columns stay in their order; new ones go after them.
        let mut id_params = file_params.clone();
        for p in wanted {
            if !id_params.contains(&p) {
                id_params.push(p);
            }
        }
        // Once, atomically: a new file, an older version's, values in
        // clear, or a recruitment parameter the file has no column for.
        if rewrite || id_params != file_params {
            let mut text = header(&id_params);
            text.push('\n');
            for record in &records {
                text.push_str(&record.line(&id_params));
            }
            atomic::write_file(&path, text.as_bytes())?;
        }
        let file = OpenOptions::new().append(true).open(&path).map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        let mut registry = Registry {
            data_dir: data_dir.to_path_buf(),
            path: path.clone(),
            id_params,
            participants: Vec::new(),
            by_token: HashMap::new(),
            by_pid: HashMap::new(),
            screen_outs: 0,
            file,
            len,
            subjects: Ledger::open(data_dir)?,
        };
        for (i, record) in records.into_iter().enumerate() {
            registry
                .apply(record)
                .map_err(|message| RegistryError::Parse {
                    path: path.clone(),
                    line: i + 2,
                    message,
                })?;
        }
        registry.reconcile_ledger();
        Ok(registry)
    }

    /// Makes the ledger agree with the registry: takes the subjects of
    /// participants an older version enrolled after the ledger was made,
    /// and gives a subject back to its participant's link where a server
    /// was killed between a retry's ledger line and its registry line (the
    /// ledger names a link the registry never handed out). A subject held
    /// by another subject stays refused when it opens (the server's log
    /// says by whom).
    fn reconcile_ledger(&mut self) {
        let mut unlisted = Vec::new();
        let mut handed_back = Vec::new();
        for p in self.by_token.values().map(|&i| &self.participants[i]) {
            let mine = Holder::online(&p.token_sha256);
            match self.subjects.holder_of(&p.subject) {
                None => unlisted.push((p.subject.clone(), mine)),
                Some(h)
                    if h.kind == HolderKind::Online
                        && *h != mine
                        && !self.by_token.contains_key(&h.id) =>
                {
                    handed_back.push((p.subject.clone(), h.clone(), mine));
                }
                Some(_) => {}
            }
        }
        for (subject, holder) in unlisted {
            if let Err(e) = self.subjects.claim(&subject, &holder) {
                eprintln!("texsearch serve: online subject {subject}: {e}");
            }
        }
        for (subject, from, to) in handed_back {
            if let Err(e) = self.subjects.transfer(&subject, &from, &to) {
                eprintln!("texsearch serve: online subject {subject}: {e}");
            }
        }
    }

    /// Adds `record` to the participants in memory.
    fn apply(&mut self, record: Record) -> Result<(), String> {
        match record {
            Record::Enrolled(p) => {
                let i = self.participants.len();
                // A retry's new link replaces the subject's old one.
                if p.via == "retry" {
                    if let Some(old) = self
                        .participants
                        .iter()
                        .rposition(|o| o.subject == p.subject)
                    {
                        self.by_token.remove(&self.participants[old].token_sha256);
                    }
                }
                self.by_token.insert(p.token_sha256.clone(), i);
                if let Some(pid) = p.params.get("PROLIFIC_PID") {
                    self.by_pid.insert(pid.clone(), i);
                }
                self.participants.push(p);
            }
            Record::ScreenedOut {
                token_sha256, out, ..
            } => {
                let &i = self
                    .by_token
                    .get(&token_sha256)
                    .ok_or("a screen-out of a link that is not enrolled")?;
                self.participants[i].screened_out = Some(out);
                self.screen_outs += 1;
            }
        }
        Ok(())
    }

    /// The participants, in enrolment order (a screened-out participant's
    /// old link, replaced by a retry, too).
    #[must_use]
    pub fn participants(&self) -> &[Participant] {
        &self.participants
    }

    /// The participant whose token is `token`.
    #[must_use]
    pub fn find(&self, token: &str) -> Option<&Participant> {
        self.by_token
            .get(&sha256_hex(token.as_bytes()))
            .map(|&i| &self.participants[i])
    }

    /// Whether the data folder holds a file of any session of `subject`:
    /// once one started (on a larger screen, after a screen-out), their
    /// `PROLIFIC_PID` is enrolled as any other's and continues with its
    /// own link only.
    fn has_session(&self, subject: &SubjectId) -> bool {
        let Ok(entries) = std::fs::read_dir(&self.data_dir) else {
            return false;
        };
        entries.filter_map(Result::ok).any(|e| {
            SessionFileName::parse(&e.file_name().to_string_lossy())
                .is_some_and(|n| n.subject == *subject)
        })
    }

    /// Appends `record`'s line and fsyncs it, then applies it.
    fn append(&mut self, record: Record) -> Result<(), RegistryError> {
        let line = record.line(&self.id_params);
        let written = self
            .file
            .write_all(line.as_bytes())
            .and_then(|()| self.file.sync_data());
        if let Err(source) = written {
            // A partial line would be torn: leave the file as it was.
            let _ = self
                .file
                .set_len(self.len)
                .and_then(|()| self.file.sync_data());
            return Err(RegistryError::Io {
                path: self.path.clone(),
                source,
            });
        }
        self.len += line.len() as u64;
        self.apply(record).map_err(|message| RegistryError::Parse {
            path: self.path.clone(),
            line: 0,
            message,
        })
    }

    /// Enrols a participant with the next free subject number; records the
    /// recruitment parameters among `params` (others are ignored), hashed,
    /// and returns the new token. A `PROLIFIC_PID` enrolled already is
    /// refused, unless its participant was screened out: then they get a
    /// new link for the same subject, and the old link stops working (as
    /// long as no session of that subject has started). The
    /// registry is on disk before this returns.
    ///
    /// # Errors
    /// [`RegistryError::Duplicate`], [`RegistryError::BadParam`],
    /// [`RegistryError::Full`], or the files cannot be written.
    pub fn enrol(
        &mut self,
        via: &str,
        params: &BTreeMap<String, String>,
    ) -> Result<(Participant, String), RegistryError> {
        if self.participants.len() >= MAX_PARTICIPANTS {
            return Err(RegistryError::Full);
        }
        let mut recorded = BTreeMap::new();
        for name in &self.id_params {
            let Some(value) = params.get(name) else {
                continue;
            };
            if value.len() > MAX_PARAM_BYTES || value.chars().any(char::is_control) {
                return Err(RegistryError::BadParam { name: name.clone() });
            }
            if !value.is_empty() {
                recorded.insert(name.clone(), hash_param(value));
            }
        }
        // One enrolment per recruitment id: a participant's second visit
        // continues with the token their browser kept.
        let retry_of = match recorded
            .get("PROLIFIC_PID")
            .and_then(|h| self.by_pid.get(h))
        {
            Some(&i)
                if self.participants[i].screened_out.is_some()
                    && !self.has_session(&self.participants[i].subject) =>
            {
                Some(i)
            }
            Some(_) => {
                return Err(RegistryError::Duplicate {
                    name: "PROLIFIC_PID".into(),
                    value: params["PROLIFIC_PID"].clone(),
                })
            }
            None => None,
        };
        let token = new_token()?;
        let token_sha256 = sha256_hex(token.as_bytes());
        let holder = Holder::online(&token_sha256);
        let (subject, via) = match retry_of {
            Some(i) => {
                let old = &self.participants[i];
                let subject = old.subject.clone();
                self.subjects
                    .transfer(&subject, &Holder::online(&old.token_sha256), &holder)?;
                (subject, "retry")
            }
            None => (self.subjects.allocate(&holder)?, via),
        };
        let participant = Participant {
            subject,
            token_sha256,
            enrolled: utc_now(),
            via: via.to_string(),
            params: recorded,
            screened_out: None,
        };
        self.append(Record::Enrolled(participant.clone()))?;
        Ok((participant, token))
    }

    /// Records that the participant of the link whose SHA-256 is
    /// `token_sha256` was turned away: `reason`, on a `width_px ×
    /// height_px` screen. Their link keeps working and their
    /// `PROLIFIC_PID` may enrol again. A repeat of their last screen-out
    /// (the same size) is not recorded twice.
    ///
    /// # Errors
    /// [`RegistryError::UnknownToken`], [`RegistryError::Full`], or the
    /// file cannot be written.
    pub fn screen_out(
        &mut self,
        token_sha256: &str,
        reason: &str,
        width_px: u32,
        height_px: u32,
    ) -> Result<(), RegistryError> {
        let &i = self
            .by_token
            .get(token_sha256)
            .ok_or(RegistryError::UnknownToken)?;
        let p = &self.participants[i];
        if p.screened_out
            .as_ref()
            .is_some_and(|o| (o.width_px, o.height_px) == (width_px, height_px))
        {
            return Ok(());
        }
        if self.screen_outs >= MAX_SCREEN_OUTS {
            return Err(RegistryError::Full);
        }
        let record = Record::ScreenedOut {
            subject: p.subject.clone(),
            token_sha256: token_sha256.to_string(),
            out: ScreenOut {
                time: utc_now(),
                reason: plain(reason),
                width_px,
                height_px,
            },
        };
        self.append(record)
    }
}

/// The header line for the recruitment columns `id_params`.
fn header(id_params: &[String]) -> String {
    let mut line = COLUMNS.join("\t");
    for p in id_params {
        line.push('\t');
        line.push_str(p);
    }
    line
}

/// The records of a registry file's `text` (complete lines), its
/// recruitment columns, and whether it must be rewritten (an older
/// version's columns, or values in clear).
fn parse(path: &Path, text: &str) -> Result<(Vec<Record>, Vec<String>, bool), RegistryError> {
    let error = |line: usize, message: String| RegistryError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split('\t').collect();
    let (old, fixed) = if head.get(..COLUMNS.len()) == Some(&COLUMNS[..]) {
        (false, COLUMNS.len())
    } else if head.get(..OLD_COLUMNS.len()) == Some(&OLD_COLUMNS[..]) {
        (true, OLD_COLUMNS.len())
    } else {
        return Err(error(
            1,
            format!(
                "expected the header {}, then the recruitment parameters",
                COLUMNS.join(", ")
            ),
        ));
    };
    let id_params: Vec<String> = head[fixed..].iter().map(|s| s.to_string()).collect();
    let mut rewrite = old;
    let mut records = Vec::new();
    for (i, line) in lines.enumerate() {
        let n = i + 2;
        let f: Vec<&str> = line.split('\t').collect();
        if f.len() != head.len() {
            return Err(error(
                n,
                format!("{} fields, the header has {}", f.len(), head.len()),
            ));
        }
        let subject: SubjectId = f[0]
            .parse()
            .map_err(|e: crate::experiment::schedule::InvalidSubjectId| error(n, e.to_string()))?;
        let (time, record, token, via) = if old {
            (f[1], ENROLLED, f[3], f[2])
        } else {
            (f[1], f[2], f[3], f[4])
        };
        if token.len() != 64 || !token.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(error(n, "token_sha256: expected 64 hex digits".into()));
        }
        let mut params = BTreeMap::new();
        for (name, value) in id_params.iter().zip(&f[fixed..]) {
            if value.is_empty() {
                continue;
            }
            let stored = if is_hashed(value) {
                value.to_string()
            } else {
                rewrite = true;
                hash_param(value)
            };
            params.insert(name.clone(), stored);
        }
        records.push(match record {
            ENROLLED => Record::Enrolled(Participant {
                subject,
                token_sha256: token.to_string(),
                enrolled: time.to_string(),
                via: via.to_string(),
                params,
                screened_out: None,
            }),
            SCREENED_OUT => {
                let px = |s: &str, what: &str| {
                    s.parse::<u32>()
                        .map_err(|_| error(n, format!("{what}: expected pixels, got {s:?}")))
                };
                Record::ScreenedOut {
                    subject,
                    token_sha256: token.to_string(),
                    out: ScreenOut {
                        time: time.to_string(),
                        reason: f[5].to_string(),
                        width_px: px(f[6], "screen_width_px")?,
                        height_px: px(f[7], "screen_height_px")?,
                    },
                }
            }
            other => {
                return Err(error(
                    n,
                    format!("record {other:?}: expected {ENROLLED} or {SCREENED_OUT}"),
                ))
            }
        });
    }
    Ok((records, id_params, rewrite))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one(name: &str, v: &str) -> BTreeMap<String, String> {
        [(name.to_string(), v.to_string())].into_iter().collect()
    }

    #[test]
    fn enrolment_numbers_subjects_around_the_lab_sessions_and_survives_a_reopen() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("sub-002_ses-1.json"), "{}").unwrap();
        let mut r = Registry::open(dir.path(), &["SONA".into()]).unwrap();
        let params: BTreeMap<String, String> =
            [("PROLIFIC_PID", "pid-q"), ("SONA", "7"), ("evil", "x")]
                .into_iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect();
        let (p1, t1) = r.enrol("link", &params).unwrap();
        let (p2, t2) = r.enrol("invite", &BTreeMap::new()).unwrap();
        assert_eq!((p1.subject.as_str(), p2.subject.as_str()), ("001", "003"));
        assert_eq!(t1.len(), 64);
        assert_ne!(t1, t2);
        assert_eq!(p1.params.get("SONA"), Some(&hash_param("7")));
        assert!(!p1.params.contains_key("evil"));
        let dup = r.enrol("link", &params).unwrap_err();
        assert!(matches!(dup, RegistryError::Duplicate { .. }), "{dup}");
        let text = std::fs::read_to_string(dir.path().join(REGISTRY_FILE)).unwrap();
        assert!(!text.contains(&t1), "the token itself is never stored");
        assert!(
            !text.contains("pid-q") && !text.lines().any(|l| l.split('\t').any(|f| f == "7")),
            "{text}"
        );
        assert_eq!(text.lines().count(), 3, "one line appended per enrolment");
        drop(r);
        let r = Registry::open(dir.path(), &[]).unwrap();
        assert_eq!(r.find(&t2).unwrap().subject.as_str(), "003");
        assert_eq!(
            r.find(&t1).unwrap().params["PROLIFIC_PID"],
            hash_param("pid-q")
        );
        assert!(r.find("0".repeat(64).as_str()).is_none());
    }

    #[test]
    fn a_recruitment_id_is_hashed_as_the_documentation_says() {
        // printf 'texsearch/id-param/v1\0%s' abc | sha256sum
        assert_eq!(
            hash_param("abc"),
            "sha256:e03448fb5f1a7dbdc8ca2b1517c31688e096340880af5ba882ecd9e84ca84416"
        );
        assert!(is_hashed(&hash_param("abc")) && !is_hashed("abc"));
    }

    #[test]
    fn a_retry_killed_between_the_ledger_and_the_registry_leaves_the_subject_its_link() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Registry::open(dir.path(), &[]).unwrap();
        let (p, _) = r.enrol("link", &one("PROLIFIC_PID", "pp")).unwrap();
        r.screen_out(&p.token_sha256, "screen too small", 640, 480)
            .unwrap();
        // The ledger line of a retry whose registry line was never written.
        let never_handed_out = Holder::online(&"d".repeat(64));
        r.subjects
            .transfer(
                &p.subject,
                &Holder::online(&p.token_sha256),
                &never_handed_out,
            )
            .unwrap();
        drop(r);
        let mut r = Registry::open(dir.path(), &[]).unwrap();
        let mine = Holder::online(&p.token_sha256);
        Ledger::check(dir.path(), &p.subject, &mine).unwrap();
        // And the retry itself works again.
        let (again, _) = r.enrol("link", &one("PROLIFIC_PID", "pp")).unwrap();
        assert_eq!(
            (again.subject.as_str(), again.via.as_str()),
            ("001", "retry")
        );
    }

    #[test]
    fn bad_parameters_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Registry::open(dir.path(), &[]).unwrap();
        r.enrol("link", &one("PROLIFIC_PID", "5f0c0ffee")).unwrap();
        assert!(matches!(
            r.enrol("link", &one("PROLIFIC_PID", "a\tb")),
            Err(RegistryError::BadParam { .. })
        ));
        assert!(matches!(
            r.enrol("link", &one("PROLIFIC_PID", &"x".repeat(129))),
            Err(RegistryError::BadParam { .. })
        ));
        assert_eq!(r.participants().len(), 1);
    }

    #[test]
    fn an_older_registry_with_values_in_clear_is_rewritten_hashed_once() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(REGISTRY_FILE);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        let token = "ab".repeat(32);
        std::fs::write(
            &path,
            format!("subject\tenrolled\tvia\ttoken_sha256\tPROLIFIC_PID\tSTUDY_ID\tSESSION_ID\n005\t2026-01-01T00:00:00Z\tlink\t{token}\tclearpid\t\t\n"),
        )
        .unwrap();
        let mut r = Registry::open(dir.path(), &[]).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            !text.contains("clearpid") && text.contains(&hash_param("clearpid")),
            "{text}"
        );
        assert!(text.starts_with(&COLUMNS.join("\t")), "{text}");
        let err = r
            .enrol("link", &one("PROLIFIC_PID", "clearpid"))
            .unwrap_err();
        assert!(matches!(err, RegistryError::Duplicate { .. }), "{err}");
        // The old participant keeps their number; the next one is after it
        // in the ledger built from the registry.
        let (p, _) = r.enrol("link", &BTreeMap::new()).unwrap();
        assert_eq!(p.subject.as_str(), "001");
        let err = Ledger::check(
            dir.path(),
            &"5".parse().unwrap(),
            &Holder::lab(&"5".parse().unwrap()),
        )
        .unwrap_err();
        assert!(err.to_string().contains("online subject 005"), "{err}");
    }

    #[test]
    fn a_torn_last_line_is_moved_aside_and_a_screened_out_pid_may_enrol_again() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Registry::open(dir.path(), &[]).unwrap();
        let (p, t1) = r.enrol("link", &one("PROLIFIC_PID", "pp")).unwrap();
        r.screen_out(&p.token_sha256, "screen too small", 640, 480)
            .unwrap();
        r.screen_out(&p.token_sha256, "screen too small", 640, 480)
            .unwrap();
        drop(r);
        let path = dir.path().join(REGISTRY_FILE);
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(b"002\t2026").unwrap();
        drop(f);
        let mut r = Registry::open(dir.path(), &[]).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(
            text.lines().count(),
            3,
            "header, enrolment, one screen-out: {text}"
        );
        assert!(
            text.contains("screened-out\t") && text.contains("\t640\t480\t"),
            "{text}"
        );
        assert_eq!(
            std::fs::read_to_string(dir.path().join("online/participants.tsv.torn-1")).unwrap(),
            "002\t2026"
        );
        let old = r.find(&t1).unwrap();
        assert_eq!(old.screened_out.as_ref().unwrap().width_px, 640);
        // The same PID from a new browser: a new link, the same subject.
        let (again, t2) = r.enrol("link", &one("PROLIFIC_PID", "pp")).unwrap();
        assert_eq!(
            (again.subject.as_str(), again.via.as_str()),
            ("001", "retry")
        );
        assert!(r.find(&t1).is_none(), "the old link is replaced");
        Ledger::check(
            dir.path(),
            &again.subject,
            &Holder::online(&again.token_sha256),
        )
        .unwrap();
        // Not screened out now: a third enrolment is a duplicate.
        assert!(matches!(
            r.enrol("link", &one("PROLIFIC_PID", "pp")),
            Err(RegistryError::Duplicate { .. })
        ));
        drop(r);
        let r = Registry::open(dir.path(), &[]).unwrap();
        assert!(r.find(&t1).is_none());
        assert_eq!(r.find(&t2).unwrap().subject.as_str(), "001");
    }
}
