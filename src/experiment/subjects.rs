//! Who holds each subject id and number of a data folder: one authority
//! shared by `texsearch run` (the lab), `texsearch serve` (online) and
//! `texsearch pilot`, so that no two people get the same latin-square row
//! and nobody continues another's session.
//!
//! The ledger `<data>/subjects.tsv` is append-only: one line per subject
//! id taken, with its number (the decimal digits the id ends with,
//! [`SubjectId::number`]), who holds it ([`Holder`]: a lab subject by the
//! id as typed, an online participant by the SHA-256 of their link token,
//! a simulated pilot subject) and when. Every change happens under an
//! exclusive OS lock (`flock`) of `<data>/subjects.lock`, which the OS
//! drops when its holder dies; each line is appended and fsync'ed before
//! the id is used. A data folder made before the ledger existed gets one on
//! first use, built from its online registry and its session files (a
//! session's subject not in the registry is a lab subject).
//!
//! The rules ([`Ledger::claim`], [`Ledger::allocate`]):
//!
//! - an id is held by one holder; another holder is refused, naming it;
//! - a number is held by the first id that took it: `06` and `006` and
//!   `P6` share the number 6 (the same latin-square row), so once one is
//!   taken the others are refused, naming the id that holds it;
//! - online participants get the lowest free number, written with at least
//!   three digits (`001`, `002`, …), so they fill the rotation in turn
//!   around the lab's subjects, and a very large id in the folder (an
//!   18-digit number) changes nothing for them.
//!
//! A torn last line (a writer killed mid-append) is moved aside into
//! `subjects.tsv.torn-<k>` by the next writer, as a session's torn line is
//! ([`super::session::repair_torn_line`]).
//!
//! ```
//! use texsearch::experiment::subjects::{Holder, Ledger};
//! let dir = tempfile::tempdir()?;
//! let mut ledger = Ledger::open(dir.path())?;
//! let lab: texsearch::experiment::SubjectId = "06".parse()?;
//! ledger.claim(&lab, &Holder::lab(&lab))?;
//! let online = ledger.allocate(&Holder::online(&"a".repeat(64)))?;
//! assert_eq!(online.as_str(), "001");
//! let taken: texsearch::experiment::SubjectId = "006".parse()?;
//! let refused = ledger.claim(&taken, &Holder::lab(&taken)).unwrap_err();
//! assert!(refused.to_string().contains("06"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::collections::HashMap;
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::schedule::SubjectId;
use super::session::format::{complete_len, SessionFileName};
use super::session::{repair_torn_line, SessionError};
use crate::atomic::{self, AtomicError};
use crate::provenance::utc_now;

/// The ledger, relative to the data folder.
pub const LEDGER_FILE: &str = "subjects.tsv";
/// The lock every change of the ledger is made under, relative to the
/// data folder.
pub const LOCK_FILE: &str = "subjects.lock";
/// The online participant registry, relative to the data folder: read
/// when a ledger is built for a folder that has none.
pub const ONLINE_REGISTRY_FILE: &str = "online/participants.tsv";
/// Most ids one ledger holds.
pub const MAX_SUBJECTS: usize = 1_000_000;
/// The ledger's header line.
const HEADER: &str = "subject\tnumber\tholder\tholder_id\ttime";
/// Age after which a temporary of a ledger build is a killed build's.
const STALE_TEMPORARY_AGE: std::time::Duration = std::time::Duration::from_secs(60);

/// What kind of subject holds an id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum HolderKind {
    /// A person in the lab (`texsearch run`).
    Lab,
    /// An online participant (`texsearch serve`).
    Online,
    /// A simulated subject (`texsearch pilot`).
    Pilot,
}

impl HolderKind {
    /// The name in the ledger: `lab`, `online` or `pilot`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            HolderKind::Lab => "lab",
            HolderKind::Online => "online",
            HolderKind::Pilot => "pilot",
        }
    }

    fn parse(name: &str) -> Option<HolderKind> {
        [HolderKind::Lab, HolderKind::Online, HolderKind::Pilot]
            .into_iter()
            .find(|k| k.name() == name)
    }
}

/// Who holds an id: its kind and, within the kind, who exactly.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Holder {
    /// Lab, online or pilot.
    pub kind: HolderKind,
    /// The subject id as typed (lab, pilot) or the SHA-256 of the online
    /// participant's link token (hex).
    pub id: String,
}

