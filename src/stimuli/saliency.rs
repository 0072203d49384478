//! Saliency maps: the bottom-up model of visual attention of Itti, Koch and
//! Niebur (1998), *A model of saliency-based visual attention for rapid
//! scene analysis*, IEEE TPAMI 20(11), as the thesis reviews it (§2.4.1),
//! for grey images: the intensity and orientation channels, no colour.
//!
//! The model, with the parameters of IKN 1998 §2 (each a constant below):
//!
//! 1. a nine-scale dyadic Gaussian pyramid of the image, scales 0–8
//!    ([`gaussian_pyramid`]);
//! 2. per scale, the intensity `I(σ)` (the pyramid level itself) and four
//!    orientation maps `O(σ, θ)`, θ ∈ {0°, 45°, 90°, 135°}: the magnitude
//!    of a complex Gabor filter's response ([`gabor_energy`]);
//! 3. feature maps by centre–surround differences across scales,
//!    `|F(c) ⊖ F(s)|` for centre `c ∈ {2, 3, 4}` and surround `s = c + δ`,
//!    `δ ∈ {3, 4}`: the surround interpolated to the centre's scale and
//!    subtracted point by point ([`centre_surround`]); 6 intensity and 24
//!    orientation maps;
//! 4. the normalisation operator `N(·)` ([`normalize`]): scale to `[0, M]`,
//!    find the mean `m̄` of the local maxima other than the global one,
//!    multiply by `(M − m̄)²`, so that a map with one strong peak is
//!    promoted and a map with many equal peaks suppressed;
//! 5. across-scale addition `⊕` at scale 4: the intensity conspicuity map
//!    `Ī = ⊕ N(I(c, s))` and the orientation one
//!    `Ō = Σ_θ N(⊕ N(O(c, s, θ)))`;
//! 6. the saliency map `S = (N(Ī) + N(Ō)) / 2`, the mean of the normalised
//!    conspicuity maps, at scale 4 (1/16 of the image's width and height).
//!
//! Choices IKN 1998 leave open, made here and named by constants: the
//! pyramid's low-pass ([`PYRAMID_SIGMA_PX`], then 2×2 averaging), the
//! Gabor's wavelength and envelope ([`GABOR_WAVELENGTH_PX`],
//! [`GABOR_SIGMA_PX`]), `M` ([`NORMALIZED_MAX`]) and the smallest local
//! maximum `N(·)` counts ([`LOCAL_MAX_FLOOR`]).
//!
//! The model only takes differences of the image, so adding a constant to
//! every pixel leaves the map as it is; the image's mean is subtracted (in
//! `f64`) before anything else so that this holds in `f32` rounding too.
//!
//! Everything here is a pure function of a grey [`Plane`]; the stimulus
//! regions' statistics ([`region_saliency`], [`rank_by_mean`]) take the
//! regions' masks. Writing the maps is [`super::generate`]'s.
//!
//! ```
//! use texsearch::stimuli::saliency::saliency_map;
//! use texsearch::texture::Plane;
//! // A bright square on a grey field is the most salient place.
//! let image = Plane::from_fn(256, 192, |x, y| {
//!     if (100..124).contains(&x) && (80..104).contains(&y) { 220.0 } else { 128.0 }
//! });
//! let maps = saliency_map(&image);
//! assert_eq!(maps.saliency.size(), (16, 12)); // scale 4
//! let full = maps.at_size(256, 192);
//! let peak = full.data().iter().cloned().fold(0.0, f32::max);
//! assert!(full.get(112, 92) > 0.5 * peak);
//! ```

use crate::texture::{downsample_area, resample, GaussianBlur, Plane, Resampling};

use super::region::SoftMask;

/// Scales of the Gaussian pyramid: 0 (the image) to 8 (1/256 of its size)
/// (IKN 1998 §2.1).
pub const PYRAMID_SCALES: usize = 9;

/// The centre scales `c` of the centre–surround differences (IKN 1998 §2.1).
pub const CENTRE_SCALES: [usize; 3] = [2, 3, 4];

