//! The three-way ANOVA table: subject, layout and condition (and
//! optionally condition × layout) with type I, II or III sums of squares.
//!
//! - **Type III** (default; MATLAB's `anovan`, R's `car::Anova(type = 3)`
//!   with `contr.sum`): each term given all others, sum-to-zero coded.
//! - **Type II**: each term given all terms that do not contain it.
//! - **Type I**: sequential, in the order subject, layout, condition,
//!   condition:layout (R's `anova(lm(...))`).
//!
//! With main effects only, types II and III coincide; with balanced data
//! all three do. The model comparisons are chosen here; the fitting is
//! [`super::model`].

use statrs::function::beta::beta_reg;

use super::model::{Absorb, Dataset, Fit, Projected, Term};

/// Which sums of squares the table reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SsType {
    /// Sequential, in the order subject, layout, condition, condition:layout.
    I,
    /// Each term adjusted for the terms that do not contain it.
    II,
    /// Each term adjusted for all others, sum-to-zero contrasts.
    #[default]
    III,
}

impl std::str::FromStr for SsType {
    type Err = String;

    /// `1`, `2` or `3` (`--ss-type`).
    fn from_str(s: &str) -> Result<SsType, String> {
        s.parse::<u8>()
            .ok()
            .and_then(SsType::from_number)
            .ok_or_else(|| format!("expected 1, 2 or 3, got {s:?}"))
    }
}

impl SsType {
    /// 1, 2 or 3.
    #[must_use]
    pub fn number(self) -> u8 {
        match self {
            SsType::I => 1,
            SsType::II => 2,
            SsType::III => 3,
        }
    }

    /// The type for 1, 2 or 3.
    #[must_use]
    pub fn from_number(n: u8) -> Option<SsType> {
        match n {
            1 => Some(SsType::I),
            2 => Some(SsType::II),
            3 => Some(SsType::III),
            _ => None,
        }
    }
}

/// Why the ANOVA could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// Some columns of a term are linear combinations of earlier terms, so
    /// the design cannot separate them.
    #[error("the design is rank-deficient: {aliased} of the {columns} degrees of freedom of {term} are aliased with {} (the trials do not separate these factors)", earlier_names(.earlier))]
    Aliased {
        /// The term with aliased columns (the first in model order).
        term: Term,
        /// Its aliased columns.
        aliased: usize,
        /// Its columns.
        columns: usize,
        /// The terms before it in model order.
        earlier: Vec<Term>,
    },
    /// Type III sums of squares of a design that aliases part of
    /// condition × layout: each term given all others is not defined when
    /// some of the interaction's columns are combinations of the others.
    #[error("type III sums of squares are not defined for this design: {aliased} of the {columns} degrees of freedom of condition:layout are aliased with subject, layout and condition (with assignment = \"latin-square\" each condition × layout cell is seen by one group of subjects); use --ss-type 2 or 1, which test the estimable rest as R's anova() and car::Anova(type = 2) do, or collect the data with assignment = \"random\" in the experiment file")]
    AliasedTypeIII {
        /// Aliased columns of the interaction.
        aliased: usize,
        /// Its columns.
        columns: usize,
    },
    /// The interaction needs every condition × layout cell observed.
    #[error("condition:layout cannot be estimated: {empty} condition × layout cell{} without trials, e.g. layout {layout} in {condition}", if *empty == 1 { "" } else { "s" })]
    EmptyCells {
        /// Number of empty cells.
        empty: usize,
        /// An example layout id.
        layout: String,
        /// The condition of the example.
        condition: String,
    },
    /// The model fits every trial exactly (e.g. every search time equal,
    /// or equal within each subject and condition): there is no error
    /// variance to test against.
    #[error(
        "the residual sum of squares is 0 (within rounding error: {residual_ss:.3e} of a total \
         {total_ss:.3e}): the model fits every trial exactly, so no F test is defined; check \
         that the search times were recorded (identical values are often a unit or export \
         error)"
    )]
    NoResidualVariance {
        /// Residual sum of squares.
        residual_ss: f64,
        /// Total sum of squares about the mean.
        total_ss: f64,
    },
    /// As many parameters as trials: nothing is left to estimate the error.
    #[error("no residual degrees of freedom: {n} trials and {rank} model parameters{hint}")]
    NoResidualDf {
        /// Trials.
        n: usize,
        /// Model rank.
        rank: usize,
        /// A hint about the cause.
        hint: &'static str,
    },
}

