//! Writing an [`Analysis`]: `report.md` (tables and APA-style sentences to
//! paste into a paper), `report.json`, `conditions.csv`, `anova.csv`,
//! `pairwise.csv`, `accuracy.csv`, and the figure as `conditions.png` and `conditions.svg`;
//! plus the plain-text tables printed to the terminal.
//!
//! All files are rendered in memory first, then written together with
//! [`crate::atomic::write_files`], so a failure leaves no half-written
//! report and an earlier report is only replaced by a complete one.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::anova::TermRow;
use super::model::Term;
use super::{plot, Analysis, AnalysisError, ALPHA};

/// The files [`write_all`] writes, in order.
pub const OUTPUT_FILES: [&str; 10] = [
    "report.md",
    "report.json",
    "conditions.csv",
    "anova.csv",
    "pairwise.csv",
    "accuracy.csv",
    "conditions.png",
    "conditions.svg",
    "distribution.png",
    "distribution.svg",
];

/// The mixed model's contrasts, written beside [`OUTPUT_FILES`] when
/// `--model lmm` fitted one.
pub const LMM_PAIRWISE_FILE: &str = "lmm_pairwise.csv";

/// A p value in APA style: `p = .035`, `p < .001`.
#[must_use]
pub fn apa_p(p: f64) -> String {
    if p < 0.001 {
        "p < .001".to_string()
    } else if p >= 1.0 {
        // A Holm-adjusted p capped at 1.
        "p = 1".to_string()
    } else {
        let s = format!("{p:.3}");
        if s == "1.000" {
            "p > .999".to_string()
        } else {
            format!("p = {}", s.trim_start_matches('0'))
        }
    }
}

/// A proportion without the leading zero (APA, for values that cannot
/// exceed 1): `.062`.
fn no_leading_zero(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if let Some(rest) = s.strip_prefix("0.") {
        format!(".{rest}")
    } else if let Some(rest) = s.strip_prefix("-0.") {
        format!("-.{rest}")
    } else {
        s
    }
}

/// A p value for a table cell: `.035`, `< .001`.
fn p_cell(p: f64) -> String {
    apa_p(p)
        .trim_start_matches("p ")
        .trim_start_matches("= ")
        .to_string()
}

/// "F(4, 371) = 2.63, p = .035".
#[must_use]
pub fn apa_f(row: &TermRow, residual_df: usize) -> String {
    format!(
        "F({}, {}) = {:.2}, {}",
        row.df,
        residual_df,
        row.f,
        apa_p(row.p)
    )
}

fn term_phrase(term: Term) -> &'static str {
    match term {
        Term::Subject => "The main effect of subject",
        Term::Layout => "The main effect of layout",
        Term::Condition => "The main effect of condition",
        Term::ConditionLayout => "The condition × layout interaction",
    }
}

fn unit(a: &Analysis) -> &'static str {
    if a.options.log_rt {
        "ln s"
    } else {
        "s"
    }
}

fn ss_type_roman(n: u8) -> &'static str {
    match n {
        1 => "I",
        2 => "II",
        _ => "III",
    }
}

fn opt(v: Option<f64>, decimals: usize) -> String {
    v.map_or_else(|| "–".to_string(), |v| format!("{v:.decimals$}"))
}

/// "6 sessions pooled (sessions 1 and 2)", "1 session".
fn sessions_phrase(a: &Analysis) -> String {
    let n = a.n_sessions;
    let mut s = format!("{n} session{}", if n == 1 { "" } else { "s" });
    if n > 1 {
        s.push_str(" pooled");
    }
    match a.sessions.as_slice() {
        [] => {}
        [one] => {
            let _ = write!(s, " (session {one})");
        }
        [init @ .., last] => {
            let _ = write!(s, " (sessions {} and {last})", init.join(", "));
        }
    }
    s
}

/// Sentences on the df the design aliases, one per term that has any.
fn aliased_notes(t: &super::anova::AnovaTable) -> Vec<String> {
    t.terms
        .iter()
        .filter(|r| r.aliased_df > 0)
        .map(|r| {
            let with = match r.term {
                Term::ConditionLayout => "subject, layout and condition",
                _ => "condition:layout",
            };
            format!(
                "{} of the {} degrees of freedom of {} are aliased with {with} in this design and were dropped: {} is tested on the remaining {}, as R's anova() and car::Anova(type = 2) do.",
                r.aliased_df,
                r.aliased_df + r.df,
                r.term,
                r.term,
                r.df
            )
        })
        .collect()
}

/// `[1.234, 2.345]`, or `–` where there is no interval.
fn interval(ci: Option<[f64; 2]>) -> String {
    ci.map_or("–".to_string(), |c| format!("[{:.3}, {:.3}]", c[0], c[1]))
}

/// "S05: 12 of 20 hits; S09: 13 of 20 hits", for the subjects
/// `--min-accuracy` excluded.
fn subjects_with_rates(subjects: &[super::exclusions::SubjectAccuracy]) -> String {
    let items: Vec<String> = subjects
        .iter()
        .map(|s| format!("{}: {} of {} hits", s.subject, s.hits, s.trials))
        .collect();
    items.join("; ")
}

