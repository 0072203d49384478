//! Reading trial data: long-format CSV files, one row per trial.
//!
//! Any CSV with a header that names the columns `subject`, `layout`,
//! `condition`, `rt_s` and `hit` is read, with `session`, `trial`,
//! `practice` and `misclicks` where present; other columns (click
//! position, timestamps...) are ignored, so session files of this crate and
//! data from other tools read alike. Every value is checked as it is read and
//! the first bad one is reported with its file and line, so a mistyped cell
//! never silently changes a result.
//!
//! What lives here: finding the CSV files, parsing and validating rows,
//! interning subject and layout ids, and the duplicate-trial check. What does
//! not: which trials enter the analysis ([`super::Options`]) and any
//! statistics.
//!
//! ```no_run
//! use texsearch::analysis::data::Trials;
//! let trials = Trials::read(&["experiments/texture-search/data".into()])?;
//! println!("{} trials from {} files", trials.len(), trials.files.len());
//! # Ok::<(), texsearch::analysis::data::ReadError>(())
//! ```

use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};

use crate::condition::Condition;
use crate::experiment::session::format::{CsvLines, SessionFile, SessionFileName, SessionMode};

/// The columns every trial file must have.
pub const REQUIRED_COLUMNS: [&str; 5] = ["subject", "layout", "condition", "rt_s", "hit"];

/// The columns the reader knows: the required ones, then those it uses
/// where present.
pub const KNOWN_COLUMNS: [&str; 9] = [
    "subject",
    "layout",
    "condition",
    "rt_s",
    "hit",
    "session",
    "trial",
    "practice",
    "misclicks",
];

/// The most misclicks one trial may record: far above any real count, so
/// a larger value is a corrupt cell, not a search.
pub const MAX_MISCLICKS: u32 = 100_000;

/// One `--column OURS=THEIRS`: read our column `ours` from the file's
/// column `theirs` (e.g. `subject=participant`, `rt_s=mouse.time`).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct ColumnMapping {
    /// One of [`KNOWN_COLUMNS`].
    pub ours: &'static str,
    /// The file's column name.
    pub theirs: String,
}

/// Why an option string for the reader is malformed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct OptionError(String);

impl std::str::FromStr for ColumnMapping {
    type Err = OptionError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (ours, theirs) = s.split_once('=').ok_or_else(|| {
            OptionError(format!(
                "expected OURS=THEIRS (e.g. subject=participant), got {s:?}"
            ))
        })?;
        let ours = KNOWN_COLUMNS
            .iter()
            .find(|c| **c == ours.trim())
            .ok_or_else(|| {
                OptionError(format!(
                    "{:?} is not a column the analysis reads (one of {})",
                    ours.trim(),
                    KNOWN_COLUMNS.join(", ")
                ))
            })?;
        let theirs = theirs.trim();
        if theirs.is_empty() || theirs.len() > 200 {
            return Err(OptionError(format!(
                "--column {ours}=: expected the file's column name (1 to 200 characters)"
            )));
        }
        Ok(ColumnMapping {
            ours,
            theirs: theirs.to_string(),
        })
    }
}

/// The unit of the search-time column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RtUnit {
    /// Seconds (this crate's session files, PsychoPy).
    #[default]
    S,
    /// Milliseconds (jsPsych, E-Prime, many web tools).
    Ms,
}

impl RtUnit {
    /// Units per second. Values are divided by it: 2256 / 1000 is the
    /// double nearest 2.256, 2256 × 0.001 is not.
    #[must_use]
    pub fn per_second(self) -> f64 {
        match self {
            RtUnit::S => 1.0,
            RtUnit::Ms => 1000.0,
        }
    }
}

impl std::str::FromStr for RtUnit {
    type Err = OptionError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "s" => Ok(RtUnit::S),
            "ms" => Ok(RtUnit::Ms),
            _ => Err(OptionError(format!("expected s or ms, got {s:?}"))),
        }
    }
}

/// `--condition-map "orig=Original,blur=Blurry,…"`: the file's condition
/// labels and the conditions they stand for. Labels not in the map must
/// be condition names.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize)]
pub struct ConditionMap(pub Vec<(String, Condition)>);

impl ConditionMap {
    /// Whether a label the map does not list may stand for itself: always
    /// without a map; with one, only when it is one of the map's
    /// conditions, so that a label the map forgot (`sharp2` when the map
    /// lists `sharp1`) is refused rather than read as a condition of its own.
    fn admits_unmapped(&self, condition: Condition) -> bool {
        self.0.is_empty() || self.0.iter().any(|(_, c)| *c == condition)
    }

    fn get(&self, label: &[u8]) -> Option<Condition> {
        self.0
            .iter()
            .find(|(l, _)| l.as_bytes() == label)
            .map(|(_, c)| *c)
    }
}

impl std::str::FromStr for ConditionMap {
    type Err = OptionError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut pairs: Vec<(String, Condition)> = Vec::new();
        for item in s.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            let (label, name) = item.split_once('=').ok_or_else(|| {
                OptionError(format!(
                    "expected LABEL=CONDITION (e.g. orig=Original), got {item:?}"
                ))
            })?;
            let label = label.trim();
            let condition = name.trim().parse::<Condition>().map_err(|e| {
                OptionError(format!(
                    "{label}={}: expected a condition name after '=' (the thesis's Original, Blurry, Blurrier, Sharp, Sharper, or a set's own): {e}",
                    name.trim()
                ))
            })?;
            if label.is_empty() || pairs.iter().any(|(l, _)| l == label) {
                return Err(OptionError(format!(
                    "{item:?}: each label must be non-empty and given once"
                )));
            }
            pairs.push((label.to_string(), condition));
        }
        if pairs.is_empty() || pairs.len() > 1000 {
            return Err(OptionError(
                "expected 1 to 1000 LABEL=CONDITION pairs, comma-separated".into(),
            ));
        }
        Ok(ConditionMap(pairs))
    }
}

