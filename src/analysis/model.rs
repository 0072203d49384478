//! The linear model behind the ANOVA: search time explained by subject,
//! layout and condition (and optionally condition × layout), all
//! categorical, fitted exactly by least squares.
//!
//! A million trials with 2,000 subjects and 500 layouts would make a dense
//! design matrix of a million rows by 2,505 columns; instead the fit works
//! on the indicator structure:
//!
//! 1. One pass over the trials accumulates the cross-products of the
//!    indicator columns of layout, condition (and condition × layout cells)
//!    *within* each level of an absorbed factor (subject, or just the
//!    intercept). Removing each subject's mean from y and from those columns
//!    is the Schur complement that eliminates the subject block, so the
//!    subjects never become columns (Frisch–Waugh–Lovell).
//! 2. The small remaining system, in sum-to-zero (`contr.sum`) coding, is
//!    factorised by a Cholesky decomposition in a given column order. A
//!    column whose pivot vanishes is a linear combination of earlier ones:
//!    it is marked aliased, as R's `lm` does, so rank deficiency is found
//!    exactly and attributed to a term.
//! 3. With the factor `R'R = X'X` the forward-solved `z = R⁻ᵀX'y` splits the
//!    explained sum of squares into blocks: `‖z_t‖²` of the last block is the
//!    sum of squares of term `t` given all earlier columns, which gives the
//!    type I, II and III sums of squares without subtracting nearly equal
//!    residual sums. Residual sums of squares are computed from the
//!    residuals themselves, in a second pass.
//!
//! What does not live here: choosing which models to compare (that is
//! [`super::anova`]) and marginal means ([`super::emmeans`]).

use std::ops::Range;

/// A term of the model, named as in reports (and as R names it, up to the
/// order of the factors in the interaction).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
pub enum Term {
    /// The subject factor.
    #[serde(rename = "subject")]
    Subject,
    /// The layout factor.
    #[serde(rename = "layout")]
    Layout,
    /// The condition factor.
    #[serde(rename = "condition")]
    Condition,
    /// The condition × layout interaction.
    #[serde(rename = "condition:layout")]
    ConditionLayout,
}

impl Term {
    /// The name used in reports: `subject`, `layout`, `condition`,
    /// `condition:layout`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Term::Subject => "subject",
            Term::Layout => "layout",
            Term::Condition => "condition",
            Term::ConditionLayout => "condition:layout",
        }
    }
}

impl std::fmt::Display for Term {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The trials that enter the model, with factor levels numbered densely
/// from 0 (only levels that occur).
#[derive(Debug, Clone, Default)]
pub struct Dataset {
    /// Per trial: subject level.
    pub subject: Vec<u32>,
    /// Per trial: layout level.
    pub layout: Vec<u32>,
    /// Per trial: condition level.
    pub condition: Vec<u32>,
    /// Per trial: the response (search time in s, or its logarithm).
    pub y: Vec<f64>,
    /// Number of subject levels.
    pub n_subjects: usize,
    /// Number of layout levels.
    pub n_layouts: usize,
    /// Number of condition levels.
    pub n_conditions: usize,
    /// Per trial: the mode level of its subject (lab, online, …), when the
    /// mixed model has mode as a factor (`--by mode`); empty otherwise.
    pub mode: Vec<u32>,
    /// Number of mode levels (0 without the factor).
    pub n_modes: usize,
    /// Per trial: the mixed model's numeric covariate (`--covariate`, a
    /// stimulus value from the set's manifest), raw; empty without one.
    /// The ANOVA does not use it.
    pub covariate: Vec<f64>,
}

impl Dataset {
    /// The number of trials.
    #[must_use]
    pub fn len(&self) -> usize {
        self.y.len()
    }

    /// Whether there are no trials.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }

    /// Number of condition × layout cells.
    fn n_cells(&self) -> usize {
        self.n_layouts * self.n_conditions
    }

