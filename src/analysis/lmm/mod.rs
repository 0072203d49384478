//! The linear mixed model `rt ~ condition + (random part)`, subjects and
//! layouts crossed random effects, fitted by REML or ML on lme4's profiled
//! deviance (Bates et al. 2015), with the inference a reviewer asks for:
//!
//! - fixed effects with Satterthwaite df and the F test of condition, as
//!   lmerTest (Kuznetsova, Brockhoff & Christensen 2017) computes them:
//!   the asymptotic covariance of (θ, σ) from the Hessian of the deviance
//!   in (θ, σ) and the gradient of vcov(β̂) in (θ, σ), both by Richardson
//!   extrapolation of central differences, as numDeriv does;
//! - the same F with Kenward–Roger df and scaling, as pbkrtest
//!   ([`kenward_roger`]);
//! - the likelihood-ratio test against the model without condition (two ML
//!   fits, R's `anova(m0, m1)`);
//! - estimated marginal means, Holm-corrected pairwise contrasts and the
//!   planned linear trend over the conditions' emphasis order when one is
//!   known (the set's, or the thesis's for its five), each with
//!   Satterthwaite df (emmeans with `lmer.df = "satterthwaite"`).
//!
//! Condition is coded with sum-to-zero contrasts (R's `contr.sum`) over the
//! levels present, in the analysis's level order (the stimulus set's, or
//! [`Condition`]'s `Ord`: [`Condition::THESIS`] order for the thesis's
//! five; see [`super::order`]); the coefficients are named
//! `condition1` … as R names them. The condition F test uses lmerTest's
//! hypothesis basis for a model with one fixed term: the condition rows of
//! the unit upper-triangular factor of XᵀX (its "type I" contrasts, which
//! lmerTest also uses for type III when the model has a single term). For
//! a multi-df test the Satterthwaite ddf depends on that basis.
//!
//! With a stimulus covariate ([`super::covariate`], `--covariate`) the
//! model is `rt ~ condition + covariate + (random part)`, the covariate's
//! raw value per trial as its last column (not centred: the intercept is
//! the response at covariate 0). Condition and the covariate are then
//! tested as lmerTest's `anova(type = 3)` does (condition's rows: each
//! level against the first, mapped onto the sum-coded coefficients), and
//! the marginal means are taken at the covariate's mean, as emmeans does.
//!
//! The fit itself is [`pls`] (the deviance) minimised by [`optimize`] and
//! finished and judged by [`convergence`].

// Index loops here and in the submodules mirror the matrix formulas they
// implement; iterator chains over several matrices would hide them.
#![allow(clippy::needless_range_loop)]

pub mod convergence;
pub mod derivatives;
pub mod kenward_roger;
pub mod optimize;
pub mod pls;

use nalgebra::{DMatrix, SymmetricEigen};
use statrs::function::gamma::gamma_ur;

use super::anova::f_upper_tail;
use super::emmeans::{holm, t_975, t_two_sided};
use super::model::Dataset;
use crate::condition::Condition;
pub use convergence::GRADIENT_TOLERANCE;
use derivatives::{base_step, hessian, richardson_vec};
use pls::{Design, Eval};
pub use pls::{Structure, Terms};

/// A variance parameter below this (relative to σ) makes the fit singular,
/// as lme4's `isSingular(tol = 1e-4)`.
pub const SINGULAR_TOLERANCE: f64 = 1e-4;

/// Why a mixed model could not be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LmmError {
    /// The deviance cannot be evaluated even at the starting values.
    #[error("the mixed model cannot be fitted: the penalised least-squares system is singular")]
    Singular,
    /// Fewer trials than fixed effects plus one.
    #[error(
        "the mixed model needs more trials than fixed effects ({n} trials, {p} fixed effects)"
    )]
    TooFewTrials {
        /// Trials.
        n: usize,
        /// Fixed effects.
        p: usize,
    },
}

/// A fitted model.
#[derive(Debug, Clone)]
pub struct Fitted {
    /// The cross-products.
    pub design: Design,
    /// Whether fitted by REML.
    pub reml: bool,
    /// The relative covariance parameters at the optimum.
    pub theta: Vec<f64>,
    /// Residual standard deviation.
    pub sigma: f64,
    /// The PLS solution at θ̂.
    pub eval: Eval,
    /// The REML criterion or the ML deviance at θ̂.
    pub deviance: f64,
    /// Whether the scaled gradient is below [`GRADIENT_TOLERANCE`]
    /// (lme4's rule, [`convergence`]).
    pub converged: bool,
    /// The largest scaled gradient at θ̂ (see [`convergence::Finish`]).
    pub max_gradient: f64,
    /// Deviance evaluations used by the optimiser and the Newton steps.
    pub evaluations: usize,
    /// Whether a variance parameter is (near) zero.
    pub singular: bool,
}

fn lower_bounds(d: &Design) -> Vec<f64> {
    (0..d.n_theta())
        .map(|i| {
            if d.structure.is_diagonal(i, d.n_conditions) {
                0.0
            } else {
                f64::NEG_INFINITY
            }
        })
        .collect()
}

/// Fits `ds` with the given random `structure`, by REML when `reml`, with
/// the fixed `terms`.
///
/// # Errors
/// [`LmmError`] when the deviance cannot be evaluated.
pub fn fit(
    ds: &Dataset,
    structure: Structure,
    reml: bool,
    terms: Terms,
) -> Result<Fitted, LmmError> {
    fit_design(Design::new(ds, structure, terms), reml)
}

