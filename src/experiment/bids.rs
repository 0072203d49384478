//! Export of session data as a BIDS dataset (behavioural data only).
//!
//! [`export_bids`] reads every session (sidecar + CSV) in a data folder and
//! writes, under a new or empty folder:
//!
//! ```text
//! dataset_description.json  README  participants.tsv  participants.json
//! stimuli/<set>/<image>.png                      the images shown
//! sub-<label>/[ses-<n>/]beh/sub-<label>[_ses-<n>]_task-<task>_beh.tsv
//! sub-<label>/[ses-<n>/]beh/sub-<label>[_ses-<n>]_task-<task>_beh.json
//! sub-<label>/[ses-<n>/]beh/sub-<label>[_ses-<n>]_task-<task>_acq-cursor_beh.tsv
//! sub-<label>/[ses-<n>/]beh/sub-<label>[_ses-<n>]_task-<task>_acq-cursor_beh.json
//! ```
//!
//! Practice trials are left out unless [`ExportOptions::include_practice`]
//! (then a `practice` column says which rows they are). The cursor paths
//! are a second behavioural file of the same task (`acq-cursor`), one row
//! per cursor sample, of the exported trials. `participants.tsv` has a
//! column per participant field the experiments ask for, described in
//! `participants.json`; `[dataset]` gives the dataset's name, authors and
//! licence. The dataset is built in a staging folder beside `out` and put
//! in place whole ([`crate::atomic::StagedDir`]): a failed export (a full
//! disk) leaves nothing, and can simply be run again.
//!
//! The `ses-<n>` level is used when any session number is not 1. `<task>`
//! is the experiment name without `-`/`_` (BIDS labels are alphanumeric);
//! subject ids already are. Missing values are `n/a`. The JSON sidecar
//! describes every column and carries `TaskName`, `Instructions` and
//! `StimulusPresentation`. Sessions are exported whatever their status
//! (complete, aborted or cut off): the rows are real data. The session data
//! itself is only read.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde_json::{json, Map, Value};

use super::definition::{bids_label, FieldKind, ParticipantField};
use super::session::format::{
    read_cursor_rows, CsvLines, CursorFormatError, SessionFile, SessionFileName,
};
use super::session::{SessionError, SessionPaths, Sidecar, COLUMNS};
use super::trial::SessionStatus;
use crate::atomic::{AtomicError, StagedDir};
use crate::condition::{Condition, ConditionSet, ConditionSpec, Method, Regions, Strength};
use crate::provenance::{sha256_hex, software_version};

/// What to export.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ExportOptions {
    /// Export practice trials too.
    pub include_practice: bool,
}