    fn cell(&self, i: usize) -> usize {
        self.layout[i] as usize * self.n_conditions + self.condition[i] as usize
    }
}

/// The factor whose levels are absorbed rather than fitted as columns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Absorb {
    /// Subjects: the model contains subject (and the intercept).
    Subject,
    /// Only the intercept: the model has no subject term.
    Intercept,
}

/// Cross-products of the indicator columns of layout, condition and
/// (optionally) condition × layout cells, after removing the means of the
/// absorbed factor's levels from columns and response.
///
/// Indicator index order: layouts, then conditions, then cells
/// (`layout · n_conditions + condition`).
#[derive(Debug, Clone)]
pub struct Projected {
    absorb: Absorb,
    /// Number of indicator columns.
    m: usize,
    n_layouts: usize,
    n_conditions: usize,
    with_cells: bool,
    /// `m × m`, row-major; only the lower triangle (`a ≥ b`) is filled.
    gram: Vec<f64>,
    /// The projected cross-products with the response.
    xty: Vec<f64>,
    /// Number of levels of the absorbed factor (its rank in the model).
    n_absorbed: usize,
}

/// Indicator indices of trial `i` (layout, condition and, with cells, the
/// cell), ascending.
fn indicators(ds: &Dataset, i: usize, with_cells: bool) -> ([usize; 3], usize) {
    let (nl, nc) = (ds.n_layouts, ds.n_conditions);
    let l = ds.layout[i] as usize;
    let c = nl + ds.condition[i] as usize;
    if with_cells {
        ([l, c, nl + nc + ds.cell(i)], 3)
    } else {
        ([l, c, 0], 2)
    }
}

/// The absorbed factor's level of each trial and the number of levels.
fn groups(ds: &Dataset, absorb: Absorb) -> (Vec<u32>, usize) {
    match absorb {
        Absorb::Subject => (ds.subject.clone(), ds.n_subjects),
        Absorb::Intercept => (vec![0; ds.len()], 1),
    }
}

/// Per-level counts and means of the response.
fn group_means(groups: &[u32], n_groups: usize, y: &[f64]) -> (Vec<usize>, Vec<f64>) {
    let mut n = vec![0usize; n_groups];
    let mut sum = vec![0.0; n_groups];
    for (&g, &v) in groups.iter().zip(y) {
        n[g as usize] += 1;
        sum[g as usize] += v;
    }
    let mean = sum.iter().zip(&n).map(|(s, &k)| s / k as f64).collect();
    (n, mean)
}

impl Projected {
    /// Accumulates the projected cross-products in O(trials) plus one
    /// rank-one update per absorbed level over the indicators it touches.
    #[must_use]
    pub fn new(ds: &Dataset, absorb: Absorb, with_cells: bool) -> Projected {
        let m = ds.n_layouts + ds.n_conditions + if with_cells { ds.n_cells() } else { 0 };
        let (groups, n_groups) = groups(ds, absorb);
        let (count, mean) = group_means(&groups, n_groups, &ds.y);

        let mut gram = vec![0.0; m * m];
        let mut xty = vec![0.0; m];
        for i in 0..ds.len() {
            let (idx, k) = indicators(ds, i, with_cells);
            let r = ds.y[i] - mean[groups[i] as usize];
            for a in 0..k {
                xty[idx[a]] += r;
                for &b in &idx[..=a] {
                    gram[idx[a] * m + b] += 1.0;
                }
            }
        }

        // Rows grouped by level (a counting sort), to gather each level's
        // indicator counts.
        let mut start = vec![0usize; n_groups + 1];
        for &g in &groups {
            start[g as usize + 1] += 1;
        }
        for g in 0..n_groups {
            start[g + 1] += start[g];
        }
        let mut order = vec![0u32; ds.len()];
        let mut next = start.clone();
        for (i, &g) in groups.iter().enumerate() {
            order[next[g as usize]] = i as u32;
            next[g as usize] += 1;
        }

        // gram -= Σ_g c_g c_gᵀ / n_g, the Schur complement of the absorbed
        // (diagonal) block.
        let mut cnt = vec![0.0f64; m];
        let mut touched: Vec<usize> = Vec::with_capacity(m);
        for g in 0..n_groups {
            touched.clear();
            for &i in &order[start[g]..start[g + 1]] {
                let (idx, k) = indicators(ds, i as usize, with_cells);
                for &a in &idx[..k] {
                    if cnt[a] == 0.0 {
                        touched.push(a);
                    }
                    cnt[a] += 1.0;
                }
            }
            touched.sort_unstable();
            let inv_n = 1.0 / count[g] as f64;
            let dense = touched.len() * 3 > m;
            for (t, &a) in touched.iter().enumerate() {
                let f = cnt[a] * inv_n;
                let row = &mut gram[a * m..a * m + a + 1];
                if dense {
                    // Contiguous, so it vectorises; zero counts add nothing.
                    for (r, c) in row.iter_mut().zip(&cnt[..=a]) {
                        *r -= f * c;
                    }
                } else {
                    for &b in &touched[..=t] {
                        row[b] -= f * cnt[b];
                    }
                }
            }
            for &a in &touched {
                cnt[a] = 0.0;
            }
        }

        Projected {
            absorb,
            m,
            n_layouts: ds.n_layouts,
            n_conditions: ds.n_conditions,
            with_cells,
            gram,
            xty,
            n_absorbed: n_groups,
        }
    }

