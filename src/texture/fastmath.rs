//! `exp` and `ln` for the per-coefficient loops of the pipeline.
//!
//! The standard library's `f32::exp` and `f32::ln` call libm one value at a
//! time; these are branch-free polynomial versions the compiler vectorises,
//! accurate to a few units in the last place of `f32` over the ranges the
//! pipeline uses (checked against `f64` in the tests below). The loops over
//! whole planes are compiled for AVX2 too and picked at run time.

use std::f32::consts::{LN_2, LOG2_E};

use multiversion::multiversion;

/// Adding and subtracting this rounds an `f32` of magnitude < 2²² to the
/// nearest integer (ties to even).
const ROUNDING_MAGIC: f32 = 12_582_912.0; // 1.5 · 2^23

/// `e^x`, clamped to the normal range of `f32` (`x` in −87..88); relative
/// error below 3·10⁻⁷. `exp(0.0)` is exactly 1.
#[must_use]
#[inline(always)]
pub(crate) fn exp(x: f32) -> f32 {
    // min/max rather than clamp, and integer work on the bits rather than
    // a saturating `as i32`, so the loops around this vectorise.
    #[allow(clippy::manual_clamp)] // clamp does not vectorise
    let x = x.max(-87.0).min(88.0);
    let shifted = x * LOG2_E + ROUNDING_MAGIC;
    let n = shifted - ROUNDING_MAGIC;
    // The low mantissa bits of `shifted` hold n as a two's-complement integer.
    let n_int = shifted.to_bits().wrapping_sub(ROUNDING_MAGIC.to_bits()) as i32;
    // ln 2 split in two so that r = x − n·ln 2 keeps its precision.
    let r = (x - n * 0.693_145_75) - n * 1.428_606_8e-6;
    // Taylor series of e^r to r⁶, |r| ≤ ln(2)/2: truncation error < 1.2·10⁻⁷.
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    let scale = f32::from_bits((n_int.wrapping_add(127) as u32) << 23);
    p * scale
}

/// `ln(x)` for positive normal `x`; absolute error below 2·10⁻⁷ · max(1, |ln x|).
#[must_use]
#[inline(always)]
pub(crate) fn ln(x: f32) -> f32 {
    let bits = x.to_bits();
    // x = m · 2^e with m in [√½, √2).
    let offset = bits.wrapping_sub(0x3F35_04F3); // bits of √½
    let e = (offset as i32) >> 23;
    let m = f32::from_bits(bits.wrapping_sub((e as u32) << 23));
    // ln m = 2 atanh(s), s = (m − 1)/(m + 1), |s| ≤ 0.1716.
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let series =
        2.0 * s * (1.0 + s2 * (1.0 / 3.0 + s2 * (0.2 + s2 * (1.0 / 7.0 + s2 * (1.0 / 9.0)))));
    e as f32 * LN_2 + series
}

/// Values per block of [`scale_band`]'s test for `ks = 0`.
const BLOCK: usize = 16;

/// `out[i] = band[i] · e^(ks[i] · high[i])`: a band scaled by its power map.
/// Blocks where `ks` is 0 throughout are copied (`e^0` is exactly 1 here,
/// so the result is the same): in the Blurry conditions that is most of
/// the image.
#[multiversion(targets("x86_64+avx2+fma"))]
pub(crate) fn scale_band(out: &mut [f32], band: &[f32], high: &[f32], ks: &[f32]) {
    let whole = out.len() - out.len() % BLOCK;
    let (out, out_rest) = out.split_at_mut(whole);
    let (band, band_rest) = band.split_at(whole);
    let (high, high_rest) = high.split_at(whole);
    let (ks, ks_rest) = ks.split_at(whole);
    let blocks = out
        .chunks_exact_mut(BLOCK)
        .zip(band.chunks_exact(BLOCK))
        .zip(high.chunks_exact(BLOCK))
        .zip(ks.chunks_exact(BLOCK));
    // Fixed-size blocks, so that the test, the copy and the loop are each
    // a few vector instructions rather than a loop and a memcpy call.
    for (((o, p), h), k) in blocks {
        let o: &mut [f32; BLOCK] = o.try_into().expect("blocks of BLOCK");
        let p: &[f32; BLOCK] = p.try_into().expect("blocks of BLOCK");
        let h: &[f32; BLOCK] = h.try_into().expect("blocks of BLOCK");
        let k: &[f32; BLOCK] = k.try_into().expect("blocks of BLOCK");
        scale_block(o, p, h, k);
    }
    scale_block(out_rest, band_rest, high_rest, ks_rest);
}