/// What follows "Excluded:" in the report: every reason, in the order
/// the exclusions are applied.
fn excluded_phrase(a: &Analysis) -> String {
    let e = &a.excluded;
    let mut parts = Vec::new();
    if let Some(min) = a.options.min_accuracy {
        let k = e.min_accuracy_subjects.len();
        parts.push(if k == 0 {
            format!("no subject with a hit rate below {min}")
        } else {
            format!(
                "{} trial{} of {k} subject{} with a hit rate below {min} ({})",
                e.min_accuracy,
                if e.min_accuracy == 1 { "" } else { "s" },
                if k == 1 { "" } else { "s" },
                subjects_with_rates(&e.min_accuracy_subjects)
            )
        });
    }
    let mut misses = format!("{} miss{}", e.misses, if e.misses == 1 { "" } else { "es" });
    if a.options.include_misses {
        misses += " without a search time";
    }
    parts.push(misses);
    if let Some(max) = a.options.max_rt_s {
        parts.push(format!("{} longer than {max} s", e.max_rt));
    }
    if let Some(min) = a.options.min_rt_s {
        parts.push(format!("{} shorter than {min} s (anticipations)", e.min_rt));
    }
    if e.implausible > 0 {
        parts.push(format!(
            "{} implausible (over {} s, a recording error)",
            e.implausible,
            super::MAX_PLAUSIBLE_RT_S
        ));
    }
    if let Some(k) = a.options.trim_sd {
        parts.push(format!(
            "{} more than {k} SDs from their subject's mean{}",
            e.trim_sd,
            if a.options.log_rt { " of ln rt_s" } else { "" }
        ));
    }
    parts.join(", ")
}

/// With `--trim-sd`: how the trim was made, and the subjects it could
/// not trim.
/// Exclusions broken down by condition, when any trial was excluded: a
/// per-subject trim or a time limit removes more from slow conditions, and
/// a reader must see where the removed trials came from.
fn exclusions_markdown(s: &mut String, a: &Analysis) {
    let rows = &a.excluded.by_condition;
    if rows.iter().all(|r| r.analysed == r.trials) {
        return;
    }
    let _ = writeln!(
        s,
        "Exclusions by condition (each trial counted under the first reason that applies, in the order of the columns):\n"
    );
    let _ = writeln!(
        s,
        "| Condition | Trials | Subject accuracy | Misses | Implausible | Over max RT | Under min RT | Trimmed | Analysed | Excluded |"
    );
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.1}% |",
            r.condition,
            r.trials,
            r.min_accuracy,
            r.misses,
            r.implausible,
            r.max_rt,
            r.min_rt,
            r.trim_sd,
            r.analysed,
            100.0 * r.excluded_share()
        );
    }
    s.push('\n');
}

fn trim_note(a: &Analysis) -> Option<String> {
    let k = a.options.trim_sd?;
    let mut note = format!(
        "The {k}-SD trim was made once per subject, on {} of the trials left after the other exclusions (sample SD, n − 1).",
        if a.options.log_rt { "ln rt_s" } else { "the search times" }
    );
    let untrimmed = &a.excluded.trim_sd_untrimmed_subjects;
    if !untrimmed.is_empty() {
        let n = untrimmed.len();
        let _ = write!(
            note,
            " Subject{} {} had fewer than {} trials left and {} not trimmed.",
            if n == 1 { "" } else { "s" },
            super::join_and(untrimmed),
            super::exclusions::MIN_TRIALS_TO_TRIM,
            if n == 1 { "was" } else { "were" }
        );
    }
    Some(note)
}

/// The accuracy table of the Markdown report.
fn accuracy_markdown(s: &mut String, a: &Analysis) {
    let t = &a.accuracy;
    let misclicks = t.misclicks_per_trial.is_some();
    let _ = writeln!(s, "\n## Accuracy by condition\n\nOver the {}.\n", t.basis);
    let _ = writeln!(
        s,
        "| Condition | Trials | Hits | Hit rate |{}",
        if misclicks {
            " Misclicks per trial |"
        } else {
            ""
        }
    );
    let _ = writeln!(
        s,
        "|---|---:|---:|---:|{}",
        if misclicks { "---:|" } else { "" }
    );
    let rows = t.rows();
    for (name, trials, hits, rate, per_trial) in rows {
        let _ = write!(
            s,
            "| {name} | {trials} | {hits} | {} |",
            no_leading_zero(rate, 3)
        );
        if let Some(m) = per_trial {
            let _ = write!(s, " {m:.3} |");
        }
        s.push('\n');
    }
    if !misclicks {
        let _ = writeln!(
            s,
            "\nMisclicks are not shown: {} of the {} trials come from files without a `misclicks` column.",
            t.trials_without_misclicks, t.trials
        );
    }
}