    /// The absorbed factor.
    #[must_use]
    pub fn absorbed(&self) -> Absorb {
        self.absorb
    }

    fn gram_at(&self, a: usize, b: usize) -> f64 {
        if a >= b {
            self.gram[a * self.m + b]
        } else {
            self.gram[b * self.m + a]
        }
    }

    /// The sum-to-zero coded columns of `term`, each a combination of
    /// indicator columns: level `j` minus the last level (R's `contr.sum`),
    /// and for the interaction the products of those.
    fn columns(&self, term: Term) -> Vec<Column> {
        let (nl, nc) = (self.n_layouts, self.n_conditions);
        match term {
            Term::Layout => (0..nl - 1)
                .map(|j| vec![(j, 1.0), (nl - 1, -1.0)])
                .collect(),
            Term::Condition => (0..nc - 1)
                .map(|j| vec![(nl + j, 1.0), (nl + nc - 1, -1.0)])
                .collect(),
            Term::ConditionLayout => {
                assert!(self.with_cells, "cells were not accumulated");
                let cell = |l: usize, c: usize| nl + nc + l * nc + c;
                let mut cols = Vec::with_capacity((nl - 1) * (nc - 1));
                // R orders interaction columns with the first factor varying
                // fastest; the order does not change any sum of squares.
                for l in 0..nl - 1 {
                    for c in 0..nc - 1 {
                        cols.push(vec![
                            (cell(l, c), 1.0),
                            (cell(l, nc - 1), -1.0),
                            (cell(nl - 1, c), -1.0),
                            (cell(nl - 1, nc - 1), 1.0),
                        ]);
                    }
                }
                cols
            }
            Term::Subject => unreachable!("subjects are absorbed, never columns"),
        }
    }

    /// Fits the model with the absorbed factor and `terms`' columns in this
    /// order.
    #[must_use]
    pub fn fit(&self, terms: &[Term]) -> Fit {
        let mut columns: Vec<Column> = Vec::new();
        let mut blocks = Vec::new();
        for &t in terms {
            let cols = self.columns(t);
            blocks.push((t, columns.len()..columns.len() + cols.len()));
            columns.extend(cols);
        }
        let p = columns.len();
        let mut a = vec![0.0; p * p];
        for i in 0..p {
            for j in 0..=i {
                let mut s = 0.0;
                for &(u, cu) in &columns[i] {
                    for &(v, cv) in &columns[j] {
                        s += cu * cv * self.gram_at(u, v);
                    }
                }
                a[i * p + j] = s;
            }
        }
        let b: Vec<f64> = columns
            .iter()
            .map(|col| col.iter().map(|&(u, c)| c * self.xty[u]).sum())
            .collect();
        let chol = Cholesky::new(a, p);
        let z = chol.forward(&b);
        Fit {
            absorb: self.absorb,
            n_absorbed: self.n_absorbed,
            columns,
            blocks,
            chol,
            z,
            m: self.m,
            n_layouts: self.n_layouts,
            n_conditions: self.n_conditions,
        }
    }
}

