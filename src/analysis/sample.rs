//! The sample: where each session ran (lab, online, pilot) and who the
//! analysed participants were, as a methods section's "Participants"
//! paragraph gives them.
//!
//! Everything here comes from the session sidecars beside the trial files
//! (`sub-<id>_ses-<n>.json`) and, for online studies, the data folder's
//! participant registry (`online/participants.tsv`, read only: its
//! `screened-out` records). Data from other tools have no sidecars: their
//! mode and participant values are unknown, and the paragraph says so.
//!
//! A sidecar written before sessions recorded their mode is given one
//! where it can be told: `pilot` when it marks a simulated observer;
//! otherwise the holder the data folder's ledger (`subjects.tsv`) names
//! for the subject (`lab` or `online`); otherwise `online` when the
//! folder's registry enrolled the subject, else `lab`.
//!
//! ```
//! use texsearch::analysis::sample::{describe_number, NumberSummary};
//! let age = NumberSummary::of(&[21.0, 25.0, 29.0]).unwrap();
//! assert_eq!(describe_number("age", &age, Some("year")), "age M = 25.0, SD = 4.0, range 21–29 years (n = 3)");
//! ```

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use crate::experiment::definition::{FieldKind, ParticipantField};
use crate::experiment::participant::{ParticipantInfo, ParticipantValue};
use crate::experiment::session::format::SessionMode;
use crate::experiment::subjects::{LEDGER_FILE, ONLINE_REGISTRY_FILE};

/// What the analysis takes from one trial file's session sidecar.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SessionRecord {
    /// Where the session ran (recorded or inferred; `None` without a
    /// sidecar).
    pub mode: Option<SessionMode>,
    /// The participant's values.
    pub participant: ParticipantInfo,
    /// The experiment's participant fields (their kinds and levels).
    pub fields: Vec<ParticipantField>,
}

#[derive(serde::Deserialize)]
struct RecordedDefinition {
    #[serde(default)]
    participant: RecordedParticipant,
}

#[derive(serde::Deserialize, Default)]
struct RecordedParticipant {
    #[serde(default)]
    fields: Vec<ParticipantField>,
}

#[derive(serde::Deserialize)]
struct RecordedExperiment {
    definition: RecordedDefinition,
}

#[derive(serde::Deserialize)]
struct RecordedSidecar {
    #[serde(default)]
    pilot: bool,
    #[serde(default)]
    mode: Option<SessionMode>,
    subject: String,
    #[serde(default)]
    participant: ParticipantInfo,
    experiment: RecordedExperiment,
}

/// Holders and registry subjects of a data folder, read once per folder.
#[derive(Debug, Default)]
pub struct FolderModes {
    folders: HashMap<PathBuf, Folder>,
}

#[derive(Debug, Default)]
struct Folder {
    /// Subject id → `lab`/`online`/`pilot` from the ledger.
    ledger: Option<HashMap<String, SessionMode>>,
    /// Subjects the online registry enrolled.
    enrolled: Vec<String>,
}

impl FolderModes {
    /// The session record of the trial file `csv`: `None` when it is not
    /// a session file with a readable sidecar (another tool's CSV).
    pub fn record_of(&mut self, csv: &Path) -> Option<SessionRecord> {
        let (_, sidecar) = super::cursor::session_files(csv)?;
        let s: RecordedSidecar = super::cursor::read_sidecar(&sidecar).ok()?;
        let mode = s
            .mode
            .or(s.pilot.then_some(SessionMode::Pilot))
            .or_else(|| {
                let folder = self
                    .folders
                    .entry(csv.parent()?.to_path_buf())
                    .or_insert_with_key(|dir| read_folder(dir));
                Some(folder.mode_of(&s.subject))
            });
        Some(SessionRecord {
            mode,
            participant: s.participant,
            fields: s.experiment.definition.participant.fields,
        })
    }
}

impl Folder {
    fn mode_of(&self, subject: &str) -> SessionMode {
        if let Some(m) = self.ledger.as_ref().and_then(|l| l.get(subject)) {
            return *m;
        }
        if self.enrolled.iter().any(|s| s == subject) {
            SessionMode::Online
        } else {
            SessionMode::Lab
        }
    }
}

