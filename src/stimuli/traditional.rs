//! Traditional emphasis: a Gaussian blur or an unsharp mask applied inside
//! a layout's regions, and the search for the strength that gives a target
//! a wanted texture contrast.
//!
//! The filters are the ones image editors offer, over grey levels 0–255:
//!
//! - **Gaussian blur** of standard deviation σ (pixels), with the
//!   half-sample reflecting borders of [`crate::texture::gaussian_blur`]
//!   (`scipy.ndimage.gaussian_filter`'s `mode = "reflect"`);
//! - **unsharp mask** of radius r (the Gaussian's σ), amount a and
//!   threshold t (grey levels): `out = in + a · (in − G_r ∗ in)` where
//!   `|in − G_r ∗ in| > t`, else `in`.
//!
//! The filtered image is blended into the image through a soft mask `m`
//! (the layout's feathered region masks, [`region_weights`]):
//! `out = in + m · (filtered − in)`.
//!
//! [`match_strength`] finds a filter's strength (σ, or the amount) whose
//! measured target contrast equals a wanted one, by bisection.
//!
//! ```
//! use texsearch::stimuli::traditional::{blend, gaussian_blurred};
//! use texsearch::texture::Plane;
//!
//! let image = Plane::from_fn(32, 32, |x, _| if x < 16 { 50.0 } else { 150.0 });
//! let blurred = gaussian_blurred(&image, 2.0);
//! let half = Plane::filled(32, 32, 0.5);
//! let out = blend(&image, &blurred, &half);
//! assert!((out.get(0, 0) - 50.0).abs() < 1e-3); // far from the edge
//! assert!(out.get(16, 0) < 150.0); // softened at the edge
//! ```

use crate::condition::Regions;
use crate::texture::{gaussian_blur, Plane};

use super::region::SoftMask;

/// Bisection steps [`match_strength`] takes at most after bracketing.
pub const MAX_BISECTION_STEPS: usize = 40;

/// How close a matched condition's measured target contrast must come to
/// the wanted one, nepers.
pub const MATCH_TOLERANCE_NEPERS: f64 = 0.005;

/// `image` blurred by a Gaussian of standard deviation `sigma_px` pixels,
/// reflecting at the borders (σ = 0 is a copy).
///
/// # Panics
/// If `sigma_px` is negative or not finite.
#[must_use]
pub fn gaussian_blurred(image: &Plane, sigma_px: f64) -> Plane {
    gaussian_blur(image, sigma_px as f32)
}

/// The unsharp mask of `image` given its blur `blurred` (`G_r ∗ image`):
/// `image + amount · (image − blurred)` where `|image − blurred|` exceeds
/// `threshold` grey levels, `image` elsewhere. Values are not clipped.
///
/// # Panics
/// If the planes differ in size.
#[must_use]
pub fn unsharp_masked(image: &Plane, blurred: &Plane, amount: f64, threshold: f64) -> Plane {
    assert_eq!(
        image.size(),
        blurred.size(),
        "image and blur differ in size"
    );
    let (amount, threshold) = (amount as f32, threshold as f32);
    let data = image
        .data()
        .iter()
        .zip(blurred.data())
        .map(|(&v, &b)| {
            let detail = v - b;
            if detail.abs() > threshold {
                v + amount * detail
            } else {
                v
            }
        })
        .collect();
    Plane::new(image.width(), image.height(), data)
}

/// `image + mask · (filtered − image)`, pixel by pixel.
///
/// # Panics
/// If the planes differ in size.
#[must_use]
pub fn blend(image: &Plane, filtered: &Plane, mask: &Plane) -> Plane {
    assert_eq!(image.size(), filtered.size(), "image and filtered differ");
    assert_eq!(image.size(), mask.size(), "image and mask differ");
    let data = image
        .data()
        .iter()
        .zip(filtered.data())
        .zip(mask.data())
        .map(|((&v, &f), &m)| v + m * (f - v))
        .collect();
    Plane::new(image.width(), image.height(), data)
}

/// The soft mask (0–1) of `regions` on a `width × height` stimulus: the
/// target's feathered mask, the distractors' (their maximum where they
/// overlap), or one minus the target's.
#[must_use]
pub fn region_weights(
    width: usize,
    height: usize,
    target: &SoftMask,
    distractors: &[SoftMask],
    regions: Regions,
) -> Plane {
    let mut weights = vec![0.0_f32; width * height];
    let mut raise = |mask: &SoftMask| {
        mask.for_each(|x, y, v| {
            let w = &mut weights[y * width + x];
            *w = w.max(v);
        });
    };
    match regions {
        Regions::Target | Regions::OutsideTarget => raise(target),
        Regions::Distractors => distractors.iter().for_each(raise),
    }
    if regions == Regions::OutsideTarget {
        weights.iter_mut().for_each(|w| *w = 1.0 - *w);
    }
    Plane::new(width, height, weights)
}

