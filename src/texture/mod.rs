//! The image science of texture-power-map emphasis (Su 2005, chapter 3):
//! the frequency-domain steerable pyramid, Gaussian blur with reflecting
//! borders, and the power-map manipulation of Figure 3-1.
//!
//! Everything here is a pure function of image buffers ([`Plane`]s of
//! `f32` grey levels): no files, no global state. Reading and writing
//! images lives in [`crate::imageio`].
//!
//! ```
//! use texsearch::texture::{example, quantize_u8, EmphasisParams, PowerMapAnalysis};
//! let (image, mask) = example::two_textures(128, 96);
//! let analysis = PowerMapAnalysis::new(&image, &EmphasisParams::default())?;
//! // ks = +2 inside the mask: the patch's texture variation is increased.
//! let mut ks = mask.clone();
//! ks.data_mut().iter_mut().for_each(|m| *m *= 2.0);
//! let emphasised = quantize_u8(&analysis.synthesize(&ks)?);
//! assert_eq!(emphasised.pixels.len(), 128 * 96);
//! # Ok::<(), texsearch::texture::TextureError>(())
//! ```

mod blur;
mod emphasis;
pub mod example;
mod fastmath;
mod fft2;
mod plane;
mod pyramid;
mod resample;

pub use blur::{gaussian_blur, GaussianBlur};
pub use emphasis::{
    clamped_high_pass, downsample_area, log_power_map, quantize_u8, soft_clamp, EmphasisParams,
    PowerMapAnalysis, Quantized, CLAMP, CLAMP_RANGE, KS_RANGE, POWER_FLOOR_REL, SIGMA_HIGH_PX,
    SIGMA_LOW_PX, SIGMA_PX_RANGE,
};
pub use plane::Plane;
pub use pyramid::{max_height, SteerablePyramid, ORIENTATIONS};
pub use resample::{resample, Resampling};

/// Why a texture operation could not be carried out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TextureError {
    /// The image is too small for the requested pyramid height.
    #[error(
        "a {width}×{height} image allows a pyramid height of at most {max} \
         (floor(log2(min side)) − 2), {requested} requested"
    )]
    TooSmall {
        /// Image width in pixels.
        width: usize,
        /// Image height in pixels.
        height: usize,
        /// Requested number of levels.
        requested: usize,
        /// Largest number of levels the size allows.
        max: usize,
    },
    /// A parameter is out of range or not finite.
    #[error("{name} must be {expected}, got {value}")]
    InvalidParameter {
        /// The parameter's name.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// Two planes that must have the same size do not.
    #[error("{what} is {}×{}, expected {}×{}", found.0, found.1, expected.0, expected.1)]
    SizeMismatch {
        /// What has the wrong size.
        what: &'static str,
        /// The size expected, `(width, height)`.
        expected: (usize, usize),
        /// The size found, `(width, height)`.
        found: (usize, usize),
    },
}
