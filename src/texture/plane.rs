//! A two-dimensional array of `f32` samples, the currency of the texture code.

/// A row-major image of `f32` samples (grey levels 0–255 for images, any
/// real values for subbands and maps).
#[derive(Debug, Clone, PartialEq)]
pub struct Plane {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl Plane {
    /// Wraps `data` (row-major, `width × height` samples).
    ///
    /// # Panics
    /// If `data.len() != width * height`.
    #[must_use]
    pub fn new(width: usize, height: usize, data: Vec<f32>) -> Plane {
        assert_eq!(
            data.len(),
            width * height,
            "plane data has {} samples, expected {width}×{height}",
            data.len()
        );
        Plane {
            width,
            height,
            data,
        }
    }

    /// A plane with every sample equal to `value`.
    #[must_use]
    pub fn filled(width: usize, height: usize, value: f32) -> Plane {
        Plane::new(width, height, vec![value; width * height])
    }

    /// A plane whose sample at `(x, y)` is `f(x, y)`.
    #[must_use]
    pub fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize, usize) -> f32) -> Plane {
        let mut data = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                data.push(f(x, y));
            }
        }
        Plane::new(width, height, data)
    }

    /// Width in pixels.
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }

    /// `(width, height)` in pixels.
    #[must_use]
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// The samples, row-major.
    #[must_use]
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// The samples, row-major, for writing.
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// The samples, row-major, by value.
    #[must_use]
    pub fn into_data(self) -> Vec<f32> {
        self.data
    }

    /// The sample at column `x`, row `y`.
    ///
    /// # Panics
    /// If `(x, y)` lies outside the plane.
    #[must_use]
    pub fn get(&self, x: usize, y: usize) -> f32 {
        assert!(
            x < self.width && y < self.height,
            "({x}, {y}) outside {}×{}",
            self.width,
            self.height
        );
        self.data[y * self.width + x]
    }

    /// The sum of squares of all samples, accumulated in `f64`.
    #[must_use]
    pub fn energy(&self) -> f64 {
        self.data.iter().map(|&v| f64::from(v) * f64::from(v)).sum()
    }

    /// The mean of all samples, accumulated in `f64`.
    #[must_use]
    pub fn mean(&self) -> f64 {
        super::fastmath::sum_f64(&self.data) / self.data.len().max(1) as f64
    }

    /// The `width × height` window whose top-left sample is `(x, y)`.
    ///
    /// # Panics
    /// If the window is empty or reaches outside the plane.
    #[must_use]
    pub fn crop(&self, x: usize, y: usize, width: usize, height: usize) -> Plane {
        assert!(
            width > 0 && height > 0 && x + width <= self.width && y + height <= self.height,
            "window {width}×{height} at ({x}, {y}) outside {}×{}",
            self.width,
            self.height
        );
        let mut data = Vec::with_capacity(width * height);
        for row in self.data[y * self.width..]
            .chunks_exact(self.width)
            .take(height)
        {
            data.extend_from_slice(&row[x..x + width]);
        }
        Plane::new(width, height, data)
    }

    /// The plane's symmetric extension to twice its width and height: the
    /// plane, its mirror image to the right, and both mirrored below
    /// (`[P, flip_x(P); flip_y(P), flip_xy(P)]`). A transform that treats
    /// the plane as periodic (an FFT) sees the result as the plane with
    /// whole-sample reflecting boundaries: every edge meets its own mirror
    /// image, never the opposite edge.
    #[must_use]
    pub fn mirrored_twice(&self) -> Plane {
        let (w, h) = self.size();
        let mut data = Vec::with_capacity(4 * w * h);
        let rows = self.data.chunks_exact(w);
        for row in rows.clone().chain(rows.rev()) {
            data.extend_from_slice(row);
            data.extend(row.iter().rev());
        }
        Plane::new(2 * w, 2 * h, data)
    }

    /// Copies `patch` into this plane with its top-left sample at `(x, y)`.
    ///
    /// # Panics
    /// If the patch reaches outside the plane.
    pub fn paste(&mut self, patch: &Plane, x: usize, y: usize) {
        let (w, h) = patch.size();
        assert!(
            x + w <= self.width && y + h <= self.height,
            "patch {w}×{h} at ({x}, {y}) outside {}×{}",
            self.width,
            self.height
        );
        for (row, source) in patch.data.chunks_exact(w).enumerate() {
            let start = (y + row) * self.width + x;
            self.data[start..start + w].copy_from_slice(source);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn numbered(w: usize, h: usize) -> Plane {
        Plane::from_fn(w, h, |x, y| (y * 10 + x) as f32)
    }

    #[test]
    fn a_crop_is_the_window_and_pasting_it_back_restores_the_plane() {
        let p = numbered(5, 4);
        let c = p.crop(1, 2, 3, 2);
        assert_eq!(c.data(), &[21.0, 22.0, 23.0, 31.0, 32.0, 33.0]);
        let mut q = Plane::filled(5, 4, -1.0);
        q.paste(&c, 1, 2);
        assert_eq!(q.get(1, 2), 21.0);
        assert_eq!(q.get(3, 3), 33.0);
        assert_eq!(q.get(0, 2), -1.0);
        assert_eq!(q.get(4, 3), -1.0);
    }

    #[test]
    fn the_mirrored_plane_reflects_every_edge_onto_itself() {
        let p = numbered(3, 2);
        let m = p.mirrored_twice();
        assert_eq!(m.size(), (6, 4));
        assert_eq!(m.crop(0, 0, 3, 2), p);
        for y in 0..4 {
            for x in 0..6 {
                // Reflection about the right and bottom edges, and the
                // periodic wrap: the last column meets the first.
                assert_eq!(m.get(x, y), m.get(5 - x, y), "({x}, {y})");
                assert_eq!(m.get(x, y), m.get(x, 3 - y), "({x}, {y})");
            }
        }
        assert_eq!(m.get(3, 0), p.get(2, 0));
        assert_eq!(m.get(0, 2), p.get(0, 1));
    }
}
