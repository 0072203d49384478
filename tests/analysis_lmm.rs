//! The linear mixed model against R: lme4, lmerTest, pbkrtest and emmeans
//! on the datasets of `tests/fixtures/lmm/` (made by `make-fixtures.R`
//! there). Every number the report holds is compared to 1e-5 relative
//! (Kenward–Roger df to 1e-4).

mod lmm_support;
use lmm_support::{compare, compare_numbers, numbers, read_expected};

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use texsearch::analysis::lmm::{LmmReport, Structure};
use texsearch::analysis::{analyze, data::Trials, ModelKind, Options};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/lmm")
        .join(name)
}

fn expected(name: &str) -> BTreeMap<String, String> {
    read_expected(&fixture(name))
}

fn fit(data: &str, structure: Structure, reml: bool, log_rt: bool) -> LmmReport {
    let trials = Trials::read(&[fixture(&format!("{data}.csv"))]).unwrap();
    let options = Options {
        model: ModelKind::Lmm,
        random: structure,
        reml,
        log_rt,
        ..Options::default()
    };
    analyze(&trials, &options).unwrap().lmm.unwrap()
}

fn check(data: &str, structure: Structure, reml: bool, log_rt: bool) {
    let report = fit(data, structure, reml, log_rt);
    assert!(report.converged, "{:?}", report.notes);
    let name = format!(
        "expected-{data}-{}-{}.csv",
        structure.name(),
        if reml { "reml" } else { "ml" }
    );
    compare(&report, &expected(&name));
}

#[test]
fn balanced_latin_square_matches_r() {
    check("balanced", Structure::Intercepts, true, false);
}

#[test]
fn balanced_subject_by_condition_variance_matches_r() {
    check("balanced", Structure::SubjectCondition, true, false);
}

#[test]
fn random_assignment_matches_r() {
    check("random", Structure::Intercepts, true, false);
}

#[test]
fn maximum_likelihood_fit_matches_r() {
    check("random", Structure::Intercepts, false, false);
}

#[test]
fn random_assignment_subject_by_condition_matches_r() {
    check("random", Structure::SubjectCondition, true, false);
}

#[test]
fn thirty_percent_dropped_matches_r() {
    check("unbalanced", Structure::Intercepts, true, false);
}

#[test]
fn a_subject_with_one_trial_matches_r() {
    check("one-trial-subject", Structure::Intercepts, true, false);
}

#[test]
fn a_layout_in_two_conditions_matches_r() {
    check("two-condition-layout", Structure::Intercepts, true, false);
}

#[test]
fn log_rt_matches_r() {
    check("log-rt", Structure::Intercepts, true, true);
}

#[test]
fn correlated_slopes_are_reported_singular_as_in_r() {
    let report = fit("balanced", Structure::Slopes, true, false);
    let want = expected("expected-balanced-slopes-reml.csv");
    assert_eq!(want["singular"], "1");
    assert!(report.singular, "{:?}", report.notes);
    assert!(report.notes.iter().any(|n| n.contains("singular")));
    // On the boundary the optimum is flat in some directions, so only the
    // criterion and the fixed effects are compared (lme4's own optimisers
    // disagree beyond that).
    let crit: f64 = want["reml_criterion"].parse().unwrap();
    let got = report.reml_criterion.unwrap();
    assert!((got - crit).abs() < 1e-6 * crit.abs(), "{got} vs {crit}");
    for f in &report.fixed {
        let w: f64 = want[&format!("fixed.{}.estimate", f.term)].parse().unwrap();
        assert!(
            (f.estimate - w).abs() < 1e-4 * w.abs().max(0.1),
            "{}: {} vs {w}",
            f.term,
            f.estimate
        );
    }
}

#[test]
fn replicated_sessions_match_r() {
    // Every subject sees every layout in the same condition in sessions 1
    // and 2; the reader keys trials on (subject, session, trial).
    check("replicated", Structure::Intercepts, true, false);
    check("replicated", Structure::SubjectCondition, true, false);
}

