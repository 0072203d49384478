//! Text for the instruction, consent, pause and end screens, laid out and rasterised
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

use crate::experiment::markdown::Block;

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
        let mut layout = self.layout(max_width_px);
        layout.append(
            &[&self.font],
            &TextStyle::with_user_data(&paragraphs.join("\n\n"), size_px, 0, Style::default()),
        );
        self.rasterise(&layout)
    }

    /// Sets Markdown `text` ([`crate::experiment::markdown`]) at `size_px`
    /// for its paragraphs, wrapped at words to at most `max_width_px`:
    /// headings larger (level 1 1.5×, level 2 1.3×, others 1.15×) and
    /// bold, list items after their bullet or number, strong emphasis
    /// bold and emphasis slanted. The bundled font has no bold or italic
    /// face: bold is the glyph drawn twice a pixel apart, italic the
    /// glyph sheared by a fifth of its height.
    #[must_use]
    pub fn set_markdown(&self, text: &str, size_px: f32, max_width_px: f32) -> TextBlock {
        let mut layout = self.layout(max_width_px);
        for (i, block) in crate::experiment::markdown::parse(text).iter().enumerate() {
            let (size, heading) = match block {
                Block::Heading { level: 1, .. } => (size_px * 1.5, true),
                Block::Heading { level: 2, .. } => (size_px * 1.3, true),
                Block::Heading { .. } => (size_px * 1.15, true),
                _ => (size_px, false),
            };
            let mut append = |text: &str, style: Style| {
                layout.append(
                    &[&self.font],
                    &TextStyle::with_user_data(text, size, 0, style),
                );
            };
            if i > 0 {
                append("\n\n", Style::default());
            }
            if let Block::Item { marker, .. } = block {
                append(&format!("{marker} "), Style::default());
            }
            for span in block.spans() {
                append(
                    &span.text,
                    Style {
                        bold: span.strong || heading,
                        slanted: span.emphasis,
                    },
                );
            }
        }
        self.rasterise(&layout)
    }

    fn layout(&self, max_width_px: f32) -> Layout<Style> {
        let mut layout = Layout::new(CoordinateSystem::PositiveYDown);
        layout.reset(&LayoutSettings {
            max_width: Some(max_width_px),
            wrap_style: WrapStyle::Word,
            ..LayoutSettings::default()
        });
        layout
    }

    fn rasterise(&self, layout: &Layout<Style>) -> TextBlock {
        let glyphs = layout.glyphs();
        let slant = |height: usize| (height as f32 * SLANT).round() as u32;
        let extra = |g: &fontdue::layout::GlyphPosition<Style>| {
            u32::from(g.user_data.bold)
                + if g.user_data.slanted {
                    slant(g.height)
                } else {
                    0
                }
        };
        let width_px = glyphs
            .iter()
            .map(|g| (g.x + g.width as f32).ceil().max(0.0) as u32 + extra(g))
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
            let strikes = if g.user_data.bold { 2 } else { 1 };
            for row in 0..metrics.height {
                let shift = if g.user_data.slanted {
                    i64::from(slant(metrics.height - row))
                } else {
                    0
                };
                for col in 0..metrics.width {
                    for strike in 0..strikes {
                        let (x, y) = (x0 + col as i64 + shift + strike, y0 + row as i64);
                        if x < 0 || y < 0 || x >= i64::from(width_px) || y >= i64::from(height_px) {
                            continue;
                        }
                        let i = (y as u32 * width_px + x as u32) as usize;
                        coverage[i] = coverage[i].max(bitmap[row * metrics.width + col]);
                    }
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

/// How far an emphasised glyph leans: its top this fraction of its height
/// to the right of its foot.
const SLANT: f32 = 0.2;

/// The style of a run of set text.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Style {
    bold: bool,
    slanted: bool,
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

    /// Rows of `block` with any ink.
    fn inked_rows(block: &TextBlock) -> Vec<u32> {
        (0..block.height_px)
            .filter(|&y| {
                (0..block.width_px).any(|x| block.coverage[(y * block.width_px + x) as usize] > 128)
            })
            .collect()
    }

    #[test]
    fn markdown_headings_are_larger_and_no_hash_is_drawn() {
        let t = Typesetter::new();
        let plain = t.set("Title", 20.0, 1000.0);
        let heading = t.set_markdown("# Title", 20.0, 1000.0);
        assert!(
            heading.width_px as f32 >= 1.4 * plain.width_px as f32,
            "{} vs {}",
            heading.width_px,
            plain.width_px
        );
        assert!(inked_rows(&heading).len() as f32 >= 1.4 * inked_rows(&plain).len() as f32);
        // "# Title" set as plain text is wider than "Title" by the '#'.
        assert!(t.set("# Title", 20.0, 1000.0).width_px > plain.width_px);
        // A list item starts with its bullet: wider than its words.
        assert!(t.set_markdown("- Title", 20.0, 1000.0).width_px > plain.width_px);
        // Strong text has more ink than plain; emphasis leans right.
        let ink = |b: &TextBlock| b.coverage.iter().map(|&c| u32::from(c)).sum::<u32>();
        assert!(ink(&t.set_markdown("**Title**", 20.0, 1000.0)) > ink(&plain) * 11 / 10);
        let slanted = t.set_markdown("*I*", 40.0, 1000.0);
        let upright = t.set_markdown("I", 40.0, 1000.0);
        assert!(slanted.width_px > upright.width_px);
        // Without Markdown, set_markdown sets what set sets.
        assert_eq!(
            t.set_markdown("Find the\ntarget.", 20.0, 1000.0),
            t.set("Find the target.", 20.0, 1000.0)
        );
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
