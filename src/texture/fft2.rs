//! Two-dimensional FFTs of real images, in the layout the pyramid works in.
//!
//! A spectrum holds the non-negative horizontal frequencies only (the rest
//! follow by Hermitian symmetry) and is stored *transposed*:
//! `spectrum[kx * height + ky]` for `kx` in `0..=width/2` and `ky` in
//! `0..height`. Keeping the column FFTs contiguous saves a transpose per
//! transform; every operation on spectra in this crate is element-wise, so
//! the order does not matter elsewhere. The transposition is done a block
//! of [`BLOCK_ROWS`] rows at a time, between the row transforms and the
//! spectrum, so the row spectra never make a full-size round trip through
//! memory.

use std::sync::Arc;

use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::num_complex::Complex32;
use rustfft::{Fft, FftPlanner};

/// Image rows transformed together and moved to or from the (transposed)
/// spectrum as one block: their spectra stay in cache.
const BLOCK_ROWS: usize = 16;

/// Columns of a spectrum transformed together right after or before the
/// caller of [`Fft2::forward_fused`] or [`Fft2::inverse_fused`] works on
/// them: about 100 KB at 768 rows, so they are still in cache.
const BLOCK_COLUMNS: usize = 16;

/// Reusable buffers for [`Fft2`], so repeated transforms do not allocate.
#[derive(Default)]
pub(crate) struct FftWork {
    /// The spectra of one block of rows.
    rows: Vec<Complex32>,
    /// A block of input rows, which the row FFTs overwrite.
    row: Vec<f32>,
    scratch: Vec<Complex32>,
    /// Spectra for the callers' own use (taken and put back).
    pub(crate) spectra: [Vec<Complex32>; 3],
}

thread_local! {
    static WORK: std::cell::RefCell<FftWork> = std::cell::RefCell::new(FftWork::default());
}

/// Runs `f` with this thread's [`FftWork`], kept from call to call: a
/// layout's transforms then reuse the same few megabytes instead of
/// allocating (and page-faulting in) fresh ones each time. A nested call
/// gets an empty one.
pub(crate) fn with_work<R>(f: impl FnOnce(&mut FftWork) -> R) -> R {
    let mut work = WORK.with(std::cell::RefCell::take);
    let result = f(&mut work);
    WORK.with(|w| *w.borrow_mut() = work);
    result
}

/// The first `n` elements of `buffer`, growing it if needed.
fn prefix<T: Copy + Default>(buffer: &mut Vec<T>, n: usize) -> &mut [T] {
    if buffer.len() < n {
        buffer.resize(n, T::default());
    }
    &mut buffer[..n]
}

/// Planned forward and inverse 2-D real FFTs for one image size.
pub(crate) struct Fft2 {
    width: usize,
    height: usize,
    half_width: usize,
    row_forward: Arc<dyn RealToComplex<f32>>,
    row_inverse: Arc<dyn ComplexToReal<f32>>,
    column_forward: Arc<dyn Fft<f32>>,
    column_inverse: Arc<dyn Fft<f32>>,
}

impl Fft2 {
    pub(crate) fn new(
        width: usize,
        height: usize,
        real: &mut RealFftPlanner<f32>,
        complex: &mut FftPlanner<f32>,
    ) -> Fft2 {
        Fft2 {
            width,
            height,
            half_width: width / 2 + 1,
            row_forward: real.plan_fft_forward(width),
            row_inverse: real.plan_fft_inverse(width),
            column_forward: complex.plan_fft_forward(height),
            column_inverse: complex.plan_fft_inverse(height),
        }
    }

    /// Number of complex values in a spectrum of this size.
    pub(crate) fn spectrum_len(&self) -> usize {
        self.half_width * self.height
    }

    /// The unnormalised DFT of `image` (row-major, `width × height`).
    pub(crate) fn forward(&self, image: &[f32], spectrum: &mut [Complex32], work: &mut FftWork) {
        debug_assert_eq!(image.len(), self.width * self.height);
        let w = self.width;
        self.forward_fused(
            |y0, rows| rows.copy_from_slice(&image[y0 * w..y0 * w + rows.len()]),
            spectrum,
            |_, _| {},
            work,
        );
    }