/// The BIDS version the dataset follows: the release whose schema
/// bids-validator 1.15 checks against (it defines `StimulusPresentation`
/// and the behavioural-data rules used here).
pub const BIDS_VERSION: &str = "1.10.0";

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExportSummary {
    /// The dataset folder.
    pub out: PathBuf,
    /// Subjects written.
    pub subjects: usize,
    /// Sessions written.
    pub sessions: usize,
    /// Trial rows written.
    pub trials: usize,
    /// Declined sessions left out (they keep no data to export).
    pub declined: usize,
}

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum BidsError {
    /// A file operation failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A session's files could not be read.
    #[error(transparent)]
    Session(#[from] SessionError),
    /// The dataset could not be staged or put in place.
    #[error(transparent)]
    Atomic(#[from] AtomicError),
    /// A session CSV is not what texsearch writes.
    #[error("{path}: line {line}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What was wrong.
        message: String,
    },
    /// The output folder exists and is not empty.
    #[error("{0} exists and is not empty; export into a new folder")]
    OutputNotEmpty(PathBuf),
    /// No sessions in the data folder.
    #[error("{0} holds no session sidecars (sub-<id>_ses-<n>.json)")]
    NoSessions(PathBuf),
    /// An image a session showed is missing or differs from what was shown.
    #[error("stimulus {path}: {message}")]
    Stimulus {
        /// The image.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> BidsError + '_ {
    move |source| BidsError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// One session as read from the data folder.
struct SessionData {
    sidecar: Sidecar,
    csv: PathBuf,
    rows: Vec<BTreeMap<String, String>>,
    /// The cursor file's rows: the trial and the line as the file has it.
    cursor: Vec<(usize, String)>,
}

/// Exports every session in `data_dir` as a BIDS dataset in `out` (created;
/// must be absent or empty).
pub fn export_bids(
    data_dir: &Path,
    out: &Path,
    options: &ExportOptions,
) -> Result<ExportSummary, BidsError> {
    let (mut sessions, declined) = read_sessions(data_dir)?;
    if sessions.is_empty() {
        return Err(BidsError::NoSessions(data_dir.to_path_buf()));
    }
    if out.exists() {
        let mut entries = std::fs::read_dir(out).map_err(io(out))?;
        if entries.next().is_some() {
            return Err(BidsError::OutputNotEmpty(out.to_path_buf()));
        }
    }
    if !options.include_practice {
        for s in &mut sessions {
            s.rows
                .retain(|r| r.get("practice").is_none_or(|p| p != "1"));
            let kept: BTreeSet<&str> = s
                .rows
                .iter()
                .filter_map(|r| r.get("trial").map(String::as_str))
                .collect();
            s.cursor
                .retain(|(trial, _)| kept.contains(trial.to_string().as_str()));
        }
    }
    let (stage, _stale) = StagedDir::begin(out)?;
    let summary = write_dataset(&sessions, stage.path(), options)?;
    stage.commit()?;
    Ok(ExportSummary {
        out: out.to_path_buf(),
        declined,
        ..summary
    })
}

/// Writes the dataset of `sessions` into the (staging) folder `out`.
fn write_dataset(
    sessions: &[SessionData],
    out: &Path,
    options: &ExportOptions,
) -> Result<ExportSummary, BidsError> {
    let with_sessions = sessions.iter().any(|s| s.sidecar.session != 1);
    let stimulus_dirs = copy_stimuli(sessions, out)?;
    let sets = condition_sets(sessions)?;
    let mut subjects = BTreeSet::new();
    let mut trials = 0;
    for s in sessions {
        let sub = s.sidecar.subject.as_str();
        subjects.insert(sub.to_string());
        let task = bids_label(&s.sidecar.experiment.definition.name);
        let mut dir = out.join(format!("sub-{sub}"));
        let mut stem = format!("sub-{sub}");
        if with_sessions {
            dir.push(format!("ses-{}", s.sidecar.session));
            stem.push_str(&format!("_ses-{}", s.sidecar.session));
        }
        dir.push("beh");
        stem.push_str(&format!("_task-{task}_beh"));
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let stim_dir = &stimulus_dirs[&s.sidecar.stimulus_set.manifest_sha256];
        let tsv = beh_tsv(s, stim_dir, options.include_practice);
        trials += s.rows.len();
        write(&dir.join(format!("{stem}.tsv")), tsv.as_bytes())?;
        let mut beh = beh_sidecar(&s.sidecar, &sets[&s.sidecar.stimulus_set.manifest_sha256]);
        if options.include_practice {
            beh["practice"] = json!({"Description": "Whether the trial was a practice trial", "Levels": {"1": "practice", "0": "main trial"}});
        }
        write_json(&dir.join(format!("{stem}.json")), &beh)?;
        let cursor_stem = stem.replace("_beh", "_acq-cursor_beh");
        write(
            &dir.join(format!("{cursor_stem}.tsv")),
            cursor_tsv(&s.cursor).as_bytes(),
        )?;
        write_json(
            &dir.join(format!("{cursor_stem}.json")),
            &cursor_sidecar(&s.sidecar),
        )?;
    }

    let names: BTreeSet<&str> = sessions
        .iter()
        .map(|s| s.sidecar.experiment.definition.name.as_str())
        .collect();
    let name = names.into_iter().collect::<Vec<_>>().join(", ");
    let dataset = &sessions[0].sidecar.experiment.definition.dataset;
    let mut description = json!({
        "Name": dataset.name.clone().unwrap_or_else(|| format!("texsearch visual search: {name}")),
        "BIDSVersion": BIDS_VERSION,
        "DatasetType": "raw",
        "GeneratedBy": [{
            "Name": "texsearch",
            "Version": env!("CARGO_PKG_VERSION"),
            "Description": "Exported with texsearch export bids from the session CSV files and sidecars",
        }],
    });
    if !dataset.authors.is_empty() {
        description["Authors"] = json!(dataset.authors);
    }
    if let Some(licence) = &dataset.licence {
        description["License"] = json!(licence);
    }
    write_json(&out.join("dataset_description.json"), &description)?;
    write(
        &out.join("README"),
        readme(&name, &sets.values().collect::<Vec<_>>()).as_bytes(),
    )?;
    let (tsv, described) = participants(sessions);
    write(&out.join("participants.tsv"), tsv.as_bytes())?;
    write_json(&out.join("participants.json"), &described)?;
    Ok(ExportSummary {
        out: out.to_path_buf(),
        subjects: subjects.len(),
        sessions: sessions.len(),
        trials,
        declined: 0,
    })
}

/// The dataset's README: the experiment, and its conditions (each one's
/// method in words unless they are the thesis's five).
fn readme(name: &str, sets: &[&ConditionSet]) -> String {
    let thesis = sets.iter().all(|s| s.is_thesis());
    let conditions = if thesis {
        "five conditions (Original, Blurry, Blurrier, Sharp, Sharper)".to_string()
    } else {
        let mut seen: Vec<Condition> = Vec::new();
        for c in sets.iter().flat_map(|s| s.conditions()) {
            if !seen.contains(&c) {
                seen.push(c);
            }
        }
        let names: Vec<&str> = seen.iter().map(|c| c.name()).collect();
        format!("one of {} conditions ({})", seen.len(), names.join(", "))
    };
    let mut text = format!(
        "Visual-search experiment ({name}) run with {}, after Su (2005), \
         Perceptual Picture Emphasis Using Texture Power Maps.\n\n\
         Each subject searched a series of layouts, each shown in {}{conditions}, and clicked the \
         target. One row per trial in sub-*/beh/*_beh.tsv; the images shown are \
         under stimuli/. Column meanings are in the JSON sidecars.\n",
        software_version(),
        if thesis { "one of " } else { "" },
    );
    if !thesis {
        text.push_str("\nConditions (how each image was made from the photograph):\n");
        let mut listed = BTreeSet::new();
        for set in sets {
            for (condition, level) in condition_levels(set) {
                if listed.insert(condition.clone()) {
                    let level = level.as_str().unwrap_or_default().to_string();
                    text.push_str(&format!("- {condition}: {level}\n"));
                }
            }
        }
    }
    text
}

/// Every session sidecar in `data_dir` (sorted by file name) with its CSV
/// rows, and how many declined sessions were left out (a decliner is no
/// participant of the dataset).
fn read_sessions(data_dir: &Path) -> Result<(Vec<SessionData>, usize), BidsError> {
    let mut sidecars: Vec<PathBuf> = std::fs::read_dir(data_dir)
        .map_err(io(data_dir))?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            SessionFileName::parse(name)
                .is_some_and(|n| n.file == SessionFile::Sidecar && n.torn.is_none())
        })
        .collect();
    sidecars.sort();
    let mut declined = 0;
    let sessions = sidecars
        .into_iter()
        .filter_map(|path| match Sidecar::read(&path) {
            Ok(s) if s.status == SessionStatus::Declined => {
                declined += 1;
                None
            }
            read => Some((path, read)),
        })
        .collect::<Vec<_>>()
        .into_iter()
        .map(|(path, sidecar)| {
            let sidecar = sidecar?;
            let paths = SessionPaths::new(
                path.parent().unwrap_or(Path::new("")),
                &sidecar.subject,
                sidecar.session,
            );
            let csv = path.with_extension("csv");
            let rows = read_rows(&csv)?;
            let cursor = read_cursor(&paths.cursor)?;
            Ok(SessionData {
                sidecar,
                csv,
                rows,
                cursor,
            })
        })
        .collect::<Result<Vec<_>, BidsError>>()?;
    Ok((sessions, declined))
}

/// Whether a run's refresh rate was measured or reported rather than
/// assumed: the monitor's (or the experimenter's `--refresh-hz`) in the
/// lab, the page's measurement online; not the 60 Hz assumed when the
/// monitor reports none, nor a simulated observer's display.
fn refresh_measured(pilot: bool, display: &Value) -> bool {
    if pilot {
        return false;
    }
    match display.get("refresh_hz_source").and_then(Value::as_str) {
        Some(source) => !source.starts_with("assumed"),
        None => display.get("refresh_hz_estimate").is_some(),
    }
}

/// The complete rows of a session CSV as column → value. A torn last line
/// (a crash mid-write, not yet repaired by a resume) is left out
/// ([`CsvLines`]).
fn read_rows(path: &Path) -> Result<Vec<BTreeMap<String, String>>, BidsError> {
    let mut csv = CsvLines::open(path).map_err(io(path))?;
    let reader = csv.reader();
    let parse = |line: usize, message: String| BidsError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| parse(1, e.to_string()))?
        .iter()
        .map(str::to_string)
        .collect();
    if let Some(missing) = COLUMNS.iter().find(|c| !header.iter().any(|h| h == *c)) {
        return Err(parse(1, format!("no column {missing:?}")));
    }
    reader
        .records()
        .enumerate()
        .map(|(i, row)| {
            let row = row.map_err(|e| parse(i + 2, e.to_string()))?;
            Ok(header
                .iter()
                .cloned()
                .zip(row.iter().map(str::to_string))
                .collect())
        })
        .collect()
}

