//! Analysis of visual-search trial data: the per-condition table of search
//! times and a three-way ANOVA (subject × layout × condition), as in Su
//! (2005) chapter 5.
//!
//! The pipeline is [`data`] (read and validate CSV trial files) →
//! [`analyze`] (select trials, then [`table`], [`anova`], [`emmeans`]) →
//! [`report`] (Markdown, JSON, CSV and the [`plot`]). Everything is computed
//! and validated before anything is written, so bad input never leaves
//! partial output behind. This module reads data files and, for the
//! per-layout figures and `--covariate`, the manifest and images of the
//! stimulus set the sessions name (matched by the manifest's hash); it knows
//! nothing of windows or the experiment runner.
//!
//! ```no_run
//! use texsearch::analysis::{analyze, data::Trials, Options};
//! let trials = Trials::read(&["experiments/texture-search/data".into()])?;
//! let result = analyze(&trials, &Options::default())?;
//! let condition = result.anova.terms.iter().find(|t| t.term.name() == "condition").unwrap();
//! println!("F({}, {}) = {:.2}", condition.df, result.anova.residual.df, condition.f);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod anova;
pub mod covariate;
pub mod cursor;
pub mod data;
pub mod emmeans;
pub mod exclusions;
pub mod figures;
pub mod layout_figures;
pub mod lmm;
pub mod model;
pub mod order;
pub mod plot;
pub mod report;
pub mod sample;
pub mod table;

use std::path::{Path, PathBuf};

use crate::condition::{are_thesis_five, Condition, ConditionSet};
use crate::experiment::session::format::SessionMode;
use anova::{AnovaTable, ModelError, SsType};
use data::{ReadError, Trials};
use emmeans::{Comparison, MarginalMean};
use exclusions::SubjectAccuracy;
use model::Dataset;
use table::{AccuracyTable, ConditionRow};

/// The default experiment, whose published means are shown beside ours.
pub const DEFAULT_EXPERIMENT: &str = "texture-search";

/// The significance level of every "significant" in a report and of the
/// power analysis's default.
pub const ALPHA: f64 = 0.05;

/// Whether Su (2005)'s published means apply to the experiment named
/// `experiment`: only to the default experiment, which reproduces hers.
#[must_use]
pub fn published_means_apply(experiment: &str) -> bool {
    experiment == DEFAULT_EXPERIMENT
}

/// The analysis options for the experiment named `experiment` with the
/// defaults otherwise: the published means where they apply.
#[must_use]
pub fn options_for(experiment: &str, log_rt: bool) -> Options {
    Options {
        log_rt,
        published: published_means_apply(experiment),
        ..Options::default()
    }
}

/// Whether Su (2005)'s published means apply to the trial files `files`:
/// when every one is a texsearch session whose sidecar
/// (`sub-<id>_ses-<n>.json` beside it) records the default experiment. Data
/// without a sidecar (another tool's, or a file renamed) is not known to
/// come from her design, so the means are left out, wherever it lies.
#[must_use]
pub fn published_means_apply_to(files: &[PathBuf]) -> bool {
    #[derive(serde::Deserialize)]
    struct Recorded {
        experiment: crate::experiment::session::ExperimentRecord,
    }
    !files.is_empty()
        && files.iter().all(|file| {
            cursor::session_files(file)
                .and_then(|(_, sidecar)| cursor::read_sidecar::<Recorded>(&sidecar).ok())
                .is_some_and(|r| published_means_apply(&r.experiment.definition.name))
        })
}

/// What enters the analysis and how it is modelled.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Options {
    /// Sums of squares: 1, 2 or 3.
    #[serde(serialize_with = "ser_ss_type")]
    pub ss_type: SsType,
    /// Analyse misses too (by default only hits enter).
    pub include_misses: bool,
    /// Drop trials with a search time above this, s.
    pub max_rt_s: Option<f64>,
    /// Drop trials with a search time below this, s (anticipations).
    pub min_rt_s: Option<f64>,
    /// Drop trials more than this many sample SDs from their subject's
    /// mean (after the other trial exclusions, on the analysed scale);
    /// within [`exclusions::TRIM_SD_RANGE`].
    pub trim_sd: Option<f64>,
    /// Drop every trial of subjects whose hit rate over their main trials
    /// is below this (0 to 1).
    pub min_accuracy: Option<f64>,
    /// Analyse ln(rt_s) instead of rt_s (the table stays in seconds).
    pub log_rt: bool,
    /// Add the condition × layout interaction to the ANOVA.
    pub interaction: bool,
    /// Show Su (2005)'s published means beside the table.
    pub published: bool,
    /// Which model is fitted beside the per-condition table.
    pub model: ModelKind,
    /// The random part of the mixed model.
    pub random: lmm::Structure,
    /// Fit the mixed model by REML (else ML).
    pub reml: bool,
    /// How the data files are read (other tools' column names, units and
    /// condition labels); used by [`run`].
    pub read: data::ReadOptions,
    /// The interval the condition plot draws (`--ci`).
    pub ci: figures::CiKind,
    /// Add where the sessions ran as a factor (`--by mode`): the mixed
    /// model becomes `rt ~ condition * mode + …`, fitted whatever
    /// `model` says.
    pub by_mode: bool,
    /// Where the per-layout figures find the stimulus set (`--stimuli`)
    /// and how many layouts they draw (`--layout-figures`).
    pub layout_figures: layout_figures::LayoutFigureOptions,
    /// A stimulus value per trial added to the mixed model
    /// (`--covariate`): `rt ~ condition + covariate + …`, fitted whatever
    /// `model` says; read from the sessions' stimulus set (found as the
    /// per-layout figures find it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub covariate: Option<covariate::Covariate>,
    /// The stimulus set's conditions, when the caller knows them (a
    /// pilot or power run on a set it generated); else the analysis takes
    /// them from the set the sessions used, if it finds it (see
    /// [`order`]).
    #[serde(skip)]
    pub conditions: Option<ConditionSet>,
}

