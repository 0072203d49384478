//! Reading images as grey levels and writing 8-bit grey PNGs.
//!
//! Writes go to a temporary file beside the target and are renamed into
//! place, so a failed or interrupted write never leaves a partial image.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use image::{ColorType, DynamicImage, ImageEncoder, ImageReader};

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
    /// The file could not be written.
    #[error("writing image {path}: {message}")]
    Write {
        /// The image's path.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// Reads an image in any format the `image` crate decodes and converts it to
/// luma (Rec. 709 weights on the stored values), as grey levels 0–255. 8-bit
/// images convert exactly; deeper ones keep their precision.
///
/// # Errors
/// [`ImageIoError::Read`] naming the file.
pub fn read_luma(path: &Path) -> Result<Plane, ImageIoError> {
    let read_error = |message: String| ImageIoError::Read {
        path: path.to_path_buf(),
        message,
    };
    let image = ImageReader::open(path)
        .map_err(|e| read_error(e.to_string()))?
        .with_guessed_format()
        .map_err(|e| read_error(e.to_string()))?
        .decode()
        .map_err(|e| read_error(e.to_string()))?;
    let (w, h) = (image.width() as usize, image.height() as usize);
    let is_8_bit = matches!(
        image,
        DynamicImage::ImageLuma8(_)
            | DynamicImage::ImageLumaA8(_)
            | DynamicImage::ImageRgb8(_)
            | DynamicImage::ImageRgba8(_)
    );
    let data = if is_8_bit {
        image
            .to_luma8()
            .into_raw()
            .into_iter()
            .map(f32::from)
            .collect()
    } else {
        image
            .to_luma32f()
            .into_raw()
            .into_iter()
            .map(|v| v * 255.0)
            .collect()
    };
    Ok(Plane::new(w, h, data))
}

/// Writes `pixels` (row-major, `width × height`) as an 8-bit grey PNG,
/// atomically: to a temporary file in the same folder, then renamed.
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
    if pixels.len() != width * height {
        return Err(write_error(format!(
            "{} pixels given for a {width}×{height} image",
            pixels.len()
        )));
    }
    let (w, h) = (
        u32::try_from(width).map_err(|e| write_error(e.to_string()))?,
        u32::try_from(height).map_err(|e| write_error(e.to_string()))?,
    );
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let temp = tempfile::Builder::new()
        .prefix(".texsearch-")
        .suffix(".png.tmp")
        .tempfile_in(folder)
        .map_err(|e| {
            write_error(format!(
                "creating a temporary file in {}: {e}",
                folder.display()
            ))
        })?;
    {
        let mut out = BufWriter::new(temp.as_file());
        image::codecs::png::PngEncoder::new(&mut out)
            .write_image(pixels, w, h, ColorType::L8.into())
            .map_err(|e| write_error(e.to_string()))?;
        out.flush().map_err(|e| write_error(e.to_string()))?;
    }
    temp.as_file()
        .sync_all()
        .map_err(|e| write_error(e.to_string()))?;
    temp.persist(path)
        .map_err(|e| write_error(e.error.to_string()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grey_png_round_trips_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.png");
        let pixels: Vec<u8> = (0..=255u8).cycle().take(31 * 17).collect();
        write_gray_png(&path, 31, 17, &pixels).unwrap();
        let plane = read_luma(&path).unwrap();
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
    fn missing_and_undecodable_files_name_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("nope.png");
        assert!(read_luma(&missing)
            .unwrap_err()
            .to_string()
            .contains("nope.png"));
        let junk = dir.path().join("junk.png");
        std::fs::write(&junk, b"not an image").unwrap();
        assert!(read_luma(&junk)
            .unwrap_err()
            .to_string()
            .contains("junk.png"));
    }

    #[test]
    fn a_failed_write_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("missing-folder").join("x.png");
        assert!(write_gray_png(&path, 2, 2, &[0; 4]).is_err());
        assert!(!path.exists());
    }
}
