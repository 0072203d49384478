//! Gaussian blur with half-sample reflecting borders.
//!
//! The signal is extended as `… c b a | a b c … x y z | z y x …`, i.e. made
//! symmetric and periodic with period `2n`, so any σ is defined, even one far
//! larger than the image. The blur is separable; along each axis one of two
//! exact-in-effect methods is used, whichever is cheaper for that σ and
//! length:
//!
//! - **small σ**: direct convolution with the sampled Gaussian truncated at
//!   4σ (the truncated tails hold 6·10⁻⁵ of the kernel's mass), normalised to
//!   sum 1;
//! - **large σ**: the DCT-II diagonalises convolution of a half-sample
//!   symmetric signal with a symmetric kernel, with the Gaussian's transfer
//!   function `exp(−σ²ω²/2)` at `ω = πk/n` as eigenvalues. For large σ all
//!   but the first few of them are below 10⁻⁷, so the blur is a projection
//!   onto the first `K` cosines and back: two small matrix products.
//!
//! The cost is therefore about `min(8σ, 7n/σ)` multiply-adds per pixel and
//! axis, never a 481-tap convolution for σ = 60.

use std::f64::consts::PI;

use multiversion::multiversion;

use super::Plane;

/// Gains below this are dropped from the cosine expansion.
const MIN_GAIN: f64 = 1e-7;

/// Kernel radius of the direct path, in σ.
const TRUNCATE_SIGMAS: f32 = 4.0;

/// Blurs `image` with a Gaussian of standard deviation `sigma_px` pixels,
/// reflecting at the borders. `sigma_px = 0` returns a copy.
///
/// # Panics
/// If `sigma_px` is negative or not finite.
#[must_use]
pub fn gaussian_blur(image: &Plane, sigma_px: f32) -> Plane {
    GaussianBlur::new(image.width(), image.height(), sigma_px).apply(image)
}

/// A Gaussian blur planned for one image size and σ, for blurring many
/// images of that size (kernels and cosine bases are computed once).
pub struct GaussianBlur {
    width: usize,
    height: usize,
    /// `None` for σ = 0.
    axes: Option<(AxisMethod, AxisMethod)>,
}

impl GaussianBlur {
    /// Plans a blur of `width × height` images with σ = `sigma_px`.
    ///
    /// # Panics
    /// If `sigma_px` is negative or not finite.
    #[must_use]
    pub fn new(width: usize, height: usize, sigma_px: f32) -> GaussianBlur {
        assert!(
            sigma_px.is_finite() && sigma_px >= 0.0,
            "blur σ must be finite and ≥ 0, got {sigma_px}"
        );
        let axes = (sigma_px > 0.0 && width > 0 && height > 0).then(|| {
            (
                AxisMethod::choose(width, sigma_px),
                AxisMethod::choose(height, sigma_px),
            )
        });
        GaussianBlur {
            width,
            height,
            axes,
        }
    }

    /// Blurs `image`, which must have the planned size.
    ///
    /// # Panics
    /// If `image` has another size.
    #[must_use]
    pub fn apply(&self, image: &Plane) -> Plane {
        match &self.axes {
            Some((AxisMethod::Cosine(across), AxisMethod::Cosine(down))) => {
                self.check_size(image);
                Plane::new(
                    self.width,
                    self.height,
                    blur_both_by_cosines(image.data(), across, down),
                )
            }
            _ => self.apply_owned(image.clone()),
        }
    }

    /// As [`apply`](Self::apply), reusing `image`'s buffer where the
    /// method allows (a plane the caller no longer needs is not copied).
    ///
    /// # Panics
    /// If `image` has another size.
    #[must_use]
    pub fn apply_owned(&self, image: Plane) -> Plane {
        self.check_size(&image);
        let Some((rows, columns)) = &self.axes else {
            return image;
        };
        let (w, h) = (self.width, self.height);
        if let (AxisMethod::Cosine(across), AxisMethod::Cosine(down)) = (rows, columns) {
            return Plane::new(w, h, blur_both_by_cosines(image.data(), across, down));
        }
        if let (AxisMethod::Direct(across), AxisMethod::Direct(down)) = (rows, columns) {
            return Plane::new(w, h, blur_direct(image.data(), w, h, across, down, |v| v));
        }
        let mut data = image.into_data();
        match rows {
            AxisMethod::Direct(kernel) => convolve_rows(&mut data, w, kernel),
            AxisMethod::Cosine(basis) => data = basis.blur_rows(&data, h),
        }
        match columns {
            AxisMethod::Direct(kernel) => data = convolve_columns(&data, w, h, kernel),
            AxisMethod::Cosine(basis) => data = basis.blur_columns(&data, w),
        }
        Plane::new(w, h, data)
    }
}

