//! What each screen looks like, independent of the GPU: the greys, where
//! text blocks and the calibration dot go (the words are
//! [`crate::experiment::texts`]'s). [`super::renderer`] draws what this
//! module describes.
//!
//! - Instructions, pause, end, feedback, break: a block of text (ink on the
//!   background grey), centred on the screen.
//! - Consent: the consent text (Markdown: headings larger and bold, list
//!   bullets, emphasis) from the scrolled-to part on, top aligned, as many
//!   parts as fit, with the keys' line (`[texts] consent_keys_lab`) at the
//!   bottom.
//! - Preview: the stimulus set's target preview, or the experiment's own
//!   preview image,
//!   centred above the middle ([`preview_rect`]: native size, scaled down
//!   with its aspect ratio kept when larger than the preview area), its
//!   line of text below it.
//! - Calibration: a disc of `calibration.dot_radius_px` centred on the
//!   screen centre the trial machine hit-tests against.
//! - Stimulus: the image in the rectangle [`Rect::for_stimulus`] gives,
//!   on the background grey.

use crate::experiment::definition::{CalibrationSettings, DisplaySettings};
use crate::experiment::trial::Rect;

/// The text screens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TextScreen {
    /// The experiment's instructions.
    Instructions,
    /// The pause screen.
    Pause,
    /// The end screen.
    End,
}

/// The greys and sizes every screen is drawn with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Look {
    /// Background grey, 0–255.
    pub background_grey: u8,
    /// Text and dot grey: black on a light background, white on a dark one.
    pub ink_grey: u8,
    /// Calibration dot radius, screen pixels.
    pub dot_radius_px: f64,
}

impl Look {
    /// The look an experiment's display and calibration settings ask for.
    #[must_use]
    pub fn new(display: &DisplaySettings, calibration: &CalibrationSettings) -> Look {
        Look {
            background_grey: display.background_grey,
            ink_grey: display.ink_grey(),
            dot_radius_px: calibration.dot_radius_px,
        }
    }
}

/// Text em size for a screen `screen_height_px` tall: a thirtieth of the
/// height (36 px on 1080 lines), at least 16 px.
#[must_use]
pub fn text_size_px(screen_height_px: u32) -> f32 {
    (screen_height_px as f32 / 30.0).max(16.0)
}

/// Widest line: 80% of the screen, at most 30 ems (readable line lengths).
#[must_use]
pub fn text_max_width_px(screen_width_px: u32, size_px: f32) -> f32 {
    (screen_width_px as f32 * 0.8).min(30.0 * size_px)
}

/// Where a `width_px × height_px` text block goes: centred, on whole pixels.
#[must_use]
pub fn text_rect(
    screen_width_px: u32,
    screen_height_px: u32,
    width_px: u32,
    height_px: u32,
) -> Rect {
    Rect {
        x_px: (f64::from(screen_width_px.saturating_sub(width_px)) / 2.0).floor(),
        y_px: (f64::from(screen_height_px.saturating_sub(height_px)) / 2.0).floor(),
        width_px: f64::from(width_px),
        height_px: f64::from(height_px),
    }
}

/// The preview area's width, as a fraction of the screen width.
pub const PREVIEW_MAX_WIDTH_FRACTION: f64 = 0.9;
/// The preview area's height, as a fraction of the screen height (room
/// below for the preview's text).
pub const PREVIEW_MAX_HEIGHT_FRACTION: f64 = 0.5;

/// Where a `width_px × height_px` preview image goes: centred horizontally,
/// its centre at 40% of the height, on whole pixels; at native size when it
/// fits the preview area ([`PREVIEW_MAX_WIDTH_FRACTION`] ×
/// [`PREVIEW_MAX_HEIGHT_FRACTION`] of the screen), else scaled down (never
/// up) to fit it with its aspect ratio kept. The second value says whether
/// it was scaled.
#[must_use]
pub fn preview_rect(
    screen_width_px: u32,
    screen_height_px: u32,
    width_px: u32,
    height_px: u32,
) -> (Rect, bool) {
    let (sw, sh) = (f64::from(screen_width_px), f64::from(screen_height_px));
    let (w, h) = (f64::from(width_px.max(1)), f64::from(height_px.max(1)));
    let scale = (PREVIEW_MAX_WIDTH_FRACTION * sw / w)
        .min(PREVIEW_MAX_HEIGHT_FRACTION * sh / h)
        .min(1.0);
    let (w, h) = if scale < 1.0 {
        ((w * scale).round().max(1.0), (h * scale).round().max(1.0))
    } else {
        (w, h)
    };
    let rect = Rect {
        x_px: ((sw - w).max(0.0) / 2.0).floor(),
        y_px: (sh * 0.4 - h / 2.0).floor().max(0.0),
        width_px: w,
        height_px: h,
    };
    (rect, scale < 1.0)
}

/// The square the calibration disc is drawn in: centred on `(x_px, y_px)`,
/// one pixel larger than the disc on every side for its antialiased edge.
#[must_use]
pub fn dot_rect(x_px: f64, y_px: f64, radius_px: f64) -> Rect {
    let half = radius_px + 1.0;
    Rect {
        x_px: x_px - half,
        y_px: y_px - half,
        width_px: 2.0 * half,
        height_px: 2.0 * half,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ink_contrasts_with_the_background() {
        let mut display = DisplaySettings::default();
        let calibration = CalibrationSettings::default();
        assert_eq!(Look::new(&display, &calibration).ink_grey, 0);
        display.background_grey = 40;
        assert_eq!(Look::new(&display, &calibration).ink_grey, 255);
    }

    #[test]
    fn a_preview_fits_its_area_with_its_aspect_ratio_kept() {
        // A small cut-out: native size, centred, its centre at 40%.
        let (r, scaled) = preview_rect(1024, 768, 40, 30);
        assert!(!scaled);
        assert_eq!(
            (r.x_px, r.y_px, r.width_px, r.height_px),
            (492.0, 292.0, 40.0, 30.0)
        );
        // A 4000×3000 photograph on 1024×768: the height bound (384 px)
        // binds; 4:3 kept.
        let (r, scaled) = preview_rect(1024, 768, 4000, 3000);
        assert!(scaled);
        assert_eq!((r.width_px, r.height_px), (512.0, 384.0));
        assert_eq!((r.x_px, r.y_px), (256.0, 115.0));
        // A panorama: the width bound binds.
        let (r, _) = preview_rect(1000, 1000, 3000, 300);
        assert_eq!((r.width_px, r.height_px), (900.0, 90.0));
        assert!(r.x_px + r.width_px <= 1000.0 && r.y_px >= 0.0);
    }

    #[test]
    fn text_is_centred_on_whole_pixels() {
        let r = text_rect(801, 600, 100, 51);
        assert_eq!((r.x_px, r.y_px), (350.0, 274.0));
        let d = dot_rect(400.0, 300.0, 8.0);
        assert_eq!(
            (d.x_px + d.width_px / 2.0, d.y_px + d.height_px / 2.0),
            (400.0, 300.0)
        );
    }
}