/// Copies every image the sessions showed into `out/stimuli/<set>/`,
/// checking each against the SHA-256 the session recorded. Returns, per
/// manifest SHA-256, the folder under `stimuli/`.
fn copy_stimuli(
    sessions: &[SessionData],
    out: &Path,
) -> Result<BTreeMap<String, String>, BidsError> {
    let mut dirs: BTreeMap<String, String> = BTreeMap::new();
    let mut copied = BTreeSet::new();
    for s in sessions {
        let set = &s.sidecar.stimulus_set;
        if !dirs.contains_key(&set.manifest_sha256) {
            let base = set
                .dir
                .file_name()
                .map(|n| bids_safe_name(&n.to_string_lossy()))
                .filter(|n| !n.is_empty())
                .unwrap_or_else(|| "set".into());
            let name = if dirs.values().any(|v| *v == base) {
                format!("{base}-{}", &set.manifest_sha256[..8])
            } else {
                base
            };
            dirs.insert(set.manifest_sha256.clone(), name);
        }
        let name = &dirs[&set.manifest_sha256];
        for entry in &s.sidecar.schedule {
            let to = out.join("stimuli").join(name).join(&entry.image);
            if !copied.insert(to.clone()) {
                continue;
            }
            let bytes = crate::stimuli::set::verify_file(&set.dir, &entry.image, &entry.image_sha256)
                .map_err(|e| match e {
                    crate::stimuli::set::VerifyError::Read { path, error } => BidsError::Stimulus {
                        path,
                        message: format!(
                            "cannot read it ({error}); the export copies every image shown into the dataset"
                        ),
                    },
                    crate::stimuli::set::VerifyError::Changed { path, found, .. } => BidsError::Stimulus {
                        path,
                        message: format!(
                            "SHA-256 is {found}, but the session {} recorded {}: the image changed since it was shown",
                            s.csv.display(),
                            entry.image_sha256
                        ),
                    },
                })?;
            if let Some(parent) = to.parent() {
                std::fs::create_dir_all(parent).map_err(io(parent))?;
            }
            write(&to, &bytes)?;
        }
    }
    Ok(dirs)
}

