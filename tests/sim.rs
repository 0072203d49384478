//! Simulated observers end to end: pilot sessions through the real session
//! code and the analysis, the observer models against their definitions,
//! and the power analysis.

#[path = "experiment_support/mod.rs"]
mod support;

use std::path::{Path, PathBuf};
use std::process::Command;

use support::{read_csv, Lab};
use texsearch::analysis::model::Term;
use texsearch::condition::Condition;
use texsearch::experiment::session::Sidecar;
use texsearch::sim::memory::{schedules, simulate};
use texsearch::sim::observer::{Observer, ObserverKind, ObserverParams};
use texsearch::sim::pilot::{run_pilot, PilotOptions, PILOT_FILE};
use texsearch::sim::power::{null_params, power, PowerOptions};
use texsearch::sim::{subject_ids, SimError};
use texsearch::stimuli::manifest::{Manifest, MANIFEST_FILE};

/// Texture contrast of a target in `condition` for the saliency tests:
/// Sharper stands out most, Blurrier least; layout `i` shifts all by 0.1·i.
fn contrast(i: usize, condition: Condition) -> f64 {
    let c = match condition {
        Condition::SHARPER => 2.0,
        Condition::SHARP => 1.0,
        Condition::ORIGINAL => 0.0,
        Condition::BLURRY => -1.0,
        Condition::BLURRIER => -2.0,
        other => panic!("no contrast for {other}"),
    };
    c + 0.1 * i as f64
}

/// A lab whose stimulus set has `layouts` layouts with texture contrasts.
fn lab(layouts: usize) -> Lab {
    lab_with(layouts, "")
}

/// [`lab`] with extra experiment TOML.
fn lab_with(layouts: usize, extra_toml: &str) -> Lab {
    let lab = Lab::new(layouts, extra_toml);
    let path = lab.dir.path().join("set").join(MANIFEST_FILE);
    let mut manifest = Manifest::read(&path).unwrap();
    for (i, layout) in manifest.layouts.iter_mut().enumerate() {
        layout.texture_contrast = Condition::THESIS
            .into_iter()
            .map(|c| (c, contrast(i, c)))
            .collect();
    }
    std::fs::write(&path, serde_json::to_string_pretty(&manifest).unwrap()).unwrap();
    lab
}

/// Pilot options with the report inside the lab (not under the working
/// folder's `analysis/`).
fn pilot_options(lab: &Lab, kind: ObserverKind, subjects: usize, seed: u64) -> PilotOptions {
    PilotOptions {
        subjects,
        seed: Some(seed),
        report_dir: Some(
            lab.dir
                .path()
                .join("analysis")
                .join(format!("pilot-{kind}-seed-{seed}")),
        ),
        ..PilotOptions::new(ObserverParams::new(kind))
    }
}

fn csv_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    files.sort();
    files
}

