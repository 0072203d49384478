//! Who may take part: participants, their link tokens and recruitment
//! parameters, kept in `<data>/online/participants.tsv`.
//!
//! A participant is a subject id and the SHA-256 of an unguessable token
//! (32 random bytes from the operating system, hex). The token itself is
//! never stored: it is printed once (invitations) or handed to the browser
//! (open enrolment), so reading the data folder gives nobody a link.
//! Subject numbers are assigned in order, one above the highest subject
//! number in the registry and in the data folder's sessions, so enrolled
//! participants fill the latin square's rotation in turn.
//!
//! The file is rewritten atomically ([`crate::atomic::write_file`]) on every
//! enrolment, before the token is handed out; the temporaries of writes
//! killed half-way are removed when the registry is opened.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use crate::atomic::{self, AtomicError};
use crate::experiment::schedule::SubjectId;
use crate::experiment::session::format::SessionFileName;
use crate::provenance::{hex, sha256_hex, utc_now};

/// Recruitment parameters always recorded when a link carries them.
pub const DEFAULT_ID_PARAMS: [&str; 3] = ["PROLIFIC_PID", "STUDY_ID", "SESSION_ID"];
/// The registry's file, relative to the data folder.
pub const REGISTRY_FILE: &str = "online/participants.tsv";
/// Longest recruitment value accepted, bytes.
pub const MAX_PARAM_BYTES: usize = 128;
/// Age after which a temporary of the registry file is a killed write's.
const STALE_TEMPORARY_AGE: std::time::Duration = std::time::Duration::from_secs(60);
/// Most participants one registry holds.
pub const MAX_PARTICIPANTS: usize = 100_000;

/// One participant.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Participant {
    /// Subject id, e.g. `007`.
    pub subject: SubjectId,
    /// SHA-256 of the link token, hex.
    pub token_sha256: String,
    /// When they were enrolled, ISO 8601 UTC.
    pub enrolled: String,
    /// `invite` (a link made by the experimenter) or `link` (open enrolment).
    pub via: String,
    /// Recruitment parameters as recorded (hashed when the experiment says so).
    pub params: BTreeMap<String, String>,
}

/// Why the registry could not be read, written or added to.
#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    /// Reading the file failed.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Writing it failed (the old file is intact).
    #[error(transparent)]
    Write(#[from] AtomicError),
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
    /// No more room.
    #[error("the registry holds {MAX_PARTICIPANTS} participants, the most it may")]
    Full,
    /// The operating system's random source failed.
    #[error("no random bytes for a token: {0}")]
    Random(String),
}

/// The participants of one experiment's online study.
#[derive(Debug)]
pub struct Registry {
    path: PathBuf,
    id_params: Vec<String>,
    hash_params: bool,
    participants: Vec<Participant>,
    by_token: HashMap<String, usize>,
    /// Highest subject number among the data folder's sessions at start.
    floor: u64,
}

/// A new unguessable token: 32 bytes of the OS's randomness, hex.
pub fn new_token() -> Result<String, RegistryError> {
    let mut bytes = [0u8; 32];
    getrandom::fill(&mut bytes).map_err(|e| RegistryError::Random(e.to_string()))?;
    Ok(hex(&bytes))
}

/// SHA-256 of a recruitment value as recorded when hashing is on.
#[must_use]
pub fn hash_param(value: &str) -> String {
    format!(
        "sha256:{}",
        sha256_hex(format!("texsearch/id-param/v1\0{value}").as_bytes())
    )
}

impl Registry {
    /// Opens (or starts) the registry of `data_dir`, recording the default
    /// recruitment parameters and `extra_params`.
    pub fn open(
        data_dir: &Path,
        extra_params: &[String],
        hash_params: bool,
    ) -> Result<Registry, RegistryError> {
        let path = data_dir.join(REGISTRY_FILE);
        // A server killed mid-enrolment leaves its temporary behind; a live
        // write holds its temporary for milliseconds, so one older than a
        // minute is a killed write's.
        atomic::remove_stale_temporaries(&path, STALE_TEMPORARY_AGE)?;
        let mut id_params: Vec<String> = DEFAULT_ID_PARAMS.iter().map(|s| s.to_string()).collect();
        for p in extra_params {
            if !id_params.contains(p) {
                id_params.push(p.clone());
            }
        }
        let mut registry = Registry {
            path: path.clone(),
            id_params,
            hash_params,
            participants: Vec::new(),
            by_token: HashMap::new(),
            floor: highest_session_subject(data_dir),
        };
        match std::fs::read_to_string(&path) {
            Ok(text) => registry.parse(&text)?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(source) => return Err(RegistryError::Io { path, source }),
        }
        Ok(registry)
    }

    fn parse(&mut self, text: &str) -> Result<(), RegistryError> {
        let parse = |line: usize, message: String| RegistryError::Parse {
            path: self.path.clone(),
            line,
            message,
        };
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap_or("").split('\t').collect();
        if header.get(..4) != Some(&["subject", "enrolled", "via", "token_sha256"][..]) {
            return Err(parse(
                1,
                "expected the header subject, enrolled, via, token_sha256, ...".into(),
            ));
        }
        for (i, line) in lines.enumerate() {
            let fields: Vec<&str> = line.split('\t').collect();
            if fields.len() != header.len() {
                return Err(parse(
                    i + 2,
                    format!("{} fields, the header has {}", fields.len(), header.len()),
                ));
            }
            let subject: SubjectId =
                fields[0]
                    .parse()
                    .map_err(|e: crate::experiment::schedule::InvalidSubjectId| {
                        parse(i + 2, e.to_string())
                    })?;
            if fields[3].len() != 64 || !fields[3].chars().all(|c| c.is_ascii_hexdigit()) {
                return Err(parse(i + 2, "token_sha256: expected 64 hex digits".into()));
            }
            let params = header[4..]
                .iter()
                .zip(&fields[4..])
                .filter(|(_, v)| !v.is_empty())
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect();
            self.by_token
                .insert(fields[3].to_string(), self.participants.len());
            self.participants.push(Participant {
                subject,
                token_sha256: fields[3].to_string(),
                enrolled: fields[1].to_string(),
                via: fields[2].to_string(),
                params,
            });
        }
        for column in &header[4..] {
            if !self.id_params.iter().any(|p| p == column) {
                self.id_params.push(column.to_string());
            }
        }
        Ok(())
    }