/// How files from other tools are read: column names, the search time's
/// unit and condition labels.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct ReadOptions {
    /// Our column → the file's column; unmapped columns keep our names.
    pub columns: Vec<ColumnMapping>,
    /// The unit of the search-time column.
    pub rt_unit: RtUnit,
    /// Condition labels other than our names.
    pub conditions: ConditionMap,
}

impl ReadOptions {
    /// The file's name for our column `ours`.
    #[must_use]
    pub fn column<'a>(&'a self, ours: &'a str) -> &'a str {
        self.columns
            .iter()
            .rev()
            .find(|m| m.ours == ours)
            .map_or(ours, |m| m.theirs.as_str())
    }
}

/// Why trial data could not be read. Every variant names the file, and the
/// line where one applies (line 1 is the header).
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file or folder could not be opened or listed.
    #[error("{}: {error}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error (part of the message, not a separate cause,
        /// so the one-line error does not repeat it).
        error: std::io::Error,
    },
    /// A folder given as data holds no `.csv` file.
    #[error("{}: no .csv files in this folder", path.display())]
    NoCsvFiles {
        /// The folder.
        path: PathBuf,
    },
    /// The CSV itself is malformed (e.g. a row with too many fields).
    #[error("{}:{line}: malformed CSV: {message}", path.display())]
    Csv {
        /// The file.
        path: PathBuf,
        /// The line of the record.
        line: u64,
        /// What the CSV reader reported.
        message: String,
    },
    /// The header lacks required columns.
    #[error("{}:1: missing column{} {} (a trial file needs subject, layout, condition, rt_s, hit; --column maps other names)",
            path.display(), if missing.len() > 1 { "s" } else { "" }, missing.join(", "))]
    MissingColumns {
        /// The required columns that are absent, as the file would name
        /// them (`mouse.time (for rt_s)` where mapped).
        missing: Vec<String>,
        /// The file.
        path: PathBuf,
    },
    /// The header names a column twice, so which cell is meant is unclear.
    #[error("{}:1: the header names column {column} twice (fields {first} and {second})", path.display())]
    DuplicateColumn {
        /// The file.
        path: PathBuf,
        /// The column name.
        column: String,
        /// Its first field, counted from 1.
        first: usize,
        /// The repeated field.
        second: usize,
    },
    /// A cell holds a value the column does not allow.
    #[error("{}:{line}: column {column}: expected {expected}, found {found:?}", path.display())]
    InvalidValue {
        /// The file.
        path: PathBuf,
        /// The line of the row.
        line: u64,
        /// The column: ours, with the file's name where `--column` maps it
        /// (`mouse.time (rt_s)`).
        column: String,
        /// The value found, as written.
        found: String,
        /// What the column allows.
        expected: std::borrow::Cow<'static, str>,
    },
    /// The same trial twice: the same (subject, session, trial) where the
    /// files have those columns, else the same subject, layout and
    /// condition (often the same file given twice, or a row written twice).
    #[error("{}:{line}: duplicate trial: {what} already at {}:{first_line}{hint}",
            path.display(), first_path.display())]
    DuplicateTrial {
        /// The file of the repeated row.
        path: PathBuf,
        /// Its line.
        line: u64,
        /// The file of the first occurrence.
        first_path: PathBuf,
        /// Its line.
        first_line: u64,
        /// What identifies the trial, e.g. `subject S1, session 1, trial 3
        /// (layout L1, Sharp)`.
        what: String,
        /// How to tell repeats from duplicates, where the files cannot.
        hint: &'static str,
    },
}

/// Where a trial row came from, for error messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Source {
    /// Index into [`Trials::files`].
    pub file: u32,
    /// The line in that file (1 is the header).
    pub line: u64,
}

/// All trials read from the data files, column by column.
///
/// Subjects and layouts are interned: `subject[i]` indexes
/// [`Trials::subject_ids`] in order of first appearance.
#[derive(Debug, Clone, Default)]
pub struct Trials {
    /// The files read, in reading order.
    pub files: Vec<PathBuf>,
    /// Subject ids, in order of first appearance.
    pub subject_ids: Vec<String>,
    /// Layout ids, in order of first appearance.
    pub layout_ids: Vec<String>,
    /// Per trial: index into `subject_ids`.
    pub subject: Vec<u32>,
    /// Per trial: index into `layout_ids`.
    pub layout: Vec<u32>,
    /// Per trial: the condition.
    pub condition: Vec<Condition>,
    /// Per trial: search time in seconds; NaN for a miss whose `rt_s` cell
    /// is empty (e.g. a timeout).
    pub rt_s: Vec<f64>,
    /// Per trial: whether the subject clicked the target.
    pub hit: Vec<bool>,
    /// Per trial: file and line.
    pub source: Vec<Source>,
    /// Session labels (the `session` column's values), in order of first
    /// appearance.
    pub session_ids: Vec<String>,
    /// Per trial: index into `session_ids`, or [`NONE`] where the file has
    /// no `session` column. May be empty for trials built in memory (the
    /// simulator's), which then have no session.
    pub session: Vec<u32>,
    /// Trial labels (the `trial` column's values), in order of first
    /// appearance.
    pub trial_ids: Vec<String>,
    /// Per trial: index into `trial_ids`, or [`NONE`] where the file has no
    /// `trial` column; may be empty, as `session`.
    pub trial: Vec<u32>,
    /// Per trial: clicks off the target (the session file's `misclicks`
    /// column), or [`NONE`] where the file has no such column; may be
    /// empty, as `session`.
    pub misclicks: Vec<u32>,
    /// Rows skipped because they have neither layout nor condition, or an
    /// empty `trial` cell: the rows other tools write for instructions,
    /// fixation, practice loops and the like.
    pub non_trial_rows: usize,
    /// Torn last lines of session CSVs, left out.
    pub torn_lines: Vec<TornLine>,
    /// Declined sessions in the folders read, left out (their sidecar says
    /// `declined`; they hold no trials).
    pub declined_sessions: usize,
    /// Per file: its session sidecar's record (mode, participant values),
    /// `None` for a file without one (another tool's CSV).
    pub records: Vec<Option<super::sample::SessionRecord>>,
    /// Per subject: where its sessions ran (`None` without a sidecar). A
    /// subject is keyed by its id and mode, so lab `06` and online `06`
    /// from two folders are two subjects (named `06 (lab)` and `06
    /// (online)`), and `06` and `006` are two subjects in any case.
    pub subject_mode: Vec<Option<SessionMode>>,
    /// The folders the files were read from, in order of first appearance.
    pub folders: Vec<PathBuf>,
}

