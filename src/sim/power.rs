//! `texsearch power`: Monte-Carlo power and size of the condition test.
//!
//! For each number of subjects N, `runs` experiments are simulated in memory
//! ([`super::memory`]) with the chosen observer, each analysed exactly as
//! `texsearch analyze` would ([`crate::analysis::analyze`]); the power is
//! the fraction of experiments whose condition effect has p < α, with its
//! Monte-Carlo standard error √(p̂(1 − p̂)/runs). Experiment `r` of size N
//! is simulation run `N · 2³² + r` of the seed: every experiment has its own
//! layout effects and subjects, and the result does not depend on the
//! order in which the parallel workers finish.
//!
//! Beside each power stands the test's *size*: the same experiments run
//! again under the null observer ([`null_params`]: the same parameters with
//! every condition mean equal) and analysed by the same test, and the
//! fraction rejected at α. A test whose size is above α rejects too often
//! when there is nothing to find, and its power is flattered by as much;
//! under the default observer (subject × condition SD 0.10) the ANOVA and
//! the mixed model with random intercepts are such tests
//! (docs/pilot.md, "Size"). The null experiment `r` uses the same
//! simulation run as experiment `r`, so it has the same subjects, layout
//! effects and trial noise, and differs only in the condition means.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use rayon::prelude::*;
use serde::Serialize;

use super::memory::{schedules, simulate};
use super::observer::{Observer, ObserverKind, ObserverParams};
use super::{random, subject_ids, SimError};
use crate::analysis::model::Term;
use crate::analysis::plot::{draw_legend, frame_style, plot_error, render_png, render_svg};
use crate::analysis::{self, AnalysisError, ModelKind};
use crate::condition::Condition;
use crate::experiment::definition::{Experiment, StimulusSet, TrialSettings};
use crate::experiment::schedule::Schedule;
use crate::provenance::software_version;

pub use crate::analysis::ALPHA;

/// What to simulate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PowerOptions {
    /// The observer model and its parameters.
    pub params: ObserverParams,
    /// The numbers of subjects to try.
    pub sizes: Vec<usize>,
    /// Simulated experiments per size.
    pub runs: usize,
    /// The simulation seed.
    pub seed: u64,
    /// Significance level of the condition effect.
    pub alpha: f64,
    /// How each simulated experiment is analysed.
    pub analysis: analysis::Options,
}

/// The power and size at one number of subjects.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PowerRow {
    /// Number of subjects.
    pub subjects: usize,
    /// Simulated experiments (and as many null experiments).
    pub runs: usize,
    /// Experiments with p < α for condition.
    pub significant: usize,
    /// `significant / runs`.
    pub power: f64,
    /// Monte-Carlo standard error of `power`.
    pub mc_se: f64,
    /// Median p value of the condition effect.
    pub median_p: f64,
    /// Null experiments (every condition mean equal) with p < α.
    pub null_significant: usize,
    /// `null_significant / runs`: the test's type I error rate at α.
    pub size: f64,
    /// Monte-Carlo standard error of `size`, √(size(1 − size)/runs).
    pub size_mc_se: f64,
}

/// A finished power analysis: what `power.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct PowerResult {
    /// Program and version.
    pub software: String,
    /// The experiment file.
    pub experiment: PathBuf,
    /// How the random streams derive from the seed.
    pub derivation: &'static str,
    /// The settings.
    pub options: PowerOptions,
    /// The observer the sizes are simulated with ([`null_params`]).
    pub null_params: ObserverParams,
    /// The test, as the table's title names it ([`test_name`]).
    pub test: String,
    /// One row per size, in the order asked.
    pub rows: Vec<PowerRow>,
}

/// The most subjects of one simulated experiment (its design matrix grows
/// with the number of subjects).
pub const MAX_SUBJECTS: usize = 10_000;
/// The most numbers of subjects one power analysis tries.
pub const MAX_SIZES: usize = 100;
/// The most simulated experiments per number of subjects.
pub const MAX_RUNS: usize = 1_000_000;
/// Simulated experiments per number of subjects unless told: enough for a
/// power's 95% interval to be within about ±3 percentage points.
pub const DEFAULT_RUNS: usize = 1000;