/// The surround scales are `s = c + δ` for these `δ` (IKN 1998 §2.1).
pub const SURROUND_DELTAS: [usize; 2] = [3, 4];

/// The scale at which feature maps are added across scales and the
/// saliency map lies (IKN 1998 §2.3: scale 4).
pub const MAP_SCALE: usize = 4;

/// Preferred orientations of the orientation channel, degrees
/// counter-clockwise from horizontal as seen on the screen (IKN 1998 §2.1).
pub const ORIENTATIONS_DEG: [f64; 4] = [0.0, 45.0, 90.0, 135.0];

/// σ of the Gaussian low-pass applied to a pyramid level before it is
/// halved by 2×2 averaging, pixels of that level: the variance of Burt and
/// Adelson's 5-tap binomial kernel, which the dyadic pyramids of IKN 1998
/// (after Greenspan et al. 1994) use.
pub const PYRAMID_SIGMA_PX: f32 = 1.0;

/// Wavelength of the Gabor carrier, pixels of the level it filters: a
/// quarter of the level's sampling frequency, the band a level holds that
/// the next one does not.
pub const GABOR_WAVELENGTH_PX: f64 = 4.0;

/// σ of the Gabor's Gaussian envelope, pixels of the level it filters:
/// half the wavelength, about one octave of spatial-frequency bandwidth
/// and ±20° of orientation at half amplitude.
pub const GABOR_SIGMA_PX: f32 = 2.0;

/// `M`, the top of the range [`normalize`] scales a map to.
pub const NORMALIZED_MAX: f32 = 1.0;

/// Local maxima below this fraction of `M` are not counted in `m̄`: at
/// rounding level, a flat map's noise would otherwise decide how much a
/// real peak is suppressed.
pub const LOCAL_MAX_FLOOR: f32 = 0.1;

/// The conspicuity maps and the saliency map of an image, all at
/// [`MAP_SCALE`].
#[derive(Debug, Clone, PartialEq)]
pub struct SaliencyMaps {
    /// `Ī`, the intensity conspicuity map (before its final `N`).
    pub intensity: Plane,
    /// `Ō`, the orientation conspicuity map (before its final `N`).
    pub orientation: Plane,
    /// `S = (N(Ī) + N(Ō)) / 2`, in `0..=M`.
    pub saliency: Plane,
}

impl SaliencyMaps {
    /// The saliency map interpolated (bilinearly) to `width × height`, the
    /// image's size, for statistics over stimulus regions and for viewing.
    #[must_use]
    pub fn at_size(&self, width: usize, height: usize) -> Plane {
        resample(&self.saliency, width, height, Resampling::Bilinear)
    }
}

/// The saliency maps of a grey `image` (any range of values; grey levels
/// 0–255 for a stimulus). See the module documentation for the model.
///
/// The parts of the model that depend only on the image's size (the
/// blurs' plans, the Gabor carriers and their blurred copies) are built
/// once per size and kept for the next image of that size
/// ([`SaliencyModel`]); the maps are the same as a fresh model's.
#[must_use]
pub fn saliency_map(image: &Plane) -> SaliencyMaps {
    SaliencyModel::cached(image.size()).maps(image)
}

/// How many image sizes [`saliency_map`] keeps a model for (a stimulus
/// set has one size; its practice images at most another).
const CACHED_MODELS: usize = 4;

/// The saliency model planned for one image size: what
/// [`SaliencyModel::maps`] needs that does not depend on the pixels.
pub struct SaliencyModel {
    size: (usize, usize),
    /// Per pyramid level but the last: its low-pass before halving.
    pyramid_blurs: Vec<GaussianBlur>,
    /// Per level from `CENTRE_SCALES[0]` on: the Gabor envelope and, per
    /// orientation, the carrier.
    gabor: Vec<(GaussianBlur, Vec<Carrier>)>,
}

impl std::fmt::Debug for SaliencyModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SaliencyModel")
            .field("size", &self.size)
            .finish_non_exhaustive()
    }
}