/// A session CSV's last line without a newline (a crash while the row was
/// written), left out as `run --resume` moves it aside
/// ([`crate::experiment::session::format::CsvLines`]).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct TornLine {
    /// The file.
    pub path: PathBuf,
    /// The bytes left out.
    pub bytes: u64,
}

/// The index of a per-trial label that is absent (the file has no such
/// column).
pub const NONE: u32 = u32::MAX;

/// Interns ids, remembering the last one because consecutive rows of a
/// session file nearly always share subject (and the lookup is the hot path
/// when reading a million rows).
struct Interner {
    map: HashMap<Box<[u8]>, u32>,
    last: Option<(Box<[u8]>, u32)>,
}

impl Interner {
    fn new() -> Self {
        Interner {
            map: HashMap::new(),
            last: None,
        }
    }

    fn intern(&mut self, key: &[u8], names: &mut Vec<String>) -> u32 {
        if let Some((k, id)) = &self.last {
            if **k == *key {
                return *id;
            }
        }
        let id = match self.map.get(key) {
            Some(&id) => id,
            None => {
                let id = names.len() as u32;
                names.push(String::from_utf8_lossy(key).into_owned());
                self.map.insert(key.into(), id);
                id
            }
        };
        self.last = Some((key.into(), id));
        id
    }
}

impl Trials {
    /// Where subject `s`'s sessions ran: `None` without a sidecar, and for
    /// trials not read from files (a simulation's).
    #[must_use]
    pub fn mode_of(&self, s: usize) -> Option<SessionMode> {
        self.subject_mode.get(s).copied().flatten()
    }

    /// Reads every trial from `paths`: CSV files, or folders whose `.csv`
    /// files (not recursing) are read in name order.
    ///
    /// # Errors
    /// The first unreadable file, missing column, invalid value or duplicate
    /// trial, as a [`ReadError`] naming file and line.
    pub fn read(paths: &[PathBuf]) -> Result<Trials, ReadError> {
        Trials::read_with(paths, &ReadOptions::default())
    }

    /// Reads every trial from `paths` as [`Trials::read`], with the column
    /// names, search-time unit and condition labels of `options`.
    ///
    /// # Errors
    /// As [`Trials::read`].
    pub fn read_with(paths: &[PathBuf], options: &ReadOptions) -> Result<Trials, ReadError> {
        let mut trials = Trials::default();
        let mut subjects = Interner::new();
        let mut layouts = Interner::new();
        let mut sessions = Interner::new();
        let mut trial_labels = Interner::new();
        let (files, declined) = csv_files(paths)?;
        trials.declined_sessions = declined;
        let mut modes = super::sample::FolderModes::default();
        for file in files {
            let folder = file.parent().map(Path::to_path_buf).unwrap_or_default();
            if !trials.folders.contains(&folder) {
                trials.folders.push(folder);
            }
            trials.records.push(modes.record_of(&file));
            let mut interners = Interners {
                subjects: &mut subjects,
                layouts: &mut layouts,
                sessions: &mut sessions,
                trials: &mut trial_labels,
            };
            trials.read_file(&file, &mut interners, options)?;
        }
        trials.name_subjects();
        trials.check_duplicates()?;
        Ok(trials)
    }

    /// Splits the interned `id \0 mode` keys into ids and modes, naming a
    /// subject by its id alone unless another mode has the same id.
    fn name_subjects(&mut self) {
        let split: Vec<(String, Option<SessionMode>)> = self
            .subject_ids
            .iter()
            .map(|key| match key.rsplit_once('\0') {
                Some((id, mode)) => (
                    id.to_string(),
                    SessionMode::ALL.into_iter().find(|m| m.name() == mode),
                ),
                None => (key.clone(), None),
            })
            .collect();
        let mut per_id: HashMap<&str, usize> = HashMap::new();
        for (id, _) in &split {
            *per_id.entry(id).or_default() += 1;
        }
        self.subject_ids = split
            .iter()
            .map(|(id, mode)| match (per_id[id.as_str()], mode) {
                (1, _) => id.clone(),
                (_, Some(m)) => format!("{id} ({m})"),
                (_, None) => format!("{id} (no sidecar)"),
            })
            .collect();
        self.subject_mode = split.into_iter().map(|(_, m)| m).collect();
    }

    /// The number of trials.
    #[must_use]
    pub fn len(&self) -> usize {
        self.subject.len()
    }

