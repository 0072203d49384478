//! The figures beside the condition plot, and the data they need: the
//! within-subject confidence intervals (Cousineau–Morey) the condition plot
//! draws on request, the search-time distribution figure (an ECDF per
//! condition, `distribution.png`/`.svg`), and, through [`super::cursor`],
//! the scan paths and dwell heat maps drawn from the sessions' cursor
//! files.
//!
//! The science is in small pure functions ([`cousineau_morey`], [`ecdf`],
//! [`axis_limit`]); [`FigureData`] is what [`super::analyze`] keeps for the
//! figures, and [`render`] turns an [`Analysis`] into the figure files and
//! the report's "Figures" section, without writing anything.
//!
//! ```
//! use texsearch::analysis::figures::{cousineau_morey, ecdf};
//! // Two subjects, two conditions: subject means removed, grand mean added.
//! let ci = cousineau_morey(&[vec![1.0, 2.0], vec![3.0, 5.0]]);
//! assert_eq!(ci[0].0, 2.0);
//! assert_eq!(ecdf(&[3.0, 1.0, 2.0, 2.0]), vec![(1.0, 0.25), (2.0, 0.75), (3.0, 1.0)]);
//! ```

use std::fmt::Write as _;
use std::str::FromStr;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::data::Trials;
use super::emmeans::t_975;
use super::order::ConditionOrder;
use super::plot::{draw_legend, plot_error, render_png, render_svg};
use super::{cursor, Analysis, AnalysisError, Options};
use crate::condition::Condition;

/// Which 95% confidence interval the condition plot draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CiKind {
    /// The interval of each condition's mean over its pooled trials (the
    /// table's 95% CI column): it includes the differences between
    /// subjects.
    #[default]
    Between,
    /// Cousineau–Morey within-subject intervals: subject differences
    /// removed, for comparing conditions within subjects.
    Within,
}

impl CiKind {
    /// `between` or `within`, as the command line spells it.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            CiKind::Between => "between",
            CiKind::Within => "within",
        }
    }
}

impl FromStr for CiKind {
    type Err = String;

    fn from_str(s: &str) -> Result<CiKind, String> {
        match s {
            "between" => Ok(CiKind::Between),
            "within" => Ok(CiKind::Within),
            _ => Err(format!("expected between or within, got {s:?}")),
        }
    }
}

/// Cousineau (2005) normalisation with Morey (2008)'s correction, for
/// `means[s][j]`, the mean of subject `s` in condition `j` (every subject
/// has every one of the J conditions). Returns, per condition, the mean
/// over subjects and the half-width of its 95% within-subject interval:
/// `t(.975, n − 1) · sqrt(J / (J − 1)) · sd_j / sqrt(n)`, with `sd_j` the
/// sample SD over subjects of `means[s][j] − mean_s + grand mean`. The
/// half-width is NaN with fewer than two subjects or conditions.
#[must_use]
pub fn cousineau_morey(means: &[Vec<f64>]) -> Vec<(f64, f64)> {
    let n = means.len();
    let j = means.first().map_or(0, Vec::len);
    if n == 0 || j == 0 {
        return Vec::new();
    }
    let subject_mean: Vec<f64> = means
        .iter()
        .map(|row| row.iter().sum::<f64>() / j as f64)
        .collect();
    let grand = subject_mean.iter().sum::<f64>() / n as f64;
    let morey = (j as f64 / (j as f64 - 1.0)).sqrt();
    let t = t_975(n as f64 - 1.0);
    (0..j)
        .map(|c| {
            let z: Vec<f64> = means
                .iter()
                .zip(&subject_mean)
                .map(|(row, m)| row[c] - m + grand)
                .collect();
            let centre = z.iter().sum::<f64>() / n as f64;
            if n < 2 || j < 2 {
                return (centre, f64::NAN);
            }
            let var = z.iter().map(|v| (v - centre).powi(2)).sum::<f64>() / (n as f64 - 1.0);
            (centre, t * morey * (var / n as f64).sqrt())
        })
        .collect()
}

