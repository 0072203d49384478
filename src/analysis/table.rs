//! The per-condition table of search times (the thesis's Table 5.1): n,
//! mean, SD, SE and 95% CI of the analysed trials, sorted by mean, with the
//! published means of Su (2005) ([`Condition::su2005_mean_search_time_s`])
//! beside them for the default experiment.

use super::emmeans::t_975;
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
}

/// Summarises `rt_s` by condition (pairs of condition and search time),
/// sorted by mean search time, fastest first.
#[must_use]
pub fn condition_table(
    trials: impl Iterator<Item = (Condition, f64)> + Clone,
    with_published: bool,
) -> Vec<ConditionRow> {
    let index = |c: Condition| {
        Condition::ALL
            .iter()
            .position(|x| *x == c)
            .expect("one of ALL")
    };
    let (mut n, mut sum) = ([0usize; 5], [0.0f64; 5]);
    for (c, v) in trials.clone() {
        n[index(c)] += 1;
        sum[index(c)] += v;
    }
    let mean: Vec<f64> = sum.iter().zip(&n).map(|(s, &k)| s / k as f64).collect();
    // Two passes: the one-pass formula loses digits when the SD is small
    // against the mean.
    let mut squares = [0.0f64; 5];
    for (c, v) in trials {
        squares[index(c)] += (v - mean[index(c)]).powi(2);
    }
    let mut rows = Vec::new();
    for (k, condition) in Condition::ALL.into_iter().enumerate() {
        if n[k] == 0 {
            continue;
        }
        let mean_s = mean[k];
        let sd_s = (n[k] > 1).then(|| (squares[k] / (n[k] - 1) as f64).sqrt());
        let se_s = sd_s.map(|sd| sd / (n[k] as f64).sqrt());
        let ci95_s = se_s.map(|se| {
            let q = t_975((n[k] - 1) as f64);
            [mean_s - q * se, mean_s + q * se]
        });
        rows.push(ConditionRow {
            condition,
            n: n[k],
            mean_s,
            sd_s,
            se_s,
            ci95_s,
            published_mean_s: with_published.then(|| condition.su2005_mean_search_time_s()),
        });
    }
    rows.sort_by(|a, b| a.mean_s.total_cmp(&b.mean_s));
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_sorted_by_mean_with_sample_sd() {
        let data = [
            (Condition::Blurrier, 3.0),
            (Condition::Blurrier, 5.0),
            (Condition::Sharper, 1.0),
            (Condition::Sharper, 2.0),
            (Condition::Sharper, 3.0),
            (Condition::Original, 2.5),
        ];
        let rows = condition_table(data.iter().copied(), true);
        let order: Vec<Condition> = rows.iter().map(|r| r.condition).collect();
        assert_eq!(
            order,
            [Condition::Sharper, Condition::Original, Condition::Blurrier]
        );
        assert_eq!(rows[0].n, 3);
        assert_eq!(rows[0].sd_s, Some(1.0));
        assert_eq!(rows[1].sd_s, None);
        assert_eq!(rows[2].published_mean_s, Some(2.76));
        // qt(0.975, 1) = 12.706204736174698; SE = sqrt(2)/sqrt(2) = 1.
        let ci = rows[2].ci95_s.unwrap();
        assert!((ci[1] - (4.0 + 12.706_204_736_174_698)).abs() < 1e-8);
    }
}