/// Letters, digits, `-`, `_` and `.` only.
fn bids_safe_name(name: &str) -> String {
    name.chars()
        .filter(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        .collect()
}

/// The thesis's own words for its five conditions (Su 2005 §5.1.1).
fn thesis_level(condition: Condition) -> Option<&'static str> {
    match condition {
        Condition::ORIGINAL => Some("The unmodified photograph"),
        Condition::BLURRY => {
            Some("Target texture-blurred (ks = -1), distractors texture-sharpened (ks = +1)")
        }
        Condition::BLURRIER => {
            Some("Target texture-blurred (ks = -2), distractors texture-sharpened (ks = +2)")
        }
        Condition::SHARP => {
            Some("Target texture-sharpened (ks = +1), the rest texture-blurred (ks = -1)")
        }
        Condition::SHARPER => {
            Some("Target texture-sharpened (ks = +2), the rest texture-blurred (ks = -2)")
        }
        _ => None,
    }
}

/// What a condition's method does to the photograph, in words.
fn method_description(spec: &ConditionSpec) -> String {
    let regions = |r: Regions| match r {
        Regions::Target => "inside the target",
        Regions::Distractors => "inside the distractors",
        Regions::OutsideTarget => "everywhere but the target",
    };
    let strength = |s: Strength, unit: &str| match s {
        Strength::Value(v) => format!("{v}{unit}"),
        Strength::MatchContrastOf(c) => {
            format!("found per layout to give the target the texture contrast of {c}")
        }
        Strength::TargetContrast(v) => {
            format!("found per layout to give the target a texture contrast of {v}")
        }
    };
    match spec.method {
        Method::Original => "The unmodified photograph".to_string(),
        Method::Texture(ks) => format!(
            "Texture power map emphasis (Su 2005): ks = {} in the target, {} in the distractors, {} elsewhere",
            ks.target, ks.distractors, ks.rest
        ),
        Method::GaussianBlur { sigma_px, apply_to } => format!(
            "Gaussian blur {}, sigma {}",
            regions(apply_to),
            strength(sigma_px, " px")
        ),
        Method::UnsharpMask {
            radius_px,
            amount,
            threshold,
            apply_to,
        } => format!(
            "Unsharp mask {}, radius {radius_px} px, amount {}, threshold {threshold} grey levels",
            regions(apply_to),
            strength(amount, "")
        ),
    }
}

