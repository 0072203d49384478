//! Power-map emphasis: increasing or decreasing texture variation
//! (Su 2005, chapter 3, Figure 3-1).
//!
//! For every oriented band `p` of a steerable pyramid:
//!
//! ```text
//! plow  = G(|p|, σ_low)                 power map (σ_low in band pixels)
//! plog  = ln(max(plow, floor))
//! phigh = plog − G(plog, σ_high / 2^k)  texture variation (σ_high at level 0)
//! kh    = c · max(phigh)
//! phigh = kh·phigh / (kh + |phigh|)     soft clamp of isolated extremes
//! pnew  = p · exp(ks(x, y) · phigh)
//! ```
//!
//! then the pyramid is reconstructed. The residual bands are left as they
//! are. Everything up to the clamp is independent of `ks`, so
//! [`PowerMapAnalysis`] computes it once and [`PowerMapAnalysis::synthesize`]
//! applies any number of `ks` maps to it (a layout's four modified search
//! conditions share one analysis).
//!
//! The thesis writes the clamp as `kh·x/(kh + x)`, which has a pole at
//! `x = −kh` and flips sign below it; real images reach it, so the
//! symmetric form [`soft_clamp`] is used. The floor keeps `ln` finite where
//! a band is flat.
//!
//! ```
//! use texsearch::texture::{quantize_u8, EmphasisParams, Plane, PowerMapAnalysis};
//! let image = Plane::from_fn(96, 64, |x, y| (((x / 4 + y / 4) % 2) * 100 + 50) as f32);
//! let analysis = PowerMapAnalysis::new(&image, &EmphasisParams::default())?;
//! let sharper = analysis.synthesize(&Plane::filled(96, 64, 2.0))?;
//! let out = quantize_u8(&sharper);
//! assert_eq!(out.pixels.len(), 96 * 64);
//! # Ok::<(), texsearch::texture::TextureError>(())
//! ```

use super::blur::GaussianBlur;
use super::fastmath;
use super::pyramid::{SteerablePyramid, ORIENTATIONS};
use super::{Plane, TextureError};
use crate::range::InRange;

/// σ of the power-map low-pass, in band pixels (thesis §3.1: "σ = 5 pixels
/// worked consistently well").
pub const SIGMA_LOW_PX: f32 = 5.0;
/// σ of the log-power high-pass at the finest level, in pixels; halved at
/// each coarser level so it is constant in image space (thesis §3.3).
pub const SIGMA_HIGH_PX: f32 = 60.0;
/// Clamp factor `c` of `kh = c · max(phigh)` (thesis §3.3.1).
pub const CLAMP: f32 = 0.5;
/// Floor of the power map relative to the band's mean power, so that flat
/// regions give a finite logarithm.
pub const POWER_FLOOR_REL: f32 = 1e-3;

/// The `ks` a user may ask for: exp(8 · kh) already scales band amplitudes
/// by orders of magnitude; the thesis uses |ks| ≤ 2.
pub const KS_RANGE: InRange<f32> = InRange::from_to(-8.0, 8.0, "ks");
/// σ of either filter, pixels (0 turns the filter off).
pub const SIGMA_PX_RANGE: InRange<f32> = InRange::at_least(0.0, "a σ in pixels");
/// The clamp factor `c`.
pub const CLAMP_RANGE: InRange<f32> = InRange::above(0.0, "a clamp factor");

/// Parameters of the power-map pipeline.
#[derive(Debug, Clone, PartialEq)]
pub struct EmphasisParams {
    /// σ of the power-map low-pass, in band pixels.
    pub sigma_low_px: f32,
    /// σ of the log-power high-pass at the finest level, in pixels.
    pub sigma_high_px: f32,
    /// Clamp factor `c`.
    pub clamp: f32,
    /// Pyramid height; `None` for the largest the image allows.
    pub height: Option<usize>,
    /// Power-map floor as a fraction of each band's mean power.
    pub power_floor_rel: f32,
}

