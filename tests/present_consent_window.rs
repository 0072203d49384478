//! The consent text's Markdown as the lab window draws it, read from the
//! real window's pixels under Xvfb: a consent file with a heading, a
//! paragraph with emphasis and a list is shown by `texsearch run`, and the
//! screenshot must show the heading larger than the body text, no literal
//! `#` (the glyph, cut from a run that shows the same text with its
//! Markdown escaped, is found nowhere), the list items after a bullet, in
//! the order heading, paragraph, list, and the text at the full contrast
//! of the ink against the background.
//!
//! Needs `scripts/setup.d/present.sh` (Xvfb, openbox, xdotool,
//! imagemagick, Mesa); never skipped.

mod present_support;

use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

use present_support::*;

/// A heading, a paragraph with emphasis and a list. No line has a
/// descender but the list's, so the heading's and the paragraph's ink are
/// both as tall as their capitals and ascenders.
const MARKDOWN: &str =
    "# Teilnahme\n\nSie können *immer* aufhören.\n\n- Daten anonym\n- Zehn Minuten\n";

/// The same text with every Markdown mark escaped, so it is shown as
/// written (the items as paragraphs of their own, each on its line).
const ESCAPED: &str =
    "\\# Teilnahme\n\nSie können \\*immer\\* aufhören.\n\n\\- Daten anonym\n\n\\- Zehn Minuten\n";

/// One line of text on the screenshot: its ink's bounding box and the
/// glyph-like blobs (runs of inked columns) along it.
#[derive(Debug, Clone)]
struct Line {
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
    /// `(x0, x1, y0, y1)` of each blob, left to right.
    blobs: Vec<(u32, u32, u32, u32)>,
}

impl Line {
    fn height(&self) -> u32 {
        self.y1 - self.y0 + 1
    }
}

/// WCAG relative luminance of an sRGB pixel.
fn luminance(p: &image::Rgb<u8>) -> f64 {
    let lin = |c: u8| {
        let c = f64::from(c) / 255.0;
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    };
    0.2126 * lin(p[0]) + 0.7152 * lin(p[1]) + 0.0722 * lin(p[2])
}

fn contrast(a: f64, b: f64) -> f64 {
    (a.max(b) + 0.05) / (a.min(b) + 0.05)
}

/// The screenshot's most common colour (the background).
fn background(shot: &image::RgbImage) -> image::Rgb<u8> {
    let mut counts = std::collections::HashMap::new();
    for p in shot.pixels() {
        *counts.entry(p.0).or_insert(0usize) += 1;
    }
    image::Rgb(counts.into_iter().max_by_key(|&(_, n)| n).unwrap().0)
}

/// Which pixels are ink: at a contrast of 2 or more against the background.
fn ink_mask(shot: &image::RgbImage) -> Vec<Vec<bool>> {
    let lb = luminance(&background(shot));
    (0..shot.height())
        .map(|y| {
            (0..shot.width())
                .map(|x| contrast(luminance(shot.get_pixel(x, y)), lb) >= 2.0)
                .collect()
        })
        .collect()
}

/// The lines of text: runs of rows with ink, each with its blobs.
fn lines(ink: &[Vec<bool>]) -> Vec<Line> {
    let inked_row = |y: usize| ink[y].iter().any(|&i| i);
    let mut found = Vec::new();
    let mut y = 0;
    while y < ink.len() {
        if !inked_row(y) {
            y += 1;
            continue;
        }
        let y0 = y;
        while y < ink.len() && inked_row(y) {
            y += 1;
        }
        let y1 = y - 1;
        let inked_col = |x: usize| (y0..=y1).any(|r| ink[r][x]);
        let mut blobs = Vec::new();
        let mut x = 0;
        while x < ink[0].len() {
            if !inked_col(x) {
                x += 1;
                continue;
            }
            let bx0 = x;
            while x < ink[0].len() && inked_col(x) {
                x += 1;
            }
            let bx1 = x - 1;
            let rows: Vec<usize> = (y0..=y1)
                .filter(|&r| (bx0..=bx1).any(|c| ink[r][c]))
                .collect();
            blobs.push((
                bx0 as u32,
                bx1 as u32,
                rows[0] as u32,
                *rows.last().unwrap() as u32,
            ));
        }
        found.push(Line {
            x0: blobs[0].0,
            x1: blobs.last().unwrap().1,
            y0: y0 as u32,
            y1: y1 as u32,
            blobs,
        });
    }
    found
}

