//! Contact sheets: a layout's conditions side by side at half size, each
//! under its name, with the target outlined in white and the distractors
//! in dashes, so a person can check a set at a glance.
//!
//! The panels run in the order given, the set's display order (for the
//! thesis's five, from the most de-emphasised target to the most
//! emphasised, [`Condition::THESIS_EMPHASIS_ORDER`]: Blurrier, Blurry,
//! Original, Sharp, Sharper), at most six to a row: seven conditions take
//! two rows of four, twelve two rows of six. A name too long for its panel
//! at twice the glyph size is written at the glyph size, and cut at the
//! panel's edge.

use crate::condition::Condition;

use super::manifest::Region;

/// Gap between panels, and the height of the label strip, in sheet pixels.
const GAP_PX: usize = 8;
const LABEL_PX: usize = 24;
/// Most panels in a row; more conditions take more rows of equal length.
const MAX_COLUMNS: usize = 6;
/// Background of the sheet.
const PAPER: u8 = 32;

/// A grey image: `(width, height, row-major pixels)`.
pub type Sheet = (usize, usize, Vec<u8>);

/// Draws the contact sheet of one layout, a panel per condition in
/// `order`. `images` gives each condition's 8-bit pixels, all `width ×
/// height`; regions are in those pixels.
///
/// # Panics
/// If a condition of `order` is missing from `images` or an image has the
/// wrong size.
#[must_use]
pub fn contact_sheet(
    images: &[(Condition, &[u8])],
    order: &[Condition],
    width: usize,
    height: usize,
    target: &Region,
    distractors: &[Region],
) -> Sheet {
    let (pw, ph) = (width / 2, height / 2);
    let rows = order.len().div_ceil(MAX_COLUMNS).max(1);
    let columns = order.len().div_ceil(rows);
    let row_h = LABEL_PX + ph + GAP_PX;
    let sheet_w = GAP_PX + columns * (pw + GAP_PX);
    let sheet_h = rows * row_h;
    let mut out = vec![PAPER; sheet_w * sheet_h];
    for (k, condition) in order.iter().enumerate() {
        let (row, column) = (k / columns, k % columns);
        let pixels = images
            .iter()
            .find(|(c, _)| c == condition)
            .map(|(_, p)| *p)
            .expect("every condition has an image");
        assert_eq!(pixels.len(), width * height, "image size");
        let (ox, oy) = (GAP_PX + column * (pw + GAP_PX), row * row_h + LABEL_PX);
        for y in 0..ph {
            for x in 0..pw {
                let at =
                    |dx: usize, dy: usize| u32::from(pixels[(2 * y + dy) * width + 2 * x + dx]);
                let mean = (at(0, 0) + at(1, 0) + at(0, 1) + at(1, 1) + 2) / 4;
                out[(oy + y) * sheet_w + ox + x] = mean as u8;
            }
        }
        let mut canvas = Panel {
            data: &mut out,
            stride: sheet_w,
            x0: ox,
            y0: oy,
            w: pw,
            h: ph,
        };
        for d in distractors {
            canvas.outline(&d.polygon, 0.5, true);
        }
        canvas.outline(&target.polygon, 0.5, false);
        let label_y = row * row_h + 5;
        draw_text(
            &mut out,
            sheet_w,
            ox + 2,
            label_y,
            condition.name(),
            pw.saturating_sub(2),
        );
    }
    (sheet_w, sheet_h, out)
}

struct Panel<'a> {
    data: &'a mut [u8],
    stride: usize,
    x0: usize,
    y0: usize,
    w: usize,
    h: usize,
}

impl Panel<'_> {
    fn set(&mut self, x: i64, y: i64, v: u8) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            self.data[(self.y0 + y as usize) * self.stride + self.x0 + x as usize] = v;
        }
    }

    /// Draws a closed polygon scaled by `scale`: a white line on a black
    /// halo, or black-and-white dashes.
    fn outline(&mut self, polygon: &[[f64; 2]], scale: f64, dashed: bool) {
        let n = polygon.len();
        let mut step = 0usize;
        for pass in 0..2 {
            for i in 0..n {
                let [ax, ay] = polygon[i];
                let [bx, by] = polygon[(i + 1) % n];
                let len = ((bx - ax).hypot(by - ay) * scale).ceil().max(1.0) as usize;
                for t in 0..=len {
                    let f = t as f64 / len as f64;
                    let x = ((ax + (bx - ax) * f) * scale).floor() as i64;
                    let y = ((ay + (by - ay) * f) * scale).floor() as i64;
                    if dashed {
                        if pass == 1 {
                            step += 1;
                            let v = if (step / 4) % 2 == 0 { 255 } else { 0 };
                            self.set(x, y, v);
                        }
                    } else if pass == 0 {
                        for (dx, dy) in [
                            (-1, 0),
                            (1, 0),
                            (0, -1),
                            (0, 1),
                            (-1, -1),
                            (1, 1),
                            (-1, 1),
                            (1, -1),
                        ] {
                            self.set(x + dx, y + dy, 0);
                        }
                    } else {
                        self.set(x, y, 255);
                        self.set(x + 1, y, 255);
                    }
                }
            }
        }
    }
}