/// Below this share of the data's total sum of squares the residual sum of
/// squares is taken as zero (rounding error of an exact fit).
pub const RESIDUAL_SS_REL_TOLERANCE: f64 = 1e-10;

fn earlier_names(terms: &[Term]) -> String {
    match terms {
        [] => String::new(),
        [one] => one.name().to_string(),
        [init @ .., last] => {
            let init: Vec<&str> = init.iter().map(|t| t.name()).collect();
            format!("{} and {}", init.join(", "), last.name())
        }
    }
}

/// One row of the ANOVA table.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TermRow {
    /// The term.
    pub term: Term,
    /// Sum of squares.
    pub ss: f64,
    /// Degrees of freedom.
    pub df: usize,
    /// Mean square, `ss / df`.
    pub ms: f64,
    /// F ratio against the residual mean square.
    pub f: f64,
    /// Upper-tail p value of `f`.
    pub p: f64,
    /// Partial η², `ss / (ss + residual ss)`.
    pub partial_eta_sq: f64,
    /// Generalised η² (Olejnik & Algina 2003) with subject, layout and the
    /// terms containing layout as measured factors and condition as
    /// manipulated: `ss / (δ·ss + Σ measured ss + residual ss)`, δ = 0 for
    /// a measured term and 1 for condition (the `afex`/`ez` formula).
    pub generalized_eta_sq: f64,
    /// Degrees of freedom of the term that the design aliases with the
    /// terms it is adjusted for, dropped as R's `anova()` and
    /// `car::Anova(type = 2)` drop them (`df` counts the rest); 0 in a
    /// design that separates every term.
    pub aliased_df: usize,
}

/// The residual (error) row.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ResidualRow {
    /// Residual sum of squares.
    pub ss: f64,
    /// Residual degrees of freedom.
    pub df: usize,
    /// Residual mean square (the error variance estimate).
    pub ms: f64,
}

/// The total row: the sum of squares about the grand mean.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TotalRow {
    /// Total (corrected) sum of squares.
    pub ss: f64,
    /// `n − 1`.
    pub df: usize,
}

/// An ANOVA table.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AnovaTable {
    /// 1, 2 or 3.
    pub ss_type: u8,
    /// One row per term, in model order.
    pub terms: Vec<TermRow>,
    /// The residual row.
    pub residual: ResidualRow,
    /// The total row.
    pub total: TotalRow,
}

impl AnovaTable {
    /// The row of `term`, if it is in the model.
    #[must_use]
    pub fn term(&self, term: Term) -> Option<&TermRow> {
        self.terms.iter().find(|r| r.term == term)
    }
}

/// Upper tail of the F distribution, `P(F(df1, df2) > f)`, from the
/// regularized incomplete beta function directly, which keeps its relative
/// precision for very small p (`1 − cdf` would not).
#[must_use]
pub fn f_upper_tail(f: f64, df1: f64, df2: f64) -> f64 {
    if f.is_nan() {
        return f64::NAN;
    }
    if f <= 0.0 {
        return 1.0;
    }
    if f.is_infinite() {
        return 0.0;
    }
    // statrs panics outside its domain; a degenerate fit's NaN or zero df
    // gives NaN here, never an abort.
    if !(df1 > 0.0 && df2 > 0.0 && df1.is_finite() && df2.is_finite()) {
        return f64::NAN;
    }
    beta_reg(df2 / 2.0, df1 / 2.0, df2 / (df2 + df1 * f))
}

/// The explicit (non-absorbed) terms, in model order.
fn explicit_terms(interaction: bool) -> Vec<Term> {
    let mut t = vec![Term::Layout, Term::Condition];
    if interaction {
        t.push(Term::ConditionLayout);
    }
    t
}

/// Fails with the first main-effect term that has aliased columns, and with
/// an interaction that is aliased entirely, or in part under type III. An
/// interaction aliased in part is tested on its estimable columns.
fn check_aliasing(fit: &Fit, ss_type: SsType) -> Result<(), ModelError> {
    let mut earlier = vec![Term::Subject];
    for (term, cols) in fit.blocks() {
        let aliased = fit.n_aliased(*term);
        let partial_interaction = *term == Term::ConditionLayout && aliased < cols.len();
        if aliased > 0 && partial_interaction && ss_type == SsType::III {
            return Err(ModelError::AliasedTypeIII {
                aliased,
                columns: cols.len(),
            });
        }
        if aliased > 0 && !partial_interaction {
            return Err(ModelError::Aliased {
                term: *term,
                aliased,
                columns: cols.len(),
                earlier,
            });
        }
        earlier.push(*term);
    }
    Ok(())
}