/// The Markdown report.
#[must_use]
pub fn markdown(a: &Analysis) -> String {
    let mut s = String::new();
    let u = unit(a);
    let _ = writeln!(s, "# Search-time analysis\n");
    let _ = writeln!(s, "## Participants\n\n{}\n", a.participants.text);
    let excluded = excluded_phrase(a);
    let _ = writeln!(
        s,
        "{} trials read from {} file{}; {} analysed ({} subjects, {} layouts, {}). Excluded: {excluded}.\n",
        a.n_trials,
        a.files.len(),
        if a.files.len() == 1 { "" } else { "s" },
        a.n_analysed,
        a.n_subjects,
        a.n_layouts,
        sessions_phrase(a),
    );
    if let Some(note) = trim_note(a) {
        let _ = writeln!(s, "{note}\n");
    }
    exclusions_markdown(&mut s, a);

    if let Some(note) = non_trial_note(a) {
        let _ = writeln!(s, "{note}\n");
    }
    if !a.torn_lines.is_empty() {
        let torn: Vec<String> = a
            .torn_lines
            .iter()
            .map(|t| format!("{} ({} bytes)", t.path.display(), t.bytes))
            .collect();
        let _ = writeln!(
            s,
            "A torn last line (a crash while writing) was left out, as `run --resume` would move it aside: {}.\n",
            torn.join(", ")
        );
    }
    if let Some(note) = declined_note(a) {
        let _ = writeln!(s, "{note}.\n");
    }
    let _ = writeln!(s, "## Search time by condition\n");
    let published = a.conditions.iter().any(|r| r.published_mean_s.is_some());
    let geometric = a.options.log_rt;
    let _ = writeln!(
        s,
        "| Condition | n | Mean (s) | SD (s) | SE (s) | 95% CI (s) |{}{}",
        if geometric {
            " Geometric mean (s) | 95% CI (s) |"
        } else {
            ""
        },
        if published { " Su (2005) (s) |" } else { "" }
    );
    let _ = writeln!(
        s,
        "|---|---:|---:|---:|---:|---:|{}{}",
        if geometric { "---:|---:|" } else { "" },
        if published { "---:|" } else { "" }
    );
    for r in &a.conditions {
        let _ = write!(
            s,
            "| {} | {} | {:.3} | {} | {} | {} |",
            r.condition,
            r.n,
            r.mean_s,
            opt(r.sd_s, 3),
            opt(r.se_s, 3),
            interval(r.ci95_s)
        );
        if geometric {
            let _ = write!(
                s,
                " {} | {} |",
                opt(r.geometric_mean_s, 3),
                interval(r.geometric_ci95_s)
            );
        }
        if published {
            let _ = write!(s, " {} |", opt(r.published_mean_s, 2));
        }
        s.push('\n');
    }
    if geometric {
        let _ = writeln!(
            s,
            "\nThe geometric mean is exp(mean of ln rt_s); its interval is the 95% CI of the mean of ln rt_s, back-transformed."
        );
    }
    accuracy_markdown(&mut s, a);

    let t = &a.anova;
    let _ = writeln!(
        s,
        "\n## ANOVA (type {} sums of squares{})\n",
        ss_type_roman(t.ss_type),
        match t.ss_type {
            1 => ", sequential: subject, layout, condition",
            3 => ", sum-to-zero contrasts",
            _ => "",
        }
    );
    let _ = writeln!(
        s,
        "Response: {}.\n",
        if a.options.log_rt {
            "ln(search time in s)"
        } else {
            "search time in s"
        }
    );
    let _ = writeln!(
        s,
        "| Source | SS | df | MS | F | p | partial η² | generalised η² |"
    );
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|---:|");
    for r in &t.terms {
        let _ = writeln!(
            s,
            "| {} | {:.3} | {} | {:.4} | {:.2} | {} | {} | {} |",
            r.term,
            r.ss,
            r.df,
            r.ms,
            r.f,
            p_cell(r.p),
            no_leading_zero(r.partial_eta_sq, 3),
            no_leading_zero(r.generalized_eta_sq, 3)
        );
    }
    let _ = writeln!(
        s,
        "| Residual | {:.3} | {} | {:.4} | | | | |",
        t.residual.ss, t.residual.df, t.residual.ms
    );
    let _ = writeln!(
        s,
        "| Total | {:.3} | {} | | | | | |\n",
        t.total.ss, t.total.df
    );
    let _ = writeln!(
        s,
        "Generalised η² (Olejnik & Algina 2003) treats subject, layout and condition:layout as measured factors and condition as manipulated.\n"
    );
    for note in aliased_notes(t) {
        let _ = writeln!(s, "**Note:** {note}\n");
    }
    for r in &t.terms {
        let _ = writeln!(
            s,
            "{} was {}significant, {}, partial η² = {}.",
            term_phrase(r.term),
            if r.p < ALPHA { "" } else { "not " },
            apa_f(r, t.residual.df),
            no_leading_zero(r.partial_eta_sq, 3)
        );
    }

    let _ = writeln!(
        s,
        "\n## Pairwise comparisons\n\nEstimated marginal means of condition from the additive model (subject + layout + condition), averaged over subjects and layouts; t tests on {} residual df, Holm-corrected over {} pairs.\n",
        a.pairwise.first().map_or(0, |c| c.df),
        a.pairwise.len()
    );
    let back = if geometric {
        " Geometric mean (s) | 95% CI (s) |"
    } else {
        ""
    };
    let _ = writeln!(
        s,
        "| Condition | EMM ({u}) | SE ({u}) | 95% CI ({u}) |{back}"
    );
    let _ = writeln!(
        s,
        "|---|---:|---:|---:|{}",
        if geometric { "---:|---:|" } else { "" }
    );
    for m in &a.emmeans {
        let _ = write!(
            s,
            "| {} | {:.3} | {:.3} | [{:.3}, {:.3}] |",
            m.condition, m.emm, m.se, m.ci95[0], m.ci95[1]
        );
        if geometric {
            let _ = write!(
                s,
                " {} | {} |",
                opt(m.geometric_mean_s, 3),
                interval(m.geometric_ci95_s)
            );
        }
        s.push('\n');
    }
    let ratio = if geometric {
        " Ratio | 95% CI (ratio) |"
    } else {
        ""
    };
    let _ = writeln!(
        s,
        "\n| Contrast | Difference ({u}) | SE ({u}) | 95% CI ({u}) | t | p | p (Holm) |{ratio}"
    );
    let _ = writeln!(
        s,
        "|---|---:|---:|---:|---:|---:|---:|{}",
        if geometric { "---:|---:|" } else { "" }
    );
    for c in &a.pairwise {
        let _ = write!(
            s,
            "| {} − {} | {:.3} | {:.3} | [{:.3}, {:.3}] | {:.2} | {} | {} |",
            c.a,
            c.b,
            c.estimate,
            c.se,
            c.ci95[0],
            c.ci95[1],
            c.t,
            p_cell(c.p),
            p_cell(c.p_holm)
        );
        if geometric {
            let _ = write!(s, " {} | {} |", opt(c.ratio, 3), interval(c.ratio_ci95));
        }
        s.push('\n');
    }
    if geometric {
        let _ = writeln!(
            s,
            "\nOn the log scale a marginal mean back-transforms to a geometric mean (s) and a difference to the ratio of two geometric means; their intervals are the log-scale ones, back-transformed."
        );
    }
    s.push('\n');
    let significant: Vec<_> = a.pairwise.iter().filter(|c| c.p_holm < ALPHA).collect();
    if significant.is_empty() {
        let _ = writeln!(
            s,
            "No pairwise difference was significant after Holm correction."
        );
    }
    for c in significant {
        let (fast, slow, d) = if c.estimate < 0.0 {
            (c.a, c.b, -c.estimate)
        } else {
            (c.b, c.a, c.estimate)
        };
        // On the log scale a difference is a ratio of geometric means.
        let by = if a.options.log_rt {
            format!("by a factor of {:.3}", d.exp())
        } else {
            format!("by {d:.3} s")
        };
        let _ = writeln!(
            s,
            "Search was faster in {fast} than in {slow} {by}, t({}) = {:.2}, {} (Holm-corrected).",
            c.df,
            c.t.abs(),
            apa_p(c.p_holm)
        );
    }
    if let Some(m) = &a.lmm {
        lmm_markdown(&mut s, m, a.options.log_rt);
    }
    let _ = writeln!(
        s,
        "\n![{}](conditions.png)",
        super::figures::interval_phrase(a)
    );
    s
}

