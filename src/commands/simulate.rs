//! `texsearch pilot` and `texsearch power`: simulated observers run
//! through the experiment, then analysed.

use std::path::PathBuf;
use std::time::Instant;

use super::{ensure_stimuli, CommandError, Event, Report};
use crate::analysis::lmm::Structure;
use crate::analysis::{self, ModelKind};
use crate::experiment::definition::{Experiment, StimulusSet};
use crate::sim::observer::{ObserverKind, ObserverParams};
use crate::sim::{pilot, power};

/// The simulated observer both commands ask for.
#[derive(Debug, Clone, PartialEq)]
pub struct ObserverRequest {
    /// The experiment file.
    pub experiment: PathBuf,
    /// The simulation seed; the experiment's when absent.
    pub seed: Option<u64>,
    /// The observer model.
    pub observer: ObserverKind,
    /// `name=value` parameter settings (`--param`).
    pub params: Vec<String>,
    /// Analyse ln(rt_s).
    pub log_rt: bool,
}

/// The experiment, its stimuli (a missing built-in set made first) and the
/// observer's parameters with the settings applied.
fn read_observer(
    request: &ObserverRequest,
    report: Report<'_>,
) -> Result<(Experiment, StimulusSet, ObserverParams), CommandError> {
    let experiment = Experiment::read(&request.experiment)?;
    let stimuli = ensure_stimuli(&experiment, report)?;
    let mut params = ObserverParams::new(request.observer);
    params.apply(&request.params)?;
    Ok((experiment, stimuli, params))
}

/// What `texsearch pilot` was asked.
#[derive(Debug, Clone, PartialEq)]
pub struct PilotRequest {
    /// The observer.
    pub observer: ObserverRequest,
    /// Simulated subjects (the library bounds them: 2 to
    /// [`pilot::MAX_SUBJECTS`]).
    pub subjects: usize,
}

/// A pilot run and what to print of it.
#[derive(Debug)]
pub struct Piloted {
    /// The run.
    pub pilot: pilot::Pilot,
    /// Simulated subjects.
    pub subjects: usize,
    /// The observer model.
    pub observer: ObserverKind,
    /// How long it took, seconds.
    pub elapsed_s: f64,
}

/// Runs the pilot: the experiment read, the sessions simulated and
/// analysed with the experiment's analysis defaults (Su's published means
/// beside the table where they apply to it).
///
/// # Errors
/// The experiment, stimuli or observer parameters cannot be had, or the
/// simulation or analysis failed.
pub fn pilot(request: &PilotRequest, report: Report<'_>) -> Result<Piloted, CommandError> {
    let (experiment, stimuli, params) = read_observer(&request.observer, report)?;
    let options = pilot::PilotOptions {
        params,
        subjects: request.subjects,
        seed: request.observer.seed,
        analysis: analysis::options_for(&experiment.definition.name, request.observer.log_rt),
        report_dir: None,
    };
    let started = Instant::now();
    let pilot = pilot::run_pilot(&experiment, &stimuli, &options)?;
    Ok(Piloted {
        pilot,
        subjects: request.subjects,
        observer: request.observer.observer,
        elapsed_s: started.elapsed().as_secs_f64(),
    })
}

impl std::fmt::Display for Piloted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", analysis::report::terminal(&self.pilot.analysis))?;
        writeln!(
            f,
            "\n{} simulated subjects ({} observer, seed {}) in {:.1} s\nsessions: {}\nreport:   {}",
            self.subjects,
            self.observer,
            self.pilot.seed,
            self.elapsed_s,
            self.pilot.data_dir.display(),
            self.pilot.analysis_dir.display()
        )
    }
}

/// What `texsearch power` was asked.
#[derive(Debug, Clone, PartialEq)]
pub struct PowerRequest {
    /// The observer.
    pub observer: ObserverRequest,
    /// The numbers of subjects to try.
    pub subjects: power::SubjectCounts,
    /// Simulated experiments per number of subjects.
    pub runs: usize,
    /// The significance level.
    pub alpha: f64,
    /// The output folder; [`power::default_out_dir`] when absent.
    pub out: Option<PathBuf>,
    /// The test whose power and size are estimated.
    pub model: ModelKind,
    /// The mixed model's random part (`--random`, as `analyze` takes it).
    pub random: Structure,
}

impl Default for PowerRequest {
    fn default() -> Self {
        PowerRequest {
            observer: ObserverRequest {
                experiment: crate::experiment::definition::DEFAULT_EXPERIMENT.into(),
                seed: None,
                observer: ObserverKind::Thesis,
                params: vec![],
                log_rt: false,
            },
            subjects: power::SubjectCounts::default(),
            runs: power::DEFAULT_RUNS,
            alpha: power::ALPHA,
            out: None,
            model: ModelKind::Anova,
            random: Structure::Intercepts,
        }
    }
}

/// A resolved `power`: the experiment and stimuli read, the seed and
/// output folder chosen.
#[derive(Debug)]
pub struct PowerPlan {
    /// The experiment.
    pub experiment: Experiment,
    /// Its stimulus set.
    pub stimuli: StimulusSet,
    /// The simulation's options (the seed resolved).
    pub options: power::PowerOptions,
    /// The output folder.
    pub out: PathBuf,
}