/// The numbers of a fit of y mapped to those of (y − centre)·factor: a
/// mixed model is equivariant, so locations and scales map exactly and the
/// likelihood shifts by the Jacobian, (n − p)·ln(factor²) for REML.
fn rescaled(
    got: &BTreeMap<String, f64>,
    centre: f64,
    factor: f64,
    n_minus_p: f64,
) -> BTreeMap<String, f64> {
    let shift = n_minus_p * (factor * factor).ln();
    let mut mapped: BTreeMap<String, f64> = got
        .iter()
        .map(|(key, &v)| {
            let located = key == "fixed.(Intercept).estimate"
                || key.starts_with("emmeans.")
                    && [".emmean", ".lower_cl", ".upper_cl"]
                        .iter()
                        .any(|e| key.ends_with(e));
            let scaled = located || [".estimate", ".se", ".sd"].iter().any(|e| key.ends_with(e));
            let w = if located {
                (v - centre) * factor
            } else if scaled {
                v * factor
            } else if key == "reml_criterion" || key == "aic" || key == "bic" {
                v + shift
            } else if key == "loglik" {
                v - shift / 2.0
            } else {
                v
            };
            (key.clone(), w)
        })
        .collect();
    // The intercept's t (and p) test a location, which moved.
    let t = mapped["fixed.(Intercept).estimate"] / mapped["fixed.(Intercept).se"];
    mapped.insert("fixed.(Intercept).t".into(), t);
    mapped
}

#[test]
fn times_near_3000_s_with_a_tiny_spread_match_r() {
    // Mean/SD about 3e7: the raw cross-products would hold the residual
    // sum of squares in their 16th digit. R fits (rt − 3000)·1e4, where
    // lme4 keeps its digits; texsearch fits the times as they are.
    let report = fit("large-mean", Structure::Intercepts, true, false);
    assert!(report.converged, "{:?}", report.notes);
    let got = rescaled(&numbers(&report), 3000.0, 1e4, 400.0 - 5.0);
    compare_numbers(
        &got,
        &expected("expected-large-mean-intercepts-reml-rescaled.csv"),
    );
}

#[test]
fn the_likelihood_ratio_test_with_condition_slopes_uses_converged_ml_fits() {
    // 60 subjects x 40 layouts, 16 covariance parameters, ML. The fit is
    // singular in R as here, so beyond the criterion and the fixed
    // effects the boundary leaves the numbers undetermined.
    let report = fit("slopes-ml", Structure::Slopes, false, false);
    let want = expected("expected-slopes-ml-slopes-ml.csv");
    assert!(report.converged, "{:?}", report.notes);
    assert!(report.lrt.fits_converged, "{:?}", report.notes);
    assert_eq!(want["singular"], "1");
    assert!(report.singular, "{:?}", report.notes);
    let got = numbers(&report);
    for key in ["loglik", "lrt.chisq", "lrt.p", "aic", "bic"] {
        let w: f64 = want[key].parse().unwrap();
        assert!(
            (got[key] - w).abs() <= 1e-6 * w.abs(),
            "{key}: {} vs R {w}",
            got[key]
        );
    }
    for f in &report.fixed {
        let w: f64 = want[&format!("fixed.{}.estimate", f.term)].parse().unwrap();
        assert!(
            (f.estimate - w).abs() < 1e-4 * w.abs().max(0.1),
            "{}: {} vs {w}",
            f.term,
            f.estimate
        );
    }
}

