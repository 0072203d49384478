//! Resampling a plane to another size.
//!
//! Separable convolution resampling as Pillow's `Image.resize` does it:
//! the filter is stretched by the scale factor when shrinking (so a
//! 4000-pixel photograph shrunk to 1024 is low-passed, not aliased), the
//! weights are renormalised at the borders, and samples are not clipped,
//! so grey levels 0–255 (or a mask's 0–1) go in and come out as they are.
//! The work is done by `fast_image_resize`, a SIMD port of Pillow's
//! resampler, on `f32` samples.

use fast_image_resize::{images::Image, FilterType, PixelType, ResizeAlg, ResizeOptions, Resizer};

use super::Plane;

/// The resampling filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Resampling {
    /// Lanczos, 3 lobes: sharp, for photographs.
    Lanczos3,
    /// Triangle (bilinear): no ringing, for masks.
    Bilinear,
}

/// `image` resampled to `width × height` with `filter`. Values are not
/// clipped (Lanczos may overshoot a little at sharp edges).
///
/// # Panics
/// If either size is zero or does not fit in `u32`.
#[must_use]
pub fn resample(image: &Plane, width: usize, height: usize, filter: Resampling) -> Plane {
    assert!(width > 0 && height > 0 && image.width() > 0 && image.height() > 0);
    if image.size() == (width, height) {
        return image.clone();
    }
    let dims = |w: usize, h: usize| {
        (
            u32::try_from(w).expect("width fits u32"),
            u32::try_from(h).expect("height fits u32"),
        )
    };
    let (sw, sh) = dims(image.width(), image.height());
    let (dw, dh) = dims(width, height);
    let src = fast_image_resize::images::ImageRef::new(
        sw,
        sh,
        bytemuck::cast_slice(image.data()),
        PixelType::F32,
    )
    .expect("an f32 slice is aligned and of the plane's size");
    let mut out = vec![0.0_f32; width * height];
    {
        let mut dst =
            Image::from_slice_u8(dw, dh, bytemuck::cast_slice_mut(&mut out), PixelType::F32)
                .expect("an f32 buffer is aligned and of the size asked for");
        let filter = match filter {
            Resampling::Lanczos3 => FilterType::Lanczos3,
            Resampling::Bilinear => FilterType::Bilinear,
        };
        let options = ResizeOptions::new().resize_alg(ResizeAlg::Convolution(filter));
        Resizer::new()
            .resize(&src, &mut dst, &options)
            .expect("source and destination are both F32");
    }
    Plane::new(width, height, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grey_levels_are_kept_not_clamped_to_unit_range() {
        let image = Plane::filled(40, 30, 200.0);
        for filter in [Resampling::Lanczos3, Resampling::Bilinear] {
            for (w, h) in [(17, 13), (100, 70)] {
                let out = resample(&image, w, h, filter);
                assert_eq!(out.size(), (w, h));
                assert!(
                    out.data().iter().all(|&v| (v - 200.0).abs() < 1e-3),
                    "{filter:?} {w}×{h}"
                );
            }
        }
    }

    #[test]
    fn shrinking_averages_a_fine_pattern_away() {
        // A one-pixel checkerboard shrunk 4× is its mean, not an alias.
        let image = Plane::from_fn(64, 64, |x, y| if (x + y) % 2 == 0 { 0.0 } else { 255.0 });
        let out = resample(&image, 16, 16, Resampling::Lanczos3);
        let worst = out
            .data()
            .iter()
            .map(|v| (v - 127.5).abs())
            .fold(0.0, f32::max);
        assert!(worst < 2.0, "{worst}");
    }

    #[test]
    fn a_ramp_stays_a_ramp() {
        let image = Plane::from_fn(50, 10, |x, _| x as f32 * 4.0);
        let out = resample(&image, 100, 20, Resampling::Bilinear);
        // Output pixel centre i maps to input (i + 0.5) / 2 − 0.5.
        for i in 10..90 {
            let expected = ((i as f32 + 0.5) / 2.0 - 0.5) * 4.0;
            assert!((out.get(i, 10) - expected).abs() < 1e-3, "{i}");
        }
    }
}