impl Holder {
    /// A lab subject, by the id as typed.
    #[must_use]
    pub fn lab(subject: &SubjectId) -> Holder {
        Holder {
            kind: HolderKind::Lab,
            id: subject.to_string(),
        }
    }

    /// A simulated pilot subject.
    #[must_use]
    pub fn pilot(subject: &SubjectId) -> Holder {
        Holder {
            kind: HolderKind::Pilot,
            id: subject.to_string(),
        }
    }

    /// An online participant, by the SHA-256 (hex) of their link token.
    #[must_use]
    pub fn online(token_sha256: &str) -> Holder {
        Holder {
            kind: HolderKind::Online,
            id: token_sha256.to_string(),
        }
    }
}

/// One line of the ledger: an id taken.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entry {
    /// The subject id.
    pub subject: SubjectId,
    /// Its number, when it ends with digits.
    pub number: Option<u64>,
    /// Who holds it.
    pub holder: Holder,
    /// When it was taken, ISO 8601 UTC.
    pub time: String,
}

impl Entry {
    fn new(subject: &SubjectId, holder: &Holder) -> Entry {
        Entry {
            subject: subject.clone(),
            number: subject.number(),
            holder: holder.clone(),
            time: utc_now(),
        }
    }

    fn line(&self) -> String {
        format!(
            "{}\t{}\t{}\t{}\t{}\n",
            self.subject,
            self.number.map(|n| n.to_string()).unwrap_or_default(),
            self.holder.kind.name(),
            self.holder.id,
            self.time
        )
    }

    fn parse(line: &str) -> Result<Entry, String> {
        let fields: Vec<&str> = line.split('\t').collect();
        let [subject, number, kind, id, time] = fields[..] else {
            return Err(format!("{} fields, expected 5", fields.len()));
        };
        let subject: SubjectId = subject.parse().map_err(|e| format!("{e}"))?;
        let number = match number {
            "" => None,
            n => Some(n.parse::<u64>().map_err(|_| format!("number {n:?}"))?),
        };
        if number != subject.number() {
            return Err(format!("number {number:?} is not the number of {subject}"));
        }
        let kind = HolderKind::parse(kind)
            .ok_or_else(|| format!("holder {kind:?}: expected lab, online or pilot"))?;
        if id.is_empty() || id.chars().any(char::is_control) {
            return Err("holder_id: expected a non-empty value".into());
        }
        Ok(Entry {
            subject,
            number,
            holder: Holder {
                kind,
                id: id.to_string(),
            },
            time: time.to_string(),
        })
    }

    /// Who holds it, in words, for an error message: `online subject 006`.
    fn describe(&self) -> String {
        format!("{} subject {}", self.holder.kind.name(), self.subject)
    }
}