/// One model column as a combination of indicator columns.
type Column = Vec<(usize, f64)>;

/// A pivot smaller than this fraction of its column's squared norm (after
/// absorption) means the column is, to rounding, a combination of earlier
/// ones. Exact aliasing in a categorical design leaves pivots near 1e-15 of
/// the norm; genuinely estimable columns stay far above 1e-9.
const ALIAS_TOLERANCE: f64 = 1e-9;

/// `A = L Lᵀ` in the given column order, with aliased columns (zero
/// pivots) skipped: their rows and columns of `L` are zero.
#[derive(Debug, Clone)]
pub struct Cholesky {
    p: usize,
    /// Lower triangle, row-major `p × p`.
    l: Vec<f64>,
    aliased: Vec<bool>,
}

impl Cholesky {
    /// Factorises the symmetric positive semi-definite `a` (lower triangle
    /// read), row-major `p × p`.
    #[must_use]
    pub fn new(mut a: Vec<f64>, p: usize) -> Cholesky {
        let mut aliased = vec![false; p];
        for i in 0..p {
            for j in 0..=i {
                let (ri, rj) = (i * p, j * p);
                // Row-oriented (Cholesky–Banachiewicz): the dot product of
                // two contiguous rows of L, the inner loop that matters.
                let s = a[ri + j] - dot(&a[ri..ri + j], &a[rj..rj + j]);
                if i == j {
                    let norm = a[ri + i];
                    if aliased_pivot(s, norm) {
                        aliased[i] = true;
                        a[ri..ri + i + 1].fill(0.0);
                    } else {
                        a[ri + i] = s.sqrt();
                    }
                } else {
                    a[ri + j] = if aliased[j] { 0.0 } else { s / a[rj + j] };
                }
            }
        }
        Cholesky { p, l: a, aliased }
    }

    /// Which columns are aliased with earlier ones.
    #[must_use]
    pub fn aliased(&self) -> &[bool] {
        &self.aliased
    }

    /// Solves `L z = b` (z = 0 at aliased columns).
    #[must_use]
    pub fn forward(&self, b: &[f64]) -> Vec<f64> {
        let p = self.p;
        let mut z = vec![0.0; p];
        for i in 0..p {
            if self.aliased[i] {
                continue;
            }
            let d = dot(&self.l[i * p..i * p + i], &z[..i]);
            z[i] = (b[i] - d) / self.l[i * p + i];
        }
        z
    }

    /// Solves `Lᵀ x = z` (x = 0 at aliased columns).
    #[must_use]
    pub fn backward(&self, z: &[f64]) -> Vec<f64> {
        let p = self.p;
        let mut x = z.to_vec();
        for i in (0..p).rev() {
            if self.aliased[i] {
                x[i] = 0.0;
                continue;
            }
            x[i] /= self.l[i * p + i];
            let xi = x[i];
            for (xk, lik) in x[..i].iter_mut().zip(&self.l[i * p..i * p + i]) {
                *xk -= lik * xi;
            }
        }
        x
    }

    /// Solves `A x = b` on the non-aliased columns.
    #[must_use]
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        self.backward(&self.forward(b))
    }
}

/// A dot product with eight independent partial sums: a single running sum
/// is bound by the latency of each addition, and the factorisation of the
/// ~2,500 columns of a model with the interaction spends its time here.
fn dot(x: &[f64], y: &[f64]) -> f64 {
    let mut acc = [0.0f64; 8];
    let (xc, yc) = (x.chunks_exact(8), y.chunks_exact(8));
    let (xr, yr) = (xc.remainder(), yc.remainder());
    for (a, b) in xc.zip(yc) {
        for k in 0..8 {
            acc[k] += a[k] * b[k];
        }
    }
    let tail: f64 = xr.iter().zip(yr).map(|(a, b)| a * b).sum();
    acc.iter().sum::<f64>() + tail
}

