//! The mixed model with a stimulus covariate (`analyze --covariate`)
//! against R: lme4, lmerTest (Satterthwaite df, type III F of condition
//! and of the covariate), pbkrtest and emmeans (marginal means at the
//! covariate's mean) on the sessions of `tests/fixtures/covariate/` (made
//! by `make-fixtures.R` there), their values read from a manifest written
//! beside sidecars that record its SHA-256, as a real set is found. Every
//! number is compared to 1e-5 relative (Kenward–Roger df to 1e-4). Then
//! the command line on a set generated with `--saliency`, and the errors
//! for a set without saliency and for a set that cannot be found.

#[path = "experiment_support/mod.rs"]
mod support;

mod lmm_support;
use lmm_support::{compare, read_expected};

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::process::Command;

use texsearch::analysis::covariate::Covariate;
use texsearch::analysis::lmm::{LmmReport, Structure};
use texsearch::analysis::{analyze, data::Trials, AnalysisError, ModelKind, Options};
use texsearch::condition::Condition;
use texsearch::provenance::sha256_hex;
use texsearch::sim::observer::{ObserverKind, ObserverParams};
use texsearch::sim::pilot::{run_pilot, PilotOptions};
use texsearch::stimuli::manifest::Manifest;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/covariate")
        .join(name)
}

fn expected(name: &str) -> BTreeMap<String, String> {
    read_expected(&fixture(name))
}

/// A session folder of the fixture's trial files, each with a sidecar
/// recording a stimulus set whose manifest holds `stimuli.csv`'s values:
/// `(tempdir, data folder, set folder)`.
fn sessions_on_a_set() -> (tempfile::TempDir, PathBuf, PathBuf) {
    sessions_on_a_set_with(|_| {})
}

/// [`sessions_on_a_set`] with the manifest changed by `edit` before its
/// hash is recorded.
fn sessions_on_a_set_with(edit: impl Fn(&mut Manifest)) -> (tempfile::TempDir, PathBuf, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let set = dir.path().join("set");
    let mut manifest = support::write_stimulus_set(&set, 20);
    let text = std::fs::read_to_string(fixture("stimuli.csv")).unwrap();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let condition: Condition = f[1].parse().unwrap();
        let value = |i: usize| f[i].parse::<f64>().unwrap();
        let layout = manifest.layouts.iter_mut().find(|l| l.id == f[0]).unwrap();
        layout.texture_contrast.insert(condition, value(2));
        let image = manifest
            .images
            .iter_mut()
            .find(|i| i.layout == f[0] && i.condition == condition)
            .unwrap();
        image.target_saliency_mean = Some(value(3));
        image.target_saliency_peak = Some(value(4));
    }
    edit(&mut manifest);
    let bytes = serde_json::to_vec_pretty(&manifest).unwrap();
    std::fs::write(set.join("manifest.json"), &bytes).unwrap();
    let sidecar = serde_json::json!({
        "stimulus_set": {
            "dir": set,
            "manifest_sha256": sha256_hex(&bytes),
            "width_px": manifest.width_px,
            "height_px": manifest.height_px,
        }
    });
    let data = dir.path().join("data");
    std::fs::create_dir(&data).unwrap();
    for entry in std::fs::read_dir(fixture("data")).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        std::fs::copy(&path, data.join(&name)).unwrap();
        let json = name.replace(".csv", ".json");
        std::fs::write(data.join(json), sidecar.to_string()).unwrap();
    }
    (dir, data, set)
}

fn options(covariate: Covariate, structure: Structure, log_rt: bool) -> Options {
    Options {
        model: ModelKind::Lmm,
        random: structure,
        log_rt,
        covariate: Some(covariate),
        ..Options::default()
    }
}

fn fit(covariate: Covariate, structure: Structure, log_rt: bool) -> LmmReport {
    let (_dir, data, _) = sessions_on_a_set();
    let trials = Trials::read(&[data]).unwrap();
    analyze(&trials, &options(covariate, structure, log_rt))
        .unwrap()
        .lmm
        .unwrap()
}

fn check(covariate: Covariate, structure: Structure, log_rt: bool) {
    let report = fit(covariate, structure, log_rt);
    assert!(report.converged, "{:?}", report.notes);
    assert_eq!(
        report.formula,
        format!(
            "rt ~ condition + {} + {}",
            covariate.column(),
            structure.formula()
        )
    );
    let name = format!(
        "expected-{}-{}-{}.csv",
        covariate.name(),
        structure.name(),
        if log_rt { "log-rt" } else { "rt" }
    );
    compare(&report, &expected(&name));
}

#[test]
fn target_saliency_on_search_time_matches_r() {
    check(Covariate::TargetSaliency, Structure::Intercepts, false);
}

#[test]
fn target_saliency_on_log_search_time_matches_r() {
    check(Covariate::TargetSaliency, Structure::Intercepts, true);
}

#[test]
fn peak_saliency_matches_r() {
    check(Covariate::TargetPeakSaliency, Structure::Intercepts, false);
}

