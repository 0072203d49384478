//! Reading images as grey levels and writing 8-bit grey PNGs.
//!
//! Every image the program reads goes through here: photographs, masks
//! and `emphasize`'s input through [`read_luma`] (or [`decode_luma`], for
//! bytes already read and hashed, such as the experiment's `[preview]
//! image`); the stimulus set's own
//! 8-bit grey PNGs (stimuli, target previews), read and hash-checked by
//! [`crate::stimuli::set::verify_file`], through [`decode_grey8_png`].
//! [`read_luma`] applies [`ReadLimits`] before any pixel
//! is decoded (so a tiny file that claims 20000×20000 pixels is a one-line
//! error, not an allocation abort) and honours the EXIF orientation of
//! JPEGs (phone photographs are mostly stored rotated, with a tag).
//!
//! Writes go through [`crate::atomic`], so a failed or interrupted write
//! never leaves a partial image, and files get the user's umask.

use std::path::{Path, PathBuf};

use image::{ColorType, DynamicImage, ImageDecoder, ImageEncoder, ImageReader};

use crate::texture::Plane;

/// Why an image could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ImageIoError {
    /// The file could not be opened or decoded.
    #[error("reading image {path}: {message}")]
    Read {
        /// The image's path.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The image is larger than the reader admits.
    #[error(
        "reading image {path}: {width_px}×{height_px} pixels is more than the limit of {limit} \
         (raise it with --max-megapixels)"
    )]
    TooLarge {
        /// The image's path.
        path: PathBuf,
        /// Width the file declares.
        width_px: u32,
        /// Height the file declares.
        height_px: u32,
        /// The limit, in words.
        limit: String,
    },
    /// The file could not be written.
    #[error("writing image {path}: {message}")]
    Write {
        /// The image's path.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// Bounds on the images [`read_luma`] accepts, checked on the file's header
/// before decoding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReadLimits {
    /// Largest width or height, pixels.
    pub max_side_px: u32,
    /// Largest number of pixels.
    pub max_pixels: u64,
}

/// Default pixel limit: 64 megapixels, which admits any 50-megapixel camera.
pub const DEFAULT_MAX_MEGAPIXELS: f64 = 64.0;
/// The pixel limit a user may set, megapixels.
pub const MEGAPIXELS_RANGE: crate::range::InRange<f64> =
    crate::range::InRange::from_to(0.01, 1000.0, "megapixels");
/// Default side limit: wide enough for a 64-megapixel 3:1 panorama.
pub const DEFAULT_MAX_SIDE_PX: u32 = 16_384;
/// Largest width or height the pixel limit can be raised to (the pyramid's
/// FFTs and the texture maps grow with it).
pub const MAX_MAX_SIDE_PX: u32 = 65_535;

impl Default for ReadLimits {
    fn default() -> Self {
        ReadLimits::from_megapixels(DEFAULT_MAX_MEGAPIXELS)
    }
}

impl ReadLimits {
    /// Limits admitting `megapixels` million pixels, with the default side
    /// limit (or the side of a square of that area, if larger).
    #[must_use]
    pub fn from_megapixels(megapixels: f64) -> ReadLimits {
        let max_pixels = (megapixels.max(0.0) * 1e6) as u64;
        let square = (max_pixels as f64).sqrt() as u32;
        ReadLimits {
            max_side_px: DEFAULT_MAX_SIDE_PX.max(square).min(MAX_MAX_SIDE_PX),
            max_pixels,
        }
    }

    fn admits(&self, width: u32, height: u32) -> bool {
        width <= self.max_side_px
            && height <= self.max_side_px
            && u64::from(width) * u64::from(height) <= self.max_pixels
    }

    fn describe(&self) -> String {
        format!(
            "{:.1} megapixels and {} pixels a side",
            self.max_pixels as f64 / 1e6,
            self.max_side_px
        )
    }

    /// The decoder's own limit: memory for the largest admitted image at 16
    /// bits per channel with alpha. (Sizes are checked by [`read_luma`]
    /// itself, so that the error can name them.)
    fn decoder_limits(&self) -> image::Limits {
        let mut limits = image::Limits::default();
        limits.max_alloc = Some(self.max_pixels.saturating_mul(8).max(64 << 20));
        limits
    }
}

/// Rec. 709 luma weights (on the stored, gamma-encoded values).
const LUMA_709: [f32; 3] = [0.2126, 0.7152, 0.0722];

/// Reads an image in any format the `image` crate decodes, turned upright
/// by its EXIF orientation, as luma (Rec. 709 weights on the stored values)
/// in grey levels 0–255. Grey 8-bit images convert exactly; colour and
/// deeper ones keep their precision (no rounding to 8 bits). Alpha is
/// ignored.
///
/// # Errors
/// [`ImageIoError::TooLarge`] when the header declares more than `limits`
/// admit; [`ImageIoError::Read`] naming the file for anything else.
pub fn read_luma(path: &Path, limits: &ReadLimits) -> Result<Plane, ImageIoError> {
    Ok(read_luma_hashed(path, limits)?.0)
}

