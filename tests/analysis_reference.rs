//! The analysis against an independent implementation: R's `lm`, `anova`
//! and `car::Anova` on the datasets in `tests/fixtures/anova/`. The expected
//! numbers were written by `tests/fixtures/anova/reference.R`; the sums of
//! squares, F and p values (and the marginal means, pairwise tests and
//! per-condition table) must agree to 1e-8 relative.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use texsearch::analysis::{analyze, anova::SsType, data::Trials, Analysis, Options};

mod r_reference_support;
use r_reference_support::{assert_close, num, rows};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/anova")
        .join(name)
}

/// Rows of an expected-values CSV in `tests/fixtures/anova/`.
fn expected(name: &str) -> Vec<HashMap<String, String>> {
    rows(&fixture(name))
}

fn run(dataset: &str, ss_type: SsType, interaction: bool) -> Analysis {
    let trials = Trials::read(&[fixture(&format!("{dataset}.csv"))]).unwrap();
    let options = Options {
        ss_type,
        interaction,
        ..Options::default()
    };
    analyze(&trials, &options).unwrap()
}

#[test]
fn anova_tables_agree_with_r_car_anova() {
    let rows = expected("expected_anova.csv");
    let mut checked = 0;
    for row in &rows {
        let dataset = &row["dataset"];
        let interaction = row["model"] == "interaction";
        let ss_type = SsType::from_number(row["ss_type"].parse().unwrap()).unwrap();
        let a = run(dataset, ss_type, interaction);
        let what = format!(
            "{dataset} {} type {}: {}",
            row["model"], row["ss_type"], row["term"]
        );
        if row["term"] == "Residual" {
            assert_close(&what, a.anova.residual.ss, num(row, "ss"));
            assert_eq!(a.anova.residual.df as f64, num(row, "df"), "{what}");
        } else {
            // R names the interaction by the factors' order in the formula.
            let term = if row["term"] == "layout:condition" {
                "condition:layout"
            } else {
                &row["term"]
            };
            let got = a
                .anova
                .terms
                .iter()
                .find(|t| t.term.name() == term)
                .unwrap_or_else(|| panic!("{what}: no such term"));
            assert_close(&format!("{what} SS"), got.ss, num(row, "ss"));
            assert_eq!(got.df as f64, num(row, "df"), "{what} df");
            assert_close(&format!("{what} F"), got.f, num(row, "f"));
            assert_close(&format!("{what} p"), got.p, num(row, "p"));
        }
        checked += 1;
    }
    // 3 datasets × main effects + 1 with the interaction, 3 types each.
    assert_eq!(checked, 51);
}

#[test]
fn types_differ_where_the_data_are_unbalanced() {
    // Guards the fixtures themselves: were the three types equal, the test
    // above could not tell them apart.
    let one = run("unbalanced", SsType::I, false);
    let two = run("unbalanced", SsType::II, false);
    let s1 = one.anova.terms[0].ss;
    let s2 = two.anova.terms[0].ss;
    assert!((s1 - s2).abs() > 1e-3 * s1, "{s1} vs {s2}");
    let three = run("replicated", SsType::III, true);
    let two = run("replicated", SsType::II, true);
    assert!((three.anova.terms[1].ss - two.anova.terms[1].ss).abs() > 1e-3);
}

#[test]
fn marginal_means_and_pairwise_tests_agree_with_r() {
    for dataset in ["balanced", "unbalanced", "replicated"] {
        let a = run(dataset, SsType::III, false);
        for row in expected("expected_emmeans.csv")
            .iter()
            .filter(|r| r["dataset"] == dataset)
        {
            let m = a
                .emmeans
                .iter()
                .find(|m| m.condition.name() == row["condition"])
                .unwrap();
            let what = format!("{dataset} EMM {}", row["condition"]);
            assert_close(&what, m.emm, num(row, "emm"));
            assert_close(&format!("{what} SE"), m.se, num(row, "se"));
            assert_eq!(m.df as f64, num(row, "df"));
        }
        let pairs: Vec<_> = expected("expected_pairwise.csv")
            .into_iter()
            .filter(|r| r["dataset"] == dataset)
            .collect();
        assert_eq!(pairs.len(), a.pairwise.len());
        for row in &pairs {
            let c = a
                .pairwise
                .iter()
                .find(|c| c.a.name() == row["a"] && c.b.name() == row["b"])
                .unwrap_or_else(|| panic!("{dataset}: no pair {} - {}", row["a"], row["b"]));
            let what = format!("{dataset} {} - {}", row["a"], row["b"]);
            assert_close(
                &format!("{what} estimate"),
                c.estimate,
                num(row, "estimate"),
            );
            assert_close(&format!("{what} SE"), c.se, num(row, "se"));
            assert_close(&format!("{what} t"), c.t, num(row, "t"));
            assert_close(&format!("{what} p"), c.p, num(row, "p"));
            assert_close(&format!("{what} p Holm"), c.p_holm, num(row, "p_holm"));
            assert_close(&format!("{what} CI low"), c.ci95[0], num(row, "lower_cl"));
            assert_close(&format!("{what} CI high"), c.ci95[1], num(row, "upper_cl"));
        }
    }
}