    /// Whether there are no trials.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.subject.is_empty()
    }

    /// Trial `i`'s index into [`Trials::session_ids`], if its file has a
    /// `session` column.
    #[must_use]
    pub fn session_of(&self, i: usize) -> Option<u32> {
        self.session.get(i).copied().filter(|&s| s != NONE)
    }

    /// Trial `i`'s misclicks, if its file has a `misclicks` column.
    #[must_use]
    pub fn misclicks_of(&self, i: usize) -> Option<u32> {
        self.misclicks.get(i).copied().filter(|&m| m != NONE)
    }

    /// Trial `i`'s index into [`Trials::trial_ids`], if its file has a
    /// `trial` column.
    #[must_use]
    pub fn trial_of(&self, i: usize) -> Option<u32> {
        self.trial.get(i).copied().filter(|&t| t != NONE)
    }

    /// The file and line of trial `i`.
    #[must_use]
    pub fn location(&self, i: usize) -> Location<'_> {
        let s = self.source[i];
        Location {
            path: &self.files[s.file as usize],
            line: s.line,
        }
    }

    fn read_file(
        &mut self,
        path: &Path,
        interners: &mut Interners<'_>,
        options: &ReadOptions,
    ) -> Result<(), ReadError> {
        let csv_error = |e: csv::Error| ReadError::Csv {
            path: path.to_path_buf(),
            line: e.position().map_or(0, csv::Position::line),
            message: match e.kind() {
                csv::ErrorKind::UnequalLengths {
                    expected_len, len, ..
                } => format!("{len} fields where the header has {expected_len}"),
                _ => e.to_string(),
            },
        };
        // A texsearch session CSV is written a row at a time, so a last
        // line without a newline is a torn write; other tools' files often
        // end without one.
        let session_csv = path
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(SessionFileName::parse)
            .is_some_and(|n| n.file == SessionFile::Csv && n.torn.is_none());
        let mut lines = if session_csv {
            CsvLines::open(path)
        } else {
            CsvLines::open_whole(path)
        }
        .map_err(|error| ReadError::Io {
            path: path.to_path_buf(),
            error,
        })?;
        if lines.torn_bytes() > 0 {
            self.torn_lines.push(TornLine {
                path: path.to_path_buf(),
                bytes: lines.torn_bytes(),
            });
        }
        let reader = lines.reader();
        let header = reader.byte_headers().map_err(csv_error)?.clone();
        let find = |ours: &str| {
            let name = options.column(ours);
            header.iter().position(|h| {
                // A UTF-8 byte-order mark (Excel writes one) would otherwise
                // hide the first column's name.
                let h = h.strip_prefix(b"\xef\xbb\xbf").unwrap_or(h);
                h.trim_ascii() == name.as_bytes()
            })
        };
        let names: Vec<&[u8]> = header
            .iter()
            .map(|h| h.strip_prefix(b"\xef\xbb\xbf").unwrap_or(h).trim_ascii())
            .collect();
        for (j, name) in names.iter().enumerate() {
            if let Some(i) = names[..j].iter().position(|n| n == name) {
                if !name.is_empty() {
                    return Err(ReadError::DuplicateColumn {
                        path: path.to_path_buf(),
                        column: String::from_utf8_lossy(name).into_owned(),
                        first: i + 1,
                        second: j + 1,
                    });
                }
            }
        }
        let cols: Vec<Option<usize>> = REQUIRED_COLUMNS.iter().map(|c| find(c)).collect();
        let missing: Vec<String> = REQUIRED_COLUMNS
            .iter()
            .zip(&cols)
            .filter(|(_, c)| c.is_none())
            .map(|(name, _)| match options.column(name) {
                theirs if theirs == *name => theirs.to_string(),
                theirs => format!("{theirs} (for {name})"),
            })
            .collect();
        if !missing.is_empty() {
            return Err(ReadError::MissingColumns {
                path: path.to_path_buf(),
                missing,
            });
        }
        let [c_subject, c_layout, c_condition, c_rt, c_hit] =
            [0, 1, 2, 3, 4].map(|k| cols[k].expect("checked above"));
        // Session files mark practice trials; they are not data.
        let c_practice = find("practice");
        // What identifies a trial, where the file says.
        let c_session = find("session");
        let c_trial = find("trial");
        // Session files count clicks off the target; other tools may not.
        let c_misclicks = find("misclicks");

        let file_index = self.files.len() as u32;
        self.files.push(path.to_path_buf());
        // The subject's key carries its file's mode (see `subject_mode`).
        let mode_suffix: Vec<u8> = match self.records.last().and_then(|r| r.as_ref()?.mode) {
            Some(m) => format!("\0{m}").into_bytes(),
            None => Vec::new(),
        };
        let mut key: Vec<u8> = Vec::new();
        let mut record = csv::ByteRecord::new();
        while reader.read_byte_record(&mut record).map_err(csv_error)? {
            let line = record.position().map_or(0, csv::Position::line);
            let invalid =
                |column: &str, found: &[u8], expected: &'static str| ReadError::InvalidValue {
                    path: path.to_path_buf(),
                    line,
                    column: column_name(options, column),
                    found: String::from_utf8_lossy(found).into_owned(),
                    expected: expected.into(),
                };
            let field = |k: usize| record.get(k).unwrap_or(b"").trim_ascii();
            if c_practice.is_some_and(|k| field(k) == b"1") {
                continue;
            }
            // PsychoPy and jsPsych write a row for every routine or plugin
            // (instructions, fixation) into the same file; a row with
            // neither layout nor condition is one of those, not a trial.
            if field(c_layout).is_empty() && field(c_condition).is_empty() {
                self.non_trial_rows += 1;
                continue;
            }
            // A loop's counter mapped to `trial` (PsychoPy's `trials.thisN`)
            // is empty on the rows of every other loop (practice) and
            // routine: those are not main trials either.
            if c_trial.is_some_and(|k| field(k).is_empty()) {
                self.non_trial_rows += 1;
                continue;
            }

            let subject = field(c_subject);
            if subject.is_empty() {
                return Err(invalid("subject", subject, "a subject id"));
            }
            let layout = field(c_layout);
            if layout.is_empty() {
                return Err(invalid("layout", layout, "a layout id"));
            }
            let condition = field(c_condition);
            let condition = options
                .conditions
                .get(condition)
                .or_else(|| {
                    std::str::from_utf8(condition)
                        .ok()
                        .and_then(|s| s.parse::<Condition>().ok())
                        .filter(|c| options.conditions.admits_unmapped(*c))
                })
                .ok_or_else(|| ReadError::InvalidValue {
                    path: path.to_path_buf(),
                    line,
                    column: column_name(options, "condition"),
                    found: String::from_utf8_lossy(condition).into_owned(),
                    expected: condition_expected(&options.conditions).into(),
                })?;
            let hit = parse_hit(field(c_hit))
                .ok_or_else(|| invalid("hit", field(c_hit), "1 or 0 (or true or false)"))?;
            let rt = field(c_rt);
            let rt_s = match parse_rt(rt) {
                // A miss may have no search time (the presenter's timeout,
                // jsPsych's null).
                None if !hit => f64::NAN,
                Some(v) if v.is_finite() && v >= 0.0 => v / options.rt_unit.per_second(),
                _ => {
                    return Err(invalid(
                        "rt_s",
                        rt,
                        match options.rt_unit {
                            RtUnit::S => "a non-negative number of seconds",
                            RtUnit::Ms => "a non-negative number of milliseconds (--rt-unit ms)",
                        },
                    ))
                }
            };

            let label = |c: Option<usize>, what: &'static str| match c {
                None => Ok(None),
                Some(k) if field(k).is_empty() => {
                    Err(invalid(what, b"", "a value (the column is present)"))
                }
                Some(k) => Ok(Some(field(k))),
            };
            let session = label(c_session, "session")?;
            let trial = label(c_trial, "trial")?;
            let misclicks = match c_misclicks {
                None => NONE,
                Some(k) => std::str::from_utf8(field(k))
                    .ok()
                    .and_then(|v| v.parse::<u32>().ok())
                    .filter(|&m| m <= MAX_MISCLICKS)
                    .ok_or_else(|| {
                        invalid(
                            "misclicks",
                            field(k),
                            "a whole number of clicks from 0 to 100000",
                        )
                    })?,
            };
            key.clear();
            key.extend_from_slice(subject);
            key.extend_from_slice(&mode_suffix);
            self.subject
                .push(interners.subjects.intern(&key, &mut self.subject_ids));
            self.layout
                .push(interners.layouts.intern(layout, &mut self.layout_ids));
            self.session.push(session.map_or(NONE, |v| {
                interners.sessions.intern(v, &mut self.session_ids)
            }));
            self.trial
                .push(trial.map_or(NONE, |v| interners.trials.intern(v, &mut self.trial_ids)));
            self.misclicks.push(misclicks);
            self.condition.push(condition);
            self.rt_s.push(rt_s);
            self.hit.push(hit);
            self.source.push(Source {
                file: file_index,
                line,
            });
        }
        Ok(())
    }

    /// A trial is identified by (subject, session, trial) where the files
    /// have those columns, so a subject may see a layout in a condition
    /// several times (sessions, repeated blocks) but the same file given
    /// twice, or a row written twice, is an error. Without a `trial` column
    /// a repeat cannot be told from a duplicate, so there the key is
    /// (subject, session, layout, condition). Found by sorting keys, which is
    /// much faster than hashing a million rows.
    fn check_duplicates(&self) -> Result<(), ReadError> {
        let key = |i: usize| -> (u32, u32, u64, u32) {
            let session = self.session_of(i).unwrap_or(NONE);
            let id = match self.trial_of(i) {
                Some(t) => u64::from(t),
                // Above every trial label, so the two kinds never meet.
                None => {
                    (1 << 63)
                        | (u64::from(self.layout[i]) << 16)
                        | u64::from(self.condition[i].interned_index())
                }
            };
            (self.subject[i], session, id, i as u32)
        };
        let mut keys: Vec<(u32, u32, u64, u32)> = (0..self.len()).map(key).collect();
        keys.sort_unstable();
        for w in keys.windows(2) {
            if (w[0].0, w[0].1, w[0].2) == (w[1].0, w[1].1, w[1].2) {
                let (first, dup) = (w[0].3 as usize, w[1].3 as usize);
                let (a, b) = (self.location(first), self.location(dup));
                return Err(ReadError::DuplicateTrial {
                    path: b.path.to_path_buf(),
                    line: b.line,
                    first_path: a.path.to_path_buf(),
                    first_line: a.line,
                    what: self.describe_trial(dup),
                    hint: if self.trial_of(dup).is_some() {
                        ""
                    } else {
                        " (without a trial column a repeat cannot be told from a duplicate: add trial and session columns for replicated designs)"
                    },
                });
            }
        }
        Ok(())
    }

    /// `subject S1, session 1, trial 3 (layout L1, Sharp)`, or without a
    /// trial column `subject S1, layout L1, condition Sharp`.
    fn describe_trial(&self, i: usize) -> String {
        let subject = &self.subject_ids[self.subject[i] as usize];
        let layout = &self.layout_ids[self.layout[i] as usize];
        let session = self.session_of(i).map_or(String::new(), |s| {
            format!(", session {}", self.session_ids[s as usize])
        });
        match self.trial_of(i) {
            Some(t) => format!(
                "subject {subject}{session}, trial {} (layout {layout}, {})",
                self.trial_ids[t as usize], self.condition[i]
            ),
            None => format!(
                "subject {subject}{session}, layout {layout}, condition {}",
                self.condition[i]
            ),
        }
    }
}

