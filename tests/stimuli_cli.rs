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

mod stimuli_support;

/// A folder with one real photograph (a 151×113 crop of scikit-image's
/// camera.png) and a layouts file fitting it to 256×192.
fn photo_folder(photo: &str) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/photos");
    std::fs::copy(
        fixtures.join("camera-small.png"),
        dir.path().join("camera.png"),
    )
    .unwrap();
    std::fs::write(
        dir.path().join("layouts.toml"),
        format!(
            "width_px = 256\nheight_px = 192\n[[layout]]\nid = \"cam\"\nphoto = \"{photo}\"\n\
             target = {{ ellipse = {{ cx = 38, cy = 35, rx = 16, ry = 11 }} }}\n"
        ),
    )
    .unwrap();
    dir
}

fn stderr_of(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn force_never_deletes_a_file_the_set_does_not_list() {
    let dir = photo_folder("camera.png");
    let run = |args: &[&str]| texsearch(args, dir.path());
    let first = run(&["generate", "layouts.toml", "--out", "set"]);
    assert!(first.status.success(), "{}", stderr_of(&first));
    // Every file of the set is replaced by --force ...
    let again = run(&["generate", "layouts.toml", "--out", "set", "--force"]);
    assert!(again.status.success(), "{}", stderr_of(&again));
    assert!(dir.path().join("set/cam_target.png").is_file());
    // ... but not a folder holding a file of the user's.
    std::fs::write(dir.path().join("set/notes.txt"), b"mine").unwrap();
    let refused = run(&["generate", "layouts.toml", "--out", "set", "--force"]);
    assert!(!refused.status.success());
    assert!(
        stderr_of(&refused).contains("notes.txt"),
        "{}",
        stderr_of(&refused)
    );
    assert_eq!(
        std::fs::read(dir.path().join("set/notes.txt")).unwrap(),
        b"mine"
    );
    // A manifest.json that is not a texsearch manifest makes no set.
    let d = dir.path().join("d");
    std::fs::create_dir(&d).unwrap();
    std::fs::write(d.join("manifest.json"), b"{}").unwrap();
    std::fs::write(d.join("notes.txt"), b"mine").unwrap();
    let refused = run(&["generate", "layouts.toml", "--out", "d", "--force"]);
    assert!(!refused.status.success());
    let err = stderr_of(&refused);
    assert!(err.contains("not a texsearch manifest"), "{err}");
    assert_eq!(std::fs::read(d.join("notes.txt")).unwrap(), b"mine");
    assert_eq!(std::fs::read(d.join("manifest.json")).unwrap(), b"{}");
}

#[test]
fn a_killed_runs_staging_folder_is_removed_and_reported() {
    let dir = photo_folder("camera.png");
    // A pid above Linux's pid_max is never a live process.
    let stale = dir.path().join(".set.partial-4999999");
    std::fs::create_dir(&stale).unwrap();
    std::fs::write(stale.join("cam_Original.png"), b"half").unwrap();
    let out = texsearch(&["generate", "layouts.toml", "--out", "set"], dir.path());
    assert!(out.status.success(), "{}", stderr_of(&out));
    assert!(
        stderr_of(&out).contains("removed stale staging folder"),
        "{}",
        stderr_of(&out)
    );
    assert!(!stale.exists());
    let mut left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(left, ["camera.png", "layouts.toml", "set"]);
}

#[cfg(unix)]
#[test]
fn every_file_of_a_set_gets_the_users_umask() {
    use std::os::unix::fs::PermissionsExt;
    let dir = photo_folder("camera.png");
    let bin = env!("CARGO_BIN_EXE_texsearch");
    let out = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "umask 027 && exec '{bin}' generate layouts.toml --out set"
        ))
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr_of(&out));
    for entry in std::fs::read_dir(dir.path().join("set")).unwrap() {
        let entry = entry.unwrap();
        let mode = entry.metadata().unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o640, "{:?}", entry.file_name());
    }
}

#[test]
fn a_decompression_bomb_photo_is_a_one_line_error() {
    let dir = photo_folder("bomb.png");
    stimuli_support::write_png_bomb(&dir.path().join("bomb.png"), 20_000, 20_000);
    let out = texsearch(&["generate", "layouts.toml", "--out", "set"], dir.path());
    assert!(!out.status.success());
    let err = stderr_of(&out);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("bomb.png") && err.contains("20000×20000") && err.contains("\"cam\""),
        "{err}"
    );
    assert!(!dir.path().join("set").exists());
}