/// The empirical cumulative distribution of `values`: each distinct value
/// in increasing order with the proportion of values at or below it. NaNs
/// are left out.
#[must_use]
pub fn ecdf(values: &[f64]) -> Vec<(f64, f64)> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
    v.sort_by(f64::total_cmp);
    let n = v.len() as f64;
    let mut out: Vec<(f64, f64)> = Vec::new();
    for (i, &x) in v.iter().enumerate() {
        let p = (i + 1) as f64 / n;
        match out.last_mut() {
            Some(last) if last.0 == x => last.1 = p,
            _ => out.push((x, p)),
        }
    }
    out
}

/// The right end of a search-time axis for `values` (finite, ≥ 0): their
/// maximum, unless it lies beyond Tukey's far-out fence (Q3 + 3 IQR,
/// quartiles by R's type 7), where the largest value within the fence is
/// used, so one absurd value cannot squeeze every other one against the
/// left edge. Always positive (1 when there is nothing to show).
#[must_use]
pub fn axis_limit(values: &[f64]) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return 1.0;
    }
    v.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let h = (v.len() - 1) as f64 * p;
        let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
        v[lo] + (h - h.floor()) * (v[hi] - v[lo])
    };
    let (q1, q3) = (q(0.25), q(0.75));
    let fence = q3 + 3.0 * (q3 - q1);
    let max = v[v.len() - 1];
    let limit = if max <= fence {
        max
    } else {
        v.iter()
            .copied()
            .filter(|&x| x <= fence)
            .fold(f64::MIN, f64::max)
    };
    if limit > 0.0 {
        limit
    } else {
        1.0
    }
}

/// One condition's within-subject interval, as the plot and report.json
/// give it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WithinCi {
    /// The condition.
    pub condition: Condition,
    /// Mean over subjects of the subjects' mean search times, s.
    pub mean_s: f64,
    /// 95% Cousineau–Morey interval, s; absent with fewer than two subjects.
    pub ci95_s: Option<[f64; 2]>,
}

/// A trial the figures may draw a cursor path for.
#[derive(Debug, Clone, PartialEq)]
pub struct CursorTrial {
    /// Index into [`Analysis::files`]: the CSV the trial was read from.
    pub file: u32,
    /// The CSV's `trial` value, which the cursor file's rows carry.
    pub trial: String,
    /// Subject id.
    pub subject: String,
    /// Layout id.
    pub layout: String,
    /// Condition.
    pub condition: Condition,
    /// Search time, s (the click ends the path).
    pub rt_s: f64,
}

/// What [`super::analyze`] keeps for the figures.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct FigureData {
    /// The interval the condition plot draws.
    pub ci: CiKind,
    /// Subjects entering the within-subject intervals (those with every
    /// analysed condition); 0 unless `ci` is `within`.
    #[serde(skip_serializing_if = "is_zero")]
    pub within_ci_subjects: usize,
    /// The within-subject intervals, in the table's condition order; empty
    /// unless `ci` is `within`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub within_ci: Vec<WithinCi>,
    /// The analysed search times by condition, s, in the analysis's level
    /// order (conditions without trials left out).
    #[serde(skip)]
    pub rt_s: Vec<(Condition, Vec<f64>)>,
    /// The analysed conditions' order and colours.
    #[serde(skip)]
    pub order: ConditionOrder,
    /// The analysed trials from files with a `trial` column.
    #[serde(skip)]
    pub cursor_trials: Vec<CursorTrial>,
}

#[allow(clippy::trivially_copy_pass_by_ref)]
fn is_zero(n: &usize) -> bool {
    *n == 0
}

