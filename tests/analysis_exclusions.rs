//! `--min-accuracy`, `--min-rt`, `--max-rt` and `--trim-sd`, the accuracy
//! table and the geometric means of `--log-rt`, against an independent
//! implementation: `tests/fixtures/exclusions/make-fixtures.R` applies the
//! same rules in R and fits the model with `lm`, `car::Anova` and
//! `emmeans`. Every count must be equal and every number agree to 1e-8
//! relative, from texsearch's own columns and from a jsPsych-style file
//! read through `--column`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use texsearch::analysis::{analyze, data::Trials, Analysis, AnalysisError, Options};

mod r_reference_support;
use r_reference_support::{assert_close, num, rows};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/exclusions")
        .join(name)
}

/// The rows of `expected-<what>.csv` for `case`.
fn expected(what: &str, case: &str) -> Vec<HashMap<String, String>> {
    rows(&fixture(&format!("expected-{what}.csv")))
        .into_iter()
        .filter(|row| row["case"] == case)
        .collect()
}

fn count(row: &HashMap<String, String>, key: &str) -> usize {
    row[key]
        .parse()
        .unwrap_or_else(|_| panic!("{key} = {:?}", row[key]))
}

/// The options of the fixture's cases (make-fixtures.R's `cases`).
fn options(case: &str) -> Options {
    Options {
        min_accuracy: Some(0.8),
        min_rt_s: Some(0.3),
        max_rt_s: Some(20.0),
        trim_sd: Some(if case == "log" { 2.0 } else { 2.5 }),
        log_rt: case == "log",
        ..Options::default()
    }
}

/// The same options on the command line.
fn cli_options(case: &str) -> Vec<&'static str> {
    let mut args = vec![
        "--min-accuracy",
        "0.8",
        "--min-rt",
        "0.3",
        "--max-rt",
        "20",
        "--trim-sd",
    ];
    if case == "log" {
        args.extend(["2", "--log-rt"]);
    } else {
        args.push("2.5");
    }
    args
}

fn native(case: &str) -> Analysis {
    let trials = Trials::read(&[fixture("trials.csv")]).unwrap();
    analyze(&trials, &options(case)).unwrap()
}