/// [`scale_band`] of one block.
#[inline(always)]
fn scale_block(out: &mut [f32], band: &[f32], high: &[f32], ks: &[f32]) {
    // Whether every ks is ±0, without a branch per value.
    if ks.iter().fold(0u32, |any, k| any | (k.to_bits() << 1)) == 0 {
        out.copy_from_slice(band);
    } else {
        for (((o, &p), &h), &k) in out.iter_mut().zip(band).zip(high).zip(ks) {
            *o = p * exp(k * h);
        }
    }
}

/// 2²³: the `f32` whose mantissa's last bit is worth 1.
const MANTISSA_UNIT: f32 = 8_388_608.0;

/// Rounds each value to the nearest integer (halves away from zero),
/// clipped to 0–255 (NaN to 0), into `pixels`; returns how many were
/// outside 0–255 or NaN.
#[multiversion(targets("x86_64+avx2+fma"))]
pub(crate) fn quantize(values: &[f32], pixels: &mut [u8]) -> usize {
    let mut clipped = 0;
    for (p, &v) in pixels.iter_mut().zip(values) {
        let r = v.round();
        // A NaN fails both comparisons, so it counts as clipped.
        #[allow(clippy::manual_range_contains)] // contains() is not vectorised
        let inside = r >= 0.0 && r <= 255.0;
        clipped += usize::from(!inside);
        // `max` maps NaN to 0 (clamp would keep it). The value is then a
        // whole number in 0–255, and adding 2²³ puts it in the low mantissa
        // bits exactly: a conversion that stays in vector registers (an
        // `as` cast saturates, which is done one value at a time).
        #[allow(clippy::manual_clamp)]
        let clipped_value = r.max(0.0).min(255.0);
        *p = (clipped_value + MANTISSA_UNIT).to_bits() as u8;
    }
    clipped
}

/// Accumulators of [`max`] and [`sum_f64`], so that their loops vectorise
/// instead of waiting on one running value.
const ACCUMULATORS: usize = 16;

/// The largest value, NaNs ignored (`−∞` for none). The same value as a
/// running `f32::max`, taken in another order (max is associative).
#[multiversion(targets("x86_64+avx2+fma"))]
pub(crate) fn max(values: &[f32]) -> f32 {
    let mut lanes = [f32::NEG_INFINITY; ACCUMULATORS];
    let chunks = values.chunks_exact(ACCUMULATORS);
    let rest = chunks.remainder();
    for chunk in chunks {
        for (m, &v) in lanes.iter_mut().zip(chunk) {
            *m = m.max(v);
        }
    }
    for (m, &v) in lanes.iter_mut().zip(rest) {
        *m = m.max(v);
    }
    lanes.into_iter().fold(f32::NEG_INFINITY, f32::max)
}

/// The sum of `values` in `f64`, accumulated in several lanes (so the
/// rounding differs from a running sum's by a few units in the last
/// place of `f64`).
#[multiversion(targets("x86_64+avx2+fma"))]
pub(crate) fn sum_f64(values: &[f32]) -> f64 {
    let mut lanes = [0.0f64; ACCUMULATORS];
    let chunks = values.chunks_exact(ACCUMULATORS);
    let rest = chunks.remainder();
    for chunk in chunks {
        for (s, &v) in lanes.iter_mut().zip(chunk) {
            *s += f64::from(v);
        }
    }
    for (s, &v) in lanes.iter_mut().zip(rest) {
        *s += f64::from(v);
    }
    lanes.into_iter().sum()
}

/// Whether no value is infinite or NaN (those have every exponent bit
/// set), tested without a branch per value.
#[multiversion(targets("x86_64+avx2+fma"))]
pub(crate) fn all_finite(values: &[f32]) -> bool {
    const EXPONENT: u32 = 0x7f80_0000;
    let non_finite = values.iter().fold(0u32, |any, v| {
        any | u32::from(v.to_bits() & EXPONENT == EXPONENT)
    });
    non_finite == 0
}

/// `values[i] = ln(max(values[i], floor))`.
#[multiversion(targets("x86_64+avx2+fma"))]
pub(crate) fn ln_with_floor(values: &mut [f32], floor: f32) {
    for v in values {
        *v = ln(v.max(floor));
    }
}