fn read_folder(dir: &Path) -> Folder {
    let ledger = std::fs::read_to_string(dir.join(LEDGER_FILE))
        .ok()
        .map(|text| {
            text.lines()
                .skip(1)
                .filter_map(|line| {
                    let mut f = line.split('\t');
                    let (subject, _, holder) = (f.next()?, f.next()?, f.next()?);
                    let mode = match holder {
                        "lab" => SessionMode::Lab,
                        "online" => SessionMode::Online,
                        "pilot" => SessionMode::Pilot,
                        _ => return None,
                    };
                    Some((subject.to_string(), mode))
                })
                .collect()
        });
    let enrolled = read_registry(dir)
        .ok()
        .flatten()
        .map(|rows| rows.into_iter().map(|r| r.subject).collect())
        .unwrap_or_default();
    Folder { ledger, enrolled }
}

/// One line of the online registry, as far as the sample needs it.
#[derive(Debug, Clone, PartialEq)]
struct RegistryRow {
    subject: String,
    screened_out: bool,
    reason: String,
}

/// Why the registry could not be read.
#[derive(Debug, thiserror::Error)]
#[error("{path}:{line}: {message}")]
pub struct RegistryError {
    /// The registry file.
    pub path: PathBuf,
    /// Its line (1 is the header).
    pub line: usize,
    /// What was wrong.
    pub message: String,
}

/// The registry of the data folder `dir`, or `Ok(None)` when it has none.
fn read_registry(dir: &Path) -> Result<Option<Vec<RegistryRow>>, RegistryError> {
    let path = dir.join(ONLINE_REGISTRY_FILE);
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(None);
    };
    let error = |line: usize, message: String| RegistryError {
        path: path.clone(),
        line,
        message,
    };
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split('\t').collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let c_subject =
        col("subject").ok_or_else(|| error(1, "expected a header with a subject column".into()))?;
    // Registries of older versions have no record column and no
    // screen-outs.
    let (c_record, c_reason) = (col("record"), col("reason"));
    let mut rows = Vec::new();
    for (k, line) in lines.enumerate() {
        if line.is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split('\t').collect();
        let get = |c: Option<usize>| c.and_then(|c| f.get(c)).copied().unwrap_or("");
        let subject = get(Some(c_subject));
        if subject.is_empty() {
            return Err(error(k + 2, "expected a subject id".into()));
        }
        rows.push(RegistryRow {
            subject: subject.to_string(),
            screened_out: get(c_record) == "screened-out",
            reason: get(c_reason).to_string(),
        });
    }
    Ok(Some(rows))
}

/// Participants turned away before any session of theirs started: the
/// registry's subjects whose last record is a screen-out and who have no
/// session in `dir`, with their reasons.
///
/// # Errors
/// A registry that is not one.
pub fn screened_out(dir: &Path) -> Result<Vec<(String, String)>, RegistryError> {
    let Some(rows) = read_registry(dir)? else {
        return Ok(Vec::new());
    };
    let mut last: BTreeMap<&str, &RegistryRow> = BTreeMap::new();
    for r in &rows {
        last.insert(&r.subject, r);
    }
    let has_session = |subject: &str| {
        std::fs::read_dir(dir).is_ok_and(|entries| {
            let prefix = format!("sub-{subject}_ses-");
            entries.filter_map(Result::ok).any(|e| {
                e.file_name()
                    .to_str()
                    .is_some_and(|n| n.starts_with(&prefix) && n.ends_with(".json"))
            })
        })
    };
    Ok(last
        .into_iter()
        .filter(|(s, r)| r.screened_out && !has_session(s))
        .map(|(s, r)| (s.to_string(), r.reason.clone()))
        .collect())
}

/// Mean, sample SD (n − 1), smallest and largest of a number field.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct NumberSummary {
    /// Participants with a value.
    pub n: usize,
    /// Their mean.
    pub mean: f64,
    /// Their sample SD (n − 1; `null` for one value).
    pub sd: Option<f64>,
    /// The smallest value.
    pub min: f64,
    /// The largest value.
    pub max: f64,
}

impl NumberSummary {
    /// The summary of `values`, `None` when there are none.
    #[must_use]
    pub fn of(values: &[f64]) -> Option<NumberSummary> {
        let n = values.len();
        if n == 0 {
            return None;
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let ss: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
        Some(NumberSummary {
            n,
            mean,
            sd: (n > 1).then(|| (ss / (n - 1) as f64).sqrt()),
            min: values.iter().copied().fold(f64::INFINITY, f64::min),
            max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        })
    }
}

/// "age M = 25.0, SD = 4.0, range 21–29 years (n = 3)".
#[must_use]
pub fn describe_number(name: &str, s: &NumberSummary, units: Option<&str>) -> String {
    let units = units.map_or(String::new(), |u| format!(" {u}s"));
    let sd =
        s.sd.map_or("SD undefined".to_string(), |sd| format!("SD = {sd:.1}"));
    format!(
        "{name} M = {:.1}, {sd}, range {}–{}{units} (n = {})",
        s.mean,
        trim_number(s.min),
        trim_number(s.max),
        s.n
    )
}

fn trim_number(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{v:.0}")
    } else {
        format!("{v}")
    }
}