/// How well the ink of `template` (a box of `mask`) agrees with the ink of
/// `ink` at its best place: the largest fraction of the box's pixels that
/// are ink in both or in neither.
fn best_agreement(template: &[Vec<bool>], ink: &[Vec<bool>]) -> f64 {
    let (th, tw) = (template.len(), template[0].len());
    let inked = |y: usize| ink[y].iter().any(|&i| i);
    let mut best = 0usize;
    for y in 0..ink.len().saturating_sub(th) {
        if !(y..y + th).any(inked) {
            continue;
        }
        for x in 0..ink[0].len().saturating_sub(tw) {
            let mut agree = 0;
            for (ty, row) in template.iter().enumerate() {
                for (tx, &t) in row.iter().enumerate() {
                    agree += usize::from(ink[y + ty][x + tx] == t);
                }
            }
            best = best.max(agree);
        }
    }
    best as f64 / (th * tw) as f64
}

/// The contrast of the text in a box: between the box's most common colour
/// and its 0.5 % of pixels farthest from it (the glyphs' cores).
fn text_contrast(shot: &image::RgbImage, line: &Line) -> f64 {
    let (x0, y0) = (line.x0.saturating_sub(2), line.y0.saturating_sub(2));
    let (x1, y1) = (
        (line.x1 + 2).min(shot.width() - 1),
        (line.y1 + 2).min(shot.height() - 1),
    );
    let mut counts = std::collections::HashMap::new();
    let mut pixels = Vec::new();
    for y in y0..=y1 {
        for x in x0..=x1 {
            let p = *shot.get_pixel(x, y);
            *counts.entry(p.0).or_insert(0usize) += 1;
            pixels.push(p);
        }
    }
    let lb = luminance(&image::Rgb(
        counts.into_iter().max_by_key(|&(_, n)| n).unwrap().0,
    ));
    let mut ratios: Vec<f64> = pixels.iter().map(|p| contrast(luminance(p), lb)).collect();
    ratios.sort_by(f64::total_cmp);
    ratios[ratios.len() - 1 - ratios.len() / 200]
}