fn aliased_pivot(pivot: f64, norm: f64) -> bool {
    norm <= 0.0 || pivot <= ALIAS_TOLERANCE * norm
}

/// A fitted model: the absorbed factor plus explicit columns in blocks.
#[derive(Debug, Clone)]
pub struct Fit {
    absorb: Absorb,
    n_absorbed: usize,
    columns: Vec<Column>,
    blocks: Vec<(Term, Range<usize>)>,
    chol: Cholesky,
    z: Vec<f64>,
    m: usize,
    n_layouts: usize,
    n_conditions: usize,
}

impl Fit {
    /// The explicit terms and their column ranges, in fitting order.
    #[must_use]
    pub fn blocks(&self) -> &[(Term, Range<usize>)] {
        &self.blocks
    }

    /// The column range of `term`.
    #[must_use]
    pub fn range(&self, term: Term) -> Range<usize> {
        self.blocks
            .iter()
            .find(|(t, _)| *t == term)
            .map(|(_, r)| r.clone())
            .unwrap_or_else(|| panic!("{term} is not in the model"))
    }

    /// The sum of squares of `term` given all columns before it.
    #[must_use]
    pub fn sequential_ss(&self, term: Term) -> f64 {
        self.z[self.range(term)].iter().map(|v| v * v).sum()
    }

    /// Degrees of freedom of `term` given all columns before it: its
    /// columns that are not aliased.
    #[must_use]
    pub fn df(&self, term: Term) -> usize {
        self.chol.aliased()[self.range(term)]
            .iter()
            .filter(|a| !**a)
            .count()
    }

    /// The number of aliased columns of `term`.
    #[must_use]
    pub fn n_aliased(&self, term: Term) -> usize {
        self.range(term).len() - self.df(term)
    }

    /// The rank of the whole design: absorbed levels plus estimable columns.
    #[must_use]
    pub fn rank(&self) -> usize {
        self.n_absorbed + self.chol.aliased().iter().filter(|a| !**a).count()
    }

    /// The coefficients of the explicit columns (0 where aliased).
    #[must_use]
    pub fn coefficients(&self) -> Vec<f64> {
        self.chol.backward(&self.z)
    }

    /// `(XᵀX)⁻¹ v` restricted to the explicit columns, after absorption:
    /// the unscaled covariance of the coefficients applied to `v`.
    #[must_use]
    pub fn solve(&self, v: &[f64]) -> Vec<f64> {
        self.chol.solve(v)
    }

    /// The number of explicit columns.
    #[must_use]
    pub fn n_columns(&self) -> usize {
        self.columns.len()
    }

    /// The condition-block coordinates (in the explicit columns) of the
    /// sum-coded row of condition level `c`: `e_c`, or `−1` on every
    /// condition column for the last level.
    #[must_use]
    pub fn condition_row(&self, c: usize) -> Vec<f64> {
        let mut x = vec![0.0; self.n_columns()];
        let r = self.range(Term::Condition);
        if c + 1 == self.n_conditions {
            x[r].fill(-1.0);
        } else {
            x[r.start + c] = 1.0;
        }
        x
    }

    /// Per-indicator effects `T β`: what each layout, condition and cell
    /// indicator adds to a prediction.
    fn indicator_effects(&self, beta: &[f64]) -> Vec<f64> {
        let mut e = vec![0.0; self.m];
        for (col, &b) in self.columns.iter().zip(beta) {
            for &(u, c) in col {
                e[u] += c * b;
            }
        }
        e
    }