/// The id interners shared by every file of one read.
struct Interners<'a> {
    subjects: &'a mut Interner,
    layouts: &'a mut Interner,
    sessions: &'a mut Interner,
    trials: &'a mut Interner,
}

/// `rt_s`, or `mouse.time (rt_s)` where `--column` maps it.
fn column_name(options: &ReadOptions, ours: &str) -> String {
    match options.column(ours) {
        theirs if theirs == ours => ours.to_string(),
        theirs => format!("{theirs} ({ours})"),
    }
}

/// What a condition cell may hold: our names, and the labels of
/// `--condition-map`.
fn condition_expected(map: &ConditionMap) -> String {
    let names = "a condition name (the thesis's Original, Blurry, Blurrier, Sharp, Sharper, \
                 or a set's own: letters, digits, '-' and '_', starting with a letter)";
    if map.0.is_empty() {
        names.to_string()
    } else {
        let labels: Vec<&str> = map.0.iter().map(|(l, _)| l.as_str()).collect();
        let mut targets: Vec<&str> = map.0.iter().map(|(_, c)| c.name()).collect();
        targets.dedup();
        format!(
            "a --condition-map label ({}) or one of its conditions ({}); with a map, every other label must be mapped too",
            labels.join(", "),
            targets.join(", ")
        )
    }
}

