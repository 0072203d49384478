//! `texsearch analyze`: the per-condition table and the ANOVA of trial
//! files, written as a report.

use std::path::{Path, PathBuf};

use super::CommandError;
use crate::analysis::anova::SsType;
use crate::analysis::covariate::Covariate;
use crate::analysis::data::{ColumnMapping, ConditionMap, ReadOptions, RtUnit, Trials};
use crate::analysis::figures::CiKind;
use crate::analysis::layout_figures::{
    LayoutFigureOptions, DEFAULT_LAYOUT_FIGURES, MAX_LAYOUT_FIGURES,
};
use crate::analysis::lmm::Structure;
use crate::analysis::{self, Analysis, ModelKind, Options};
use crate::experiment::definition::{Experiment, DEFAULT_EXPERIMENT};

/// What `texsearch analyze` was asked, flag by flag. Whether Su (2005)'s
/// published means are shown is not asked: it is decided from the data's
/// sidecars ([`analysis::published_means_apply_to`]).
#[derive(Debug, Clone, PartialEq)]
pub struct AnalyzeRequest {
    /// Trial files or folders; the default experiment's data folder when
    /// empty.
    pub data: Vec<PathBuf>,
    /// The report's folder; [`analysis::default_out_dir`] of the data when
    /// absent.
    pub out: Option<PathBuf>,
    /// Sums of squares.
    pub ss_type: SsType,
    /// Analyse misses too.
    pub include_misses: bool,
    /// Drop trials slower than this, s.
    pub max_rt: Option<f64>,
    /// Drop trials faster than this, s.
    pub min_rt: Option<f64>,
    /// Drop trials this many SDs from their subject's mean.
    pub trim_sd: Option<f64>,
    /// Drop subjects with a lower hit rate.
    pub min_accuracy: Option<f64>,
    /// Analyse ln(rt_s).
    pub log_rt: bool,
    /// Add the condition × layout interaction.
    pub interaction: bool,
    /// The model fitted beside the ANOVA.
    pub model: ModelKind,
    /// The mixed model's random part.
    pub random: Structure,
    /// Fit the mixed model by ML instead of REML.
    pub ml: bool,
    /// Other tools' column names.
    pub columns: Vec<ColumnMapping>,
    /// The search-time column's unit.
    pub rt_unit: RtUnit,
    /// Other tools' condition labels.
    pub condition_map: Option<ConditionMap>,
    /// The figures' options.
    pub figures: FigureArgs,
    /// A factor added to the mixed model (`--by mode`: where the sessions
    /// ran).
    pub by: Option<String>,
    /// A stimulus value per trial added to the mixed model
    /// (`--covariate`).
    pub covariate: Option<Covariate>,
}

impl Default for AnalyzeRequest {
    /// The library's defaults ([`Options::default`]), no data named.
    fn default() -> Self {
        let options = Options::default();
        AnalyzeRequest {
            data: vec![],
            out: None,
            ss_type: options.ss_type,
            include_misses: options.include_misses,
            max_rt: options.max_rt_s,
            min_rt: options.min_rt_s,
            trim_sd: options.trim_sd,
            min_accuracy: options.min_accuracy,
            log_rt: options.log_rt,
            interaction: options.interaction,
            model: options.model,
            random: options.random,
            ml: !options.reml,
            columns: options.read.columns,
            rt_unit: options.read.rt_unit,
            condition_map: None,
            figures: FigureArgs {
                ci: options.ci,
                stimuli: options.layout_figures.stimuli_dir,
                layout_figures: options.layout_figures.max_layouts,
            },
            by: options.by_mode.then(|| "mode".to_string()),
            covariate: options.covariate,
        }
    }
}

/// What `texsearch analyze` is asked about its figures (the command
/// line's flags, flattened into `analyze`'s).
#[derive(Debug, Clone, PartialEq, clap::Args)]
pub struct FigureArgs {
    /// The condition plot's 95% intervals: between (the mean over the
    /// pooled trials, as the table) or within (Cousineau–Morey
    /// within-subject intervals)
    #[arg(long, value_name = "between|within", default_value = "between")]
    pub ci: CiKind,
    /// The stimulus set the sessions used (its conditions' order, the
    /// per-layout figures, --covariate), for data moved from where their
    /// sidecars say it was; used only if its manifest.json has the SHA-256
    /// the sidecars recorded
    #[arg(long, value_name = "DIR")]
    pub stimuli: Option<PathBuf>,
    /// Draw the per-layout dwell and scan-path figures of at most N layouts
    /// (the first by id); 0 for none
    #[arg(long, value_name = "N", default_value_t = DEFAULT_LAYOUT_FIGURES,
          value_parser = clap::value_parser!(u32).range(0..=i64::from(MAX_LAYOUT_FIGURES)))]
    pub layout_figures: u32,
}

