//! The frequency-domain steerable pyramid (Simoncelli's `buildSFpyr`).
//!
//! An image is split into a residual highpass band, `levels` scales of
//! [`ORIENTATIONS`] oriented bandpass bands, and a residual lowpass band.
//! All filters are masks in the Fourier domain, computed analytically:
//!
//! - radial masks are raised cosines in log₂ frequency, one octave wide,
//!   with `lo² + hi² = 1`;
//! - the angular mask of band `b` is `c · cos(θ − πb/4)³`, with `c` chosen so
//!   that the squares of the four masks sum to one.
//!
//! Each coarser level is subsampled by cropping its spectrum, so the
//! transform is a tight frame: the energy of all coefficients equals the
//! energy of the image, and [`SteerablePyramid::reconstruct`] returns the
//! image to rounding error, for any image size. Band sizes, frequency grid
//! and scaling follow `buildSFpyr` of matlabPyrTools (and pyrtools'
//! `SteerablePyramidFreq`), odd sizes included: coefficients at level `k`
//! are `4^k` times the filtered values, as there.
//!
//! Band `b` responds to spatial frequencies pointing at angle `πb/4` in image
//! coordinates (x to the right, y down): band 0 to vertical structures
//! (luminance changing along x), band 2 to horizontal ones.
//!
//! ```
//! use texsearch::texture::{Plane, SteerablePyramid};
//! let image = Plane::from_fn(64, 48, |x, y| ((x * 7 + y * 3) % 17) as f32);
//! let pyramid = SteerablePyramid::build(&image, None)?;
//! assert_eq!(pyramid.levels(), 3); // floor(log2(48)) − 2
//! let back = pyramid.reconstruct();
//! assert!((back.get(10, 10) - image.get(10, 10)).abs() < 1e-3);
//! # Ok::<(), texsearch::texture::TextureError>(())
//! ```

use std::f32::consts::FRAC_PI_2;
use std::f64::consts::PI;
use std::ops::Range;
use std::sync::{Arc, Mutex, OnceLock};

use realfft::RealFftPlanner;
use rustfft::num_complex::Complex32;
use rustfft::FftPlanner;

use super::fastmath;
use super::fft2::{with_work, Fft2, FftWork};
use super::{Plane, TextureError};

/// Number of orientations per level (filter order 3, as in the thesis).
pub const ORIENTATIONS: usize = 4;

/// Order of the angular filters: `cos(θ)^ORDER`.
const ORDER: i32 = 3;

/// The largest pyramid height an image of this size allows:
/// `floor(log2(min(width, height))) − 2`, as in `buildSFpyr` (0 when the
/// image is too small for any level).
#[must_use]
pub fn max_height(width: usize, height: usize) -> usize {
    let min_side = width.min(height);
    if min_side == 0 {
        return 0;
    }
    (min_side.ilog2() as usize).saturating_sub(2)
}

/// Size of the next coarser level: `ceil((n − 0.5) / 2)`, as in `buildSFpyr`.
fn coarser(n: usize) -> usize {
    n.div_ceil(2)
}

/// FFT plans and Fourier masks for one image size and pyramid height.
struct Geometry {
    /// `sizes[k]` is the band size at level `k`; `sizes[levels]` the lowpass size.
    sizes: Vec<(usize, usize)>,
    ffts: Vec<Fft2>,
    /// Residual masks at level 0.
    lowpass0: Vec<f32>,
    highpass0: Vec<f32>,
    /// `bands[k * ORIENTATIONS + b]`: angular × radial highpass mask at level `k`.
    bands: Vec<Vec<f32>>,
    /// `lowpass[k]`: radial lowpass mask on the grid of level `k + 1`.
    lowpass: Vec<Vec<f32>>,
    /// `crops[k][i]`: index in the level-`k` spectrum of entry `i` of the
    /// level-`k + 1` spectrum (the same frequency).
    crops: Vec<Vec<usize>>,
}