impl Default for EmphasisParams {
    fn default() -> Self {
        EmphasisParams {
            sigma_low_px: SIGMA_LOW_PX,
            sigma_high_px: SIGMA_HIGH_PX,
            clamp: CLAMP,
            height: None,
            power_floor_rel: POWER_FLOOR_REL,
        }
    }
}

impl EmphasisParams {
    /// Checks every parameter is finite and in range.
    ///
    /// # Errors
    /// [`TextureError::InvalidParameter`] naming the first bad parameter.
    pub fn validate(&self) -> Result<(), TextureError> {
        let check = |name: &'static str, value: f32, ok: bool, expected: &'static str| {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(TextureError::InvalidParameter {
                    name,
                    value: f64::from(value),
                    expected,
                })
            }
        };
        check(
            "sigma_low_px",
            self.sigma_low_px,
            SIGMA_PX_RANGE.contains(self.sigma_low_px),
            "a finite σ ≥ 0",
        )?;
        check(
            "sigma_high_px",
            self.sigma_high_px,
            SIGMA_PX_RANGE.contains(self.sigma_high_px),
            "a finite σ ≥ 0",
        )?;
        check(
            "clamp",
            self.clamp,
            CLAMP_RANGE.contains(self.clamp),
            "a finite factor > 0",
        )?;
        check(
            "power_floor_rel",
            self.power_floor_rel,
            self.power_floor_rel > 0.0,
            "a finite fraction > 0",
        )?;
        if self.height == Some(0) {
            return Err(TextureError::InvalidParameter {
                name: "height",
                value: 0.0,
                expected: "at least 1 level",
            });
        }
        Ok(())
    }
}

/// The symmetric soft clamp `kh·x / (kh + |x|)`: odd, increasing, and
/// bounded by `±kh`; close to `x` for `|x| ≪ kh`.
#[must_use]
pub fn soft_clamp(x: f32, kh: f32) -> f32 {
    kh * x / (kh + x.abs())
}

/// The log power map of a band: `ln(max(G(|band|, σ_low), floor))`, where
/// `floor` is `floor_rel` times the band's mean power (and at least the
/// smallest normal `f32`, so an all-zero band is defined too).
#[must_use]
pub fn log_power_map(band: &Plane, sigma_low_px: f32, floor_rel: f32) -> Plane {
    let (w, h) = band.size();
    log_power_map_with(band, &GaussianBlur::new(w, h, sigma_low_px), floor_rel)
}

fn log_power_map_with(band: &Plane, low_pass: &GaussianBlur, floor_rel: f32) -> Plane {
    let mut power = low_pass.apply_to_magnitude(band);
    let floor = ((floor_rel as f64 * power.mean()) as f32).max(f32::MIN_POSITIVE);
    fastmath::ln_with_floor(power.data_mut(), floor);
    power
}

/// The clamped high-pass of a log power map: `plog − G(plog, σ)`, soft
/// clamped at `clamp · max`. A map with no positive value (a flat band)
/// gives zeros: there is no texture variation to change.
#[must_use]
pub fn clamped_high_pass(log_power: &Plane, sigma_px: f32, clamp: f32) -> Plane {
    let (w, h) = log_power.size();
    clamped_high_pass_with(log_power, &GaussianBlur::new(w, h, sigma_px), clamp)
}

fn clamped_high_pass_with(log_power: &Plane, smoothing: &GaussianBlur, clamp: f32) -> Plane {
    let mut high = smoothing.apply(log_power);
    for (v, &p) in high.data_mut().iter_mut().zip(log_power.data()) {
        *v = p - *v;
    }
    let kh = clamp * fastmath::max(high.data());
    if kh > 0.0 {
        fastmath::soft_clamp_all(high.data_mut(), kh);
    } else {
        high.data_mut().fill(0.0);
    }
    high
}