    /// Residuals are computed directly (not as total minus explained) so the
    /// residual sum of squares keeps full relative precision; rounding in
    /// the coefficients only enters it to second order.
    #[must_use]
    pub fn residual_ss(&self, ds: &Dataset) -> f64 {
        let e = self.indicator_effects(&self.coefficients());
        let with_cells = self.m > self.n_layouts + self.n_conditions;
        let predict = |i: usize| {
            let (idx, k) = indicators(ds, i, with_cells);
            idx[..k].iter().map(|&u| e[u]).sum::<f64>()
        };
        let (groups, n_groups) = groups(ds, self.absorb);
        let partial: Vec<f64> = (0..ds.len()).map(|i| ds.y[i] - predict(i)).collect();
        let (_, level_mean) = group_means(&groups, n_groups, &partial);
        partial
            .iter()
            .zip(&groups)
            .map(|(r, &g)| {
                let r = r - level_mean[g as usize];
                r * r
            })
            .sum()
    }

    /// The mean, over the absorbed levels, of each level's average explicit
    /// row (`d̄` in [`super::emmeans`]): what the absorbed part of a
    /// prediction subtracts when averaged over a balanced grid.
    #[must_use]
    pub fn mean_level_row(&self, ds: &Dataset) -> Vec<f64> {
        let (groups, n_groups) = groups(ds, self.absorb);
        let (count, _) = group_means(&groups, n_groups, &ds.y);
        let with_cells = self.m > self.n_layouts + self.n_conditions;
        let mut w_ind = vec![0.0; self.m];
        for (i, &g) in groups.iter().enumerate() {
            let w = 1.0 / (n_groups as f64 * count[g as usize] as f64);
            let (idx, k) = indicators(ds, i, with_cells);
            for &u in &idx[..k] {
                w_ind[u] += w;
            }
        }
        self.columns
            .iter()
            .map(|col| col.iter().map(|&(u, c)| c * w_ind[u]).sum())
            .collect()
    }
}