#[test]
fn condition_table_agrees_with_r() {
    for dataset in ["balanced", "unbalanced", "replicated"] {
        let a = run(dataset, SsType::III, false);
        for row in expected("expected_conditions.csv")
            .iter()
            .filter(|r| r["dataset"] == dataset)
        {
            let r = a
                .conditions
                .iter()
                .find(|r| r.condition.name() == row["condition"])
                .unwrap();
            let what = format!("{dataset} {}", row["condition"]);
            assert_eq!(r.n as f64, num(row, "n"), "{what} n");
            assert_close(&format!("{what} mean"), r.mean_s, num(row, "mean_s"));
            assert_close(&format!("{what} SD"), r.sd_s.unwrap(), num(row, "sd_s"));
            let ci = r.ci95_s.unwrap();
            assert_close(&format!("{what} CI low"), ci[0], num(row, "ci95_low_s"));
            assert_close(&format!("{what} CI high"), ci[1], num(row, "ci95_high_s"));
        }
        let means: Vec<f64> = a.conditions.iter().map(|r| r.mean_s).collect();
        assert!(means.windows(2).all(|w| w[0] <= w[1]), "sorted by mean");
    }
}

#[test]
fn sequential_sums_of_squares_add_up_to_the_total() {
    for (dataset, interaction) in [("unbalanced", false), ("replicated", true)] {
        let a = run(dataset, SsType::I, interaction);
        let sum: f64 = a.anova.terms.iter().map(|t| t.ss).sum::<f64>() + a.anova.residual.ss;
        assert_close(&format!("{dataset} total"), sum, a.anova.total.ss);
        let df: usize = a.anova.terms.iter().map(|t| t.df).sum::<usize>() + a.anova.residual.df;
        assert_eq!(df, a.anova.total.df);
    }
}

#[test]
fn results_do_not_depend_on_row_order_or_level_order() {
    // Reversing the rows reverses the order in which subjects and layouts
    // are first seen, so every sum-to-zero contrast is built on a different
    // reference level; the sums of squares must not change.
    let text = std::fs::read_to_string(fixture("replicated.csv")).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines[1..].reverse();
    let dir = tempfile::tempdir().unwrap();
    let reversed = dir.path().join("reversed.csv");
    std::fs::write(&reversed, lines.join("\n") + "\n").unwrap();
    for ss_type in [SsType::I, SsType::II, SsType::III] {
        let options = Options {
            ss_type,
            interaction: true,
            ..Options::default()
        };
        let a = analyze(
            &Trials::read(&[fixture("replicated.csv")]).unwrap(),
            &options,
        )
        .unwrap();
        let b = analyze(
            &Trials::read(std::slice::from_ref(&reversed)).unwrap(),
            &options,
        )
        .unwrap();
        for (x, y) in a.anova.terms.iter().zip(&b.anova.terms) {
            assert_eq!(x.term, y.term);
            assert_close(&format!("{} type {}", x.term, ss_type.number()), x.ss, y.ss);
        }
        for (x, y) in a.emmeans.iter().zip(&b.emmeans) {
            assert_close(&format!("EMM {}", x.condition), x.emm, y.emm);
        }
    }
}