/// A Gabor carrier `φ(x) = exp(−i k·x)` at one level and orientation, as
/// its real and imaginary parts and their blurs under the envelope.
struct Carrier {
    cos: Plane,
    sin: Plane,
    blurred_cos: Plane,
    blurred_sin: Plane,
}

impl Carrier {
    fn new((w, h): (usize, usize), blur: &GaussianBlur, theta_deg: f64) -> Carrier {
        let k = std::f64::consts::TAU / GABOR_WAVELENGTH_PX;
        // Screen y runs down: a bar at θ runs along (cos θ, −sin θ); the
        // carrier's wave vector is perpendicular to it.
        let theta = theta_deg.to_radians();
        let (kx, ky) = (k * theta.sin(), k * theta.cos());
        let phase = |x: usize, y: usize| kx * x as f64 + ky * y as f64;
        let cos = Plane::from_fn(w, h, |x, y| phase(x, y).cos() as f32);
        let sin = Plane::from_fn(w, h, |x, y| phase(x, y).sin() as f32);
        Carrier {
            blurred_cos: blur.apply(&cos),
            blurred_sin: blur.apply(&sin),
            cos,
            sin,
        }
    }
}

impl SaliencyModel {
    /// The model for images of `width × height`.
    #[must_use]
    pub fn new(width: usize, height: usize) -> SaliencyModel {
        let mut sizes = vec![(width, height)];
        while sizes.len() < PYRAMID_SCALES {
            sizes.push(halved(*sizes.last().expect("one size")));
        }
        let pyramid_blurs = sizes[..PYRAMID_SCALES - 1]
            .iter()
            .map(|&(w, h)| GaussianBlur::new(w, h, PYRAMID_SIGMA_PX))
            .collect();
        let gabor = sizes[CENTRE_SCALES[0]..]
            .iter()
            .map(|&(w, h)| {
                let blur = GaussianBlur::new(w, h, GABOR_SIGMA_PX);
                let carriers = ORIENTATIONS_DEG
                    .iter()
                    .map(|&theta| Carrier::new((w, h), &blur, theta))
                    .collect();
                (blur, carriers)
            })
            .collect();
        SaliencyModel {
            size: (width, height),
            pyramid_blurs,
            gabor,
        }
    }

    /// The model for `size`, from the process's small cache of models.
    fn cached(size: (usize, usize)) -> std::sync::Arc<SaliencyModel> {
        use std::sync::{Arc, Mutex, OnceLock};
        static MODELS: OnceLock<Mutex<Vec<Arc<SaliencyModel>>>> = OnceLock::new();
        let models = MODELS.get_or_init(|| Mutex::new(Vec::new()));
        let lookup = |list: &Vec<Arc<SaliencyModel>>| list.iter().find(|m| m.size == size).cloned();
        if let Some(m) = lookup(&models.lock().unwrap_or_else(|e| e.into_inner())) {
            return m;
        }
        // Planned outside the lock: another thread may plan the same size
        // meanwhile, and either model gives the same maps.
        let model = Arc::new(SaliencyModel::new(size.0, size.1));
        let mut list = models.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(m) = lookup(&list) {
            return m;
        }
        if list.len() == CACHED_MODELS {
            list.remove(0);
        }
        list.push(Arc::clone(&model));
        model
    }

    /// The saliency maps of `image`.
    ///
    /// # Panics
    /// If `image` is not of the model's size.
    #[must_use]
    pub fn maps(&self, image: &Plane) -> SaliencyMaps {
        assert_eq!(image.size(), self.size, "an image of another size");
        let pyramid = pyramid_with(&centred(image), &self.pyramid_blurs);
        let map_size = pyramid[MAP_SCALE].size();
        let intensity = conspicuity(&pyramid, map_size);
        let mut orientation = Plane::filled(map_size.0, map_size.1, 0.0);
        // Only the scales the centre–surround differences use are filtered.
        let first = CENTRE_SCALES[0];
        let local_means: Vec<Plane> = pyramid[first..]
            .iter()
            .zip(&self.gabor)
            .map(|(level, (blur, _))| blur.apply(level))
            .collect();
        for t in 0..ORIENTATIONS_DEG.len() {
            let mut oriented: Vec<Plane> = vec![Plane::filled(1, 1, 0.0); first];
            for ((level, (blur, carriers)), mean) in
                pyramid[first..].iter().zip(&self.gabor).zip(&local_means)
            {
                oriented.push(carrier_energy(level, blur, mean, &carriers[t]));
            }
            add_into(
                &mut orientation,
                &normalize(&conspicuity(&oriented, map_size)),
            );
        }
        let mut saliency = normalize(&intensity);
        add_into(&mut saliency, &normalize(&orientation));
        saliency.data_mut().iter_mut().for_each(|v| *v *= 0.5);
        SaliencyMaps {
            intensity,
            orientation,
            saliency,
        }
    }
}

