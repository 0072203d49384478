//! The stimulus images of a set, read and checked before the subject sits
//! down: each file's SHA-256 must be the manifest's, and each must be an
//! 8-bit grey PNG of the manifest's size. Decoded once, then uploaded to the
//! GPU by [`super::renderer`], so no trial waits on disk or decoding.

use std::path::Path;

use super::PresentError;
use crate::experiment::definition::StimulusSet;
use crate::stimuli::set::VerifyError;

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

/// Reads every image of every layout the experiment uses (all five
/// conditions), checking each against the manifest.
pub fn load_images(stimuli: &StimulusSet) -> Result<Vec<StimulusImage>, PresentError> {
    let m = &stimuli.manifest;
    m.images
        .iter()
        .filter(|entry| stimuli.layouts.contains(&entry.layout))
        .map(|entry| {
            let path = stimuli.dir.join(&entry.file);
            let bytes = stimuli.verify(entry).map_err(|e| match e {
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
            })?;
            decode_grey(&path, &bytes, m.width_px, m.height_px).map(|pixels| StimulusImage {
                file: entry.file.clone(),
                width_px: m.width_px,
                height_px: m.height_px,
                pixels,
            })
        })
        .collect()
}

/// Decodes `bytes` as an 8-bit grey PNG of exactly `width_px × height_px`.
fn decode_grey(
    path: &Path,
    bytes: &[u8],
    width_px: u32,
    height_px: u32,
) -> Result<Vec<u8>, PresentError> {
    let format_error = |message: String| PresentError::ImageFormat {
        path: path.to_path_buf(),
        message,
    };
    let decoded = image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
        .map_err(|e| format_error(format!("not a readable PNG: {e}")))?;
    let image::DynamicImage::ImageLuma8(grey) = decoded else {
        return Err(format_error(format!(
            "{:?} pixels; stimuli must be 8-bit greyscale",
            decoded.color()
        )));
    };
    if grey.dimensions() != (width_px, height_px) {
        return Err(format_error(format!(
            "{}×{} px, the manifest says {width_px}×{height_px}",
            grey.width(),
            grey.height()
        )));
    }
    Ok(grey.into_raw())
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
