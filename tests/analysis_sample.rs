//! A study of lab and online sessions analysed together, against R.
//!
//! tests/fixtures/sample holds two data folders (lab and online sessions with
//! sidecars, a declined lab session, an online screen-out, a sidecar written
//! before sessions recorded their mode) and `expected.csv`, which
//! `make-fixtures.R` computed with base R (the participants paragraph's
//! numbers), lme4/lmerTest (rt ~ condition * mode + (1|subject) + (1|layout)
//! by REML, type III F with Satterthwaite df) and emmeans (pairwise
//! contrasts with CIs, the per-mode means), and the Nakagawa–Schielzeth R²
//! from VarCorr. `analyze --model lmm --by mode` must give every one of
//! those numbers.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use serde_json::Value;

const SAMPLE: &str = "tests/fixtures/sample";

/// R's numbers, by key.
fn expected() -> BTreeMap<String, String> {
    let text = std::fs::read_to_string(Path::new(SAMPLE).join("expected.csv")).unwrap();
    text.lines()
        .skip(1)
        .filter_map(|l| l.split_once(','))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

/// `analyze` on both folders; report.json and report.md.
fn analyze(out: &Path) -> (Value, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .arg("analyze")
        .arg(Path::new(SAMPLE).join("lab"))
        .arg(Path::new(SAMPLE).join("online"))
        .args(["--model", "lmm", "--by", "mode", "--out"])
        .arg(out)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let json =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    (
        json,
        std::fs::read_to_string(out.join("report.md")).unwrap(),
    )
}

/// The entry of `list` whose `field` is `name`.
fn named<'a>(list: &'a Value, field: &str, name: &str) -> &'a Value {
    list.as_array()
        .unwrap()
        .iter()
        .find(|e| e[field] == name)
        .unwrap_or_else(|| panic!("no {field} {name:?} in {list}"))
}

/// Where R's key is in report.json, or `None` for R's version lines.
fn ours(report: &Value, key: &str) -> Option<f64> {
    let parts: Vec<&str> = key.split('.').collect();
    let lmm = &report["lmm"];
    let p = &report["participants"];
    let v = match parts[..] {
        [_] | [_, "version"] => return None,
        ["participants", "n_analysed"] => p["n_analysed"].clone(),
        ["participants", "declined"] => p["declined"].clone(),
        ["participants", "screened_out"] => p["screened_out"].as_array().unwrap().len().into(),
        ["participants", "age", stat] => {
            named(&p["numbers"], "field", "age")["summary"][stat].clone()
        }
        ["participants", field, level] => named(
            &named(&p["choices"], "field", field)["counts"],
            "level",
            level,
        )["n"]
            .clone(),
        ["mode", mode, what] => named(&p["modes"], "mode", mode)[what].clone(),
        ["fixed", term, what] => named(&lmm["fixed"], "term", term)[what].clone(),
        ["test", "condition", what] => lmm["condition_test"][match what {
            "den_df" => "den_df_satterthwaite",
            "p" => "p_satterthwaite",
            other => other,
        }]
        .clone(),
        ["test", term, what] => named(&lmm["mode_tests"], "term", term)[what].clone(),
        ["pairwise", pair, what] => {
            let contrast = pair.replacen('-', " - ", 1);
            named(&lmm["pairwise"], "contrast", &contrast)[what].clone()
        }
        ["mode_emmean", mode, what] => named(&lmm["mode_emmeans"], "mode", mode)[what].clone(),
        ["r2", which] => lmm["r_squared"][which].clone(),
        _ => panic!("R's key {key} has no place in report.json"),
    };
    Some(
        v.as_f64()
            .unwrap_or_else(|| panic!("{key}: {v} is not a number")),
    )
}

#[test]
fn lab_and_online_sessions_together_match_r_to_one_part_in_a_million() {
    let out = tempfile::tempdir().unwrap();
    let (report, _) = analyze(out.path());
    let mut compared = 0;
    for (key, value) in expected() {
        let Some(got) = ours(&report, &key) else {
            continue;
        };
        let want: f64 = value.parse().unwrap();
        let tolerance = 1e-6 * want.abs().max(1e-300);
        assert!(
            (got - want).abs() <= tolerance,
            "{key}: texsearch {got}, R {want}"
        );
        compared += 1;
    }
    assert!(compared >= 120, "only {compared} of R's numbers compared");
}

#[test]
fn the_report_opens_with_the_participants_paragraph() {
    let out = tempfile::tempdir().unwrap();
    let (_, md) = analyze(out.path());
    let first = md.split("## ").nth(1).expect("a first section");
    assert!(first.starts_with("Participants"), "{md}");
    for words in [
        "13 participants were analysed (6 lab, 7 online)",
        "1 declined consent",
        "1 was screened out (screen too small)",
        "Age M = 30.5, SD = 7.9, range 20–44 years (n = 13)",
        "Sex: 7 F, 5 M, 1 other",
        "Handedness: 10 right, 3 left",
    ] {
        assert!(first.contains(words), "{words:?} not in {first}");
    }
}