/// The model `analyze` fits: the ANOVA always, the mixed model on request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// The three-way ANOVA only.
    #[default]
    Anova,
    /// The ANOVA and the linear mixed model.
    Lmm,
}

impl std::str::FromStr for ModelKind {
    type Err = String;

    /// `anova` or `lmm` (`--model`).
    fn from_str(s: &str) -> Result<ModelKind, String> {
        match s {
            "anova" => Ok(ModelKind::Anova),
            "lmm" => Ok(ModelKind::Lmm),
            _ => Err(format!("expected anova or lmm, got {s:?}")),
        }
    }
}

fn ser_ss_type<S: serde::Serializer>(t: &SsType, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_u8(t.number())
}

impl Default for Options {
    fn default() -> Self {
        Options {
            ss_type: SsType::III,
            include_misses: false,
            max_rt_s: None,
            min_rt_s: None,
            trim_sd: None,
            min_accuracy: None,
            log_rt: false,
            interaction: false,
            published: false,
            model: ModelKind::Anova,
            random: lmm::Structure::Intercepts,
            reml: true,
            read: data::ReadOptions::default(),
            ci: figures::CiKind::Between,
            by_mode: false,
            layout_figures: layout_figures::LayoutFigureOptions::default(),
            covariate: None,
            conditions: None,
        }
    }
}

/// Trials left out, by reason, in the order the exclusions are applied:
/// subjects below `--min-accuracy` (all their trials), then misses,
/// implausible times, `--max-rt`, `--min-rt`, and last the per-subject
/// `--trim-sd` on what is left. A trial is counted under the first reason
/// that excludes it.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Excluded {
    /// Misses (not clicked on the target), or misses without a search time
    /// when misses are included.
    pub misses: usize,
    /// Trials longer than `--max-rt`.
    pub max_rt: usize,
    /// Trials shorter than `--min-rt` (anticipations).
    pub min_rt: usize,
    /// Search times above [`MAX_PLAUSIBLE_RT_S`]: recording errors, not
    /// searches (always excluded, so one absurd value cannot swamp every
    /// mean and the figure's axis).
    pub implausible: usize,
    /// Trials more than `--trim-sd` SDs from their subject's mean.
    pub trim_sd: usize,
    /// Subjects that `--trim-sd` left untrimmed because fewer than
    /// [`exclusions::MIN_TRIALS_TO_TRIM`] of their trials were left.
    pub trim_sd_untrimmed_subjects: Vec<String>,
    /// Trials of the subjects excluded by `--min-accuracy`.
    pub min_accuracy: usize,
    /// Those subjects, with their accuracy.
    pub min_accuracy_subjects: Vec<SubjectAccuracy>,
    /// The same counts per condition (the conditions read, in the
    /// analysis's level order, [`order::ConditionOrder::levels`]), with the trials read and analysed: a
    /// per-subject trim, for one, removes more from slow conditions.
    pub by_condition: Vec<ConditionExclusions>,
}

/// The exclusions of one condition's main trials.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct ConditionExclusions {
    /// The condition.
    pub condition: String,
    /// Main (non-practice) trials read.
    pub trials: usize,
    /// Excluded with their subject by `--min-accuracy`.
    pub min_accuracy: usize,
    /// Misses.
    pub misses: usize,
    /// Implausible times.
    pub implausible: usize,
    /// Over `--max-rt`.
    pub max_rt: usize,
    /// Under `--min-rt`.
    pub min_rt: usize,
    /// Beyond `--trim-sd`.
    pub trim_sd: usize,
    /// Analysed.
    pub analysed: usize,
}