/// `image` less its mean, the mean taken and subtracted in `f64`: a global
/// grey offset then leaves the same `f32` samples.
fn centred(image: &Plane) -> Plane {
    let mean = image.mean();
    let data = image
        .data()
        .iter()
        .map(|&v| (f64::from(v) - mean) as f32)
        .collect();
    Plane::new(image.width(), image.height(), data)
}

/// `⊕_{c, s} N(|F(c) ⊖ F(s)|)` of a pyramid of one feature, at `size`
/// (the pyramid's [`MAP_SCALE`]).
fn conspicuity(pyramid: &[Plane], size: (usize, usize)) -> Plane {
    let mut sum = Plane::filled(size.0, size.1, 0.0);
    for c in CENTRE_SCALES {
        for delta in SURROUND_DELTAS {
            let feature = centre_surround(&pyramid[c], &pyramid[c + delta]);
            add_into(&mut sum, &reduce_to(&normalize(&feature), size));
        }
    }
    sum
}

/// `sum += addend`, point by point.
fn add_into(sum: &mut Plane, addend: &Plane) {
    assert_eq!(sum.size(), addend.size(), "maps of different sizes");
    for (s, a) in sum.data_mut().iter_mut().zip(addend.data()) {
        *s += a;
    }
}

/// Size of the next coarser pyramid level: half, rounded up.
fn halved((w, h): (usize, usize)) -> (usize, usize) {
    (w.div_ceil(2), h.div_ceil(2))
}

/// The dyadic Gaussian pyramid of `image`, `scales` levels: level 0 is the
/// image, each next one the previous blurred with σ = [`PYRAMID_SIGMA_PX`]
/// (reflecting borders) and halved by averaging 2×2 blocks (sizes rounded
/// up, so every level covers the whole image and is at least 1×1).
///
/// # Panics
/// If `scales` is 0.
#[must_use]
pub fn gaussian_pyramid(image: &Plane, scales: usize) -> Vec<Plane> {
    assert!(scales > 0, "a pyramid has at least one level");
    let mut blurs = Vec::with_capacity(scales - 1);
    let mut size = image.size();
    while blurs.len() + 1 < scales {
        blurs.push(GaussianBlur::new(size.0, size.1, PYRAMID_SIGMA_PX));
        size = halved(size);
    }
    pyramid_with(image, &blurs)
}

/// The pyramid of `image` with one planned low-pass per level but the last.
fn pyramid_with(image: &Plane, blurs: &[GaussianBlur]) -> Vec<Plane> {
    let mut levels = vec![image.clone()];
    for blur in blurs {
        let last = levels.last().expect("at least one level");
        let next = downsample_area(&blur.apply(last), halved(last.size()));
        levels.push(next);
    }
    levels
}

/// `|centre ⊖ surround|`: the surround interpolated (bilinearly, pixel
/// centres aligned) to the centre's size and subtracted point by point,
/// rectified.
#[must_use]
pub fn centre_surround(centre: &Plane, surround: &Plane) -> Plane {
    let (w, h) = centre.size();
    let up = resample(surround, w, h, Resampling::Bilinear);
    let data = centre
        .data()
        .iter()
        .zip(up.data())
        .map(|(c, s)| (c - s).abs())
        .collect();
    Plane::new(w, h, data)
}