/// Fits a design (see [`fit`]).
///
/// # Errors
/// [`LmmError`] when the deviance cannot be evaluated.
pub fn fit_design(design: Design, reml: bool) -> Result<Fitted, LmmError> {
    if design.n <= design.p {
        return Err(LmmError::TooFewTrials {
            n: design.n,
            p: design.p,
        });
    }
    let lower = lower_bounds(&design);
    let start: Vec<f64> = lower
        .iter()
        .map(|&lo| if lo == 0.0 { 1.0 } else { 0.0 })
        .collect();
    if !design.deviance(&start, reml).is_finite() {
        return Err(LmmError::Singular);
    }
    let mut f = |t: &[f64]| design.deviance(t, reml);
    let min = optimize::minimize(
        &mut f,
        &start,
        &lower,
        0.25,
        optimize::Tolerances::default(),
    );
    let end = convergence::finish(&mut f, &min.x, &lower);
    let eval = design.evaluate(&end.x).ok_or(LmmError::Singular)?;
    let dfree = if reml { design.n - design.p } else { design.n };
    let sigma = (eval.pwrss / dfree as f64).sqrt();
    let singular = end
        .x
        .iter()
        .zip(&lower)
        .any(|(x, lo)| *lo == 0.0 && *x < SINGULAR_TOLERANCE);
    Ok(Fitted {
        deviance: design.deviance_of(&eval, reml),
        design,
        reml,
        converged: end.converged(),
        max_gradient: end.max_gradient,
        evaluations: min.evaluations + end.evaluations,
        theta: end.x,
        sigma,
        eval,
        singular,
    })
}

/// What lmerTest's Satterthwaite method needs: the asymptotic covariance
/// A of (θ, σ) and the gradient of vcov(β̂) in each of them.
#[derive(Debug, Clone)]
pub struct Satterthwaite {
    /// 2 H⁻¹ (Moore–Penrose where H is singular).
    pub vcov_varpar: DMatrix<f64>,
    /// ∂ vcov(β̂) / ∂ varpar_j.
    pub jacobian: Vec<DMatrix<f64>>,
    /// vcov(β̂).
    pub vcov_beta: DMatrix<f64>,
    /// Whether the Hessian had a non-positive eigenvalue.
    pub hessian_not_positive: bool,
}

impl Fitted {
    /// Number of fixed effects.
    #[must_use]
    pub fn p(&self) -> usize {
        self.design.p
    }

    /// vcov(β̂) = σ² (R_XᵀR_X)⁻¹.
    #[must_use]
    pub fn vcov_beta(&self) -> DMatrix<f64> {
        let p = self.p();
        DMatrix::from_row_slice(p, p, &self.eval.rx_inv) * (self.sigma * self.sigma)
    }

    /// The covariance of (θ, σ) and the Jacobian of vcov(β̂).
    #[must_use]
    pub fn satterthwaite(&self) -> Satterthwaite {
        let d = &self.design;
        let nt = self.theta.len();
        let mut varpar = self.theta.clone();
        varpar.push(self.sigma);
        let reml = self.reml;
        let mut cache: Option<(Vec<f64>, Option<Eval>)> = None;
        let mut eval_at = |theta: &[f64]| -> Option<Eval> {
            if let Some((t, e)) = &cache {
                if t == theta {
                    return e.clone();
                }
            }
            let e = d.evaluate(theta);
            cache = Some((theta.to_vec(), e.clone()));
            e
        };
        let mut dev = |vp: &[f64]| -> f64 {
            eval_at(&vp[..nt]).map_or(f64::INFINITY, |e| d.deviance_at_sigma(&e, vp[nt], reml))
        };
        let (inv, hessian_not_positive) = pseudo_inverse(&hessian(&mut dev, &varpar));
        let p = self.p();
        let mut jacobian = Vec::with_capacity(varpar.len());
        for j in 0..nt {
            let h0 = base_step(self.theta[j], 1e-4);
            let entries = richardson_vec(p * p, &mut |s| {
                let hj = h0 * s;
                let (mut a, mut b) = (self.theta.clone(), self.theta.clone());
                a[j] += hj;
                b[j] -= hj;
                let s2 = self.sigma * self.sigma;
                match (d.evaluate(&a), d.evaluate(&b)) {
                    (Some(ea), Some(eb)) => ea
                        .rx_inv
                        .iter()
                        .zip(&eb.rx_inv)
                        .map(|(fa, fb)| s2 * (fa - fb) / (2.0 * hj))
                        .collect(),
                    _ => vec![f64::NAN; p * p],
                }
            });
            jacobian.push(DMatrix::from_row_slice(p, p, &entries));
        }
        // vcov(β̂) is σ² times a function of θ: its σ-derivative is exact.
        jacobian.push(DMatrix::from_row_slice(p, p, &self.eval.rx_inv) * (2.0 * self.sigma));
        Satterthwaite {
            vcov_varpar: inv * 2.0,
            jacobian,
            vcov_beta: self.vcov_beta(),
            hessian_not_positive,
        }
    }
}

/// The (Moore–Penrose) inverse of a symmetric Hessian and whether it had
/// an eigenvalue ≤ 1e-8 (those are left out), after equilibration: with σ
/// of order 1e-4 the σσ entry is 1e11 times the θθ ones, and an eigen
/// decomposition of the raw matrix then mixes up the θ directions. Scaled
/// to a unit diagonal, `D H D`, the eigenvalues are those of a correlation-
/// like matrix, so the threshold means the same at every scale of the
/// response; `H⁺ = D (D H D)⁺ D`.
fn pseudo_inverse(h: &DMatrix<f64>) -> (DMatrix<f64>, bool) {
    const TOLERANCE: f64 = 1e-8;
    let n = h.nrows();
    let d: Vec<f64> = (0..n)
        .map(|i| {
            let v = h[(i, i)];
            if v > 0.0 && v.is_finite() {
                1.0 / v.sqrt()
            } else {
                1.0
            }
        })
        .collect();
    let scaled = DMatrix::from_fn(n, n, |i, j| h[(i, j)] * d[i] * d[j]);
    let eig = SymmetricEigen::new(scaled);
    let not_positive = eig.eigenvalues.iter().any(|&v| v <= TOLERANCE);
    let mut inv = DMatrix::<f64>::zeros(n, n);
    for (m, &v) in eig.eigenvalues.iter().enumerate() {
        if v > TOLERANCE {
            let u = eig.eigenvectors.column(m);
            inv += (u * u.transpose()) / v;
        }
    }
    (
        DMatrix::from_fn(n, n, |i, j| inv[(i, j)] * d[i] * d[j]),
        not_positive,
    )
}