/// The `trial_type` levels of a set: the thesis's words for the thesis's
/// five with their thesis methods, the method in words for any other.
fn condition_levels(set: &ConditionSet) -> Map<String, Value> {
    set.specs()
        .iter()
        .map(|spec| {
            let thesis = spec
                .condition
                .thesis_region_scales()
                .filter(|ks| match spec.method {
                    Method::Texture(m) => m == *ks,
                    Method::Original => spec.condition == Condition::ORIGINAL,
                    _ => false,
                })
                .and(thesis_level(spec.condition));
            let text = thesis.map_or_else(|| method_description(spec), str::to_string);
            (spec.condition.name().to_string(), json!(text))
        })
        .collect()
}

/// The condition set of each stimulus set the sessions used, by manifest
/// SHA-256, read from the set's `manifest.json` (checked against the
/// SHA-256 the session recorded).
fn condition_sets(sessions: &[SessionData]) -> Result<BTreeMap<String, ConditionSet>, BidsError> {
    let mut sets = BTreeMap::new();
    for s in sessions {
        let record = &s.sidecar.stimulus_set;
        if sets.contains_key(&record.manifest_sha256) {
            continue;
        }
        let path = record.dir.join(crate::stimuli::manifest::MANIFEST_FILE);
        let bytes = std::fs::read(&path).map_err(|e| BidsError::Stimulus {
            path: path.clone(),
            message: format!(
                "cannot read it ({e}); the export describes the set's conditions from it"
            ),
        })?;
        let found = sha256_hex(&bytes);
        if found != record.manifest_sha256 {
            return Err(BidsError::Stimulus {
                path,
                message: format!(
                    "SHA-256 is {found}, but the session {} recorded {}: the stimulus set changed since it was shown",
                    s.csv.display(),
                    record.manifest_sha256
                ),
            });
        }
        let manifest = crate::stimuli::manifest::Manifest::parse(&path, &bytes).map_err(|e| {
            BidsError::Stimulus {
                path: path.clone(),
                message: e.to_string(),
            }
        })?;
        sets.insert(record.manifest_sha256.clone(), manifest.condition_set());
    }
    Ok(sets)
}

/// The beh.tsv columns: (BIDS column, session CSV column).
const BEH_COLUMNS: [(&str, &str); 18] = [
    ("trial", "trial"),
    ("layout", "layout"),
    ("trial_type", "condition"),
    ("stim_file", "image"),
    ("outcome", "outcome"),
    ("hit", "hit"),
    ("response_time", "rt_s"),
    ("misclicks", "misclicks"),
    ("click_x", "click_x"),
    ("click_y", "click_y"),
    ("calibration_response_time", "calibration_rt_s"),
    ("calibration_misses", "calibration_misses"),
    ("stimulus_onset", "onset_s"),
    ("trial_end", "offset_s"),
    ("frames", "frames"),
    ("dropped_frames", "dropped_frames"),
    ("max_frame_interval", "max_frame_interval_s"),
    ("run", "run"),
];