/// A strength found by [`match_strength`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Matched {
    /// The parameter's value found.
    pub value: f64,
    /// The contrast measured at it, nepers.
    pub contrast: f64,
    /// How many strengths were measured.
    pub evaluations: usize,
}

/// Why no strength was found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Unmatched {
    /// The wanted contrast lies outside the contrasts at the range's ends
    /// (by more than the tolerance).
    OutOfReach {
        /// The contrast with the filter off (strength 0), nepers.
        at_zero: f64,
        /// The contrast at the largest strength, nepers.
        at_max: f64,
    },
    /// Bisection ended without coming within the tolerance (the measured
    /// contrast is not monotone, or jumps, between the ends).
    NotConverged {
        /// The strength whose contrast came closest.
        best_value: f64,
        /// Its contrast, nepers.
        best_contrast: f64,
    },
}

/// Finds the strength in `(0, max]` whose `contrast_at(strength)` is
/// within `tolerance` of `wanted`.
///
/// The contrasts at 0 (the filter off) and at `max` are measured first;
/// `wanted` must lie between them (within `tolerance`), whichever is the
/// larger, so the search works for a filter that lowers the contrast as
/// it grows (a blur) and one that raises it (an unsharp mask). Then the
/// bracket is halved, keeping the half whose ends lie on either side of
/// `wanted`, for at most [`MAX_BISECTION_STEPS`] steps. Monotonicity is
/// not assumed for termination: the search always ends, and reports the
/// closest strength it saw when no step came within `tolerance`.
///
/// # Errors
/// `Err(e)` if `contrast_at` fails; `Ok(Err(_))` when no strength was found.
pub fn match_strength<E>(
    max: f64,
    wanted: f64,
    tolerance: f64,
    mut contrast_at: impl FnMut(f64) -> Result<f64, E>,
) -> Result<Result<Matched, Unmatched>, E> {
    let at_zero = contrast_at(0.0)?;
    let at_max = contrast_at(max)?;
    if (at_max - wanted).abs() <= tolerance {
        return Ok(Ok(Matched {
            value: max,
            contrast: at_max,
            evaluations: 2,
        }));
    }
    let (low, high) = (at_zero.min(at_max), at_zero.max(at_max));
    if !(wanted >= low - tolerance && wanted <= high + tolerance) {
        return Ok(Err(Unmatched::OutOfReach { at_zero, at_max }));
    }
    // Invariant: the wanted contrast lies between the contrasts at `lo`
    // and `hi` (`below_at_lo` says on which side `lo` is).
    let below_at_lo = at_zero < wanted;
    let (mut lo, mut hi) = (0.0_f64, max);
    let (mut best_value, mut best_contrast) = (max, at_max);
    for step in 0..MAX_BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        let c = contrast_at(mid)?;
        if (c - wanted).abs() < (best_contrast - wanted).abs() {
            (best_value, best_contrast) = (mid, c);
        }
        if (c - wanted).abs() <= tolerance {
            return Ok(Ok(Matched {
                value: mid,
                contrast: c,
                evaluations: step + 3,
            }));
        }
        if (c < wanted) == below_at_lo {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(Err(Unmatched::NotConverged {
        best_value,
        best_contrast,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stimuli::region::{rasterize_polygon, rectangle_polygon};

    /// Φ, the standard normal distribution function.
    fn phi(x: f64) -> f64 {
        0.5 * statrs::function::erf::erfc(-x / std::f64::consts::SQRT_2)
    }

    fn step(w: usize, h: usize) -> Plane {
        Plane::from_fn(w, h, |x, _| if x < w / 2 { 50.0 } else { 150.0 })
    }

    #[test]
    fn a_blurred_step_edge_follows_the_normal_distribution_function() {
        let (w, h, sigma) = (128, 4, 3.0);
        let blurred = gaussian_blurred(&step(w, h), sigma);
        for x in 40..88 {
            // The edge lies between pixels 63 and 64.
            let d = x as f64 + 0.5 - 64.0;
            let expected = 50.0 + 100.0 * phi(d / sigma);
            let got = f64::from(blurred.get(x, 2));
            // The sampled kernel on a sampled step is a midpoint sum of
            // the continuous integral: within 0.2 % of the step for σ = 3
            // (tests/stimuli_conditions.rs checks the blur to 1e-3 against
            // scipy's sampled one).
            assert!((got - expected).abs() < 0.2, "x {x}: {got} vs {expected}");
        }
    }

    #[test]
    fn the_unsharp_overshoot_is_the_amount_times_the_blurs_deviation() {
        let (w, h, radius) = (128, 4, 2.0);
        let image = step(w, h);
        let blurred = gaussian_blurred(&image, radius);
        for amount in [0.5, 1.0, 2.5] {
            let sharp = unsharp_masked(&image, &blurred, amount, 0.0);
            // First pixel past the edge: the blur falls short of 150 by
            // 100 · Φ(−0.5 / r); the mask overshoots by `amount` times that.
            let deviation = 150.0 - f64::from(blurred.get(64, 0));
            let closed_form = 100.0 * phi(-0.5 / radius);
            assert!((deviation - closed_form).abs() < 0.2, "{deviation}");
            let overshoot = f64::from(sharp.get(64, 0)) - 150.0;
            assert!((overshoot - amount * deviation).abs() < 1e-3);
            assert!((f64::from(sharp.get(63, 0)) - 50.0 + amount * deviation).abs() < 1e-3);
            // Far from the edge nothing changes.
            assert_eq!(sharp.get(10, 0), 50.0);
        }
    }

    #[test]
    fn the_threshold_leaves_small_differences_alone() {
        let image = step(64, 2);
        let blurred = gaussian_blurred(&image, 1.0);
        let detail_at = |x| (image.get(x, 0) - blurred.get(x, 0)).abs();
        let threshold = f64::from(detail_at(30)) + 0.01;
        let sharp = unsharp_masked(&image, &blurred, 1.0, threshold);
        assert_eq!(sharp.get(30, 0), image.get(30, 0));
        assert!(detail_at(32) > threshold as f32);
        assert_ne!(sharp.get(32, 0), image.get(32, 0));
    }

    #[test]
    fn region_weights_follow_the_regions_masks() {
        let (w, h) = (64, 32);
        let target = rasterize_polygon(&rectangle_polygon(4.0, 4.0, 10.0, 10.0), w, h);
        let d = rasterize_polygon(&rectangle_polygon(40.0, 4.0, 10.0, 10.0), w, h);
        let ds = std::slice::from_ref(&d);
        let t = region_weights(w, h, &target, ds, Regions::Target);
        let o = region_weights(w, h, &target, ds, Regions::OutsideTarget);
        let k = region_weights(w, h, &target, ds, Regions::Distractors);
        assert_eq!((t.get(8, 8), t.get(44, 8), t.get(30, 25)), (1.0, 0.0, 0.0));
        assert_eq!((o.get(8, 8), o.get(44, 8), o.get(30, 25)), (0.0, 1.0, 1.0));
        assert_eq!((k.get(8, 8), k.get(44, 8), k.get(30, 25)), (0.0, 1.0, 0.0));
    }

    #[test]
    fn bisection_finds_a_decreasing_and_an_increasing_strength() {
        let falling = |s: f64| Ok::<_, ()>(-0.1 * s);
        let m = match_strength(64.0, -2.0, 0.005, falling).unwrap().unwrap();
        assert!((m.contrast + 2.0).abs() <= 0.005 && (m.value - 20.0).abs() < 0.05);
        let rising = |s: f64| Ok::<_, ()>((1.0 + s).ln());
        let m = match_strength(20.0, 1.0, 0.005, rising).unwrap().unwrap();
        assert!((m.value - (1.0_f64.exp() - 1.0)).abs() < 0.02, "{m:?}");
        assert!(m.evaluations < 20);
    }

    #[test]
    fn unreachable_and_jumping_contrasts_are_reported_not_looped_on() {
        let falling = |s: f64| Ok::<_, ()>(-0.1 * s);
        assert_eq!(
            match_strength(64.0, 15.0, 0.005, falling).unwrap(),
            Err(Unmatched::OutOfReach {
                at_zero: 0.0,
                at_max: -6.4
            })
        );
        // A step: the contrast jumps over the wanted value.
        let mut calls = 0;
        let jump = |s: f64| {
            calls += 1;
            Ok::<_, ()>(if s < 10.0 { 0.0 } else { -1.0 })
        };
        let result = match_strength(64.0, -0.5, 0.005, jump).unwrap();
        assert!(matches!(result, Err(Unmatched::NotConverged { .. })));
        assert!(calls <= MAX_BISECTION_STEPS + 2);
        let failing = |_: f64| Err::<f64, &str>("no");
        assert_eq!(match_strength(1.0, 0.0, 0.1, failing), Err("no"));
    }
}