/// A count in words up to twelve ("two", …, "twelve"), in digits beyond.
#[must_use]
pub fn count_word(n: usize) -> String {
    const WORDS: [&str; 13] = [
        "no", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten",
        "eleven", "twelve",
    ];
    WORDS
        .get(n)
        .map_or_else(|| n.to_string(), |w| (*w).to_string())
}

/// A df for a table: one decimal.
fn df_cell(df: f64) -> String {
    format!("{df:.1}")
}

/// The mixed model's section of the Markdown report.
fn lmm_markdown(s: &mut String, m: &super::lmm::LmmReport, log_rt: bool) {
    let u = if log_rt { "ln s" } else { "s" };
    let _ = writeln!(
        s,
        "\n## Linear mixed model\n\n`{}`, fitted by {} (lme4's profiled deviance), condition in sum-to-zero contrasts ({}).\n",
        m.formula,
        m.method,
        if m.converged { "converged" } else { "**did not converge**" }
    );
    for n in &m.notes {
        let _ = writeln!(s, "- **Note:** {n}");
    }
    if !m.notes.is_empty() {
        s.push('\n');
    }
    let _ = writeln!(s, "| Fixed effect | Estimate ({u}) | SE | df | t | p |");
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|");
    for f in &m.fixed {
        let _ = writeln!(
            s,
            "| {} | {:.4} | {:.4} | {} | {:.2} | {} |",
            f.term,
            f.estimate,
            f.se,
            df_cell(f.df),
            f.t,
            p_cell(f.p)
        );
    }
    let _ = writeln!(s, "\n| Group | Random effect | SD ({u}) |");
    let _ = writeln!(s, "|---|---|---:|");
    for v in &m.variance {
        let _ = writeln!(s, "| {} | {} | {:.4} |", v.group, v.term, v.sd);
    }
    for c in &m.correlations {
        let _ = writeln!(
            s,
            "\nCorrelation {} {} × {}: {:.3}",
            c.group, c.term1, c.term2, c.r
        );
    }
    let crit = m
        .reml_criterion
        .map_or(String::new(), |r| format!("REML criterion {r:.2}, "));
    let _ = writeln!(
        s,
        "\n{crit}log-likelihood {:.2}, AIC {:.2}, BIC {:.2}.\n",
        m.loglik, m.aic, m.bic
    );
    let t = &m.condition_test;
    if let Some(c) = &m.covariate {
        covariate_markdown(s, c, u);
    }
    let _ = writeln!(
        s,
        "Condition{}: F({}, {:.1}) = {:.2}, {} (Satterthwaite df, lmerTest's basis).",
        m.covariate
            .as_ref()
            .map_or(String::new(), |c| format!(", adjusted for {}", c.name)),
        t.num_df,
        t.den_df_satterthwaite,
        t.f,
        apa_p(t.p_satterthwaite)
    );
    if let (Some(f), Some(df), Some(p)) =
        (t.f_kenward_roger, t.den_df_kenward_roger, t.p_kenward_roger)
    {
        let _ = writeln!(
            s,
            "Kenward–Roger (scaled F, adjusted covariance): F({}, {:.1}) = {:.2}, {}.",
            t.num_df,
            df,
            f,
            apa_p(p)
        );
    }
    let _ = writeln!(
        s,
        "Likelihood-ratio test against the model without condition{} (ML fits): χ²({}) = {:.2}, {}{}.\n",
        m.covariate
            .as_ref()
            .map_or(String::new(), |c| format!(" (both with {})", c.name)),
        m.lrt.df,
        m.lrt.chisq,
        apa_p(m.lrt.p),
        if m.lrt.fits_converged {
            ""
        } else {
            " (provisional: an ML fit did not converge)"
        }
    );
    mode_markdown(s, m, u);
    let r2 = &m.r_squared;
    let _ = writeln!(
        s,
        "Marginal R² = {}, conditional R² = {} (Nakagawa & Schielzeth 2013): the share of the variance explained by the fixed effects, and by the fixed and random effects together (σ²_fixed {:.4}, σ²_random {:.4}, σ²_residual {:.4}).\n",
        no_leading_zero(r2.marginal, 3),
        no_leading_zero(r2.conditional, 3),
        r2.var_fixed,
        r2.var_random,
        r2.var_residual
    );
    if let Some(c) = &m.covariate {
        let _ = writeln!(
            s,
            "Marginal means at {} = {:.4}, its mean over the analysed trials (as emmeans takes them).\n",
            c.name, c.mean
        );
    }
    let back = if log_rt {
        " Geometric mean (s) | 95% CI (s) |"
    } else {
        ""
    };
    let _ = writeln!(
        s,
        "| Condition | EMM ({u}) | SE | df | 95% CI ({u}) |{back}"
    );
    let _ = writeln!(
        s,
        "|---|---:|---:|---:|---:|{}",
        if log_rt { "---:|---:|" } else { "" }
    );
    for e in &m.emmeans {
        let _ = write!(
            s,
            "| {} | {:.4} | {:.4} | {} | [{:.4}, {:.4}] |",
            e.condition,
            e.emmean,
            e.se,
            df_cell(e.df),
            e.lower_cl,
            e.upper_cl
        );
        if log_rt {
            let _ = write!(
                s,
                " {:.3} | [{:.3}, {:.3}] |",
                e.emmean.exp(),
                e.lower_cl.exp(),
                e.upper_cl.exp()
            );
        }
        s.push('\n');
    }
    let ratio = if log_rt {
        " Ratio | 95% CI (ratio) |"
    } else {
        ""
    };
    let _ = writeln!(
        s,
        "\n| Contrast | Estimate ({u}) | SE | df | 95% CI ({u}) | t | p | p (Holm) |{ratio}"
    );
    let _ = writeln!(
        s,
        "|---|---:|---:|---:|---:|---:|---:|---:|{}",
        if log_rt { "---:|---:|" } else { "" }
    );
    for c in &m.pairwise {
        let _ = write!(
            s,
            "| {} | {:.4} | {:.4} | {} | [{:.4}, {:.4}] | {:.2} | {} | {} |",
            c.contrast,
            c.estimate,
            c.se,
            df_cell(c.df),
            c.lower_cl,
            c.upper_cl,
            c.t,
            p_cell(c.p),
            p_cell(c.p_holm)
        );
        if log_rt {
            let _ = write!(s, " {} | {} |", opt(c.ratio, 3), interval(c.ratio_ci95));
        }
        s.push('\n');
    }
    let _ = writeln!(
        s,
        "\nContrast CIs use t on the Satterthwaite df, not adjusted for multiplicity; `lmm_pairwise.csv` holds them at full precision."
    );
    let Some(tr) = &m.trend else {
        let _ = writeln!(
            s,
            "\nNo planned linear trend: the conditions have no known emphasis order (a conditions file's `emphasis_order` gives one)."
        );
        return;
    };
    // Σw·μ of a line with slope b is b·Σw², so the per-step change of the
    // least-squares line is the estimate over Σw².
    let w2: f64 = tr.weights.iter().map(|w| w.weight * w.weight).sum();
    let per_step = if log_rt {
        format!(" (a factor of {:.3} per step)", (tr.estimate / w2).exp())
    } else {
        format!(" ({:.4} s per step)", tr.estimate / w2)
    };
    let order: Vec<String> = tr.weights.iter().map(|w| w.condition.to_string()).collect();
    let weights: Vec<String> = tr
        .weights
        .iter()
        .map(|w| format!("{}", w.weight).replace('-', "−"))
        .collect();
    let _ = writeln!(
        s,
        "\nPlanned linear trend over the emphasis order {} (weights {}): estimate {:.4} {u}{per_step}, t({:.1}) = {:.2}, {}.",
        order.join(" < "),
        weights.join(", "),
        tr.estimate,
        tr.df,
        tr.t,
        apa_p(tr.p)
    );
}

