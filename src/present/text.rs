//! Text for the instruction, pause and end screens, laid out and rasterised
//! on the CPU with `fontdue` and the bundled DejaVu Sans
//! (`assets/fonts/DejaVuSans.ttf`, Bitstream Vera licence in
//! `assets/fonts/LICENSE-DejaVu.txt`). The result is a coverage bitmap that
//! [`super::renderer`] uploads once and mixes from background to ink grey.
//!
//! ```
//! use texsearch::present::text::Typesetter;
//! let block = Typesetter::new().set("Click the dot.", 24.0, 400.0);
//! assert!(block.width_px > 0 && block.coverage.iter().any(|&c| c == 255));
//! ```

use fontdue::layout::{CoordinateSystem, Layout, LayoutSettings, TextStyle, WrapStyle};
use fontdue::{Font, FontSettings};

/// The bundled font.
static FONT_TTF: &[u8] = crate::assets::DEJAVU_SANS_TTF;

/// A block of set text: glyph coverage (0 = background, 255 = ink), one byte
/// a pixel, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TextBlock {
    /// Width in pixels.
    pub width_px: u32,
    /// Height in pixels.
    pub height_px: u32,
    /// `width_px × height_px` coverage values.
    pub coverage: Vec<u8>,
}

/// Lays out and rasterises text with the bundled font.
#[derive(Debug)]
pub struct Typesetter {
    font: Font,
}

impl Default for Typesetter {
    fn default() -> Self {
        Typesetter::new()
    }
}

impl Typesetter {
    /// A typesetter with the bundled DejaVu Sans.
    #[must_use]
    pub fn new() -> Typesetter {
        let font = Font::from_bytes(FONT_TTF, FontSettings::default())
            .expect("the bundled DejaVu Sans parses");
        Typesetter { font }
    }

    /// Sets `text` at `size_px` (em size, pixels), wrapped at words to at
    /// most `max_width_px`. Paragraphs are separated by blank lines; single
    /// line breaks inside a paragraph are spaces, as in the experiment file.
    #[must_use]
    pub fn set(&self, text: &str, size_px: f32, max_width_px: f32) -> TextBlock {
        let paragraphs: Vec<String> = text
            .split("\n\n")
            .map(|p| p.split_whitespace().collect::<Vec<_>>().join(" "))
            .filter(|p| !p.is_empty())
            .collect();
        let mut layout = Layout::new(CoordinateSystem::PositiveYDown);
        layout.reset(&LayoutSettings {
            max_width: Some(max_width_px),
            wrap_style: WrapStyle::Word,
            ..LayoutSettings::default()
        });
        layout.append(
            &[&self.font],
            &TextStyle::new(&paragraphs.join("\n\n"), size_px, 0),
        );
        let glyphs = layout.glyphs();
        let width_px = glyphs
            .iter()
            .map(|g| (g.x + g.width as f32).ceil().max(0.0) as u32)
            .max()
            .unwrap_or(0);
        let height_px = (layout.height().ceil() as u32).max(
            glyphs
                .iter()
                .map(|g| (g.y + g.height as f32).ceil().max(0.0) as u32)
                .max()
                .unwrap_or(0),
        );
        let mut coverage = vec![0u8; (width_px * height_px) as usize];
        for g in glyphs.iter().filter(|g| g.width > 0 && g.height > 0) {
            let (metrics, bitmap) = self.font.rasterize_config(g.key);
            let (x0, y0) = (g.x.round() as i64, g.y.round() as i64);
            for row in 0..metrics.height {
                for col in 0..metrics.width {
                    let (x, y) = (x0 + col as i64, y0 + row as i64);
                    if x < 0 || y < 0 || x >= i64::from(width_px) || y >= i64::from(height_px) {
                        continue;
                    }
                    let i = (y as u32 * width_px + x as u32) as usize;
                    coverage[i] = coverage[i].max(bitmap[row * metrics.width + col]);
                }
            }
        }
        TextBlock {
            width_px,
            height_px,
            coverage,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_text_wraps_within_the_width_and_paragraphs_add_lines() {
        let t = Typesetter::new();
        let one = t.set("Find the target.", 20.0, 1000.0);
        let words = "Find the target object in each picture and click on it.";
        let wrapped = t.set(words, 20.0, 150.0);
        assert!(wrapped.width_px <= 150, "{}", wrapped.width_px);
        assert!(wrapped.height_px >= 3 * one.height_px);
        let two = t.set("Find the target.\n\nClick.", 20.0, 1000.0);
        assert!(two.height_px >= 2 * one.height_px);
        // A single line break is a space, not a new line.
        let joined = t.set("Find the\ntarget.", 20.0, 1000.0);
        assert_eq!(joined, one);
    }

    #[test]
    fn glyphs_have_solid_ink_and_blank_space_between_words() {
        let block = Typesetter::new().set("I I", 32.0, 1000.0);
        let column_ink: Vec<u32> = (0..block.width_px)
            .map(|x| {
                (0..block.height_px)
                    .map(|y| u32::from(block.coverage[(y * block.width_px + x) as usize] > 128))
                    .sum()
            })
            .collect();
        let inked = column_ink.iter().filter(|&&n| n > 10).count();
        assert!(
            inked >= 4,
            "two I stems, each a few pixels wide: {column_ink:?}"
        );
        assert!(column_ink.contains(&0), "a gap between the words");
    }
}