/// A one-df contrast: estimate, SE and Satterthwaite df.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contrast1 {
    /// lᵀβ̂.
    pub estimate: f64,
    /// Its standard error.
    pub se: f64,
    /// Satterthwaite df.
    pub df: f64,
}

fn qform(l: &[f64], m: &DMatrix<f64>) -> f64 {
    let n = l.len();
    let mut s = 0.0;
    for a in 0..n {
        for b in 0..n {
            s += l[a] * m[(a, b)] * l[b];
        }
    }
    s
}

impl Satterthwaite {
    /// The contrast `l` of β̂ with its Satterthwaite df.
    #[must_use]
    pub fn contrast(&self, l: &[f64], beta: &[f64]) -> Contrast1 {
        let var = qform(l, &self.vcov_beta);
        let g: Vec<f64> = self.jacobian.iter().map(|j| qform(l, j)).collect();
        let denom = qform(&g, &self.vcov_varpar);
        Contrast1 {
            estimate: l.iter().zip(beta).map(|(a, b)| a * b).sum(),
            se: var.sqrt(),
            df: 2.0 * var * var / denom,
        }
    }

    /// The F test of `l β = 0` (rows of `l`), lmerTest's `contestMD`:
    /// `(F, numerator df, denominator df)`.
    #[must_use]
    pub fn f_test(&self, l: &DMatrix<f64>, beta: &[f64]) -> (f64, usize, f64) {
        let vl = l * &self.vcov_beta * l.transpose();
        let eig = SymmetricEigen::new(vl);
        let mut order: Vec<usize> = (0..eig.eigenvalues.len()).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let d0 = eig.eigenvalues[order[0]];
        let tol = (f64::EPSILON.sqrt() * d0).max(0.0);
        let pos: Vec<usize> = order
            .into_iter()
            .filter(|&m| eig.eigenvalues[m] > tol)
            .collect();
        let q = pos.len();
        let rows: Vec<Vec<f64>> = pos
            .iter()
            .map(|&m| {
                let v = eig.eigenvectors.column(m);
                (0..l.ncols())
                    .map(|c| (0..l.nrows()).map(|r| v[r] * l[(r, c)]).sum())
                    .collect()
            })
            .collect();
        if q == 1 {
            let c = self.contrast(&rows[0], beta);
            let t = c.estimate / c.se;
            return (t * t, 1, c.df);
        }
        let mut f = 0.0;
        let mut nu = Vec::with_capacity(q);
        for (row, &m) in rows.iter().zip(&pos) {
            let dm = eig.eigenvalues[m];
            let est: f64 = row.iter().zip(beta).map(|(a, b)| a * b).sum();
            f += est * est / dm;
            let g: Vec<f64> = self.jacobian.iter().map(|j| qform(row, j)).collect();
            nu.push(2.0 * dm * dm / qform(&g, &self.vcov_varpar));
        }
        (f / q as f64, q, f_statistic_ddf(&nu))
    }
}

/// The denominator df of an F built from t statistics with df `nu`
/// (lmerTest's rule: the mean when they agree, 2 when any is ≤ 2).
fn f_statistic_ddf(nu: &[f64]) -> f64 {
    if nu.len() == 1 {
        return nu[0];
    }
    if nu.windows(2).all(|w| (w[1] - w[0]).abs() < 1e-8) {
        return nu.iter().sum::<f64>() / nu.len() as f64;
    }
    if nu.iter().any(|&v| v <= 2.0) {
        return 2.0;
    }
    let e: f64 = nu.iter().map(|v| v / (v - 2.0)).sum();
    2.0 * e / (e - nu.len() as f64)
}

/// The hypothesis matrix of the condition test in lmerTest's basis: the
/// condition rows of the unit upper-triangular factor U of XᵀX = UᵀDU
/// (the transpose of its Doolittle factor), with entries below 1e-6 in
/// magnitude set to zero as lmerTest does.
#[must_use]
pub fn condition_hypothesis(xx: &[f64], p: usize) -> DMatrix<f64> {
    // LDLᵀ of XᵀX; L is the unit lower Doolittle factor.
    let mut l = vec![0.0; p * p];
    let mut d = vec![0.0; p];
    for j in 0..p {
        let mut dj = xx[j * p + j];
        for k in 0..j {
            dj -= l[j * p + k] * l[j * p + k] * d[k];
        }
        d[j] = dj;
        l[j * p + j] = 1.0;
        for i in j + 1..p {
            let mut s = xx[i * p + j];
            for k in 0..j {
                s -= l[i * p + k] * l[j * p + k] * d[k];
            }
            l[i * p + j] = if dj.abs() < 1e-6 { 0.0 } else { s / dj };
        }
    }
    let mut h = DMatrix::<f64>::zeros(p - 1, p);
    for r in 1..p {
        for c in 0..p {
            let v = l[c * p + r]; // Lᵀ[r, c]
            h[(r - 1, c)] = if v.abs() < 1e-6 { 0.0 } else { v };
        }
    }
    h
}

/// Upper tail of χ²(df) at x.
#[must_use]
pub fn chisq_upper_tail(x: f64, df: f64) -> f64 {
    if x.is_nan() || !(df > 0.0 && df.is_finite()) {
        // statrs panics outside its domain: NaN for a degenerate fit.
        f64::NAN
    } else if x <= 0.0 {
        1.0
    } else if x.is_infinite() {
        0.0
    } else {
        gamma_ur(df / 2.0, x / 2.0)
    }
}

/// One fixed effect.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FixedRow {
    /// `(Intercept)`, `condition1`, …
    pub term: String,
    /// Estimate.
    pub estimate: f64,
    /// Standard error.
    pub se: f64,
    /// Satterthwaite df.
    pub df: f64,
    /// t statistic.
    pub t: f64,
    /// Two-sided p.
    pub p: f64,
}