/// The numbers of subjects tried (`--subjects 10,21,40`): by default about
/// half, once and twice the 21 subjects of Su (2005).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SubjectCounts(pub Vec<usize>);

impl Default for SubjectCounts {
    fn default() -> Self {
        SubjectCounts(vec![10, 21, 40])
    }
}

impl std::fmt::Display for SubjectCounts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let counts: Vec<String> = self.0.iter().map(usize::to_string).collect();
        f.write_str(&counts.join(","))
    }
}

impl std::str::FromStr for SubjectCounts {
    type Err = std::num::ParseIntError;

    /// Comma-separated whole numbers.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        s.split(',')
            .map(|n| n.trim().parse())
            .collect::<Result<_, _>>()
            .map(SubjectCounts)
    }
}

/// The null hypothesis of `params` on `stimuli`: the same observer with
/// every condition mean equal. The thesis model's means of the set's
/// conditions become their average (a condition whose mean is interpolated
/// counts with its mean over the layouts), given to every condition of the
/// set, so the experiment's expected search time stays as it was; the
/// saliency model's slope becomes 0, so every image's mean is
/// `saliency_base_s`. Everything else (subject, subject × condition, layout
/// and trial variability, misclicks) is kept: the size is that of the same
/// test on the same kind of data.
///
/// # Errors
/// What [`Observer::new`] refuses for `params` on `stimuli`.
pub fn null_params(
    params: &ObserverParams,
    stimuli: &StimulusSet,
) -> Result<ObserverParams, SimError> {
    let mut null = params.clone();
    match params.kind {
        ObserverKind::Thesis => {
            let observer =
                Observer::new(params.clone(), &stimuli.layouts, &stimuli.manifest, 0, 0)?;
            let conditions = observer.conditions().to_vec();
            let means: Vec<f64> = conditions
                .iter()
                .map(|&c| match params.means_s.get(c) {
                    Some(m) => m,
                    None => {
                        let per_layout: Vec<f64> = stimuli
                            .layouts
                            .iter()
                            .filter_map(|l| observer.mean_s(l, c))
                            .collect();
                        per_layout.iter().sum::<f64>() / per_layout.len().max(1) as f64
                    }
                })
                .collect();
            let average = means.iter().sum::<f64>() / means.len() as f64;
            for c in Condition::THESIS.into_iter().chain(conditions) {
                null.means_s.set(c, average);
            }
        }
        ObserverKind::Saliency => null.saliency_slope_per_log_power = 0.0,
    }
    Ok(null)
}

/// The test whose power and size are estimated, in words: the ANOVA's F of
/// condition, or the mixed model's Satterthwaite F with its random part.
#[must_use]
pub fn test_name(analysis: &analysis::Options) -> String {
    match analysis.model {
        ModelKind::Anova => "ANOVA F".to_string(),
        ModelKind::Lmm => format!(
            "LMM Satterthwaite F, {} {}",
            if analysis.reml { "REML" } else { "ML" },
            analysis.random.formula()
        ),
    }
}

/// A proportion of `runs` and its Monte-Carlo standard error.
fn proportion(count: usize, runs: usize) -> (f64, f64) {
    let p = count as f64 / runs as f64;
    (p, (p * (1.0 - p) / runs as f64).sqrt())
}

/// The condition test's p value of one simulated experiment.
fn condition_p(
    params: &ObserverParams,
    stimuli: &StimulusSet,
    settings: &TrialSettings,
    schedules: &[Schedule],
    seed: u64,
    run: u64,
    analysis: &analysis::Options,
) -> Result<f64, SimError> {
    let observer = Observer::new(
        params.clone(),
        &stimuli.layouts,
        &stimuli.manifest,
        seed,
        run,
    )?;
    let trials = simulate(&observer, settings, schedules);
    let result = analysis::analyze(&trials, analysis)?;
    // With the mixed model, its Satterthwaite F test of condition.
    match &result.lmm {
        Some(m) => Ok(m.condition_test.p_satterthwaite),
        None => result
            .anova
            .term(Term::Condition)
            .map(|t| t.p)
            .ok_or_else(|| SimError::Invalid("the analysis has no condition term".into())),
    }
}