/// Why an id could not be checked, taken or given out.
#[derive(Debug, thiserror::Error)]
pub enum SubjectsError {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A file is not what this program writes.
    #[error("{path}: line {line}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What was expected.
        message: String,
    },
    /// Building the ledger failed (the folder has none still).
    #[error(transparent)]
    Write(#[from] AtomicError),
    /// Moving a torn last line aside failed.
    #[error(transparent)]
    Repair(#[from] Box<SessionError>),
    /// The id, or its number, is another subject's.
    #[error("subject {subject}: {why} is held by {holder} ({ledger}); give another subject id")]
    Taken {
        /// The id asked for.
        subject: SubjectId,
        /// `the id` or `its number 6 (its latin-square row)`.
        why: String,
        /// Who holds it, e.g. `online subject 006`.
        holder: String,
        /// The ledger.
        ledger: PathBuf,
    },
    /// No more room.
    #[error("{ledger} holds {MAX_SUBJECTS} subjects, the most it may")]
    Full {
        /// The ledger.
        ledger: PathBuf,
    },
    /// Another process holds a lock that only one may hold.
    #[error("{folder} is in use by another process ({holder}; lock {lock}); stop it first, or use another data folder")]
    Busy {
        /// The data folder.
        folder: PathBuf,
        /// The lock file.
        lock: PathBuf,
        /// What the lock file says of its holder.
        holder: String,
    },
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> SubjectsError + '_ {
    move |source| SubjectsError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// An exclusive OS lock (`flock`) on a file, held while this lives;
/// released when dropped or when the process dies.
#[derive(Debug)]
pub struct FileLock {
    _file: File,
}

impl FileLock {
    fn open(path: &Path) -> Result<File, SubjectsError> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(io_error(dir))?;
        }
        OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(io_error(path))
    }

    /// Waits for the lock of `path` (created with its folder when missing).
    pub fn wait(path: &Path) -> Result<FileLock, SubjectsError> {
        use fs4::fs_std::FileExt;
        let file = FileLock::open(path)?;
        file.lock_exclusive().map_err(io_error(path))?;
        Ok(FileLock { _file: file })
    }

    /// Takes the lock of `path` for as long as the result lives and writes
    /// this process into it, or refuses at once naming the folder, the
    /// lock file and what the lock file says of the process holding it.
    pub fn hold(folder: &Path, path: &Path) -> Result<FileLock, SubjectsError> {
        use fs4::fs_std::FileExt;
        let mut file = FileLock::open(path)?;
        if !file.try_lock_exclusive().map_err(io_error(path))? {
            let mut holder = String::new();
            let _ = file.read_to_string(&mut holder);
            return Err(SubjectsError::Busy {
                folder: folder.to_path_buf(),
                lock: path.to_path_buf(),
                holder: match holder.trim() {
                    "" => "a process that has not said which".to_string(),
                    h => h.to_string(),
                },
            });
        }
        let holder = format!("pid={} started={}\n", std::process::id(), utc_now());
        file.set_len(0)
            .and_then(|()| file.seek(SeekFrom::Start(0)).map(drop))
            .and_then(|()| file.write_all(holder.as_bytes()))
            .and_then(|()| file.sync_data())
            .map_err(io_error(path))?;
        Ok(FileLock { _file: file })
    }
}

/// The ledger of a data folder, as far as this process has read it.
///
/// Every method that changes it takes the folder's lock, reads what other
/// processes appended since, decides, appends and fsyncs, and releases
/// the lock; so a long-lived holder (a server) and short-lived ones (lab
/// runs) share it safely.
#[derive(Debug)]
pub struct Ledger {
    dir: PathBuf,
    path: PathBuf,
    /// Bytes of the file read so far (complete lines only).
    read_len: u64,
    entries: Vec<Entry>,
    /// The entry of each id (its first).
    by_subject: HashMap<String, usize>,
    /// The entry holding each number (its first).
    by_number: HashMap<u64, usize>,
    /// Every number below this one is held.
    next_free: u64,
}

impl Ledger {
    fn empty(data_dir: &Path) -> Ledger {
        Ledger {
            dir: data_dir.to_path_buf(),
            path: data_dir.join(LEDGER_FILE),
            read_len: 0,
            entries: Vec::new(),
            by_subject: HashMap::new(),
            by_number: HashMap::new(),
            next_free: 1,
        }
    }

    /// Opens the ledger of `data_dir` (building it when the folder has
    /// none) and records the subjects of session files it does not list
    /// yet as lab subjects.
    ///
    /// # Errors
    /// A file cannot be read or written, or is not what this program
    /// writes.
    pub fn open(data_dir: &Path) -> Result<Ledger, SubjectsError> {
        let mut ledger = Ledger::empty(data_dir);
        ledger.locked(|ledger| {
            let unlisted: Vec<Entry> = session_subjects(&ledger.dir)
                .into_iter()
                .filter(|s| !ledger.by_subject.contains_key(s.as_str()))
                .map(|s| Entry::new(&s, &Holder::lab(&s)))
                .collect();
            Ok(((), unlisted))
        })?;
        Ok(ledger)
    }

    /// Checks, without writing anything, that `holder` may run `subject`
    /// in `data_dir`: the id is theirs or free, and its number is free or
    /// theirs.
    ///
    /// # Errors
    /// [`SubjectsError::Taken`] naming who holds it, or the ledger cannot
    /// be read.
    pub fn check(
        data_dir: &Path,
        subject: &SubjectId,
        holder: &Holder,
    ) -> Result<(), SubjectsError> {
        let mut ledger = Ledger::empty(data_dir);
        if ledger.path.exists() {
            // Only the lines of this id and of its number matter: a check
            // (every page a participant opens) parses nothing else.
            ledger.read_new(false, Some(subject))?;
        } else {
            for entry in built_entries(data_dir)? {
                ledger.insert(entry);
            }
        }
        ledger.decide(subject, holder).map(drop)
    }