#[test]
fn texture_contrast_on_log_search_time_matches_r() {
    check(Covariate::TextureContrast, Structure::Intercepts, true);
}

#[test]
fn covariate_with_subject_by_condition_variance_matches_r() {
    check(
        Covariate::TargetSaliency,
        Structure::SubjectCondition,
        false,
    );
}

#[test]
fn a_moved_set_is_read_with_stimuli_and_a_missing_one_is_named() {
    let (dir, data, set) = sessions_on_a_set();
    let moved = dir.path().join("elsewhere");
    std::fs::rename(&set, &moved).unwrap();
    let trials = Trials::read(&[data]).unwrap();
    let covariate = Covariate::TargetSaliency;
    let err = analyze(&trials, &options(covariate, Structure::Intercepts, false)).unwrap_err();
    let message = err.to_string();
    assert!(
        matches!(err, AnalysisError::Covariate(_)) && message.contains("--stimuli DIR"),
        "{message}"
    );
    assert!(message.contains("--covariate target-saliency"), "{message}");
    let mut moved_options = options(covariate, Structure::Intercepts, false);
    moved_options.layout_figures.stimuli_dir = Some(moved);
    let report = analyze(&trials, &moved_options).unwrap().lmm.unwrap();
    compare(
        &report,
        &expected("expected-target-saliency-intercepts-rt.csv"),
    );
}

#[test]
fn a_set_without_saliency_is_refused_naming_its_manifest_and_the_field() {
    let lab = support::Lab::new(10, "");
    let pilot = run_pilot(
        &lab.experiment(),
        &lab.stimuli(),
        &PilotOptions {
            subjects: 5,
            seed: Some(3),
            report_dir: Some(lab.dir.path().join("report")),
            ..PilotOptions::new(ObserverParams::new(ObserverKind::Thesis))
        },
    )
    .unwrap();
    let trials = Trials::read(&[pilot.data_dir]).unwrap();
    let manifest = lab.dir.path().join("set").join("manifest.json");
    for (covariate, field) in [
        (Covariate::TargetSaliency, "target_saliency_mean"),
        (Covariate::TargetPeakSaliency, "target_saliency_peak"),
        (Covariate::TextureContrast, "texture_contrast"),
    ] {
        let err = analyze(&trials, &options(covariate, Structure::Intercepts, false))
            .unwrap_err()
            .to_string();
        assert!(err.contains(&manifest.display().to_string()), "{err}");
        assert!(err.contains(&format!("no {field} for layout L")), "{err}");
        assert_eq!(
            err.contains("generate --saliency"),
            covariate != Covariate::TextureContrast,
            "{err}"
        );
    }
    let by_mode = Options {
        by_mode: true,
        ..options(Covariate::TextureContrast, Structure::Intercepts, false)
    };
    let err = analyze(&trials, &by_mode).unwrap_err().to_string();
    assert!(
        err.contains("--covariate cannot be combined with --by mode"),
        "{err}"
    );
    // A file without a sidecar: its set is unknown.
    let csv = lab.dir.path().join("trials.csv");
    std::fs::write(&csv, "subject,layout,condition,rt_s,hit\nS1,L01,Original,1.0,1\nS2,L02,Sharp,1.5,1\nS1,L02,Blurry,1.2,1\nS2,L01,Sharper,1.1,1\n").unwrap();
    let err = analyze(
        &Trials::read(std::slice::from_ref(&csv)).unwrap(),
        &options(Covariate::TargetSaliency, Structure::Intercepts, false),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains(&csv.display().to_string()) && err.contains("no texsearch sidecar"),
        "{err}"
    );
}

fn texsearch(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap()
}

/// Five noisy photographs and a layouts file with one target each, away
/// from the centre where every search starts.
fn write_layouts(dir: &Path) {
    let mut state = 7u64;
    let mut text = String::from("width_px = 160\nheight_px = 120\nseed = 3\n");
    let centres = [(30, 25), (130, 25), (30, 95), (130, 95), (35, 60)];
    for (i, (cx, cy)) in centres.iter().enumerate() {
        image::GrayImage::from_fn(160, 120, |_, _| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            image::Luma([(state >> 56) as u8])
        })
        .save(dir.join(format!("p{i}.png")))
        .unwrap();
        text += &format!(
            "\n[[layout]]\nid = \"L{i}\"\nphoto = \"p{i}.png\"\ntarget = {{ ellipse = {{ cx = {cx}, cy = {cy}, rx = 16, ry = 12 }} }}\ndistractors = [{{ rect = {{ x = 95, y = 50, width = 24, height = 24 }} }}]\n"
        );
    }
    std::fs::write(dir.join("layouts.toml"), text).unwrap();
}

