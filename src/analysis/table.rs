//! The per-condition tables: search times (the thesis's Table 5.1: n,
//! mean, SD, SE and 95% CI of the analysed trials, sorted by mean, with the
//! published means of Su (2005) ([`Condition::su2005_mean_search_time_s`])
//! beside them for the default experiment, and with `--log-rt` the
//! geometric means), and accuracy (trials, hits, hit rate and misclicks per
//! trial, over the main trials before the search-time exclusions).

use super::emmeans::t_975;
use std::collections::BTreeMap;

use crate::condition::Condition;

/// One row of the per-condition table.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ConditionRow {
    /// The condition.
    pub condition: Condition,
    /// Number of analysed trials.
    pub n: usize,
    /// Mean search time, s.
    pub mean_s: f64,
    /// Sample standard deviation (n − 1), s; absent for a single trial.
    pub sd_s: Option<f64>,
    /// Standard error of the mean, s.
    pub se_s: Option<f64>,
    /// 95% confidence interval of the mean (t distribution, n − 1 df), s.
    pub ci95_s: Option<[f64; 2]>,
    /// Su (2005)'s mean for this condition, s, where shown.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub published_mean_s: Option<f64>,
    /// With `--log-rt`: the geometric mean, exp(mean of ln rt_s), s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub geometric_mean_s: Option<f64>,
    /// With `--log-rt`: its 95% confidence interval, the interval of the
    /// mean of ln rt_s (t, n − 1 df) back-transformed, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub geometric_ci95_s: Option<[f64; 2]>,
}

/// Mean, sample SD (n − 1; `None` for one value) and the 95% CI of the
/// mean (t, n − 1 df) of `values`, in two passes: the one-pass formula
/// loses digits when the SD is small against the mean.
fn describe(values: &[f64]) -> (f64, Option<f64>, Option<[f64; 2]>) {
    let n = values.len();
    let mean = values.iter().sum::<f64>() / n as f64;
    let squares: f64 = values.iter().map(|v| (v - mean).powi(2)).sum();
    let sd = (n > 1).then(|| (squares / (n - 1) as f64).sqrt());
    let ci = sd.map(|sd| {
        let half = t_975((n - 1) as f64) * (sd / (n as f64).sqrt());
        [mean - half, mean + half]
    });
    (mean, sd, ci)
}

/// Summarises `rt_s` by condition (pairs of condition and search time),
/// sorted by mean search time, fastest first; with `geometric`, also the
/// geometric means (every time must then be positive).
#[must_use]
pub fn condition_table(
    trials: impl Iterator<Item = (Condition, f64)>,
    with_published: bool,
    geometric: bool,
) -> Vec<ConditionRow> {
    let mut by_condition: BTreeMap<Condition, Vec<f64>> = BTreeMap::new();
    for (c, v) in trials {
        by_condition.entry(c).or_default().push(v);
    }
    let mut rows = Vec::new();
    for (&condition, values) in &by_condition {
        let n = values.len();
        let (mean_s, sd_s, ci95_s) = describe(values);
        let se_s = sd_s.map(|sd| sd / (n as f64).sqrt());
        let (geometric_mean_s, geometric_ci95_s) = if geometric {
            let logs: Vec<f64> = values.iter().map(|v| v.ln()).collect();
            let (mean, _, ci) = describe(&logs);
            (Some(mean.exp()), ci.map(|c| c.map(f64::exp)))
        } else {
            (None, None)
        };
        rows.push(ConditionRow {
            condition,
            n,
            mean_s,
            sd_s,
            se_s,
            ci95_s,
            published_mean_s: with_published
                .then(|| condition.su2005_mean_search_time_s())
                .flatten(),
            geometric_mean_s,
            geometric_ci95_s,
        });
    }
    rows.sort_by(|a, b| a.mean_s.total_cmp(&b.mean_s));
    rows
}

/// One row of the accuracy table.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AccuracyRow {
    /// The condition.
    pub condition: Condition,
    /// Main trials in this condition, misses included.
    pub trials: usize,
    /// Hits among them.
    pub hits: usize,
    /// `hits / trials`.
    pub hit_rate: f64,
    /// Mean clicks off the target per trial; absent where the data have no
    /// `misclicks` column (never a zero that was not recorded).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub misclicks_per_trial: Option<f64>,
}

/// The accuracy table: per condition, and over all of them.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AccuracyTable {
    /// Which trials it counts, in words.
    pub basis: &'static str,
    /// One row per condition with trials, in [`Condition`]'s `Ord`
    /// (Original, Blurry, Blurrier, Sharp, Sharper for the thesis's five);
    /// [`super::analyze`] puts them in its level order.
    pub conditions: Vec<AccuracyRow>,
    /// Main trials over all conditions.
    pub trials: usize,
    /// Hits over all conditions.
    pub hits: usize,
    /// `hits / trials` over all conditions.
    pub hit_rate: f64,
    /// Mean misclicks per trial over all conditions, where recorded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub misclicks_per_trial: Option<f64>,
    /// Trials whose file has no `misclicks` column. Misclicks are shown
    /// only when this is zero.
    pub trials_without_misclicks: usize,
}