/// `1`/`0`, or `true`/`false` in any case (jsPsych and PsychoPy write
/// booleans so).
fn parse_hit(cell: &[u8]) -> Option<bool> {
    match cell {
        b"1" => Some(true),
        b"0" => Some(false),
        c if c.eq_ignore_ascii_case(b"true") => Some(true),
        c if c.eq_ignore_ascii_case(b"false") => Some(false),
        _ => None,
    }
}

/// A search-time cell: a number, or a list of click times as PsychoPy's
/// mouse writes them (`[0.81, 2.35]`), whose last element is the click that
/// ended the trial. `None` for no time at all (empty, `null`, `None`, `NA`,
/// `[]`), which only a miss may have; an unparsable cell gives NaN.
fn parse_rt(cell: &[u8]) -> Option<f64> {
    let text = std::str::from_utf8(cell).ok()?.trim();
    let text = match text.strip_prefix('[').and_then(|t| t.strip_suffix(']')) {
        Some(list) => list.rsplit(',').next().unwrap_or("").trim(),
        None => text,
    };
    if ["", "null", "None", "NA", "NaN"].contains(&text) {
        return None;
    }
    Some(text.parse::<f64>().unwrap_or(f64::NAN))
}

/// A file and line, displayed as `path:line`.
#[derive(Debug, Clone, Copy)]
pub struct Location<'a> {
    /// The file.
    pub path: &'a Path,
    /// The line.
    pub line: u64,
}

impl fmt::Display for Location<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.path.display(), self.line)
    }
}

/// The CSV files named by `paths`: files as given, folders expanded to
/// their `.csv` files in name order, less those of declined sessions; and
/// how many declined sessions the folders hold.
fn csv_files(paths: &[PathBuf]) -> Result<(Vec<PathBuf>, usize), ReadError> {
    let mut files = Vec::new();
    let mut declined_total = 0;
    for path in paths {
        let io = |error| ReadError::Io {
            path: path.clone(),
            error,
        };
        let meta = std::fs::metadata(path).map_err(io)?;
        if !meta.is_dir() && !meta.is_file() {
            // A device or a FIFO (`/dev/zero`, a pipe) never ends or blocks.
            return Err(io(std::io::Error::other(
                "not a regular file or folder of CSV files",
            )));
        }
        if meta.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(path)
                .map_err(io)?
                .map(|e| e.map(|e| e.path()))
                .collect::<Result<_, _>>()
                .map_err(io)?;
            let declined: Vec<PathBuf> = found
                .iter()
                .filter(|p| is_declined_sidecar(p))
                .cloned()
                .collect();
            declined_total += declined.len();
            found.retain(|p| {
                p.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv"))
                    && p.is_file()
                    && !declined.contains(&p.with_extension("json"))
            });
            if found.is_empty() && declined.is_empty() {
                return Err(ReadError::NoCsvFiles { path: path.clone() });
            }
            found.sort();
            files.extend(found);
        } else {
            files.push(path.clone());
        }
    }
    Ok((files, declined_total))
}