/// The frequencies of a spectrum of size `(w, h)` in the layout of
/// [`Fft2`], normalised as `buildSFpyr` does at the finest level (`w0`,
/// `h0`): `(x, y)` in units where 1 is the Nyquist frequency of the image.
fn frequencies(
    (w, h): (usize, usize),
    (w0, h0): (usize, usize),
) -> impl Iterator<Item = (f64, f64)> {
    let half_w0 = w0 as f64 / 2.0;
    let half_h0 = h0 as f64 / 2.0;
    (0..=w / 2).flat_map(move |kx| {
        (0..h).map(move |ky| {
            let nu_y = if ky < h - h / 2 {
                ky as f64
            } else {
                ky as f64 - h as f64
            };
            (kx as f64 / half_w0, nu_y / half_h0)
        })
    })
}

/// A frequency in polar form. `f32` is ample for masks stored as `f32`.
#[derive(Clone, Copy)]
struct Polar {
    log_radius: f32,
    cos_theta: f32,
    sin_theta: f32,
}

impl Polar {
    /// At DC the radius is replaced by that of its horizontal neighbour and
    /// θ = atan2(0, 0) = 0, as `buildSFpyr` does (so `log2(0)` never occurs).
    fn new(x: f64, y: f64, w0: usize) -> Polar {
        let r = (x * x + y * y).sqrt();
        if r == 0.0 {
            Polar {
                log_radius: (2.0 / w0 as f64).log2() as f32,
                cos_theta: 1.0,
                sin_theta: 0.0,
            }
        } else {
            Polar {
                log_radius: log2(r as f32),
                cos_theta: (x / r) as f32,
                sin_theta: (y / r) as f32,
            }
        }
    }
}

/// `log₂ x`, exact at powers of two (where the radial masks change from
/// transition to constant, so the cropped spectrum's edges stay masked out).
fn log2(x: f32) -> f32 {
    let l = fastmath::ln(x) * std::f32::consts::LOG2_E;
    let nearest = l.round();
    if (l - nearest).abs() < 1e-5 {
        nearest
    } else {
        l
    }
}

/// Raised-cosine transition in log₂ radius from `start` to `start + 1`:
/// `(lo, hi)` with `lo² + hi² = 1`, `hi = 0` below `start`, `hi = 1` above.
fn radial(log_rad: f32, start: f32) -> (f32, f32) {
    let u = log_rad - start;
    if u <= 0.0 {
        (1.0, 0.0)
    } else if u >= 1.0 {
        (0.0, 1.0)
    } else {
        ((FRAC_PI_2 * u).cos(), (FRAC_PI_2 * u).sin())
    }
}

/// Normalisation of the angular masks so that their squares sum to one:
/// `sqrt(2^(2n) (n!)² / (N (2n)!))` for order `n` and `N` orientations.
fn angular_gain() -> f64 {
    let n = ORDER as u32;
    let fact = |k: u32| (1..=k).map(f64::from).product::<f64>();
    (4f64.powi(ORDER) * fact(n).powi(2) / (ORIENTATIONS as f64 * fact(2 * n))).sqrt()
}

