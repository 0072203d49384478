//! A built-in example image: two textures and the mask of one of them.
//!
//! Used by `texsearch emphasize --example` and by tests that need an image
//! with a region whose texture differs from its surround. Deterministic: the
//! noise comes from a fixed integer hash, not from a random generator.

use super::{gaussian_blur, Plane};

/// Uniform value in `[-1, 1)` from a pixel position and a seed (SplitMix64).
fn hash_noise(x: usize, y: usize, seed: u64) -> f32 {
    let mut z = seed
        .wrapping_add((x as u64) << 32 | y as u64)
        .wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 23) as f32 - 1.0
}

/// Band-pass noise: white noise blurred at `fine_px` minus blurred at `coarse_px`,
/// scaled to unit standard deviation.
fn band_pass_noise(width: usize, height: usize, fine_px: f32, coarse_px: f32, seed: u64) -> Plane {
    let white = Plane::from_fn(width, height, |x, y| hash_noise(x, y, seed));
    let fine = gaussian_blur(&white, fine_px);
    let coarse = gaussian_blur(&white, coarse_px);
    let mut band = fine;
    for (v, &c) in band.data_mut().iter_mut().zip(coarse.data()) {
        *v -= c;
    }
    let sd = (band.energy() / (width * height) as f64).sqrt().max(1e-12) as f32;
    for v in band.data_mut() {
        *v /= sd;
    }
    band
}

/// An image of `width × height` grey levels (integers 0–255): a background of
/// fine, low-contrast isotropic noise and an elliptical patch of coarser,
/// higher-contrast oriented texture; and the patch's soft mask (0–1, edges
/// feathered over about 8 px).
#[must_use]
pub fn two_textures(width: usize, height: usize) -> (Plane, Plane) {
    let (cx, cy) = (0.62 * width as f32, 0.42 * height as f32);
    let (rx, ry) = (0.17 * width as f32, 0.2 * height as f32);
    let feather_px = 8.0;
    let mask = Plane::from_fn(width, height, |x, y| {
        let (dx, dy) = ((x as f32 + 0.5 - cx) / rx, (y as f32 + 0.5 - cy) / ry);
        // Signed distance to the ellipse, approximately, in pixels.
        let d = (dx.hypot(dy) - 1.0) * rx.min(ry);
        (0.5 - d / feather_px).clamp(0.0, 1.0)
    });
    let background = band_pass_noise(width, height, 0.8, 3.0, 1);
    let grain = band_pass_noise(width, height, 1.5, 6.0, 2);
    let angle = 0.5f32;
    let (ux, uy) = (angle.cos(), angle.sin());
    let image = Plane::from_fn(width, height, |x, y| {
        let m = mask.get(x, y);
        let i = y * width + x;
        let stripes = (std::f32::consts::TAU * (x as f32 * ux + y as f32 * uy) / 9.0).sin();
        let patch = 118.0 + 38.0 * stripes + 14.0 * grain.data()[i];
        let rest = 132.0 + 12.0 * background.data()[i];
        (m * patch + (1.0 - m) * rest).round().clamp(0.0, 255.0)
    });
    (image, mask)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn is_deterministic_integral_and_has_a_masked_patch() {
        let (a, mask) = two_textures(160, 120);
        let (b, _) = two_textures(160, 120);
        assert_eq!(a, b);
        assert!(a
            .data()
            .iter()
            .all(|v| v.fract() == 0.0 && (0.0..=255.0).contains(v)));
        let inside = mask.data().iter().filter(|&&m| m == 1.0).count();
        assert!(
            inside > 160 * 120 / 20 && inside < 160 * 120 / 2,
            "{inside}"
        );
    }

    #[test]
    fn hash_noise_is_centred_and_bounded() {
        let values: Vec<f32> = (0..10_000)
            .map(|i| hash_noise(i % 100, i / 100, 7))
            .collect();
        assert!(values.iter().all(|v| (-1.0..1.0).contains(v)));
        let mean = values.iter().sum::<f32>() / values.len() as f32;
        assert!(mean.abs() < 0.03, "{mean}");
    }
}
