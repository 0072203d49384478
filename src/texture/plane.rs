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
}