/// With `--covariate`: its effect per unit and its F test.
fn covariate_markdown(s: &mut String, c: &super::lmm::CovariateReport, u: &str) {
    let f = &c.fixed;
    let _ = writeln!(
        s,
        "Covariate {}: {:.4} {u} per unit (SE {:.4}), t({:.1}) = {:.2}, {}; type III F({}, {:.1}) = {:.2}, {} (Satterthwaite df).",
        c.name,
        f.estimate,
        f.se,
        f.df,
        f.t,
        apa_p(f.p),
        c.test.num_df,
        c.test.den_df,
        c.test.f,
        apa_p(c.test.p)
    );
}

/// With `--by mode`: the F tests of mode and condition:mode, each mode's
/// marginal mean, and one sentence saying whether the modes differ.
fn mode_markdown(s: &mut String, m: &super::lmm::LmmReport, u: &str) {
    if m.mode_tests.is_empty() {
        return;
    }
    for t in &m.mode_tests {
        let _ = writeln!(
            s,
            "{}: F({}, {:.1}) = {:.2}, {} (Satterthwaite df).",
            if t.term == "mode" {
                "Mode"
            } else {
                "Condition × mode"
            },
            t.num_df,
            t.den_df,
            t.f,
            apa_p(t.p)
        );
    }
    let _ = writeln!(s, "\n| Mode | EMM ({u}) | SE | df | 95% CI ({u}) |");
    let _ = writeln!(s, "|---|---:|---:|---:|---:|");
    for e in &m.mode_emmeans {
        let _ = writeln!(
            s,
            "| {} | {:.4} | {:.4} | {} | [{:.4}, {:.4}] |",
            e.mode,
            e.emmean,
            e.se,
            df_cell(e.df),
            e.lower_cl,
            e.upper_cl
        );
    }
    let _ = writeln!(s, "\n{}\n", modes_sentence(&m.mode_tests));
}