/// Runs `texsearch run` on `display` with `consent` as the consent file,
/// waits for the consent page and returns its screenshot (taken again
/// until the page's five lines are drawn), then declines and waits for
/// the window to close.
fn consent_screenshot(display: &mut Display, consent: &str, shot: &Path) -> image::RgbImage {
    let lab = Lab::new(
        2,
        "[consent]\ntext_file = \"consent.md\"\n[preview]\nshow = \"none\"\n",
    );
    std::fs::write(lab.dir.path().join("consent.md"), consent).unwrap();
    let log = lab.file("01", 1, "_events.jsonl");
    let mut child = display
        .texsearch()
        .arg("run")
        .arg(&lab.experiment_path)
        .args(["--subject", "01"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_event(&log, &mut child, 0, |e| onset(e, "consent", None));
    let mut image = display.screenshot(shot);
    wait_for(Duration::from_secs(20), "the consent page drawn", || {
        image = display.screenshot(shot);
        lines(&ink_mask(&image)).len() >= 5
    });
    display.key("d");
    wait_exit(&mut child);
    image
}

#[test]
fn the_consent_markdown_is_drawn_with_a_larger_heading_bullets_and_no_marks() {
    let mut display = Display::start(SCREEN_W, SCREEN_H);
    let dir = tempfile::tempdir().unwrap();
    let shots = std::env::var_os("TEXSEARCH_SHOTS_DIR")
        .map_or_else(|| dir.path().to_path_buf(), std::path::PathBuf::from);
    std::fs::create_dir_all(&shots).unwrap();
    let drawn = consent_screenshot(&mut display, MARKDOWN, &shots.join("consent-markdown.png"));
    let raw = consent_screenshot(&mut display, ESCAPED, &shots.join("consent-escaped.png"));

    // The text as written: heading, paragraph, two items, then the keys'
    // line (or lines) at the bottom; each item starts with its `-`.
    let raw_ink = ink_mask(&raw);
    let raw_lines = lines(&raw_ink);
    assert!(raw_lines.len() >= 5, "{raw_lines:#?}");
    // The `#` glyph of the escaped heading: its first blob.
    let (hx0, hx1, hy0, hy1) = raw_lines[0].blobs[0];
    let hash: Vec<Vec<bool>> = (hy0..=hy1)
        .map(|y| {
            (hx0..=hx1)
                .map(|x| raw_ink[y as usize][x as usize])
                .collect()
        })
        .collect();
    let hash_inked = hash.iter().flatten().filter(|&&i| i).count();
    assert!(
        hash.len() >= 8 && hash[0].len() >= 6 && hash_inked * 4 >= hash.len() * hash[0].len(),
        "the escaped heading starts with a `#` glyph: {}×{} px, {hash_inked} inked",
        hash[0].len(),
        hash.len()
    );
    assert_eq!(best_agreement(&hash, &raw_ink), 1.0);

    let ink = ink_mask(&drawn);
    let l = lines(&ink);
    assert_eq!(
        l.len(),
        raw_lines.len(),
        "heading, paragraph, 2 items, keys: {l:#?}"
    );
    let (heading, paragraph, items, keys) = (&l[0], &l[1], &l[2..4], &l[4..]);
    // The heading is drawn larger than the body text (1.5× for `#`): both
    // lines are as tall as their capitals and ascenders.
    let ratio = f64::from(heading.height()) / f64::from(paragraph.height());
    assert!(
        (1.3..1.8).contains(&ratio),
        "heading {} px tall, paragraph {} px: ratio {ratio:.2}, expected about 1.5",
        heading.height(),
        paragraph.height()
    );
    assert_eq!(
        f64::from(paragraph.height()),
        f64::from(raw_lines[1].height()),
        "the paragraph keeps the body size"
    );
    // No `#` anywhere on the page: the glyph cut from the escaped run
    // agrees nowhere with the drawn page as well as it does with itself.
    let agreement = best_agreement(&hash, &ink);
    assert!(
        agreement < 0.9,
        "a `#` glyph on the consent page (agreement {agreement:.3})"
    );
    // The order: the heading on top (the tallest line), then the
    // paragraph, which starts with a capital, then the items, each after a
    // small bullet (not the `-` of the text as written), then the keys.
    assert!(l.windows(2).all(|w| w[0].y1 < w[1].y0));
    let first = paragraph.blobs[0];
    assert!(
        first.3 - first.2 + 1 >= paragraph.height() * 9 / 10,
        "the paragraph starts with its capital S: {first:?} in {paragraph:?}"
    );
    for (item, as_written) in items.iter().zip(&raw_lines[2..4]) {
        let (bx0, bx1, by0, by1) = item.blobs[0];
        let (w, h) = (bx1 - bx0 + 1, by1 - by0 + 1);
        let dash = as_written.blobs[0];
        let (dw, dh) = (dash.1 - dash.0 + 1, dash.3 - dash.2 + 1);
        assert!(
            h * 2 <= item.height() && w * 2 <= h * 3 && h * 2 >= w,
            "an item starts with a bullet: {w}×{h} px in a line {} px tall",
            item.height()
        );
        assert!(
            dh * 2 < dw,
            "as written, it starts with a dash: {dw}×{dh} px"
        );
        assert!(h > dh, "the bullet ({w}×{h}) is no dash ({dw}×{dh})");
    }
    assert!(
        keys.iter().all(|k| k.y0 > SCREEN_H / 2),
        "the keys' line at the bottom"
    );
    // Legible: every line at the full contrast of the ink against the
    // background (black on the default grey 128 reads at 5.3:1).
    let ink_on_grey = contrast(
        luminance(&image::Rgb([0, 0, 0])),
        luminance(&image::Rgb([128, 128, 128])),
    );
    for (i, line) in l.iter().enumerate() {
        let c = text_contrast(&drawn, line);
        assert!(
            c >= 0.95 * ink_on_grey,
            "line {i} reads at {c:.2}:1; the ink reads at {ink_on_grey:.2}:1"
        );
    }
}
