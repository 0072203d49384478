//! `texsearch analyze` as a whole command: the files it writes, its
//! defaults, and the one-line errors on bad input, after which nothing has
//! been written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const HEADER: &str = "subject,trial,layout,condition,rt_s,hit\n";

fn texsearch(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("runs texsearch")
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/anova")
        .join(name)
}

/// A valid 6-subject × 5-layout dataset (Latin-square conditions) as CSV
/// rows, to be spoiled by the error tests.
fn good_rows() -> Vec<String> {
    let conds = ["Original", "Blurry", "Blurrier", "Sharp", "Sharper"];
    let mut rows = Vec::new();
    for s in 0..6 {
        for l in 0..5 {
            let rt = 2.0
                + 0.1 * f64::from(s)
                + 0.05 * f64::from(l)
                + f64::from((s * 7 + l * 3) % 4) * 0.2;
            rows.push(format!(
                "S{s},{l},L{l},{},{rt:.3},1",
                conds[((s + l) % 5) as usize]
            ));
        }
    }
    rows
}

fn write_csv(dir: &Path, name: &str, rows: &[String]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, format!("{HEADER}{}\n", rows.join("\n"))).unwrap();
    path
}

#[test]
fn writes_every_output_file_with_the_documented_json_shape() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let data = fixture("replicated.csv");
    let run = texsearch(
        dir.path(),
        &[
            "analyze",
            data.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--interaction",
            "--ss-type",
            "2",
        ],
    );
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let stdout = String::from_utf8(run.stdout).unwrap();
    assert!(stdout.contains("condition:layout"), "{stdout}");
    for name in texsearch::analysis::report::OUTPUT_FILES {
        let meta = std::fs::metadata(out.join(name)).unwrap_or_else(|_| panic!("{name} written"));
        assert!(meta.len() > 100, "{name} has content");
    }
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(json["n_trials"], 115);
    assert_eq!(json["n_analysed"], 115);
    assert_eq!(json["excluded"]["misses"], 0);
    assert_eq!(json["anova"]["ss_type"], 2);
    let terms: Vec<&str> = json["anova"]["terms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["term"].as_str().unwrap())
        .collect();
    assert_eq!(
        terms,
        ["subject", "layout", "condition", "condition:layout"]
    );
    for key in ["ss", "df", "ms", "f", "p", "partial_eta_sq"] {
        assert!(json["anova"]["terms"][2][key].is_number(), "{key}");
    }
    assert!(json["anova"]["residual"]["ms"].is_number());
    let first = &json["conditions"][0];
    assert!(first["mean_s"].as_f64().unwrap() <= json["conditions"][1]["mean_s"].as_f64().unwrap());
    assert_eq!(first["ci95_s"].as_array().unwrap().len(), 2);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains(
            "The condition × layout interaction was not significant, F(20, 66) = 1.06, p = .410"
        ),
        "{md}"
    );
    let png = std::fs::read(out.join("conditions.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let svg = std::fs::read_to_string(out.join("conditions.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("Blurrier"));
}

#[test]
fn defaults_read_the_default_experiment_and_its_sidecars_decide_the_published_means() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("experiments/texture-search/data");
    std::fs::create_dir_all(&data).unwrap();
    std::fs::copy(fixture("unbalanced.csv"), data.join("sub-01_ses-1.csv")).unwrap();
    // The default data folder is the default experiment's data_dir; the
    // experiment file comes with the files it names (its consent text).
    let experiments = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments");
    for entry in std::fs::read_dir(&experiments).unwrap() {
        let entry = entry.unwrap();
        if entry.file_type().unwrap().is_file() {
            std::fs::copy(
                entry.path(),
                dir.path().join("experiments").join(entry.file_name()),
            )
            .unwrap();
        }
    }
    let out = dir.path().join("analysis/texture-search");
    let sharper_published = || {
        let run = texsearch(dir.path(), &["analyze"]);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let table = std::fs::read_to_string(out.join("conditions.csv")).unwrap();
        let column = table
            .lines()
            .next()
            .unwrap()
            .split(',')
            .position(|c| c == "published_mean_s")
            .unwrap();
        let sharper = table.lines().find(|l| l.starts_with("Sharper,")).unwrap();
        sharper.split(',').nth(column).unwrap().to_string()
    };
    // Where the file lies does not make it Su's experiment: without a
    // sidecar recording it, her means are not shown.
    assert_eq!(sharper_published(), "");
    // The session's sidecar records the experiment it ran.
    let record = serde_json::json!({ "experiment": {
        "path": "experiments/texture-search.toml",
        "sha256": "0".repeat(64),
        "definition": { "name": "texture-search", "stimulus_set": "stimuli/sets/default", "seed": 1 },
    }});
    std::fs::write(data.join("sub-01_ses-1.json"), record.to_string()).unwrap();
    assert_eq!(sharper_published(), "2.12");
    let json = std::fs::read_to_string(out.join("report.json")).unwrap();
    assert!(
        json.contains("\"misses\": 5"),
        "the five misses are excluded and counted"
    );
    assert!(json.contains("\"published_mean_s\": 2.76"));
}