/// Checks every number of `a` that the fixture has for `case`; with
/// `misclicks` false, that the accuracy table has no misclicks at all.
fn assert_matches_r(a: &Analysis, case: &str, misclicks: bool) {
    let e = &a.excluded;
    for row in expected("excluded", case) {
        let got = match row["reason"].as_str() {
            "min_accuracy" => e.min_accuracy,
            "misses" => e.misses,
            "implausible" => e.implausible,
            "max_rt" => e.max_rt,
            "min_rt" => e.min_rt,
            "trim_sd" => e.trim_sd,
            "analysed" => a.n_analysed,
            other => panic!("unknown reason {other}"),
        };
        assert_eq!(got, count(&row, "count"), "{case}: {}", row["reason"]);
    }
    let subjects = expected("subjects", case);
    let low: Vec<_> = subjects
        .iter()
        .filter(|r| r["kind"] == "min_accuracy")
        .collect();
    assert_eq!(e.min_accuracy_subjects.len(), low.len(), "{case}");
    for (got, want) in e.min_accuracy_subjects.iter().zip(&low) {
        assert_eq!(got.subject, want["subject"]);
        assert_eq!(
            (got.trials, got.hits),
            (count(want, "trials"), count(want, "hits"))
        );
        assert_eq!(got.hit_rate, got.hits as f64 / got.trials as f64);
    }
    let untrimmed: Vec<&str> = subjects
        .iter()
        .filter(|r| r["kind"] == "untrimmed")
        .map(|r| r["subject"].as_str())
        .collect();
    assert_eq!(e.trim_sd_untrimmed_subjects, untrimmed, "{case}");

    let acc = expected("accuracy", case);
    let (all, by_condition) = acc.split_last().unwrap();
    assert_eq!(a.accuracy.conditions.len(), by_condition.len());
    let rows = a.accuracy.rows();
    for (got, want) in rows.zip(by_condition.iter().chain(std::iter::once(all))) {
        let what = format!("{case} accuracy {}", want["condition"]);
        assert_eq!(got.0, want["condition"], "{what}");
        assert_eq!(
            (got.1, got.2),
            (count(want, "trials"), count(want, "hits")),
            "{what}"
        );
        assert_close(&what, got.3, num(want, "hit_rate"));
        match got.4 {
            Some(m) if misclicks => assert_close(&what, m, num(want, "misclicks_per_trial")),
            None if !misclicks => {}
            other => panic!("{what}: misclicks {other:?}"),
        }
    }

    let conditions = expected("conditions", case);
    assert_eq!(a.conditions.len(), conditions.len());
    for want in &conditions {
        let got = a
            .conditions
            .iter()
            .find(|r| r.condition.name() == want["condition"])
            .unwrap();
        let what = format!("{case} table {}", want["condition"]);
        assert_eq!(got.n, count(want, "n"), "{what}");
        assert_close(&what, got.mean_s, num(want, "mean_s"));
        assert_close(&what, got.sd_s.unwrap(), num(want, "sd_s"));
        let ci = got.ci95_s.unwrap();
        assert_close(&what, ci[0], num(want, "ci95_low_s"));
        assert_close(&what, ci[1], num(want, "ci95_high_s"));
        if case == "log" {
            assert_close(
                &what,
                got.geometric_mean_s.unwrap(),
                num(want, "geometric_mean_s"),
            );
            let g = got.geometric_ci95_s.unwrap();
            assert_close(&what, g[0], num(want, "geometric_ci95_low_s"));
            assert_close(&what, g[1], num(want, "geometric_ci95_high_s"));
        } else {
            assert_eq!((got.geometric_mean_s, got.geometric_ci95_s), (None, None));
        }
    }

    for want in expected("anova", case) {
        let what = format!("{case} ANOVA {}", want["term"]);
        if want["term"] == "Residual" {
            assert_close(&what, a.anova.residual.ss, num(&want, "ss"));
            assert_eq!(a.anova.residual.df, count(&want, "df"), "{what}");
            continue;
        }
        let got = a
            .anova
            .terms
            .iter()
            .find(|t| t.term.name() == want["term"])
            .unwrap();
        assert_close(&what, got.ss, num(&want, "ss"));
        assert_eq!(got.df, count(&want, "df"), "{what}");
        assert_close(&what, got.f, num(&want, "f"));
        assert_close(&what, got.p, num(&want, "p"));
    }

    let emmeans = expected("emmeans", case);
    assert_eq!(a.emmeans.len(), emmeans.len());
    for (got, want) in a.emmeans.iter().zip(&emmeans) {
        let what = format!("{case} EMM {}", want["condition"]);
        assert_eq!(got.condition.name(), want["condition"]);
        assert_eq!(got.df, count(want, "df"), "{what}");
        assert_close(&what, got.emm, num(want, "emm"));
        assert_close(&what, got.se, num(want, "se"));
        assert_close(&what, got.ci95[0], num(want, "lower_cl"));
        assert_close(&what, got.ci95[1], num(want, "upper_cl"));
        if case == "log" {
            assert_close(
                &what,
                got.geometric_mean_s.unwrap(),
                num(want, "geometric_mean_s"),
            );
            let g = got.geometric_ci95_s.unwrap();
            assert_close(&what, g[0], num(want, "geometric_lower_s"));
            assert_close(&what, g[1], num(want, "geometric_upper_s"));
        } else {
            assert_eq!(got.geometric_mean_s, None);
        }
    }

    let pairwise = expected("pairwise", case);
    assert_eq!(a.pairwise.len(), pairwise.len());
    for (got, want) in a.pairwise.iter().zip(&pairwise) {
        let what = format!("{case} {} - {}", want["a"], want["b"]);
        assert_eq!((got.a.name(), got.b.name()), (&*want["a"], &*want["b"]));
        assert_close(&what, got.estimate, num(want, "estimate"));
        assert_close(&what, got.se, num(want, "se"));
        assert_close(&what, got.t, num(want, "t"));
        assert_close(&what, got.p_holm, num(want, "p_holm"));
        assert_close(&what, got.ci95[0], num(want, "lower_cl"));
        assert_close(&what, got.ci95[1], num(want, "upper_cl"));
        if case == "log" {
            assert_close(&what, got.ratio.unwrap(), num(want, "ratio"));
            let r = got.ratio_ci95.unwrap();
            assert_close(&what, r[0], num(want, "ratio_lower"));
            assert_close(&what, r[1], num(want, "ratio_upper"));
        } else {
            assert_eq!((got.ratio, got.ratio_ci95), (None, None));
        }
    }
}

#[test]
fn exclusions_accuracy_and_tables_agree_with_r_in_seconds() {
    assert_matches_r(&native("seconds"), "seconds", true);
}

#[test]
fn exclusions_geometric_means_and_ratios_agree_with_r_on_the_log_scale() {
    let a = native("log");
    assert_matches_r(&a, "log", true);
    // The log scale trims other trials than seconds do: the fixture is
    // only a test of the scale if the two differ.
    assert_ne!(a.excluded.trim_sd, native("seconds").excluded.trim_sd);
}

