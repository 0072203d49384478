//! `texsearch run` refuses bad input with a clear message before any
//! session file exists: no display, a stimulus that is not the manifest's.

mod present_support;

use present_support::*;

#[test]
fn no_display_is_a_clear_error_and_creates_no_session() {
    let lab = Lab::new(3, "");
    let output = texsearch()
        .arg("run")
        .arg(&lab.experiment_path)
        .args(["--subject", "01"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(stderr.contains("no display"), "{stderr}");
    assert!(!lab.data_dir().exists());
}

#[test]
fn a_changed_stimulus_image_is_refused_before_any_session() {
    let lab = Lab::new(3, "");
    let victim = lab
        .dir
        .path()
        .join("set")
        .join(&lab.manifest.images[7].file);
    let mut img = image::open(&victim).unwrap().into_luma8();
    img.get_pixel_mut(3, 4).0[0] ^= 1;
    img.save(&victim).unwrap();
    let output = texsearch()
        .arg("run")
        .arg(&lab.experiment_path)
        .args(["--subject", "01"])
        .env("DISPLAY", ":9999")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(stderr.contains("does not match the manifest"), "{stderr}");
    assert!(stderr.contains(&lab.manifest.images[7].file), "{stderr}");
    assert!(!lab.data_dir().exists());
}

#[test]
fn an_existing_session_is_refused_before_a_window_opens() {
    let lab = Lab::new(3, "");
    std::fs::create_dir_all(lab.data_dir()).unwrap();
    std::fs::write(lab.file("01", 1, ".json"), "{}").unwrap();
    let output = texsearch()
        .arg("run")
        .arg(&lab.experiment_path)
        .args(["--subject", "01"])
        .env("DISPLAY", ":9999")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(stderr.contains("use --resume"), "{stderr}");
    assert_eq!(
        std::fs::read_to_string(lab.file("01", 1, ".json")).unwrap(),
        "{}"
    );
}