impl ConditionExclusions {
    /// The share of the condition's trials excluded (0 to 1).
    #[must_use]
    pub fn excluded_share(&self) -> f64 {
        if self.trials == 0 {
            0.0
        } else {
            1.0 - self.analysed as f64 / self.trials as f64
        }
    }
}

/// "a", "a and b", "a, b and c".
fn join_and(items: &[String]) -> String {
    match items {
        [] => String::new(),
        [one] => one.clone(),
        [init @ .., last] => format!("{} and {last}", init.join(", ")),
    }
}

/// "s" for a count other than one.
fn plural(n: usize) -> &'static str {
    if n == 1 {
        ""
    } else {
        "s"
    }
}

impl Excluded {
    /// The exclusions in a few words each, for the message when nothing is
    /// left: "2 misses and 30 over --max-rt". Misses are always named, the
    /// optional reasons where their option was given, implausible times
    /// where there were any.
    #[must_use]
    pub fn summary(&self, options: &Options) -> String {
        let mut parts = Vec::new();
        if let Some(a) = options.min_accuracy {
            let k = self.min_accuracy_subjects.len();
            parts.push(format!(
                "{} of {k} subject{} below --min-accuracy {a}",
                self.min_accuracy,
                plural(k)
            ));
        }
        parts.push(format!("{} misses", self.misses));
        if self.implausible > 0 {
            parts.push(format!("{} implausible", self.implausible));
        }
        if options.max_rt_s.is_some() {
            parts.push(format!("{} over --max-rt", self.max_rt));
        }
        if options.min_rt_s.is_some() {
            parts.push(format!("{} under --min-rt", self.min_rt));
        }
        if let Some(k) = options.trim_sd {
            parts.push(format!("{} beyond --trim-sd {k}", self.trim_sd));
        }
        join_and(&parts)
    }
}

/// The longest search time taken for a real one, s: an hour.
pub const MAX_PLAUSIBLE_RT_S: f64 = 3600.0;