impl FigureData {
    /// Collects the figures' data from the analysed trials `kept` of
    /// `trials` (search times in seconds, whatever `--log-rt` says, as the
    /// table and the condition plot), the conditions in `order`.
    #[must_use]
    pub fn new(
        trials: &Trials,
        kept: &[usize],
        options: &Options,
        order: ConditionOrder,
    ) -> FigureData {
        let mut rt_s: Vec<(Condition, Vec<f64>)> = Vec::new();
        for &c in order.levels() {
            let v: Vec<f64> = kept
                .iter()
                .filter(|&&i| trials.condition[i] == c)
                .map(|&i| trials.rt_s[i])
                .collect();
            if !v.is_empty() {
                rt_s.push((c, v));
            }
        }
        // Only session files can have cursor files beside them; other
        // trials (other tools', the simulator's in memory) cost nothing.
        let session_like: Vec<bool> = trials
            .files
            .iter()
            .map(|f| cursor::session_files(f).is_some())
            .collect();
        let cursor_trials = kept
            .iter()
            .filter_map(|&i| {
                if !session_like
                    .get(trials.source.get(i)?.file as usize)
                    .copied()
                    .unwrap_or(false)
                {
                    return None;
                }
                let t = trials.trial_of(i)?;
                Some(CursorTrial {
                    file: trials.source[i].file,
                    trial: trials.trial_ids[t as usize].clone(),
                    subject: trials.subject_ids[trials.subject[i] as usize].clone(),
                    layout: trials.layout_ids[trials.layout[i] as usize].clone(),
                    condition: trials.condition[i],
                    rt_s: trials.rt_s[i],
                })
            })
            .collect();
        let (within_ci_subjects, within_ci) = if options.ci == CiKind::Within {
            within_intervals(trials, kept, &rt_s)
        } else {
            (0, Vec::new())
        };
        FigureData {
            ci: options.ci,
            within_ci_subjects,
            within_ci,
            rt_s,
            order,
            cursor_trials,
        }
    }
}

/// Per-subject condition means of the kept trials, for the subjects with
/// every condition of `present`, then [`cousineau_morey`].
fn within_intervals(
    trials: &Trials,
    kept: &[usize],
    present: &[(Condition, Vec<f64>)],
) -> (usize, Vec<WithinCi>) {
    let j = present.len();
    let mut sum = vec![vec![0.0f64; j]; trials.subject_ids.len()];
    let mut count = vec![vec![0usize; j]; trials.subject_ids.len()];
    for &i in kept {
        let c = present
            .iter()
            .position(|(c, _)| *c == trials.condition[i])
            .expect("present holds every kept condition");
        let s = trials.subject[i] as usize;
        sum[s][c] += trials.rt_s[i];
        count[s][c] += 1;
    }
    let means: Vec<Vec<f64>> = sum
        .iter()
        .zip(&count)
        .filter(|(_, k)| k.iter().all(|&k| k > 0))
        .map(|(s, k)| s.iter().zip(k).map(|(s, &k)| s / k as f64).collect())
        .collect();
    let rows = cousineau_morey(&means)
        .into_iter()
        .zip(present)
        .map(|((mean_s, half), (condition, _))| WithinCi {
            condition: *condition,
            mean_s,
            ci95_s: half.is_finite().then_some([mean_s - half, mean_s + half]),
        })
        .collect();
    (means.len(), rows)
}

/// The conditions of `rt_s` in the figures' order ([`ConditionOrder::figure_order`]).
fn figure_order<'a>(
    rt_s: &'a [(Condition, Vec<f64>)],
    order: &ConditionOrder,
) -> Vec<&'a (Condition, Vec<f64>)> {
    order
        .figure_order()
        .iter()
        .filter_map(|c| rt_s.iter().find(|(x, _)| x == c))
        .collect()
}