/// A resolved `analyze`.
#[derive(Debug, Clone, PartialEq)]
pub struct AnalyzePlan {
    /// The trial files or folders.
    pub data: Vec<PathBuf>,
    /// The report's folder.
    pub out: PathBuf,
    /// The analysis options; `published` is left false here and decided
    /// by [`analyze`] once the files, and so their sidecars, are known.
    pub options: Options,
}

impl AnalyzeRequest {
    /// Resolves the data and output folders, reading the default
    /// experiment file (relative to the working folder) when no data is
    /// named.
    ///
    /// # Errors
    /// [`CommandError::Definition`] when the default experiment file is
    /// needed and cannot be read.
    pub fn plan(self) -> Result<AnalyzePlan, CommandError> {
        self.plan_in(Path::new(DEFAULT_EXPERIMENT))
    }

    /// [`AnalyzeRequest::plan`] with another default experiment file.
    fn plan_in(self, default_experiment: &Path) -> Result<AnalyzePlan, CommandError> {
        let data = if self.data.is_empty() {
            vec![Experiment::read(default_experiment)?.data_dir()]
        } else {
            self.data
        };
        let out = self.out.unwrap_or_else(|| analysis::default_out_dir(&data));
        let options = Options {
            ss_type: self.ss_type,
            include_misses: self.include_misses,
            max_rt_s: self.max_rt,
            min_rt_s: self.min_rt,
            trim_sd: self.trim_sd,
            min_accuracy: self.min_accuracy,
            log_rt: self.log_rt,
            interaction: self.interaction,
            published: false,
            model: self.model,
            random: self.random,
            reml: !self.ml,
            by_mode: self.by.as_deref() == Some("mode"),
            read: ReadOptions {
                columns: self.columns,
                rt_unit: self.rt_unit,
                conditions: self.condition_map.unwrap_or_default(),
            },
            ci: self.figures.ci,
            layout_figures: LayoutFigureOptions {
                stimuli_dir: self.figures.stimuli,
                max_layouts: self.figures.layout_figures,
            },
            covariate: self.covariate,
            // Taken from the sessions' stimulus set by the analysis.
            conditions: None,
        };
        Ok(AnalyzePlan { data, out, options })
    }
}

/// Reads the planned trials, analyses them, and writes the report (all
/// files or none); Su (2005)'s published means are shown where the
/// sessions' sidecars record her experiment.
///
/// # Errors
/// Any [`analysis::AnalysisError`] (they name file and line).
pub fn analyze(plan: &AnalyzePlan) -> Result<Analysis, CommandError> {
    let trials =
        Trials::read_with(&plan.data, &plan.options.read).map_err(analysis::AnalysisError::from)?;
    let options = Options {
        published: analysis::published_means_apply_to(&trials.files),
        ..plan.options.clone()
    };
    let result = analysis::analyze(&trials, &options)?;
    analysis::report::write_all(&result, &plan.out)?;
    Ok(result)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_data_the_default_experiments_folder_is_read_and_reported_on() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("experiments")).unwrap();
        let experiment = dir.path().join("experiments/texture-search.toml");
        std::fs::write(
            &experiment,
            "name = \"texture-search\"\nstimulus_set = \"sets/default\"\nseed = 1\n",
        )
        .unwrap();
        let request = AnalyzeRequest::default();
        let plan = request.clone().plan_in(&experiment).unwrap();
        assert_eq!(
            plan.data,
            [dir.path().join("experiments/texture-search/data")]
        );
        assert_eq!(plan.out, Path::new("analysis/texture-search"));
        assert_eq!(
            plan.options,
            Options::default(),
            "the request's defaults are the library's"
        );
        let named = AnalyzeRequest {
            data: vec!["other-lab/trials.csv".into()],
            ml: true,
            max_rt: Some(4.0),
            ..request.clone()
        };
        let plan = named.plan_in(Path::new("no-such.toml")).unwrap();
        assert_eq!(plan.out, Path::new("analysis/trials"));
        assert!(!plan.options.reml);
        assert_eq!(plan.options.max_rt_s, Some(4.0));
        assert!(request.plan_in(Path::new("no-such.toml")).is_err());
    }
}