#[test]
fn without_the_options_nothing_is_trimmed_and_no_subject_is_dropped() {
    let trials = Trials::read(&[fixture("trials.csv")]).unwrap();
    let a = analyze(&trials, &Options::default()).unwrap();
    assert_eq!((a.excluded.trim_sd, a.excluded.min_accuracy), (0, 0));
    assert!(a.excluded.min_accuracy_subjects.is_empty());
    assert!(a.excluded.trim_sd_untrimmed_subjects.is_empty());
    // Practice trials are neither data nor accuracy: 7 × 30 + 5 main trials.
    assert_eq!(a.accuracy.trials, 215);
    assert_eq!(a.n_trials, 215);
}

#[test]
fn out_of_range_options_are_refused_by_the_library() {
    let trials = Trials::read(&[fixture("trials.csv")]).unwrap();
    for (options, want) in [
        (
            Options {
                trim_sd: Some(0.5),
                ..Options::default()
            },
            "--trim-sd 0.5: expected a number of SDs from 1 to 10",
        ),
        (
            Options {
                min_accuracy: Some(f64::NAN),
                ..Options::default()
            },
            "--min-accuracy NaN: expected a hit rate from 0 to 1",
        ),
    ] {
        let e = analyze(&trials, &options).unwrap_err();
        assert!(matches!(e, AnalysisError::OptionRange { .. }), "{e}");
        assert_eq!(e.to_string(), want);
    }
}

fn texsearch(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("runs texsearch")
}