/// Whether the modes differ, as a methods section says it: the main
/// effect of mode and its interaction with condition at α = .05.
fn modes_sentence(tests: &[super::lmm::TermTest]) -> String {
    let find = |term: &str| tests.iter().find(|t| t.term == term);
    let (Some(main), Some(inter)) = (find("mode"), find("condition:mode")) else {
        return String::new();
    };
    match (main.p < ALPHA, inter.p < ALPHA) {
        (false, false) => format!(
            "The modes did not differ: neither the main effect of mode ({}) nor its interaction with condition ({}) was significant.",
            apa_p(main.p),
            apa_p(inter.p)
        ),
        (true, false) => format!(
            "The modes differ in overall search time ({}), but the effect of condition did not differ between them ({}).",
            apa_p(main.p),
            apa_p(inter.p)
        ),
        (false, true) => format!(
            "The modes differ in the effect of condition (condition × mode, {}), though not in overall search time ({}).",
            apa_p(inter.p),
            apa_p(main.p)
        ),
        (true, true) => format!(
            "The modes differ, both in overall search time ({}) and in the effect of condition (condition × mode, {}).",
            apa_p(main.p),
            apa_p(inter.p)
        ),
    }
}

/// `lmm_pairwise.csv` (with `--model lmm`): the mixed model's pairwise
/// contrasts at full precision, Satterthwaite df, unadjusted and Holm p,
/// 95% CIs; with `--log-rt` the ratio of geometric means and its CI.
#[must_use]
pub fn lmm_pairwise_csv(m: &super::lmm::LmmReport) -> String {
    let mut s = String::from(
        "contrast,estimate,se,df,t,p,p_holm,ci95_low,ci95_high,ratio,ratio_ci95_low,ratio_ci95_high\n",
    );
    for c in &m.pairwise {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            c.contrast,
            c.estimate,
            c.se,
            c.df,
            c.t,
            c.p,
            c.p_holm,
            c.lower_cl,
            c.upper_cl,
            cell(c.ratio),
            cell(c.ratio_ci95.map(|r| r[0])),
            cell(c.ratio_ci95.map(|r| r[1]))
        );
    }
    s
}

/// A CSV cell: the value at full precision, or empty.
fn cell(v: Option<f64>) -> String {
    v.map_or(String::new(), |v| v.to_string())
}

/// `conditions.csv`: the per-condition table, full precision; the
/// geometric columns are empty without `--log-rt`.
#[must_use]
pub fn conditions_csv(a: &Analysis) -> String {
    let mut s = String::from(
        "condition,n,mean_s,sd_s,se_s,ci95_low_s,ci95_high_s,published_mean_s,geometric_mean_s,geometric_ci95_low_s,geometric_ci95_high_s\n",
    );
    for r in &a.conditions {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{}",
            r.condition,
            r.n,
            r.mean_s,
            cell(r.sd_s),
            cell(r.se_s),
            cell(r.ci95_s.map(|c| c[0])),
            cell(r.ci95_s.map(|c| c[1])),
            cell(r.published_mean_s),
            cell(r.geometric_mean_s),
            cell(r.geometric_ci95_s.map(|c| c[0])),
            cell(r.geometric_ci95_s.map(|c| c[1]))
        );
    }
    s
}

/// `anova.csv`: the ANOVA table, full precision, with residual and total.
#[must_use]
pub fn anova_csv(a: &Analysis) -> String {
    let t = &a.anova;
    let mut s = String::from("term,ss,df,ms,f,p,partial_eta_sq,generalized_eta_sq,aliased_df\n");
    for r in &t.terms {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{}",
            r.term,
            r.ss,
            r.df,
            r.ms,
            r.f,
            r.p,
            r.partial_eta_sq,
            r.generalized_eta_sq,
            r.aliased_df
        );
    }
    let _ = writeln!(
        s,
        "Residual,{},{},{},,,,,",
        t.residual.ss, t.residual.df, t.residual.ms
    );
    let _ = writeln!(s, "Total,{},{},,,,,,", t.total.ss, t.total.df);
    s
}