impl Geometry {
    fn new(width: usize, height: usize, levels: usize) -> Geometry {
        let mut sizes = vec![(width, height)];
        for _ in 0..levels {
            let &(w, h) = sizes.last().expect("sizes starts non-empty");
            sizes.push((coarser(w), coarser(h)));
        }
        let mut real = RealFftPlanner::new();
        let mut complex = FftPlanner::new();
        let ffts = sizes
            .iter()
            .map(|&(w, h)| Fft2::new(w, h, &mut real, &mut complex))
            .collect();

        let full = (width, height);
        // Per frequency of the finest grid: log₂ radius and direction
        // (cos θ, sin θ). Coarser grids hold a subset of these frequencies.
        let polar0: Vec<Polar> = frequencies(full, full)
            .map(|(x, y)| Polar::new(x, y, width))
            .collect();
        let (lowpass0, highpass0) = polar0.iter().map(|p| radial(p.log_radius, -1.0)).unzip();

        let gain = angular_gain() as f32;
        let directions: Vec<(f32, f32)> = (0..ORIENTATIONS)
            .map(|b| {
                let phase = PI * b as f64 / ORIENTATIONS as f64;
                (phase.cos() as f32, phase.sin() as f32)
            })
            .collect();
        let mut bands = Vec::with_capacity(levels * ORIENTATIONS);
        let mut lowpass = Vec::with_capacity(levels);
        let mut crops: Vec<Vec<usize>> = Vec::with_capacity(levels);
        let mut polar = polar0;
        for k in 0..levels {
            let start = -(k as f32) - 2.0;
            let highpass: Vec<f32> = polar
                .iter()
                .map(|p| radial(p.log_radius, start).1)
                .collect();
            // cos(θ − φ) = cos θ cos φ + sin θ sin φ
            for &(cos_phi, sin_phi) in &directions {
                bands.push(
                    polar
                        .iter()
                        .zip(&highpass)
                        .map(|(p, &hi)| {
                            let c = p.cos_theta * cos_phi + p.sin_theta * sin_phi;
                            gain * c.powi(ORDER) * hi
                        })
                        .collect(),
                );
            }
            let crop = crop_indices(sizes[k], sizes[k + 1]);
            polar = crop.iter().map(|&i| polar[i]).collect();
            lowpass.push(
                polar
                    .iter()
                    .map(|p| radial(p.log_radius, start).0)
                    .collect(),
            );
            crops.push(crop);
        }
        Geometry {
            sizes,
            ffts,
            lowpass0,
            highpass0,
            bands,
            lowpass,
            crops,
        }
    }

    fn levels(&self) -> usize {
        self.sizes.len() - 1
    }
}

/// How many image sizes [`geometry`] keeps: a stimulus set has one size,
/// the contrast probes a few crop sizes.
const GEOMETRY_CACHE_SIZES: usize = 8;

/// The geometry (FFT plans and analytic masks) of a `width × height`
/// pyramid of `levels` levels, built once per size and shared: every layout
/// of a set has the same size, and building the masks costs about as much
/// as the transform itself. The most recently used sizes are kept.
fn geometry(width: usize, height: usize, levels: usize) -> Arc<Geometry> {
    type Cache = Mutex<Vec<((usize, usize, usize), Arc<Geometry>)>>;
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let cache = CACHE.get_or_init(Cache::default);
    let key = (width, height, levels);
    // A panic elsewhere while holding the lock leaves the list intact.
    let lock = || {
        cache
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    };
    {
        let mut entries = lock();
        if let Some(i) = entries.iter().position(|(k, _)| *k == key) {
            let entry = entries.remove(i);
            let geometry = Arc::clone(&entry.1);
            entries.push(entry);
            return geometry;
        }
    }
    // Built outside the lock, so other sizes are not held up; two threads
    // may build the same size once each, and the first one kept wins.
    let built = Arc::new(Geometry::new(width, height, levels));
    let mut entries = lock();
    if let Some((_, existing)) = entries.iter().find(|(k, _)| *k == key) {
        return Arc::clone(existing);
    }
    if entries.len() >= GEOMETRY_CACHE_SIZES {
        entries.remove(0);
    }
    entries.push((key, Arc::clone(&built)));
    built
}

/// For each entry of a `child`-sized spectrum, the index of the same
/// frequency in a `parent`-sized one.
///
/// At an even child width the Nyquist column holds the parent's `+w/2`
/// frequency where `buildSFpyr` keeps `−w/2`; the lowpass mask is zero there
/// at every level, so the two agree.
fn crop_indices(parent: (usize, usize), child: (usize, usize)) -> Vec<usize> {
    let (_, ph) = parent;
    let (cw, ch) = child;
    let mut indices = Vec::with_capacity((cw / 2 + 1) * ch);
    for kx in 0..=cw / 2 {
        for ky in 0..ch {
            let parent_ky = if ky < ch - ch / 2 { ky } else { ph - (ch - ky) };
            indices.push(kx * ph + parent_ky);
        }
    }
    indices
}

/// `out = i · mask · spectrum`.
fn i_mask_times(out: &mut [Complex32], spectrum: &[Complex32], mask: &[f32]) {
    for ((o, s), &m) in out.iter_mut().zip(spectrum).zip(mask) {
        // i · m · (re + i·im) = m · (−im + i·re)
        *o = Complex32::new(-m * s.im, m * s.re);
    }
}