    /// Every id taken, in the order they were.
    #[must_use]
    pub fn entries(&self) -> &[Entry] {
        &self.entries
    }

    /// Who holds `subject`, as far as this process has read.
    #[must_use]
    pub fn holder_of(&self, subject: &SubjectId) -> Option<&Holder> {
        self.by_subject
            .get(subject.as_str())
            .map(|&i| &self.entries[i].holder)
    }

    /// Takes `subject` for `holder` (nothing to do when it holds it).
    ///
    /// # Errors
    /// [`SubjectsError::Taken`] when another holder has the id or its
    /// number; the ledger cannot be read or written.
    pub fn claim(&mut self, subject: &SubjectId, holder: &Holder) -> Result<(), SubjectsError> {
        self.claim_all(&[(subject.clone(), holder.clone())])
    }

    /// [`Ledger::claim`] of several ids at once, under one lock and one
    /// fsync; none is taken when one is refused.
    ///
    /// # Errors
    /// As [`Ledger::claim`].
    pub fn claim_all(&mut self, claims: &[(SubjectId, Holder)]) -> Result<(), SubjectsError> {
        self.locked(|ledger| {
            let mut new: Vec<Entry> = Vec::new();
            for (subject, holder) in claims {
                let Some(entry) = ledger.decide(subject, holder)? else {
                    continue;
                };
                // Two claims of one batch exclude each other as two
                // processes' claims do.
                if let Some(other) = new.iter().find(|e| {
                    e.subject == entry.subject || (e.number.is_some() && e.number == entry.number)
                }) {
                    return Err(ledger.taken(subject, "the id or its number", other.describe()));
                }
                new.push(entry);
            }
            Ok(((), new))
        })
    }

    /// Gives `holder` the lowest free number, as an id of at least three
    /// digits (`001`).
    ///
    /// # Errors
    /// [`SubjectsError::Full`]; the ledger cannot be read or written.
    pub fn allocate(&mut self, holder: &Holder) -> Result<SubjectId, SubjectsError> {
        self.locked(|ledger| {
            if ledger.entries.len() >= MAX_SUBJECTS {
                return Err(SubjectsError::Full {
                    ledger: ledger.path.clone(),
                });
            }
            let subject = ledger.lowest_free();
            let entry = Entry::new(&subject, holder);
            Ok((subject, vec![entry]))
        })
    }

    /// Hands `subject`, held by `from`, to `to` (an online participant's
    /// new link replacing the old one).
    ///
    /// # Errors
    /// [`SubjectsError::Taken`] when `from` does not hold it; the ledger
    /// cannot be read or written.
    pub fn transfer(
        &mut self,
        subject: &SubjectId,
        from: &Holder,
        to: &Holder,
    ) -> Result<(), SubjectsError> {
        self.locked(|ledger| {
            if ledger.decide(subject, from)?.is_some() {
                return Err(ledger.taken(subject, "the id", "nobody yet".into()));
            }
            let entry = Entry::new(subject, to);
            Ok(((), vec![entry]))
        })
    }

    /// The lowest number that neither the ledger nor an id written with it
    /// holds, as its id.
    fn lowest_free(&self) -> SubjectId {
        Ledger::online_id(self.next_free)
    }

    /// The id an online participant with number `n` gets: `001`.
    fn online_id(n: u64) -> SubjectId {
        format!("{n:03}").parse().expect("digits are a subject id")
    }

    fn taken(&self, subject: &SubjectId, why: &str, holder: String) -> SubjectsError {
        SubjectsError::Taken {
            subject: subject.clone(),
            why: why.to_string(),
            holder,
            ledger: self.path.clone(),
        }
    }