/// `pairwise.csv`: the comparisons of marginal means; with `--log-rt`
/// also the ratios of geometric means (empty cells otherwise).
#[must_use]
pub fn pairwise_csv(a: &Analysis) -> String {
    let mut s = String::from(
        "a,b,estimate,se,t,df,p,p_holm,ci95_low,ci95_high,ratio,ratio_ci95_low,ratio_ci95_high\n",
    );
    for c in &a.pairwise {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            c.a,
            c.b,
            c.estimate,
            c.se,
            c.t,
            c.df,
            c.p,
            c.p_holm,
            c.ci95[0],
            c.ci95[1],
            cell(c.ratio),
            cell(c.ratio_ci95.map(|r| r[0])),
            cell(c.ratio_ci95.map(|r| r[1]))
        );
    }
    s
}

/// `accuracy.csv`: the accuracy table, full precision, with a last row
/// `All`; the `misclicks_per_trial` column only where every trial records
/// misclicks.
#[must_use]
pub fn accuracy_csv(a: &Analysis) -> String {
    let t = &a.accuracy;
    let misclicks = t.misclicks_per_trial.is_some();
    let mut s = String::from("condition,trials,hits,hit_rate");
    s.push_str(if misclicks {
        ",misclicks_per_trial\n"
    } else {
        "\n"
    });
    let rows = t.rows();
    for (name, trials, hits, rate, per_trial) in rows {
        let _ = write!(s, "{name},{trials},{hits},{rate}");
        if let Some(m) = per_trial {
            let _ = write!(s, ",{m}");
        }
        s.push('\n');
    }
    s
}

/// `report.json`.
///
/// # Panics
/// Never: an [`Analysis`] always serialises.
#[must_use]
pub fn json(a: &Analysis) -> String {
    serde_json::to_string_pretty(a).expect("an Analysis serialises") + "\n"
}

/// `N declined sessions left out`, when the data folders hold any.
fn declined_note(a: &Analysis) -> Option<String> {
    (a.declined_sessions > 0).then(|| {
        format!(
            "{} declined session{} left out",
            a.declined_sessions,
            if a.declined_sessions == 1 { "" } else { "s" }
        )
    })
}

/// How many rows were skipped as not trials, if any.
fn non_trial_note(a: &Analysis) -> Option<String> {
    (a.non_trial_rows > 0).then(|| {
        format!(
            "{} row{} without layout and condition or without a trial number (another tool's instruction, fixation or practice screens) {} skipped as not trials.",
            a.non_trial_rows,
            if a.non_trial_rows == 1 { "" } else { "s" },
            if a.non_trial_rows == 1 { "was" } else { "were" }
        )
    })
}

