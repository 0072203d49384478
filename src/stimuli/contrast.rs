//! The target's texture contrast: how much a region stands out in texture.
//!
//! Over the oriented subbands of the [`CONTRAST_LEVELS`] finest pyramid
//! levels, the texture contrast of a region is the mean of its log power
//! map (`ln max(G(|band|, σ_low), floor)`, the pipeline's own `plog`)
//! inside the region minus its mean in a **ring** around it, averaged over
//! those bands. The ring is the set of pixels outside the region whose
//! centres lie more than [`RING_INNER_PX`] and at most [`RING_OUTER_PX`]
//! from its outline: it starts beyond the feathered edge of the ks maps
//! (8 px) and is about as wide as σ_low at the second level. The inside is
//! weighted by the outline's anti-aliased coverage, and both weights are
//! area-averaged down to each band's resolution, as the ks maps are.
//!
//! Coarser levels are left out: their power maps are blurred over more
//! than a 100 px object, so they cannot tell the object from its ring.
//! The unit is nepers of band power: +1 means the region's band power is
//! e ≈ 2.7 times its surroundings'.
//!
//! [`ContrastProbe::measure`] works on a crop around the region (region +
//! ring + a margin for the pyramid's and the blur's support, reflected at
//! the image border), so measuring a 1024×768 image costs a 320×320
//! pyramid; [`FrameMaps`] measures many regions of one image at once.

use crate::texture::{log_power_map, Plane, SteerablePyramid, TextureError, ORIENTATIONS};

/// Inner edge of the ring, pixels from the outline.
pub const RING_INNER_PX: f64 = 8.0;
/// Outer edge of the ring, pixels from the outline.
pub const RING_OUTER_PX: f64 = 24.0;
/// Pyramid levels measured: the finest three (σ_low = 5, 10 and 20 image
/// pixels).
pub const CONTRAST_LEVELS: usize = 3;
/// Windows are aligned to the coarsest level's pixels.
const ALIGN: isize = 1 << CONTRAST_LEVELS;
/// Margin of a crop beyond the ring: three σ_low of the coarsest measured
/// level (3 · 5 · 4 = 60 px) plus the band filters' spread.
const CROP_MARGIN_PX: f64 = 80.0;

/// The weights of a region and its ring on an aligned window of the image.
#[derive(Debug, Clone)]
pub struct ContrastProbe {
    /// Window origin in image pixels (a multiple of [`ALIGN`], may be < 0).
    x0: isize,
    y0: isize,
    /// Window size (multiples of [`ALIGN`]).
    w: usize,
    h: usize,
    /// Per level, the window pixels (at `w >> l × h >> l`) with a non-zero
    /// target or ring weight.
    levels: Vec<Vec<Weight>>,
}

/// One pixel's weights in a probe's window.
#[derive(Debug, Clone, Copy)]
struct Weight {
    i: u32,
    j: u32,
    target: f32,
    ring: f32,
}