impl GaussianBlur {
    /// The blur of `|image|`: the same values as
    /// [`apply_owned`](Self::apply_owned) of the rectified image, without
    /// making it first where both axes convolve directly.
    ///
    /// # Panics
    /// If `image` has another size.
    #[must_use]
    pub fn apply_to_magnitude(&self, image: &Plane) -> Plane {
        self.check_size(image);
        if let Some((AxisMethod::Direct(across), AxisMethod::Direct(down))) = &self.axes {
            let (w, h) = (self.width, self.height);
            return Plane::new(
                w,
                h,
                blur_direct(image.data(), w, h, across, down, f32::abs),
            );
        }
        let rectified = image.data().iter().map(|v| v.abs()).collect();
        self.apply_owned(Plane::new(self.width, self.height, rectified))
    }

    fn check_size(&self, image: &Plane) {
        assert_eq!(
            image.size(),
            (self.width, self.height),
            "image size differs from the plan"
        );
    }
}

/// How one axis is blurred.
enum AxisMethod {
    /// Half of a symmetric kernel: `kernel[0]` is the centre tap.
    Direct(Vec<f32>),
    Cosine(CosineBasis),
}

impl AxisMethod {
    fn choose(len: usize, sigma_px: f32) -> AxisMethod {
        let radius = (TRUNCATE_SIGMAS * sigma_px).ceil() as usize;
        let terms = CosineBasis::terms(len, sigma_px);
        // Direct: radius + 1 multiply-adds (symmetric taps paired) per sample.
        // Cosine: 2 · terms per sample, in a matrix product that runs a few
        // times faster per operation.
        if radius < terms {
            AxisMethod::Direct(half_kernel(sigma_px, radius))
        } else {
            AxisMethod::Cosine(CosineBasis::new(len, sigma_px, terms))
        }
    }
}

/// The centre and right half of the sampled Gaussian, normalised so the
/// whole kernel sums to 1.
fn half_kernel(sigma_px: f32, radius: usize) -> Vec<f32> {
    let sigma = f64::from(sigma_px);
    let taps: Vec<f64> = (0..=radius)
        .map(|i| (-0.5 * (i as f64 / sigma).powi(2)).exp())
        .collect();
    let sum = taps[0] + 2.0 * taps[1..].iter().sum::<f64>();
    taps.iter().map(|t| (t / sum) as f32).collect()
}

/// Index into a signal of length `n` extended by half-sample reflection.
fn reflect(i: isize, n: usize) -> usize {
    let period = 2 * n as isize;
    let j = i.rem_euclid(period) as usize;
    if j < n {
        j
    } else {
        2 * n - 1 - j
    }
}

/// Convolves every row of `data` (rows of `w` samples) with the symmetric kernel.
fn convolve_rows(data: &mut [f32], w: usize, half: &[f32]) {
    let mut padded = vec![0.0f32; w + 2 * (half.len() - 1)];
    for row in data.chunks_exact_mut(w) {
        pad_row(&mut padded, row, |v| v);
        // The row is read from `padded` only, so it takes the output.
        convolve_padded(row, &padded, half);
    }
}

/// Fills `padded` with `map` of `row`, extended by `(padded.len() − row.len()) / 2`
/// reflected samples at either end.
fn pad_row(padded: &mut [f32], row: &[f32], map: impl Fn(f32) -> f32) {
    let w = row.len();
    let r = (padded.len() - w) / 2;
    for (p, &v) in padded[r..r + w].iter_mut().zip(row) {
        *p = map(v);
    }
    // Only the 2r border samples need the (dividing) reflection.
    for j in (0..r).chain(r + w..w + 2 * r) {
        padded[j] = map(row[reflect(j as isize - r as isize, w)]);
    }
}