    /// The participants, in enrolment order.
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

    /// Enrols a participant with the next subject number; records the
    /// recruitment parameters among `params` (others are ignored) and
    /// returns the new token. The registry is on disk before this returns.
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
            if value.is_empty() {
                continue;
            }
            let stored = if self.hash_params {
                hash_param(value)
            } else {
                value.clone()
            };
            // One enrolment per recruitment id: a participant's second visit
            // continues with the token their browser kept.
            if name == "PROLIFIC_PID"
                && self
                    .participants
                    .iter()
                    .any(|p| p.params.get(name) == Some(&stored))
            {
                return Err(RegistryError::Duplicate {
                    name: name.clone(),
                    value: value.clone(),
                });
            }
            recorded.insert(name.clone(), stored);
        }
        let number = self
            .participants
            .iter()
            .filter_map(|p| p.subject.number())
            .chain([self.floor])
            .max()
            .unwrap_or(0)
            + 1;
        let subject: SubjectId = format!("{number:03}")
            .parse()
            .expect("digits are a subject id");
        let token = new_token()?;
        let participant = Participant {
            subject,
            token_sha256: sha256_hex(token.as_bytes()),
            enrolled: utc_now(),
            via: via.to_string(),
            params: recorded,
        };
        self.participants.push(participant.clone());
        if let Err(e) = atomic::write_file(&self.path, self.to_tsv().as_bytes()) {
            self.participants.pop();
            return Err(e.into());
        }
        self.by_token.insert(
            participant.token_sha256.clone(),
            self.participants.len() - 1,
        );
        Ok((participant, token))
    }

    fn to_tsv(&self) -> String {
        let mut out = String::from("subject\tenrolled\tvia\ttoken_sha256");
        for p in &self.id_params {
            out.push('\t');
            out.push_str(p);
        }
        out.push('\n');
        for p in &self.participants {
            out.push_str(&format!(
                "{}\t{}\t{}\t{}",
                p.subject, p.enrolled, p.via, p.token_sha256
            ));
            for name in &self.id_params {
                out.push('\t');
                out.push_str(p.params.get(name).map_or("", String::as_str));
            }
            out.push('\n');
        }
        out
    }
}

/// The highest subject number among the session files (`sub-<id>_ses-<n>…`)
/// in `data_dir` (0 when none), so online subjects never take a lab
/// subject's id.
fn highest_session_subject(data_dir: &Path) -> u64 {
    let Ok(entries) = std::fs::read_dir(data_dir) else {
        return 0;
    };
    entries
        .filter_map(Result::ok)
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            SessionFileName::parse(&name)?.subject.number()
        })
        .max()
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enrolment_numbers_subjects_in_turn_after_the_lab_sessions_and_survives_a_reopen() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("sub-004_ses-1.json"), "{}").unwrap();
        let mut r = Registry::open(dir.path(), &["SONA".into()], false).unwrap();
        let params: BTreeMap<String, String> =
            [("PROLIFIC_PID", "abc"), ("SONA", "7"), ("evil", "x")]
                .into_iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect();
        let (p1, t1) = r.enrol("link", &params).unwrap();
        let (p2, t2) = r.enrol("invite", &BTreeMap::new()).unwrap();
        assert_eq!((p1.subject.as_str(), p2.subject.as_str()), ("005", "006"));
        assert_eq!(t1.len(), 64);
        assert_ne!(t1, t2);
        assert_eq!(p1.params.get("SONA").map(String::as_str), Some("7"));
        assert!(!p1.params.contains_key("evil"));
        let dup = r.enrol("link", &params).unwrap_err();
        assert!(matches!(dup, RegistryError::Duplicate { .. }), "{dup}");
        let text = std::fs::read_to_string(dir.path().join(REGISTRY_FILE)).unwrap();
        assert!(!text.contains(&t1), "the token itself is never stored");
        let r = Registry::open(dir.path(), &[], false).unwrap();
        assert_eq!(r.find(&t2).unwrap().subject.as_str(), "006");
        assert_eq!(r.find(&t1).unwrap().params["PROLIFIC_PID"], "abc");
        assert!(r.find("0".repeat(64).as_str()).is_none());
    }

    #[test]
    fn hashed_parameters_are_not_stored_in_clear_and_bad_ones_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Registry::open(dir.path(), &[], true).unwrap();
        let one = |v: &str| {
            [("PROLIFIC_PID".to_string(), v.to_string())]
                .into_iter()
                .collect()
        };
        let (p, _) = r.enrol("link", &one("5f0c0ffee")).unwrap();
        assert_eq!(p.params["PROLIFIC_PID"], hash_param("5f0c0ffee"));
        assert!(!std::fs::read_to_string(dir.path().join(REGISTRY_FILE))
            .unwrap()
            .contains("5f0c0ffee"));
        assert!(matches!(
            r.enrol("link", &one("a\tb")),
            Err(RegistryError::BadParam { .. })
        ));
        assert!(matches!(
            r.enrol("link", &one(&"x".repeat(129))),
            Err(RegistryError::BadParam { .. })
        ));
        assert_eq!(r.participants().len(), 1);
    }
}
