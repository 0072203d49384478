//! `texsearch pilot`: simulated subjects through the real session code, then
//! the analysis.
//!
//! A pilot run folder, `<pilot dir>/<observer>-seed-<S>/`, holds
//! `pilot.json` (what was simulated: observer and its parameters, seed,
//! subjects, the random-stream derivation), `data/` (one session per
//! simulated subject, written by [`Session`] exactly as for a subject in the
//! lab, with `pilot: true` in each sidecar) and `analysis/` (the report of
//! `texsearch analyze` on that data). The pilot dir is `pilot` beside the
//! experiment's data folder (`experiments/<name>/pilot/` by default), so
//! simulated and real data never mix. Running the same pilot again replaces
//! its run folder; a folder without `pilot.json` is never removed.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::Serialize;

use super::drive::{geometry, run_session};
use super::observer::{Observer, ObserverParams};
use super::{random, subject_ids, SimError};
use crate::analysis::{self, Analysis};
use crate::experiment::definition::{Experiment, StimulusSet};
use crate::experiment::session::RunSetup;
use crate::experiment::trial::SessionStatus;
use crate::experiment::{Session, SubjectId};
use crate::provenance::software_version;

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
    pub derivation: &'static str,
    /// The observer and every parameter.
    pub observer: ObserverParams,
    /// Subject ids.
    pub subjects: Vec<String>,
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

/// Empties `dir` for a new pilot run: removes it if it is an earlier pilot
/// run (has [`PILOT_FILE`]), refuses if it is anything else.
fn clear_run_dir(dir: &Path) -> Result<(), SimError> {
    if !dir.exists() {
        return Ok(());
    }
    if !dir.join(PILOT_FILE).is_file() {
        return Err(SimError::NotPilotFolder(dir.to_path_buf()));
    }
    std::fs::remove_dir_all(dir).map_err(io(dir))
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
    let seed = options.seed.unwrap_or(experiment.definition.seed);
    let kind = options.params.kind;
    let dir = pilot_dir(experiment).join(format!("{kind}-seed-{seed}"));
    let data_dir = dir.join("data");
    let analysis_dir = dir.join("analysis");
    let observer = Observer::new(
        options.params.clone(),
        &stimuli.layouts,
        &stimuli.manifest,
        seed,
        0,
    )?;
    let ids = subject_ids(options.subjects);
    clear_run_dir(&dir)?;
    std::fs::create_dir_all(&data_dir).map_err(io(&data_dir))?;
    let record = PilotRecord {
        software: software_version(),
        experiment: experiment.path.clone(),
        seed,
        derivation: random::DERIVATION,
        observer: options.params.clone(),
        subjects: ids.clone(),
    };
    let json = serde_json::to_string_pretty(&record).expect("serialisable") + "\n";
    let record_path = dir.join(PILOT_FILE);
    std::fs::write(&record_path, json).map_err(io(&record_path))?;

    let geometry = geometry(experiment, stimuli)?;
    let display = serde_json::json!({
        "simulated": true,
        "observer": kind.name(),
        "simulation_seed": seed,
        "pilot_record": PILOT_FILE,
    });
    ids.par_iter()
        .map(|id| -> Result<(), SimError> {
            let subject_id: SubjectId = id.parse()?;
            let setup = RunSetup {
                data_dir: data_dir.clone(),
                pilot: true,
                geometry,
                display: display.clone(),
            };
            let mut session = Session::start(experiment, stimuli, &subject_id, 1, setup)?;
            let mut subject = observer.subject(id);
            match run_session(&mut session, experiment, &observer, &mut subject)? {
                SessionStatus::Complete => Ok(()),
                _ => Err(SimError::Stuck),
            }
        })
        .collect::<Result<Vec<()>, SimError>>()?;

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