/// `out[x] = Σ half[|k|] · padded[x + r + k]`: one row convolved with the
/// symmetric kernel.
fn convolve_padded(out: &mut [f32], padded: &[f32], half: &[f32]) {
    let r = half.len() as isize - 1;
    convolve_into(out, half, |k| &padded[(r + k) as usize..]);
}

/// `out = Σ half[|k|] · row(k)` for `k` in `−r..=r`: the symmetric kernel
/// applied to the rows (or row offsets) that `row` gives, its taps paired
/// and added in order from the centre. Every direct convolution here is
/// this sum, so they all round alike.
fn convolve_into<'a>(out: &mut [f32], half: &[f32], row: impl Fn(isize) -> &'a [f32]) {
    scale_into(out, row(0), half[0]);
    for (k, &c) in half.iter().enumerate().skip(1) {
        let k = k as isize;
        add_pair(out, row(-k), row(k), c);
    }
}

/// `out[x] = c · a[x]`.
#[multiversion(targets("x86_64+avx2+fma"))]
fn scale_into(out: &mut [f32], a: &[f32], c: f32) {
    for (o, &a) in out.iter_mut().zip(a) {
        *o = c * a;
    }
}

/// Blurs `data` (`h` rows of `w`) by direct convolution along both axes,
/// `map` applied to every sample first. Each row is convolved into a ring
/// of the `2r + 1` rows the column kernel spans, and each output row made
/// from the ring as soon as its rows are there and appended to the result,
/// so no full-size intermediate is written. The same values, in the same
/// order of operations, as [`convolve_rows`] and then [`convolve_columns`].
fn blur_direct(
    data: &[f32],
    w: usize,
    h: usize,
    across: &[f32],
    down: &[f32],
    map: impl Fn(f32) -> f32,
) -> Vec<f32> {
    let r = down.len() - 1;
    let slots = (2 * r + 1).min(h);
    let mut padded = vec![0.0f32; w + 2 * (across.len() - 1)];
    let mut ring = vec![0.0f32; slots * w];
    let mut out = vec![0.0f32; w];
    let mut blurred = Vec::with_capacity(w * h);
    let mut loaded = 0;
    for y in 0..h {
        // Rows y − r ..= y + r, reflected, must be in the ring: with r < h
        // (direct convolution is only chosen then) those are rows at most
        // 2r before the last one loaded, or all rows when h ≤ 2r + 1.
        while loaded < h && loaded <= y + r {
            pad_row(&mut padded, &data[loaded * w..(loaded + 1) * w], &map);
            let slot = loaded % slots;
            convolve_padded(&mut ring[slot * w..(slot + 1) * w], &padded, across);
            loaded += 1;
        }
        convolve_into(&mut out, down, |dy| {
            let slot = reflect(y as isize + dy, h) % slots;
            &ring[slot * w..(slot + 1) * w]
        });
        blurred.extend_from_slice(&out);
    }
    blurred
}

/// `out[x] += c · (a[x] + b[x])`.
#[multiversion(targets("x86_64+avx2+fma"))]
fn add_pair(out: &mut [f32], a: &[f32], b: &[f32], c: f32) {
    for ((o, &a), &b) in out.iter_mut().zip(a).zip(b) {
        *o += c * (a + b);
    }
}

/// Convolves every column of `data` (`h` rows of `w`) with the symmetric kernel.
fn convolve_columns(data: &[f32], w: usize, h: usize, half: &[f32]) -> Vec<f32> {
    let mut out = vec![0.0f32; w * h];
    for (y, o) in out.chunks_exact_mut(w).enumerate() {
        convolve_into(o, half, |dy| {
            let y = reflect(y as isize + dy, h);
            &data[y * w..(y + 1) * w]
        });
    }
    out
}

/// The first `terms` DCT-II basis vectors of length `len`, and the gains
/// that blur in that basis (including the inverse transform's 1/n, 2/n).
struct CosineBasis {
    len: usize,
    terms: usize,
    /// `basis[k * len + i] = cos(πk(2i + 1) / 2n)`.
    basis: Vec<f32>,
    gains: Vec<f32>,
}

impl CosineBasis {
    /// How many cosines have a gain of at least [`MIN_GAIN`].
    fn terms(len: usize, sigma_px: f32) -> usize {
        let cutoff = (-2.0 * MIN_GAIN.ln()).sqrt(); // σω below which gain ≥ MIN_GAIN
        let k = cutoff * len as f64 / (PI * f64::from(sigma_px));
        (k.floor() as usize + 1).min(len)
    }