/// A buffer of `len` values whose contents the caller overwrites.
fn sized<T: Copy + Default>(mut buffer: Vec<T>, len: usize) -> Vec<T> {
    buffer.resize(len, T::default());
    buffer
}

/// The pyramid's bands of `image`: the residual highpass band's spectrum,
/// its share of the reconstruction, the oriented bands by level and
/// orientation, and the residual lowpass.
fn decompose(
    g: &Geometry,
    image: &Plane,
    work: &mut FftWork,
) -> (Vec<Complex32>, Vec<Complex32>, Vec<Plane>, Plane) {
    let levels = g.levels();
    let [mut lowpass_spectrum, mut spectrum, mut coarser] =
        std::mem::take(&mut work.spectra).map(|b| sized(b, g.ffts[0].spectrum_len()));
    let fft0 = &g.ffts[0];
    // The image's spectrum, then its lowpass part in place.
    fft0.forward(image.data(), &mut lowpass_spectrum, work);
    let highpass_spectrum: Vec<Complex32> = lowpass_spectrum
        .iter()
        .zip(&g.highpass0)
        .map(|(&s0, &m)| s0 * m)
        .collect();
    let highpass_term: Vec<Complex32> = lowpass_spectrum
        .iter()
        .zip(&g.highpass0)
        .map(|(&s, &m)| s * (m * m))
        .collect();
    for (s, &m) in lowpass_spectrum.iter_mut().zip(&g.lowpass0) {
        *s *= m;
    }

    let mut bands = Vec::with_capacity(levels * ORIENTATIONS);
    for k in 0..levels {
        let (bw, bh) = g.sizes[k];
        let len = g.ffts[k].spectrum_len();
        for b in 0..ORIENTATIONS {
            let mask = &g.bands[k * ORIENTATIONS + b];
            let band = g.ffts[k].inverse_fused(
                // (−i)^3 = i
                |offset, columns| {
                    let end = offset + columns.len();
                    i_mask_times(columns, &lowpass_spectrum[offset..end], &mask[offset..end]);
                },
                &mut spectrum[..len],
                work,
            );
            bands.push(Plane::new(bw, bh, band));
        }
        let child = g.crops[k].len();
        for ((c, &i), &m) in coarser[..child]
            .iter_mut()
            .zip(&g.crops[k])
            .zip(&g.lowpass[k])
        {
            *c = lowpass_spectrum[i] * m;
        }
        std::mem::swap(&mut lowpass_spectrum, &mut coarser);
    }
    let (lw, lh) = g.sizes[levels];
    let len = g.ffts[levels].spectrum_len();
    let lowpass = Plane::new(
        lw,
        lh,
        g.ffts[levels].inverse(&mut lowpass_spectrum[..len], work),
    );
    work.spectra = [lowpass_spectrum, spectrum, coarser];
    (highpass_spectrum, highpass_term, bands, lowpass)
}

/// A steerable pyramid of one image: residual highpass, oriented bands by
/// `(level, orientation)`, residual lowpass.
pub struct SteerablePyramid {
    geometry: Arc<Geometry>,
    /// The residual highpass band, transformed back from
    /// `highpass_spectrum` when first asked for: the power-map pipeline
    /// never looks at it, so an analysis saves a full-size inverse FFT.
    highpass: OnceLock<Plane>,
    highpass_spectrum: Vec<Complex32>,
    /// The highpass band's share of the reconstruction, `DFT(image) · hi0²`,
    /// kept so that reconstructing does not transform the highpass again.
    highpass_term: Vec<Complex32>,
    bands: Vec<Plane>,
    lowpass: Plane,
}