/// Columns the export adds after [`BEH_COLUMNS`]: (BIDS column, session CSV column).
const BEH_EXTRA_COLUMNS: [(&str, &str); 4] = [
    ("movement_onset", "movement_onset_s"),
    ("path_length", "path_length_px"),
    ("path_efficiency", "path_efficiency"),
    ("flags", "flags"),
];

fn beh_tsv(s: &SessionData, stim_dir: &str, include_practice: bool) -> String {
    let practice = [("practice", "practice")];
    let columns: Vec<(&str, &str)> = BEH_COLUMNS
        .iter()
        .chain(&BEH_EXTRA_COLUMNS)
        .chain(practice.iter().filter(|_| include_practice))
        .copied()
        .collect();
    let mut tsv = columns
        .iter()
        .map(|(bids, _)| *bids)
        .collect::<Vec<_>>()
        .join("\t");
    tsv.push('\n');
    for row in &s.rows {
        let values: Vec<String> = columns
            .iter()
            .map(|(bids, ours)| {
                let v = row.get(*ours).map_or("", String::as_str);
                if v.is_empty() {
                    "n/a".to_string()
                } else if *bids == "stim_file" {
                    format!("{stim_dir}/{v}")
                } else {
                    v.replace(['\t', '\n', '\r'], " ")
                }
            })
            .collect();
        tsv.push_str(&values.join("\t"));
        tsv.push('\n');
    }
    tsv
}

fn beh_sidecar(sidecar: &Sidecar, set: &ConditionSet) -> Value {
    let d = &sidecar.experiment.definition;
    let seconds = |description: &str| json!({"Description": description, "Units": "s"});
    let pixels = |description: &str| json!({"Description": description, "Units": "pixel"});
    let count = |description: &str| json!({"Description": description});
    let mut v = Map::new();
    v.insert("TaskName".into(), json!(bids_label(&d.name)));
    v.insert("Instructions".into(), json!(d.instructions.text));
    v.insert(
        "TaskDescription".into(),
        json!(format!(
            "Visual search (Su 2005): per trial a calibration dot at the screen centre, \
             then a grey photograph in which the subject clicks the search target. \
             Response policy {}, timeout {} s, hit margin {} px, condition assignment {}.",
            d.trial.response.name(),
            d.trial.timeout_s,
            d.trial.hit_margin_px,
            sidecar.assignment.name()
        )),
    );
    let mut presentation = Map::new();
    presentation.insert("SoftwareName".into(), json!("texsearch"));
    presentation.insert(
        "SoftwareVersion".into(),
        json!(sidecar.software.trim_start_matches("texsearch ")),
    );
    if let Some(run) = sidecar.runs.first() {
        let g = &run.geometry;
        if refresh_measured(sidecar.pilot, &run.display) {
            presentation.insert("ScreenRefreshRate".into(), json!(g.refresh_hz));
        }
        presentation.insert(
            "ScreenResolution".into(),
            json!([
                g.screen_width_px.round() as u64,
                g.screen_height_px.round() as u64
            ]),
        );
        if let Some(os) = run.display.get("operating_system").and_then(Value::as_str) {
            presentation.insert("OperatingSystem".into(), json!(os));
        }
    }
    v.insert("StimulusPresentation".into(), Value::Object(presentation));
    v.insert(
        "trial".into(),
        count("1-based trial number within the session, in presentation order"),
    );
    v.insert(
        "layout".into(),
        count("Layout (scene) id from the stimulus-set manifest"),
    );
    v.insert(
        "trial_type".into(),
        json!({
            "LongName": "Condition",
            "Description": "Condition in which the layout was shown (Su 2005 section 5.1.1)",
            "Levels": condition_levels(set),
        }),
    );
    v.insert(
        "stim_file".into(),
        count("The image shown, relative to the dataset's stimuli folder"),
    );
    v.insert(
        "outcome".into(),
        json!({
            "Description": "How the trial ended",
            "Levels": {
                "hit": "The ending click was on the target",
                "miss": "The ending click missed the target (first-click policy only)",
                "timeout": "No ending click before the timeout",
            },
        }),
    );
    v.insert(
        "hit".into(),
        json!({"Description": "Whether the target was found", "Levels": {"1": "target clicked", "0": "missed or timed out"}}),
    );
    v.insert(
        "response_time".into(),
        seconds("Search time: time of the ending click minus stimulus onset; n/a on timeout"),
    );
    v.insert(
        "misclicks".into(),
        count("Clicks on the stimulus that missed the target before the ending click"),
    );
    v.insert(
        "click_x".into(),
        pixels("Ending click, x in stimulus pixels from the image's left edge"),
    );
    v.insert(
        "click_y".into(),
        pixels("Ending click, y in stimulus pixels from the image's top edge"),
    );
    v.insert(
        "calibration_response_time".into(),
        seconds("Onset of the calibration screen to the accepted click on the centre dot"),
    );
    v.insert(
        "calibration_misses".into(),
        count("Calibration clicks farther from the dot than the click tolerance"),
    );
    v.insert(
        "stimulus_onset".into(),
        seconds("Presentation time of the first frame showing the stimulus, on the run's monotonic clock"),
    );
    v.insert(
        "trial_end".into(),
        seconds("Time of the ending click or of the timeout, on the run's monotonic clock"),
    );
    v.insert(
        "frames".into(),
        count("Frames presented while the stimulus was up"),
    );
    v.insert(
        "dropped_frames".into(),
        count("Display refreshes missed while the stimulus was up (frame intervals above 1.5 refresh periods)"),
    );
    v.insert(
        "max_frame_interval".into(),
        seconds("Longest frame interval while the stimulus was up"),
    );
    v.insert(
        "run".into(),
        count("1 for the session's first start, 2 after its first resume, ...; onsets are on that run's clock"),
    );
    v.insert(
        "movement_onset".into(),
        seconds(
            "First cursor movement of more than 2 stimulus pixels after stimulus onset, from onset",
        ),
    );
    v.insert(
        "path_length".into(),
        pixels("Length of the cursor path from stimulus onset to the ending click (or the timeout), stimulus pixels"),
    );
    v.insert(
        "path_efficiency".into(),
        count("Straight-line distance from the cursor's position at stimulus onset to the end of its path, over the path length (1 = straight)"),
    );
    v.insert(
        "flags".into(),
        count("Words flagging the trial, separated by ';' (e.g. client-mismatch for an online trial whose replay disagreed with the browser); n/a when none"),
    );
    Value::Object(v)
}