/// Runs `analyze` into `dir/<out>`; returns report.json and report.md.
fn run_cli(dir: &Path, out: &str, args: &[&str]) -> (serde_json::Value, String) {
    let out_dir = dir.join(out);
    let mut all = vec!["analyze", "--out", out_dir.to_str().unwrap()];
    all.extend(args);
    let run = texsearch(dir, &all);
    assert!(
        run.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let json =
        serde_json::from_slice(&std::fs::read(out_dir.join("report.json")).unwrap()).unwrap();
    (
        json,
        std::fs::read_to_string(out_dir.join("report.md")).unwrap(),
    )
}

#[test]
fn the_report_counts_every_exclusion_by_reason() {
    let dir = tempfile::tempdir().unwrap();
    let data = fixture("trials.csv");
    let mut args = vec![data.to_str().unwrap()];
    args.extend(cli_options("log"));
    let (json, md) = run_cli(dir.path(), "o", &args);
    let e = &json["excluded"];
    for (key, want) in [
        ("min_accuracy", 30),
        ("misses", 12),
        ("implausible", 1),
        ("max_rt", 1),
        ("min_rt", 5),
        ("trim_sd", 7),
    ] {
        assert_eq!(e[key], want, "{key}");
    }
    assert_eq!(e["min_accuracy_subjects"][0]["subject"], "S03");
    assert_eq!(e["min_accuracy_subjects"][0]["hits"], 19);
    assert_eq!(e["trim_sd_untrimmed_subjects"][0], "S08");
    assert!(
        md.contains(
            "Excluded: 30 trials of 1 subject with a hit rate below 0.8 (S03: 19 of 30 hits), 12 misses, 1 longer than 20 s, 5 shorter than 0.3 s (anticipations), 1 implausible (over 3600 s, a recording error), 7 more than 2 SDs from their subject's mean of ln rt_s."
        ),
        "{md}"
    );
    assert!(
        md.contains("The 2-SD trim was made once per subject, on ln rt_s of the trials left after the other exclusions (sample SD, n − 1). Subject S08 had fewer than 3 trials left and was not trimmed."),
        "{md}"
    );
    // The accuracy table, beside Table 5.1, with misclicks.
    assert!(md.contains("## Accuracy by condition\n\nOver the main (non-practice) trials, misses included, before the search-time exclusions and after the subject exclusion by --min-accuracy."), "{md}");
    assert!(md.contains("| Condition | Trials | Hits | Hit rate | Misclicks per trial |"));
    assert!(md.contains("| Sharp | 37 | 32 | .865 | 0.189 |"), "{md}");
    assert!(md.contains("| All | 185 | 173 | .935 | 0.319 |"), "{md}");
    // Geometric means and ratios beside the log-scale tables.
    assert!(md.contains("| Condition | n | Mean (s) | SD (s) | SE (s) | 95% CI (s) | Geometric mean (s) | 95% CI (s) |"));
    assert!(md.contains("| Contrast | Difference (ln s) | SE (ln s) | 95% CI (ln s) | t | p | p (Holm) | Ratio | 95% CI (ratio) |"));
    let csv = std::fs::read_to_string(dir.path().join("o/accuracy.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("condition,trials,hits,hit_rate,misclicks_per_trial")
    );
    assert_eq!(csv.lines().count(), 7, "{csv}");
    let pairwise = std::fs::read_to_string(dir.path().join("o/pairwise.csv")).unwrap();
    let first: Vec<&str> = pairwise.lines().nth(1).unwrap().split(',').collect();
    let want = &expected("pairwise", "log")[0];
    assert_close(
        "pairwise.csv ratio",
        first[10].parse().unwrap(),
        num(want, "ratio"),
    );
    assert_close(
        "pairwise.csv ratio high",
        first[12].parse().unwrap(),
        num(want, "ratio_upper"),
    );
}

#[test]
fn jspsych_data_without_misclicks_give_the_same_exclusions_through_column_maps() {
    let dir = tempfile::tempdir().unwrap();
    let native_data = fixture("trials.csv");
    let js = fixture("jspsych");
    for case in ["seconds", "log"] {
        let mut args = vec![
            js.to_str().unwrap(),
            "--column",
            "subject=subject_id",
            "--column",
            "layout=scene",
            "--column",
            "condition=emphasis",
            "--column",
            "rt_s=rt",
            "--column",
            "hit=correct",
            "--column",
            "trial=trial_index",
            "--rt-unit",
            "ms",
            "--condition-map",
            "original=Original,blurry=Blurry,blurrier=Blurrier,sharp=Sharp,sharper=Sharper",
        ];
        args.extend(cli_options(case));
        let (json, md) = run_cli(dir.path(), &format!("js-{case}"), &args);
        let mut native_args = vec![native_data.to_str().unwrap()];
        native_args.extend(cli_options(case));
        let (native, _) = run_cli(dir.path(), &format!("native-{case}"), &native_args);
        assert_eq!(json["excluded"], native["excluded"], "{case}");
        assert_eq!(json["n_analysed"], native["n_analysed"], "{case}");
        // The library analysis of the same files, checked against R.
        let read = texsearch::analysis::data::ReadOptions {
            columns: [
                "subject=subject_id",
                "layout=scene",
                "condition=emphasis",
                "rt_s=rt",
                "hit=correct",
                "trial=trial_index",
            ]
            .iter()
            .map(|m| m.parse().unwrap())
            .collect(),
            rt_unit: texsearch::analysis::data::RtUnit::Ms,
            conditions:
                "original=Original,blurry=Blurry,blurrier=Blurrier,sharp=Sharp,sharper=Sharper"
                    .parse()
                    .unwrap(),
        };
        let trials = Trials::read_with(std::slice::from_ref(&js), &read).unwrap();
        assert_matches_r(&analyze(&trials, &options(case)).unwrap(), case, false);
        // No misclicks column: the column is absent, never zeros.
        for row in json["accuracy"]["conditions"].as_array().unwrap() {
            assert!(row.get("misclicks_per_trial").is_none(), "{row}");
        }
        assert_eq!(json["accuracy"]["trials_without_misclicks"], 185);
        assert!(
            md.contains("Misclicks are not shown: 185 of the 185 trials come from files without a `misclicks` column."),
            "{md}"
        );
        assert!(
            md.contains("| Condition | Trials | Hits | Hit rate |\n"),
            "{md}"
        );
        let csv =
            std::fs::read_to_string(dir.path().join(format!("js-{case}/accuracy.csv"))).unwrap();
        assert!(csv.starts_with("condition,trials,hits,hit_rate\n"), "{csv}");
    }
}

#[test]
fn bad_option_values_and_nothing_left_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let data = fixture("trials.csv");
    let data = data.to_str().unwrap();
    for (args, want) in [
        (
            ["--trim-sd", "0.5"],
            "invalid value '0.5' for '--trim-sd <K>': expected a number of SDs from 1 to 10",
        ),
        (
            ["--trim-sd", "11"],
            "expected a number of SDs from 1 to 10, got \"11\"",
        ),
        (
            ["--min-accuracy", "1.5"],
            "invalid value '1.5' for '--min-accuracy <A>': expected a hit rate from 0 to 1",
        ),
    ] {
        let run = texsearch(
            dir.path(),
            &["analyze", data, args[0], args[1], "--out", "x"],
        );
        assert_eq!(run.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(stderr.contains(want), "{stderr}");
    }
    // A hit rate of 1 leaves S01, S02 and S08 (65 trials, all hits); no
    // search is as short as 0.1 s.
    let run = texsearch(
        dir.path(),
        &[
            "analyze",
            data,
            "--min-accuracy",
            "1",
            "--max-rt",
            "0.1",
            "--trim-sd",
            "3",
            "--out",
            "x",
        ],
    );
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("no trials left to analyse: 215 read, 150 of 5 subjects below --min-accuracy 1, 0 misses, 65 over --max-rt and 0 beyond --trim-sd 3 excluded"),
        "{stderr}"
    );
    assert!(!dir.path().join("x").exists());
}