#[test]
fn a_pilot_writes_real_sessions_marked_pilot_and_analyses_them() {
    let lab = lab(10);
    let (experiment, stimuli) = (lab.experiment(), lab.stimuli());
    let options = pilot_options(&lab, ObserverKind::Thesis, 10, 5);
    let pilot = run_pilot(&experiment, &stimuli, &options).unwrap();
    assert!(pilot
        .dir
        .starts_with(lab.dir.path().join("texture-search").join("pilot")));
    assert!(pilot.dir.join(PILOT_FILE).is_file());

    let files = csv_files(&pilot.data_dir);
    assert_eq!(files.len(), 10);
    let (mut misclicks, mut calibration_misses) = (0, 0);
    for (k, file) in files.iter().enumerate() {
        let sidecar = Sidecar::read(&file.with_extension("json")).unwrap();
        assert!(sidecar.pilot);
        assert_eq!(sidecar.subject.as_str(), format!("{:02}", k + 1));
        assert_eq!(
            serde_json::to_value(sidecar.status).unwrap(),
            serde_json::json!("complete")
        );
        assert_eq!(sidecar.runs[0].display["simulation_seed"], 5);
        let (header, rows) = read_csv(file);
        let col = |name: &str| header.iter().position(|h| h == name).unwrap();
        assert_eq!(rows.len(), 10);
        for row in &rows {
            misclicks += row[col("misclicks")].parse::<u32>().unwrap();
            calibration_misses += row[col("calibration_misses")].parse::<u32>().unwrap();
            // Every click the machine scored a hit lies in the target.
            let layout = &row[col("layout")];
            let i: usize = layout[1..].parse::<usize>().unwrap() - 1;
            let (x, y): (f64, f64) = (
                row[col("click_x")].parse().unwrap(),
                row[col("click_y")].parse().unwrap(),
            );
            assert_eq!(&row[col("outcome")], "hit");
            assert!(
                support::target(i).contains(x, y, 0.0),
                "{x},{y} outside {layout}"
            );
            assert!(row[col("frames")].parse::<u32>().unwrap() > 1);
        }
    }
    // 100 trials at misclick_p 0.10 and calibration_miss_p 0.03.
    assert!(
        misclicks > 0 && calibration_misses > 0,
        "{misclicks} {calibration_misses}"
    );

    let a = &pilot.analysis;
    assert_eq!((a.n_trials, a.n_subjects, a.n_layouts), (100, 10, 10));
    assert!(a.anova.term(Term::Condition).is_some());
    for name in [
        "report.md",
        "report.json",
        "conditions.csv",
        "anova.csv",
        "conditions.png",
    ] {
        assert!(pilot.analysis_dir.join(name).is_file(), "{name}");
    }
    // The report is not inside the run folder (that holds only sessions).
    assert!(!pilot.analysis_dir.starts_with(&pilot.dir));
}

#[test]
fn pilot_sessions_record_exactly_the_in_memory_simulation() {
    let lab = lab(10);
    let (experiment, stimuli) = (lab.experiment(), lab.stimuli());
    let options = pilot_options(&lab, ObserverKind::Saliency, 6, 11);
    let pilot = run_pilot(&experiment, &stimuli, &options).unwrap();
    let observer = Observer::new(
        options.params.clone(),
        &stimuli.layouts,
        &stimuli.manifest,
        11,
        0,
    )
    .unwrap();
    let sched = schedules(
        &experiment,
        &stimuli.layouts,
        &Condition::THESIS,
        &subject_ids(6),
    )
    .unwrap();
    let trials = simulate(&observer, &experiment.definition.trial, &sched);
    let mut recorded = Vec::new();
    for file in csv_files(&pilot.data_dir) {
        let (header, rows) = read_csv(&file);
        let rt = header.iter().position(|h| h == "rt_s").unwrap();
        recorded.extend(rows.iter().map(|r| r[rt].parse::<f64>().unwrap()));
    }
    assert_eq!(recorded.len(), trials.rt_s.len());
    for (a, b) in recorded.iter().zip(&trials.rt_s) {
        // The CSV rounds nothing away beyond the nanosecond clock.
        assert!((a - b).abs() < 1e-8, "{a} vs {b}");
    }
}