/// Simulates and analyses `options.runs` experiments, and as many under
/// [`null_params`], for every size in `options.sizes`, in parallel;
/// `progress` is called once per finished pair of experiments (from any
/// thread).
///
/// # Errors
/// [`SimError::Invalid`] for no sizes, a size below 2 or above
/// [`MAX_SUBJECTS`], no runs or more than [`MAX_RUNS`], more than
/// [`MAX_SIZES`] sizes; the first
/// failing simulation or analysis otherwise.
pub fn power(
    experiment: &Experiment,
    stimuli: &StimulusSet,
    options: &PowerOptions,
    progress: &(dyn Fn() + Sync),
) -> Result<PowerResult, SimError> {
    if options.sizes.is_empty() || options.runs == 0 {
        return Err(SimError::Invalid(
            "give at least one number of subjects and one run".into(),
        ));
    }
    if let Some(n) = options.sizes.iter().find(|&&n| n < 2) {
        return Err(SimError::Invalid(format!(
            "--subjects {n}: the ANOVA needs at least 2 subjects"
        )));
    }
    if let Some(n) = options.sizes.iter().find(|&&n| n > MAX_SUBJECTS) {
        return Err(SimError::Invalid(format!(
            "--subjects {n}: at most {MAX_SUBJECTS} subjects per simulated experiment"
        )));
    }
    if options.sizes.len() > MAX_SIZES || options.runs > MAX_RUNS {
        return Err(SimError::Invalid(format!(
            "{} sizes of {} runs: at most {MAX_SIZES} sizes and {MAX_RUNS} runs each",
            options.sizes.len(),
            options.runs
        )));
    }
    if !(options.alpha > 0.0 && options.alpha < 1.0) {
        return Err(SimError::Invalid(format!(
            "--alpha {}: expected a level between 0 and 1",
            options.alpha
        )));
    }
    // Parameters are checked once, before the workers start.
    Observer::new(
        options.params.clone(),
        &stimuli.layouts,
        &stimuli.manifest,
        options.seed,
        0,
    )?;
    let max = *options.sizes.iter().max().expect("non-empty");
    let conditions = stimuli.manifest.condition_set().conditions();
    let all = schedules(experiment, &stimuli.layouts, &conditions, &subject_ids(max))?;
    let settings = &experiment.definition.trial;
    let null = null_params(&options.params, stimuli)?;
    let tasks: Vec<(usize, usize)> = (0..options.sizes.len())
        .flat_map(|k| (0..options.runs).map(move |r| (k, r)))
        .collect();
    let p_values = tasks
        .par_iter()
        .map(|&(k, r)| -> Result<(f64, f64), SimError> {
            let n = options.sizes[k];
            let run = ((n as u64) << 32) | r as u64;
            let p = |params: &ObserverParams| {
                condition_p(
                    params,
                    stimuli,
                    settings,
                    &all[..n],
                    options.seed,
                    run,
                    &options.analysis,
                )
            };
            let pair = (p(&options.params)?, p(&null)?);
            progress();
            Ok(pair)
        })
        .collect::<Result<Vec<(f64, f64)>, SimError>>()?;
    let rows = options
        .sizes
        .iter()
        .enumerate()
        .map(|(k, &subjects)| {
            let pairs = &p_values[k * options.runs..(k + 1) * options.runs];
            let mut ps: Vec<f64> = pairs.iter().map(|pair| pair.0).collect();
            let significant = ps.iter().filter(|&&p| p < options.alpha).count();
            let null_significant = pairs.iter().filter(|pair| pair.1 < options.alpha).count();
            let runs = options.runs;
            let (power, mc_se) = proportion(significant, runs);
            let (size, size_mc_se) = proportion(null_significant, runs);
            ps.sort_by(f64::total_cmp);
            let median_p = if runs % 2 == 1 {
                ps[runs / 2]
            } else {
                (ps[runs / 2 - 1] + ps[runs / 2]) / 2.0
            };
            PowerRow {
                subjects,
                runs,
                significant,
                power,
                mc_se,
                median_p,
                null_significant,
                size,
                size_mc_se,
            }
        })
        .collect();
    Ok(PowerResult {
        software: software_version(),
        experiment: experiment.path.clone(),
        derivation: random::DERIVATION,
        options: options.clone(),
        null_params: null,
        test: test_name(&options.analysis),
        rows,
    })
}