/// `map` brought to `size` by halving with 2×2 averaging, the way the
/// pyramid's sizes go (bilinear resampling if the sizes are not on that
/// path).
fn reduce_to(map: &Plane, size: (usize, usize)) -> Plane {
    let mut out = map.clone();
    while out.width() > size.0 && halved(out.size()).0 >= size.0 {
        out = downsample_area(&out, halved(out.size()));
    }
    if out.size() == size {
        out
    } else {
        resample(&out, size.0, size.1, Resampling::Bilinear)
    }
}

/// The orientation map `O(σ, θ)` of one pyramid level: the magnitude of
/// the level's response to a complex Gabor filter of wavelength
/// [`GABOR_WAVELENGTH_PX`] whose carrier runs across structures at
/// `theta_deg` (so that it prefers edges and bars at that orientation),
/// under a Gaussian envelope of σ = [`GABOR_SIGMA_PX`] (`blur`, planned
/// for the level's size), with the response to the local mean (`local_mean`,
/// the level under `blur`) removed, so that a constant gives exactly 0.
///
/// With `φ(x) = exp(−i k·x)` the response is computed as
/// `G∗(level·φ) − (G∗φ)·(G∗level)`, `G` the envelope: by demodulation, two
/// real Gaussian blurs per part instead of a complex convolution (its
/// magnitude is the Gabor's: the factor `φ(x)` has modulus 1).
#[must_use]
pub fn gabor_energy(
    level: &Plane,
    blur: &GaussianBlur,
    local_mean: &Plane,
    theta_deg: f64,
) -> Plane {
    carrier_energy(
        level,
        blur,
        local_mean,
        &Carrier::new(level.size(), blur, theta_deg),
    )
}

/// [`gabor_energy`] with the carrier and its blurs given.
fn carrier_energy(level: &Plane, blur: &GaussianBlur, local_mean: &Plane, c: &Carrier) -> Plane {
    let (w, h) = level.size();
    let times = |a: &Plane, b: &Plane| {
        Plane::new(
            w,
            h,
            a.data().iter().zip(b.data()).map(|(a, b)| a * b).collect(),
        )
    };
    let re = blur.apply_owned(times(level, &c.cos));
    let im = blur.apply_owned(times(level, &c.sin));
    let data = (0..w * h)
        .map(|i| {
            let m = local_mean.data()[i];
            let zr = re.data()[i] - c.blurred_cos.data()[i] * m;
            let zi = im.data()[i] - c.blurred_sin.data()[i] * m;
            zr.hypot(zi)
        })
        .collect();
    Plane::new(w, h, data)
}

/// The normalisation operator `N(·)` of IKN 1998 §2.3: `map` scaled
/// linearly to `[0, M]` (its minimum to 0, its maximum to
/// [`NORMALIZED_MAX`]), then multiplied by `(M − m̄)²`, `m̄` the mean of
/// its local maxima other than the global one (0 when there are none).
/// A local maximum is a sample no smaller than its eight neighbours
/// (strictly greater than those before it in row order, so a plateau
/// counts once) and at least [`LOCAL_MAX_FLOOR`]`·M`. A constant map
/// carries no information and becomes 0.
#[must_use]
pub fn normalize(map: &Plane) -> Plane {
    let (w, h) = map.size();
    let (lo, hi) = map
        .data()
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if hi <= lo || !hi.is_finite() || !lo.is_finite() {
        return Plane::filled(w, h, 0.0);
    }
    let scale = NORMALIZED_MAX / (hi - lo);
    let scaled: Vec<f32> = map.data().iter().map(|&v| (v - lo) * scale).collect();
    let floor = LOCAL_MAX_FLOOR * NORMALIZED_MAX;
    let maxima = local_maxima(&scaled, w, h, floor);
    // The global maximum is the largest local maximum; the others make m̄.
    let global = maxima
        .iter()
        .copied()
        .enumerate()
        .fold(None, |best: Option<(usize, f32)>, (i, v)| match best {
            Some((_, b)) if b >= v => best,
            _ => Some((i, v)),
        })
        .map(|(i, _)| i);
    let others: Vec<f32> = maxima
        .iter()
        .enumerate()
        .filter(|&(i, _)| Some(i) != global)
        .map(|(_, &v)| v)
        .collect();
    let mean_others = if others.is_empty() {
        0.0
    } else {
        others.iter().map(|&v| f64::from(v)).sum::<f64>() / others.len() as f64
    };
    let factor = (f64::from(NORMALIZED_MAX) - mean_others).powi(2) as f32;
    Plane::new(w, h, scaled.into_iter().map(|v| v * factor).collect())
}