/// One variance component.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct VarianceRow {
    /// `subject`, `layout`, `subject:condition` or `Residual`.
    pub group: String,
    /// The random effect: `(Intercept)`, or a slope `condition1` …
    pub term: String,
    /// Its standard deviation, in the response's unit.
    pub sd: f64,
}

/// A correlation between two random effects of one group.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CorrelationRow {
    /// The group.
    pub group: String,
    /// The first random effect.
    pub term1: String,
    /// The second.
    pub term2: String,
    /// Their correlation.
    pub r: f64,
}

/// The F test of condition.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ConditionTest {
    /// F (Wald F over its numerator df, as lmerTest's Satterthwaite table).
    pub f: f64,
    /// Numerator df.
    pub num_df: usize,
    /// Satterthwaite denominator df.
    pub den_df_satterthwaite: f64,
    /// p with Satterthwaite df.
    pub p_satterthwaite: f64,
    /// Kenward–Roger's scaled F (from the adjusted covariance); absent for
    /// ML fits and designs with more than
    /// [`kenward_roger::MAX_RANDOM_EFFECTS`] random effects.
    pub f_kenward_roger: Option<f64>,
    /// Kenward–Roger denominator df.
    pub den_df_kenward_roger: Option<f64>,
    /// p of the scaled F with Kenward–Roger df.
    pub p_kenward_roger: Option<f64>,
}

/// The likelihood-ratio test against the model without condition.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Lrt {
    /// Deviance difference of the two ML fits.
    pub chisq: f64,
    /// Difference in parameters.
    pub df: usize,
    /// Upper-tail χ² p.
    pub p: f64,
    /// Whether both ML fits converged; when not, the χ² is not the
    /// deviance difference at the two optima and a note says so.
    pub fits_converged: bool,
}

/// An estimated marginal mean.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Emmean {
    /// The condition.
    pub condition: Condition,
    /// The marginal mean, in the response's unit.
    pub emmean: f64,
    /// Its SE.
    pub se: f64,
    /// Satterthwaite df.
    pub df: f64,
    /// Lower 95% limit.
    pub lower_cl: f64,
    /// Upper 95% limit.
    pub upper_cl: f64,
}

/// A pairwise contrast of marginal means.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Pairwise {
    /// `"Original - Blurry"`.
    pub contrast: String,
    /// The difference.
    pub estimate: f64,
    /// Its SE.
    pub se: f64,
    /// Satterthwaite df.
    pub df: f64,
    /// t statistic.
    pub t: f64,
    /// Unadjusted two-sided p.
    pub p: f64,
    /// Holm-adjusted two-sided p over all pairs.
    pub p_holm: f64,
    /// Lower end of the 95% CI (t on the Satterthwaite df, not adjusted
    /// for multiplicity), in the response's units.
    pub lower_cl: f64,
    /// Upper end of the 95% CI.
    pub upper_cl: f64,
    /// With `--log-rt`: the ratio of the two geometric means,
    /// exp(estimate).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ratio: Option<f64>,
    /// With `--log-rt`: the CI back-transformed, [exp(lower), exp(upper)].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ratio_ci95: Option<[f64; 2]>,
}

/// The F test of one fixed term (lmerTest's `anova(type = 3)`,
/// Satterthwaite df).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TermTest {
    /// `mode`, `condition:mode` or the covariate's name.
    pub term: String,
    /// F.
    pub f: f64,
    /// Numerator df.
    pub num_df: usize,
    /// Satterthwaite denominator df.
    pub den_df: f64,
    /// p.
    pub p: f64,
}

/// A stimulus covariate's part of the model (`--covariate`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CovariateReport {
    /// Its column and coefficient name, e.g. `target_saliency`.
    pub name: String,
    /// Its mean over the analysed trials: the value at which the marginal
    /// means of condition are taken (emmeans' default).
    pub mean: f64,
    /// Its fixed effect: the change in the response per unit of the
    /// covariate, with Satterthwaite df (also among the fixed effects).
    pub fixed: FixedRow,
    /// Its type III F test (Satterthwaite df; F = t²).
    pub test: TermTest,
}

/// A mode's marginal mean, averaged over conditions with equal weights.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ModeEmmean {
    /// `lab`, `online` or `pilot`.
    pub mode: String,
    /// The marginal mean.
    pub emmean: f64,
    /// Its SE.
    pub se: f64,
    /// Satterthwaite df.
    pub df: f64,
    /// Lower end of the 95% CI.
    pub lower_cl: f64,
    /// Upper end of the 95% CI.
    pub upper_cl: f64,
}

/// Nakagawa & Schielzeth's (2013) R² of the mixed model, with Johnson's
/// (2014) extension to random slopes: the fixed effects' variance
/// σ²_f = var(Xβ̂) over the analysed trials (n − 1), the random effects'
/// σ²_r = the mean over trials of zᵀΣz for the subject block plus the
/// layout variance, and the residual σ²_e. Marginal R² = σ²_f / (σ²_f +
/// σ²_r + σ²_e): the share of the variance the fixed effects explain;
/// conditional R² = (σ²_f + σ²_r) / (σ²_f + σ²_r + σ²_e): fixed and random
/// together.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RSquared {
    /// Marginal R².
    pub marginal: f64,
    /// Conditional R².
    pub conditional: f64,
    /// σ²_f.
    pub var_fixed: f64,
    /// σ²_r.
    pub var_random: f64,
    /// σ²_e.
    pub var_residual: f64,
}

/// The planned linear trend over the emphasis order.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Trend {
    /// The weight of each condition present, in the emphasis order (see
    /// [`trend_weights`]).
    pub weights: Vec<TrendWeight>,
    /// Σ w_c · emmean_c.
    pub estimate: f64,
    /// Its SE.
    pub se: f64,
    /// Satterthwaite df.
    pub df: f64,
    /// t statistic.
    pub t: f64,
    /// Two-sided p.
    pub p: f64,
}