/// Draws the ECDF figure onto `root` (`scale` as in [`super::plot`]).
fn draw_distribution<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rt_s: &[(Condition, Vec<f64>)],
    order: &ConditionOrder,
    scale: f64,
) -> Result<(), AnalysisError> {
    let px = |v: f64| (v * scale).round() as u32;
    let all: Vec<f64> = rt_s.iter().flat_map(|(_, v)| v.iter().copied()).collect();
    let x_max = axis_limit(&all);
    let beyond = all.iter().filter(|&&x| x > x_max).count();
    let x_hi = x_max * 1.04;
    root.fill(&WHITE).map_err(plot_error)?;
    let x_desc = if beyond == 0 {
        "Search time (s)".to_string()
    } else {
        format!(
            "Search time (s); {beyond} trial{} beyond {x_max:.3} s off the right edge",
            if beyond == 1 { "" } else { "s" }
        )
    };
    let mut chart = ChartBuilder::on(root)
        .margin(px(16.0))
        .margin_right(px(24.0))
        .x_label_area_size(px(52.0))
        .y_label_area_size(px(64.0))
        .build_cartesian_2d(0.0..x_hi, 0.0..1.0)
        .map_err(plot_error)?;
    let frame = super::plot::frame_style(scale);
    chart
        .configure_mesh()
        .light_line_style(TRANSPARENT)
        .bold_line_style(frame.grid)
        .axis_style(frame.axis)
        .x_labels(8)
        .y_labels(6)
        .y_label_formatter(&|v| format!("{v:.1}"))
        .label_style(frame.label)
        .axis_desc_style(frame.axis_desc)
        .x_desc(x_desc)
        .y_desc("Proportion of trials at or below")
        .draw()
        .map_err(plot_error)?;
    for (c, v) in figure_order(rt_s, order) {
        let colour = order.colour(*c);
        let style = colour.stroke_width(px(2.0).max(1));
        // A step function: flat up to each value, then up to its level;
        // values beyond the axis end the line at the right edge at the
        // level reached below them.
        let mut points = vec![(0.0, 0.0)];
        let mut level = 0.0;
        for (x, p) in ecdf(v) {
            if x > x_max {
                break;
            }
            points.push((x.max(0.0), level));
            points.push((x.max(0.0), p));
            level = p;
        }
        points.push((x_hi, level));
        chart
            .draw_series(std::iter::once(PathElement::new(points, style)))
            .map_err(plot_error)?
            .label(format!("{} (n = {})", c.name(), v.len()))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x - 8, y), (x + 8, y)], colour.stroke_width(3))
            });
    }
    draw_legend(&mut chart, SeriesLabelPosition::LowerRight, scale)?;
    root.present().map_err(plot_error)?;
    Ok(())
}

/// The search-time distribution figure as PNG bytes: one ECDF line per
/// condition, in `order`'s figure order and colours.
///
/// # Errors
/// [`AnalysisError::Plot`] if drawing or encoding fails.
pub fn distribution_png(
    rt_s: &[(Condition, Vec<f64>)],
    order: &ConditionOrder,
) -> Result<Vec<u8>, AnalysisError> {
    render_png(|root, scale| draw_distribution(root, rt_s, order, scale))
}

/// The search-time distribution figure as an SVG document.
///
/// # Errors
/// [`AnalysisError::Plot`] if drawing fails.
pub fn distribution_svg(
    rt_s: &[(Condition, Vec<f64>)],
    order: &ConditionOrder,
) -> Result<String, AnalysisError> {
    render_svg(|root, scale| draw_distribution(root, rt_s, order, scale))
}

/// The figure files beyond the fixed set of report files, and the
/// report's "Figures" section.
#[derive(Debug, Clone, PartialEq)]
pub struct Rendered {
    /// File names relative to the report folder (may contain one `/`)
    /// and their bytes.
    pub files: Vec<(String, Vec<u8>)>,
    /// The Markdown "Figures" section.
    pub markdown: String,
}

/// The sentence naming the interval the condition plot draws.
#[must_use]
pub fn interval_phrase(a: &Analysis) -> String {
    match a.figures.ci {
        CiKind::Between => "Mean search time by condition with 95% confidence intervals of the mean over the pooled trials (between-subject; `--ci between`)".to_string(),
        CiKind::Within => format!(
            "Mean of the subjects' mean search times by condition with 95% within-subject confidence intervals (Cousineau–Morey, `--ci within`; {} subjects with every condition)",
            a.figures.within_ci_subjects
        ),
    }
}