/// The table as the terminal shows it: the power and, beside it, the
/// size of the same test.
#[must_use]
pub fn terminal(result: &PowerResult) -> String {
    let o = &result.options;
    let mut s = format!(
        "Power and size of the condition test (p < {}): {}; {} observer, {} simulated experiments per number of subjects, seed {}\n\
         size: the same test on as many experiments with every condition mean equal\n\n",
        o.alpha, result.test, o.params.kind, o.runs, o.seed
    );
    s += &format!(
        "{:>8}  {:>7}  {:>8}  {:>11}  {:>8}  {:>6}  {:>8}  {:>11}\n",
        "subjects", "power", "MC SE", "significant", "median p", "size", "MC SE", "significant"
    );
    for r in &result.rows {
        s += &format!(
            "{:>8}  {:>7.3}  {:>8.3}  {:>11}  {:>8.4}  {:>6.3}  {:>8.3}  {:>11}\n",
            r.subjects,
            r.power,
            r.mc_se,
            format!("{}/{}", r.significant, r.runs),
            r.median_p,
            r.size,
            r.size_mc_se,
            format!("{}/{}", r.null_significant, r.runs),
        );
    }
    s
}

/// The table as CSV.
#[must_use]
pub fn csv(result: &PowerResult) -> String {
    let mut s = String::from(
        "subjects,runs,significant,power,mc_se,median_p,null_significant,size,size_mc_se\n",
    );
    for r in &result.rows {
        s += &format!(
            "{},{},{},{},{},{},{},{},{}\n",
            r.subjects,
            r.runs,
            r.significant,
            r.power,
            r.mc_se,
            r.median_p,
            r.null_significant,
            r.size,
            r.size_mc_se
        );
    }
    s
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    result: &PowerResult,
    scale: f64,
) -> Result<(), AnalysisError> {
    let px = |v: f64| (v * scale).round() as u32;
    let rows = &result.rows;
    let lo = rows.iter().map(|r| r.subjects).min().unwrap_or(0) as f64;
    let hi = rows.iter().map(|r| r.subjects).max().unwrap_or(1) as f64;
    let pad = ((hi - lo) * 0.08).max(1.0);
    root.fill(&WHITE).map_err(plot_error)?;
    let mut chart = ChartBuilder::on(root)
        .margin(px(16.0))
        .margin_right(px(24.0))
        .x_label_area_size(px(56.0))
        .y_label_area_size(px(72.0))
        .build_cartesian_2d((lo - pad)..(hi + pad), 0.0..1.0)
        .map_err(plot_error)?;
    let frame = frame_style(scale);
    chart
        .configure_mesh()
        .light_line_style(TRANSPARENT)
        .bold_line_style(frame.grid)
        .axis_style(frame.axis)
        .y_labels(6)
        .y_label_formatter(&|v| format!("{v:.1}"))
        .x_label_formatter(&|v| format!("{v:.0}"))
        .label_style(frame.label)
        .axis_desc_style(frame.axis_desc)
        .x_desc("Subjects")
        .y_desc(format!(
            "Rejection rate (p < {}): power, size",
            result.options.alpha
        ))
        .draw()
        .map_err(plot_error)?;
    let grey = RGBColor(150, 150, 150).stroke_width(px(1.0).max(1));
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(lo - pad, 0.8), (hi + pad, 0.8)],
            grey,
        )))
        .map_err(plot_error)?
        .label("power 0.8")
        .legend(move |(x, y)| PathElement::new(vec![(x - 10, y), (x + 10, y)], grey));
    let alpha = result.options.alpha;
    let red = RGBColor(200, 60, 40);
    let thin_red = red.stroke_width(px(1.0).max(1));
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(lo - pad, alpha), (hi + pad, alpha)],
            thin_red,
        )))
        .map_err(plot_error)?
        .label(format!("α = {alpha}"))
        .legend(move |(x, y)| PathElement::new(vec![(x - 10, y), (x + 10, y)], thin_red));
    let ink = BLACK.stroke_width(px(2.0).max(1));
    let red_ink = red.stroke_width(px(2.0).max(1));
    let cap = pad * 0.25;
    for r in rows {
        let x = r.subjects as f64;
        for (p, se, style) in [(r.power, r.mc_se, ink), (r.size, r.size_mc_se, red_ink)] {
            let (l, h) = ((p - 1.96 * se).max(0.0), (p + 1.96 * se).min(1.0));
            chart
                .draw_series([
                    PathElement::new(vec![(x, l), (x, h)], style),
                    PathElement::new(vec![(x - cap, l), (x + cap, l)], style),
                    PathElement::new(vec![(x - cap, h), (x + cap, h)], style),
                ])
                .map_err(plot_error)?;
        }
    }
    let mut points: Vec<(f64, f64)> = rows.iter().map(|r| (r.subjects as f64, r.power)).collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    chart
        .draw_series(LineSeries::new(points.clone(), ink))
        .map_err(plot_error)?;
    chart
        .draw_series(
            points
                .iter()
                .map(|&p| Circle::new(p, px(5.5), BLACK.filled())),
        )
        .map_err(plot_error)?
        .label(format!(
            "{} observer, {} runs: power ± 95% MC interval",
            result.options.params.kind, result.options.runs
        ))
        .legend(move |(x, y)| Circle::new((x, y), px(5.5), BLACK.filled()));
    let half = px(4.5) as i32;
    chart
        .draw_series(rows.iter().map(|r| {
            EmptyElement::at((r.subjects as f64, r.size))
                + Rectangle::new([(-half, -half), (half, half)], red.filled())
        }))
        .map_err(plot_error)?
        .label("size (every condition mean equal) ± 95% MC interval")
        .legend(move |(x, y)| {
            Rectangle::new([(x - half, y - half), (x + half, y + half)], red.filled())
        });
    draw_legend(&mut chart, SeriesLabelPosition::LowerRight, scale)?;
    root.present().map_err(plot_error)?;
    Ok(())
}