impl PowerRequest {
    /// Reads the experiment (making a missing built-in stimulus set) and
    /// resolves the seed (the experiment's unless given) and the output
    /// folder; the simulation's bounds are checked by [`power::power`].
    ///
    /// # Errors
    /// The experiment, stimuli or observer parameters cannot be had.
    pub fn plan(&self, report: Report<'_>) -> Result<PowerPlan, CommandError> {
        let (experiment, stimuli, params) = read_observer(&self.observer, report)?;
        let (options, out) = self.resolve(&experiment, params);
        Ok(PowerPlan {
            experiment,
            stimuli,
            options,
            out,
        })
    }

    /// The simulation's options and the output folder for `experiment`.
    fn resolve(
        &self,
        experiment: &Experiment,
        params: ObserverParams,
    ) -> (power::PowerOptions, PathBuf) {
        let options = power::PowerOptions {
            params,
            sizes: self.subjects.0.clone(),
            runs: self.runs,
            seed: self.observer.seed.unwrap_or(experiment.definition.seed),
            alpha: self.alpha,
            analysis: analysis::Options {
                model: self.model,
                random: self.random,
                ..analysis::options_for(&experiment.definition.name, self.observer.log_rt)
            },
        };
        let out = self
            .out
            .clone()
            .unwrap_or_else(|| power::default_out_dir(experiment, &options));
        (options, out)
    }
}

/// A power analysis and what to print of it.
#[derive(Debug)]
pub struct Powered {
    /// The result.
    pub result: power::PowerResult,
    /// Simulated experiments.
    pub total: u64,
    /// The output folder.
    pub out: PathBuf,
    /// How long the simulation took, seconds.
    pub elapsed_s: f64,
}

/// Runs the planned power analysis and writes its files; one
/// [`Event::SimulatedExperiment`] per simulated experiment (with its null
/// twin).
///
/// # Errors
/// Out-of-range sizes, runs or α, a failing simulation or analysis, or the
/// files cannot be written.
pub fn power(plan: &PowerPlan, report: Report<'_>) -> Result<Powered, CommandError> {
    let total = (plan.options.sizes.len() * plan.options.runs) as u64;
    let started = Instant::now();
    let result = power::power(&plan.experiment, &plan.stimuli, &plan.options, &|| {
        report(Event::SimulatedExperiment { total });
    })?;
    let elapsed_s = started.elapsed().as_secs_f64();
    power::write_all(&result, &plan.out)?;
    Ok(Powered {
        result,
        total,
        out: plan.out.clone(),
        elapsed_s,
    })
}

impl std::fmt::Display for Powered {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", power::terminal(&self.result))?;
        writeln!(
            f,
            "\n{} simulated experiments and as many under the null in {:.1} s\nwrote {}",
            self.total,
            self.elapsed_s,
            self.out.display()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn experiment(dir: &Path, name: &str) -> Experiment {
        let path = dir.join(format!("{name}.toml"));
        let toml = format!("name = \"{name}\"\nstimulus_set = \"sets/x\"\nseed = 77\n");
        std::fs::write(&path, toml).unwrap();
        Experiment::read(&path).unwrap()
    }

    #[test]
    fn power_defaults_to_the_experiments_seed_and_its_analysis_folder() {
        let dir = tempfile::tempdir().unwrap();
        let request = PowerRequest::default();
        assert_eq!(request.subjects.0, [10, 21, 40]);
        assert_eq!(request.random, analysis::Options::default().random);
        assert_eq!(request.runs, power::DEFAULT_RUNS);
        let params = ObserverParams::new(ObserverKind::Thesis);
        let ours = experiment(dir.path(), "texture-search");
        let (options, out) = request.resolve(&ours, params.clone());
        assert_eq!(options.seed, 77);
        assert_eq!(
            out,
            Path::new("analysis/texture-search/power-thesis-seed-77")
        );
        assert!(options.analysis.published, "Su's means for her experiment");
        let theirs = experiment(dir.path(), "other");
        let request = PowerRequest {
            observer: ObserverRequest {
                seed: Some(3),
                log_rt: true,
                ..request.observer
            },
            model: ModelKind::Lmm,
            random: Structure::SubjectCondition,
            ..PowerRequest::default()
        };
        let (options, out) = request.resolve(&theirs, params);
        assert_eq!(options.seed, 3);
        assert_eq!(out, Path::new("analysis/other/power-thesis-seed-3"));
        assert!(!options.analysis.published && options.analysis.log_rt);
        assert_eq!(options.analysis.model, ModelKind::Lmm);
        assert_eq!(options.analysis.random, Structure::SubjectCondition);
    }

    #[test]
    fn subject_counts_read_and_print_as_the_flag_takes_them() {
        let counts: power::SubjectCounts = "5, 8,13".parse().unwrap();
        assert_eq!(counts.0, [5, 8, 13]);
        assert_eq!(counts.to_string(), "5,8,13");
        assert_eq!(power::SubjectCounts::default().to_string(), "10,21,40");
        assert!("5,x".parse::<power::SubjectCounts>().is_err());
    }
}