#[test]
fn the_command_line_adds_a_generated_sets_saliency_to_the_mixed_model() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_layouts(d);
    let ok = |o: std::process::Output| {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    // Noise photographs need not give a rising contrast: --allow-flat.
    ok(texsearch(
        d,
        &[
            "generate",
            "layouts.toml",
            "--out",
            "set",
            "--saliency",
            "--allow-flat",
        ],
    ));
    std::fs::write(
        d.join("exp.toml"),
        "name = \"cov\"\nstimulus_set = \"set\"\nseed = 7\n",
    )
    .unwrap();
    ok(texsearch(
        d,
        &[
            "pilot",
            "exp.toml",
            "--subjects",
            "6",
            "--observer",
            "saliency",
        ],
    ));
    let data = "cov/pilot/saliency-seed-7/data";
    let printed = ok(texsearch(
        d,
        &[
            "analyze",
            data,
            "--model",
            "lmm",
            "--covariate",
            "target-saliency",
            "--out",
            "out",
        ],
    ));
    assert!(
        printed.contains("target_saliency:") && printed.contains("per unit"),
        "{printed}"
    );
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("out/report.json")).unwrap()).unwrap();
    let lmm = &json["lmm"];
    assert_eq!(
        lmm["formula"],
        "rt ~ condition + target_saliency + (1 | subject) + (1 | layout)"
    );
    assert_eq!(json["options"]["covariate"], "target-saliency");
    let cov = &lmm["covariate"];
    assert_eq!(cov["name"], "target_saliency");
    assert_eq!(cov["fixed"], lmm["fixed"][5], "the last fixed effect");
    assert_eq!(cov["test"]["num_df"], 1);
    let t = cov["fixed"]["t"].as_f64().unwrap();
    let f = cov["test"]["f"].as_f64().unwrap();
    assert!((f - t * t).abs() <= 1e-9 * f, "F = t²: {f} vs {t}");

    // The mean the marginal means are taken at, from the manifest and the
    // analysed trials (hits) independently of the analysis.
    let manifest = Manifest::read(&d.join("set/manifest.json")).unwrap();
    let values: HashMap<(String, Condition), f64> = manifest
        .images
        .iter()
        .map(|i| {
            (
                (i.layout.clone(), i.condition),
                i.target_saliency_mean.unwrap(),
            )
        })
        .collect();
    let (mut sum, mut n) = (0.0, 0.0);
    for entry in std::fs::read_dir(d.join(data)).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "csv") {
            let (header, rows) = support::read_csv(&path);
            let col = |name: &str| header.iter().position(|h| h == name).unwrap();
            for r in rows.iter().filter(|r| r[col("hit")] == "1") {
                let condition: Condition = r[col("condition")].parse().unwrap();
                sum += values[&(r[col("layout")].clone(), condition)];
                n += 1.0;
            }
        }
    }
    assert_eq!(json["n_analysed"].as_f64().unwrap(), n);
    let mean = cov["mean"].as_f64().unwrap();
    assert!((mean - sum / n).abs() <= 1e-12, "{mean} vs {}", sum / n);

    let md = std::fs::read_to_string(d.join("out/report.md")).unwrap();
    for needle in [
        "Covariate target_saliency:",
        "type III F(1,",
        "Condition, adjusted for target_saliency: F(4,",
        &format!("Marginal means at target_saliency = {mean:.4}"),
        "| target_saliency |",
    ] {
        assert!(md.contains(needle), "{needle}: {md}");
    }

    // The same layouts generated without --saliency, sessions run on
    // them: refused, naming the manifest and the field.
    ok(texsearch(
        d,
        &["generate", "layouts.toml", "--out", "plain", "--allow-flat"],
    ));
    std::fs::write(
        d.join("plain.toml"),
        "name = \"plain\"\nstimulus_set = \"plain\"\nseed = 7\n",
    )
    .unwrap();
    ok(texsearch(d, &["pilot", "plain.toml", "--subjects", "6"]));
    let o = texsearch(
        d,
        &[
            "analyze",
            "plain/pilot/thesis-seed-7/data",
            "--covariate",
            "target-peak-saliency",
            "--out",
            "out2",
        ],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("plain/manifest.json: no target_saliency_peak for layout L"),
        "{err}"
    );
    assert!(err.contains("generate --saliency"), "{err}");
    assert!(!d.join("out2").exists());
}

#[test]
fn a_covariate_constant_or_fixed_by_condition_is_refused() {
    let texture = Covariate::TextureContrast;
    for (edit, words) in [
        (
            (|_: Condition| 0.5) as fn(Condition) -> f64,
            "every analysed trial has texture_contrast = 0.5",
        ),
        (
            |c: Condition| Condition::THESIS.iter().position(|&d| d == c).unwrap() as f64,
            "texture_contrast takes one value per condition among the analysed trials (Original 0, Blurry 1, Blurrier 2, Sharp 3, Sharper 4)",
        ),
    ] {
        let (_dir, data, set) = sessions_on_a_set_with(|m| {
            for l in &mut m.layouts {
                for (c, v) in l.texture_contrast.iter_mut() {
                    *v = edit(*c);
                }
            }
        });
        let trials = Trials::read(&[data]).unwrap();
        let err = analyze(&trials, &options(texture, Structure::Intercepts, false))
            .unwrap_err()
            .to_string();
        assert!(err.contains(words), "{err}");
        assert!(
            err.contains(&set.join("manifest.json").display().to_string()),
            "{err}"
        );
    }
}