/// Renders the distribution figure and the cursor figures of `a` and the
/// report's "Figures" section. Reads the sessions' cursor files, sidecars
/// and stimulus images; writes nothing.
///
/// # Errors
/// [`AnalysisError::Plot`] if drawing fails; [`AnalysisError::Cursor`]
/// for a missing or corrupt cursor file or sidecar.
pub fn render(a: &Analysis) -> Result<Rendered, AnalysisError> {
    let mut files = vec![
        (
            "distribution.png".to_string(),
            distribution_png(&a.figures.rt_s, &a.figures.order)?,
        ),
        (
            "distribution.svg".to_string(),
            distribution_svg(&a.figures.rt_s, &a.figures.order)?.into_bytes(),
        ),
    ];
    let mut md = String::from("\n## Figures\n\n");
    let _ = writeln!(md, "- `conditions.png`: {}.", interval_phrase(a));
    let all: Vec<f64> = a
        .figures
        .rt_s
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .collect();
    let x_max = axis_limit(&all);
    let beyond = all.iter().filter(|&&x| x > x_max).count();
    let _ = write!(
        md,
        "- `distribution.png`: the cumulative distribution of search times per condition (the proportion of trials at or below each time)"
    );
    if beyond > 0 {
        let _ = write!(
            md,
            "; {beyond} trial{} beyond {x_max:.3} s (past Tukey's far-out fence, Q3 + 3 IQR) {} off the right edge",
            if beyond == 1 { "" } else { "s" },
            if beyond == 1 { "lies" } else { "lie" }
        );
    }
    md.push_str(".\n");
    let cursor = cursor::render(a)?;
    md.push_str(&cursor.markdown);
    files.extend(cursor.files);
    md.push_str("\n![Search-time distribution by condition](distribution.png)\n");
    Ok(Rendered {
        files,
        markdown: md,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ecdf_steps_at_each_distinct_value() {
        assert_eq!(
            ecdf(&[3.0, 1.0, 2.0, 2.0, f64::NAN]),
            vec![(1.0, 0.25), (2.0, 0.75), (3.0, 1.0)]
        );
        assert!(ecdf(&[]).is_empty());
    }

    #[test]
    fn ecdf_of_a_uniform_grid_is_the_uniform_cdf() {
        // The closed form: for 1..=n, F(k) = k / n.
        let v: Vec<f64> = (1..=1000).rev().map(f64::from).collect();
        for (x, p) in ecdf(&v) {
            assert!((p - x / 1000.0).abs() < 1e-15);
        }
    }

    #[test]
    fn axis_limit_ignores_an_absurd_value_only() {
        let mut v: Vec<f64> = (1..=40).map(|k| f64::from(k) * 0.1).collect();
        assert_eq!(axis_limit(&v), 4.0);
        v.push(1e200);
        assert_eq!(axis_limit(&v), 4.0);
        assert_eq!(axis_limit(&[]), 1.0);
        assert_eq!(axis_limit(&[0.0, 0.0]), 1.0);
    }

    #[test]
    fn cousineau_morey_removes_subject_offsets() {
        // Subject 2 is subject 1 shifted by 10 s: no within-subject
        // variation is left, so the interval has zero width.
        let ci = cousineau_morey(&[vec![1.0, 2.0, 4.0], vec![11.0, 12.0, 14.0]]);
        let grand = (7.0 + 37.0) / 6.0;
        let expect = [1.0 - 7.0 / 3.0 + grand, 2.0 - 7.0 / 3.0 + grand];
        assert!((ci[0].0 - expect[0]).abs() < 1e-12);
        assert!((ci[1].0 - expect[1]).abs() < 1e-12);
        assert!(ci.iter().all(|&(_, h)| h.abs() < 1e-12));
        assert!(cousineau_morey(&[vec![1.0, 2.0]])[0].1.is_nan());
    }

    #[test]
    fn ci_kind_parses_its_names() {
        assert_eq!("within".parse::<CiKind>(), Ok(CiKind::Within));
        assert_eq!(CiKind::Between.name(), "between");
        assert!("both".parse::<CiKind>().is_err());
    }
}