/// Per-level counts and response means of the absorbed subject factor.
#[must_use]
pub fn subject_means(ds: &Dataset) -> (Vec<usize>, Vec<f64>) {
    group_means(&ds.subject, ds.n_subjects, &ds.y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// A small unbalanced design with a deterministic pseudo-random response.
    fn dataset(n_subjects: usize, n_layouts: usize, drop_every: usize) -> Dataset {
        let mut ds = Dataset {
            n_subjects,
            n_layouts,
            n_conditions: 5,
            ..Dataset::default()
        };
        let mut state = 12345u64;
        for s in 0..n_subjects {
            for l in 0..n_layouts {
                let k = s * n_layouts + l;
                if drop_every > 0 && k % drop_every == 3 {
                    continue;
                }
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let noise = (state >> 11) as f64 / (1u64 << 53) as f64;
                let c = ((state >> 7) % 5) as usize;
                ds.subject.push(s as u32);
                ds.layout.push(l as u32);
                ds.condition.push(c as u32);
                ds.y.push(2.0 + 0.1 * s as f64 - 0.05 * l as f64 + 0.2 * c as f64 + noise);
            }
        }
        ds
    }

    /// The dense sum-coded design matrix [1, subject, layout, condition,
    /// (condition:layout)], the reference the structured fit must match.
    fn dense_design(ds: &Dataset, with_cells: bool, drop_subject: bool) -> DMatrix<f64> {
        let (ns, nl, nc) = (ds.n_subjects, ds.n_layouts, ds.n_conditions);
        let sum_code = |level: usize, n: usize| -> Vec<f64> {
            (0..n - 1)
                .map(|j| {
                    if level == n - 1 {
                        -1.0
                    } else {
                        f64::from(u8::from(level == j))
                    }
                })
                .collect()
        };
        let rows: Vec<Vec<f64>> = (0..ds.len())
            .map(|i| {
                let mut r = vec![1.0];
                if !drop_subject {
                    r.extend(sum_code(ds.subject[i] as usize, ns));
                }
                let lc = sum_code(ds.layout[i] as usize, nl);
                let cc = sum_code(ds.condition[i] as usize, nc);
                r.extend(&lc);
                r.extend(&cc);
                if with_cells {
                    for a in &lc {
                        for b in &cc {
                            r.push(a * b);
                        }
                    }
                }
                r
            })
            .collect();
        DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
    }

    fn dense_rss(x: &DMatrix<f64>, y: &[f64]) -> f64 {
        let y = DVector::from_column_slice(y);
        let qr = x.clone().qr();
        let beta = qr
            .r()
            .solve_upper_triangular(&(qr.q().transpose() * &y))
            .unwrap();
        (&y - x * beta).norm_squared()
    }

    #[test]
    fn absorbed_fit_matches_dense_qr_residual_ss() {
        let ds = dataset(7, 9, 5);
        let proj = Projected::new(&ds, Absorb::Subject, false);
        let fit = proj.fit(&[Term::Layout, Term::Condition]);
        let dense = dense_rss(&dense_design(&ds, false, false), &ds.y);
        let rss = fit.residual_ss(&ds);
        assert!((rss - dense).abs() < 1e-10 * dense, "{rss} vs {dense}");
        assert_eq!(fit.rank(), 7 + 8 + 4);
    }

    #[test]
    fn sequential_ss_of_the_last_term_equals_the_drop_in_residual_ss() {
        let ds = dataset(40, 6, 4);
        let proj = Projected::new(&ds, Absorb::Subject, true);
        let full = proj.fit(&[Term::Layout, Term::Condition, Term::ConditionLayout]);
        let reduced = proj.fit(&[Term::Layout, Term::Condition]);
        let drop = reduced.residual_ss(&ds) - full.residual_ss(&ds);
        let ss = full.sequential_ss(Term::ConditionLayout);
        assert!((ss - drop).abs() < 1e-9 * ss, "{ss} vs {drop}");
        let dense = dense_rss(&dense_design(&ds, true, false), &ds.y);
        assert_eq!(full.n_aliased(Term::ConditionLayout), 0);
        assert!((full.residual_ss(&ds) - dense).abs() < 1e-10 * dense);
    }

    #[test]
    fn intercept_absorption_fits_the_model_without_subjects() {
        let ds = dataset(5, 8, 6);
        let fit =
            Projected::new(&ds, Absorb::Intercept, false).fit(&[Term::Layout, Term::Condition]);
        let dense = dense_rss(&dense_design(&ds, false, true), &ds.y);
        assert!((fit.residual_ss(&ds) - dense).abs() < 1e-10 * dense);
        assert_eq!(fit.rank(), 1 + 7 + 4);
    }

    #[test]
    fn confounded_condition_is_found_aliased() {
        // Condition follows layout exactly: its columns add nothing.
        let mut ds = dataset(4, 10, 0);
        for i in 0..ds.len() {
            ds.condition[i] = ds.layout[i] % 5;
        }
        let fit = Projected::new(&ds, Absorb::Subject, false).fit(&[Term::Layout, Term::Condition]);
        assert_eq!(fit.n_aliased(Term::Condition), 4);
        assert_eq!(fit.n_aliased(Term::Layout), 0);
    }

    #[test]
    fn cholesky_solves_and_skips_dependent_columns() {
        // Columns: x, 2x, y — the second is aliased.
        let x = [1.0, 2.0, 3.0, 4.0];
        let y = [1.0, 0.0, 1.0, 5.0];
        let cols = [x.to_vec(), x.iter().map(|v| 2.0 * v).collect(), y.to_vec()];
        let mut a = vec![0.0; 9];
        for i in 0..3 {
            for j in 0..3 {
                a[i * 3 + j] = cols[i].iter().zip(&cols[j]).map(|(p, q)| p * q).sum();
            }
        }
        let ch = Cholesky::new(a.clone(), 3);
        assert_eq!(ch.aliased(), [false, true, false]);
        let b = [1.0, 7.0, 2.0];
        let sol = ch.solve(&b);
        assert_eq!(sol[1], 0.0);
        // The non-aliased 2×2 system is solved exactly.
        for i in [0, 2] {
            let r = a[i * 3] * sol[0] + a[i * 3 + 2] * sol[2];
            assert!((r - b[i]).abs() < 1e-12);
        }
    }
}