#[test]
fn replicated_sessions_anova_matches_r_with_and_without_the_interaction() {
    use texsearch::analysis::anova::SsType;
    let want = expected("expected-replicated-anova-type1.csv");
    let trials = Trials::read(&[fixture("replicated.csv")]).unwrap();
    let mut compared = 0;
    for (model, interaction) in [("main", false), ("interaction", true)] {
        let options = Options {
            ss_type: SsType::I,
            interaction,
            ..Options::default()
        };
        let a = analyze(&trials, &options).unwrap();
        assert_eq!((a.n_sessions, a.n_analysed), (24, 360));
        let mut got: Vec<(String, f64)> = Vec::new();
        for t in &a.anova.terms {
            let key = format!("{model}.{}", t.term.name());
            got.push((format!("{key}.ss"), t.ss));
            got.push((format!("{key}.df"), t.df as f64));
            got.push((format!("{key}.f"), t.f));
            got.push((format!("{key}.p"), t.p));
        }
        got.push((format!("{model}.Residual.ss"), a.anova.residual.ss));
        got.push((format!("{model}.Residual.df"), a.anova.residual.df as f64));
        for (key, g) in got {
            let w: f64 = want
                .get(&key)
                .unwrap_or_else(|| panic!("{key} not in the R fixture"))
                .parse()
                .unwrap();
            assert!((g - w).abs() <= 1e-8 * w.abs(), "{key}: {g} vs R {w}");
            compared += 1;
        }
    }
    // Every line of R's file (less the header) was compared.
    assert_eq!(compared, want.len());
}

/// The rows of a fixture in another order, written as two files given in
/// the other order: what a study whose sessions are read in another order
/// gives the model.
fn shuffled_files(data: &str, seed: u64, dir: &Path) -> Vec<PathBuf> {
    let text = std::fs::read_to_string(fixture(&format!("{data}.csv"))).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    let header = lines.remove(0);
    // Fisher–Yates with splitmix64: a fixed, seeded order.
    let mut state = seed;
    for i in (1..lines.len()).rev() {
        state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        lines.swap(i, (z % (i as u64 + 1)) as usize);
    }
    let (first, second) = lines.split_at(lines.len() / 3);
    [("b", second), ("a", first)]
        .iter()
        .map(|(name, rows)| {
            let path = dir.join(format!("{data}-{seed}-{name}.csv"));
            std::fs::write(&path, format!("{header}\n{}\n", rows.join("\n"))).unwrap();
            path
        })
        .collect()
}

#[test]
fn the_fit_and_its_verdict_do_not_depend_on_the_order_of_the_rows() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("balanced", Structure::Intercepts, true, false),
        ("balanced", Structure::SubjectCondition, true, false),
        ("balanced", Structure::Slopes, true, false),
        ("random", Structure::Intercepts, true, false),
        ("random", Structure::Intercepts, false, false),
        ("random", Structure::SubjectCondition, true, false),
        ("unbalanced", Structure::Intercepts, true, false),
        ("one-trial-subject", Structure::Intercepts, true, false),
        ("two-condition-layout", Structure::Intercepts, true, false),
        ("log-rt", Structure::Intercepts, true, true),
        ("replicated", Structure::Intercepts, true, false),
        ("replicated", Structure::SubjectCondition, true, false),
        ("large-mean", Structure::Intercepts, true, false),
    ];
    let mut failures = Vec::new();
    for (data, structure, reml, log_rt) in cases {
        let reference = fit(data, structure, reml, log_rt);
        let want = numbers(&reference);
        for seed in 1..=3 {
            let files = shuffled_files(data, seed, dir.path());
            let options = Options {
                model: ModelKind::Lmm,
                random: structure,
                reml,
                log_rt,
                ..Options::default()
            };
            let trials = Trials::read(&files).unwrap();
            let report = analyze(&trials, &options).unwrap().lmm.unwrap();
            let case = format!("{data} {} seed {seed}", structure.name());
            if report.converged != reference.converged || report.singular != reference.singular {
                failures.push(format!(
                    "{case}: converged {} singular {} against {} {} in file order ({:?})",
                    report.converged,
                    report.singular,
                    reference.converged,
                    reference.singular,
                    report.notes
                ));
            }
            // A singular fit is flat along its boundary; there only the
            // criterion and the fixed effects are determined.
            let determined = |key: &str| {
                !reference.singular
                    || key == "reml_criterion"
                    || key == "loglik"
                    || key.starts_with("fixed.") && key.ends_with(".estimate")
            };
            for (key, g) in numbers(&report) {
                let w = want[&key];
                if determined(&key) && (g - w).abs() > 1e-8 * w.abs().max(1e-4) {
                    failures.push(format!("{case}: {key} {g} against {w} in file order"));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
