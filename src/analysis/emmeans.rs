//! Estimated marginal means of condition and their pairwise comparisons.
//!
//! The marginal mean of a condition is the additive model's prediction
//! (subject + layout + condition) averaged with equal weight over all
//! subjects and layouts (what R's `emmeans` computes). Unlike the raw
//! condition means it is not biased when some subjects or layouts miss
//! trials in some conditions. Differences between conditions are tested
//! with t tests on the residual degrees of freedom, their standard errors
//! from the model's covariance, and Holm-corrected for the ten pairs.
//!
//! With sum-to-zero coding and subjects absorbed, a prediction is
//! `a_s + β_l + α_c` with `Σβ = Σα = 0`, so the mean over the grid is
//! `mean_s(ȳ_s) + (x_c − d̄)ᵀb`, where `x_c` is condition `c`'s coded row and
//! `d̄` the mean over subjects of each subject's average coded row. The
//! subject means are uncorrelated with the within-subject estimates `b`, so
//! `Var = σ² (Σ_s 1/n_s / S² + (x_c − d̄)ᵀ(X̃ᵀX̃)⁻¹(x_c − d̄))`.

use statrs::distribution::{ContinuousCDF, StudentsT};
use statrs::function::beta::beta_reg;

use super::anova::ModelError;
use super::model::{subject_means, Absorb, Dataset, Projected, Term};
use crate::condition::Condition;

/// The estimated marginal mean of one condition.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MarginalMean {
    /// The condition.
    pub condition: Condition,
    /// The marginal mean, in the response's unit (s, or ln s with `--log-rt`).
    pub emm: f64,
    /// Its standard error.
    pub se: f64,
    /// Degrees of freedom of the t distribution (residual df).
    pub df: usize,
    /// 95% confidence interval.
    pub ci95: [f64; 2],
    /// With `--log-rt`: the back-transformed (geometric) marginal mean,
    /// exp(emm), s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub geometric_mean_s: Option<f64>,
    /// With `--log-rt`: exp of the confidence interval, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub geometric_ci95_s: Option<[f64; 2]>,
}

/// One pairwise comparison `a − b`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Comparison {
    /// The first condition.
    pub a: Condition,
    /// The second condition.
    pub b: Condition,
    /// Estimated difference of marginal means, `a − b`.
    pub estimate: f64,
    /// Its standard error.
    pub se: f64,
    /// t statistic.
    pub t: f64,
    /// Residual degrees of freedom.
    pub df: usize,
    /// Two-sided p value, uncorrected.
    pub p: f64,
    /// Holm-corrected p value.
    pub p_holm: f64,
    /// 95% confidence interval of the difference (t on the residual df,
    /// not adjusted for multiplicity).
    pub ci95: [f64; 2],
    /// With `--log-rt`: the ratio of geometric means `a / b`, exp(estimate).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ratio: Option<f64>,
    /// With `--log-rt`: exp of the confidence interval, the ratio's interval.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ratio_ci95: Option<[f64; 2]>,
}

/// Marginal means and all pairwise comparisons.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Emmeans {
    /// One per condition, in the conditions' order.
    pub means: Vec<MarginalMean>,
    /// Every pair `(a, b)` with `a` before `b` in that order.
    pub pairs: Vec<Comparison>,
}

impl Emmeans {
    /// Adds the back-transformed values of a fit on ln(rt_s): geometric
    /// means and ratios of geometric means, with their intervals (exp of
    /// the log-scale ones, so they are not symmetric).
    pub fn back_transform(&mut self) {
        for m in &mut self.means {
            m.geometric_mean_s = Some(m.emm.exp());
            m.geometric_ci95_s = Some(m.ci95.map(f64::exp));
        }
        for c in &mut self.pairs {
            c.ratio = Some(c.estimate.exp());
            c.ratio_ci95 = Some(c.ci95.map(f64::exp));
        }
    }
}

/// Two-sided p value of a t statistic, from the incomplete beta function so
/// small values keep their precision.
#[must_use]
pub fn t_two_sided(t: f64, df: f64) -> f64 {
    // statrs panics outside its domain: NaN for a degenerate fit instead.
    if t.is_nan() || !(df > 0.0 && df.is_finite()) {
        return f64::NAN;
    }
    beta_reg(df / 2.0, 0.5, df / (df + t * t))
}

/// The 97.5% quantile of Student's t with `df` degrees of freedom.
#[must_use]
pub fn t_975(df: f64) -> f64 {
    StudentsT::new(0.0, 1.0, df).map_or(f64::NAN, |t| t.inverse_cdf(0.975))
}