impl ContrastProbe {
    /// The probe of the region with outline `polygon` (image pixels); the
    /// window holds the ring plus `margin_px`.
    #[must_use]
    fn with_margin(polygon: &[[f64; 2]], margin_px: f64) -> ContrastProbe {
        let (bx0, by0, bx1, by1) = super::region::bounds(polygon);
        let grow = RING_OUTER_PX + 1.0 + margin_px;
        let down = |v: f64| ((v - grow).floor() as isize).div_euclid(ALIGN) * ALIGN;
        let up = |v: f64| ((v + grow).ceil() as isize + ALIGN - 1).div_euclid(ALIGN) * ALIGN;
        let (x0, y0) = (down(bx0), down(by0));
        let (w, h) = ((up(bx1) - x0) as usize, (up(by1) - y0) as usize);
        // Inside, only whether a pixel is more than half a pixel deep
        // matters (its coverage is then 1), so the field stops at 1 px.
        let field = super::region::distance_field(polygon, x0, y0, w, h, RING_OUTER_PX + 1.0, 1.0);
        let target: Vec<f32> = field.iter().map(|&d| (0.5 - d).clamp(0.0, 1.0)).collect();
        let ring: Vec<f32> = field
            .iter()
            .map(|&d| {
                let d = f64::from(d);
                if d > RING_INNER_PX && d <= RING_OUTER_PX {
                    1.0
                } else {
                    0.0
                }
            })
            .collect();
        let mut dense = vec![(target, ring)];
        for l in 1..CONTRAST_LEVELS {
            let (pw, ph) = (w >> (l - 1), h >> (l - 1));
            let (prev_t, prev_r) = &dense[l - 1];
            let half = |src: &[f32]| {
                let (nw, nh) = (pw / 2, ph / 2);
                let mut out = vec![0.0; nw * nh];
                for y in 0..nh {
                    for x in 0..nw {
                        let at = |dx: usize, dy: usize| src[(2 * y + dy) * pw + 2 * x + dx];
                        out[y * nw + x] = 0.25 * (at(0, 0) + at(1, 0) + at(0, 1) + at(1, 1));
                    }
                }
                out
            };
            let next = (half(prev_t), half(prev_r));
            dense.push(next);
        }
        let levels = dense
            .iter()
            .enumerate()
            .map(|(l, (t, r))| {
                let lw = w >> l;
                t.iter()
                    .zip(r)
                    .enumerate()
                    .filter(|(_, (&t, &r))| t > 0.0 || r > 0.0)
                    .map(|(k, (&target, &ring))| Weight {
                        i: (k % lw) as u32,
                        j: (k / lw) as u32,
                        target,
                        ring,
                    })
                    .collect()
            })
            .collect();
        ContrastProbe {
            x0,
            y0,
            w,
            h,
            levels,
        }
    }

    /// The probe of the region with outline `polygon`, in image pixels.
    #[must_use]
    pub fn new(polygon: &[[f64; 2]]) -> ContrastProbe {
        ContrastProbe::with_margin(polygon, CROP_MARGIN_PX)
    }

    /// The region's texture contrast in `image`, measured on a crop.
    pub fn measure(
        &self,
        image: &Plane,
        sigma_low_px: f32,
        floor_rel: f32,
    ) -> Result<f64, TextureError> {
        let (iw, ih) = (image.width() as isize, image.height() as isize);
        let reflect = |v: isize, n: isize| {
            let m = v.rem_euclid(2 * n);
            (if m < n { m } else { 2 * n - 1 - m }) as usize
        };
        let mut data = Vec::with_capacity(self.w * self.h);
        for j in 0..self.h as isize {
            let y = reflect(self.y0 + j, ih);
            for i in 0..self.w as isize {
                data.push(image.get(reflect(self.x0 + i, iw), y));
            }
        }
        let crop = Plane::new(self.w, self.h, data);
        let pyramid = SteerablePyramid::build(&crop, Some(CONTRAST_LEVELS))?;
        let mut mean = BandMean::default();
        for level in 0..CONTRAST_LEVELS.min(pyramid.levels()) {
            let maps: [Plane; ORIENTATIONS] = std::array::from_fn(|orientation| {
                log_power_map(pyramid.band(level, orientation), sigma_low_px, floor_rel)
            });
            let contrasts = self.level_contrasts(level, &maps, self.x0 >> level, self.y0 >> level);
            contrasts.into_iter().for_each(|c| mean.add(c));
        }
        Ok(mean.value())
    }