    /// The DFT of an image that `fill(y0, rows)` writes a block of rows at
    /// a time (rows `y0..`, row-major, as many as `rows` holds), with each
    /// run of transformed columns handed to `consume(offset, columns)`
    /// (`columns` is `spectrum[offset..]` up to a whole number of columns)
    /// while it is still in cache. The same values as
    /// [`forward`](Self::forward) of the filled image, with neither the image
    /// nor the spectrum making a separate trip through memory.
    pub(crate) fn forward_fused(
        &self,
        mut fill: impl FnMut(usize, &mut [f32]),
        spectrum: &mut [Complex32],
        mut consume: impl FnMut(usize, &[Complex32]),
        work: &mut FftWork,
    ) {
        let (w, h, hw) = (self.width, self.height, self.half_width);
        debug_assert_eq!(spectrum.len(), hw * h);
        let mut pixels = std::mem::take(&mut work.row);
        let rows = prefix(&mut work.rows, hw * BLOCK_ROWS);
        let scratch = prefix(&mut work.scratch, self.row_forward.get_scratch_len());
        for y0 in (0..h).step_by(BLOCK_ROWS) {
            let n = BLOCK_ROWS.min(h - y0);
            let block = prefix(&mut pixels, w * n);
            fill(y0, block);
            self.forward_rows(block, y0, rows, scratch, spectrum);
        }
        work.row = pixels;
        let scratch = prefix(
            &mut work.scratch,
            self.column_forward.get_inplace_scratch_len(),
        );
        for (i, columns) in spectrum.chunks_mut(h * BLOCK_COLUMNS).enumerate() {
            self.column_forward.process_with_scratch(columns, scratch);
            consume(i * h * BLOCK_COLUMNS, columns);
        }
    }

    /// Transforms the rows of `pixels` (image rows `y0..`, which it leaves
    /// undefined) and stores their spectra in the transposed `spectrum`.
    fn forward_rows(
        &self,
        pixels: &mut [f32],
        y0: usize,
        rows: &mut [Complex32],
        scratch: &mut [Complex32],
        spectrum: &mut [Complex32],
    ) {
        let (w, h, hw) = (self.width, self.height, self.half_width);
        let n = pixels.len() / w;
        for (pixels, out) in pixels.chunks_exact_mut(w).zip(rows.chunks_exact_mut(hw)) {
            self.row_forward
                .process_with_scratch(pixels, out, scratch)
                .expect("row buffers are sized by the plan");
        }
        // spectrum[kx · h + y] = rows[(y − y0) · hw + kx]
        for (kx, column) in spectrum.chunks_exact_mut(h).enumerate() {
            for (j, c) in column[y0..y0 + n].iter_mut().enumerate() {
                *c = rows[j * hw + kx];
            }
        }
    }

    /// The inverse DFT of `spectrum`, divided by `width · height` (so that
    /// `inverse(forward(x)) == x`): a row-major `width × height` image.
    /// `spectrum` is used as scratch space and left undefined.
    pub(crate) fn inverse(&self, spectrum: &mut [Complex32], work: &mut FftWork) -> Vec<f32> {
        self.inverse_fused(|_, _| {}, spectrum, work)
    }