/// One number field over the analysed participants.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NumberField {
    /// The field's name (`age`).
    pub field: String,
    /// Its unit, as the experiment gives it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub units: Option<String>,
    /// The summary (`null` when nobody gave one).
    pub summary: Option<NumberSummary>,
    /// Participants without a value.
    pub missing: usize,
}

/// One choice field over the analysed participants.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ChoiceField {
    /// The field's name (`sex`).
    pub field: String,
    /// Per level, in the experiment's order: how many chose it.
    pub counts: Vec<LevelCount>,
    /// Participants without a value.
    pub missing: usize,
}

/// How many participants chose a level.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LevelCount {
    /// The level.
    pub level: String,
    /// Participants.
    pub n: usize,
}

/// Participants per mode.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ModeCount {
    /// `lab`, `online`, `pilot`, or `unknown` (no sidecar).
    pub mode: String,
    /// Subjects analysed.
    pub subjects: usize,
    /// Sessions analysed.
    pub sessions: usize,
    /// Trials analysed.
    pub trials: usize,
}

/// A subject excluded as a whole, and why.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ExcludedSubject {
    /// The subject.
    pub subject: String,
    /// Why, in words.
    pub reason: String,
}

/// The participants paragraph's numbers (`report.json`'s `participants`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Participants {
    /// Subjects analysed.
    pub n_analysed: usize,
    /// Declined sessions (consent refused) in the folders read.
    pub declined: usize,
    /// Online participants screened out before a session started, with
    /// their reasons.
    pub screened_out: Vec<ExcludedSubject>,
    /// Subjects with trials read but none analysed, and why.
    pub excluded: Vec<ExcludedSubject>,
    /// Analysed subjects per mode.
    pub modes: Vec<ModeCount>,
    /// Analysed subjects without a sidecar (no participant values known).
    pub without_sidecar: usize,
    /// The integer and number fields (age).
    pub numbers: Vec<NumberField>,
    /// The choice fields (sex, handedness).
    pub choices: Vec<ChoiceField>,
    /// The paragraph as report.md opens with it.
    pub text: String,
}

/// The numeric value of a participant value, if it is a number.
fn as_number(v: &ParticipantValue) -> Option<f64> {
    match v {
        ParticipantValue::Integer(i) => Some(*i as f64),
        ParticipantValue::Number(x) => Some(*x),
        ParticipantValue::Text(_) => None,
    }
}

/// Summarises the analysed subjects' values. `subjects` holds, per
/// analysed subject, its record (`None` without a sidecar).
#[must_use]
pub fn summarise_fields(
    subjects: &[Option<&SessionRecord>],
) -> (Vec<NumberField>, Vec<ChoiceField>) {
    let mut fields: Vec<&ParticipantField> = Vec::new();
    for r in subjects.iter().flatten() {
        for f in &r.fields {
            if !fields.iter().any(|g| g.name == f.name) {
                fields.push(f);
            }
        }
    }
    let mut numbers = Vec::new();
    let mut choices = Vec::new();
    for f in fields {
        let values = subjects
            .iter()
            .map(|r| r.and_then(|r| r.participant.get(&f.name)));
        match f.kind {
            FieldKind::Integer | FieldKind::Number => {
                let xs: Vec<f64> = values.filter_map(|v| v.and_then(as_number)).collect();
                numbers.push(NumberField {
                    field: f.name.clone(),
                    units: f.units.clone(),
                    summary: NumberSummary::of(&xs),
                    missing: subjects.len() - xs.len(),
                });
            }
            FieldKind::Choice => {
                let mut counts: Vec<LevelCount> = f
                    .levels
                    .iter()
                    .map(|l| LevelCount {
                        level: l.clone(),
                        n: 0,
                    })
                    .collect();
                let mut given = 0;
                for v in values.flatten() {
                    let text = v.to_string();
                    given += 1;
                    match counts.iter_mut().find(|c| c.level == text) {
                        Some(c) => c.n += 1,
                        None => counts.push(LevelCount { level: text, n: 1 }),
                    }
                }
                choices.push(ChoiceField {
                    field: f.name.clone(),
                    counts,
                    missing: subjects.len() - given,
                });
            }
            FieldKind::Text => {}
        }
    }
    (numbers, choices)
}