#[test]
fn a_set_whose_conditions_do_not_differ_is_refused_unless_allowed() {
    let dir = photo_folder("flat.png");
    image::GrayImage::from_pixel(151, 113, image::Luma([128]))
        .save(dir.path().join("flat.png"))
        .unwrap();
    let out = texsearch(&["generate", "layouts.toml", "--out", "set"], dir.path());
    assert!(!out.status.success());
    let err = stderr_of(&out);
    assert!(
        err.contains("\"cam\"")
            && err.contains("identical to the Original")
            && err.contains("--allow-flat"),
        "{err}"
    );
    assert!(!dir.path().join("set").exists());
    let allowed = texsearch(
        &["generate", "layouts.toml", "--out", "set", "--allow-flat"],
        dir.path(),
    );
    assert!(allowed.status.success(), "{}", stderr_of(&allowed));
}

/// An experiment file naming `stimulus_set`, in a folder of its own.
fn experiment_naming(dir: &Path, stimulus_set: &str) -> std::path::PathBuf {
    let path = dir.join("exp.toml");
    std::fs::write(
        &path,
        format!("name = \"typo\"\nstimulus_set = \"{stimulus_set}\"\nseed = 1\n"),
    )
    .unwrap();
    path
}

#[test]
fn a_missing_stimulus_set_other_than_the_built_in_one_is_an_error_not_a_substitute() {
    let dir = tempfile::tempdir().unwrap();
    let exp = experiment_naming(dir.path(), "../sets/my-photos");
    for command in ["pilot", "power"] {
        let out = texsearch(&[command, exp.to_str().unwrap()], dir.path());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{command}: {stderr}");
        assert!(
            stderr.contains("sets/my-photos")
                && stderr.contains("texsearch generate LAYOUTS --out")
                && stderr.contains("exp.toml"),
            "{command}: {stderr}"
        );
        assert!(!stderr.contains("built-in scenes:"), "{stderr}");
        // Nothing was generated in its place.
        assert!(!dir.path().join("../sets/my-photos").exists());
        assert!(!dir.path().join("typo").exists(), "{command}");
    }
}

#[test]
fn clipping_is_tabled_warned_about_and_refused_on_request() {
    // Real photographs, whose Sharper targets clip (tests/fixtures/photos).
    let layouts = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/photos/layouts.toml");
    let layouts = layouts.to_str().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = texsearch(&["generate", layouts, "--out", "set"], dir.path());
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let manifest =
        texsearch::stimuli::manifest::Manifest::read(&dir.path().join("set/manifest.json"))
            .unwrap();
    // The table's rows are aligned: every row as long as its header, the
    // longest id included.
    let table: Vec<&str> = stdout
        .lines()
        .skip_while(|l| !l.starts_with("clipped pixels"))
        .skip(1)
        .take(1 + manifest.layouts.len())
        .collect();
    assert_eq!(table.len(), 1 + manifest.layouts.len(), "{stdout}");
    assert!(table.iter().all(|l| l.len() == table[0].len()), "{stdout}");
    assert!(
        table.iter().any(|l| l.starts_with("astronaut-16bit ")),
        "{stdout}"
    );
    let clipped = texsearch::stimuli::generate::clipped_layouts(&manifest, 0.01);
    assert!(!clipped.is_empty(), "{stdout}");
    let warning = stderr
        .lines()
        .find(|l| l.starts_with("warning: more than 1 %"))
        .unwrap_or_else(|| panic!("no warning: {stderr}"));
    for (layout, condition, fraction) in &clipped {
        assert!(
            warning.contains(&format!("{layout} ({condition} {:.1} %)", fraction * 100.0)),
            "{layout} not warned about: {warning}"
        );
    }
    for layout in &manifest.layouts {
        if !clipped.iter().any(|(l, _, _)| *l == layout.id) {
            assert!(!warning.contains(&format!("{} (", layout.id)), "{warning}");
        }
    }
    // A limit below the worst layout's refuses the set, naming the layout,
    // and writes nothing.
    let out = texsearch(
        &[
            "generate",
            layouts,
            "--out",
            "refused",
            "--max-clipped-fraction",
            "0.05",
        ],
        dir.path(),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("clipped to 0 or 255") && stderr.contains("--max-clipped-fraction 0.05"),
        "{stderr}"
    );
    assert!(!dir.path().join("refused").exists());
    // Out of range: a usage error.
    let out = texsearch(
        &["generate", layouts, "--max-clipped-fraction", "1.5"],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
}