    /// As [`inverse`](Self::inverse) of the spectrum that
    /// `prepare(offset, columns)` makes a run of columns at a time
    /// (`columns` is `spectrum[offset..]` up to a whole number of columns),
    /// each transformed while it is still in cache.
    pub(crate) fn inverse_fused(
        &self,
        mut prepare: impl FnMut(usize, &mut [Complex32]),
        spectrum: &mut [Complex32],
        work: &mut FftWork,
    ) -> Vec<f32> {
        let (w, h, hw) = (self.width, self.height, self.half_width);
        debug_assert_eq!(spectrum.len(), hw * h);
        let scratch = prefix(
            &mut work.scratch,
            self.column_inverse.get_inplace_scratch_len(),
        );
        for (i, columns) in spectrum.chunks_mut(h * BLOCK_COLUMNS).enumerate() {
            prepare(i * h * BLOCK_COLUMNS, columns);
            self.column_inverse.process_with_scratch(columns, scratch);
        }
        let rows = prefix(&mut work.rows, hw * BLOCK_ROWS);
        let scratch = prefix(&mut work.scratch, self.row_inverse.get_scratch_len());
        let scale = 1.0 / (w * h) as f32;
        // Each block of rows is made in a small buffer and appended, so the
        // image is written once (not zeroed first).
        let mut image = Vec::with_capacity(w * h);
        let mut block = std::mem::take(&mut work.row);
        for y0 in (0..h).step_by(BLOCK_ROWS) {
            let n = BLOCK_ROWS.min(h - y0);
            let pixels = prefix(&mut block, w * n);
            // rows[(y − y0) · hw + kx] = spectrum[kx · h + y]
            for (kx, column) in spectrum.chunks_exact(h).enumerate() {
                for (j, &c) in column[y0..y0 + n].iter().enumerate() {
                    rows[j * hw + kx] = c;
                }
            }
            for (freqs, out) in rows.chunks_exact_mut(hw).zip(pixels.chunks_exact_mut(w)) {
                // The DC and Nyquist bins of a real signal are real; what is
                // left of their imaginary parts here is rounding error.
                freqs[0].im = 0.0;
                if w % 2 == 0 {
                    freqs[hw - 1].im = 0.0;
                }
                self.row_inverse
                    .process_with_scratch(freqs, out, scratch)
                    .expect("row buffers are sized by the plan and the DC/Nyquist bins are real");
                for v in out.iter_mut() {
                    *v *= scale;
                }
            }
            image.extend_from_slice(pixels);
        }
        work.row = block;
        image
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(w: usize, h: usize) -> Fft2 {
        Fft2::new(w, h, &mut RealFftPlanner::new(), &mut FftPlanner::new())
    }

    #[test]
    fn inverse_undoes_forward_for_odd_and_even_sizes() {
        for (w, h) in [(8, 8), (7, 5), (10, 3), (33, 64)] {
            let f = plan(w, h);
            let image: Vec<f32> = (0..w * h).map(|i| ((i * 37) % 101) as f32).collect();
            let mut spectrum = vec![Complex32::default(); f.spectrum_len()];
            let mut work = FftWork::default();
            f.forward(&image, &mut spectrum, &mut work);
            let back = f.inverse(&mut spectrum, &mut work);
            for (a, b) in image.iter().zip(&back) {
                assert!((a - b).abs() < 1e-3, "{w}×{h}: {a} vs {b}");
            }
        }
    }

    /// The DFT done the plain way: every row, a whole transposition, every
    /// column in one call.
    fn unblocked_forward(f: &Fft2, image: &[f32]) -> Vec<Complex32> {
        let (w, h, hw) = (f.width, f.height, f.half_width);
        let mut scratch = vec![Complex32::default(); f.row_forward.get_scratch_len()];
        let mut rows = vec![Complex32::default(); hw * h];
        let mut copy = image.to_vec();
        for (pixels, out) in copy.chunks_exact_mut(w).zip(rows.chunks_exact_mut(hw)) {
            f.row_forward
                .process_with_scratch(pixels, out, &mut scratch)
                .unwrap();
        }
        let mut spectrum: Vec<Complex32> =
            (0..hw * h).map(|i| rows[(i % h) * hw + i / h]).collect();
        f.column_forward.process(&mut spectrum);
        spectrum
    }

    #[test]
    fn the_blocked_forward_gives_the_same_bits_and_every_column_once() {
        for (w, h) in [(37, 50), (64, 16), (1024, 20)] {
            let f = plan(w, h);
            let image: Vec<f32> = (0..w * h).map(|i| ((i * 53) % 97) as f32 - 40.0).collect();
            let mut work = FftWork::default();
            let expected = unblocked_forward(&f, &image);
            let mut spectrum = vec![Complex32::default(); f.spectrum_len()];
            let mut consumed = vec![Complex32::default(); f.spectrum_len()];
            let mut calls = 0;
            f.forward_fused(
                |y0, rows| rows.copy_from_slice(&image[y0 * w..y0 * w + rows.len()]),
                &mut spectrum,
                |offset, columns| {
                    assert_eq!(offset % h, 0);
                    assert_eq!(columns.len() % h, 0);
                    consumed[offset..offset + columns.len()].copy_from_slice(columns);
                    calls += 1;
                },
                &mut work,
            );
            assert_eq!(calls, (w / 2 + 1).div_ceil(BLOCK_COLUMNS), "{w}×{h}");
            let bits = |s: &[Complex32]| -> Vec<(u32, u32)> {
                s.iter().map(|c| (c.re.to_bits(), c.im.to_bits())).collect()
            };
            assert_eq!(bits(&consumed), bits(&expected), "{w}×{h}");
            assert_eq!(bits(&spectrum), bits(&expected), "{w}×{h}");
        }
    }

    #[test]
    fn the_blocked_inverse_gives_the_same_bits_as_one_done_whole() {
        for (w, h) in [(37, 50), (1024, 20)] {
            let f = plan(w, h);
            let image: Vec<f32> = (0..w * h).map(|i| ((i * 29) % 83) as f32).collect();
            let mut work = FftWork::default();
            let spectrum = unblocked_forward(&f, &image);
            // The plain way: every column in one call, then the rows.
            let mut whole = spectrum.clone();
            f.column_inverse.process(&mut whole);
            let mut expected = vec![0.0; w * h];
            let mut scratch = vec![Complex32::default(); f.row_inverse.get_scratch_len()];
            for (y, out) in expected.chunks_exact_mut(w).enumerate() {
                let mut freqs: Vec<Complex32> =
                    (0..f.half_width).map(|kx| whole[kx * h + y]).collect();
                freqs[0].im = 0.0;
                if w % 2 == 0 {
                    freqs[f.half_width - 1].im = 0.0;
                }
                f.row_inverse
                    .process_with_scratch(&mut freqs, out, &mut scratch)
                    .unwrap();
                out.iter_mut().for_each(|v| *v *= 1.0 / (w * h) as f32);
            }
            // Blocked, with the spectrum made column by column.
            let mut blocked = vec![Complex32::default(); spectrum.len()];
            let back = f.inverse_fused(
                |offset, columns| {
                    columns.copy_from_slice(&spectrum[offset..offset + columns.len()]);
                },
                &mut blocked,
                &mut work,
            );
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&back), bits(&expected), "{w}×{h}");
        }
    }

    #[test]
    fn forward_matches_the_dft_definition() {
        let (w, h) = (6, 5);
        let f = plan(w, h);
        let image: Vec<f32> = (0..w * h).map(|i| (i as f32 * 0.7).sin()).collect();
        let mut spectrum = vec![Complex32::default(); f.spectrum_len()];
        f.forward(&image, &mut spectrum, &mut FftWork::default());
        for kx in 0..=w / 2 {
            for ky in 0..h {
                let mut sum = rustfft::num_complex::Complex64::default();
                for y in 0..h {
                    for x in 0..w {
                        let phase = -2.0
                            * std::f64::consts::PI
                            * ((kx * x) as f64 / w as f64 + (ky * y) as f64 / h as f64);
                        sum += rustfft::num_complex::Complex64::from_polar(
                            f64::from(image[y * w + x]),
                            phase,
                        );
                    }
                }
                let got = spectrum[kx * h + ky];
                assert!((f64::from(got.re) - sum.re).abs() < 1e-4);
                assert!((f64::from(got.im) - sum.im).abs() < 1e-4);
            }
        }
    }
}