/// Fails if some condition × layout cell has no trials.
fn check_cells(
    ds: &Dataset,
    layout_ids: &[String],
    condition_names: &[&str],
) -> Result<(), ModelError> {
    let nc = ds.n_conditions;
    let mut seen = vec![false; ds.n_layouts * nc];
    for i in 0..ds.len() {
        seen[ds.layout[i] as usize * nc + ds.condition[i] as usize] = true;
    }
    let empty = seen.iter().filter(|s| !**s).count();
    match seen.iter().position(|s| !*s) {
        None => Ok(()),
        Some(k) => Err(ModelError::EmptyCells {
            empty,
            layout: layout_ids[k / nc].clone(),
            condition: condition_names[k % nc].to_string(),
        }),
    }
}

/// The sums of squares and dfs the table is built from, before F and p.
struct Partition {
    /// Term, SS, df.
    ss: Vec<(Term, f64, usize)>,
    residual_ss: f64,
    residual_df: usize,
}

/// Computes the ANOVA table of `ds` (with level names for messages).
/// `within` is `ds` projected with subjects absorbed, with cells when
/// `interaction` (shared with [`super::emmeans`], as it is the costly part).
///
/// # Errors
/// [`ModelError`] for empty interaction cells, aliased terms, or no
/// residual degrees of freedom.
pub fn anova(
    ds: &Dataset,
    within: &Projected,
    ss_type: SsType,
    interaction: bool,
    layout_ids: &[String],
    condition_names: &[&str],
) -> Result<AnovaTable, ModelError> {
    if interaction {
        check_cells(ds, layout_ids, condition_names)?;
    }
    let explicit = explicit_terms(interaction);
    let full = within.fit(&explicit);
    check_aliasing(&full, ss_type)?;
    let n = ds.len();
    let rank = full.rank();
    if rank >= n {
        return Err(ModelError::NoResidualDf {
            n,
            rank,
            hint: if interaction {
                " (condition:layout needs several subjects per condition × layout cell)"
            } else {
                ""
            },
        });
    }
    let residual_ss = full.residual_ss(ds);
    let residual_df = n - rank;
    // A model that fits every trial exactly leaves no error to test
    // against: F would be infinite and p undefined (R's car::Anova refuses
    // too). Within rounding error of the data's own spread counts as exact.
    let mean = ds.y.iter().sum::<f64>() / n as f64;
    let total_ss: f64 = ds.y.iter().map(|y| (y - mean) * (y - mean)).sum();
    if residual_ss.is_nan() || residual_ss <= RESIDUAL_SS_REL_TOLERANCE * total_ss {
        return Err(ModelError::NoResidualVariance {
            residual_ss,
            total_ss,
        });
    }

    // The sum of squares of a term as the last block of a fit in which it
    // follows exactly the terms it is adjusted for.
    let last = |order: &[Term]| {
        let fit = within.fit(order);
        let t = *order.last().expect("non-empty");
        (fit.sequential_ss(t), fit.df(t))
    };
    // Subject is absorbed, so its adjusted SS is the rise in residual SS
    // when it is left out (both residual sums computed from residuals), on
    // the rise in rank: an interaction aliased with subject takes some of
    // subject's df.
    let subject_adjusted = || {
        let without = Projected::new(ds, Absorb::Intercept, interaction).fit(&explicit);
        (without.residual_ss(ds) - residual_ss, rank - without.rank())
    };
    let (sub, lay, con, cl) = (
        Term::Subject,
        Term::Layout,
        Term::Condition,
        Term::ConditionLayout,
    );
    let mut ss = Vec::new();
    match ss_type {
        SsType::I => {
            let (count, mean) = super::model::subject_means(ds);
            let grand = ds.y.iter().sum::<f64>() / n as f64;
            let between: f64 = count
                .iter()
                .zip(&mean)
                .map(|(&k, m)| k as f64 * (m - grand).powi(2))
                .sum();
            ss.push((sub, between, ds.n_subjects - 1));
            for &t in &explicit {
                ss.push((t, full.sequential_ss(t), full.df(t)));
            }
        }
        SsType::II => {
            let (s, d) = subject_adjusted();
            ss.push((sub, s, d));
            let (s, d) = last(&[con, lay]);
            ss.push((lay, s, d));
            let (s, d) = last(&[lay, con]);
            ss.push((con, s, d));
            if interaction {
                ss.push((cl, full.sequential_ss(cl), full.df(cl)));
            }
        }
        SsType::III => {
            let (s, d) = subject_adjusted();
            ss.push((sub, s, d));
            if interaction {
                let (s, d) = last(&[con, cl, lay]);
                ss.push((lay, s, d));
                let (s, d) = last(&[lay, cl, con]);
                ss.push((con, s, d));
                ss.push((cl, full.sequential_ss(cl), full.df(cl)));
            } else {
                let (s, d) = last(&[con, lay]);
                ss.push((lay, s, d));
                let (s, d) = last(&[lay, con]);
                ss.push((con, s, d));
            }
        }
    }
    Ok(table(
        Partition {
            ss,
            residual_ss,
            residual_df,
        },
        ss_type,
        ds,
    ))
}

