//! The stimulus images of a set, read and checked before the subject sits
//! down: each file's SHA-256 must be the manifest's, and each must be an
//! 8-bit grey PNG of the manifest's size. Decoded once, then uploaded to the
//! GPU by [`super::renderer`], so no trial waits on disk or decoding.

use std::path::Path;

use super::PresentError;
use crate::experiment::definition::StimulusSet;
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

/// Reads every image of `layouts` (all five conditions; the main and the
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

/// Margin around the target's bounding box in a preview cut-out, pixels.
pub const PREVIEW_MARGIN_PX: u32 = 12;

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

/// The target preview of `layout`: the set's `{layout}_target.png` when the
/// manifest lists it (checked against its SHA-256), else cut out of the
/// Original: the target's bounding box plus [`PREVIEW_MARGIN_PX`], pixels
/// outside the target outline set to `background_grey` (as the thesis
/// shows the search target, Figure 5-1a).
pub fn preview_image(
    stimuli: &StimulusSet,
    layout: &str,
    background_grey: u8,
) -> Result<StimulusImage, PresentError> {
    let m = &stimuli.manifest;
    let listed = m
        .layouts
        .iter()
        .find(|l| l.id == layout)
        .and_then(|l| l.target_preview.as_ref());
    if let Some(entry) = listed {
        let path = stimuli.dir.join(&entry.file);
        let bytes = verify_file(&stimuli.dir, &entry.file, &entry.sha256).map_err(verify_error)?;
        let decoded = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
            .map_err(|e| PresentError::ImageFormat {
                path: path.clone(),
                message: format!("not a readable PNG: {e}"),
            })?
            .into_luma8();
        return Ok(StimulusImage {
            file: preview_key(layout),
            width_px: decoded.width(),
            height_px: decoded.height(),
            pixels: decoded.into_raw(),
        });
    }
    let entry = m
        .image(layout, crate::condition::Condition::Original)
        .ok_or_else(|| PresentError::ImageFormat {
            path: stimuli.dir.clone(),
            message: format!(
                "no Original image of layout {layout:?} to cut the target preview from"
            ),
        })?;
    let path = stimuli.dir.join(&entry.file);
    let bytes = stimuli.verify(entry).map_err(verify_error)?;
    let pixels = decode_grey(&path, &bytes, m.width_px, m.height_px)?;
    Ok(cut_out(
        &pixels,
        m.width_px,
        m.height_px,
        &entry.target,
        background_grey,
        layout,
    ))
}

/// The target cut out of a `width_px × height_px` grey image.
#[must_use]
pub fn cut_out(
    pixels: &[u8],
    width_px: u32,
    height_px: u32,
    target: &crate::stimuli::manifest::Region,
    background_grey: u8,
    layout: &str,
) -> StimulusImage {
    let b = &target.bbox;
    let clampx = |v: f64| (v.max(0.0) as u32).min(width_px);
    let clampy = |v: f64| (v.max(0.0) as u32).min(height_px);
    let m = f64::from(PREVIEW_MARGIN_PX);
    let (x0, x1) = (clampx((b.x0 - m).floor()), clampx((b.x1 + m).ceil()));
    let (y0, y1) = (clampy((b.y0 - m).floor()), clampy((b.y1 + m).ceil()));
    let (w, h) = ((x1 - x0).max(1), (y1 - y0).max(1));
    let mut out = Vec::with_capacity((w * h) as usize);
    for y in y0..y0 + h {
        for x in x0..x0 + w {
            let inside = x < width_px
                && y < height_px
                && target.contains(f64::from(x) + 0.5, f64::from(y) + 0.5, 0.0);
            out.push(if inside {
                pixels[(y * width_px + x) as usize]
            } else {
                background_grey
            });
        }
    }
    StimulusImage {
        file: preview_key(layout),
        width_px: w,
        height_px: h,
        pixels: out,
    }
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
    fn a_cut_out_keeps_the_target_and_greys_the_rest() {
        let (w, h) = (60u32, 60u32);
        let pixels: Vec<u8> = (0..w * h).map(|i| (i % 251) as u8).collect();
        // A triangle: (20,15) (40,15) (20,35).
        let target = crate::stimuli::manifest::Region::from_polygon(vec![
            [20.0, 15.0],
            [40.0, 15.0],
            [20.0, 35.0],
        ]);
        let img = cut_out(&pixels, w, h, &target, 128, "L1");
        let m = PREVIEW_MARGIN_PX;
        assert_eq!((img.width_px, img.height_px), (20 + 2 * m, 20 + 2 * m));
        let at = |x: u32, y: u32| img.pixels[(y * img.width_px + x) as usize];
        // Inside the triangle near its right angle: the image's pixel.
        assert_eq!(at(m + 2, m + 2), pixels[((15 + 2) * w + 22) as usize]);
        // Beyond the hypotenuse and in the margin: background.
        assert_eq!(at(m + 18, m + 18), 128);
        assert_eq!(at(0, 0), 128);
        assert_eq!(img.file, "preview:L1");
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