/// 5×7 glyphs of every character a condition name may have (A–Z, a–z,
/// 0–9, `-`, `_`), one row per byte (bit 4 is the left column); a box
/// for any other.
fn glyph(c: char) -> [u8; 7] {
    match c {
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'r' => [0x00, 0x00, 0x16, 0x19, 0x10, 0x10, 0x10],
        'i' => [0x04, 0x00, 0x0C, 0x04, 0x04, 0x04, 0x0E],
        'g' => [0x00, 0x0F, 0x11, 0x11, 0x0F, 0x01, 0x0E],
        'n' => [0x00, 0x00, 0x16, 0x19, 0x11, 0x11, 0x11],
        'a' => [0x00, 0x00, 0x0E, 0x01, 0x0F, 0x11, 0x0F],
        'l' => [0x0C, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'u' => [0x00, 0x00, 0x11, 0x11, 0x11, 0x13, 0x0D],
        'y' => [0x00, 0x11, 0x11, 0x11, 0x0F, 0x01, 0x0E],
        'e' => [0x00, 0x00, 0x0E, 0x11, 0x1F, 0x10, 0x0E],
        'h' => [0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x11],
        'p' => [0x00, 0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10],
        'A' => [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1E],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x0A, 0x04, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        'b' => [0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x1E],
        'c' => [0x00, 0x00, 0x0E, 0x10, 0x10, 0x11, 0x0E],
        'd' => [0x01, 0x01, 0x0D, 0x13, 0x11, 0x11, 0x0F],
        'f' => [0x06, 0x09, 0x08, 0x1C, 0x08, 0x08, 0x08],
        'j' => [0x02, 0x00, 0x06, 0x02, 0x02, 0x12, 0x0C],
        'k' => [0x10, 0x10, 0x12, 0x14, 0x18, 0x14, 0x12],
        'm' => [0x00, 0x00, 0x1A, 0x15, 0x15, 0x11, 0x11],
        'o' => [0x00, 0x00, 0x0E, 0x11, 0x11, 0x11, 0x0E],
        'q' => [0x00, 0x0F, 0x11, 0x11, 0x0F, 0x01, 0x01],
        's' => [0x00, 0x00, 0x0F, 0x10, 0x0E, 0x01, 0x1E],
        't' => [0x08, 0x08, 0x1C, 0x08, 0x08, 0x09, 0x06],
        'v' => [0x00, 0x00, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'w' => [0x00, 0x00, 0x11, 0x11, 0x15, 0x15, 0x0A],
        'x' => [0x00, 0x00, 0x11, 0x0A, 0x04, 0x0A, 0x11],
        'z' => [0x00, 0x00, 0x1F, 0x02, 0x04, 0x08, 0x1F],
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        '-' => [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00],
        '_' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F],
        _ => [0x1F, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1F],
    }
}

/// Writes `text` in white, top-left at `(x, y)`, at twice the glyph size
/// if it fits in `max_width_px`, else at the glyph size, cut at
/// `max_width_px`.
fn draw_text(out: &mut [u8], stride: usize, x: usize, y: usize, text: &str, max_width_px: usize) {
    let chars = text.chars().count();
    let scale = if chars * 12 <= max_width_px + 2 { 2 } else { 1 };
    let advance = 6 * scale;
    for (k, c) in text.chars().enumerate() {
        let rows = glyph(c);
        for (r, bits) in rows.iter().enumerate() {
            for col in 0..5 {
                if bits & (0x10 >> col) != 0 {
                    for dy in 0..scale {
                        for dx in 0..scale {
                            let offset = k * advance + scale * col + dx;
                            let (px, py) = (x + offset, y + scale * r + dy);
                            if offset < max_width_px && px < stride {
                                out[py * stride + px] = 230;
                            }
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sheet_shows_every_condition_with_the_target_outlined() {
        let (w, h) = (64, 48);
        let planes: Vec<(Condition, Vec<u8>)> = Condition::THESIS
            .iter()
            .enumerate()
            .map(|(k, &c)| (c, vec![40 + 30 * k as u8; w * h]))
            .collect();
        let images: Vec<(Condition, &[u8])> =
            planes.iter().map(|(c, p)| (*c, p.as_slice())).collect();
        let target =
            Region::from_polygon(vec![[20.0, 20.0], [40.0, 20.0], [40.0, 36.0], [20.0, 36.0]]);
        let (sw, sh, px) = contact_sheet(
            &images,
            &Condition::THESIS_EMPHASIS_ORDER,
            w,
            h,
            &target,
            &[],
        );
        assert_eq!(
            (sw, sh),
            (GAP_PX + 5 * (32 + GAP_PX), LABEL_PX + 24 + GAP_PX)
        );
        // Each panel shows its condition's grey, in sheet order.
        for (k, c) in Condition::THESIS_EMPHASIS_ORDER.iter().enumerate() {
            let grey = 40 + 30 * Condition::THESIS.iter().position(|x| x == c).unwrap() as u8;
            let (x, y) = (GAP_PX + k * (32 + GAP_PX) + 2, LABEL_PX + 2);
            assert_eq!(px[y * sw + x], grey, "{c}");
            // The target's top edge (y = 10 at half size) is white.
            let (tx, ty) = (GAP_PX + k * (32 + GAP_PX) + 15, LABEL_PX + 10);
            assert_eq!(px[ty * sw + tx], 255, "{c}");
        }
        // Labels are drawn in the strip above the panels.
        assert!(px[..LABEL_PX * sw].contains(&230));
    }

    #[test]
    fn every_character_a_name_may_have_has_its_own_glyph() {
        let allowed: Vec<char> = ('A'..='Z')
            .chain('a'..='z')
            .chain('0'..='9')
            .chain(['-', '_'])
            .collect();
        let boxed = glyph('?');
        let glyphs: Vec<[u8; 7]> = allowed.iter().map(|&c| glyph(c)).collect();
        for (c, g) in allowed.iter().zip(&glyphs) {
            assert_ne!(*g, boxed, "{c:?} is drawn as a box");
        }
        // No two characters look the same.
        for (i, a) in glyphs.iter().enumerate() {
            for (j, b) in glyphs.iter().enumerate().skip(i + 1) {
                assert_ne!(a, b, "{:?} and {:?}", allowed[i], allowed[j]);
            }
        }
    }

    #[test]
    fn twelve_panels_take_two_rows_and_long_names_stay_in_their_panel() {
        let (w, h) = (320, 240);
        let names: Vec<Condition> = (0..12)
            .map(|k| Condition::named(&format!("Condition_{k:02}-with-a-long-name")).unwrap())
            .collect();
        let planes: Vec<Vec<u8>> = (0..12).map(|k| vec![40 + 10 * k as u8; w * h]).collect();
        let images: Vec<(Condition, &[u8])> = names
            .iter()
            .zip(&planes)
            .map(|(c, p)| (*c, p.as_slice()))
            .collect();
        let target = Region::from_polygon(vec![[20.0, 20.0], [60.0, 20.0], [60.0, 60.0]]);
        let (sw, sh, px) = contact_sheet(&images, &names, w, h, &target, &[]);
        let (pw, ph) = (w / 2, h / 2);
        assert_eq!(sw, GAP_PX + 6 * (pw + GAP_PX));
        assert_eq!(sh, 2 * (LABEL_PX + ph + GAP_PX));
        // Panel 7 (second row, first column) shows its grey.
        let (x, y) = (GAP_PX + 100, 2 * LABEL_PX + ph + GAP_PX + 100);
        assert_eq!(px[y * sw + x], 40 + 10 * 6);
        // Labels never spill into the gap between panels.
        for row in 0..2 {
            for y in row * (LABEL_PX + ph + GAP_PX)..row * (LABEL_PX + ph + GAP_PX) + LABEL_PX {
                for column in 1..6 {
                    let gap_x = column * (pw + GAP_PX);
                    for x in gap_x..gap_x + GAP_PX {
                        assert_eq!(px[y * sw + x], PAPER, "label ink at ({x}, {y})");
                    }
                }
            }
        }
    }
}