/// "1 participant", "3 participants".
fn participants(n: usize) -> String {
    format!("{n} participant{}", if n == 1 { "" } else { "s" })
}

/// The participants paragraph from its numbers.
#[must_use]
pub fn paragraph(p: &Participants) -> String {
    let mut s = format!("{} were analysed", participants(p.n_analysed));
    let known: Vec<String> = p
        .modes
        .iter()
        .filter(|m| m.subjects > 0)
        .map(|m| format!("{} {}", m.subjects, m.mode))
        .collect();
    if !known.is_empty() {
        s.push_str(&format!(" ({})", known.join(", ")));
    }
    s.push('.');
    let mut others = Vec::new();
    if p.declined > 0 {
        others.push(format!("{} declined consent", p.declined));
    }
    if !p.screened_out.is_empty() {
        let mut reasons: Vec<&str> = p.screened_out.iter().map(|e| e.reason.as_str()).collect();
        reasons.sort_unstable();
        reasons.dedup();
        others.push(format!(
            "{} {} screened out ({})",
            p.screened_out.len(),
            if p.screened_out.len() == 1 {
                "was"
            } else {
                "were"
            },
            reasons.join("; ")
        ));
    }
    if !p.excluded.is_empty() {
        let why: Vec<String> = p
            .excluded
            .iter()
            .map(|e| format!("{}: {}", e.subject, e.reason))
            .collect();
        others.push(format!(
            "{} {} excluded ({})",
            p.excluded.len(),
            if p.excluded.len() == 1 { "was" } else { "were" },
            why.join("; ")
        ));
    }
    if !others.is_empty() {
        s.push_str(&format!(" Further, {}.", super::join_and(&others)));
    }
    for f in &p.numbers {
        if let Some(summary) = &f.summary {
            s.push_str(&format!(
                " {}.",
                capitalise(&describe_number(&f.field, summary, f.units.as_deref()))
            ));
        }
    }
    for f in &p.choices {
        let counts: Vec<String> = f
            .counts
            .iter()
            .filter(|c| c.n > 0)
            .map(|c| format!("{} {}", c.n, c.level))
            .collect();
        if !counts.is_empty() {
            s.push_str(&format!(" {}: {}", capitalise(&f.field), counts.join(", ")));
            if f.missing > 0 {
                s.push_str(&format!(", {} not recorded", f.missing));
            }
            s.push('.');
        }
    }
    if p.without_sidecar > 0 {
        s.push_str(&format!(
            " For {} the data files have no session sidecar, so their mode and participant information are unknown.",
            participants(p.without_sidecar)
        ));
    }
    s
}

fn capitalise(s: &str) -> String {
    let mut c = s.chars();
    c.next().map_or(String::new(), |f| {
        f.to_uppercase().collect::<String>() + c.as_str()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn number_summary_uses_the_sample_sd() {
        let s = NumberSummary::of(&[18.0, 20.0, 22.0, 30.0]).unwrap();
        assert_eq!((s.n, s.mean, s.min, s.max), (4, 22.5, 18.0, 30.0));
        // R: sd(c(18, 20, 22, 30)) = 5.259911
        assert!((s.sd.unwrap() - 5.259_911_279_353_167).abs() < 1e-12);
        assert_eq!(NumberSummary::of(&[5.0]).unwrap().sd, None);
        assert!(NumberSummary::of(&[]).is_none());
    }

    #[test]
    fn registry_screen_outs_without_a_session_are_counted_once() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("online")).unwrap();
        std::fs::write(
            dir.path().join(ONLINE_REGISTRY_FILE),
            "subject\ttime\trecord\ttoken_sha256\tvia\treason\tscreen_width_px\tscreen_height_px\n\
             001\tt\tenrolled\ta\tlink\t\t\t\n\
             001\tt\tscreened-out\ta\tlink\tscreen too small\t640\t480\n\
             001\tt\tscreened-out\ta\tlink\tscreen too small\t640\t480\n\
             002\tt\tenrolled\tb\tlink\t\t\t\n\
             002\tt\tscreened-out\tb\tlink\tscreen too small\t640\t480\n\
             003\tt\tenrolled\tc\tlink\t\t\t\n",
        )
        .unwrap();
        // 002 started a session after its screen-out (a larger screen).
        std::fs::write(dir.path().join("sub-002_ses-1.json"), "{}").unwrap();
        let out = screened_out(dir.path()).unwrap();
        assert_eq!(out, [("001".to_string(), "screen too small".to_string())]);
    }
}
