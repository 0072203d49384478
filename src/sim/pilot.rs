//! `texsearch pilot`: simulated subjects through the real session code, then
//! the analysis.
//!
//! A pilot run folder, `<pilot dir>/<observer>-seed-<S>/`, holds
//! `pilot.json` (what was simulated: observer and its parameters, seed,
//! subjects, the random-stream derivation) and `data/` (one session per
//! simulated subject, written by [`Session`](crate::experiment::Session) exactly as for a subject in the
//! lab, with `pilot: true` in each sidecar, consent, preview, practice and
//! breaks included, participant fields filled by
//! [`simulated_values`]; the subject ids taken for pilot subjects in the
//! folder's ledger, [`crate::experiment::subjects`], before any runs). The pilot dir is `pilot` beside the experiment's
//! data folder (`experiments/<name>/pilot/` by default), so simulated and
//! real data never mix. The folder is built in a staging sibling
//! ([`StagedDir`]) and appears whole or not at all.
//!
//! The report of `texsearch analyze` on that data goes, like `analyze`'s,
//! under `analysis/`: `analysis/<experiment>/pilot-<observer>-seed-<S>/`.
//!
//! Running the same pilot again replaces its run folder, but only when its
//! `pilot.json` parses and every other file in it is one that `pilot.json`
//! records with its SHA-256 (a name alone proves nothing: a real session
//! placed in `data/` has a session file's name); otherwise it refuses,
//! naming the first file whose content is not on record.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::drive::{display, run_session};
use super::observer::{Observer, ObserverParams};
use super::{random, subject_ids, SimError};
use crate::analysis::{self, Analysis};
use crate::atomic::StagedDir;
use crate::experiment::definition::{Experiment, StimulusSet};
use crate::experiment::open::{OpenMode, Opened, RunRequest};
use crate::experiment::participant::simulated_values;
use crate::experiment::subjects::{Holder, Ledger};
use crate::experiment::trial::SessionStatus;
use crate::provenance::{sha256_hex, software_version};

/// The most subjects a pilot simulates: each is a complete session
/// written to disk, and the ids have at most 5 digits.
pub const MAX_SUBJECTS: usize = 10_000;

/// The number of subjects of Su (2005) §5.1.2, the default.
pub const THESIS_SUBJECTS: usize = 21;

/// The marker file of a pilot run folder.
pub const PILOT_FILE: &str = "pilot.json";

/// What to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct PilotOptions {
    /// The observer model and its parameters.
    pub params: ObserverParams,
    /// How many simulated subjects (ids `01` … `N`).
    pub subjects: usize,
    /// The simulation seed; the experiment's seed when `None`.
    pub seed: Option<u64>,
    /// How the analysis is run.
    pub analysis: analysis::Options,
    /// Where the report goes; `analysis/<experiment>/pilot-<observer>-seed-<S>`
    /// (relative to the working folder) when `None`.
    pub report_dir: Option<PathBuf>,
}

impl PilotOptions {
    /// [`THESIS_SUBJECTS`] subjects of `params`, the experiment's seed, the
    /// default analysis.
    #[must_use]
    pub fn new(params: ObserverParams) -> PilotOptions {
        PilotOptions {
            params,
            subjects: THESIS_SUBJECTS,
            seed: None,
            analysis: analysis::Options::default(),
            report_dir: None,
        }
    }
}

/// `pilot.json`: what a pilot run simulated.
#[derive(Debug, Clone, Serialize)]
pub struct PilotRecord {
    /// Program and version.
    pub software: String,
    /// The experiment file.
    pub experiment: PathBuf,
    /// The simulation seed.
    pub seed: u64,
    /// How the random streams derive from it.
    pub derivation: String,
    /// The observer and every parameter.
    pub observer: ObserverParams,
    /// Subject ids.
    pub subjects: Vec<String>,
    /// Every other file of the run folder, by its path inside it
    /// (`/`-separated), and its SHA-256: what a later run of the same
    /// pilot may delete.
    pub files: BTreeMap<String, String>,
}