#[test]
fn timeouts_and_first_click_misses_end_trials_as_the_machine_and_the_memory_model_agree() {
    let lab = lab_with(10, "[trial]\ntimeout_s = 2.0\nresponse = \"first-click\"\n");
    let (experiment, stimuli) = (lab.experiment(), lab.stimuli());
    let mut options = pilot_options(&lab, ObserverKind::Thesis, 10, 21);
    options.params.set("misclick_p", 0.3).unwrap();
    let pilot = run_pilot(&experiment, &stimuli, &options).unwrap();
    let observer = Observer::new(
        options.params.clone(),
        &stimuli.layouts,
        &stimuli.manifest,
        21,
        0,
    )
    .unwrap();
    let sched = schedules(
        &experiment,
        &stimuli.layouts,
        &Condition::THESIS,
        &subject_ids(10),
    )
    .unwrap();
    let trials = simulate(&observer, &experiment.definition.trial, &sched);
    let mut outcomes = std::collections::BTreeMap::<String, usize>::new();
    let mut i = 0;
    for file in csv_files(&pilot.data_dir) {
        let (header, rows) = read_csv(&file);
        let col = |name: &str| header.iter().position(|h| h == name).unwrap();
        for row in rows {
            let outcome = row[col("outcome")].clone();
            assert_eq!(
                row[col("hit")] == "1",
                trials.hit[i],
                "trial {i}: {outcome}"
            );
            match outcome.as_str() {
                "timeout" => assert!(row[col("rt_s")].is_empty() && trials.rt_s[i].is_nan()),
                _ => {
                    let rt: f64 = row[col("rt_s")].parse().unwrap();
                    assert!(
                        (rt - trials.rt_s[i]).abs() < 1e-8,
                        "{rt} vs {}",
                        trials.rt_s[i]
                    );
                    assert!(rt < 2.0);
                }
            }
            *outcomes.entry(outcome).or_default() += 1;
            i += 1;
        }
    }
    assert_eq!(i, 100);
    // With a 2 s timeout and 30% misclicks all three outcomes occur.
    assert_eq!(outcomes.len(), 3, "{outcomes:?}");
}