    /// For each of a level's maps (all of one size), the mean of the map
    /// under the target weights at `level` minus its mean under the ring
    /// weights; `(ox, oy)` is the maps' origin in this level's pixels of the
    /// window's frame. `None` if either weight misses the maps. One pass
    /// over the weights serves every map, each map's sums kept apart and
    /// added in the weights' order.
    ///
    /// # Panics
    /// If the maps differ in size.
    fn level_contrasts(
        &self,
        level: usize,
        maps: &[Plane],
        ox: isize,
        oy: isize,
    ) -> Vec<Option<f64>> {
        let Some(first) = maps.first() else {
            return Vec::new();
        };
        assert!(
            maps.iter().all(|m| m.size() == first.size()),
            "a level's maps have one size"
        );
        // Where the window starts in the maps' pixels.
        let (sx, sy) = ((self.x0 >> level) - ox, (self.y0 >> level) - oy);
        let (mw, mh) = (first.width() as isize, first.height() as isize);
        let data: Vec<&[f32]> = maps.iter().map(Plane::data).collect();
        let (mut st, mut sr) = (vec![0.0_f64; maps.len()], vec![0.0_f64; maps.len()]);
        let (mut wt, mut wr) = (0.0_f64, 0.0_f64);
        for w in &self.levels[level] {
            let (mx, my) = (sx + w.i as isize, sy + w.j as isize);
            if mx < 0 || my < 0 || mx >= mw || my >= mh {
                continue;
            }
            let at = (my * mw + mx) as usize;
            let (target, ring) = (f64::from(w.target), f64::from(w.ring));
            for ((st, sr), d) in st.iter_mut().zip(&mut sr).zip(&data) {
                let v = f64::from(d[at]);
                *st += target * v;
                *sr += ring * v;
            }
            wt += target;
            wr += ring;
        }
        st.iter()
            .zip(&sr)
            .map(|(st, sr)| (wt > 0.0 && wr > 0.0).then(|| st / wt - sr / wr))
            .collect()
    }
}

/// The mean of the band contrasts that could be measured (0 for none).
#[derive(Default)]
struct BandMean {
    sum: f64,
    bands: u32,
}

impl BandMean {
    fn add(&mut self, contrast: Option<f64>) {
        if let Some(c) = contrast {
            self.sum += c;
            self.bands += 1;
        }
    }

    fn value(&self) -> f64 {
        if self.bands > 0 {
            self.sum / f64::from(self.bands)
        } else {
            0.0
        }
    }
}

/// The log power maps of a whole image, for measuring many regions of it.
pub struct FrameMaps {
    /// `maps[level][orientation]`.
    maps: Vec<Vec<Plane>>,
}

impl FrameMaps {
    /// Builds the pyramid of `image` (the measured levels only) and its log
    /// power maps.
    pub fn new(
        image: &Plane,
        sigma_low_px: f32,
        floor_rel: f32,
    ) -> Result<FrameMaps, TextureError> {
        let pyramid = SteerablePyramid::build(image, Some(CONTRAST_LEVELS))?;
        Ok(FrameMaps::from_pyramid(&pyramid, sigma_low_px, floor_rel))
    }

    /// The log power maps of an image's existing pyramid (its bands do not
    /// depend on the pyramid's height, so an analysis's pyramid serves).
    #[must_use]
    pub fn from_pyramid(
        pyramid: &SteerablePyramid,
        sigma_low_px: f32,
        floor_rel: f32,
    ) -> FrameMaps {
        let maps = (0..CONTRAST_LEVELS.min(pyramid.levels()))
            .map(|level| {
                (0..ORIENTATIONS)
                    .map(|o| log_power_map(pyramid.band(level, o), sigma_low_px, floor_rel))
                    .collect()
            })
            .collect();
        FrameMaps { maps }
    }

    /// Log power maps already computed, `maps[level][orientation]` for the
    /// [`CONTRAST_LEVELS`] finest levels (as
    /// [`PowerMapAnalysis::with_log_power`](crate::texture::PowerMapAnalysis::with_log_power)
    /// returns them).
    #[must_use]
    pub fn from_log_power(maps: Vec<Vec<Plane>>) -> FrameMaps {
        FrameMaps { maps }
    }