/// A finished pilot run.
#[derive(Debug)]
pub struct Pilot {
    /// The run folder.
    pub dir: PathBuf,
    /// Its session data folder.
    pub data_dir: PathBuf,
    /// Its analysis folder.
    pub analysis_dir: PathBuf,
    /// The simulation seed used.
    pub seed: u64,
    /// The analysis of the simulated sessions.
    pub analysis: Analysis,
}

/// The folder pilot runs of `experiment` go into: `pilot` beside its data
/// folder.
#[must_use]
pub fn pilot_dir(experiment: &Experiment) -> PathBuf {
    experiment.data_dir().with_file_name("pilot")
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SimError + '_ {
    move |source| SimError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// What a `pilot.json` must hold to count as one (the observer's
/// parameters are only checked to be there).
#[derive(Deserialize)]
#[allow(dead_code)]
struct RecordShape {
    software: String,
    experiment: PathBuf,
    seed: u64,
    derivation: String,
    observer: serde_json::Map<String, serde_json::Value>,
    subjects: Vec<String>,
    /// Absent in the records of older versions, whose folders are then
    /// never replaced.
    #[serde(default)]
    files: BTreeMap<String, String>,
}

/// Everything under `dir` but its folders, by `/`-separated path inside
/// it: files, links, FIFOs, and each empty folder (its path ending in
/// `/`).
fn files_under(dir: &Path) -> Result<BTreeMap<String, PathBuf>, SimError> {
    let mut files = BTreeMap::new();
    let mut folders = vec![(String::new(), dir.to_path_buf())];
    while let Some((prefix, folder)) = folders.pop() {
        let mut entries = std::fs::read_dir(&folder).map_err(io(&folder))?.peekable();
        if entries.peek().is_none() && !prefix.is_empty() {
            files.insert(prefix, folder);
            continue;
        }
        for entry in entries {
            let entry = entry.map_err(io(&folder))?;
            let path = entry.path();
            let name = format!("{prefix}{}", entry.file_name().to_string_lossy());
            let kind = entry.file_type().map_err(io(&path))?;
            if kind.is_dir() {
                folders.push((format!("{name}/"), path));
            } else {
                files.insert(name, path);
            }
        }
    }
    Ok(files)
}

/// The SHA-256 of every file of the staged run folder `dir` but
/// `pilot.json`.
fn record_files(dir: &Path) -> Result<BTreeMap<String, String>, SimError> {
    files_under(dir)?
        .into_iter()
        .filter(|(name, _)| name != PILOT_FILE)
        .map(|(name, path)| {
            let bytes = std::fs::read(&path).map_err(io(&path))?;
            Ok((name, sha256_hex(&bytes)))
        })
        .collect()
}

/// Checks that `dir` may be replaced by a new pilot run: absent, or its
/// `pilot.json` parses and every other file in it is a regular file whose
/// path and SHA-256 it records.
fn check_replaceable(dir: &Path) -> Result<(), SimError> {
    if !dir.exists() {
        return Ok(());
    }
    let record = std::fs::read(dir.join(PILOT_FILE))
        .ok()
        .and_then(|b| serde_json::from_slice::<RecordShape>(&b).ok())
        .ok_or_else(|| SimError::NotPilotFolder(dir.to_path_buf()))?;
    for (name, path) in files_under(dir)? {
        if name == PILOT_FILE && path.is_file() {
            continue;
        }
        // Only a regular file on record is read (a FIFO would block).
        let is_file = std::fs::symlink_metadata(&path).is_ok_and(|m| m.is_file());
        let same = match record.files.get(&name) {
            Some(sha256) if is_file => {
                sha256_hex(&std::fs::read(&path).map_err(io(&path))?) == *sha256
            }
            _ => false,
        };
        if !same {
            return Err(SimError::UnknownFile {
                dir: dir.to_path_buf(),
                file: path,
            });
        }
    }
    Ok(())
}

/// The default report folder of a pilot run.
#[must_use]
pub fn default_report_dir(experiment: &Experiment, kind: &str, seed: u64) -> PathBuf {
    Path::new("analysis")
        .join(&experiment.definition.name)
        .join(format!("pilot-{kind}-seed-{seed}"))
}

/// Runs `options.subjects` simulated subjects through `experiment` with the
/// stimulus set `stimuli`, one complete session each, into a fresh pilot run
/// folder, then analyses them and writes the report there.
///
/// # Errors
/// [`SimError`] for bad options, a folder in the way, a session file that
/// cannot be written, or an analysis that fails (e.g. too few subjects to
/// separate the factors).
pub fn run_pilot(
    experiment: &Experiment,
    stimuli: &StimulusSet,
    options: &PilotOptions,
) -> Result<Pilot, SimError> {
    if options.subjects < 2 {
        return Err(SimError::Invalid(format!(
            "--subjects {}: the ANOVA needs at least 2 subjects",
            options.subjects
        )));
    }
    if options.subjects > MAX_SUBJECTS {
        return Err(SimError::Invalid(format!(
            "--subjects {}: at most {MAX_SUBJECTS} simulated subjects (each is a session on disk)",
            options.subjects
        )));
    }
    let seed = options.seed.unwrap_or(experiment.definition.seed);
    let kind = options.params.kind;
    let dir = pilot_dir(experiment).join(format!("{kind}-seed-{seed}"));
    let data_dir = dir.join("data");
    let analysis_dir = options
        .report_dir
        .clone()
        .unwrap_or_else(|| default_report_dir(experiment, kind.name(), seed));
    // The practice layouts come after the main ones, so the main layouts'
    // effects are drawn exactly as the in-memory simulation draws them.
    let (main, practice) = experiment
        .split_layouts(&stimuli.manifest)
        .map_err(|e| SimError::Invalid(e.to_string()))?;
    let layouts: Vec<String> = main.into_iter().chain(practice).collect();
    let observer = Observer::new(options.params.clone(), &layouts, &stimuli.manifest, seed, 0)?;
    let ids = subject_ids(options.subjects);
    check_replaceable(&dir)?;
    let (stage, _stale) = StagedDir::begin(&dir)?;
    let stage_data = stage.path().join("data");
    std::fs::create_dir_all(&stage_data).map_err(io(&stage_data))?;
    let record = PilotRecord {
        software: software_version(),
        experiment: experiment.path.clone(),
        seed,
        derivation: random::DERIVATION.to_string(),
        observer: options.params.clone(),
        subjects: ids.clone(),
        files: BTreeMap::new(),
    };

    let display = display(
        stimuli,
        serde_json::json!({
            "simulated": true,
            "observer": kind.name(),
            "simulation_seed": seed,
            "pilot_record": PILOT_FILE,
        }),
    );
    let participant = simulated_values(&experiment.definition.participant.fields);
    let claims = ids
        .iter()
        .map(|id| {
            let subject = id.parse()?;
            let holder = Holder::pilot(&subject);
            Ok((subject, holder))
        })
        .collect::<Result<Vec<_>, SimError>>()?;
    Ledger::open(&stage_data)
        .and_then(|mut ledger| ledger.claim_all(&claims))
        .map_err(|e| SimError::Invalid(e.to_string()))?;
    claims
        .par_iter()
        .map(|(subject, holder)| -> Result<(), SimError> {
            let id = subject.as_str();
            let request = RunRequest {
                data_dir: stage_data.clone(),
                pilot: true,
                holder: holder.clone(),
                ..RunRequest::new(experiment, stimuli, subject.clone(), 1, OpenMode::Start)
            };
            let Opened::Running(mut session) =
                request.open::<SimError>(display.clone(), || Ok(participant.clone()))?
            else {
                unreachable!("only OpenMode::Continue finds a session over")
            };
            let mut subject = observer.subject(id);
            match run_session(&mut session, experiment, &observer, &mut subject)? {
                SessionStatus::Complete => Ok(()),
                _ => Err(SimError::Stuck),
            }
        })
        .collect::<Result<Vec<()>, SimError>>()?;
    let record = PilotRecord {
        files: record_files(stage.path())?,
        ..record
    };
    let json = serde_json::to_string_pretty(&record).expect("serialisable") + "\n";
    crate::atomic::write_file(&stage.path().join(PILOT_FILE), json.as_bytes())?;
    stage.commit()?;

    let analysis = analysis::run(
        std::slice::from_ref(&data_dir),
        &options.analysis,
        &analysis_dir,
    )?;
    Ok(Pilot {
        dir,
        data_dir,
        analysis_dir,
        seed,
        analysis,
    })
}