/// One condition's weight in the planned trend.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TrendWeight {
    /// The condition.
    pub condition: Condition,
    /// Its weight.
    pub weight: f64,
}

/// The mixed model's section of `report.json`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LmmReport {
    /// The lme4 formula.
    pub formula: String,
    /// `REML` or `ML`.
    pub method: &'static str,
    /// Whether the optimiser converged.
    pub converged: bool,
    /// Whether a variance component is estimated as (near) zero.
    pub singular: bool,
    /// Fixed effects.
    pub fixed: Vec<FixedRow>,
    /// Variance components.
    pub variance: Vec<VarianceRow>,
    /// Correlations of random slopes (empty without slopes).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub correlations: Vec<CorrelationRow>,
    /// The REML criterion (REML fits).
    pub reml_criterion: Option<f64>,
    /// Log-likelihood (REML or ML, as fitted).
    pub loglik: f64,
    /// AIC.
    pub aic: f64,
    /// BIC.
    pub bic: f64,
    /// F test of condition.
    pub condition_test: ConditionTest,
    /// With `--covariate`: its fixed effect and F test (the condition test
    /// and marginal means are then adjusted for it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub covariate: Option<CovariateReport>,
    /// With `--by mode`: the F tests of mode and condition:mode.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub mode_tests: Vec<TermTest>,
    /// With `--by mode`: each mode's marginal mean.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub mode_emmeans: Vec<ModeEmmean>,
    /// Nakagawa–Schielzeth R².
    pub r_squared: RSquared,
    /// Likelihood-ratio test of condition.
    pub lrt: Lrt,
    /// Estimated marginal means.
    pub emmeans: Vec<Emmean>,
    /// Pairwise contrasts.
    pub pairwise: Vec<Pairwise>,
    /// Linear trend over the emphasis order; `None` when the conditions
    /// have no known emphasis order.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trend: Option<Trend>,
    /// Warnings a reader must see (non-convergence, singularity, skipped
    /// Kenward–Roger).
    pub notes: Vec<String>,
}

fn fixed_names(nc: usize) -> Vec<String> {
    std::iter::once("(Intercept)".to_string())
        .chain((1..nc).map(|j| format!("condition{j}")))
        .collect()
}

/// R's names of the columns of `terms`: `condition1` …, `mode1` …,
/// `condition1:mode1` … (condition fastest), then `covariate` (the
/// covariate's column name) when `terms` has it.
fn term_names(nc: usize, nm: usize, terms: Terms, covariate: &str) -> Vec<String> {
    let mut names = vec!["(Intercept)".to_string()];
    if terms.condition {
        names.extend((1..nc).map(|j| format!("condition{j}")));
    }
    if terms.mode {
        names.extend((1..nm).map(|j| format!("mode{j}")));
    }
    if terms.interaction {
        for m in 1..nm {
            names.extend((1..nc).map(|c| format!("condition{c}:mode{m}")));
        }
    }
    if terms.covariate {
        names.push(covariate.to_string());
    }
    names
}

/// lmerTest's type III hypothesis rows of condition in `condition +
/// covariate` (`contr.sum` coding, `p` columns): each level against the
/// first (its treatment contrasts) mapped onto the sum-coded coefficients,
/// the covariate's column zero.
fn condition_type3_rows(nc: usize, p: usize) -> DMatrix<f64> {
    let mut first = Vec::new();
    contr_sum_row(0, nc, &mut first);
    let mut h = DMatrix::zeros(nc - 1, p);
    for k in 1..nc {
        let mut row = Vec::new();
        contr_sum_row(k, nc, &mut row);
        for (j, (a, b)) in row.iter().zip(&first).enumerate() {
            h[(k - 1, 1 + j)] = a - b;
        }
    }
    h
}

/// lmerTest's type III hypothesis rows for `condition * mode` in
/// `contr.sum` coding: its contrasts in treatment coding (each level
/// against the first; for the interaction the products of both) mapped
/// onto the sum-coded coefficients. Returns the rows of condition, mode
/// and condition:mode.
fn type3_hypotheses(nc: usize, nm: usize, p: usize) -> [DMatrix<f64>; 3] {
    let coded = |k: usize, n: usize| {
        let mut v = Vec::new();
        contr_sum_row(k, n, &mut v);
        v
    };
    let diff = |k: usize, n: usize| -> Vec<f64> {
        coded(k, n)
            .iter()
            .zip(coded(0, n))
            .map(|(a, b)| a - b)
            .collect()
    };
    let [oc, om, oi] = Terms::BY_MODE.offsets(nc, nm);
    let mut cond = DMatrix::zeros(nc - 1, p);
    for k in 1..nc {
        for (j, v) in diff(k, nc).into_iter().enumerate() {
            cond[(k - 1, oc + j)] = v;
        }
    }
    let mut mode = DMatrix::zeros(nm - 1, p);
    for m in 1..nm {
        for (j, v) in diff(m, nm).into_iter().enumerate() {
            mode[(m - 1, om + j)] = v;
        }
    }
    let mut inter = DMatrix::zeros((nc - 1) * (nm - 1), p);
    for m in 1..nm {
        let dm = diff(m, nm);
        for k in 1..nc {
            let dc = diff(k, nc);
            let r = (m - 1) * (nc - 1) + (k - 1);
            for (b, vb) in dm.iter().enumerate() {
                for (a, va) in dc.iter().enumerate() {
                    inter[(r, oi + b * (nc - 1) + a)] = va * vb;
                }
            }
        }
    }
    [cond, mode, inter]
}

/// The `contr.sum` row of level `k` of `n`.
fn contr_sum_row(k: usize, n: usize, out: &mut Vec<f64>) {
    let mut x = Vec::new();
    pls::x_row(k, 0, n, 0, Terms::CONDITION, 0.0, &mut x);
    out.extend_from_slice(&x[1..]);
}

