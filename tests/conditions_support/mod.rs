//! Small photograph stimulus sets with conditions of their own, made with
//! `texsearch generate --conditions`, shared by the tests of other
//! conditions than the thesis's five: crops of a real photograph
//! (scikit-image's chelsea.jpg) at 512×384, letterboxed; each set is
//! generated once per test binary.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

pub fn texsearch(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("texsearch runs")
}

pub fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

/// Crops of chelsea.jpg `(id, x, y, w, h, target (cx, cy, r), distractor)`
/// in crop pixels, each region away from the crop's edges.
pub type Crop = (
    &'static str,
    u32,
    u32,
    u32,
    u32,
    (u32, u32, u32),
    (u32, u32, u32),
);
pub const CROPS: [Crop; 2] = [
    ("wide", 1, 24, 448, 252, (316, 110, 24), (171, 89, 22)),
    ("square", 120, 0, 300, 300, (215, 134, 24), (52, 113, 22)),
];

/// A folder with the crops, their layouts file (`layouts.toml`, the first
/// `layouts` crops) and `conditions.toml`.
pub fn photo_folder(layouts: usize, conditions: &str) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let photo = image::open(fixtures().join("photos/chelsea.jpg"))
        .unwrap()
        .to_rgb8();
    let mut toml = "width_px = 512\nheight_px = 384\n".to_string();
    for &(id, x, y, w, h, t, d) in &CROPS[..layouts] {
        image::imageops::crop_imm(&photo, x, y, w, h)
            .to_image()
            .save(dir.path().join(format!("{id}.png")))
            .unwrap();
        let e = |(cx, cy, r): (u32, u32, u32)| {
            format!("{{ ellipse = {{ cx = {cx}, cy = {cy}, rx = {r}, ry = {r} }} }}")
        };
        toml += &format!(
            "\n[[layout]]\nid = \"{id}\"\nphoto = \"{id}.png\"\ntarget = {}\ndistractors = [{}]\n",
            e(t),
            e(d)
        );
    }
    std::fs::write(dir.path().join("layouts.toml"), toml).unwrap();
    std::fs::write(dir.path().join("conditions.toml"), conditions).unwrap();
    dir
}

/// Generates the set of `dir` into `dir/set` from the command line.
pub fn generate_in(dir: &Path) -> Output {
    texsearch(
        &[
            "generate",
            "layouts.toml",
            "--conditions",
            "conditions.toml",
            "--out",
            "set",
            "--jobs",
            "2",
        ],
        dir,
    )
}

pub const TWO: &str = r#"
thesis = false
[[condition]]
name = "Plain"
method = "original"
[[condition]]
name = "Blurred_surround-2"
method = "gaussian-blur"
sigma_px = 3.0
apply_to = "outside-target"
"#;

pub const SEVEN: &str = r#"
emphasis_order = ["Blurrier", "GaussBlurry", "Blurry", "Original", "Sharp", "UsmSharp", "Sharper"]
[[condition]]
name = "GaussBlurry"
method = "gaussian-blur"
match_contrast_of = "Blurry"
[[condition]]
name = "UsmSharp"
method = "unsharp-mask"
radius_px = 2.0
threshold = 1
match_contrast_of = "Sharp"
"#;

pub fn two_set() -> &'static (tempfile::TempDir, Output) {
    static SET: OnceLock<(tempfile::TempDir, Output)> = OnceLock::new();
    SET.get_or_init(|| {
        let dir = photo_folder(2, TWO);
        let out = generate_in(dir.path());
        (dir, out)
    })
}

/// The thesis's five conditions (an empty conditions file).
pub fn five_set() -> &'static (tempfile::TempDir, Output) {
    static SET: OnceLock<(tempfile::TempDir, Output)> = OnceLock::new();
    SET.get_or_init(|| {
        let dir = photo_folder(2, "# the thesis's five\n");
        let out = generate_in(dir.path());
        (dir, out)
    })
}

pub fn seven_set() -> &'static (tempfile::TempDir, Output) {
    static SET: OnceLock<(tempfile::TempDir, Output)> = OnceLock::new();
    SET.get_or_init(|| {
        let dir = photo_folder(2, SEVEN);
        let out = generate_in(dir.path());
        (dir, out)
    })
}

pub fn assert_ok(out: &Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