/// Halves a plane to `size` by averaging 2×2 blocks (the last row or column
/// of an odd-sized plane averages what there is).
#[must_use]
pub fn downsample_area(plane: &Plane, size: (usize, usize)) -> Plane {
    let (w, h) = plane.size();
    let (cw, ch) = size;
    let data = plane.data();
    let mut out = Vec::with_capacity(cw * ch);
    for y in 0..ch {
        let top = &data[(2 * y) * w..(2 * y + 1) * w];
        let bottom = if 2 * y + 1 < h {
            &data[(2 * y + 1) * w..(2 * y + 2) * w]
        } else {
            top
        };
        for x in 0..cw {
            let (x0, x1) = (2 * x, (2 * x + 1).min(w - 1));
            out.push(0.25 * (top[x0] + top[x1] + bottom[x0] + bottom[x1]));
        }
    }
    Plane::new(cw, ch, out)
}

/// The `ks`-independent part of the pipeline for one image: its pyramid and
/// the clamped high-pass map of every oriented band.
pub struct PowerMapAnalysis {
    pyramid: SteerablePyramid,
    /// `high_pass[level * ORIENTATIONS + orientation]`.
    high_pass: Vec<Plane>,
}

impl PowerMapAnalysis {
    /// Analyses `image` (grey levels) with `params`.
    ///
    /// # Errors
    /// Invalid parameters, or an image too small for the pyramid height.
    pub fn new(image: &Plane, params: &EmphasisParams) -> Result<PowerMapAnalysis, TextureError> {
        Ok(PowerMapAnalysis::with_log_power(image, params, 0)?.0)
    }

    /// As [`new`](Self::new), also returning the log power maps
    /// ([`log_power_map`]) of the `levels` finest levels, by level and
    /// orientation: the analysis computes them anyway, and measuring texture
    /// contrast needs them.
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn with_log_power(
        image: &Plane,
        params: &EmphasisParams,
        levels: usize,
    ) -> Result<(PowerMapAnalysis, Vec<Vec<Plane>>), TextureError> {
        params.validate()?;
        let pyramid = SteerablePyramid::build(image, params.height)?;
        let mut high_pass = Vec::with_capacity(pyramid.levels() * ORIENTATIONS);
        let mut kept = Vec::with_capacity(levels.min(pyramid.levels()));
        for level in 0..pyramid.levels() {
            let (w, h) = pyramid.band_size(level);
            let low_pass = GaussianBlur::new(w, h, params.sigma_low_px);
            let sigma_high_px = params.sigma_high_px / (1u32 << level) as f32;
            let smoothing = GaussianBlur::new(w, h, sigma_high_px);
            let mut maps = Vec::new();
            for orientation in 0..ORIENTATIONS {
                let band = pyramid.band(level, orientation);
                let log_power = log_power_map_with(band, &low_pass, params.power_floor_rel);
                high_pass.push(clamped_high_pass_with(&log_power, &smoothing, params.clamp));
                if level < levels {
                    maps.push(log_power);
                }
            }
            if level < levels {
                kept.push(maps);
            }
        }
        Ok((PowerMapAnalysis { pyramid, high_pass }, kept))
    }

    /// The image's pyramid.
    #[must_use]
    pub fn pyramid(&self) -> &SteerablePyramid {
        &self.pyramid
    }

    /// The clamped high-pass map of the band at `(level, orientation)`.
    #[must_use]
    pub fn high_pass(&self, level: usize, orientation: usize) -> &Plane {
        &self.high_pass[level * ORIENTATIONS + orientation]
    }