/// The mean fixed-effect row over `rows`.
fn mean_row(rows: impl Iterator<Item = Vec<f64>>) -> Vec<f64> {
    let mut sum: Vec<f64> = Vec::new();
    let mut n = 0.0;
    for r in rows {
        if sum.is_empty() {
            sum = vec![0.0; r.len()];
        }
        for (s, v) in sum.iter_mut().zip(&r) {
            *s += v;
        }
        n += 1.0;
    }
    sum.iter().map(|s| s / n).collect()
}

/// Nakagawa–Schielzeth R² of the fit (see [`RSquared`]).
fn r_squared(ds: &Dataset, f: &Fitted, variance: &[VarianceRow]) -> RSquared {
    let d = &f.design;
    let beta = &f.eval.beta;
    let mut x = Vec::new();
    let fitted: Vec<f64> = (0..ds.len())
        .map(|i| {
            let m = ds.mode.get(i).map_or(0, |&m| m as usize);
            pls::x_row(
                ds.condition[i] as usize,
                m,
                d.n_conditions,
                d.n_modes,
                d.terms,
                ds.covariate.get(i).copied().unwrap_or(0.0),
                &mut x,
            );
            x.iter().zip(beta).map(|(a, b)| a * b).sum()
        })
        .collect();
    let n = fitted.len() as f64;
    let mean = fitted.iter().sum::<f64>() / n;
    let var_fixed = fitted.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0);
    let sd = |group: &str| -> f64 {
        variance
            .iter()
            .filter(|v| v.group == group)
            .map(|v| v.sd * v.sd)
            .sum()
    };
    let subject_block = match d.structure {
        Structure::Intercepts | Structure::SubjectCondition => {
            sd("subject") + sd("subject:condition")
        }
        Structure::Slopes => {
            // mean over trials of zᵀΣz, Σ = σ² ΛΛᵀ.
            let k = d.k;
            let (ls, _) = pls::lambda(d.structure, k, &f.theta);
            let s2 = f.sigma * f.sigma;
            let mut z = Vec::new();
            let mut total = 0.0;
            for i in 0..ds.len() {
                pls::z_row(
                    d.structure,
                    ds.condition[i] as usize,
                    d.n_conditions,
                    &mut z,
                );
                for r in 0..k {
                    let u: f64 = (0..k).map(|a| z[a] * ls[a * k + r]).sum();
                    total += s2 * u * u;
                }
            }
            total / n
        }
    };
    let var_random = subject_block + sd("layout");
    let var_residual = f.sigma * f.sigma;
    let total = var_fixed + var_random + var_residual;
    RSquared {
        marginal: var_fixed / total,
        conditional: (var_fixed + var_random) / total,
        var_fixed,
        var_random,
        var_residual,
    }
}

fn variance_rows(f: &Fitted) -> (Vec<VarianceRow>, Vec<CorrelationRow>) {
    let d = &f.design;
    let (k, s) = (d.k, f.sigma);
    let row = |group: &str, term: &str, sd: f64| VarianceRow {
        group: group.into(),
        term: term.into(),
        sd,
    };
    let mut rows = Vec::new();
    let mut cors = Vec::new();
    let th = &f.theta;
    match d.structure {
        Structure::Intercepts => rows.push(row("subject", "(Intercept)", s * th[0].abs())),
        Structure::SubjectCondition => {
            rows.push(row("subject", "(Intercept)", s * th[0].abs()));
            rows.push(row("subject:condition", "(Intercept)", s * th[1].abs()));
        }
        Structure::Slopes => {
            let (ls, _) = pls::lambda(d.structure, k, th);
            let names = fixed_names(k);
            let cov = |a: usize, b: usize| -> f64 {
                s * s * (0..k).map(|r| ls[a * k + r] * ls[b * k + r]).sum::<f64>()
            };
            for a in 0..k {
                rows.push(row("subject", &names[a], cov(a, a).sqrt()));
            }
            for a in 0..k {
                for b in a + 1..k {
                    let r = cov(a, b) / (cov(a, a) * cov(b, b)).sqrt();
                    cors.push(CorrelationRow {
                        group: "subject".into(),
                        term1: names[a].clone(),
                        term2: names[b].clone(),
                        r: if r.is_finite() { r } else { f64::NAN },
                    });
                }
            }
        }
    }
    rows.push(row(
        "layout",
        "(Intercept)",
        s * th.last().expect("θ").abs(),
    ));
    rows.push(row("Residual", "", s));
    (rows, cors)
}