/// `values[i] = kh·values[i] / (kh + |values[i]|)` (the pipeline's soft clamp).
#[multiversion(targets("x86_64+avx2+fma"))]
pub(crate) fn soft_clamp_all(values: &mut [f32], kh: f32) {
    for v in values {
        *v = kh * *v / (kh + v.abs());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_matches_f64_to_a_few_ulp() {
        assert_eq!(exp(0.0), 1.0);
        let mut worst = 0.0f64;
        for i in -80_000..=80_000 {
            let x = i as f32 * 1e-3;
            let reference = f64::from(x).exp();
            let rel = ((f64::from(exp(x)) - reference) / reference).abs();
            worst = worst.max(rel);
        }
        assert!(worst < 3e-7, "worst relative error {worst}");
        assert!(exp(-1000.0) > 0.0 && exp(1000.0).is_finite());
    }

    #[test]
    fn scaling_copies_where_ks_is_zero_and_exponentiates_elsewhere() {
        let n = 3 * BLOCK + 5;
        let band: Vec<f32> = (0..n).map(|i| i as f32 - 20.0).collect();
        let high: Vec<f32> = (0..n).map(|i| (i as f32 * 0.37).sin()).collect();
        let mut ks = vec![0.0f32; n];
        ks[BLOCK + 3] = 1.5;
        ks[n - 1] = -2.0;
        let mut out = vec![f32::NAN; n];
        scale_band(&mut out, &band, &high, &ks);
        for i in 0..n {
            let expected = band[i] * (ks[i] * high[i]).exp();
            assert!((out[i] - expected).abs() <= 1e-6 * expected.abs(), "{i}");
            if ks[i] == 0.0 {
                assert_eq!(out[i], band[i], "{i}");
            }
        }
    }

    #[test]
    fn a_block_of_negative_zeros_is_copied_too() {
        let band: Vec<f32> = (0..BLOCK).map(|i| i as f32 + 0.5).collect();
        let mut out = vec![f32::NAN; BLOCK];
        scale_band(&mut out, &band, &[3.0; BLOCK], &[-0.0; BLOCK]);
        assert_eq!(out, band);
        // A denormal ks is not zero.
        let mut ks = vec![0.0; BLOCK];
        ks[7] = f32::from_bits(1);
        scale_band(&mut out, &band, &[3.0; BLOCK], &ks);
        assert_eq!(out[7], band[7] * exp(ks[7] * 3.0));
    }

    #[test]
    fn quantizing_agrees_with_round_and_a_saturating_cast() {
        let mut values: Vec<f32> = (-400..=5600).map(|i| i as f32 * 0.05).collect();
        values.extend([
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            -0.0,
            0.5,
            254.5,
            255.5,
        ]);
        values.extend([0.499_999_97, 1e9, -1e9, f32::MAX, f32::MIN_POSITIVE]);
        let mut pixels = vec![0u8; values.len()];
        let clipped = quantize(&values, &mut pixels);
        for (&v, &p) in values.iter().zip(&pixels) {
            let expected = if v.is_nan() {
                0
            } else {
                v.round().clamp(0.0, 255.0) as u8
            };
            assert_eq!(p, expected, "{v}");
        }
        let outside = values
            .iter()
            .filter(|v| v.is_nan() || v.round() < 0.0 || v.round() > 255.0)
            .count();
        assert_eq!(clipped, outside);
    }

    #[test]
    fn finiteness_is_tested_for_every_value() {
        let mut values = vec![1.0f32; 1001];
        assert!(all_finite(&values) && all_finite(&[]));
        values[0] = f32::MAX;
        values[1] = f32::from_bits(1);
        assert!(all_finite(&values));
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            values[1000] = bad;
            assert!(!all_finite(&values), "{bad}");
            values[1000] = 1.0;
        }
    }

    #[test]
    fn max_and_sum_agree_with_running_ones() {
        for n in [0, 1, 15, 16, 17, 1000, 4099] {
            let values: Vec<f32> = (0..n)
                .map(|i| ((i * 7919) % 1013) as f32 * 0.37 - 150.0)
                .collect();
            let running = values.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            assert_eq!(max(&values), running, "{n}");
            let sum: f64 = values.iter().map(|&v| f64::from(v)).sum();
            assert!(
                (sum_f64(&values) - sum).abs() <= 1e-12 * sum.abs().max(1.0),
                "{n}"
            );
        }
        let with_nan = [1.0, f32::NAN, 3.0, -2.0];
        assert_eq!(max(&with_nan), 3.0);
        assert_eq!(max(&[f32::NAN]), f32::NEG_INFINITY);
    }

    #[test]
    fn ln_matches_f64_to_a_few_ulp() {
        let mut worst = 0.0f64;
        let mut x = f32::MIN_POSITIVE;
        while x < 1e30 {
            for step in [1.0f32, 1.37, 2.9, 7.7] {
                let v = x * step;
                let reference = f64::from(v).ln();
                let err = (f64::from(ln(v)) - reference).abs() / reference.abs().max(1.0);
                worst = worst.max(err);
            }
            x *= 1.9;
        }
        assert!(worst < 2e-7, "worst error {worst}");
        assert_eq!(ln(1.0), 0.0);
    }
}