impl SteerablePyramid {
    /// Decomposes `image` into a pyramid of `height` levels (default
    /// [`max_height`]).
    ///
    /// # Errors
    /// [`TextureError::TooSmall`] when the image allows fewer levels than
    /// requested, or none at all; [`TextureError::InvalidParameter`] for a
    /// height of 0.
    pub fn build(image: &Plane, height: Option<usize>) -> Result<SteerablePyramid, TextureError> {
        let (w, h) = image.size();
        let max = max_height(w, h);
        let levels = height.unwrap_or(max);
        if height == Some(0) {
            return Err(TextureError::InvalidParameter {
                name: "height",
                value: 0.0,
                expected: "at least 1 level",
            });
        }
        if levels == 0 || levels > max {
            return Err(TextureError::TooSmall {
                width: w,
                height: h,
                requested: levels.max(1),
                max,
            });
        }
        let geometry = geometry(w, h, levels);
        let (highpass_spectrum, highpass_term, bands, lowpass) =
            with_work(|work| decompose(&geometry, image, work));
        Ok(SteerablePyramid {
            geometry,
            highpass: OnceLock::new(),
            highpass_spectrum,
            highpass_term,
            bands,
            lowpass,
        })
    }

    /// Number of oriented levels.
    #[must_use]
    pub fn levels(&self) -> usize {
        self.geometry.levels()
    }

    /// `(width, height)` of the bands at `level` (level 0 is the image size).
    #[must_use]
    pub fn band_size(&self, level: usize) -> (usize, usize) {
        self.geometry.sizes[level]
    }

    /// The oriented band at `level` (0 = finest) and `orientation` (0..4).
    ///
    /// # Panics
    /// If `level` or `orientation` is out of range.
    #[must_use]
    pub fn band(&self, level: usize, orientation: usize) -> &Plane {
        assert!(level < self.levels() && orientation < ORIENTATIONS);
        &self.bands[level * ORIENTATIONS + orientation]
    }

    /// The residual highpass band (image size), transformed back from its
    /// spectrum on the first call.
    #[must_use]
    pub fn highpass(&self) -> &Plane {
        self.highpass.get_or_init(|| {
            let (w, h) = self.geometry.sizes[0];
            let mut spectrum = self.highpass_spectrum.clone();
            let highpass = with_work(|work| self.geometry.ffts[0].inverse(&mut spectrum, work));
            Plane::new(w, h, highpass)
        })
    }

    /// The residual lowpass band (size of level `levels`).
    #[must_use]
    pub fn lowpass(&self) -> &Plane {
        &self.lowpass
    }

    /// The image the pyramid represents.
    #[must_use]
    pub fn reconstruct(&self) -> Plane {
        self.reconstruct_with(|level, orientation, range, out| {
            out.copy_from_slice(&self.band(level, orientation).data()[range]);
        })
    }

    /// Reconstructs an image from this pyramid's residuals and bands that
    /// `fill(level, orientation, range, out)` writes a block of rows at a
    /// time: `out` is to hold `range` of the band (row-major, of
    /// [`band_size`](Self::band_size)`(level)`), a whole number of rows.
    pub(crate) fn reconstruct_with(
        &self,
        fill: impl FnMut(usize, usize, Range<usize>, &mut [f32]),
    ) -> Plane {
        with_work(|work| self.reconstruct_in(fill, work))
    }