#[test]
fn max_rt_and_log_rt_change_what_is_analysed() {
    let dir = tempfile::tempdir().unwrap();
    let data = fixture("unbalanced.csv");
    let out = dir.path().join("o");
    let run = texsearch(
        dir.path(),
        &[
            "analyze",
            data.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--max-rt",
            "4",
            "--log-rt",
        ],
    );
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    let max_rt = json["excluded"]["max_rt"].as_u64().unwrap();
    assert!(max_rt > 0);
    assert_eq!(json["n_analysed"].as_u64().unwrap() + max_rt + 5, 106);
    // The table stays in seconds: every analysed mean is within the cut.
    for c in json["conditions"].as_array().unwrap() {
        assert!(c["mean_s"].as_f64().unwrap() < 4.0 && c["mean_s"].as_f64().unwrap() > 1.0);
    }
    assert_eq!(json["response"], "ln_rt_s");
    let run = texsearch(
        dir.path(),
        &[
            "analyze",
            data.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--include-misses",
        ],
    );
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(json["n_analysed"], 106);
    assert_eq!(json["excluded"]["misses"], 0);
}

/// Runs `analyze` on `rows`, expects failure with a one-line message that
/// contains `want`, and checks nothing was written.
fn assert_rejected(rows: &[String], extra: &[&str], want: &str) {
    let dir = tempfile::tempdir().unwrap();
    let data = write_csv(dir.path(), "trials.csv", rows);
    let out = dir.path().join("out");
    let mut args = vec![
        "analyze",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    let run = texsearch(dir.path(), &args);
    let stderr = String::from_utf8(run.stderr).unwrap();
    assert!(!run.status.success(), "accepted; wanted {want:?}");
    assert!(stderr.contains(want), "{stderr:?} should contain {want:?}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr:?}");
    assert!(!out.exists(), "nothing written on error ({want})");
}

#[test]
fn bad_values_are_rejected_naming_file_and_line() {
    let spoil = |line: usize, row: &str| {
        let mut rows = good_rows();
        rows[line - 2] = row.to_string();
        rows
    };
    assert_rejected(
        &spoil(5, "S0,3,L3,Sharp,fast,1"),
        &[],
        "trials.csv:5: column rt_s: expected a non-negative number of seconds, found \"fast\"",
    );
    assert_rejected(
        &spoil(6, "S0,4,L4,Sharp,-1.2,1"),
        &[],
        "trials.csv:6: column rt_s",
    );
    assert_rejected(
        &spoil(7, "S1,0,L0,Sharp,1.2,2"),
        &[],
        "trials.csv:7: column hit: expected 1 or 0 (or true or false), found \"2\"",
    );
    assert_rejected(&spoil(8, "S1,1,L1,7sharp,1.2,1"), &[], "trials.csv:8: column condition: expected a condition name (the thesis's Original, Blurry, Blurrier, Sharp, Sharper, or a set's own: letters, digits, '-' and '_', starting with a letter), found \"7sharp\"");
    assert_rejected(
        &spoil(9, "S1,1,L1,Blurrier,1.2,1"),
        &[],
        "trials.csv:9: duplicate trial: subject S1, trial 1 (layout L1, Blurrier) already at ",
    );
}

#[test]
fn missing_columns_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("trials.csv");
    std::fs::write(&data, "subject,layout,condition,rt\nS1,L1,Sharp,1.0\n").unwrap();
    let out = dir.path().join("out");
    let run = texsearch(
        dir.path(),
        &[
            "analyze",
            data.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    let stderr = String::from_utf8(run.stderr).unwrap();
    assert!(
        stderr.contains("trials.csv:1: missing columns rt_s, hit"),
        "{stderr}"
    );
    assert!(!out.exists());
}

#[test]
fn designs_that_cannot_be_analysed_are_rejected() {
    let one_subject: Vec<String> = good_rows()
        .into_iter()
        .filter(|r| r.starts_with("S0,"))
        .collect();
    assert_rejected(
        &one_subject,
        &[],
        "only one subject (S0) among the 5 analysed trials",
    );
    assert_rejected(
        &good_rows(),
        &["--max-rt", "0.5"],
        "no trials left to analyse: 30 read, 0 misses and 30 over --max-rt excluded",
    );
    let all_missed: Vec<String> = good_rows()
        .iter()
        .map(|r| format!("{}0", &r[..r.len() - 1]))
        .collect();
    assert_rejected(
        &all_missed,
        &[],
        "no trials left to analyse: 30 read, 30 misses",
    );
    // Condition follows layout: its effect cannot be told from layout's.
    let conds = ["Original", "Blurry", "Blurrier", "Sharp", "Sharper"];
    let confounded: Vec<String> = (0..4)
        .flat_map(|s| {
            (0..5).map(move |l| {
                format!(
                    "S{s},{l},L{l},{},{:.2},1",
                    conds[l],
                    2.0 + 0.1 * ((s * l % 3) as f64)
                )
            })
        })
        .collect();
    assert_rejected(&confounded, &[], "the design is rank-deficient: 4 of the 4 degrees of freedom of condition are aliased with subject and layout");
    assert_rejected(
        &good_rows(),
        &["--interaction"],
        "degrees of freedom of condition:layout are aliased",
    );
    // S1 is the only subject who saw L0 in Blurry.
    let empty_cell: Vec<String> = good_rows()
        .into_iter()
        .filter(|r| !r.starts_with("S1,0,"))
        .collect();
    assert_rejected(
        &empty_cell,
        &["--interaction"],
        "condition:layout cannot be estimated: 1 condition × layout cell without trials, e.g. layout L0 in Blurry",
    );
}

#[test]
fn a_failed_run_leaves_an_earlier_report_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("report.md"), "earlier").unwrap();
    let mut rows = good_rows();
    rows.push("S9,0,L0,Sharp,abc,1".into());
    let data = write_csv(dir.path(), "t.csv", &rows);
    let run = texsearch(
        dir.path(),
        &[
            "analyze",
            data.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(!run.status.success());
    assert_eq!(
        std::fs::read_to_string(out.join("report.md")).unwrap(),
        "earlier"
    );
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 1);
}

#[test]
fn model_lmm_adds_the_mixed_model_to_report_json_and_md() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/lmm/random.csv");
    let run = texsearch(
        dir.path(),
        &[
            "analyze",
            data.to_str().unwrap(),
            "--model",
            "lmm",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let lmm = &json["lmm"];
    for key in [
        "formula",
        "method",
        "converged",
        "singular",
        "fixed",
        "variance",
        "reml_criterion",
        "loglik",
        "aic",
        "bic",
        "condition_test",
        "lrt",
        "emmeans",
        "pairwise",
        "trend",
    ] {
        assert!(!lmm[key].is_null(), "lmm.{key} missing");
    }
    assert_eq!(lmm["method"], "REML");
    assert_eq!(lmm["pairwise"][0]["contrast"], "Original - Blurry");
    for key in [
        "f",
        "num_df",
        "den_df_satterthwaite",
        "p_satterthwaite",
        "den_df_kenward_roger",
        "p_kenward_roger",
    ] {
        assert!(
            lmm["condition_test"][key].is_number(),
            "condition_test.{key}"
        );
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("## Linear mixed model"), "{md}");
    assert!(
        md.contains("Kenward–Roger (scaled F, adjusted covariance): F(4, "),
        "{md}"
    );
    let ml = texsearch(
        dir.path(),
        &[
            "analyze",
            data.to_str().unwrap(),
            "--model",
            "lmm",
            "--ml",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(ml.status.success());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(json["lmm"]["method"], "ML");
    assert!(json["lmm"]["reml_criterion"].is_null());
}

#[test]
fn the_trend_names_the_conditions_and_weights_it_used_when_one_is_absent() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/lmm/random.csv");
    let text = std::fs::read_to_string(data).unwrap();
    let kept: Vec<&str> = text.lines().filter(|l| !l.contains(",Sharper,")).collect();
    let csv = dir.path().join("no-sharper.csv");
    std::fs::write(&csv, kept.join("\n") + "\n").unwrap();
    let run = texsearch(
        dir.path(),
        &[
            "analyze",
            csv.to_str().unwrap(),
            "--model",
            "lmm",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let line = md
        .lines()
        .find(|l| l.starts_with("Planned linear trend"))
        .unwrap_or_else(|| panic!("no trend line in\n{md}"));
    assert!(
        line.contains("order Blurrier < Blurry < Original < Sharp (weights −1.5, −0.5, 0.5, 1.5)"),
        "{line}"
    );
    assert!(!line.contains("Sharper") && !line.contains("−2"), "{line}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let weights: Vec<(String, f64)> = json["lmm"]["trend"]["weights"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| {
            (
                w["condition"].as_str().unwrap().to_string(),
                w["weight"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        weights,
        [
            ("Blurrier".to_string(), -1.5),
            ("Blurry".to_string(), -0.5),
            ("Original".to_string(), 0.5),
            ("Sharp".to_string(), 1.5)
        ]
    );
}

#[test]
fn an_absurd_search_time_is_excluded_and_counted_not_a_hang() {
    let dir = tempfile::tempdir().unwrap();
    let mut rows = good_rows();
    rows[0] = rows[0].replacen(&rows[0].split(',').nth(4).unwrap().to_string(), "1e200", 1);
    let csv = write_csv(dir.path(), "huge.csv", &rows);
    let started = std::time::Instant::now();
    let run = texsearch(
        dir.path(),
        &["analyze", csv.to_str().unwrap(), "--out", "out"],
    );
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(started.elapsed().as_secs() < 60);
    let md = std::fs::read_to_string(dir.path().join("out/report.md")).unwrap();
    assert!(md.contains("1 implausible (over 3600 s"), "{md}");
    assert!(md.contains("; 29 analysed"), "{md}");
}

#[test]
fn constant_search_times_are_a_clear_error_not_nan() {
    let dir = tempfile::tempdir().unwrap();
    let rows: Vec<String> = good_rows()
        .iter()
        .map(|r| {
            let mut f: Vec<&str> = r.split(',').collect();
            f[4] = "2.5";
            f.join(",")
        })
        .collect();
    let csv = write_csv(dir.path(), "const.csv", &rows);
    let run = texsearch(
        dir.path(),
        &["analyze", csv.to_str().unwrap(), "--out", "out"],
    );
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        err.contains("all 30 analysed search times are 2.5 s: there is no variation"),
        "{err}"
    );
    assert!(!dir.path().join("out").exists());
}

#[test]
fn a_header_naming_a_column_twice_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dup.csv");
    std::fs::write(
        &path,
        "subject,layout,condition,rt_s,hit,rt_s\nS1,L1,Sharp,1,1,2\n",
    )
    .unwrap();
    let run = texsearch(
        dir.path(),
        &["analyze", path.to_str().unwrap(), "--out", "out"],
    );
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        err.contains("dup.csv:1: the header names column rt_s twice (fields 4 and 6)"),
        "{err}"
    );
}

#[test]
fn a_failed_write_keeps_the_old_report_and_leaves_no_temporary() {
    let dir = tempfile::tempdir().unwrap();
    let csv = write_csv(dir.path(), "a.csv", &good_rows());
    let out = dir.path().join("out");
    let first = texsearch(
        dir.path(),
        &["analyze", csv.to_str().unwrap(), "--out", "out"],
    );
    assert!(first.status.success());
    // A folder where a report file must go: that rename fails after every
    // temporary was written.
    std::fs::remove_file(out.join("report.json")).unwrap();
    std::fs::create_dir(out.join("report.json")).unwrap();
    std::fs::write(out.join("report.json/keep"), "x").unwrap();
    let run = texsearch(
        dir.path(),
        &[
            "analyze",
            csv.to_str().unwrap(),
            "--ss-type",
            "1",
            "--out",
            "out",
        ],
    );
    assert!(!run.status.success());
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("report.json"), "{err}");
}

/// A session file as `texsearch run` writes it (every column of
/// [`texsearch::experiment::session::COLUMNS`]): subject `s` of a latin
/// square over 10 layouts, the same conditions in every session.
fn session_csv(s: usize, session: u32) -> String {
    use texsearch::experiment::session::COLUMNS;
    let conds = ["Original", "Blurry", "Blurrier", "Sharp", "Sharper"];
    let mut text = COLUMNS.join(",") + "\n";
    for t in 1..=10usize {
        let layout = (t * 3 + s) % 10;
        let rt = 1.5
            + 0.1 * s as f64
            + 0.03 * layout as f64
            + 0.2 * f64::from(session)
            + ((t * 7 + s * 5 + session as usize) % 6) as f64 * 0.15;
        let value = |column: &str| -> String {
            match column {
                "subject" => format!("0{s}"),
                "session" => session.to_string(),
                "run" => "1".into(),
                "trial" => t.to_string(),
                "layout" => format!("scene{layout:02}"),
                "condition" => conds[(s + layout) % 5].into(),
                "image" => format!("scene{layout:02}_x.png"),
                "outcome" => "hit".into(),
                "hit" => "1".into(),
                "rt_s" => format!("{rt:.3}"),
                "practice" => "0".into(),
                "flags" => String::new(),
                _ => "0".into(),
            }
        };
        text += &COLUMNS.map(value).join(",");
        text.push('\n');
    }
    text
}

#[test]
fn sessions_one_and_two_of_the_same_subjects_are_pooled() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("experiments/texture-search/data");
    std::fs::create_dir_all(&data).unwrap();
    for s in 1..=5 {
        for session in [1, 2] {
            std::fs::write(
                data.join(format!("sub-0{s}_ses-{session}.csv")),
                session_csv(s, session),
            )
            .unwrap();
        }
    }
    let run = texsearch(dir.path(), &["analyze", "experiments/texture-search/data"]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let out = dir.path().join("analysis/texture-search");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(json["n_analysed"], 100);
    assert_eq!(json["n_sessions"], 10);
    assert_eq!(json["sessions"], serde_json::json!(["1", "2"]));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("100 analysed (5 subjects, 10 layouts, 10 sessions pooled (sessions 1 and 2))"),
        "{md}"
    );

    // The interaction on the replicated cells: type II drops the 4 df the
    // latin square aliases with subject and says so; type III refuses.
    let run = texsearch(
        dir.path(),
        &[
            "analyze",
            "experiments/texture-search/data",
            "--interaction",
            "--ss-type",
            "2",
            "--out",
            "o2",
        ],
    );
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let md = std::fs::read_to_string(dir.path().join("o2/report.md")).unwrap();
    assert!(
        md.contains("4 of the 36 degrees of freedom of condition:layout are aliased with subject, layout and condition in this design and were dropped: condition:layout is tested on the remaining 32"),
        "{md}"
    );
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("o2/report.json")).unwrap()).unwrap();
    assert_eq!(json["anova"]["terms"][3]["df"], 32);
    assert_eq!(json["anova"]["terms"][3]["aliased_df"], 4);
    assert_eq!(json["anova"]["terms"][0]["aliased_df"], 4);
    let run = texsearch(
        dir.path(),
        &[
            "analyze",
            "experiments/texture-search/data",
            "--interaction",
            "--out",
            "o3",
        ],
    );
    let stderr = String::from_utf8(run.stderr).unwrap();
    assert!(!run.status.success());
    assert!(
        stderr.contains("type III sums of squares are not defined")
            && stderr.contains("assignment = \"random\""),
        "{stderr}"
    );
    assert!(!dir.path().join("o3").exists());

    // The same session file given twice is still a duplicate, naming both
    // lines.
    let one = "experiments/texture-search/data/sub-01_ses-1.csv";
    let run = texsearch(dir.path(), &["analyze", one, one, "--out", "o4"]);
    let stderr = String::from_utf8(run.stderr).unwrap();
    assert!(
        stderr.contains(&format!(
            "{one}:2: duplicate trial: subject 01, session 1, trial 1 (layout scene04, Original) already at {one}:2"
        )),
        "{stderr}"
    );
}