/// Whether `term` is a measured (not manipulated) factor for generalised
/// η²: subjects and layouts are sampled, condition is assigned.
#[must_use]
pub fn is_measured(term: Term) -> bool {
    term != Term::Condition
}

/// Generalised η² of each term of `ss` (term, SS) with `residual_ss`
/// (Olejnik & Algina 2003, as `afex` computes it).
#[must_use]
pub fn generalized_eta_sq(ss: &[(Term, f64)], residual_ss: f64) -> Vec<f64> {
    let measured: f64 = ss
        .iter()
        .filter(|(t, _)| is_measured(*t))
        .map(|(_, s)| s)
        .sum();
    ss.iter()
        .map(|&(t, s)| {
            let own = if is_measured(t) { 0.0 } else { s };
            s / (own + measured + residual_ss)
        })
        .collect()
}

fn table(part: Partition, ss_type: SsType, ds: &Dataset) -> AnovaTable {
    let ms_res = part.residual_ss / part.residual_df as f64;
    let ges = generalized_eta_sq(
        &part.ss.iter().map(|&(t, s, _)| (t, s)).collect::<Vec<_>>(),
        part.residual_ss,
    );
    let terms = part
        .ss
        .into_iter()
        .zip(ges)
        .map(|((term, ss, df), generalized_eta_sq)| {
            let columns = match term {
                Term::Subject => ds.n_subjects - 1,
                Term::Layout => ds.n_layouts - 1,
                Term::Condition => ds.n_conditions - 1,
                Term::ConditionLayout => (ds.n_layouts - 1) * (ds.n_conditions - 1),
            };
            let ms = ss / df as f64;
            let f = ms / ms_res;
            TermRow {
                term,
                ss,
                df,
                ms,
                f,
                p: f_upper_tail(f, df as f64, part.residual_df as f64),
                partial_eta_sq: ss / (ss + part.residual_ss),
                generalized_eta_sq,
                aliased_df: columns - df,
            }
        })
        .collect();
    let n = ds.len();
    let grand = ds.y.iter().sum::<f64>() / n as f64;
    let total_ss = ds.y.iter().map(|v| (v - grand).powi(2)).sum();
    AnovaTable {
        ss_type: ss_type.number(),
        terms,
        residual: ResidualRow {
            ss: part.residual_ss,
            df: part.residual_df,
            ms: ms_res,
        },
        total: TotalRow {
            ss: total_ss,
            df: n - 1,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f_upper_tail_matches_known_values() {
        // R: pf(2.63, 4, 371, lower.tail = FALSE) and pf(100, 3, 50,
        // lower.tail = FALSE), the latter far below what 1 − cdf resolves.
        let p = f_upper_tail(2.63, 4.0, 371.0);
        assert!((p / 0.034_181_651_452_6 - 1.0).abs() < 1e-10, "{p}");
        let tiny = f_upper_tail(100.0, 3.0, 50.0);
        assert!((tiny / 3.965_655_749_24e-21 - 1.0).abs() < 1e-9, "{tiny}");
        assert_eq!(f_upper_tail(0.0, 3.0, 50.0), 1.0);
    }
}
