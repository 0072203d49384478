//! Sets of other conditions than the thesis's five, from the command line
//! (`texsearch generate --conditions FILE`): the traditional filters
//! against scipy, a 2-condition and a 7-condition set with their manifest
//! records, matched strengths reaching the matched condition's contrast on
//! every layout, refusals, and the default set's manifest unchanged.
//!
//! The photograph sets use crops of a real photograph (scikit-image's
//! chelsea.jpg) at 512×384, letterboxed, so the canvas bars are checked
//! too; each set is generated once per test binary.

mod conditions_support;

use std::path::Path;

use conditions_support::*;

use texsearch::condition::{Condition, Regions};
use texsearch::stimuli::manifest::{Manifest, MatchedParameter};
use texsearch::stimuli::traditional::{
    blend, gaussian_blurred, region_weights, unsharp_masked, MATCH_TOLERANCE_NEPERS,
};
use texsearch::texture::Plane;

const CANVAS: u8 = 128;

fn manifest_of(dir: &Path) -> Manifest {
    serde_json::from_str(&std::fs::read_to_string(dir.join("set/manifest.json")).unwrap()).unwrap()
}

fn grey(path: &Path) -> image::GrayImage {
    image::open(path).unwrap().into_luma8()
}

#[derive(serde::Deserialize)]
struct Reference {
    width: usize,
    height: usize,
    image: Vec<f32>,
    blur: Vec<BlurCase>,
    unsharp: Vec<UnsharpCase>,
}

#[derive(serde::Deserialize)]
struct BlurCase {
    sigma_px: f64,
    pixels: Vec<f32>,
}

#[derive(serde::Deserialize)]
struct UnsharpCase {
    radius_px: f64,
    amount: f64,
    threshold: f64,
    pixels: Vec<f32>,
}

fn largest_difference(a: &Plane, b: &[f32]) -> f32 {
    a.data()
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn blur_and_unsharp_mask_equal_scipys_on_the_reference_image() {
    // tests/fixtures/traditional/make_fixture.py wrote these with
    // scipy.ndimage.gaussian_filter (mode "reflect", truncate 4).
    let text = std::fs::read_to_string(fixtures().join("traditional/filters.json")).unwrap();
    let r: Reference = serde_json::from_str(&text).unwrap();
    let image = Plane::new(r.width, r.height, r.image.clone());
    for case in &r.blur {
        // The kernels differ only in the truncated tails (beyond 4σ, under
        // 6e-5 of the mass): well under 1e-2 grey levels.
        let d = largest_difference(&gaussian_blurred(&image, case.sigma_px), &case.pixels);
        assert!(d < 1e-2, "σ {}: largest difference {d}", case.sigma_px);
    }
    for case in &r.unsharp {
        let blurred = gaussian_blurred(&image, case.radius_px);
        let sharp = unsharp_masked(&image, &blurred, case.amount, case.threshold);
        let d = largest_difference(&sharp, &case.pixels);
        assert!(d < 2e-2, "unsharp mask: largest difference {d}");
    }
}

#[test]
fn blending_through_a_mask_keeps_the_image_where_the_mask_is_zero() {
    let (w, h) = (40, 20);
    let image = Plane::from_fn(w, h, |x, y| ((x * 7 + y * 13) % 50) as f32 * 5.0);
    let target = texsearch::stimuli::region::rasterize_polygon(
        &texsearch::stimuli::region::rectangle_polygon(5.0, 5.0, 10.0, 10.0),
        w,
        h,
    );
    let weights = region_weights(w, h, &target, &[], Regions::Target);
    let out = blend(&image, &gaussian_blurred(&image, 2.0), &weights);
    assert_eq!(out.get(30, 10), image.get(30, 10));
    assert_ne!(out.get(10, 10), image.get(10, 10));
}

#[test]
fn a_two_condition_set_blurs_around_the_target_and_keeps_the_bars_grey() {
    let (dir, out) = two_set();
    assert_ok(out);
    let manifest = manifest_of(dir.path());
    let records = manifest
        .conditions
        .as_ref()
        .expect("a non-thesis set records its conditions");
    let names: Vec<&str> = records.conditions.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(names, ["Plain", "Blurred_surround-2"]);
    assert_eq!(records.conditions[1].method, "gaussian-blur");
    assert_eq!(records.conditions[1].sigma_px, Some(3.0));
    assert_eq!(records.conditions[1].apply_to, Some(Regions::OutsideTarget));
    assert_eq!(manifest.images.len(), 2 * 2);
    assert!(manifest.images.iter().all(|i| i.matched.is_none()));
    let blurred = Condition::named("Blurred_surround-2").unwrap();
    let plain = Condition::named("Plain").unwrap();
    for layout in &manifest.layouts {
        let a = layout.photo_area.unwrap();
        let (ax, ay, aw, ah) = (
            a.x_px as u32,
            a.y_px as u32,
            a.width_px as u32,
            a.height_px as u32,
        );
        let p = grey(&dir.path().join(format!("set/{}_{plain}.png", layout.id)));
        let b = grey(&dir.path().join(format!("set/{}_{blurred}.png", layout.id)));
        for (x, y, v) in b.enumerate_pixels() {
            let inside = x >= ax && x < ax + aw && y >= ay && y < ay + ah;
            if !inside {
                assert_eq!(v.0[0], CANVAS, "{} bar at ({x}, {y})", layout.id);
            }
        }
        // The target's centre is untouched (its mask is 1 there), the
        // surround blurred: fewer grey levels change between neighbours.
        let t = &layout.target.bbox;
        let (cx, cy) = (((t.x0 + t.x1) / 2.0) as u32, ((t.y0 + t.y1) / 2.0) as u32);
        for dy in 0..4 {
            assert_eq!(p.get_pixel(cx, cy + dy), b.get_pixel(cx, cy + dy));
        }
        let roughness = |img: &image::GrayImage| {
            let mut sum = 0u64;
            for y in ay..ay + ah {
                for x in ax + 1..ax + 60 {
                    sum +=
                        u64::from(img.get_pixel(x, y).0[0].abs_diff(img.get_pixel(x - 1, y).0[0]));
                }
            }
            sum
        };
        let (rb, rp) = (roughness(&b), roughness(&p));
        assert!(rb * 4 < rp * 3, "{}: {rb} vs {rp}", layout.id);
        assert_eq!(layout.texture_contrast.len(), 2);
    }
    // The sheets show both panels; the contrast table names both.
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("Blurred_surround-2"), "{stdout}");
}