/// The values of the local maxima of `data` (`h` rows of `w`) at or above
/// `floor`: samples no smaller than any of their eight neighbours and
/// strictly greater than the neighbours that come before them in row
/// order, so that a plateau counts once.
fn local_maxima(data: &[f32], w: usize, h: usize, floor: f32) -> Vec<f32> {
    let mut out = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let v = data[y * w + x];
            if v < floor {
                continue;
            }
            let mut is_max = true;
            'around: for dy in -1_isize..=1 {
                for dx in -1_isize..=1 {
                    if dx == 0 && dy == 0 {
                        continue;
                    }
                    let (nx, ny) = (x as isize + dx, y as isize + dy);
                    if nx < 0 || ny < 0 || nx >= w as isize || ny >= h as isize {
                        continue;
                    }
                    let n = data[ny as usize * w + nx as usize];
                    let before = dy < 0 || (dy == 0 && dx < 0);
                    if n > v || (before && n == v) {
                        is_max = false;
                        break 'around;
                    }
                }
            }
            if is_max {
                out.push(v);
            }
        }
    }
    out
}

/// The saliency of a stimulus region.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegionSaliency {
    /// The mean of the map over the region, weighted by the mask's
    /// coverage of each pixel.
    pub mean: f64,
    /// The map's largest value in the region (its mask at one half or
    /// more; anywhere it is non-zero for a region thinner than that).
    pub peak: f64,
}

/// The saliency of the region `mask` in `map` (a saliency map at the
/// mask's frame size, [`SaliencyMaps::at_size`]). An empty mask has mean
/// and peak 0.
///
/// # Panics
/// If the map and the mask's frame differ in size.
#[must_use]
pub fn region_saliency(map: &Plane, mask: &SoftMask) -> RegionSaliency {
    assert_eq!(
        map.size(),
        (mask.frame_width(), mask.frame_height()),
        "saliency map and mask of different sizes"
    );
    let (mut weighted, mut weight) = (0.0_f64, 0.0_f64);
    let (mut peak_half, mut peak_any) = (None::<f32>, None::<f32>);
    mask.for_each(|x, y, m| {
        if m <= 0.0 {
            return;
        }
        let v = map.get(x, y);
        weighted += f64::from(m) * f64::from(v);
        weight += f64::from(m);
        peak_any = Some(peak_any.map_or(v, |p| p.max(v)));
        if m >= 0.5 {
            peak_half = Some(peak_half.map_or(v, |p| p.max(v)));
        }
    });
    RegionSaliency {
        mean: if weight > 0.0 { weighted / weight } else { 0.0 },
        peak: f64::from(peak_half.or(peak_any).unwrap_or(0.0)),
    }
}