    fn new(len: usize, sigma_px: f32, terms: usize) -> CosineBasis {
        let sigma = f64::from(sigma_px);
        let n = len as f64;
        let mut basis = Vec::with_capacity(terms * len);
        for k in 0..terms {
            for i in 0..len {
                basis.push((PI * k as f64 * (2 * i + 1) as f64 / (2.0 * n)).cos() as f32);
            }
        }
        let gains = (0..terms)
            .map(|k| {
                let omega = PI * k as f64 / n;
                let norm = if k == 0 { 1.0 / n } else { 2.0 / n };
                ((-0.5 * (sigma * omega).powi(2)).exp() * norm) as f32
            })
            .collect();
        CosineBasis {
            len,
            terms,
            basis,
            gains,
        }
    }

    /// Blurs each of the `rows` rows of `data` (each `len` long).
    fn blur_rows(&self, data: &[f32], rows: usize) -> Vec<f32> {
        let (n, k) = (self.len, self.terms);
        // coefficients (rows × k) = data (rows × n) · basisᵀ (n × k)
        let mut coefficients = vec![0.0f32; rows * k];
        matmul(
            rows,
            n,
            k,
            data,
            (n, 1),
            &self.basis,
            (1, n),
            &mut coefficients,
        );
        for row in coefficients.chunks_exact_mut(k) {
            for (c, &g) in row.iter_mut().zip(&self.gains) {
                *c *= g;
            }
        }
        // out (rows × n) = coefficients (rows × k) · basis (k × n)
        let mut out = vec![0.0f32; rows * n];
        matmul(
            rows,
            k,
            n,
            &coefficients,
            (k, 1),
            &self.basis,
            (n, 1),
            &mut out,
        );
        out
    }

    /// Blurs each column of `data` (`len` rows of `columns`).
    fn blur_columns(&self, data: &[f32], columns: usize) -> Vec<f32> {
        let (n, k) = (self.len, self.terms);
        // coefficients (k × columns) = basis (k × n) · data (n × columns)
        let mut coefficients = vec![0.0f32; k * columns];
        matmul(
            k,
            n,
            columns,
            &self.basis,
            (n, 1),
            data,
            (columns, 1),
            &mut coefficients,
        );
        for (row, &g) in coefficients.chunks_exact_mut(columns).zip(&self.gains) {
            for c in row {
                *c *= g;
            }
        }
        // out (n × columns) = basisᵀ (n × k) · coefficients (k × columns)
        let mut out = vec![0.0f32; n * columns];
        matmul(
            n,
            k,
            columns,
            &self.basis,
            (1, n),
            &coefficients,
            (columns, 1),
            &mut out,
        );
        out
    }
}

/// Blurs a `down.len × across.len` image along both axes by cosines, with
/// the projection done in two dimensions: `Bhᵀ·Gh·Bh · X · Bwᵀ·Gw·Bw`
/// evaluated from the small `Kh × Kw` coefficient matrix in the middle, so
/// the columns are transformed at `Kw` rather than `w` samples per row.
/// The same product as blurring the rows and then the columns, about 40 %
/// fewer multiply-adds.
fn blur_both_by_cosines(data: &[f32], across: &CosineBasis, down: &CosineBasis) -> Vec<f32> {
    let (w, kw) = (across.len, across.terms);
    let (h, kh) = (down.len, down.terms);
    // rows (h × kw) = data (h × w) · Bwᵀ (w × kw), scaled by the row gains
    let mut rows = vec![0.0f32; h * kw];
    matmul(h, w, kw, data, (w, 1), &across.basis, (1, w), &mut rows);
    for row in rows.chunks_exact_mut(kw) {
        for (c, &g) in row.iter_mut().zip(&across.gains) {
            *c *= g;
        }
    }
    // coefficients (kh × kw) = Bh (kh × h) · rows (h × kw), scaled by the column gains
    let mut coefficients = vec![0.0f32; kh * kw];
    matmul(
        kh,
        h,
        kw,
        &down.basis,
        (h, 1),
        &rows,
        (kw, 1),
        &mut coefficients,
    );
    for (row, &g) in coefficients.chunks_exact_mut(kw).zip(&down.gains) {
        for c in row {
            *c *= g;
        }
    }
    // rows (h × kw) = Bhᵀ (h × kh) · coefficients (kh × kw)
    matmul(
        h,
        kh,
        kw,
        &down.basis,
        (1, h),
        &coefficients,
        (kw, 1),
        &mut rows,
    );
    // out (h × w) = rows (h × kw) · Bw (kw × w)
    let mut out = vec![0.0f32; h * w];
    matmul(h, kw, w, &rows, (kw, 1), &across.basis, (w, 1), &mut out);
    out
}

