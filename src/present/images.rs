//! The stimulus images of a set, read and checked before the subject sits
//! down: each file's SHA-256 must be the manifest's, and each must be an
//! 8-bit grey PNG of the manifest's size. Decoded once, then uploaded to the
//! GPU by [`super::renderer`], so no trial waits on disk or decoding.

use std::path::Path;

use super::PresentError;
use crate::experiment::definition::StimulusSet;
use crate::imageio::{decode_grey8_png, ImageIoError};
use crate::stimuli::set::{verify_file, VerifyError};

/// One decoded stimulus: 8-bit grey pixels, row-major, no padding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StimulusImage {
    /// Image file, relative to the stimulus set (as the schedule names it).
    pub file: String,
    /// Width in pixels.
    pub width_px: u32,
    /// Height in pixels.
    pub height_px: u32,
    /// `width_px × height_px` grey values.
    pub pixels: Vec<u8>,
}

/// Reads every image of `layouts` (every condition of the set; the main and the
/// practice layouts), checking each against the manifest.
pub fn load_images(
    stimuli: &StimulusSet,
    layouts: &[String],
) -> Result<Vec<StimulusImage>, PresentError> {
    let m = &stimuli.manifest;
    m.images
        .iter()
        .filter(|entry| layouts.contains(&entry.layout))
        .map(|entry| {
            let path = stimuli.dir.join(&entry.file);
            let bytes = stimuli.verify(entry).map_err(verify_error)?;
            decode_grey(&path, &bytes, m.width_px, m.height_px).map(|pixels| StimulusImage {
                file: entry.file.clone(),
                width_px: m.width_px,
                height_px: m.height_px,
                pixels,
            })
        })
        .collect()
}

/// The key under which `layout`'s target preview is uploaded and drawn.
#[must_use]
pub fn preview_key(layout: &str) -> String {
    format!("preview:{layout}")
}

/// The key under which the experiment's own preview image
/// (`[preview] image`) is uploaded and drawn. No layout's key
/// ([`preview_key`]) can equal it: layout ids hold no `/`.
pub const PREVIEW_IMAGE_KEY: &str = "preview:/image";

/// The key of the image a preview screen shows: the experiment's own image
/// when the screen names one, else `layout`'s target.
#[must_use]
pub fn preview_key_for(layout: Option<&str>, image: Option<&str>) -> String {
    match image {
        Some(_) => PREVIEW_IMAGE_KEY.to_string(),
        None => preview_key(layout.unwrap_or_default()),
    }
}

/// The experiment's own preview image, read now as 8-bit grey levels and
/// checked to be the file hashed when the experiment was read.
///
/// # Errors
/// [`PresentError::PreviewImage`] when it cannot be read or has changed.
pub fn named_preview_image(
    image: &crate::experiment::definition::PreviewImage,
) -> Result<StimulusImage, PresentError> {
    let (width_px, height_px, pixels) = image.read_grey_u8()?;
    Ok(StimulusImage {
        file: PREVIEW_IMAGE_KEY.to_string(),
        width_px,
        height_px,
        pixels,
    })
}

/// The target preview of `layout`: the set's `{layout}_target.png`, which
/// the manifest lists (checked against its SHA-256). A set without one is
/// refused ([`crate::stimuli::set::MissingPreview`]), as the online server
/// refuses it: the preview has one source, `texsearch generate`.
pub fn preview_image(stimuli: &StimulusSet, layout: &str) -> Result<StimulusImage, PresentError> {
    let entry = stimuli.target_preview(layout)?;
    let path = stimuli.dir.join(&entry.file);
    let bytes = verify_file(&stimuli.dir, &entry.file, &entry.sha256).map_err(verify_error)?;
    let decoded = decode_grey8_png(&path, &bytes).map_err(format_error)?;
    Ok(StimulusImage {
        file: preview_key(layout),
        width_px: decoded.width_px,
        height_px: decoded.height_px,
        pixels: decoded.pixels,
    })
}

/// The presenter's error for an image that is not the one the manifest lists.
fn verify_error(e: VerifyError) -> PresentError {
    match e {
        VerifyError::Read { path, error } => PresentError::ImageIo {
            path,
            source: error,
        },
        VerifyError::Changed {
            path,
            expected,
            found,
        } => PresentError::ImageChanged {
            path,
            expected,
            found,
        },
    }
}

/// The presenter's error for an image that is not an 8-bit grey PNG.
fn format_error(e: ImageIoError) -> PresentError {
    let whole = e.to_string();
    match e {
        ImageIoError::Read { path, message } | ImageIoError::Write { path, message } => {
            PresentError::ImageFormat { path, message }
        }
        ImageIoError::TooLarge { path, .. } => PresentError::ImageFormat {
            path,
            message: whole,
        },
    }
}

/// Decodes `bytes` as an 8-bit grey PNG of exactly `width_px × height_px`.
fn decode_grey(
    path: &Path,
    bytes: &[u8],
    width_px: u32,
    height_px: u32,
) -> Result<Vec<u8>, PresentError> {
    let grey = decode_grey8_png(path, bytes).map_err(format_error)?;
    if (grey.width_px, grey.height_px) != (width_px, height_px) {
        return Err(PresentError::ImageFormat {
            path: path.to_path_buf(),
            message: format!(
                "{}×{} px, the manifest says {width_px}×{height_px}",
                grey.width_px, grey.height_px
            ),
        });
    }
    Ok(grey.pixels)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png(img: &image::DynamicImage) -> Vec<u8> {
        let mut out = std::io::Cursor::new(Vec::new());
        img.write_to(&mut out, image::ImageFormat::Png).unwrap();
        out.into_inner()
    }

    #[test]
    fn grey_png_decodes_to_its_exact_values() {
        let img = image::GrayImage::from_fn(3, 2, |x, y| image::Luma([(x * 100 + y) as u8]));
        let bytes = png(&image::DynamicImage::ImageLuma8(img.clone()));
        let pixels = decode_grey(Path::new("a.png"), &bytes, 3, 2).unwrap();
        assert_eq!(pixels, img.into_raw());
    }

    #[test]
    fn colour_and_wrong_size_are_refused() {
        let rgb = image::DynamicImage::ImageRgb8(image::RgbImage::new(3, 2));
        let err = decode_grey(Path::new("a.png"), &png(&rgb), 3, 2).unwrap_err();
        assert!(err.to_string().contains("8-bit greyscale"), "{err}");
        let grey = image::DynamicImage::ImageLuma8(image::GrayImage::new(4, 2));
        let err = decode_grey(Path::new("a.png"), &png(&grey), 3, 2).unwrap_err();
        assert!(err.to_string().contains("4×2 px"), "{err}");
    }
}