/// Runs `analyze` with `args` into `dir/<out>` and returns report.json.
fn analyze_json(dir: &Path, out: &str, args: &[&str]) -> serde_json::Value {
    let out_dir = dir.join(out);
    let mut all = vec!["analyze", "--out", out_dir.to_str().unwrap()];
    all.extend(args);
    let run = texsearch(dir, &all);
    assert!(
        run.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    serde_json::from_slice(&std::fs::read(out_dir.join("report.json")).unwrap()).unwrap()
}

/// The numbers of two analyses that must agree (everything but the files
/// and options).
fn assert_same_numbers(a: &serde_json::Value, b: &serde_json::Value, what: &str) {
    for key in ["n_analysed", "n_subjects", "n_layouts", "excluded"] {
        assert_eq!(a[key], b[key], "{what}: {key}");
    }
    let close = |x: &serde_json::Value, y: &serde_json::Value, k: &str| {
        let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
        assert!(
            (x - y).abs() <= 1e-12 * x.abs().max(1.0),
            "{what}: {k} {x} vs {y}"
        );
    };
    for (x, y) in a["conditions"]
        .as_array()
        .unwrap()
        .iter()
        .zip(b["conditions"].as_array().unwrap())
    {
        assert_eq!(x["condition"], y["condition"], "{what}");
        assert_eq!(x["n"], y["n"], "{what}");
        close(&x["mean_s"], &y["mean_s"], "mean_s");
    }
    for (x, y) in a["anova"]["terms"]
        .as_array()
        .unwrap()
        .iter()
        .zip(b["anova"]["terms"].as_array().unwrap())
    {
        close(&x["ss"], &y["ss"], "ss");
        close(&x["p"], &y["p"], "p");
    }
}

#[test]
fn psychopy_and_jspsych_files_read_with_column_maps_give_the_native_analysis() {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/other-tools");
    let dir = tempfile::tempdir().unwrap();
    let native = analyze_json(
        dir.path(),
        "native",
        &[fixtures.join("native.csv").to_str().unwrap()],
    );
    assert_eq!(native["n_analysed"], 19);
    assert_eq!(native["excluded"]["misses"], 1);

    let psychopy = analyze_json(
        dir.path(),
        "psychopy",
        &[
            fixtures.join("psychopy").to_str().unwrap(),
            "--column",
            "subject=participant",
            "--column",
            "layout=scene",
            "--column",
            "condition=cond",
            "--column",
            "rt_s=mouse.time",
            "--column",
            "hit=correct",
            "--column",
            "trial=trials.thisN",
            "--condition-map",
            "orig=Original,blur1=Blurry,blur2=Blurrier,sharp1=Sharp,sharp2=Sharper",
        ],
    );
    assert_same_numbers(&psychopy, &native, "PsychoPy");
    // One instructions row per session file.
    assert_eq!(psychopy["non_trial_rows"], 4);
    assert_eq!(
        psychopy["options"]["read"]["columns"][3]["theirs"],
        "mouse.time"
    );

    let jspsych = analyze_json(
        dir.path(),
        "jspsych",
        &[
            fixtures.join("jspsych").to_str().unwrap(),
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
            "original=Original,blurry-1=Blurry,blurry-2=Blurrier,sharp-1=Sharp,sharp-2=Sharper",
        ],
    );
    assert_same_numbers(&jspsych, &native, "jsPsych");
    // An instructions screen and five fixation crosses per subject.
    assert_eq!(jspsych["non_trial_rows"], 4 * 6);
    let md = std::fs::read_to_string(dir.path().join("jspsych/report.md")).unwrap();
    assert!(md.contains("24 rows without layout and condition"), "{md}");

    // With a map that lists some labels only, the first label it forgot
    // is an error that names the mapped column and what the map allows
    // (a forgotten label is not read as a condition of its own).
    let run = texsearch(
        dir.path(),
        &[
            "analyze",
            fixtures.join("psychopy").to_str().unwrap(),
            "--column",
            "subject=participant",
            "--column",
            "layout=scene",
            "--column",
            "condition=cond",
            "--column",
            "rt_s=mouse.time",
            "--column",
            "hit=correct",
            "--condition-map",
            "orig=Original",
            "--out",
            "x",
        ],
    );
    let stderr = String::from_utf8(run.stderr).unwrap();
    assert!(
        stderr.contains(":3: column cond (condition): expected a --condition-map label (orig) or one of its conditions (Original); with a map, every other label must be mapped too, found \"sharp2\""),
        "{stderr}"
    );
    // A mapped column the file lacks is named as the file would name it.
    let run = texsearch(
        dir.path(),
        &[
            "analyze",
            fixtures.join("native.csv").to_str().unwrap(),
            "--column",
            "rt_s=mouse.time",
            "--out",
            "x",
        ],
    );
    let stderr = String::from_utf8(run.stderr).unwrap();
    assert!(
        stderr.contains("native.csv:1: missing column mouse.time (for rt_s)"),
        "{stderr}"
    );
    // Malformed option strings are refused by the argument parser.
    for bad in [
        ["--column", "rt=mouse.time"],
        ["--column", "rt_s"],
        ["--rt-unit", "us"],
        ["--condition-map", "orig=7sharp"],
    ] {
        let run = texsearch(dir.path(), &["analyze", "native.csv", bad[0], bad[1]]);
        assert_eq!(run.status.code(), Some(2), "{bad:?}");
    }
}

#[test]
fn min_rt_drops_anticipations_and_counts_them() {
    let dir = tempfile::tempdir().unwrap();
    let data = fixture("unbalanced.csv");
    let text = std::fs::read_to_string(&data).unwrap();
    // Hits faster than 1.5 s in the fixture, counted independently.
    let fast = text
        .lines()
        .skip(1)
        .filter(|l| {
            let f: Vec<&str> = l.split(',').collect();
            f[5] == "1" && f[4].parse::<f64>().unwrap() < 1.5
        })
        .count();
    assert!(fast > 0);
    let json = analyze_json(
        dir.path(),
        "o",
        &[data.to_str().unwrap(), "--min-rt", "1.5"],
    );
    assert_eq!(json["excluded"]["min_rt"], fast);
    assert_eq!(
        json["n_analysed"].as_u64().unwrap() as usize,
        106 - 5 - fast
    );
    let md = std::fs::read_to_string(dir.path().join("o/report.md")).unwrap();
    assert!(
        md.contains(&format!("{fast} shorter than 1.5 s (anticipations)")),
        "{md}"
    );
}

#[test]
fn a_device_given_as_data_is_a_one_line_error_not_an_abort() {
    let dir = tempfile::tempdir().unwrap();
    let out = texsearch(dir.path(), &["analyze", "/dev/zero"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("/dev/zero") && stderr.contains("not a regular file"),
        "{stderr}"
    );
}

#[test]
fn a_model_that_fits_every_trial_exactly_is_refused_not_tested() {
    // Search times that are exactly subject + layout + condition effects
    // (binary fractions, so the sums are exact): no error variance is left.
    let conds = ["Original", "Blurry", "Blurrier", "Sharp", "Sharper"];
    let mut rows = Vec::new();
    for s in 0..6u32 {
        for l in 0..5u32 {
            let c = (s + l) % 5;
            let rt = 2.0 + 0.25 * f64::from(s) + 0.125 * f64::from(l) + 0.5 * f64::from(c);
            rows.push(format!("S{s},{l},L{l},{},{rt},1", conds[c as usize]));
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let data = write_csv(dir.path(), "exact.csv", &rows);
    for model in [None, Some("lmm")] {
        let mut args = vec!["analyze", data.to_str().unwrap(), "--out", "report"];
        if let Some(m) = model {
            args.extend(["--model", m]);
        }
        let out = texsearch(dir.path(), &args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        // A one-line error, never a panic (exit 101) or F = inf.
        assert_eq!(out.status.code(), Some(1), "{model:?}: {stderr}");
        assert!(
            stderr.contains("residual sum of squares is 0"),
            "{model:?}: {stderr}"
        );
    }
}