/// The power curve as PNG bytes.
///
/// # Errors
/// [`AnalysisError::Plot`] if drawing or encoding fails.
pub fn png(result: &PowerResult) -> Result<Vec<u8>, AnalysisError> {
    render_png(|root, scale| draw(root, result, scale))
}

/// The power curve as an SVG document.
///
/// # Errors
/// [`AnalysisError::Plot`] if drawing fails.
pub fn svg(result: &PowerResult) -> Result<String, AnalysisError> {
    render_svg(|root, scale| draw(root, result, scale))
}

/// The default output folder of a power analysis of `experiment` with
/// `options`: `analysis/<experiment>/power-<observer>-seed-<S>/`, beside the
/// experiment's `analyze` report and pilot reports, so that everything made
/// from one experiment lies in one folder.
#[must_use]
pub fn default_out_dir(experiment: &Experiment, options: &PowerOptions) -> PathBuf {
    Path::new("analysis")
        .join(&experiment.definition.name)
        .join(format!(
            "power-{}-seed-{}",
            options.params.kind, options.seed
        ))
}

/// Writes `power.csv`, `power.json`, `power.png` and `power.svg` into
/// `out_dir` all together through [`crate::atomic::write_files`] (a failure
/// leaves the old files and no temporary). Returns the files.
///
/// # Errors
/// [`SimError::Io`] or a plot error.
pub fn write_all(result: &PowerResult, out_dir: &Path) -> Result<Vec<PathBuf>, SimError> {
    let json = serde_json::to_string_pretty(result).expect("serialisable") + "\n";
    let files: Vec<(&str, Vec<u8>)> = vec![
        ("power.csv", csv(result).into_bytes()),
        ("power.json", json.into_bytes()),
        ("power.png", png(result)?),
        ("power.svg", svg(result)?.into_bytes()),
    ];
    let refs: Vec<(&str, &[u8])> = files.iter().map(|(n, b)| (*n, b.as_slice())).collect();
    crate::atomic::write_files(out_dir, &refs).map_err(|e| SimError::Io {
        path: e.path.clone(),
        source: e.error,
    })
}
