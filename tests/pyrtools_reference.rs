//! The steerable pyramid against an independent implementation: pyrtools'
//! `SteerablePyramidFreq` (a port of Simoncelli's `buildSFpyr`), whose bands
//! for a small image are committed in `tests/fixtures/pyrtools/`
//! (made by `make_fixture.py` there).

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;
use texsearch::imageio::read_luma;
use texsearch::texture::{Plane, SteerablePyramid, ORIENTATIONS};

#[derive(Deserialize)]
struct Fixture {
    height: usize,
    bands: BTreeMap<String, Band>,
}

#[derive(Deserialize)]
struct Band {
    /// `[rows, columns]`.
    shape: [usize; 2],
    values: Vec<f64>,
}

fn fixture_dir() -> &'static Path {
    Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/pyrtools"
    ))
}

/// Largest difference relative to the largest reference magnitude.
fn relative_error(ours: &Plane, reference: &Band) -> f64 {
    assert_eq!([ours.height(), ours.width()], reference.shape, "band shape");
    let scale = reference.values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let worst = ours
        .data()
        .iter()
        .zip(&reference.values)
        .map(|(&a, &b)| (f64::from(a) - b).abs())
        .fold(0.0, f64::max);
    worst / scale
}

#[test]
fn bands_match_pyrtools() {
    let dir = fixture_dir();
    let fixture: Fixture =
        serde_json::from_str(&std::fs::read_to_string(dir.join("bands.json")).unwrap()).unwrap();
    let image = read_luma(&dir.join("image.png"), &Default::default()).unwrap();
    let pyramid = SteerablePyramid::build(&image, Some(fixture.height)).unwrap();

    let mut checked = 0;
    let mut check = |name: String, ours: &Plane| {
        let reference = &fixture.bands[&name];
        let err = relative_error(ours, reference);
        // pyrtools evaluates its masks from lookup tables by linear
        // interpolation and works in f64; with analytic masks in f32 the
        // bands agree to a few 1e-6 of their range.
        assert!(err < 2e-5, "band {name}: relative error {err}");
        checked += 1;
    };
    check("residual_highpass".into(), pyramid.highpass());
    for level in 0..pyramid.levels() {
        for b in 0..ORIENTATIONS {
            check(format!("{level},{b}"), pyramid.band(level, b));
        }
    }
    check("residual_lowpass".into(), pyramid.lowpass());
    assert_eq!(checked, fixture.bands.len());
}