#[test]
fn a_seven_condition_set_matches_blurry_and_sharp_on_every_layout() {
    let (dir, out) = seven_set();
    assert_ok(out);
    let manifest = manifest_of(dir.path());
    let records = manifest.conditions.as_ref().unwrap();
    assert_eq!(records.conditions.len(), 7);
    assert_eq!(
        records.conditions[5].match_contrast_of.as_deref(),
        Some("Blurry")
    );
    assert_eq!(manifest.images.len(), 7 * manifest.layouts.len());
    let gauss = Condition::named("GaussBlurry").unwrap();
    let usm = Condition::named("UsmSharp").unwrap();
    for layout in &manifest.layouts {
        for (matched, of, parameter) in [
            (gauss, Condition::BLURRY, MatchedParameter::SigmaPx),
            (usm, Condition::SHARP, MatchedParameter::Amount),
        ] {
            let image = manifest.image(&layout.id, matched).unwrap();
            let m = image.matched.expect("a matched image records its strength");
            assert_eq!(m.parameter, parameter);
            let wanted = layout.texture_contrast[&of];
            let achieved = layout.texture_contrast[&matched];
            assert_eq!(m.wanted_contrast, wanted);
            assert_eq!(m.achieved_contrast, achieved);
            assert!(
                (achieved - wanted).abs() <= MATCH_TOLERANCE_NEPERS,
                "{} {matched}: {achieved} vs {of}'s {wanted}",
                layout.id
            );
            assert!(m.value > 0.0, "{m:?}");
        }
        // The matched conditions' images differ from the Original.
        let original = grey(&dir.path().join(format!("set/{}_Original.png", layout.id)));
        let g = grey(&dir.path().join(format!("set/{}_{gauss}.png", layout.id)));
        assert_ne!(original, g);
        // Seven panels on the contact sheet, the bars grey in every image.
        let sheet = grey(&dir.path().join(format!("set/{}_contact.png", layout.id)));
        assert!(
            sheet.width() > 4 * 256 && sheet.height() > 2 * 192,
            "{:?}",
            sheet.dimensions()
        );
        let a = layout.photo_area.unwrap();
        if a.y_px > 0 {
            for c in [gauss, usm] {
                let img = grey(&dir.path().join(format!("set/{}_{c}.png", layout.id)));
                assert!((0..512).all(|x| img.get_pixel(x, 0).0[0] == CANVAS));
            }
        }
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("matched strength"), "{stdout}");
    assert!(
        stdout.contains("sigma_px") && stdout.contains("amount"),
        "{stdout}"
    );
}

#[test]
fn an_unreachable_contrast_is_refused_naming_the_layout_and_the_range() {
    let dir = photo_folder(
        1,
        "[[condition]]\nname = \"TooMuch\"\nmethod = \"gaussian-blur\"\ntarget_contrast = 15\n",
    );
    let out = generate_in(dir.path());
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    for wanted in [
        "\"wide\"",
        "TooMuch",
        "15.000",
        "out of reach",
        "sigma_px in (0, 64]",
    ] {
        assert!(stderr.contains(wanted), "{wanted}: {stderr}");
    }
    assert!(!dir.path().join("set").exists());
}

#[test]
fn a_bad_conditions_file_is_refused_with_its_line() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("conditions.toml"),
        "\n\n[[condition]]\nname = \"G\"\nmethod = \"gaussian-blur\"\nsigma_px = 99\n",
    )
    .unwrap();
    let out = texsearch(
        &[
            "generate",
            "--conditions",
            "conditions.toml",
            "--out",
            "set",
        ],
        dir.path(),
    );
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("conditions.toml:3")
            && stderr.contains("sigma_px = 99: expected a number in (0, 64]"),
        "{stderr}"
    );
}

/// SHA-256 of the default set's manifest.json (`texsearch generate`, the
/// built-in scenes, seed and conditions by default) as the program wrote
/// it before conditions could be defined; the manifest holds every image's
/// and sheet's SHA-256, so it pins the whole set.
const DEFAULT_MANIFEST_SHA256: &str =
    "c5ceb5ca547dda60625174684702713be0e64392add00087c5f769f5ee606552";

#[test]
fn the_default_sets_manifest_is_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let out = texsearch(&["generate", "--out", "set", "--jobs", "2"], dir.path());
    assert_ok(&out);
    let bytes = std::fs::read(dir.path().join("set/manifest.json")).unwrap();
    assert_eq!(
        texsearch::provenance::sha256_hex(&bytes),
        DEFAULT_MANIFEST_SHA256
    );
    // The default table has no matched-strength part.
    assert!(!String::from_utf8_lossy(&out.stdout).contains("matched strength"));
}