/// Largest image file read, bytes: room for an uncompressed 16-bit RGBA
/// image at the largest pixel limit the side limit allows in practice.
pub const MAX_IMAGE_FILE_BYTES: u64 = 1 << 30;

/// As [`read_luma`], also returning the SHA-256 (lower-case hex) of the
/// file's bytes: the bytes are read once, at most
/// [`MAX_IMAGE_FILE_BYTES`] of them and only from a regular file, then
/// hashed and decoded, so the hash is that of the image decoded.
///
/// # Errors
/// As [`read_luma`]; also a path that is not a regular file (a device, a
/// FIFO) or a file larger than the bound.
pub fn read_luma_hashed(path: &Path, limits: &ReadLimits) -> Result<(Plane, String), ImageIoError> {
    let bytes = crate::bounded::read_file(path, MAX_IMAGE_FILE_BYTES).map_err(|message| {
        ImageIoError::Read {
            path: path.to_path_buf(),
            message,
        }
    })?;
    let sha256 = crate::provenance::sha256_hex(&bytes);
    Ok((decode_luma(path, &bytes, limits)?, sha256))
}

/// Decodes `bytes`, the content of `path` read by the caller, as
/// [`read_luma`] does: `limits` checked on the header before any pixel is
/// decoded, turned upright by the EXIF orientation, Rec. 709 luma.
///
/// # Errors
/// As [`read_luma`].
pub fn decode_luma(path: &Path, bytes: &[u8], limits: &ReadLimits) -> Result<Plane, ImageIoError> {
    let read_error = |message: String| ImageIoError::Read {
        path: path.to_path_buf(),
        message,
    };
    let mut reader = ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| read_error(e.to_string()))?;
    reader.limits(limits.decoder_limits());
    let mut decoder = reader.into_decoder().map_err(|e| match e {
        image::ImageError::Limits(_) => read_error(format!(
            "it needs more memory than the limit of {} allows (raise it with --max-megapixels)",
            limits.describe()
        )),
        other => read_error(other.to_string()),
    })?;
    let (w, h) = decoder.dimensions();
    if !limits.admits(w, h) {
        return Err(ImageIoError::TooLarge {
            path: path.to_path_buf(),
            width_px: w,
            height_px: h,
            limit: limits.describe(),
        });
    }
    let orientation = decoder
        .orientation()
        .map_err(|e| read_error(format!("reading its orientation: {e}")))?;
    let mut image = DynamicImage::from_decoder(decoder).map_err(|e| read_error(e.to_string()))?;
    image.apply_orientation(orientation);
    Ok(luma(&image))
}

/// An 8-bit grey image: `width_px × height_px` grey levels, row-major, no
/// padding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GreyImage {
    /// Width in pixels.
    pub width_px: u32,
    /// Height in pixels.
    pub height_px: u32,
    /// The grey levels.
    pub pixels: Vec<u8>,
}

/// Decodes `bytes`, the content of `path`, as an 8-bit grey PNG — what
/// every image of a stimulus set is ([`write_gray_png`] wrote it) — within
/// the default [`ReadLimits`]. The caller read the bytes (bounded) and
/// checked their hash; any other kind of image is refused, not converted.
///
/// # Errors
/// [`ImageIoError::Read`] naming the file: not a PNG, not 8-bit grey, or
/// larger than the limits.
pub fn decode_grey8_png(path: &Path, bytes: &[u8]) -> Result<GreyImage, ImageIoError> {
    let read_error = |message: String| ImageIoError::Read {
        path: path.to_path_buf(),
        message,
    };
    let mut reader = ImageReader::with_format(std::io::Cursor::new(bytes), image::ImageFormat::Png);
    reader.limits(ReadLimits::default().decoder_limits());
    let decoded = reader
        .decode()
        .map_err(|e| read_error(format!("not a readable PNG: {e}")))?;
    let DynamicImage::ImageLuma8(grey) = decoded else {
        return Err(read_error(format!(
            "{:?} pixels; the images of a stimulus set are 8-bit greyscale",
            decoded.color()
        )));
    };
    Ok(GreyImage {
        width_px: grey.width(),
        height_px: grey.height(),
        pixels: grey.into_raw(),
    })
}

/// Luma of a decoded image, grey levels 0–255.
fn luma(image: &DynamicImage) -> Plane {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let weighted = |r: f32, g: f32, b: f32| LUMA_709[0] * r + LUMA_709[1] * g + LUMA_709[2] * b;
    let data: Vec<f32> = match image {
        DynamicImage::ImageLuma8(i) => i.as_raw().iter().map(|&v| f32::from(v)).collect(),
        DynamicImage::ImageLumaA8(i) => i
            .as_raw()
            .chunks_exact(2)
            .map(|p| f32::from(p[0]))
            .collect(),
        DynamicImage::ImageRgb8(i) => i
            .as_raw()
            .chunks_exact(3)
            .map(|p| weighted(f32::from(p[0]), f32::from(p[1]), f32::from(p[2])))
            .collect(),
        DynamicImage::ImageRgba8(i) => i
            .as_raw()
            .chunks_exact(4)
            .map(|p| weighted(f32::from(p[0]), f32::from(p[1]), f32::from(p[2])))
            .collect(),
        DynamicImage::ImageLuma16(i) => i
            .as_raw()
            .iter()
            .map(|&v| f32::from(v) * (255.0 / 65535.0))
            .collect(),
        DynamicImage::ImageLumaA16(i) => i
            .as_raw()
            .chunks_exact(2)
            .map(|p| f32::from(p[0]) * (255.0 / 65535.0))
            .collect(),
        other => other
            .to_rgb32f()
            .as_raw()
            .chunks_exact(3)
            .map(|p| 255.0 * weighted(p[0], p[1], p[2]))
            .collect(),
    };
    Plane::new(w, h, data)
}

