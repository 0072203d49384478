//! Properties of the texture pipeline on whole images: the pyramid is a
//! tight frame that reconstructs exactly, its bands are oriented, and the
//! power-map emphasis does what the thesis says.

use texsearch::texture::{
    example, log_power_map, max_height, quantize_u8, EmphasisParams, Plane, PowerMapAnalysis,
    SteerablePyramid, TextureError, ORIENTATIONS,
};

/// Deterministic 0–255 test image with structure at every scale.
fn test_image(w: usize, h: usize) -> Plane {
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    Plane::from_fn(w, h, |x, y| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let noise = (state >> 56) as f32 / 255.0;
        let xf = x as f32 / w as f32;
        let yf = y as f32 / h as f32;
        let smooth = 0.5 + 0.3 * (6.0 * xf).sin() * (4.0 * yf).cos();
        let edge = if (x / 17 + y / 23) % 3 == 0 { 0.2 } else { 0.0 };
        ((smooth + edge) * 180.0 + noise * 60.0).clamp(0.0, 255.0)
    })
}

fn max_abs_diff(a: &Plane, b: &Plane) -> f32 {
    a.data()
        .iter()
        .zip(b.data())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn reconstruction_is_exact_for_odd_and_even_sizes() {
    for (w, h) in [(1024, 768), (767, 1023), (101, 130), (64, 64)] {
        let image = test_image(w, h);
        let pyramid = SteerablePyramid::build(&image, None).unwrap();
        assert_eq!(pyramid.levels(), max_height(w, h));
        let err = max_abs_diff(&pyramid.reconstruct(), &image);
        assert!(err < 0.01, "{w}×{h}: max error {err} grey levels");
    }
}

#[test]
fn reconstruction_is_exact_at_every_height() {
    let image = test_image(101, 130);
    for height in 1..=max_height(101, 130) {
        let pyramid = SteerablePyramid::build(&image, Some(height)).unwrap();
        assert_eq!(pyramid.levels(), height);
        let err = max_abs_diff(&pyramid.reconstruct(), &image);
        assert!(err < 0.01, "height {height}: max error {err}");
    }
}

#[test]
fn pyramid_is_a_tight_frame() {
    // With buildSFpyr's scaling a level-k coefficient is 4^k times the
    // filtered value, and a level-k band has 4^-k times the samples, so the
    // frame's energy is Σ energy / 4^k (and 4^-levels for the lowpass).
    for (w, h) in [(128, 96), (101, 130)] {
        let image = test_image(w, h);
        let pyramid = SteerablePyramid::build(&image, None).unwrap();
        let mut energy = pyramid.highpass().energy();
        for level in 0..pyramid.levels() {
            let (bw, bh) = pyramid.band_size(level);
            let scale = (w * h) as f64 / (bw * bh) as f64;
            for b in 0..ORIENTATIONS {
                energy += pyramid.band(level, b).energy() / scale;
            }
        }
        let (lw, lh) = pyramid.lowpass().size();
        energy += pyramid.lowpass().energy() / ((w * h) as f64 / (lw * lh) as f64);
        let image_energy = image.energy();
        let relative = (energy - image_energy).abs() / image_energy;
        // Subsampling by cropping is exact in energy only where the cropped
        // spectrum has no content at its edges, which the lowpass masks
        // guarantee; the rest is f32 rounding.
        assert!(
            relative < 1e-4,
            "{w}×{h}: energy {energy} vs {image_energy}"
        );
    }
}

#[test]
fn gratings_land_in_the_band_of_their_orientation() {
    let (w, h) = (128, 128);
    for b in 0..ORIENTATIONS {
        let angle = std::f32::consts::PI * b as f32 / 4.0;
        let (ux, uy) = (angle.cos(), angle.sin());
        // Period 6 px: well inside level 0's passband.
        let image = Plane::from_fn(w, h, |x, y| {
            128.0 + 100.0 * (std::f32::consts::TAU * (x as f32 * ux + y as f32 * uy) / 6.0).cos()
        });
        let pyramid = SteerablePyramid::build(&image, Some(3)).unwrap();
        let energies: Vec<f64> = (0..ORIENTATIONS)
            .map(|o| {
                (0..pyramid.levels())
                    .map(|l| pyramid.band(l, o).energy() / 4f64.powi(l as i32))
                    .sum()
            })
            .collect();
        let total: f64 = energies.iter().sum();
        let share = energies[b] / total;
        assert!(
            share > 0.5,
            "grating at {}°: band shares {:?}",
            45 * b,
            energies
        );
        for (o, &e) in energies.iter().enumerate() {
            if o != b {
                assert!(
                    e < energies[b],
                    "grating at {}°: band {o} has more energy",
                    45 * b
                );
            }
        }
    }
}

#[test]
fn ks_zero_gives_back_the_input_bytes() {
    for (w, h) in [(1024, 768), (101, 130)] {
        let image = test_image(w, h).data().iter().map(|v| v.round()).collect();
        let image = Plane::new(w, h, image);
        let analysis = PowerMapAnalysis::new(&image, &EmphasisParams::default()).unwrap();
        let out = quantize_u8(&analysis.synthesize(&Plane::filled(w, h, 0.0)).unwrap());
        let input = quantize_u8(&image);
        assert_eq!(out.clipped, 0);
        assert!(out.pixels == input.pixels, "{w}×{h}: ks = 0 changed pixels");
    }
}

#[test]
fn degenerate_images_give_finite_output() {
    let (w, h) = (96, 80);
    let flat = Plane::filled(w, h, 128.0);
    let black = Plane::filled(w, h, 0.0);
    let white = Plane::filled(w, h, 255.0);
    let mut state = 1u32;
    let noise = Plane::from_fn(w, h, |_, _| {
        state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (state >> 24) as f32
    });
    let half = Plane::from_fn(w, h, |x, _| if x < w / 2 { 0.0 } else { 255.0 });
    for (name, image) in [
        ("flat", flat),
        ("black", black),
        ("white", white),
        ("noise", noise),
        ("half", half),
    ] {
        let analysis = PowerMapAnalysis::new(&image, &EmphasisParams::default()).unwrap();
        for ks in [-2.0, -1.0, 1.0, 2.0] {
            let out = analysis.synthesize(&Plane::filled(w, h, ks)).unwrap();
            assert!(
                out.data().iter().all(|v| v.is_finite()),
                "{name}, ks = {ks}: non-finite output"
            );
        }
    }
}

#[test]
fn tiny_images_and_bad_parameters_are_clear_errors() {
    let err = PowerMapAnalysis::new(&Plane::filled(6, 40, 1.0), &EmphasisParams::default())
        .err()
        .unwrap();
    assert!(matches!(
        err,
        TextureError::TooSmall {
            width: 6,
            height: 40,
            ..
        }
    ));
    assert!(err.to_string().contains("6×40"), "{err}");

    let params = EmphasisParams {
        height: Some(9),
        ..EmphasisParams::default()
    };
    let err = PowerMapAnalysis::new(&Plane::filled(64, 64, 1.0), &params)
        .err()
        .unwrap();
    assert!(err.to_string().contains("at most 4"), "{err}");

    let analysis =
        PowerMapAnalysis::new(&Plane::filled(64, 64, 1.0), &EmphasisParams::default()).unwrap();
    assert!(matches!(
        analysis.synthesize(&Plane::filled(64, 63, 1.0)),
        Err(TextureError::SizeMismatch { .. })
    ));
    assert!(analysis
        .synthesize(&Plane::filled(64, 64, f32::NAN))
        .is_err());
}

/// Texture variation of the masked region: over the oriented bands, how far
/// the mean log power inside the region lies from its mean outside, in the
/// direction of the original image's difference.
fn region_contrasts(image: &Plane, mask: &Plane) -> Vec<f64> {
    let pyramid = SteerablePyramid::build(image, Some(4)).unwrap();
    let mut contrasts = Vec::new();
    let mut level_mask = mask.clone();
    for level in 0..pyramid.levels() {
        if level > 0 {
            level_mask = texsearch::texture::downsample_area(&level_mask, pyramid.band_size(level));
        }
        for b in 0..ORIENTATIONS {
            let log_power = log_power_map(pyramid.band(level, b), 5.0, 1e-3);
            let (mut inside, mut n_in, mut outside, mut n_out) = (0.0, 0.0, 0.0, 0.0);
            for (&p, &m) in log_power.data().iter().zip(level_mask.data()) {
                if m > 0.99 {
                    inside += f64::from(p);
                    n_in += 1.0;
                } else if m < 0.01 {
                    outside += f64::from(p);
                    n_out += 1.0;
                }
            }
            contrasts.push(inside / n_in - outside / n_out);
        }
    }
    contrasts
}

#[test]
fn masked_texture_variation_rises_with_ks() {
    let (image, mask) = example::two_textures(256, 192);
    let analysis = PowerMapAnalysis::new(&image, &EmphasisParams::default()).unwrap();
    let original = region_contrasts(&image, &mask);
    let mut previous = f64::NEG_INFINITY;
    for ks in [-2.0f32, -1.0, 0.0, 1.0, 2.0] {
        let mut ks_map = mask.clone();
        ks_map.data_mut().iter_mut().for_each(|m| *m *= ks);
        let out = analysis.synthesize(&ks_map).unwrap();
        let out = Plane::new(
            256,
            192,
            quantize_u8(&out)
                .pixels
                .into_iter()
                .map(f32::from)
                .collect(),
        );
        let contrasts = region_contrasts(&out, &mask);
        let variation: f64 = contrasts
            .iter()
            .zip(&original)
            .map(|(c, o)| c * o.signum())
            .sum::<f64>()
            / contrasts.len() as f64;
        assert!(
            variation > previous,
            "ks = {ks}: variation {variation} not above {previous}"
        );
        previous = variation;
    }
}