/// The tables as aligned plain text, for the terminal.
#[must_use]
pub fn terminal(a: &Analysis) -> String {
    let mut s = String::new();
    if let Some(note) = declined_note(a) {
        let _ = writeln!(s, "{note}");
    }
    if let Some(note) = non_trial_note(a) {
        let _ = writeln!(s, "{note}");
    }
    let _ = write!(
        s,
        "{} trials, {} analysed ({} subjects, {} layouts, {}); excluded {} misses, {} over --max-rt, {} under --min-rt, {} implausible",
        a.n_trials, a.n_analysed, a.n_subjects, a.n_layouts, sessions_phrase(a), a.excluded.misses, a.excluded.max_rt, a.excluded.min_rt, a.excluded.implausible
    );
    if a.options.trim_sd.is_some() {
        let _ = write!(s, ", {} beyond --trim-sd", a.excluded.trim_sd);
    }
    if a.options.min_accuracy.is_some() {
        let k = a.excluded.min_accuracy_subjects.len();
        let _ = write!(
            s,
            ", {} of {k} subject{} below --min-accuracy",
            a.excluded.min_accuracy,
            if k == 1 { "" } else { "s" }
        );
    }
    s.push_str("\n\n");
    let published = a.conditions.iter().any(|r| r.published_mean_s.is_some());
    // Columns as wide as the longest condition name (the thesis's fit the
    // narrowest).
    let longest = a
        .conditions
        .iter()
        .map(|r| r.condition.name().chars().count())
        .max()
        .unwrap_or(0);
    let (w, pw) = (longest.max(10), longest.max(9));
    let _ = writeln!(
        s,
        "{:<w$} {:>8} {:>9} {:>8} {:>8} {:>19}{}",
        "condition",
        "n",
        "mean (s)",
        "SD",
        "SE",
        "95% CI",
        if published { "  Su (2005)" } else { "" }
    );
    for r in &a.conditions {
        let ci = r
            .ci95_s
            .map_or("–".to_string(), |c| format!("[{:.3}, {:.3}]", c[0], c[1]));
        let _ = write!(
            s,
            "{:<w$} {:>8} {:>9.3} {:>8} {:>8} {:>19}",
            r.condition.name(),
            r.n,
            r.mean_s,
            opt(r.sd_s, 3),
            opt(r.se_s, 3),
            ci
        );
        if let Some(p) = r.published_mean_s {
            let _ = write!(s, "  {p:>9.2}");
        }
        s.push('\n');
    }
    let t = &a.anova;
    let _ = writeln!(
        s,
        "\nANOVA, type {} sums of squares",
        ss_type_roman(t.ss_type)
    );
    let _ = writeln!(
        s,
        "{:<17} {:>14} {:>8} {:>12} {:>9} {:>9} {:>7} {:>7}",
        "source", "SS", "df", "MS", "F", "p", "ηp²", "ηG²"
    );
    for r in &t.terms {
        let _ = writeln!(
            s,
            "{:<17} {:>14.4} {:>8} {:>12.5} {:>9.3} {:>9} {:>7.3} {:>7.3}",
            r.term.name(),
            r.ss,
            r.df,
            r.ms,
            r.f,
            p_cell(r.p),
            r.partial_eta_sq,
            r.generalized_eta_sq
        );
    }
    let _ = writeln!(
        s,
        "{:<17} {:>14.4} {:>8} {:>12.5}",
        "Residual", t.residual.ss, t.residual.df, t.residual.ms
    );
    let _ = writeln!(s, "{:<17} {:>14.4} {:>8}", "Total", t.total.ss, t.total.df);
    for note in aliased_notes(t) {
        let _ = writeln!(s, "note: {note}");
    }
    if let Some(m) = &a.lmm {
        let t = &m.condition_test;
        let _ = writeln!(
            s,
            "\nLinear mixed model {} ({}{}{})\ncondition: F({}, {:.1}) = {:.3}, p {} (Satterthwaite){}; LRT χ²({}) = {:.3}, p {}",
            m.formula,
            m.method,
            if m.converged { "" } else { ", NOT CONVERGED" },
            if m.singular { ", singular" } else { "" },
            t.num_df,
            t.den_df_satterthwaite,
            t.f,
            p_cell(t.p_satterthwaite),
            match (t.den_df_kenward_roger, t.p_kenward_roger) {
                (Some(df), Some(p)) => format!("; Kenward–Roger ddf {df:.1}, p {}", p_cell(p)),
                _ => String::new(),
            },
            m.lrt.df,
            m.lrt.chisq,
            p_cell(m.lrt.p)
        );
        if let Some(c) = &m.covariate {
            let _ = writeln!(
                s,
                "{}: {:.4} per unit, SE {:.4}, F(1, {:.1}) = {:.3}, p {} (Satterthwaite)",
                c.name,
                c.fixed.estimate,
                c.fixed.se,
                c.test.den_df,
                c.test.f,
                p_cell(c.test.p)
            );
        }
    }
    let _ = writeln!(s, "\nPairwise (marginal means, Holm)");
    for c in &a.pairwise {
        let _ = writeln!(
            s,
            "{:>pw$} - {:<pw$} {:>8.3} {} t({}) = {:>6.2}  p(Holm) {}",
            c.a.name(),
            c.b.name(),
            c.estimate,
            unit(a),
            c.df,
            c.t,
            p_cell(c.p_holm)
        );
    }
    s
}

/// Writes every file of [`OUTPUT_FILES`] into `out_dir` (created if
/// needed) all together through [`crate::atomic::write_files`]: on failure
/// the old files stay as they were and no temporary is left.
///
/// # Errors
/// [`AnalysisError::Write`] naming the file, or [`AnalysisError::Plot`].
pub fn write_all(a: &Analysis, out_dir: &Path) -> Result<Vec<PathBuf>, AnalysisError> {
    // The figures first: their section ends report.md, and a corrupt
    // cursor file stops the report before anything is written.
    let figures = super::figures::render(a)?;
    let (distribution, extra) = figures.files.split_at(2);
    let within = &a.figures.within_ci;
    let lmm_csv = a.lmm.as_ref().map(lmm_pairwise_csv);
    let contents: [Vec<u8>; 8] = [
        (markdown(a) + &figures.markdown).into_bytes(),
        json(a).into_bytes(),
        conditions_csv(a).into_bytes(),
        anova_csv(a).into_bytes(),
        pairwise_csv(a).into_bytes(),
        accuracy_csv(a).into_bytes(),
        plot::png(&a.conditions, &a.figures.order, within)?,
        plot::svg(&a.conditions, &a.figures.order, within)?.into_bytes(),
    ];
    let files: Vec<(&str, &[u8])> = OUTPUT_FILES
        .iter()
        .zip(contents.iter().chain(distribution.iter().map(|(_, b)| b)))
        .map(|(name, bytes)| (*name, bytes.as_slice()))
        .chain(extra.iter().map(|(n, b)| (n.as_str(), b.as_slice())))
        .chain(lmm_csv.iter().map(|b| (LMM_PAIRWISE_FILE, b.as_bytes())))
        .collect();
    Ok(crate::atomic::write_files(out_dir, &files)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn p_values_are_apa_style() {
        assert_eq!(apa_p(0.0349), "p = .035");
        assert_eq!(apa_p(0.0004), "p < .001");
        assert_eq!(apa_p(0.9999), "p > .999");
        assert_eq!(apa_p(1.0), "p = 1");
        assert_eq!(p_cell(0.5), ".500");
        assert_eq!(p_cell(1e-9), "< .001");
        assert_eq!(no_leading_zero(0.0612, 3), ".061");
    }
}