/// The rank of `target` among itself and `others` by value, largest first:
/// 1 plus the number of others strictly greater (ties share the better
/// rank).
#[must_use]
pub fn rank_by_mean(target: f64, others: &[f64]) -> usize {
    1 + others.iter().filter(|&&o| o > target).count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_kept_model_gives_a_fresh_model_s_maps_at_every_size() {
        let image =
            |w: usize, h: usize| Plane::from_fn(w, h, |x, y| ((x * 7 + y * 13) % 31) as f32 * 8.0);
        for (w, h) in [(200, 150), (97, 61), (200, 150), (64, 200)] {
            let fresh = SaliencyModel::new(w, h).maps(&image(w, h));
            assert_eq!(saliency_map(&image(w, h)), fresh, "{w}×{h}");
        }
    }

    #[test]
    fn pyramid_levels_halve_rounding_up_and_keep_a_constant() {
        let image = Plane::filled(1024, 768, 42.0);
        let levels = gaussian_pyramid(&image, PYRAMID_SCALES);
        let sizes: Vec<_> = levels.iter().map(Plane::size).collect();
        assert_eq!(sizes[4], (64, 48));
        assert_eq!(sizes[8], (4, 3));
        let odd = gaussian_pyramid(&Plane::filled(300, 201, 1.0), PYRAMID_SCALES);
        assert_eq!(odd[1].size(), (150, 101));
        assert_eq!(odd[8].size(), (2, 1));
        for level in &levels {
            assert!(level.data().iter().all(|&v| (v - 42.0).abs() < 1e-4));
        }
    }

    #[test]
    fn one_peak_is_kept_and_many_equal_peaks_are_suppressed() {
        let one = Plane::from_fn(32, 32, |x, y| if (x, y) == (10, 12) { 5.0 } else { 1.0 });
        let n = normalize(&one);
        // Scaled to [0, 1], no other maxima: factor (1 − 0)² = 1.
        assert_eq!(n.get(10, 12), 1.0);
        assert_eq!(n.get(0, 0), 0.0);
        let many = Plane::from_fn(
            32,
            32,
            |x, y| {
                if x % 8 == 4 && y % 8 == 4 {
                    5.0
                } else {
                    1.0
                }
            },
        );
        // Sixteen equal peaks: m̄ = 1, factor 0.
        assert_eq!(
            normalize(&many).data().iter().cloned().fold(0.0, f32::max),
            0.0
        );
        // Two peaks, 1 and 1/2: m̄ = 1/2, the map times 1/4.
        let two = Plane::from_fn(32, 32, |x, y| match (x, y) {
            (5, 5) => 3.0,
            (20, 20) => 2.0,
            _ => 1.0,
        });
        let n = normalize(&two);
        assert!((n.get(5, 5) - 0.25).abs() < 1e-6, "{}", n.get(5, 5));
        assert!((n.get(20, 20) - 0.125).abs() < 1e-6);
    }

    #[test]
    fn a_plateau_is_one_local_maximum_and_a_constant_map_is_zero() {
        let data = [0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0];
        assert_eq!(local_maxima(&data, 4, 2, 0.1), vec![1.0]);
        assert_eq!(
            normalize(&Plane::filled(8, 8, 3.0)),
            Plane::filled(8, 8, 0.0)
        );
    }

    #[test]
    fn the_gabor_prefers_bars_of_its_orientation_and_ignores_a_constant() {
        let (w, h) = (64, 64);
        let blur = GaussianBlur::new(w, h, GABOR_SIGMA_PX);
        // Vertical stripes of period 4: luminance changes along x.
        let vertical = Plane::from_fn(w, h, |x, _| if x % 4 < 2 { 10.0 } else { -10.0 });
        let mean = blur.apply(&vertical);
        let at = |theta| gabor_energy(&vertical, &blur, &mean, theta).get(32, 32);
        assert!(at(90.0) > 10.0 * at(0.0), "{} vs {}", at(90.0), at(0.0));
        assert!(at(90.0) > 2.0 * at(45.0));
        let flat = Plane::filled(w, h, 7.0);
        let e = gabor_energy(&flat, &blur, &blur.apply(&flat), 45.0);
        assert!(e.data().iter().all(|&v| v < 1e-5), "{:?}", e.data()[0]);
    }

    #[test]
    fn region_statistics_weigh_by_coverage_and_ties_share_a_rank() {
        let map = Plane::from_fn(4, 1, |x, _| x as f32);
        let mask = SoftMask::from_frame(4, 1, vec![0.0, 1.0, 1.0, 0.25]);
        let s = region_saliency(&map, &mask);
        assert!((s.mean - (1.0 + 2.0 + 0.75) / 2.25).abs() < 1e-12);
        assert_eq!(s.peak, 2.0);
        assert_eq!(rank_by_mean(0.5, &[0.2, 0.5, 0.9]), 2);
        assert_eq!(rank_by_mean(1.0, &[0.2, 0.5, 0.9]), 1);
    }
}