/// Encodes `pixels` (row-major, `width × height`) as an 8-bit grey PNG.
///
/// # Errors
/// A pixel count that does not match the size, or a size PNG cannot hold;
/// the message says which (the caller names the file).
pub fn encode_gray_png(width: usize, height: usize, pixels: &[u8]) -> Result<Vec<u8>, String> {
    if pixels.len() != width * height {
        return Err(format!(
            "{} pixels given for a {width}×{height} image",
            pixels.len()
        ));
    }
    let (w, h) = (
        u32::try_from(width).map_err(|e| e.to_string())?,
        u32::try_from(height).map_err(|e| e.to_string())?,
    );
    let mut bytes = Vec::with_capacity(pixels.len() / 2 + 1024);
    image::codecs::png::PngEncoder::new(&mut bytes)
        .write_image(pixels, w, h, ColorType::L8.into())
        .map_err(|e| e.to_string())?;
    Ok(bytes)
}

/// Writes `pixels` (row-major, `width × height`) as an 8-bit grey PNG,
/// atomically ([`crate::atomic::write_file`]).
///
/// # Errors
/// [`ImageIoError::Write`] naming the file.
pub fn write_gray_png(
    path: &Path,
    width: usize,
    height: usize,
    pixels: &[u8],
) -> Result<(), ImageIoError> {
    let write_error = |message: String| ImageIoError::Write {
        path: path.to_path_buf(),
        message,
    };
    let bytes = encode_gray_png(width, height, pixels).map_err(write_error)?;
    crate::atomic::write_file(path, &bytes).map_err(|e| ImageIoError::Write {
        path: path.to_path_buf(),
        message: e.error.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> ReadLimits {
        ReadLimits::default()
    }

    #[test]
    fn grey_png_round_trips_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.png");
        let pixels: Vec<u8> = (0..=255u8).cycle().take(31 * 17).collect();
        write_gray_png(&path, 31, 17, &pixels).unwrap();
        let plane = read_luma(&path, &limits()).unwrap();
        assert_eq!(plane.size(), (31, 17));
        assert!(plane
            .data()
            .iter()
            .zip(&pixels)
            .all(|(&a, &b)| a == f32::from(b)));
        // No temporary file left behind.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn colour_is_rec709_luma_without_rounding() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.png");
        image::RgbImage::from_pixel(2, 1, image::Rgb([10, 200, 31]))
            .save(&path)
            .unwrap();
        let plane = read_luma(&path, &limits()).unwrap();
        let expected = 0.2126 * 10.0 + 0.7152 * 200.0 + 0.0722 * 31.0;
        assert!(
            (plane.get(1, 0) - expected).abs() < 1e-4,
            "{}",
            plane.get(1, 0)
        );
    }

    #[test]
    fn sixteen_bit_grey_keeps_its_precision() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g16.png");
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(3, 2, image::Luma([32_896]))
            .save(&path)
            .unwrap();
        let plane = read_luma(&path, &limits()).unwrap();
        assert!((plane.get(0, 0) - 32_896.0 * 255.0 / 65_535.0).abs() < 1e-3);
    }

    #[test]
    fn images_above_the_limit_are_refused_before_decoding() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("big.png");
        image::GrayImage::new(300, 200).save(&path).unwrap();
        let small = ReadLimits {
            max_side_px: 1000,
            max_pixels: 50_000,
        };
        let err = read_luma(&path, &small).unwrap_err();
        assert!(
            matches!(err, ImageIoError::TooLarge { width_px: 300, .. }),
            "{err}"
        );
        assert!(err.to_string().contains("big.png"), "{err}");
        assert!(ReadLimits::default().admits(8_660, 5_773), "50 MP, 3:2");
    }

    #[test]
    fn missing_and_undecodable_files_name_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("nope.png");
        assert!(read_luma(&missing, &limits())
            .unwrap_err()
            .to_string()
            .contains("nope.png"));
        let junk = dir.path().join("junk.png");
        std::fs::write(&junk, b"not an image").unwrap();
        assert!(read_luma(&junk, &limits())
            .unwrap_err()
            .to_string()
            .contains("junk.png"));
    }

    #[test]
    fn a_failed_write_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("plain"), b"").unwrap();
        let path = dir.path().join("plain").join("x.png");
        assert!(write_gray_png(&path, 2, 2, &[0; 4]).is_err());
        assert!(!path.exists());
        assert!(write_gray_png(&dir.path().join("y.png"), 2, 2, &[0; 3]).is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