impl AccuracyTable {
    /// The table's rows, each condition then `All`: name, trials, hits,
    /// hit rate, misclicks per trial (where recorded).
    pub fn rows(
        &self,
    ) -> impl Iterator<Item = (&'static str, usize, usize, f64, Option<f64>)> + '_ {
        self.conditions
            .iter()
            .map(|r| {
                (
                    r.condition.name(),
                    r.trials,
                    r.hits,
                    r.hit_rate,
                    r.misclicks_per_trial,
                )
            })
            .chain(std::iter::once((
                "All",
                self.trials,
                self.hits,
                self.hit_rate,
                self.misclicks_per_trial,
            )))
    }
}

/// What [`accuracy_table`] counts.
pub const ACCURACY_BASIS: &str = "main (non-practice) trials, misses included, before the search-time exclusions and after the subject exclusion by --min-accuracy";

/// Tallies (condition, hit, misclicks) per condition. Misclicks per trial
/// are given only if every trial records them.
#[must_use]
pub fn accuracy_table(
    trials: impl Iterator<Item = (Condition, bool, Option<u32>)>,
) -> AccuracyTable {
    // Per condition: trials, hits, misclicks.
    let mut tally: BTreeMap<Condition, (usize, usize, u64)> = BTreeMap::new();
    let mut without = 0usize;
    for (c, hit, m) in trials {
        let t = tally.entry(c).or_default();
        t.0 += 1;
        t.1 += usize::from(hit);
        match m {
            Some(m) => t.2 += u64::from(m),
            None => without += 1,
        }
    }
    let per_trial = |m: u64, n: usize| (without == 0).then_some(m as f64 / n as f64);
    let conditions = tally
        .iter()
        .map(|(&condition, &(n, hits, misclicks))| AccuracyRow {
            condition,
            trials: n,
            hits,
            hit_rate: hits as f64 / n as f64,
            misclicks_per_trial: per_trial(misclicks, n),
        })
        .collect();
    let total = tally.values().map(|t| t.0).sum::<usize>();
    let total_hits = tally.values().map(|t| t.1).sum::<usize>();
    AccuracyTable {
        basis: ACCURACY_BASIS,
        conditions,
        trials: total,
        hits: total_hits,
        hit_rate: total_hits as f64 / total as f64,
        misclicks_per_trial: per_trial(tally.values().map(|t| t.2).sum(), total),
        trials_without_misclicks: without,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_sorted_by_mean_with_sample_sd() {
        let data = [
            (Condition::BLURRIER, 3.0),
            (Condition::BLURRIER, 5.0),
            (Condition::SHARPER, 1.0),
            (Condition::SHARPER, 2.0),
            (Condition::SHARPER, 3.0),
            (Condition::ORIGINAL, 2.5),
        ];
        let rows = condition_table(data.iter().copied(), true, false);
        let order: Vec<Condition> = rows.iter().map(|r| r.condition).collect();
        assert_eq!(
            order,
            [Condition::SHARPER, Condition::ORIGINAL, Condition::BLURRIER]
        );
        assert_eq!(rows[0].n, 3);
        assert_eq!(rows[0].sd_s, Some(1.0));
        assert_eq!(rows[1].sd_s, None);
        assert_eq!(rows[2].published_mean_s, Some(2.76));
        // qt(0.975, 1) = 12.706204736174698; SE = sqrt(2)/sqrt(2) = 1.
        let ci = rows[2].ci95_s.unwrap();
        assert!((ci[1] - (4.0 + 12.706_204_736_174_698)).abs() < 1e-8);
        assert_eq!(rows[0].geometric_mean_s, None);
        // Geometric mean of 1, 2, 3 is 6^(1/3).
        let rows = condition_table(data.iter().copied(), false, true);
        let g = rows[0].geometric_mean_s.unwrap();
        assert!((g - 6f64.powf(1.0 / 3.0)).abs() < 1e-12, "{g}");
        assert_eq!(rows[1].geometric_ci95_s, None);
    }

    #[test]
    fn accuracy_counts_misses_and_omits_unrecorded_misclicks() {
        let data = [
            (Condition::SHARP, true, Some(2)),
            (Condition::SHARP, false, Some(0)),
            (Condition::ORIGINAL, true, Some(1)),
        ];
        let t = accuracy_table(data.iter().copied());
        let first = &t.conditions[0];
        assert_eq!(
            (first.condition, first.trials, first.hits),
            (Condition::ORIGINAL, 1, 1)
        );
        assert_eq!(t.conditions[1].hit_rate, 0.5);
        assert_eq!(t.conditions[1].misclicks_per_trial, Some(1.0));
        assert_eq!(t.misclicks_per_trial, Some(1.0));
        let mixed = [
            (Condition::SHARP, true, Some(2)),
            (Condition::SHARP, true, None),
        ];
        let t = accuracy_table(mixed.iter().copied());
        assert_eq!(t.conditions[0].misclicks_per_trial, None);
        assert_eq!(
            (t.trials_without_misclicks, t.misclicks_per_trial),
            (1, None)
        );
    }
}
