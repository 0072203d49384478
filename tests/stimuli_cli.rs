//! `texsearch generate` from the command line, on the example layouts file.

use std::path::Path;
use std::process::{Command, Output};

fn texsearch(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_texsearch"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("texsearch runs")
}

/// A folder holding the example layouts file, its LabelMe file and stand-in
/// "photographs" where the example expects the built-in set's images.
fn example_folder() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("stimuli");
    for name in ["example-layouts.toml", "example-labelme.json"] {
        std::fs::copy(root.join(name), dir.path().join(name)).unwrap();
    }
    let photos = dir.path().join("sets/default");
    std::fs::create_dir_all(&photos).unwrap();
    for name in ["scene01_Original.png", "scene02_Original.png"] {
        image::GrayImage::from_fn(1024, 768, |x, y| {
            image::Luma([(128.0 + 50.0 * ((x ^ y) as f32 * 0.3).sin()) as u8])
        })
        .save(photos.join(name))
        .unwrap();
    }
    dir
}

#[test]
fn the_example_layouts_file_generates_a_set_with_contact_sheets() {
    let dir = example_folder();
    let out = texsearch(
        &[
            "generate",
            "example-layouts.toml",
            "--out",
            "set",
            "--jobs",
            "2",
        ],
        dir.path(),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("wrote 10 images of 2 layouts"), "{stdout}");
    for layout in ["desk1", "desk2"] {
        assert!(dir
            .path()
            .join(format!("set/{layout}_contact.png"))
            .is_file());
        assert!(dir
            .path()
            .join(format!("set/{layout}_Blurrier.png"))
            .is_file());
        assert!(stdout.contains(layout), "{stdout}");
    }
    // A second run refuses to replace the set without --force.
    let again = texsearch(
        &["generate", "example-layouts.toml", "--out", "set"],
        dir.path(),
    );
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
}

#[test]
fn an_unknown_key_fails_with_file_and_line_and_writes_nothing() {
    let dir = example_folder();
    let path = dir.path().join("example-layouts.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let line = text.lines().position(|l| l.starts_with("photo =")).unwrap() + 1;
    std::fs::write(&path, text.replacen("photo =", "photograph =", 1)).unwrap();
    let out = texsearch(
        &["generate", "example-layouts.toml", "--out", "set"],
        dir.path(),
    );
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!("example-layouts.toml:{line}")),
        "{stderr}"
    );
    assert!(stderr.contains("photograph"), "{stderr}");
    assert!(!dir.path().join("set").exists());
}

#[test]
fn a_missing_photo_is_named_with_its_layout() {
    let dir = example_folder();
    std::fs::remove_file(dir.path().join("sets/default/scene02_Original.png")).unwrap();
    let out = texsearch(
        &["generate", "example-layouts.toml", "--out", "set"],
        dir.path(),
    );
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("scene02_Original.png") && stderr.contains("\"desk2\""),
        "{stderr}"
    );
    assert!(!dir.path().join("set").exists());
}