/// Holm's step-down adjustment (R's `p.adjust(p, "holm")`).
#[must_use]
pub fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&i, &j| p[i].total_cmp(&p[j]));
    let mut adjusted = vec![0.0; m];
    let mut running = 0.0f64;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((m - rank) as f64 * p[i]).min(1.0));
        adjusted[i] = running;
    }
    adjusted
}

/// Marginal means of condition from the additive model of `ds`, whose
/// condition levels are `conditions`; `within` is `ds` projected with
/// subjects absorbed ([`Absorb::Subject`]).
///
/// # Errors
/// [`ModelError`] if the additive model is rank-deficient or leaves no
/// residual degrees of freedom.
pub fn emmeans(
    ds: &Dataset,
    within: &Projected,
    conditions: &[Condition],
) -> Result<Emmeans, ModelError> {
    assert_eq!(
        within.absorbed(),
        Absorb::Subject,
        "subjects must be absorbed"
    );
    let fit = within.fit(&[Term::Layout, Term::Condition]);
    for term in [Term::Layout, Term::Condition] {
        let aliased = fit.n_aliased(term);
        if aliased > 0 {
            return Err(ModelError::Aliased {
                term,
                aliased,
                columns: fit.range(term).len(),
                earlier: if term == Term::Layout {
                    vec![Term::Subject]
                } else {
                    vec![Term::Subject, Term::Layout]
                },
            });
        }
    }
    let n = ds.len();
    let rank = fit.rank();
    if rank >= n {
        return Err(ModelError::NoResidualDf { n, rank, hint: "" });
    }
    let df = n - rank;
    let sigma2 = fit.residual_ss(ds) / df as f64;
    let beta = fit.coefficients();
    let d_bar = fit.mean_level_row(ds);
    let (count, mean) = subject_means(ds);
    let s = ds.n_subjects as f64;
    let subject_part = mean.iter().sum::<f64>() / s;
    let subject_var = count.iter().map(|&k| 1.0 / k as f64).sum::<f64>() / (s * s);
    let quad = |v: &[f64]| -> f64 {
        let w = fit.solve(v);
        v.iter().zip(&w).map(|(a, b)| a * b).sum()
    };
    let dot = |a: &[f64], b: &[f64]| -> f64 { a.iter().zip(b).map(|(x, y)| x * y).sum() };
    let rows: Vec<Vec<f64>> = (0..ds.n_conditions).map(|c| fit.condition_row(c)).collect();
    let q = t_975(df as f64);

    let means = (0..ds.n_conditions)
        .map(|c| {
            let v: Vec<f64> = rows[c].iter().zip(&d_bar).map(|(x, d)| x - d).collect();
            let emm = subject_part + dot(&v, &beta);
            let se = (sigma2 * (subject_var + quad(&v))).sqrt();
            MarginalMean {
                condition: conditions[c],
                emm,
                se,
                df,
                ci95: [emm - q * se, emm + q * se],
                geometric_mean_s: None,
                geometric_ci95_s: None,
            }
        })
        .collect();

    let mut pairs = Vec::new();
    for i in 0..ds.n_conditions {
        for j in i + 1..ds.n_conditions {
            let v: Vec<f64> = rows[i].iter().zip(&rows[j]).map(|(a, b)| a - b).collect();
            let estimate = dot(&v, &beta);
            let se = (sigma2 * quad(&v)).sqrt();
            let t = estimate / se;
            pairs.push(Comparison {
                a: conditions[i],
                b: conditions[j],
                estimate,
                se,
                t,
                df,
                p: t_two_sided(t, df as f64),
                p_holm: f64::NAN,
                ci95: [estimate - q * se, estimate + q * se],
                ratio: None,
                ratio_ci95: None,
            });
        }
    }
    let adjusted = holm(&pairs.iter().map(|c| c.p).collect::<Vec<_>>());
    for (c, p) in pairs.iter_mut().zip(adjusted) {
        c.p_holm = p;
    }
    Ok(Emmeans { means, pairs })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holm_matches_r() {
        // R: p.adjust(c(0.01, 0.04, 0.03, 0.005), "holm")
        let adj = holm(&[0.01, 0.04, 0.03, 0.005]);
        let want = [0.03, 0.06, 0.06, 0.02];
        for (a, w) in adj.iter().zip(want) {
            assert!((a - w).abs() < 1e-15, "{adj:?}");
        }
        assert_eq!(holm(&[0.5, 0.9]), [1.0, 1.0]);
    }

    #[test]
    fn t_quantities_match_r() {
        // R: 2 * pt(2.5, 20, lower.tail = FALSE); qt(0.975, 9)
        assert!((t_two_sided(2.5, 20.0) / 0.021_233_545_439_132_4 - 1.0).abs() < 1e-12);
        assert!((t_975(9.0) / 2.262_157_162_798_2 - 1.0).abs() < 1e-9);
    }
}
