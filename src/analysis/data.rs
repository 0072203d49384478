//! Reading trial data: long-format CSV files, one row per trial.
//!
//! Any CSV with a header that names the columns `subject`, `layout`,
//! `condition`, `rt_s` and `hit` is read; other columns (trial index, click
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

/// The columns every trial file must have.
pub const REQUIRED_COLUMNS: [&str; 5] = ["subject", "layout", "condition", "rt_s", "hit"];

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
    #[error("{}:1: missing column{} {} (a trial file needs subject, layout, condition, rt_s, hit)",
            path.display(), if missing.len() > 1 { "s" } else { "" }, missing.join(", "))]
    MissingColumns {
        /// The file.
        path: PathBuf,
        /// The required columns that are absent.
        missing: Vec<&'static str>,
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
        /// The column.
        column: &'static str,
        /// The value found, as written.
        found: String,
        /// What the column allows.
        expected: &'static str,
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
    /// Reads every trial from `paths`: CSV files, or folders whose `.csv`
    /// files (not recursing) are read in name order.
    ///
    /// # Errors
    /// The first unreadable file, missing column, invalid value or duplicate
    /// trial, as a [`ReadError`] naming file and line.
    pub fn read(paths: &[PathBuf]) -> Result<Trials, ReadError> {
        let mut trials = Trials::default();
        let mut subjects = Interner::new();
        let mut layouts = Interner::new();
        let mut sessions = Interner::new();
        let mut trial_labels = Interner::new();
        for file in csv_files(paths)? {
            let mut interners = Interners {
                subjects: &mut subjects,
                layouts: &mut layouts,
                sessions: &mut sessions,
                trials: &mut trial_labels,
            };
            trials.read_file(&file, &mut interners)?;
        }
        trials.check_duplicates()?;
        Ok(trials)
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

    fn read_file(&mut self, path: &Path, interners: &mut Interners<'_>) -> Result<(), ReadError> {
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
        let file = std::fs::File::open(path).map_err(|error| ReadError::Io {
            path: path.to_path_buf(),
            error,
        })?;
        let mut reader = csv::ReaderBuilder::new()
            .buffer_capacity(1 << 16)
            .from_reader(std::io::BufReader::with_capacity(1 << 16, file));
        let header = reader.byte_headers().map_err(csv_error)?.clone();
        let find = |name: &str| {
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
        let missing: Vec<&'static str> = REQUIRED_COLUMNS
            .iter()
            .zip(&cols)
            .filter(|(_, c)| c.is_none())
            .map(|(name, _)| *name)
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

        let file_index = self.files.len() as u32;
        self.files.push(path.to_path_buf());
        let mut record = csv::ByteRecord::new();
        while reader.read_byte_record(&mut record).map_err(csv_error)? {
            let line = record.position().map_or(0, csv::Position::line);
            let invalid = |column, found: &[u8], expected| ReadError::InvalidValue {
                path: path.to_path_buf(),
                line,
                column,
                found: String::from_utf8_lossy(found).into_owned(),
                expected,
            };
            let field = |k: usize| record.get(k).unwrap_or(b"").trim_ascii();
            if c_practice.is_some_and(|k| field(k) == b"1") {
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
            let condition = std::str::from_utf8(condition)
                .ok()
                .and_then(|s| s.parse::<Condition>().ok())
                .ok_or_else(|| {
                    invalid(
                        "condition",
                        condition,
                        "one of Original, Blurry, Blurrier, Sharp, Sharper",
                    )
                })?;
            let hit = match field(c_hit) {
                b"1" => true,
                b"0" => false,
                other => return Err(invalid("hit", other, "1 or 0")),
            };
            let rt = field(c_rt);
            let rt_s = if rt.is_empty() && !hit {
                // A miss may have no search time (the presenter's timeout).
                f64::NAN
            } else {
                std::str::from_utf8(rt)
                    .ok()
                    .and_then(|s| s.parse::<f64>().ok())
                    .filter(|v| v.is_finite() && *v >= 0.0)
                    .ok_or_else(|| invalid("rt_s", rt, "a non-negative number of seconds"))?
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
            self.subject
                .push(interners.subjects.intern(subject, &mut self.subject_ids));
            self.layout
                .push(interners.layouts.intern(layout, &mut self.layout_ids));
            self.session.push(session.map_or(NONE, |v| {
                interners.sessions.intern(v, &mut self.session_ids)
            }));
            self.trial
                .push(trial.map_or(NONE, |v| interners.trials.intern(v, &mut self.trial_ids)));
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
                None => (1 << 63) | (u64::from(self.layout[i]) << 8) | self.condition[i] as u64,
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
/// their `.csv` files in name order.
fn csv_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, ReadError> {
    let mut files = Vec::new();
    for path in paths {
        let io = |error| ReadError::Io {
            path: path.clone(),
            error,
        };
        if std::fs::metadata(path).map_err(io)?.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(path)
                .map_err(io)?
                .map(|e| e.map(|e| e.path()))
                .collect::<Result<_, _>>()
                .map_err(io)?;
            found.retain(|p| {
                p.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv")) && p.is_file()
            });
            if found.is_empty() {
                return Err(ReadError::NoCsvFiles { path: path.clone() });
            }
            found.sort();
            files.extend(found);
        } else {
            files.push(path.clone());
        }
    }
    Ok(files)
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
        assert_eq!(t.condition[1], Condition::Blurry);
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
            "a.csv:1: missing columns condition, rt_s, hit (a trial file needs subject, layout, condition, rt_s, hit)"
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
}