/// Fits the model and computes every table of the report. `conditions`
/// names the condition levels of `ds` in order; `modes` the mode levels
/// when `ds` has mode as a factor (`--by mode`: `rt ~ condition * mode`),
/// else is empty; `covariate` the column name of `ds.covariate` when the
/// model has it (`rt ~ condition + covariate`, the covariate raw; not
/// with modes).
///
/// # Errors
/// [`LmmError`] when a model cannot be fitted.
pub fn analyse(
    ds: &Dataset,
    conditions: &[Condition],
    emphasis: Option<&[Condition]>,
    modes: &[String],
    structure: Structure,
    reml: bool,
    covariate: Option<&str>,
) -> Result<LmmReport, LmmError> {
    let nm = if modes.len() > 1 { modes.len() } else { 0 };
    let (terms, null_terms) = if nm > 1 {
        (Terms::BY_MODE, Terms::MODE)
    } else {
        (Terms::CONDITION, Terms::INTERCEPT)
    };
    let (terms, null_terms) = (
        terms.with_covariate(covariate.is_some()),
        null_terms.with_covariate(covariate.is_some()),
    );
    // emmeans' reference grid holds a covariate at its mean.
    let covariate_mean = if covariate.is_some() {
        ds.covariate.iter().sum::<f64>() / ds.covariate.len() as f64
    } else {
        0.0
    };
    let fitted = fit(ds, structure, reml, terms)?;
    let d = &fitted.design;
    let nc = ds.n_conditions;
    let p = d.p;
    let sat = fitted.satterthwaite();
    let beta = &fitted.eval.beta;
    let names = term_names(nc, nm, terms, covariate.unwrap_or(""));
    let fixed: Vec<FixedRow> = (0..p)
        .map(|j| {
            let mut l = vec![0.0; p];
            l[j] = 1.0;
            let c = sat.contrast(&l, beta);
            let t = c.estimate / c.se;
            FixedRow {
                term: names[j].clone(),
                estimate: c.estimate,
                se: c.se,
                df: c.df,
                t,
                p: t_two_sided(t, c.df),
            }
        })
        .collect();
    let (variance, correlations) = variance_rows(&fitted);

    let mut mode_tests = Vec::new();
    let h = if nm > 1 {
        let [hc, hm, hi] = type3_hypotheses(nc, nm, p);
        for (term, l) in [("mode", hm), ("condition:mode", hi)] {
            let (f, num_df, den_df) = sat.f_test(&l, beta);
            mode_tests.push(TermTest {
                term: term.into(),
                f,
                num_df,
                den_df,
                p: f_upper_tail(f, num_df as f64, den_df),
            });
        }
        hc
    } else if terms.covariate {
        condition_type3_rows(nc, p)
    } else {
        condition_hypothesis(&d.xx, p)
    };
    let covariate_report = covariate.map(|name| {
        let mut l = DMatrix::zeros(1, p);
        l[(0, p - 1)] = 1.0;
        let (f, num_df, den_df) = sat.f_test(&l, beta);
        CovariateReport {
            name: name.to_string(),
            mean: covariate_mean,
            fixed: fixed[p - 1].clone(),
            test: TermTest {
                term: name.to_string(),
                f,
                num_df,
                den_df,
                p: f_upper_tail(f, num_df as f64, den_df),
            },
        }
    });
    let (f, num_df, ddf) = sat.f_test(&h, beta);
    let mut notes = Vec::new();
    let kr = if reml {
        let adj = kenward_roger::adjust(ds, d, terms, &fitted.theta, fitted.sigma, &sat.vcov_beta);
        if adj.is_none() {
            notes.push(format!(
                "Kenward–Roger not computed: {} random effects (limit {})",
                d.q(),
                kenward_roger::MAX_RANDOM_EFFECTS
            ));
        }
        adj.and_then(|a| a.test(&h, beta))
    } else {
        notes.push("Kenward–Roger is defined for REML fits only".into());
        None
    };
    let condition_test = ConditionTest {
        f,
        num_df,
        den_df_satterthwaite: ddf,
        p_satterthwaite: f_upper_tail(f, num_df as f64, ddf),
        f_kenward_roger: kr.map(|t| t.f),
        den_df_kenward_roger: kr.map(|t| t.den_df),
        p_kenward_roger: kr.map(|t| f_upper_tail(t.f, t.num_df as f64, t.den_df)),
    };

    let (ml1, ml0) = if reml {
        (
            fit(ds, structure, false, terms)?,
            fit(ds, structure, false, null_terms)?,
        )
    } else {
        (fitted.clone(), fit(ds, structure, false, null_terms)?)
    };
    let lrt_df = terms.p(nc, nm) - null_terms.p(nc, nm);
    let chisq = (ml0.deviance - ml1.deviance).max(0.0);
    let lrt = Lrt {
        chisq,
        df: lrt_df,
        p: chisq_upper_tail(chisq, lrt_df as f64),
        fits_converged: ml1.converged && ml0.converged,
    };
    for (fit, which) in [(&ml1, "with"), (&ml0, "without")] {
        if !fit.converged {
            notes.push(format!(
                "the likelihood-ratio test's ML fit {which} condition did not converge (largest scaled gradient {:.2e}): its χ² and p are provisional",
                fit.max_gradient
            ));
        }
    }

    // Each condition's row averaged over the modes with equal weights, and
    // each mode's over the conditions (emmeans' defaults).
    let x = |c: usize, m: usize| {
        let mut x = Vec::new();
        pls::x_row(c, m, nc, nm, terms, covariate_mean, &mut x);
        x
    };
    let rows: Vec<Vec<f64>> = (0..nc)
        .map(|c| mean_row((0..nm.max(1)).map(|m| x(c, m))))
        .collect();
    let mode_emmeans: Vec<ModeEmmean> = (0..nm)
        .map(|m| {
            let k = sat.contrast(&mean_row((0..nc).map(|c| x(c, m))), beta);
            let q = t_975(k.df);
            ModeEmmean {
                mode: modes[m].clone(),
                emmean: k.estimate,
                se: k.se,
                df: k.df,
                lower_cl: k.estimate - q * k.se,
                upper_cl: k.estimate + q * k.se,
            }
        })
        .collect();
    let emmeans: Vec<Emmean> = (0..nc)
        .map(|c| {
            let k = sat.contrast(&rows[c], beta);
            let q = t_975(k.df);
            Emmean {
                condition: conditions[c],
                emmean: k.estimate,
                se: k.se,
                df: k.df,
                lower_cl: k.estimate - q * k.se,
                upper_cl: k.estimate + q * k.se,
            }
        })
        .collect();
    let mut pairwise = Vec::new();
    let mut raw_p = Vec::new();
    for i in 0..nc {
        for j in i + 1..nc {
            let l: Vec<f64> = rows[i].iter().zip(&rows[j]).map(|(a, b)| a - b).collect();
            let k = sat.contrast(&l, beta);
            let t = k.estimate / k.se;
            let q = t_975(k.df);
            raw_p.push(t_two_sided(t, k.df));
            pairwise.push(Pairwise {
                contrast: format!("{} - {}", conditions[i], conditions[j]),
                estimate: k.estimate,
                se: k.se,
                df: k.df,
                t,
                p: t_two_sided(t, k.df),
                p_holm: f64::NAN,
                lower_cl: k.estimate - q * k.se,
                upper_cl: k.estimate + q * k.se,
                ratio: None,
                ratio_ci95: None,
            });
        }
    }
    for (c, p) in pairwise.iter_mut().zip(holm(&raw_p)) {
        c.p_holm = p;
    }
    let trend = emphasis
        .and_then(|e| trend_weights(conditions, e))
        .map(|weights| {
            let mut l = vec![0.0; p];
            for (c, w) in weights.iter().enumerate() {
                for (o, v) in l.iter_mut().zip(&rows[c]) {
                    *o += w * v;
                }
            }
            let k = sat.contrast(&l, beta);
            let t = k.estimate / k.se;
            let mut in_order: Vec<TrendWeight> = conditions
                .iter()
                .zip(&weights)
                .map(|(&condition, &weight)| TrendWeight { condition, weight })
                .collect();
            in_order.sort_by(|a, b| a.weight.total_cmp(&b.weight));
            Trend {
                weights: in_order,
                estimate: k.estimate,
                se: k.se,
                df: k.df,
                t,
                p: t_two_sided(t, k.df),
            }
        });

    if !fitted.converged {
        notes.push(format!(
            "the optimiser did not converge (largest scaled gradient {:.2e}, tolerance {GRADIENT_TOLERANCE}; {} deviance evaluations): treat every number as provisional",
            fitted.max_gradient,
            fitted.evaluations
        ));
    }
    if fitted.singular {
        notes.push("boundary (singular) fit: a variance component is estimated as zero".into());
    }
    if sat.hessian_not_positive {
        notes.push(
            "the Hessian of the deviance is not positive definite: Satterthwaite df use its pseudo-inverse"
                .into(),
        );
    }
    let r_squared = r_squared(ds, &fitted, &variance);
    let npar = (p + fitted.theta.len() + 1) as f64;
    let n = d.n as f64;
    Ok(LmmReport {
        formula: format!(
            "rt ~ {}{} + {}",
            if nm > 1 {
                "condition * mode"
            } else {
                "condition"
            },
            covariate.map_or(String::new(), |c| format!(" + {c}")),
            structure.formula()
        ),
        method: if reml { "REML" } else { "ML" },
        converged: fitted.converged,
        singular: fitted.singular,
        fixed,
        variance,
        correlations,
        reml_criterion: reml.then_some(fitted.deviance),
        loglik: -fitted.deviance / 2.0,
        aic: fitted.deviance + 2.0 * npar,
        bic: fitted.deviance + n.ln() * npar,
        condition_test,
        covariate: covariate_report,
        mode_tests,
        mode_emmeans,
        r_squared,
        lrt,
        emmeans,
        pairwise,
        trend,
        notes,
    })
}