/// The cursor file of a session ([`read_cursor_rows`]): each row's trial
/// and its line as written. A torn last gzip member (a crash, not yet
/// repaired by a resume) is left out; a missing file (sessions of older
/// versions) has no rows.
fn read_cursor(path: &Path) -> Result<Vec<(usize, String)>, BidsError> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io(path)(e)),
    };
    let mut rows = Vec::new();
    read_cursor_rows(&bytes, |row, line| rows.push((row.trial, line.to_string()))).map_err(
        |e| BidsError::Parse {
            path: path.to_path_buf(),
            line: match e {
                CursorFormatError::Row { line, .. } => line,
                CursorFormatError::NotCursorFile(_) => 1,
            },
            message: match e {
                CursorFormatError::Row { message, .. } => message,
                e @ CursorFormatError::NotCursorFile(_) => e.to_string(),
            },
        },
    )?;
    Ok(rows)
}

/// The cursor rows as the BIDS file: the session's lines under BIDS
/// column names (the same columns, times in s and positions in pixels).
fn cursor_tsv(rows: &[(usize, String)]) -> String {
    let mut tsv = String::from("trial\tscreen\tt\tx\ty\n");
    for (_, line) in rows {
        tsv.push_str(line);
        tsv.push('\n');
    }
    tsv
}

fn cursor_sidecar(sidecar: &Sidecar) -> Value {
    json!({
        "TaskName": bids_label(&sidecar.experiment.definition.name),
        "Description": "Every cursor position the presenter received while a calibration or stimulus screen was up",
        "trial": {"Description": "The trial (as in the _beh.tsv of the same session)"},
        "screen": {"Description": "The screen the cursor was on", "Levels": {"calibration": "the calibration dot", "stimulus": "the stimulus"}},
        "t": {"Description": "Time since that screen's onset", "Units": "s"},
        "x": {"Description": "Cursor x in stimulus pixels from the image's left edge (may lie outside the image)", "Units": "pixel"},
        "y": {"Description": "Cursor y in stimulus pixels from the image's top edge", "Units": "pixel"},
    })
}

