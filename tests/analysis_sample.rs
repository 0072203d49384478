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

#[test]
fn report_md_says_how_the_modes_differ_and_lmm_pairwise_csv_holds_r_s_contrasts() {
    let out = tempfile::tempdir().unwrap();
    let (_, md) = analyze(out.path());
    // R: mode F(1, 10.98) = 6.037, p = .0319; condition:mode F(4, 211.86) = 1.053, p = .381.
    for words in [
        "Mode: F(1, 11.0) = 6.04, p = .032 (Satterthwaite df).",
        "Condition × mode: F(4, 211.9) = 1.05, p = .381 (Satterthwaite df).",
        "The modes differ in overall search time (p = .032), but the effect of condition did not differ between them (p = .381).",
        "| Mode | EMM (s) | SE | df | 95% CI (s) |",
        "Marginal R² = ",
    ] {
        assert!(md.contains(words), "{words:?} not in {md}");
    }
    let r = expected();
    let csv = std::fs::read_to_string(out.path().join("lmm_pairwise.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let row: Vec<&str> = lines
        .find(|l| l.starts_with("Original - Blurry,"))
        .unwrap_or_else(|| panic!("no Original - Blurry row in {csv}"))
        .split(',')
        .collect();
    let col = |name: &str| -> f64 {
        let i = header.iter().position(|h| *h == name).unwrap();
        row[i].parse().unwrap()
    };
    for (ours, key) in [
        ("estimate", "estimate"),
        ("df", "df"),
        ("ci95_low", "lower_cl"),
        ("ci95_high", "upper_cl"),
        ("p", "p"),
    ] {
        let want: f64 = r[&format!("pairwise.Original-Blurry.{key}")]
            .parse()
            .unwrap();
        let got = col(ours);
        assert!(
            ((got - want) / want).abs() < 1e-6,
            "{ours}: {got} against R's {want}"
        );
    }
}

/// Copies `from` to `to` with every `"subject": "<old>"` and CSV subject
/// cell rewritten, and the sidecar's mode set.
fn copy_session(from: &Path, to: &Path, old: &str, new: &str, mode: &str) {
    let csv = std::fs::read_to_string(from.with_extension("csv")).unwrap();
    let csv: String = csv
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 {
                format!("{l}\n")
            } else {
                format!("{new}{}\n", l.strip_prefix(old).unwrap())
            }
        })
        .collect();
    std::fs::write(to.with_extension("csv"), csv).unwrap();
    let mut json: Value =
        serde_json::from_str(&std::fs::read_to_string(from.with_extension("json")).unwrap())
            .unwrap();
    json["subject"] = Value::String(new.to_string());
    json["mode"] = Value::String(mode.to_string());
    std::fs::write(to.with_extension("json"), json.to_string()).unwrap();
}

#[test]
fn one_subject_id_in_the_lab_and_online_is_two_subjects() {
    let dir = tempfile::tempdir().unwrap();
    let lab = dir.path().join("lab");
    let online = dir.path().join("online");
    std::fs::create_dir_all(&lab).unwrap();
    std::fs::create_dir_all(&online).unwrap();
    let sample = Path::new(SAMPLE);
    // The online sessions take the lab's ids, from other people's data.
    for (folder, mode, from) in [(&lab, "lab", "{s}"), (&online, "online", "0{s}")] {
        for s in ["01", "02", "03"] {
            let old = from.replace("{s}", s);
            copy_session(
                &sample.join(format!("{mode}/sub-{old}_ses-1.json")),
                &folder.join(format!("sub-{s}_ses-1.json")),
                &old,
                s,
                mode,
            );
        }
    }
    let out = dir.path().join("out");
    let output = Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .arg("analyze")
        .arg(&lab)
        .arg(&online)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(json["n_subjects"], 6, "{}", json["participants"]);
    let subject = named(&json["anova"]["terms"], "term", "subject");
    assert_eq!(subject["df"], 5, "{subject}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("6 participants were analysed (3 lab, 3 online)"),
        "{md}"
    );
}