/// `c (m × n, row-major) = a (m × k) · b (k × n)`, with `a` and `b` given
/// by their (row, column) strides.
#[allow(clippy::too_many_arguments)]
fn matmul(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    (a_row, a_col): (usize, usize),
    b: &[f32],
    (b_row, b_col): (usize, usize),
    c: &mut [f32],
) {
    if m == 0 || k == 0 || n == 0 {
        c.fill(0.0);
        return;
    }
    assert!(
        (m - 1) * a_row + (k - 1) * a_col < a.len(),
        "matrix a out of bounds"
    );
    assert!(
        (k - 1) * b_row + (n - 1) * b_col < b.len(),
        "matrix b out of bounds"
    );
    assert!(c.len() >= m * n, "matrix c out of bounds");
    let stride = |s: usize| isize::try_from(s).expect("matrix strides fit in isize");
    // SAFETY: the assertions above keep every element sgemm reads inside `a`
    // and `b` and every element it writes inside `c`; `c` is borrowed
    // mutably so it cannot alias `a` or `b`.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            stride(a_row),
            stride(a_col),
            b.as_ptr(),
            stride(b_row),
            stride(b_col),
            0.0,
            c.as_mut_ptr(),
            stride(n),
            1,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Direct 2-D convolution with the sampled Gaussian truncated at 4σ,
    /// written independently of the code above (f64, explicit reflection).
    fn direct_blur(image: &Plane, sigma: f32) -> Plane {
        let radius = (4.0 * sigma).ceil() as i64;
        let mut kernel: Vec<f64> = (-radius..=radius)
            .map(|i| (-0.5 * (i as f64 / f64::from(sigma)).powi(2)).exp())
            .collect();
        let sum: f64 = kernel.iter().sum();
        kernel.iter_mut().for_each(|k| *k /= sum);
        let mirror = |i: i64, n: usize| -> usize {
            let n = n as i64;
            let j = i.rem_euclid(2 * n);
            (if j < n { j } else { 2 * n - 1 - j }) as usize
        };
        let (w, h) = image.size();
        let rows = Plane::from_fn(w, h, |x, y| {
            (-radius..=radius)
                .zip(&kernel)
                .map(|(i, k)| k * f64::from(image.get(mirror(x as i64 + i, w), y)))
                .sum::<f64>() as f32
        });
        Plane::from_fn(w, h, |x, y| {
            (-radius..=radius)
                .zip(&kernel)
                .map(|(i, k)| k * f64::from(rows.get(x, mirror(y as i64 + i, h))))
                .sum::<f64>() as f32
        })
    }

    fn test_image(w: usize, h: usize) -> Plane {
        // Edges, a ramp and fine detail, so borders and all frequencies matter.
        Plane::from_fn(w, h, |x, y| {
            let step = if x < w / 3 { 200.0 } else { 20.0 };
            let ramp = y as f32 * 0.5;
            let detail = if (x * 7 + y * 13) % 5 == 0 { 40.0 } else { 0.0 };
            step + ramp + detail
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
    fn agrees_with_direct_convolution_within_one_percent_of_the_range() {
        for (sigma, w, h) in [
            (0.9, 61, 47),
            (5.0, 120, 90),
            (5.0, 1024, 24),
            (60.0, 256, 192),
            (60.0, 1024, 96),
        ] {
            let image = test_image(w, h);
            let (lo, hi) = image
                .data()
                .iter()
                .fold((f32::MAX, f32::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
            let err = max_abs_diff(&gaussian_blur(&image, sigma), &direct_blur(&image, sigma));
            assert!(
                err < 0.01 * (hi - lo),
                "σ = {sigma}, {w}×{h}: max error {err}"
            );
            // In fact far tighter; a regression shows here first.
            assert!(
                err < 1e-3 * (hi - lo),
                "σ = {sigma}, {w}×{h}: max error {err}"
            );
        }
    }

    #[test]
    fn both_methods_are_exercised_and_agree() {
        assert!(matches!(
            AxisMethod::choose(1024, 0.9),
            AxisMethod::Direct(_)
        ));
        assert!(matches!(
            AxisMethod::choose(1024, 60.0),
            AxisMethod::Cosine(_)
        ));
        let image = test_image(200, 150);
        let basis = CosineBasis::new(200, 8.0, 200);
        let by_cosines = basis.blur_rows(image.data(), 150);
        let mut direct = image.data().to_vec();
        convolve_rows(&mut direct, 200, &half_kernel(8.0, 40));
        let err = by_cosines
            .iter()
            .zip(&direct)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(err < 0.02, "{err}");
    }

    #[test]
    fn the_ring_blur_gives_the_bits_of_rows_then_columns() {
        // Heights below, at and above the ring's 2r + 1 rows (r = 8 here).
        for (w, h, sigma) in [
            (40, 9, 2.0),
            (33, 17, 2.0),
            (50, 18, 2.0),
            (64, 120, 2.0),
            (1024, 60, 5.0),
        ] {
            let plan = GaussianBlur::new(w, h, sigma);
            let Some((AxisMethod::Direct(across), AxisMethod::Direct(down))) = &plan.axes else {
                panic!("σ = {sigma} should convolve both axes of {w}×{h} directly");
            };
            let base = test_image(w, h);
            let image = Plane::from_fn(w, h, |x, y| {
                base.get(x, y) * if (x + 2 * y) % 3 == 0 { -1.0 } else { 1.0 }
            });
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let mut separate: Vec<f32> = image.data().iter().map(|v| v.abs()).collect();
            convolve_rows(&mut separate, w, across);
            let separate = convolve_columns(&separate, w, h, down);
            let fused = plan.apply_to_magnitude(&image);
            assert_eq!(bits(fused.data()), bits(&separate), "{w}×{h}");
            let rectified = Plane::new(w, h, image.data().iter().map(|v| v.abs()).collect());
            assert_eq!(plan.apply(&rectified), fused, "{w}×{h}");
        }
    }

    #[test]
    fn the_two_dimensional_projection_is_rows_then_columns() {
        let (w, h, sigma) = (300, 200, 24.0);
        let plan = GaussianBlur::new(w, h, sigma);
        let Some((AxisMethod::Cosine(across), AxisMethod::Cosine(down))) = &plan.axes else {
            panic!("σ = {sigma} should use cosines on both axes of {w}×{h}");
        };
        let image = test_image(w, h);
        let separate = down.blur_columns(&across.blur_rows(image.data(), h), w);
        let both = plan.apply(&image);
        let err = both
            .data()
            .iter()
            .zip(&separate)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(err < 1e-3, "{err}");
    }

    #[test]
    fn sigma_larger_than_the_image_tends_to_the_mean() {
        let image = test_image(40, 30);
        let blurred = gaussian_blur(&image, 500.0);
        let mean = image.mean() as f32;
        assert!(blurred.data().iter().all(|v| (v - mean).abs() < 1e-2));
    }

    #[test]
    fn preserves_the_mean_and_constant_images() {
        let image = test_image(33, 20);
        for sigma in [1.0, 3.0, 30.0] {
            let blurred = gaussian_blur(&image, sigma);
            assert!((blurred.mean() - image.mean()).abs() < 1e-3, "σ = {sigma}");
        }
        let flat = Plane::filled(17, 9, 42.0);
        assert!(gaussian_blur(&flat, 2.0)
            .data()
            .iter()
            .all(|v| (v - 42.0).abs() < 1e-4));
    }

    #[test]
    fn zero_sigma_is_the_identity() {
        let image = test_image(10, 10);
        assert_eq!(gaussian_blur(&image, 0.0), image);
    }

    #[test]
    fn reflection_is_half_sample_and_periodic() {
        let n = 4;
        let got: Vec<usize> = (-5..9).map(|i| reflect(i, n)).collect();
        assert_eq!(got, vec![3, 3, 2, 1, 0, 0, 1, 2, 3, 3, 2, 1, 0, 0]);
    }
}