    /// What taking `subject` for `holder` needs: nothing (theirs
    /// already), a new entry, or a refusal.
    fn decide(&self, subject: &SubjectId, holder: &Holder) -> Result<Option<Entry>, SubjectsError> {
        // The latest entry of the id says who holds it now (a transfer
        // appends one).
        if let Some(&i) = self.by_subject.get(subject.as_str()) {
            let latest = &self.entries[i];
            return if latest.holder == *holder {
                Ok(None)
            } else {
                Err(self.taken(subject, "the id", latest.describe()))
            };
        }
        if let Some(n) = subject.number() {
            if let Some(&i) = self.by_number.get(&n) {
                let other = &self.entries[i];
                return Err(self.taken(
                    subject,
                    &format!("its number {n} (its latin-square row)"),
                    other.describe(),
                ));
            }
        }
        if self.entries.len() >= MAX_SUBJECTS {
            return Err(SubjectsError::Full {
                ledger: self.path.clone(),
            });
        }
        Ok(Some(Entry::new(subject, holder)))
    }

    fn insert(&mut self, entry: Entry) {
        let i = self.entries.len();
        self.by_subject.insert(entry.subject.to_string(), i);
        if let Some(n) = entry.number {
            self.by_number.entry(n).or_insert(i);
        }
        self.entries.push(entry);
        while self.by_number.contains_key(&self.next_free)
            || self
                .by_subject
                .contains_key(Ledger::online_id(self.next_free).as_str())
        {
            self.next_free += 1;
        }
    }

    /// Reads the complete lines appended since the last read; with
    /// `repair`, moves a torn last line aside first (only under the lock,
    /// where a torn line is a dead writer's); with `only`, keeps only the
    /// entries of that id and of its number.
    fn read_new(&mut self, repair: bool, only: Option<&SubjectId>) -> Result<(), SubjectsError> {
        let only_number = only.and_then(SubjectId::number).map(|n| n.to_string());
        let relevant = |line: &str| {
            let Some(subject) = only else {
                return true;
            };
            let mut fields = line.split('\t');
            let (id, number) = (fields.next(), fields.next());
            id == Some(subject.as_str()) || (number.is_some() && number == only_number.as_deref())
        };
        let mut file = File::open(&self.path).map_err(io_error(&self.path))?;
        file.seek(SeekFrom::Start(self.read_len))
            .map_err(io_error(&self.path))?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).map_err(io_error(&self.path))?;
        let complete = complete_len(&bytes);
        if repair && complete < bytes.len() {
            repair_torn_line(&self.path).map_err(Box::new)?;
        }
        let text = std::str::from_utf8(&bytes[..complete]).map_err(|_| SubjectsError::Parse {
            path: self.path.clone(),
            line: 0,
            message: "not UTF-8 text".into(),
        })?;
        let first_line = if self.read_len == 0 {
            1
        } else {
            2 + self.entries.len()
        };
        for (k, line) in text.lines().enumerate() {
            let parse = |message: String| SubjectsError::Parse {
                path: self.path.clone(),
                line: first_line + k,
                message,
            };
            if self.read_len == 0 && k == 0 {
                if line != HEADER {
                    return Err(parse(format!("expected the header {HEADER:?}")));
                }
                continue;
            }
            if !relevant(line) {
                continue;
            }
            let entry = Entry::parse(line).map_err(parse)?;
            self.insert(entry);
        }
        self.read_len += complete as u64;
        Ok(())
    }

    /// Runs `decide` under the folder's lock, on the ledger as it is on
    /// disk, and appends (fsync'ed) the entries it returns before the lock
    /// is released.
    fn locked<T>(
        &mut self,
        decide: impl FnOnce(&Ledger) -> Result<(T, Vec<Entry>), SubjectsError>,
    ) -> Result<T, SubjectsError> {
        let _lock = FileLock::wait(&self.dir.join(LOCK_FILE))?;
        if !self.path.exists() {
            atomic::remove_stale_temporaries(&self.path, STALE_TEMPORARY_AGE)?;
            let mut text = format!("{HEADER}\n");
            for entry in built_entries(&self.dir)? {
                text.push_str(&entry.line());
            }
            atomic::write_file(&self.path, text.as_bytes())?;
        }
        self.read_new(true, None)?;
        let (value, new) = decide(self)?;
        if new.is_empty() {
            return Ok(value);
        }
        let text: String = new.iter().map(Entry::line).collect();
        let mut file = OpenOptions::new()
            .append(true)
            .open(&self.path)
            .map_err(io_error(&self.path))?;
        let appended = file
            .write_all(text.as_bytes())
            .and_then(|()| file.sync_data());
        if let Err(e) = appended {
            // Leave the file as it was: a partial line would be torn.
            let _ = file.set_len(self.read_len).and_then(|()| file.sync_data());
            return Err(SubjectsError::Io {
                path: self.path.clone(),
                source: e,
            });
        }
        self.read_len += text.len() as u64;
        for entry in new {
            self.insert(entry);
        }
        Ok(value)
    }
}