    /// The texture contrast of the region with outline `polygon`.
    #[must_use]
    pub fn contrast(&self, polygon: &[[f64; 2]]) -> f64 {
        let probe = ContrastProbe::with_margin(polygon, 0.0);
        let mut mean = BandMean::default();
        for (level, maps) in self.maps.iter().enumerate() {
            let contrasts = probe.level_contrasts(level, maps, 0, 0);
            contrasts.into_iter().for_each(|c| mean.add(c));
        }
        mean.value()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stimuli::region::rectangle_polygon;

    /// A flat grey image with a square of fine noise at (x, y).
    fn noise_square(
        w: usize,
        h: usize,
        x0: usize,
        y0: usize,
        side: usize,
        amplitude: f32,
    ) -> Plane {
        let mut state = 12345u32;
        let mut data = vec![128.0; w * h];
        for y in 0..h {
            for x in 0..w {
                state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                let n = (state >> 8) as f32 / (1u32 << 24) as f32 - 0.5;
                let inside = (x0..x0 + side).contains(&x) && (y0..y0 + side).contains(&y);
                data[y * w + x] += if inside { amplitude } else { amplitude * 0.1 } * n;
            }
        }
        Plane::new(w, h, data)
    }

    #[test]
    fn a_textured_region_on_a_plain_ground_has_positive_contrast() {
        let image = noise_square(256, 256, 100, 100, 60, 80.0);
        let inside = rectangle_polygon(100.0, 100.0, 60.0, 60.0);
        let c = ContrastProbe::new(&inside)
            .measure(&image, 5.0, 1e-6)
            .unwrap();
        assert!(c > 1.0, "{c}");
        // A region of the plain ground has about none.
        let elsewhere = rectangle_polygon(10.0, 180.0, 40.0, 40.0);
        let c0 = ContrastProbe::new(&elsewhere)
            .measure(&image, 5.0, 1e-6)
            .unwrap();
        assert!(c0.abs() < 0.5 * c, "{c0} vs {c}");
    }

    #[test]
    fn crop_and_whole_image_measures_agree() {
        let image = noise_square(384, 320, 150, 120, 70, 60.0);
        let region = rectangle_polygon(150.0, 120.0, 70.0, 70.0);
        let crop = ContrastProbe::new(&region)
            .measure(&image, 5.0, 1e-6)
            .unwrap();
        let whole = FrameMaps::new(&image, 5.0, 1e-6).unwrap().contrast(&region);
        assert!(
            (crop - whole).abs() < 0.05 * whole.abs(),
            "{crop} vs {whole}"
        );
    }

    #[test]
    fn an_analysiss_log_power_maps_measure_as_its_pyramid_does() {
        use crate::texture::{EmphasisParams, PowerMapAnalysis};
        let image = noise_square(320, 256, 120, 90, 60, 60.0);
        let region = rectangle_polygon(120.0, 90.0, 60.0, 60.0);
        let params = EmphasisParams::default();
        let (analysis, maps) =
            PowerMapAnalysis::with_log_power(&image, &params, CONTRAST_LEVELS).unwrap();
        assert_eq!(maps.len(), CONTRAST_LEVELS);
        let reused = FrameMaps::from_log_power(maps).contrast(&region);
        let again = FrameMaps::from_pyramid(
            analysis.pyramid(),
            params.sigma_low_px,
            params.power_floor_rel,
        )
        .contrast(&region);
        assert_eq!(reused, again);
        assert!(reused > 1.0, "{reused}");
    }

    #[test]
    fn the_ring_lies_between_its_two_distances() {
        let region = rectangle_polygon(40.0, 40.0, 20.0, 20.0);
        let probe = ContrastProbe::new(&region);
        let weights = &probe.levels[0];
        let ring_px = weights.iter().filter(|w| w.ring > 0.0).count() as f64;
        // Area between the square grown by 24 and by 8 (rounded corners).
        let pi = std::f64::consts::PI;
        let grown = |d: f64| 400.0 + 4.0 * 20.0 * d + pi * d * d;
        let expected = grown(RING_OUTER_PX) - grown(RING_INNER_PX);
        assert!(
            (ring_px - expected).abs() / expected < 0.03,
            "{ring_px} vs {expected}"
        );
        let inside: f32 = weights.iter().map(|w| w.target).sum();
        assert!((inside - 400.0).abs() < 1.0);
    }
}
