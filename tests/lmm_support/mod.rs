//! The mixed model's report as the R fixtures key it, and the comparison
//! with R's numbers, shared by the tests that check `--model lmm` against
//! lme4/lmerTest/pbkrtest/emmeans.

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::Path;

use texsearch::analysis::lmm::LmmReport;

/// R's numbers in an `expected-*.csv` of a fixture folder (`key,value`
/// lines after a header; keys may hold commas, values never do).
pub fn read_expected(path: &Path) -> BTreeMap<String, String> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .skip(1)
        .map(|l| {
            let (k, v) = l.rsplit_once(',').unwrap();
            (k.to_string(), v.to_string())
        })
        .collect()
}

/// Every number of the report, keyed as R's fixture files key them.
pub fn numbers(report: &LmmReport) -> BTreeMap<String, f64> {
    let mut got: BTreeMap<String, f64> = BTreeMap::new();
    for f in &report.fixed {
        for (k, v) in [
            ("estimate", f.estimate),
            ("se", f.se),
            ("df", f.df),
            ("t", f.t),
            ("p", f.p),
        ] {
            got.insert(format!("fixed.{}.{k}", f.term), v);
        }
    }
    for v in &report.variance {
        got.insert(format!("variance.{}.{}.sd", v.group, v.term), v.sd);
    }
    for c in &report.correlations {
        got.insert(
            format!("correlation.{}.{}.{}", c.group, c.term1, c.term2),
            c.r,
        );
    }
    if let Some(r) = report.reml_criterion {
        got.insert("reml_criterion".into(), r);
    }
    got.insert("loglik".into(), report.loglik);
    got.insert("aic".into(), report.aic);
    got.insert("bic".into(), report.bic);
    let t = &report.condition_test;
    got.insert("condition_test.f".into(), t.f);
    got.insert("condition_test.num_df".into(), t.num_df as f64);
    got.insert(
        "condition_test.den_df_satterthwaite".into(),
        t.den_df_satterthwaite,
    );
    got.insert("condition_test.p_satterthwaite".into(), t.p_satterthwaite);
    for (k, v) in [
        ("f_kenward_roger", t.f_kenward_roger),
        ("den_df_kenward_roger", t.den_df_kenward_roger),
        ("p_kenward_roger", t.p_kenward_roger),
    ] {
        if let Some(v) = v {
            got.insert(format!("condition_test.{k}"), v);
        }
    }
    got.insert("lrt.chisq".into(), report.lrt.chisq);
    got.insert("lrt.df".into(), report.lrt.df as f64);
    got.insert("lrt.p".into(), report.lrt.p);
    for e in &report.emmeans {
        for (k, v) in [
            ("emmean", e.emmean),
            ("se", e.se),
            ("df", e.df),
            ("lower_cl", e.lower_cl),
            ("upper_cl", e.upper_cl),
        ] {
            got.insert(format!("emmeans.{}.{k}", e.condition), v);
        }
    }
    for c in &report.pairwise {
        for (k, v) in [
            ("estimate", c.estimate),
            ("se", c.se),
            ("df", c.df),
            ("t", c.t),
            ("p_holm", c.p_holm),
        ] {
            got.insert(format!("pairwise.{}.{k}", c.contrast), v);
        }
    }
    if let Some(tr) = &report.trend {
        for (k, v) in [
            ("estimate", tr.estimate),
            ("se", tr.se),
            ("df", tr.df),
            ("t", tr.t),
            ("p", tr.p),
        ] {
            got.insert(format!("trend.{k}"), v);
        }
    }
    if let Some(c) = &report.covariate {
        got.insert("covariate.mean".into(), c.mean);
        got.insert("covariate_test.f".into(), c.test.f);
        got.insert("covariate_test.num_df".into(), c.test.num_df as f64);
        got.insert("covariate_test.den_df".into(), c.test.den_df);
        got.insert("covariate_test.p".into(), c.test.p);
    }
    got.insert("singular".into(), f64::from(u8::from(report.singular)));
    got
}

/// Every key of R's file against the report, each within `tol` relative
/// (absolute below 1e-12, for p values that underflow differently).
pub fn compare(report: &LmmReport, want: &BTreeMap<String, String>) {
    compare_numbers(&numbers(report), want);
}

/// [`compare`] on numbers already keyed.
pub fn compare_numbers(got: &BTreeMap<String, f64>, want: &BTreeMap<String, String>) {
    let mut failures = Vec::new();
    let mut compared = 0;
    for (key, value) in want {
        if key.ends_with("_version") || key == "n" {
            continue;
        }
        let w: f64 = value.parse().unwrap_or_else(|_| panic!("{key}: {value}"));
        let Some(&g) = got.get(key) else {
            failures.push(format!("{key}: missing (R: {w})"));
            continue;
        };
        compared += 1;
        let tol = if key.contains("kenward_roger") {
            1e-4
        } else {
            1e-5
        };
        let ok = (g - w).abs() <= tol * w.abs() || (g - w).abs() < 1e-12;
        if !ok {
            failures.push(format!(
                "{key}: {g} vs R {w} (rel {:.1e})",
                (g - w).abs() / w.abs()
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {compared} differ:\n{}",
        failures.len(),
        failures.join("\n")
    );
    // The report holds nothing R did not check (Kenward–Roger is absent
    // from ML fits on both sides).
    for key in got.keys() {
        assert!(want.contains_key(key), "{key} not in the R fixture");
    }
}