    /// The image with every band scaled by `exp(ks · phigh)`, where `ks` is a
    /// per-pixel map of the image's size, resampled to each level by 2×2
    /// area averaging. Values are not rounded or clipped.
    ///
    /// # Errors
    /// A `ks` map of another size, or with a non-finite value.
    pub fn synthesize(&self, ks: &Plane) -> Result<Plane, TextureError> {
        let expected = self.pyramid.band_size(0);
        if ks.size() != expected {
            return Err(TextureError::SizeMismatch {
                what: "ks map",
                expected,
                found: ks.size(),
            });
        }
        if !fastmath::all_finite(ks.data()) {
            let bad = ks
                .data()
                .iter()
                .copied()
                .find(|v| !v.is_finite())
                .unwrap_or(f32::NAN);
            return Err(TextureError::InvalidParameter {
                name: "ks",
                value: f64::from(bad),
                expected: "finite values",
            });
        }
        // Level 0 is `ks` itself; the coarser levels are made from it.
        let mut coarser: Vec<Plane> = Vec::with_capacity(self.pyramid.levels());
        for level in 1..self.pyramid.levels() {
            let finer = coarser.last().unwrap_or(ks);
            let next = downsample_area(finer, self.pyramid.band_size(level));
            coarser.push(next);
        }
        let ks_at = |level: usize| if level == 0 { ks } else { &coarser[level - 1] };
        Ok(self
            .pyramid
            .reconstruct_with(|level, orientation, range, out| {
                fastmath::scale_band(
                    out,
                    &self.pyramid.band(level, orientation).data()[range.clone()],
                    &self.high_pass(level, orientation).data()[range.clone()],
                    &ks_at(level).data()[range],
                );
            }))
    }
}

/// An image rounded and clipped to 8 bits.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Quantized {
    /// Row-major grey levels.
    pub pixels: Vec<u8>,
    /// How many pixels lay outside 0–255 (or were not finite) and were clipped.
    pub clipped: usize,
}

/// Rounds `image` to the nearest grey level and clips to 0–255, counting the
/// clipped pixels. A non-finite value becomes 0 and counts as clipped.
#[must_use]
pub fn quantize_u8(image: &Plane) -> Quantized {
    let mut pixels = vec![0u8; image.data().len()];
    let clipped = fastmath::quantize(image.data(), &mut pixels);
    Quantized { pixels, clipped }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn soft_clamp_is_odd_monotone_and_bounded() {
        let kh = 0.7;
        let xs: Vec<f32> = (-2000..=2000).map(|i| i as f32 * 0.01).collect();
        for &x in &xs {
            let y = soft_clamp(x, kh);
            assert_eq!(soft_clamp(-x, kh), -y);
            assert!(y.abs() < kh);
            assert!(y.is_finite());
        }
        for pair in xs.windows(2) {
            assert!(soft_clamp(pair[1], kh) > soft_clamp(pair[0], kh));
        }
        // The thesis's kh·x/(kh + x) blows up at x = −kh; this does not.
        assert!((soft_clamp(-kh, kh) + kh / 2.0).abs() < 1e-6);
    }

    #[test]
    fn quantize_rounds_clips_and_counts() {
        let plane = Plane::new(5, 1, vec![-3.0, 0.4, 127.5, 255.4, 300.0]);
        let q = quantize_u8(&plane);
        assert_eq!(q.pixels, vec![0, 0, 128, 255, 255]);
        assert_eq!(q.clipped, 2);
        let q = quantize_u8(&Plane::new(2, 1, vec![f32::NAN, f32::INFINITY]));
        assert_eq!(q.clipped, 2);
    }

    #[test]
    fn area_downsampling_averages_blocks_and_odd_edges() {
        let plane = Plane::new(3, 2, vec![0.0, 2.0, 5.0, 4.0, 6.0, 7.0]);
        let small = downsample_area(&plane, (2, 1));
        assert_eq!(small.data(), &[3.0, 6.0]);
    }

    #[test]
    fn flat_bands_have_no_texture_variation() {
        let log_power = log_power_map(&Plane::filled(32, 32, 0.0), 5.0, 1e-3);
        assert!(log_power.data().iter().all(|v| v.is_finite()));
        let high = clamped_high_pass(&log_power, 60.0, 0.5);
        assert!(high.data().iter().all(|&v| v == 0.0));
    }

    #[test]
    fn invalid_parameters_are_named() {
        let params = EmphasisParams {
            sigma_low_px: -1.0,
            ..EmphasisParams::default()
        };
        let err = params.validate().unwrap_err().to_string();
        assert!(err.contains("sigma_low_px"), "{err}");
        let params = EmphasisParams {
            clamp: f32::NAN,
            ..EmphasisParams::default()
        };
        assert!(params.validate().unwrap_err().to_string().contains("clamp"));
    }
}