#[test]
fn a_pilot_repeats_from_its_seed_and_replaces_only_its_own_folder() {
    let lab = lab(5);
    let (experiment, stimuli) = (lab.experiment(), lab.stimuli());
    let options = pilot_options(&lab, ObserverKind::Thesis, 5, 3);
    let first = run_pilot(&experiment, &stimuli, &options).unwrap();
    let bytes: Vec<Vec<u8>> = csv_files(&first.data_dir)
        .iter()
        .map(|f| std::fs::read(f).unwrap())
        .collect();
    let again = run_pilot(&experiment, &stimuli, &options).unwrap();
    let bytes_again: Vec<Vec<u8>> = csv_files(&again.data_dir)
        .iter()
        .map(|f| std::fs::read(f).unwrap())
        .collect();
    assert_eq!(bytes, bytes_again);
    let other = run_pilot(
        &experiment,
        &stimuli,
        &pilot_options(&lab, ObserverKind::Thesis, 5, 4),
    )
    .unwrap();
    let bytes_other: Vec<Vec<u8>> = csv_files(&other.data_dir)
        .iter()
        .map(|f| std::fs::read(f).unwrap())
        .collect();
    assert_ne!(bytes, bytes_other);

    // A file the pilot did not write keeps the folder from being replaced,
    // and the error names it.
    let notes = first.data_dir.join("notes.txt");
    std::fs::write(&notes, "the experimenter's notes\n").unwrap();
    let err = run_pilot(&experiment, &stimuli, &options).unwrap_err();
    assert!(matches!(err, SimError::UnknownFile { .. }), "{err}");
    assert!(err.to_string().contains("notes.txt"), "{err}");
    assert!(notes.is_file());
    std::fs::remove_file(&notes).unwrap();
    // A name proves nothing: a real session's CSV placed among the pilot's,
    // a script in a folder of its own, or a pilot's file edited since.
    let real = first.data_dir.join("sub-77_ses-1.csv");
    std::fs::write(&real, "a real subject's trials\n").unwrap();
    let err = run_pilot(&experiment, &stimuli, &options).unwrap_err();
    assert!(matches!(err, SimError::UnknownFile { .. }), "{err}");
    assert!(err.to_string().contains("sub-77_ses-1.csv"), "{err}");
    assert!(real.is_file());
    std::fs::remove_file(&real).unwrap();
    let script = first.dir.join("analysis/my_model.R");
    std::fs::create_dir_all(script.parent().unwrap()).unwrap();
    std::fs::write(&script, "lmer(rt ~ condition + (1 | subject))\n").unwrap();
    let err = run_pilot(&experiment, &stimuli, &options).unwrap_err();
    assert!(err.to_string().contains("my_model.R"), "{err}");
    assert!(script.is_file());
    std::fs::remove_dir_all(script.parent().unwrap()).unwrap();
    let csv = csv_files(&first.data_dir).remove(0);
    let original = std::fs::read(&csv).unwrap();
    std::fs::write(&csv, [&original[..], b"an edited row\n"].concat()).unwrap();
    let err = run_pilot(&experiment, &stimuli, &options).unwrap_err();
    assert!(
        err.to_string()
            .contains(&*csv.file_name().unwrap().to_string_lossy()),
        "{err}"
    );
    std::fs::write(&csv, &original).unwrap();
    // Put back as written, the folder is the pilot's again.
    run_pilot(&experiment, &stimuli, &options).unwrap();
    // So does a pilot.json that does not parse, or none at all.
    std::fs::write(first.dir.join(PILOT_FILE), "{ not json").unwrap();
    let err = run_pilot(&experiment, &stimuli, &options).unwrap_err();
    assert!(matches!(err, SimError::NotPilotFolder(_)), "{err}");
    std::fs::remove_file(first.dir.join(PILOT_FILE)).unwrap();
    let err = run_pilot(&experiment, &stimuli, &options).unwrap_err();
    assert!(matches!(err, SimError::NotPilotFolder(_)), "{err}");
    assert!(first.data_dir.exists());
    // Nothing staged is left beside it.
    let siblings: Vec<String> = std::fs::read_dir(first.dir.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(siblings.iter().all(|n| !n.starts_with('.')), "{siblings:?}");
}

/// Mean and standard error over `reps` simulated experiments of the
/// per-condition mean search time (hits).
fn condition_means(
    params: &ObserverParams,
    lab: &Lab,
    subjects: usize,
    reps: u64,
) -> Vec<(f64, f64)> {
    let (experiment, stimuli) = (lab.experiment(), lab.stimuli());
    let sched = schedules(
        &experiment,
        &stimuli.layouts,
        &Condition::THESIS,
        &subject_ids(subjects),
    )
    .unwrap();
    let mut per_rep = vec![Vec::new(); 5];
    for rep in 0..reps {
        let observer =
            Observer::new(params.clone(), &stimuli.layouts, &stimuli.manifest, 17, rep).unwrap();
        let t = simulate(&observer, &experiment.definition.trial, &sched);
        for (k, c) in Condition::THESIS.into_iter().enumerate() {
            let rts: Vec<f64> = (0..t.len())
                .filter(|&i| t.condition[i] == c && t.hit[i])
                .map(|i| t.rt_s[i])
                .collect();
            per_rep[k].push(rts.iter().sum::<f64>() / rts.len() as f64);
        }
    }
    per_rep
        .iter()
        .map(|ms| {
            let n = ms.len() as f64;
            let mean = ms.iter().sum::<f64>() / n;
            let var = ms.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (n - 1.0);
            (mean, (var / n).sqrt())
        })
        .collect()
}

#[test]
fn the_thesis_observer_recovers_table_5_1_within_monte_carlo_error() {
    let lab = lab(20);
    let params = ObserverParams::new(ObserverKind::Thesis);
    let means = condition_means(&params, &lab, 21, 300);
    for (k, &(mean, se)) in means.iter().enumerate() {
        let want = Condition::THESIS[k].su2005_mean_search_time_s().unwrap();
        assert!(se < 0.03, "{se}");
        assert!(
            (mean - want).abs() < 4.0 * se,
            "{}: {mean:.3} ± {se:.3}, Table 5.1 {want}",
            Condition::THESIS[k]
        );
    }
    // And the order of Table 5.1: Sharper < Sharp < Original, Blurrier slowest.
    assert!(means[4].0 < means[3].0 && means[3].0 < means[0].0 && means[0].0 < means[2].0);
}

#[test]
fn the_saliency_observer_searches_faster_for_targets_of_higher_contrast() {
    let lab = lab(20);
    let params = ObserverParams::new(ObserverKind::Saliency);
    let means = condition_means(&params, &lab, 20, 200);
    // Expected mean of condition c: base · exp(−slope · contrast) averaged
    // over the layouts (every layout shows every condition equally often).
    for (k, c) in Condition::THESIS.into_iter().enumerate() {
        let want = (0..20)
            .map(|i| {
                params.saliency_base_s
                    * (-params.saliency_slope_per_log_power * contrast(i, c)).exp()
            })
            .sum::<f64>()
            / 20.0;
        let (mean, se) = means[k];
        assert!(
            (mean - want).abs() < 4.0 * se,
            "{c}: {mean:.3} ± {se:.3}, model {want:.3}"
        );
    }
    let order = [
        Condition::SHARPER,
        Condition::SHARP,
        Condition::ORIGINAL,
        Condition::BLURRY,
        Condition::BLURRIER,
    ];
    let m = |c: Condition| means[Condition::THESIS.iter().position(|k| *k == c).unwrap()].0;
    assert!(order.windows(2).all(|w| m(w[0]) < m(w[1])));
}

#[test]
fn power_rises_with_the_number_of_subjects_and_repeats_from_the_seed() {
    let lab = lab(10);
    let (experiment, stimuli) = (lab.experiment(), lab.stimuli());
    let options = PowerOptions {
        params: ObserverParams::new(ObserverKind::Thesis),
        sizes: vec![3, 10, 30],
        runs: 200,
        seed: 8,
        alpha: 0.05,
        analysis: Default::default(),
    };
    let count = std::sync::atomic::AtomicUsize::new(0);
    let tick = || {
        count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    };
    let result = power(&experiment, &stimuli, &options, &tick).unwrap();
    assert_eq!(count.into_inner(), 600);
    let r = &result.rows;
    for w in r.windows(2) {
        let margin = 2.0 * (w[0].mc_se.powi(2) + w[1].mc_se.powi(2)).sqrt();
        assert!(w[1].power > w[0].power + margin, "{r:?}");
    }
    for row in r {
        let se = (row.power * (1.0 - row.power) / 200.0).sqrt();
        assert!((row.mc_se - se).abs() < 1e-12);
    }
    // The same numbers on one thread: nothing depends on scheduling.
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let again = one_thread.install(|| power(&experiment, &stimuli, &options, &|| ()).unwrap());
    assert_eq!(result.rows, again.rows);
    let mut reseeded = options.clone();
    reseeded.seed = 9;
    let other = power(&experiment, &stimuli, &reseeded, &|| ()).unwrap();
    assert_ne!(result.rows, other.rows);
    // With no condition effect the test holds its level.
    let mut null = options.clone();
    for c in Condition::THESIS {
        null.params.means_s.set(c, 2.3);
    }
    null.sizes = vec![10];
    null.runs = 400;
    let level = power(&experiment, &stimuli, &null, &|| ()).unwrap().rows[0].power;
    // 0.05 ± 4 SE (SE = 0.011).
    assert!((level - 0.05).abs() < 0.044, "{level}");
}

#[test]
fn mixed_model_power_rises_with_subjects_and_holds_its_level() {
    let lab = lab(10);
    let (experiment, stimuli) = (lab.experiment(), lab.stimuli());
    let options = PowerOptions {
        params: ObserverParams::new(ObserverKind::Thesis),
        sizes: vec![4, 30],
        runs: 100,
        seed: 8,
        alpha: 0.05,
        analysis: texsearch::analysis::Options {
            model: texsearch::analysis::ModelKind::Lmm,
            ..Default::default()
        },
    };
    let r = power(&experiment, &stimuli, &options, &|| ()).unwrap().rows;
    let margin = 2.0 * (r[0].mc_se.powi(2) + r[1].mc_se.powi(2)).sqrt();
    assert!(r[1].power > r[0].power + margin, "{r:?}");
    let mut null = options.clone();
    for c in Condition::THESIS {
        null.params.means_s.set(c, 2.3);
    }
    null.sizes = vec![10];
    null.runs = 300;
    let level = power(&experiment, &stimuli, &null, &|| ()).unwrap().rows[0].power;
    // 0.05 ± 4 SE (SE = 0.013).
    assert!((level - 0.05).abs() < 0.05, "{level}");
}

#[test]
fn the_size_is_the_rejection_rate_with_every_condition_mean_equal() {
    let lab = lab(10);
    let (experiment, stimuli) = (lab.experiment(), lab.stimuli());
    // ln(rt_s) = constant + subject + layout + normal trial noise, nothing
    // cut off: the ANOVA's own model with no subject × condition term, so
    // its F test is exact and its size is α.
    let mut params = ObserverParams::new(ObserverKind::Thesis);
    params
        .apply(&["subject_condition_sd_log=0".into(), "min_rt_s=0".into()])
        .unwrap();
    let options = PowerOptions {
        params,
        sizes: vec![10],
        runs: 1000,
        seed: 11,
        alpha: 0.05,
        analysis: texsearch::analysis::Options {
            log_rt: true,
            ..Default::default()
        },
    };
    let result = power(&experiment, &stimuli, &options, &|| ()).unwrap();
    let row = &result.rows[0];
    let se = (0.05_f64 * 0.95 / 1000.0).sqrt();
    assert!((row.size - 0.05).abs() < 3.5 * se, "{row:?}");
    assert!(row.power > row.size + 0.1, "the effect is there: {row:?}");
    assert_eq!(row.size, row.null_significant as f64 / 1000.0);
    let binomial = (row.size * (1.0 - row.size) / 1000.0).sqrt();
    assert!((row.size_mc_se - binomial).abs() < 1e-12);
    // The size is the power of the null observer, run for run.
    let null = null_params(&options.params, &stimuli).unwrap();
    // Su (2005)'s five means, 2.34, 2.36, 2.76, 2.28 and 2.12 s, averaged.
    assert!(null.means_s.iter().all(|(_, m)| (m - 2.372).abs() < 1e-12));
    assert_eq!(result.null_params, null);
    let under_null = PowerOptions {
        params: null,
        ..options.clone()
    };
    let rerun = power(&experiment, &stimuli, &under_null, &|| ()).unwrap();
    assert_eq!(rerun.rows[0].significant, row.null_significant);
    assert_eq!(rerun.rows[0].power, rerun.rows[0].size);
    // The saliency observer's null has no slope: every image the same mean.
    let saliency = null_params(&ObserverParams::new(ObserverKind::Saliency), &stimuli).unwrap();
    assert_eq!(saliency.saliency_slope_per_log_power, 0.0);
}

#[test]
fn with_subject_condition_variance_only_the_subject_condition_model_keeps_its_size() {
    let lab = lab(10);
    let (experiment, stimuli) = (lab.experiment(), lab.stimuli());
    let params = ObserverParams::new(ObserverKind::Thesis);
    assert_eq!(params.subject_condition_sd_log, 0.10);
    let size = |random| {
        let options = PowerOptions {
            params: params.clone(),
            sizes: vec![10],
            runs: 400,
            seed: 5,
            alpha: 0.05,
            analysis: texsearch::analysis::Options {
                model: texsearch::analysis::ModelKind::Lmm,
                random,
                ..Default::default()
            },
        };
        let result = power(&experiment, &stimuli, &options, &|| ()).unwrap();
        assert!(result.test.contains(random.formula()), "{}", result.test);
        result.rows[0].clone()
    };
    use texsearch::analysis::lmm::Structure;
    let intercepts = size(Structure::Intercepts);
    let subject_condition = size(Structure::SubjectCondition);
    // The same null experiments (same seed) analysed by both models.
    assert!(
        subject_condition.null_significant < intercepts.null_significant,
        "{intercepts:?} {subject_condition:?}"
    );
    assert!(subject_condition.size <= 0.05 + 2.0 * subject_condition.size_mc_se);
}

#[test]
fn the_pilot_and_power_commands_print_and_write_their_reports() {
    let lab = lab(10);
    let bin = env!("CARGO_BIN_EXE_texsearch");
    let out = Command::new(bin)
        .args([
            "pilot",
            lab.experiment_path.to_str().unwrap(),
            "--subjects",
            "5",
            "--seed",
            "2",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("Sharper") && stdout.contains("condition") && stdout.contains("Residual"),
        "{stdout}"
    );

    let power_dir = lab.dir.path().join("power");
    let out = Command::new(bin)
        .args([
            "power",
            lab.experiment_path.to_str().unwrap(),
            "--subjects",
            "5,10",
            "--runs",
            "20",
        ])
        .args([
            "--observer",
            "saliency",
            "--param",
            "saliency_slope_per_log_power=0.1",
            "--out",
        ])
        .arg(&power_dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("saliency observer"), "{stdout}");
    assert!(stdout.contains(": ANOVA F;"), "{stdout}");
    let header = stdout
        .lines()
        .find(|l| l.trim_start().starts_with("subjects"))
        .unwrap();
    assert_eq!(
        header.split_whitespace().collect::<Vec<_>>(),
        [
            "subjects",
            "power",
            "MC",
            "SE",
            "significant",
            "median",
            "p",
            "size",
            "MC",
            "SE",
            "significant"
        ],
        "{stdout}"
    );
    for name in ["power.csv", "power.json", "power.png", "power.svg"] {
        assert!(power_dir.join(name).is_file(), "{name}");
    }
    let csv = std::fs::read_to_string(power_dir.join("power.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert_eq!(
        csv.lines().next().unwrap(),
        "subjects,runs,significant,power,mc_se,median_p,null_significant,size,size_mc_se"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(power_dir.join("power.json")).unwrap())
            .unwrap();
    assert_eq!(json["null_params"]["saliency_slope_per_log_power"], 0.0);
    assert_eq!(
        json["options"]["params"]["saliency_slope_per_log_power"],
        0.1
    );
    assert!(json["rows"][1]["size"].is_number(), "{json}");

    // `--random` as `analyze` takes it, named in the table's title.
    let out = Command::new(bin)
        .args(["power", lab.experiment_path.to_str().unwrap()])
        .args(["--subjects", "4", "--runs", "3", "--model", "lmm"])
        .args(["--random", "subject-condition", "--out"])
        .arg(lab.dir.path().join("power-lmm"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains(
            ": LMM Satterthwaite F, REML (1 | subject) + (1 | subject:condition) + (1 | layout);"
        ),
        "{stdout}"
    );
    let out = Command::new(bin)
        .args(["power", lab.experiment_path.to_str().unwrap()])
        .args(["--model", "lmm", "--random", "crossed"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("expected intercepts, slopes or subject-condition"),
        "{stderr}"
    );

    let out = Command::new(bin)
        .args([
            "pilot",
            lab.experiment_path.to_str().unwrap(),
            "--param",
            "speed=3",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.starts_with("texsearch: ") && stderr.contains("speed"),
        "{stderr}"
    );
}

#[test]
fn absurd_numbers_of_subjects_and_runs_are_refused_before_anything_is_simulated() {
    let lab = lab(10);
    let bin = env!("CARGO_BIN_EXE_texsearch");
    let exp = lab.experiment_path.to_str().unwrap();
    for args in [
        vec!["pilot", exp, "--subjects", "1000000000000"],
        vec!["power", exp, "--subjects", "100000000000"],
        vec!["power", exp, "--subjects", "10", "--runs", "1000000000"],
    ] {
        let out = Command::new(bin).args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        // A one-line error, not an allocation abort (SIGABRT).
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains("at most"), "{args:?}: {stderr}");
    }
    assert!(!lab.dir.path().join("texture-search/pilot").exists());
}