/// Whether `path` is a session sidecar (`sub-<id>_ses-<n>.json`) whose
/// status is `declined`.
fn is_declined_sidecar(path: &Path) -> bool {
    use crate::experiment::session::format::{SessionFile, SessionFileName};
    #[derive(serde::Deserialize)]
    struct Status {
        status: crate::experiment::trial::SessionStatus,
    }
    let is_sidecar = path
        .file_name()
        .and_then(|n| n.to_str())
        .and_then(SessionFileName::parse)
        .is_some_and(|n| n.file == SessionFile::Sidecar && n.torn.is_none());
    is_sidecar
        && super::cursor::read_sidecar::<Status>(path)
            .is_ok_and(|s| s.status == crate::experiment::trial::SessionStatus::Declined)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn reads_required_columns_in_any_order_and_ignores_others() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "a.csv",
            "trial,hit,rt_s,extra,condition,layout,subject\n\
             1,1,2.5,x,Sharp,L1,S1\n2,0,,y,Blurry,L2,S1\n3,1,1.25,z,Original,L1,S2\n",
        );
        let t = Trials::read(&[p]).unwrap();
        assert_eq!(t.len(), 3);
        assert_eq!(t.subject_ids, ["S1", "S2"]);
        assert_eq!(t.layout, [0, 1, 0]);
        assert_eq!(t.condition[1], Condition::BLURRY);
        assert!(t.rt_s[1].is_nan() && !t.hit[1]);
        assert_eq!(t.rt_s[2], 1.25);
        assert_eq!(
            t.location(2).to_string(),
            format!("{}:4", dir.path().join("a.csv").display())
        );
    }

    #[test]
    fn excel_style_files_with_bom_crlf_and_quotes_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "excel.csv",
            "\u{feff}subject,layout,condition,rt_s,hit\r\n\"S 1\",L1,Sharp, 2.5 ,1\r\n",
        );
        let t = Trials::read(&[p]).unwrap();
        assert_eq!(t.subject_ids, ["S 1"]);
        assert_eq!(t.rt_s, [2.5]);
    }

    #[test]
    fn a_session_csvs_torn_last_line_is_left_out_but_other_files_keep_theirs() {
        let dir = tempfile::tempdir().unwrap();
        let h = "subject,layout,condition,rt_s,hit\n";
        let session = write(
            dir.path(),
            "sub-1_ses-1.csv",
            &format!("{h}S1,L1,Sharp,1,1\nS1,L2,Sharp,1.5,1"),
        );
        let t = Trials::read(std::slice::from_ref(&session)).unwrap();
        assert_eq!(t.len(), 1);
        assert_eq!(
            t.torn_lines,
            [TornLine {
                path: session,
                bytes: 17
            }]
        );
        let other = write(
            dir.path(),
            "psychopy.csv",
            &format!("{h}S1,L1,Sharp,1,1\r\nS1,L2,Sharp,1.5,1"),
        );
        let t = Trials::read(&[other]).unwrap();
        assert_eq!((t.len(), t.rt_s[1]), (2, 1.5));
        assert!(t.torn_lines.is_empty());
    }

    #[test]
    fn folders_are_expanded_to_their_csv_files_in_name_order() {
        let dir = tempfile::tempdir().unwrap();
        let h = "subject,layout,condition,rt_s,hit\n";
        write(
            dir.path(),
            "sub-2_ses-1.csv",
            &format!("{h}S2,L1,Sharp,1,1\n"),
        );
        write(
            dir.path(),
            "sub-1_ses-1.csv",
            &format!("{h}S1,L1,Sharp,1,1\n"),
        );
        write(dir.path(), "notes.txt", "not data");
        let t = Trials::read(&[dir.path().to_path_buf()]).unwrap();
        assert_eq!(t.subject_ids, ["S1", "S2"]);
        assert_eq!(t.files.len(), 2);
    }

    #[test]
    fn bad_values_name_file_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let h = "subject,layout,condition,rt_s,hit\n";
        let cases = [
            ("S1,L1,Sharp,abc,1\n", "a.csv:3: column rt_s"),
            ("S1,L1,Sharp,-0.5,1\n", "a.csv:3: column rt_s"),
            ("S1,L1,Sharp,,1\n", "a.csv:3: column rt_s"),
            (
                "S1,L1,Sharp,1.0,yes\n",
                "a.csv:3: column hit: expected 1 or 0",
            ),
            ("S1,L1,sharp,1.0,1\n", "a.csv:3: column condition"),
            ("S1,L1,Sharp,1.0\n", "a.csv:3: malformed CSV"),
        ];
        for (row, want) in cases {
            let p = write(
                dir.path(),
                "a.csv",
                &format!("{h}S0,L0,Original,2.0,1\n{row}"),
            );
            let e = Trials::read(&[p]).unwrap_err().to_string();
            assert!(e.contains(want), "{e:?} should contain {want:?}");
        }
    }

    #[test]
    fn missing_columns_are_listed() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(dir.path(), "a.csv", "subject,layout,rt\nS1,L1,2\n");
        let e = Trials::read(&[p]).unwrap_err().to_string();
        assert!(e.ends_with(
            "a.csv:1: missing columns condition, rt_s, hit (a trial file needs subject, layout, condition, rt_s, hit; --column maps other names)"
        ), "{e}");
    }

    #[test]
    fn a_file_given_twice_is_a_duplicate_trial() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "a.csv",
            "subject,layout,condition,rt_s,hit\nS1,L1,Sharp,1,1\nS1,L2,Sharp,1,1\n",
        );
        let e = Trials::read(&[p.clone(), p]).unwrap_err().to_string();
        assert!(
            e.contains(
                "a.csv:2: duplicate trial: subject S1, layout L1, condition Sharp already at"
            ),
            "{e}"
        );
    }

    #[test]
    fn sessions_and_repeated_blocks_are_trials_not_duplicates() {
        let dir = tempfile::tempdir().unwrap();
        let h = "subject,session,trial,layout,condition,rt_s,hit\n";
        let one = write(
            dir.path(),
            "sub-1_ses-1.csv",
            &format!("{h}S1,1,1,L1,Sharp,1.5,1\nS1,1,2,L1,Sharp,1.25,1\n"),
        );
        let two = write(
            dir.path(),
            "sub-1_ses-2.csv",
            &format!("{h}S1,2,1,L1,Sharp,1.0,1\n"),
        );
        let t = Trials::read(&[one.clone(), two]).unwrap();
        assert_eq!(t.len(), 3);
        assert_eq!(t.session_ids, ["1", "2"]);
        assert_eq!(t.session_of(2), Some(1));
        assert_eq!(t.trial_of(1), Some(1));
        let e = Trials::read(&[one.clone(), one]).unwrap_err().to_string();
        assert!(
            e.contains("sub-1_ses-1.csv:2: duplicate trial: subject S1, session 1, trial 1 (layout L1, Sharp) already at "),
            "{e}"
        );
        assert!(e.ends_with("sub-1_ses-1.csv:2"), "{e}");
    }

    #[test]
    fn a_trial_written_twice_names_both_lines() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "a.csv",
            "subject,session,trial,layout,condition,rt_s,hit\n\
             S1,1,1,L1,Sharp,1,1\nS1,1,2,L2,Blurry,1,1\nS1,1,2,L2,Blurry,1,1\n",
        );
        let e = Trials::read(&[p]).unwrap_err().to_string();
        assert!(
            e.contains("a.csv:4: duplicate trial: subject S1, session 1, trial 2 (layout L2, Blurry) already at ")
                && e.ends_with("a.csv:3"),
            "{e}"
        );
        // An empty session cell in a file that has the column is an error,
        // not a trial without a session.
        let p = write(
            dir.path(),
            "b.csv",
            "subject,session,trial,layout,condition,rt_s,hit\nS1,,1,L1,Sharp,1,1\n",
        );
        let e = Trials::read(&[p]).unwrap_err().to_string();
        assert!(e.contains("b.csv:2: column session"), "{e}");
    }

    #[test]
    fn without_a_trial_column_repeats_are_refused_with_a_hint() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "a.csv",
            "subject,session,layout,condition,rt_s,hit\nS1,1,L1,Sharp,1,1\nS1,2,L1,Sharp,1,1\nS1,2,L1,Sharp,2,1\n",
        );
        let e = Trials::read(&[p]).unwrap_err().to_string();
        assert!(
            e.contains("a.csv:4: duplicate trial: subject S1, session 2, layout L1, condition Sharp already at ")
                && e.contains("a.csv:3 (without a trial column"),
            "{e}"
        );
    }

    #[test]
    fn misclicks_are_read_where_the_file_has_them_and_checked() {
        let dir = tempfile::tempdir().unwrap();
        let with = write(
            dir.path(),
            "a.csv",
            "subject,layout,condition,rt_s,hit,misclicks\nS1,L1,Sharp,1,1,2\nS1,L2,Sharp,,0,0\n",
        );
        let without = write(
            dir.path(),
            "b.csv",
            "subject,layout,condition,rt_s,hit\nS2,L1,Sharp,1,1\n",
        );
        let t = Trials::read(&[with, without]).unwrap();
        assert_eq!(
            (0..3).map(|i| t.misclicks_of(i)).collect::<Vec<_>>(),
            [Some(2), Some(0), None]
        );
        for bad in ["-1", "1.5", "", "100001"] {
            let p = write(
                dir.path(),
                "c.csv",
                &format!("subject,layout,condition,rt_s,hit,misclicks\nS1,L1,Sharp,1,1,{bad}\n"),
            );
            let e = Trials::read(&[p]).unwrap_err().to_string();
            assert!(
                e.contains(
                    "c.csv:2: column misclicks: expected a whole number of clicks from 0 to 100000"
                ),
                "{e}"
            );
        }
    }

    #[test]
    fn option_strings_parse_or_say_what_was_expected() {
        let m: ColumnMapping = "rt_s = mouse.time".parse().unwrap();
        assert_eq!((m.ours, m.theirs.as_str()), ("rt_s", "mouse.time"));
        let e = "rt=mouse.time".parse::<ColumnMapping>().unwrap_err();
        assert!(e.to_string().contains("\"rt\" is not a column"), "{e}");
        assert!("subject".parse::<ColumnMapping>().is_err());
        assert_eq!("ms".parse::<RtUnit>().unwrap(), RtUnit::Ms);
        assert!("sec".parse::<RtUnit>().is_err());
        let map: ConditionMap = "orig=Original, b=Blurrier".parse().unwrap();
        assert_eq!(map.get(b"b"), Some(Condition::BLURRIER));
        assert_eq!(map.get(b"Blurrier"), None);
        assert!("orig=Original,orig=Sharp".parse::<ConditionMap>().is_err());
        assert!("orig=Sharp est".parse::<ConditionMap>().is_err());
        assert!("orig=sharp".parse::<ConditionMap>().is_err());
        assert!("".parse::<ConditionMap>().is_err());
    }

    #[test]
    fn cells_of_other_tools_read_as_their_documentation_writes_them() {
        assert_eq!(parse_hit(b"TRUE"), Some(true));
        assert_eq!(parse_hit(b"false"), Some(false));
        assert_eq!(parse_hit(b"yes"), None);
        assert_eq!(parse_rt(b"[0.81, 2.35]"), Some(2.35));
        assert_eq!(parse_rt(b"[1.5]"), Some(1.5));
        assert_eq!(parse_rt(b"[]"), None);
        assert_eq!(parse_rt(b"null"), None);
        assert!(parse_rt(b"fast").unwrap().is_nan());
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "js.csv",
            "\"rt\",\"pid\",\"scene\",\"emph\",\"correct\"\n\"null\",\"7\",\"\",\"\",\"\"\n\"2256\",\"7\",\"L1\",\"s2\",\"true\"\n\"null\",\"7\",\"L2\",\"o\",\"false\"\n",
        );
        let options = ReadOptions {
            columns: [
                "subject=pid",
                "layout=scene",
                "condition=emph",
                "rt_s=rt",
                "hit=correct",
            ]
            .iter()
            .map(|m| m.parse().unwrap())
            .collect(),
            rt_unit: RtUnit::Ms,
            conditions: "s2=Sharper,o=Original".parse().unwrap(),
        };
        let t = Trials::read_with(&[p], &options).unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(t.non_trial_rows, 1);
        assert_eq!(t.rt_s[0], 2.256);
        assert_eq!(t.condition, [Condition::SHARPER, Condition::ORIGINAL]);
        assert!(!t.hit[1] && t.rt_s[1].is_nan());
    }
}