/// The subjects of the session files in `data_dir` (each once, sorted).
fn session_subjects(data_dir: &Path) -> Vec<SubjectId> {
    let Ok(entries) = std::fs::read_dir(data_dir) else {
        return Vec::new();
    };
    let mut subjects: Vec<SubjectId> = entries
        .filter_map(Result::ok)
        .filter_map(|e| SessionFileName::parse(&e.file_name().to_string_lossy()))
        .map(|n| n.subject)
        .collect();
    subjects.sort();
    subjects.dedup();
    subjects
}

/// The entries of a ledger built for a folder that has none: the online
/// registry's participants (the latest link of each subject), then the
/// session files' other subjects, as lab subjects.
fn built_entries(data_dir: &Path) -> Result<Vec<Entry>, SubjectsError> {
    let mut entries: Vec<Entry> = Vec::new();
    let mut index: HashMap<String, usize> = HashMap::new();
    for (subject, token_sha256) in registry_holders(&data_dir.join(ONLINE_REGISTRY_FILE))? {
        let entry = Entry::new(&subject, &Holder::online(&token_sha256));
        match index.get(subject.as_str()) {
            Some(&i) => entries[i] = entry,
            None => {
                index.insert(subject.to_string(), entries.len());
                entries.push(entry);
            }
        }
    }
    for subject in session_subjects(data_dir) {
        if !index.contains_key(subject.as_str()) {
            entries.push(Entry::new(&subject, &Holder::lab(&subject)));
        }
    }
    Ok(entries)
}