/// `participants.tsv` and `participants.json`: a column per participant
/// field of the sessions' experiments (in the order first seen), values
/// from each subject's first session, `n/a` where none was given.
fn participants(sessions: &[SessionData]) -> (String, Value) {
    let mut fields: Vec<&ParticipantField> = Vec::new();
    for s in sessions {
        for f in &s.sidecar.experiment.definition.participant.fields {
            if !fields.iter().any(|g| g.name == f.name) {
                fields.push(f);
            }
        }
    }
    let mut values: BTreeMap<&str, &super::participant::ParticipantInfo> = BTreeMap::new();
    for s in sessions {
        values
            .entry(s.sidecar.subject.as_str())
            .or_insert(&s.sidecar.participant);
    }
    let recruited = recruitment_params(sessions);
    let mut tsv = std::iter::once("participant_id")
        .chain(fields.iter().map(|f| f.name.as_str()))
        .chain(recruited.iter().map(|(name, _)| name.as_str()))
        .collect::<Vec<_>>()
        .join("\t");
    tsv.push('\n');
    for (sub, info) in &values {
        let mut row = vec![format!("sub-{sub}")];
        for f in &fields {
            row.push(info.get(&f.name).map_or("n/a".to_string(), |v| {
                v.to_string().replace(['\t', '\n', '\r'], " ")
            }));
        }
        for (name, _) in &recruited {
            row.push(recruitment_value(sessions, sub, name).unwrap_or_else(|| "n/a".into()));
        }
        tsv.push_str(&row.join("\t"));
        tsv.push('\n');
    }
    let mut described = Map::new();
    described.insert(
        "participant_id".into(),
        json!({"Description": "Subject id as entered when the session was run, prefixed with sub-"}),
    );
    for f in fields {
        let mut d = Map::new();
        d.insert(
            "Description".into(),
            json!(f
                .description
                .clone()
                .unwrap_or_else(|| f.name.replace('_', " "))),
        );
        if let Some(units) = &f.units {
            d.insert("Units".into(), json!(units));
        }
        if f.kind == FieldKind::Choice {
            let levels: Map<String, Value> =
                f.levels.iter().map(|l| (l.clone(), json!(l))).collect();
            d.insert("Levels".into(), Value::Object(levels));
        }
        described.insert(f.name.clone(), Value::Object(d));
    }
    for (name, hashed) in recruited {
        let how = if hashed {
            "its SHA-256 (sha256:<hex>), as texsearch serve records every recruitment id"
        } else {
            "as given"
        };
        described.insert(
            name.clone(),
            json!({"Description": format!("Recruitment parameter {name} of the participant's online study link (texsearch serve, docs/online.md), {how}; n/a for lab sessions and links without it")}),
        );
    }
    (tsv, Value::Object(described))
}

/// The recruitment parameters online sessions recorded (each run's
/// `display.recruitment`), by name, with whether they were hashed.
fn recruitment_params(sessions: &[SessionData]) -> Vec<(String, bool)> {
    let mut names: BTreeMap<String, bool> = BTreeMap::new();
    for s in sessions {
        // Older versions stored values in clear unless told to hash them.
        let hashed = s.sidecar.experiment.definition.online.hash_id_params != Some(false);
        for run in &s.sidecar.runs {
            if let Some(params) = run.display.get("recruitment").and_then(Value::as_object) {
                for name in params.keys() {
                    if bids_safe_name(name) == *name && !name.is_empty() {
                        *names.entry(name.clone()).or_default() |= hashed;
                    }
                }
            }
        }
    }
    names.into_iter().collect()
}

/// Recruitment parameter `name` of subject `sub`, from their first session
/// and run that has it.
fn recruitment_value(sessions: &[SessionData], sub: &str, name: &str) -> Option<String> {
    sessions
        .iter()
        .filter(|s| s.sidecar.subject.as_str() == sub)
        .flat_map(|s| &s.sidecar.runs)
        .find_map(|run| run.display.get("recruitment")?.get(name)?.as_str())
        .map(|v| v.replace(['\t', '\n', '\r'], " "))
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), BidsError> {
    std::fs::write(path, bytes).map_err(io(path))
}

fn write_json(path: &Path, value: &Value) -> Result<(), BidsError> {
    let mut text = serde_json::to_vec_pretty(value).expect("JSON values serialise");
    text.push(b'\n');
    write(path, &text)
}
