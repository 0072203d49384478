//! `texsearch emphasize` as a user runs it: output files, the clipped-pixel
//! report, and one-line errors that leave no output behind.

use std::path::Path;
use std::process::{Command, Output};

use texsearch::imageio::{read_luma, write_gray_png, ReadLimits};
use texsearch::texture::example;

mod stimuli_support;

fn texsearch(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("texsearch runs")
}

/// Writes the built-in example at a small size and its mask as PNGs.
fn write_example(dir: &Path) {
    let (image, mask) = example::two_textures(160, 120);
    let bytes = |p: &texsearch::texture::Plane, scale: f32| -> Vec<u8> {
        p.data().iter().map(|v| (v * scale).round() as u8).collect()
    };
    write_gray_png(&dir.join("in.png"), 160, 120, &bytes(&image, 1.0)).unwrap();
    write_gray_png(&dir.join("mask.png"), 160, 120, &bytes(&mask, 255.0)).unwrap();
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn emphasizes_a_masked_region_and_reports_clipping() {
    let dir = tempfile::tempdir().unwrap();
    write_example(dir.path());
    let out = texsearch(
        &[
            "emphasize",
            "in.png",
            "out.png",
            "--ks",
            "2",
            "--mask",
            "mask.png",
        ],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("out.png: 160×120, ks 2") && stdout.contains("clipped"),
        "{stdout}"
    );
    let input = read_luma(&dir.path().join("in.png"), &ReadLimits::default()).unwrap();
    let output = read_luma(&dir.path().join("out.png"), &ReadLimits::default()).unwrap();
    let mask = read_luma(&dir.path().join("mask.png"), &ReadLimits::default()).unwrap();
    // Inside the mask the image changes; far outside it hardly does.
    let change = |inside: bool| -> f64 {
        let (mut sum, mut n) = (0.0, 0.0);
        for ((a, b), m) in input.data().iter().zip(output.data()).zip(mask.data()) {
            if (inside && *m == 255.0) || (!inside && *m == 0.0) {
                sum += f64::from((a - b).abs());
                n += 1.0;
            }
        }
        sum / n
    };
    assert!(
        change(true) > 3.0 * change(false),
        "inside {} outside {}",
        change(true),
        change(false)
    );
}

#[test]
fn ks_zero_writes_the_input_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    write_example(dir.path());
    let out = texsearch(
        &["emphasize", "in.png", "same.png", "--ks", "0"],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(
        read_luma(&dir.path().join("in.png"), &ReadLimits::default()).unwrap(),
        read_luma(&dir.path().join("same.png"), &ReadLimits::default()).unwrap()
    );
}

#[test]
fn the_built_in_example_needs_only_an_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = texsearch(
        &["emphasize", "--example", "ex.png", "--ks", "-1"],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(
        read_luma(&dir.path().join("ex.png"), &ReadLimits::default())
            .unwrap()
            .size(),
        (1024, 768)
    );
}

#[test]
fn bad_input_is_a_one_line_error_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    write_example(dir.path());
    write_gray_png(&dir.path().join("small-mask.png"), 80, 60, &[0; 80 * 60]).unwrap();
    write_gray_png(&dir.path().join("tiny.png"), 7, 7, &[0; 49]).unwrap();
    std::fs::write(dir.path().join("junk.png"), b"not a png").unwrap();
    stimuli_support::write_png_bomb(&dir.path().join("bomb.png"), 20_000, 20_000);
    let cases: &[(&[&str], &str)] = &[
        (
            &["emphasize", "missing.png", "out.png", "--ks", "1"],
            "missing.png",
        ),
        (
            &["emphasize", "junk.png", "out.png", "--ks", "1"],
            "junk.png",
        ),
        (
            &[
                "emphasize",
                "in.png",
                "out.png",
                "--ks",
                "1",
                "--mask",
                "small-mask.png",
            ],
            "80×60",
        ),
        (&["emphasize", "in.png", "out.png", "--ks", "NaN"], "--ks"),
        (&["emphasize", "in.png", "out.png", "--ks", "inf"], "--ks"),
        (
            &[
                "emphasize",
                "in.png",
                "out.png",
                "--ks",
                "1",
                "--sigma-low",
                "-1",
            ],
            "--sigma-low",
        ),
        (
            &[
                "emphasize",
                "in.png",
                "out.png",
                "--ks",
                "1",
                "--sigma-high",
                "NaN",
            ],
            "--sigma-high",
        ),
        (
            &[
                "emphasize",
                "in.png",
                "out.png",
                "--ks",
                "1",
                "--clamp",
                "0",
            ],
            "--clamp",
        ),
        (
            &[
                "emphasize",
                "in.png",
                "out.png",
                "--ks",
                "1",
                "--height",
                "9",
            ],
            "at most 4",
        ),
        (&["emphasize", "tiny.png", "out.png", "--ks", "1"], "7×7"),
        (
            &["emphasize", "bomb.png", "out.png", "--ks", "1"],
            "20000×20000 pixels is more than the limit",
        ),
        (
            &["emphasize", "in.png", "out.png", "--ks", "1e30"],
            "-8 to 8",
        ),
        (&["emphasize", "in.png", "out.png", "--ks", "-9"], "-8 to 8"),
        (
            &["emphasize", "in.png", "no-such-folder/out.png", "--ks", "1"],
            "no-such-folder",
        ),
    ];
    for (args, expected) in cases {
        let out = texsearch(args, dir.path());
        let err = stderr(&out);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(err.contains(expected), "{args:?}: {err}");
        assert!(
            !dir.path().join("out.png").exists(),
            "{args:?} wrote out.png"
        );
        if !err.starts_with("error: invalid value") {
            // Our own errors are a single line; clap adds a usage hint.
            assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        }
    }
    // Nothing but the inputs in the folder: no temporary files left behind.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 6, "{names:?}");
}

#[test]
fn the_input_is_never_the_output() {
    let dir = tempfile::tempdir().unwrap();
    write_example(dir.path());
    let before = std::fs::read(dir.path().join("in.png")).unwrap();
    for out_name in ["in.png", "./in.png"] {
        let out = texsearch(&["emphasize", "in.png", out_name, "--ks", "1"], dir.path());
        assert!(!out.status.success());
        assert!(stderr(&out).contains("is the input"), "{}", stderr(&out));
    }
    assert_eq!(std::fs::read(dir.path().join("in.png")).unwrap(), before);
}