    fn reconstruct_in(
        &self,
        mut fill: impl FnMut(usize, usize, Range<usize>, &mut [f32]),
        work: &mut FftWork,
    ) -> Plane {
        let g = &self.geometry;
        let levels = self.levels();
        let full = g.ffts[0].spectrum_len();
        let [mut accumulated, mut spectrum, mut band_spectrum] =
            std::mem::take(&mut work.spectra).map(|b| sized(b, full));
        let len = g.ffts[levels].spectrum_len();
        g.ffts[levels].forward(self.lowpass.data(), &mut accumulated[..len], work);

        for k in (0..levels).rev() {
            let bw = g.sizes[k].0;
            let fft = &g.ffts[k];
            let len = fft.spectrum_len();
            let level_spectrum = &mut spectrum[..len];
            level_spectrum.fill(Complex32::default());
            for ((&i, &m), &s) in g.crops[k].iter().zip(&g.lowpass[k]).zip(&accumulated) {
                level_spectrum[i] = s * m;
            }
            for b in 0..ORIENTATIONS {
                let mask = &g.bands[k * ORIENTATIONS + b];
                fft.forward_fused(
                    |y0, rows| fill(k, b, y0 * bw..y0 * bw + rows.len(), rows),
                    &mut band_spectrum[..len],
                    // spectrum += i^3 · mask · band = −i · mask · band
                    |offset, band| {
                        let end = offset + band.len();
                        for ((s, &t), &m) in level_spectrum[offset..end]
                            .iter_mut()
                            .zip(band)
                            .zip(&mask[offset..end])
                        {
                            *s += Complex32::new(m * t.im, -m * t.re);
                        }
                    },
                    work,
                );
            }
            std::mem::swap(&mut accumulated, &mut spectrum);
        }

        let fft0 = &g.ffts[0];
        for ((s, &lo), &h) in accumulated
            .iter_mut()
            .zip(&g.lowpass0)
            .zip(&self.highpass_term)
        {
            *s = *s * lo + h;
        }
        let (w, h) = g.sizes[0];
        let image = Plane::new(w, h, fft0.inverse(&mut accumulated, work));
        work.spectra = [accumulated, spectrum, band_spectrum];
        image
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_height_follows_buildsfpyr() {
        assert_eq!(max_height(1024, 768), 7);
        assert_eq!(max_height(101, 130), 4);
        assert_eq!(max_height(64, 64), 4);
        assert_eq!(max_height(7, 100), 0);
    }

    #[test]
    fn band_sizes_halve_rounding_up() {
        let image = Plane::filled(101, 130, 1.0);
        let p = SteerablePyramid::build(&image, None).unwrap();
        let sizes: Vec<_> = (0..p.levels()).map(|k| p.band_size(k)).collect();
        assert_eq!(sizes, vec![(101, 130), (51, 65), (26, 33), (13, 17)]);
        assert_eq!(p.lowpass().size(), (7, 9));
    }

    #[test]
    fn angular_masks_square_sum_to_one() {
        let gain = angular_gain();
        for i in 0..50 {
            let theta = -PI + 2.0 * PI * i as f64 / 50.0;
            let sum: f64 = (0..ORIENTATIONS)
                .map(|b| (gain * (theta - PI * b as f64 / 4.0).cos().powi(ORDER)).powi(2))
                .sum();
            assert!((sum - 1.0).abs() < 1e-12, "θ = {theta}: {sum}");
        }
    }

    #[test]
    fn pyramids_of_one_size_share_their_masks_and_stay_exact() {
        let a = Plane::from_fn(97, 66, |x, y| ((x * 5 + y * 11) % 23) as f32);
        let b = Plane::from_fn(97, 66, |x, y| ((x * 3 + y * 7) % 19) as f32);
        let (pa, pb) = (
            SteerablePyramid::build(&a, None).unwrap(),
            SteerablePyramid::build(&b, None).unwrap(),
        );
        assert!(Arc::ptr_eq(&pa.geometry, &pb.geometry));
        let other = SteerablePyramid::build(&a, Some(2)).unwrap();
        assert!(!Arc::ptr_eq(&pa.geometry, &other.geometry));
        for (p, image) in [(&pa, &a), (&pb, &b)] {
            let back = p.reconstruct();
            let worst = back
                .data()
                .iter()
                .zip(image.data())
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f32::max);
            assert!(worst < 1e-3, "{worst}");
        }
    }

    #[test]
    fn crop_keeps_frequencies() {
        // 64 → 32: child row ky = 31 is ν = −1, parent row 63.
        let idx = crop_indices((64, 64), (32, 32));
        assert_eq!(idx[31], 63);
        assert_eq!(idx[15], 15);
        assert_eq!(idx[16], 64 - 16);
        assert_eq!(idx[32], 64); // kx = 1, ky = 0
    }

    #[test]
    fn too_small_images_are_refused_with_the_limit() {
        let err = SteerablePyramid::build(&Plane::filled(7, 7, 0.0), None)
            .err()
            .unwrap();
        assert!(
            matches!(err, TextureError::TooSmall { max: 0, .. }),
            "{err}"
        );
        let err = SteerablePyramid::build(&Plane::filled(64, 64, 0.0), Some(5))
            .err()
            .unwrap();
        assert!(
            matches!(
                err,
                TextureError::TooSmall {
                    requested: 5,
                    max: 4,
                    ..
                }
            ),
            "{err}"
        );
    }
}