/// The replicated designs of `make_sessions.R`: two sessions of the same
/// subjects, latin-square (4 df of condition:layout aliased with subject)
/// and random assignment. Every table R computes agrees; where R's
/// `car::Anova(type = 3)` refuses, so does the analysis.
#[test]
fn replicated_sessions_agree_with_r_and_aliased_df_are_dropped_as_r_drops_them() {
    let rows = expected("expected_sessions_anova.csv");
    let mut checked = 0;
    for row in &rows {
        let dataset = &row["dataset"];
        let interaction = row["model"] == "interaction";
        let ss_type = SsType::from_number(row["ss_type"].parse().unwrap()).unwrap();
        let trials = Trials::read(&[fixture(&format!("{dataset}.csv"))]).unwrap();
        let options = Options {
            ss_type,
            interaction,
            ..Options::default()
        };
        let a = analyze(&trials, &options).unwrap();
        assert_eq!(a.n_sessions, trials.subject_ids.len() * 2, "{dataset}");
        assert_eq!(a.sessions, ["1", "2"]);
        let what = format!(
            "{dataset} {} type {}: {}",
            row["model"], row["ss_type"], row["term"]
        );
        if row["term"] == "Residual" {
            assert_close(&what, a.anova.residual.ss, num(row, "ss"));
            assert_eq!(a.anova.residual.df as f64, num(row, "df"), "{what}");
        } else {
            let term = if row["term"] == "layout:condition" {
                "condition:layout"
            } else {
                &row["term"]
            };
            let got = a
                .anova
                .terms
                .iter()
                .find(|t| t.term.name() == term)
                .unwrap();
            assert_close(&format!("{what} SS"), got.ss, num(row, "ss"));
            assert_eq!(got.df as f64, num(row, "df"), "{what} df");
            assert_close(&format!("{what} F"), got.f, num(row, "f"));
            assert_close(&format!("{what} p"), got.p, num(row, "p"));
            // R's NA coefficients all belong to the interaction; type II
            // takes as many df from subject, which it adjusts for it.
            let aliased = num(row, "aliased") as usize;
            let want = match (term, ss_type) {
                ("condition:layout", _) | ("subject", SsType::II) => aliased,
                _ => 0,
            };
            assert_eq!(got.aliased_df, want, "{what} aliased df");
        }
        checked += 1;
    }
    // latin: 2 models × (3 + 2 types); random: 2 models × 3 types.
    assert_eq!(checked, 4 * 3 + 5 * 2 + 4 * 3 + 5 * 3);
    let latin = Trials::read(&[fixture("sessions-latin.csv")]).unwrap();
    let e = analyze(
        &latin,
        &Options {
            interaction: true,
            ..Options::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("type III sums of squares are not defined for this design: 4 of the 36 degrees of freedom of condition:layout are aliased")
            && e.contains("assignment = \"random\""),
        "{e}"
    );
}

/// Generalised η² as `afex` computes it (Olejnik & Algina 2003), by hand
/// from R's sums of squares: `SS / (SS + SSE + Σ SS of measured terms −
/// (SS if the term is measured))`, subject, layout and the interaction
/// (which contains layout) measured, condition manipulated.
#[test]
fn generalized_eta_squared_follows_the_afex_formula_on_rs_sums_of_squares() {
    let rows = expected("expected_anova.csv");
    let mut checked = 0;
    let key = |r: &HashMap<String, String>| {
        (
            r["dataset"].clone(),
            r["model"].clone(),
            r["ss_type"].clone(),
        )
    };
    let mut groups: Vec<(String, String, String)> = rows.iter().map(key).collect();
    groups.dedup();
    for g in groups {
        let table: Vec<_> = rows.iter().filter(|r| key(r) == g).collect();
        let sse = num(
            table.iter().find(|r| r["term"] == "Residual").unwrap(),
            "ss",
        );
        let measured = |t: &str| t != "condition";
        let obs: f64 = table
            .iter()
            .filter(|r| r["term"] != "Residual" && measured(&r["term"]))
            .map(|r| num(r, "ss"))
            .sum();
        let a = run(
            &g.0,
            SsType::from_number(g.2.parse().unwrap()).unwrap(),
            g.1 == "interaction",
        );
        for r in table.iter().filter(|r| r["term"] != "Residual") {
            let ss = num(r, "ss");
            let own = if measured(&r["term"]) { ss } else { 0.0 };
            let want = ss / (ss + sse + obs - own);
            let term = if r["term"] == "layout:condition" {
                "condition:layout"
            } else {
                &r["term"]
            };
            let got = a
                .anova
                .terms
                .iter()
                .find(|t| t.term.name() == term)
                .unwrap();
            assert_close(
                &format!("{g:?} {term} generalised eta²"),
                got.generalized_eta_sq,
                want,
            );
            assert!(got.generalized_eta_sq <= got.partial_eta_sq + 1e-15);
            checked += 1;
        }
    }
    assert_eq!(checked, 51 - 12);
}