/// Each enrolment of the online registry at `path`: its subject and link
/// token's SHA-256, in order (none when there is no registry). Only the
/// columns `subject`, `token_sha256` and (where there is one) `record`
/// are read, by name.
fn registry_holders(path: &Path) -> Result<Vec<(SubjectId, String)>, SubjectsError> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(source) => {
            return Err(SubjectsError::Io {
                path: path.to_path_buf(),
                source,
            })
        }
    };
    let text = &text[..complete_len(text.as_bytes())];
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split('\t').collect();
    let column = |name: &str| header.iter().position(|c| *c == name);
    let (Some(subject_at), Some(token_at)) = (column("subject"), column("token_sha256")) else {
        return Err(SubjectsError::Parse {
            path: path.to_path_buf(),
            line: 1,
            message: "expected the columns subject and token_sha256".into(),
        });
    };
    let record_at = column("record");
    let mut holders = Vec::new();
    for (i, line) in lines.enumerate() {
        let fields: Vec<&str> = line.split('\t').collect();
        if record_at.is_some_and(|r| fields.get(r) != Some(&"enrolled")) {
            continue;
        }
        let (Some(subject), Some(token)) = (fields.get(subject_at), fields.get(token_at)) else {
            return Err(SubjectsError::Parse {
                path: path.to_path_buf(),
                line: i + 2,
                message: "missing the subject or token_sha256 field".into(),
            });
        };
        let subject = subject.parse().map_err(|e| SubjectsError::Parse {
            path: path.to_path_buf(),
            line: i + 2,
            message: format!("{e}"),
        })?;
        holders.push((subject, token.to_string()));
    }
    Ok(holders)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(s: &str) -> SubjectId {
        s.parse().unwrap()
    }

    #[test]
    fn a_lab_id_and_an_online_id_with_one_number_exclude_each_other_both_ways() {
        let dir = tempfile::tempdir().unwrap();
        let mut ledger = Ledger::open(dir.path()).unwrap();
        let online = ledger.allocate(&Holder::online("t1")).unwrap();
        assert_eq!(online.as_str(), "001");
        let err = ledger
            .claim(&id("01"), &Holder::lab(&id("01")))
            .unwrap_err();
        assert!(
            err.to_string().contains("number 1") && err.to_string().contains("online subject 001"),
            "{err}"
        );
        // The reverse: a lab 2 makes the next online participant 003.
        ledger.claim(&id("2"), &Holder::lab(&id("2"))).unwrap();
        assert_eq!(
            ledger.allocate(&Holder::online("t2")).unwrap().as_str(),
            "003"
        );
        // The same id under another holder is refused; its own is not.
        let err = ledger
            .claim(&id("001"), &Holder::lab(&id("001")))
            .unwrap_err();
        assert!(
            err.to_string()
                .contains("the id is held by online subject 001"),
            "{err}"
        );
        ledger.claim(&id("001"), &Holder::online("t1")).unwrap();
        ledger.claim(&id("2"), &Holder::lab(&id("2"))).unwrap();
        // Another process sees all of it.
        assert!(Ledger::check(dir.path(), &id("3"), &Holder::lab(&id("3"))).is_err());
        Ledger::check(dir.path(), &id("003"), &Holder::online("t2")).unwrap();
        Ledger::check(dir.path(), &id("4"), &Holder::lab(&id("4"))).unwrap();
    }

    #[test]
    fn an_eighteen_digit_id_does_not_make_every_online_participant_the_same() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("sub-999999999999999999_ses-1.json"), "{}").unwrap();
        let mut ledger = Ledger::open(dir.path()).unwrap();
        let a = ledger.allocate(&Holder::online("a")).unwrap();
        let b = ledger.allocate(&Holder::online("b")).unwrap();
        assert_eq!((a.as_str(), b.as_str()), ("001", "002"));
        let big = id("999999999999999999");
        assert_eq!(ledger.holder_of(&big), Some(&Holder::lab(&big)));
    }

    #[test]
    fn a_ledger_is_built_from_the_registry_and_sessions_and_a_torn_line_moved_aside() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(dir.path().join("online")).unwrap();
        std::fs::write(
            dir.path().join(ONLINE_REGISTRY_FILE),
            format!(
                "subject\tenrolled\tvia\ttoken_sha256\n004\tt\tlink\t{}\n",
                "a".repeat(64)
            ),
        )
        .unwrap();
        std::fs::write(dir.path().join("sub-004_ses-1.csv"), "").unwrap();
        std::fs::write(dir.path().join("sub-07_ses-1.csv"), "").unwrap();
        let mut ledger = Ledger::open(dir.path()).unwrap();
        assert_eq!(
            ledger.holder_of(&id("004")),
            Some(&Holder::online(&"a".repeat(64)))
        );
        assert_eq!(ledger.holder_of(&id("07")), Some(&Holder::lab(&id("07"))));
        // A writer killed mid-line.
        let path = dir.path().join(LEDGER_FILE);
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(b"009\t9\tla").unwrap();
        drop(f);
        assert_eq!(
            ledger.allocate(&Holder::online("x")).unwrap().as_str(),
            "001"
        );
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.ends_with('\n') && !text.contains("\tla\n"), "{text}");
        assert_eq!(
            std::fs::read_to_string(dir.path().join("subjects.tsv.torn-1")).unwrap(),
            "009\t9\tla"
        );
        let reopened = Ledger::open(dir.path()).unwrap();
        assert_eq!(reopened.entries().len(), 3);
    }

    #[test]
    fn a_transfer_hands_an_id_to_a_new_link_and_a_second_holder_waits_for_the_lock() {
        let dir = tempfile::tempdir().unwrap();
        let mut ledger = Ledger::open(dir.path()).unwrap();
        let s = ledger.allocate(&Holder::online("old")).unwrap();
        ledger
            .transfer(&s, &Holder::online("old"), &Holder::online("new"))
            .unwrap();
        assert!(Ledger::check(dir.path(), &s, &Holder::online("old")).is_err());
        Ledger::check(dir.path(), &s, &Holder::online("new")).unwrap();
        assert!(ledger
            .transfer(&s, &Holder::online("old"), &Holder::online("x"))
            .is_err());
        let held = FileLock::hold(dir.path(), &dir.path().join("server.lock")).unwrap();
        let err = FileLock::hold(dir.path(), &dir.path().join("server.lock")).unwrap_err();
        assert!(
            err.to_string().contains("server.lock") && err.to_string().contains("pid="),
            "{err}"
        );
        drop(held);
        FileLock::hold(dir.path(), &dir.path().join("server.lock")).unwrap();
    }
}