/// Why an analysis failed.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    /// The trial data could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// The model cannot be fitted.
    #[error("{files}: {error}")]
    Model {
        /// The data files, for the message.
        files: String,
        /// What went wrong.
        error: ModelError,
    },
    /// Every trial was excluded.
    #[error("{files}: no trials left to analyse: {n_trials} read, {reasons} excluded")]
    NoTrials {
        /// The data files.
        files: String,
        /// Trials read.
        n_trials: usize,
        /// Exclusions (boxed: with its subject lists it would make every
        /// `Result` of the analysis large).
        excluded: Box<Excluded>,
        /// [`Excluded::summary`].
        reasons: String,
    },
    /// An option is outside its range.
    #[error(transparent)]
    OptionRange(#[from] crate::range::OutOfRange),
    /// A factor has a single level among the analysed trials, so it has no
    /// effect to test.
    #[error("{files}: only one {factor} ({level}) among the {n} analysed trials; the {} needs at least two", if *factor == "mode" { "--by mode model" } else { "ANOVA" })]
    SingleLevel {
        /// The data files.
        files: String,
        /// `subject`, `layout` or `condition`.
        factor: &'static str,
        /// The one level.
        level: String,
        /// Analysed trials.
        n: usize,
    },
    /// Every analysed search time is the same, so there is no variation
    /// for any model to explain.
    #[error("{files}: all {n} analysed search times are {value} s: there is no variation to analyse (F and p would be undefined)")]
    ConstantResponse {
        /// The data files.
        files: String,
        /// Analysed trials.
        n: usize,
        /// The one value.
        value: f64,
    },
    /// `--log-rt` met a search time of zero.
    #[error("{location}: column rt_s: 0 has no logarithm (--log-rt needs positive search times)")]
    LogOfZero {
        /// File and line.
        location: String,
    },
    /// An output file could not be written.
    #[error(transparent)]
    Write(#[from] crate::atomic::AtomicError),
    /// The plot could not be drawn.
    #[error("drawing the plot: {0}")]
    Plot(String),
    /// A cursor file (or its sidecar) could not be used for the figures.
    #[error(transparent)]
    Cursor(#[from] cursor::CursorError),
    /// The online registry of a data folder could not be read.
    #[error(transparent)]
    Registry(#[from] sample::RegistryError),
    /// `--by mode` met subjects whose mode is not known.
    #[error("{files}: --by mode needs each subject's mode, from its session sidecar; {n} analysed subject{} ({first}, …) ha{} none", plural(*.n), if *.n == 1 { "s" } else { "ve" })]
    ModeUnknown {
        /// The data files.
        files: String,
        /// Subjects without a mode.
        n: usize,
        /// The first of them.
        first: String,
    },
    /// The covariate's values could not be read.
    #[error(transparent)]
    Covariate(#[from] covariate::CovariateError),
    /// `--covariate` with `--by mode`, which the mixed model does not
    /// combine.
    #[error("--covariate cannot be combined with --by mode: fit them as two analyses")]
    CovariateByMode,
    /// The mixed model could not be fitted.
    #[error("{files}: {error}")]
    Lmm {
        /// The data files.
        files: String,
        /// What went wrong.
        error: lmm::LmmError,
    },
}

/// The result of an analysis: what `report.json` holds.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Analysis {
    /// Who was analysed, per mode, with their participant values (the
    /// report's opening paragraph).
    pub participants: sample::Participants,
    /// The data files read.
    pub files: Vec<PathBuf>,
    /// The settings used.
    pub options: Options,
    /// The response analysed by the ANOVA: `rt_s` or `ln_rt_s`.
    pub response: &'static str,
    /// Trials read.
    pub n_trials: usize,
    /// Trials analysed.
    pub n_analysed: usize,
    /// Rows skipped as not trials (neither layout nor condition, or an
    /// empty `trial` cell: other tools' instruction, fixation or practice
    /// rows).
    pub non_trial_rows: usize,
    /// Torn last lines of session CSVs (a crash mid-write), left out.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub torn_lines: Vec<data::TornLine>,
    /// Declined sessions in the data folders, left out.
    pub declined_sessions: usize,
    /// Trials excluded, by reason.
    pub excluded: Excluded,
    /// Hits, hit rate and misclicks per condition over the main trials,
    /// before the search-time exclusions (see [`table::ACCURACY_BASIS`]).
    pub accuracy: AccuracyTable,
    /// Subjects among the analysed trials.
    pub n_subjects: usize,
    /// Layouts among the analysed trials.
    pub n_layouts: usize,
    /// Sessions pooled among the analysed trials: distinct (subject,
    /// session) pairs, a file without a `session` column counting as one
    /// session per subject.
    pub n_sessions: usize,
    /// The session labels among the analysed trials (the `session`
    /// column's values), in order of first appearance.
    pub sessions: Vec<String>,
    /// The per-condition table, sorted by mean.
    pub conditions: Vec<ConditionRow>,
    /// The ANOVA table.
    pub anova: AnovaTable,
    /// Estimated marginal means of condition (additive model).
    pub emmeans: Vec<MarginalMean>,
    /// Pairwise comparisons of the marginal means, Holm-corrected.
    pub pairwise: Vec<Comparison>,
    /// The linear mixed model, when asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lmm: Option<lmm::LmmReport>,
    /// What the figures need (the interval drawn, search times, cursor
    /// trials).
    pub figures: figures::FigureData,
}

/// "a.csv", "a.csv, b.csv" or "a.csv and 11 more files", for messages.
fn describe_files(files: &[PathBuf]) -> String {
    match files {
        [] => "no files".to_string(),
        [a] => a.display().to_string(),
        [a, b] => format!("{}, {}", a.display(), b.display()),
        [a, rest @ ..] => format!("{} and {} more files", a.display(), rest.len()),
    }
}

/// Renumbers the levels that occur among the kept trials densely, keeping
/// their first-appearance order.
fn dense_levels(codes: impl Iterator<Item = u32>, n_codes: usize) -> (Vec<u32>, Vec<u32>) {
    let mut map = vec![u32::MAX; n_codes];
    let mut levels = Vec::new();
    let dense = codes
        .map(|c| {
            if map[c as usize] == u32::MAX {
                map[c as usize] = levels.len() as u32;
                levels.push(c);
            }
            map[c as usize]
        })
        .collect();
    (dense, levels)
}

/// Selects the trials, fits the model and computes every table.
///
/// # Errors
/// [`AnalysisError`] when no trials are left, a factor has a single level,
/// `--log-rt` meets a zero, or the design cannot be fitted.
pub fn analyze(trials: &Trials, options: &Options) -> Result<Analysis, AnalysisError> {
    let files = || describe_files(&trials.files);
    check_ranges(options)?;
    if options.covariate.is_some() && options.by_mode {
        return Err(AnalysisError::CovariateByMode);
    }
    let mut excluded = Excluded::default();

    // Accuracy is judged on every main trial, misses included, before any
    // search time is looked at.
    let n_subjects = trials.subject_ids.len();
    let counts =
        exclusions::subject_hits(&trials.subject, &trials.hit, 0..trials.len(), n_subjects);
    let mut dropped = vec![false; n_subjects];
    if let Some(min) = options.min_accuracy {
        for (s, &(n, hits)) in counts.iter().enumerate() {
            if exclusions::below_accuracy(n, hits, min) {
                dropped[s] = true;
                excluded.min_accuracy += n;
                excluded.min_accuracy_subjects.push(SubjectAccuracy {
                    subject: trials.subject_ids[s].clone(),
                    trials: n,
                    hits,
                    hit_rate: hits as f64 / n as f64,
                });
            }
        }
    }
    let main: Vec<usize> = (0..trials.len())
        .filter(|&i| !dropped[trials.subject[i] as usize])
        .collect();
    let accuracy = table::accuracy_table(
        main.iter()
            .map(|&i| (trials.condition[i], trials.hit[i], trials.misclicks_of(i))),
    );

    let read_conditions = distinct_conditions(&trials.condition);
    let set = match &options.conditions {
        Some(set) => Some(set.clone()),
        None => sessions_condition_set(trials, options.layout_figures.stimuli_dir.as_deref()),
    };
    let read_order = order::ConditionOrder::new(&read_conditions, set.as_ref());
    let mut accuracy = accuracy;
    accuracy
        .conditions
        .sort_by_key(|r| read_order.levels().iter().position(|&c| c == r.condition));
    let mut by_condition: Vec<ConditionExclusions> = read_order
        .levels()
        .iter()
        .map(|c| ConditionExclusions {
            condition: c.name().to_string(),
            ..ConditionExclusions::default()
        })
        .collect();
    let slot = |c: Condition| {
        read_order
            .levels()
            .iter()
            .position(|&d| d == c)
            .expect("a condition read")
    };
    for i in 0..trials.len() {
        let row = &mut by_condition[slot(trials.condition[i])];
        row.trials += 1;
        if dropped[trials.subject[i] as usize] {
            row.min_accuracy += 1;
        }
    }
    let mut kept = Vec::with_capacity(main.len());
    for &i in &main {
        let rt = trials.rt_s[i];
        let row = &mut by_condition[slot(trials.condition[i])];
        if (!trials.hit[i] && !options.include_misses) || rt.is_nan() {
            excluded.misses += 1;
            row.misses += 1;
        } else if rt > MAX_PLAUSIBLE_RT_S {
            excluded.implausible += 1;
            row.implausible += 1;
        } else if options.max_rt_s.is_some_and(|max| rt > max) {
            excluded.max_rt += 1;
            row.max_rt += 1;
        } else if options.min_rt_s.is_some_and(|min| rt < min) {
            excluded.min_rt += 1;
            row.min_rt += 1;
        } else {
            kept.push(i);
        }
    }
    let no_trials = |excluded: Excluded| AnalysisError::NoTrials {
        files: files(),
        n_trials: trials.len(),
        reasons: excluded.summary(options),
        excluded: Box::new(excluded),
    };
    if kept.is_empty() {
        return Err(no_trials(excluded));
    }

    let mut y = Vec::with_capacity(kept.len());
    for &i in &kept {
        let rt = trials.rt_s[i];
        if options.log_rt {
            if rt <= 0.0 {
                return Err(AnalysisError::LogOfZero {
                    location: trials.location(i).to_string(),
                });
            }
            y.push(rt.ln());
        } else {
            y.push(rt);
        }
    }
    // The trim is last, on the scale analysed: a time 3 SDs out in seconds
    // may be well inside on the log scale, where the model assumes
    // normality.
    if let Some(k) = options.trim_sd {
        let subject: Vec<u32> = kept.iter().map(|&i| trials.subject[i]).collect();
        let trim = exclusions::trim_sd(&subject, &y, n_subjects, k);
        excluded.trim_sd = trim.beyond.iter().filter(|&&b| b).count();
        for (&i, _) in kept.iter().zip(&trim.beyond).filter(|(_, &b)| b) {
            by_condition[slot(trials.condition[i])].trim_sd += 1;
        }
        excluded.trim_sd_untrimmed_subjects = trim
            .untrimmed
            .iter()
            .map(|&s| trials.subject_ids[s as usize].clone())
            .collect();
        let mut beyond = trim.beyond.iter();
        kept.retain(|_| !*beyond.next().expect("one flag per trial"));
        let mut beyond = trim.beyond.iter();
        y.retain(|_| !*beyond.next().expect("one flag per trial"));
        if kept.is_empty() {
            return Err(no_trials(excluded));
        }
    }

    let (subject, subject_levels) = dense_levels(
        kept.iter().map(|&i| trials.subject[i]),
        trials.subject_ids.len(),
    );
    let (layout, layout_levels) = dense_levels(
        kept.iter().map(|&i| trials.layout[i]),
        trials.layout_ids.len(),
    );
    let kept_conditions = distinct_conditions(kept.iter().map(|&i| &trials.condition[i]));
    let condition_order = read_order.restricted_to(&kept_conditions);
    let present: Vec<Condition> = condition_order.levels().to_vec();
    let condition: Vec<u32> = kept
        .iter()
        .map(|&i| {
            present
                .iter()
                .position(|c| *c == trials.condition[i])
                .expect("present") as u32
        })
        .collect();
    let single = |factor, level: String| AnalysisError::SingleLevel {
        files: files(),
        factor,
        level,
        n: kept.len(),
    };
    if subject_levels.len() < 2 {
        return Err(single(
            "subject",
            trials.subject_ids[subject_levels[0] as usize].clone(),
        ));
    }
    if layout_levels.len() < 2 {
        return Err(single(
            "layout",
            trials.layout_ids[layout_levels[0] as usize].clone(),
        ));
    }
    if present.len() < 2 {
        return Err(single("condition", present[0].name().to_string()));
    }

    for &i in &kept {
        by_condition[slot(trials.condition[i])].analysed += 1;
    }
    by_condition.retain(|r| r.trials > 0);
    excluded.by_condition = by_condition;
    let participants = participants(trials, &kept, &excluded)?;
    let (n_sessions, sessions) = pooled_sessions(trials, &kept);
    let first = trials.rt_s[kept[0]];
    if kept.iter().all(|&i| trials.rt_s[i] == first) {
        return Err(AnalysisError::ConstantResponse {
            files: files(),
            n: kept.len(),
            value: first,
        });
    }
    let (mode, modes) = if options.by_mode {
        mode_levels(trials, &kept, &subject_levels, files)?
    } else {
        (Vec::new(), Vec::new())
    };
    let covariate = match options.covariate {
        Some(c) => covariate::values(
            trials,
            &kept,
            c,
            options.layout_figures.stimuli_dir.as_deref(),
        )?,
        None => Vec::new(),
    };
    let ds = Dataset {
        covariate,
        subject,
        layout,
        condition,
        y,
        n_subjects: subject_levels.len(),
        n_layouts: layout_levels.len(),
        n_conditions: present.len(),
        n_modes: if modes.len() > 1 { modes.len() } else { 0 },
        mode,
    };

    let conditions = table::condition_table(
        kept.iter().map(|&i| (trials.condition[i], trials.rt_s[i])),
        options.published && are_thesis_five(&read_conditions),
        options.log_rt,
    );
    let layout_ids: Vec<String> = layout_levels
        .iter()
        .map(|&l| trials.layout_ids[l as usize].clone())
        .collect();
    let names: Vec<&str> = present.iter().map(|c| c.name()).collect();
    let model_error = |error| AnalysisError::Model {
        files: files(),
        error,
    };
    let within = model::Projected::new(&ds, model::Absorb::Subject, options.interaction);
    let anova = anova::anova(
        &ds,
        &within,
        options.ss_type,
        options.interaction,
        &layout_ids,
        &names,
    )
    .map_err(model_error)?;
    let mut emm = emmeans::emmeans(&ds, &within, &present).map_err(model_error)?;
    if options.log_rt {
        emm.back_transform();
    }
    let lmm = if options.model == ModelKind::Lmm || options.by_mode || options.covariate.is_some() {
        let mut report = lmm::analyse(
            &ds,
            &present,
            condition_order.emphasis(),
            &modes,
            options.random,
            options.reml,
            options.covariate.map(covariate::Covariate::column),
        )
        .map_err(|error| AnalysisError::Lmm {
            files: files(),
            error,
        })?;
        if options.log_rt {
            report.back_transform();
        }
        Some(report)
    } else {
        None
    };

    Ok(Analysis {
        participants,
        files: trials.files.clone(),
        options: options.clone(),
        response: if options.log_rt { "ln_rt_s" } else { "rt_s" },
        n_trials: trials.len(),
        n_analysed: kept.len(),
        non_trial_rows: trials.non_trial_rows,
        torn_lines: trials.torn_lines.clone(),
        declined_sessions: trials.declined_sessions,
        excluded,
        accuracy,
        n_subjects: ds.n_subjects,
        n_layouts: ds.n_layouts,
        n_sessions,
        sessions,
        conditions,
        anova,
        emmeans: emm.means,
        pairwise: emm.pairs,
        lmm,
        figures: figures::FigureData::new(trials, &kept, options, condition_order),
    })
}

/// The distinct conditions of `conditions`, in `Ord`.
fn distinct_conditions<'a>(conditions: impl IntoIterator<Item = &'a Condition>) -> Vec<Condition> {
    let mut seen: Vec<Condition> = Vec::new();
    for &c in conditions {
        if !seen.contains(&c) {
            seen.push(c);
        }
    }
    seen.sort_unstable();
    seen
}

/// The conditions of the stimulus set the sessions of `trials` used, when
/// every trial file is a session with a sidecar and the set is found and
/// accepted as the per-layout figures find it (`stimuli_dir` for a moved
/// set); `None` otherwise, and the analysis orders the conditions by name
/// (the figures and `--covariate` say why a set was not found).
fn sessions_condition_set(trials: &Trials, stimuli_dir: Option<&Path>) -> Option<ConditionSet> {
    #[derive(serde::Deserialize)]
    struct SessionStimuli {
        stimulus_set: layout_figures::RecordedSet,
    }
    let recorded: Vec<layout_figures::RecordedSet> = trials
        .files
        .iter()
        .map(|file| {
            let (_, sidecar) = cursor::session_files(file)?;
            cursor::read_sidecar::<SessionStimuli>(&sidecar)
                .ok()
                .map(|s| s.stimulus_set)
        })
        .collect::<Option<_>>()?;
    let (_, manifest) = layout_figures::find_stimulus_set(&recorded, stimuli_dir)
        .ok()?
        .ok()?;
    Some(manifest.condition_set())
}

/// Per kept trial the mode level of its subject, and the level names, in
/// [`SessionMode::ALL`] order.
fn mode_levels(
    trials: &Trials,
    kept: &[usize],
    subject_levels: &[u32],
    files: impl Fn() -> String,
) -> Result<(Vec<u32>, Vec<String>), AnalysisError> {
    let unknown: Vec<&String> = subject_levels
        .iter()
        .filter(|&&s| trials.mode_of(s as usize).is_none())
        .map(|&s| &trials.subject_ids[s as usize])
        .collect();
    if let Some(first) = unknown.first() {
        return Err(AnalysisError::ModeUnknown {
            files: files(),
            n: unknown.len(),
            first: (*first).clone(),
        });
    }
    let present: Vec<SessionMode> = SessionMode::ALL
        .into_iter()
        .filter(|m| {
            subject_levels
                .iter()
                .any(|&s| trials.mode_of(s as usize) == Some(*m))
        })
        .collect();
    if present.len() < 2 {
        return Err(AnalysisError::SingleLevel {
            files: files(),
            factor: "mode",
            level: present[0].to_string(),
            n: kept.len(),
        });
    }
    let level = kept
        .iter()
        .map(|&i| {
            let m = trials.mode_of(trials.subject[i] as usize).expect("checked");
            present.iter().position(|&p| p == m).expect("present") as u32
        })
        .collect();
    Ok((level, present.iter().map(|m| m.to_string()).collect()))
}

/// The participants paragraph's numbers: the analysed subjects (per mode,
/// with the values their sidecars record), the declined sessions, the
/// online participants screened out in the folders read, and the subjects
/// read but not analysed.
fn participants(
    trials: &Trials,
    kept: &[usize],
    excluded: &Excluded,
) -> Result<sample::Participants, sample::RegistryError> {
    let n = trials.subject_ids.len();
    let mut analysed = vec![false; n];
    let mut record: Vec<Option<&sample::SessionRecord>> = vec![None; n];
    let mut modes: Vec<sample::ModeCount> = SessionMode::ALL
        .iter()
        .map(|m| m.name())
        .chain(["unknown"])
        .map(|mode| sample::ModeCount {
            mode: mode.to_string(),
            subjects: 0,
            sessions: 0,
            trials: 0,
        })
        .collect();
    let mode_slot = |s: usize| {
        trials.mode_of(s).map_or(SessionMode::ALL.len(), |m| {
            SessionMode::ALL
                .iter()
                .position(|&k| k == m)
                .expect("a mode")
        })
    };
    let mut sessions: Vec<(u32, u64)> = Vec::new();
    for &i in kept {
        let s = trials.subject[i] as usize;
        if !std::mem::replace(&mut analysed[s], true) {
            modes[mode_slot(s)].subjects += 1;
        }
        modes[mode_slot(s)].trials += 1;
        let file = trials.source[i].file;
        sessions.push((
            trials.subject[i],
            trials
                .session_of(i)
                .map_or_else(|| (1 << 32) | u64::from(file), u64::from),
        ));
        if let Some(Some(r)) = trials.records.get(file as usize) {
            if record[s].is_none_or(|old| old.participant.is_empty()) {
                record[s] = Some(r);
            }
        }
    }
    sessions.sort_unstable();
    sessions.dedup();
    for &(s, _) in &sessions {
        modes[mode_slot(s as usize)].sessions += 1;
    }
    let subjects: Vec<Option<&sample::SessionRecord>> =
        (0..n).filter(|&s| analysed[s]).map(|s| record[s]).collect();
    let (numbers, choices) = sample::summarise_fields(&subjects);
    let mut excluded_subjects: Vec<sample::ExcludedSubject> = excluded
        .min_accuracy_subjects
        .iter()
        .map(|a| sample::ExcludedSubject {
            subject: a.subject.clone(),
            reason: format!("hit rate {} of {} below --min-accuracy", a.hits, a.trials),
        })
        .collect();
    for (id, _) in trials
        .subject_ids
        .iter()
        .zip(&analysed)
        .filter(|(_, &a)| !a)
    {
        if !excluded_subjects.iter().any(|e| &e.subject == id) {
            excluded_subjects.push(sample::ExcludedSubject {
                subject: id.clone(),
                reason: "no trial left after the trial exclusions".into(),
            });
        }
    }
    let mut screened_out = Vec::new();
    for folder in &trials.folders {
        for (subject, reason) in sample::screened_out(folder)? {
            screened_out.push(sample::ExcludedSubject { subject, reason });
        }
    }
    let mut p = sample::Participants {
        n_analysed: subjects.len(),
        declined: trials.declined_sessions,
        screened_out,
        excluded: excluded_subjects,
        without_sidecar: modes[SessionMode::ALL.len()].subjects,
        modes,
        numbers,
        choices,
        text: String::new(),
    };
    p.modes.retain(|m| m.subjects > 0);
    p.text = sample::paragraph(&p);
    Ok(p)
}

/// Refuses a search-time limit, `--trim-sd` or `--min-accuracy` outside
/// its range (the command line's parser reads the same ranges, so it
/// refuses them first with the same words).
fn check_ranges(options: &Options) -> Result<(), AnalysisError> {
    use exclusions::{HIT_RATE_RANGE, RT_S_RANGE, TRIM_SD_RANGE};
    let checks = [
        (&RT_S_RANGE, "--max-rt", options.max_rt_s),
        (&RT_S_RANGE, "--min-rt", options.min_rt_s),
        (&TRIM_SD_RANGE, "--trim-sd", options.trim_sd),
        (&HIT_RATE_RANGE, "--min-accuracy", options.min_accuracy),
    ];
    for (range, option, value) in checks {
        if let Some(value) = value {
            range.check(option, value)?;
        }
    }
    Ok(())
}

/// The number of distinct (subject, session) pairs among `kept` (a trial
/// without a session column in its file belongs to its file's session) and
/// the session labels among them.
fn pooled_sessions(trials: &Trials, kept: &[usize]) -> (usize, Vec<String>) {
    let mut pairs: Vec<(u32, u64)> = kept
        .iter()
        .map(|&i| {
            let session = trials
                .session_of(i)
                .map_or_else(|| (1 << 32) | u64::from(trials.source[i].file), u64::from);
            (trials.subject[i], session)
        })
        .collect();
    pairs.sort_unstable();
    pairs.dedup();
    let mut seen = vec![false; trials.session_ids.len()];
    let mut labels = Vec::new();
    for &i in kept {
        if let Some(s) = trials.session_of(i) {
            if !std::mem::replace(&mut seen[s as usize], true) {
                labels.push(trials.session_ids[s as usize].clone());
            }
        }
    }
    (pairs.len(), labels)
}

/// The experiment a data path belongs to: `<name>` in
/// `experiments/<name>/data[/...]`.
#[must_use]
pub fn experiment_of(path: &Path) -> Option<String> {
    let parts: Vec<&std::ffi::OsStr> = path.iter().collect();
    parts.windows(3).rev().find_map(|w| {
        (w[0] == "experiments" && w[2] == "data").then(|| w[1].to_string_lossy().into_owned())
    })
}

/// The default output folder for data at `paths`: `analysis/<experiment>/`,
/// the experiment taken from the first path (or its file or folder name
/// when it is not inside `experiments/<name>/data`).
#[must_use]
pub fn default_out_dir(paths: &[PathBuf]) -> PathBuf {
    let name = paths
        .first()
        .and_then(|p| {
            experiment_of(p).or_else(|| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
        })
        .unwrap_or_else(|| DEFAULT_EXPERIMENT.to_string());
    Path::new("analysis").join(name)
}

/// Reads the trials at `paths`, analyses them, and writes every output
/// file into `out_dir` (all or none).
///
/// # Errors
/// Any [`AnalysisError`]; nothing is written unless everything succeeded.
pub fn run(
    paths: &[PathBuf],
    options: &Options,
    out_dir: &Path,
) -> Result<Analysis, AnalysisError> {
    let trials = Trials::read_with(paths, &options.read)?;
    let analysis = analyze(&trials, options)?;
    report::write_all(&analysis, out_dir)?;
    Ok(analysis)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn experiment_is_found_in_session_paths() {
        let p = Path::new("experiments/texture-search/data/sub-01_ses-1.csv");
        assert_eq!(experiment_of(p).as_deref(), Some("texture-search"));
        assert_eq!(
            experiment_of(Path::new("/x/experiments/pilot/data")).as_deref(),
            Some("pilot")
        );
        assert_eq!(experiment_of(Path::new("elsewhere/trials.csv")), None);
        assert_eq!(
            default_out_dir(&[p.to_path_buf()]),
            Path::new("analysis/texture-search")
        );
        assert_eq!(
            default_out_dir(&["elsewhere/trials.csv".into()]),
            Path::new("analysis/trials")
        );
    }
}