impl LmmReport {
    /// With `--log-rt`: each pairwise difference as the ratio of two
    /// geometric means, with its back-transformed CI.
    pub fn back_transform(&mut self) {
        for c in &mut self.pairwise {
            c.ratio = Some(c.estimate.exp());
            c.ratio_ci95 = Some([c.lower_cl.exp(), c.upper_cl.exp()]);
        }
    }
}

/// Linear-trend weights per condition level of `conditions`: centred
/// ranks along `emphasis` (the most hidden target first) among the
/// conditions present (−2 … 2 for the thesis's five, emmeans' `poly`
/// linear contrast); `None` when `emphasis` lacks one of them.
#[must_use]
pub fn trend_weights(conditions: &[Condition], emphasis: &[Condition]) -> Option<Vec<f64>> {
    let present: Vec<&Condition> = emphasis.iter().filter(|o| conditions.contains(o)).collect();
    let ranks: Vec<f64> = conditions
        .iter()
        .map(|c| present.iter().position(|o| *o == c).map(|r| r as f64))
        .collect::<Option<_>>()?;
    let mean = ranks.iter().sum::<f64>() / ranks.len() as f64;
    Some(ranks.iter().map(|r| r - mean).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trend_weights_follow_the_emphasis_order() {
        assert_eq!(
            trend_weights(&Condition::THESIS, &Condition::THESIS_EMPHASIS_ORDER).unwrap(),
            [0.0, -1.0, -2.0, 1.0, 2.0]
        );
        let named = |n: &str| Condition::named(n).unwrap();
        let (hidden, plain, extra) = (named("Hidden"), named("Plain"), named("Extra"));
        // Seven levels: −3 … 3 along the emphasis order, whatever the
        // level order.
        let mut seven = Condition::THESIS.to_vec();
        seven.extend([hidden, extra]);
        let mut emphasis = vec![hidden];
        emphasis.extend(Condition::THESIS_EMPHASIS_ORDER);
        emphasis.push(extra);
        assert_eq!(
            trend_weights(&seven, &emphasis).unwrap(),
            [0.0, -1.0, -2.0, 1.0, 2.0, -3.0, 3.0]
        );
        // Two: ∓½; a condition the order lacks: no trend.
        assert_eq!(
            trend_weights(&[plain, hidden], &[hidden, plain]).unwrap(),
            [0.5, -0.5]
        );
        assert_eq!(trend_weights(&[plain, extra], &[hidden, plain]), None);
    }

    #[test]
    fn f_ddf_rule_matches_lmertest() {
        assert_eq!(f_statistic_ddf(&[10.0]), 10.0);
        assert_eq!(f_statistic_ddf(&[10.0, 10.0]), 10.0);
        assert_eq!(f_statistic_ddf(&[10.0, 1.5]), 2.0);
        // E = 10/8 + 20/18; 2E/(E − 2)
        let e: f64 = 10.0 / 8.0 + 20.0 / 18.0;
        assert!((f_statistic_ddf(&[10.0, 20.0]) - 2.0 * e / (e - 2.0)).abs() < 1e-12);
    }

    #[test]
    fn chisq_tail_matches_r() {
        // R: pchisq(9.49, 4, lower.tail = FALSE)
        assert!((chisq_upper_tail(9.49, 4.0) / 0.049_953_131_223_294_9 - 1.0).abs() < 1e-8);
    }
}
