//! Scan paths and dwell heat maps from the sessions' cursor files, the
//! mouse-tracking counterparts of Su (2005)'s eye-tracking Figures 5-7
//! (scan paths) and 5-8 (fixation maps).
//!
//! A texsearch session folder holds `sub-<id>_ses-<n>_cursor.tsv.gz` beside
//! the trial CSV `sub-<id>_ses-<n>.csv` and its sidecar `sub-<id>_ses-<n>.json`
//! (docs/experiment.md): one gzip member for the header
//! ([`crate::experiment::session::CURSOR_COLUMNS`]) and one per trial, read
//! with [`read_cursor_rows`], the reader the BIDS export shares. Only the
//! stimulus screen's positions are drawn.
//!
//! - **Scan paths**, `scanpath-<layout>.png`: every analysed trial's cursor
//!   path on that layout over the layout's *Original* image (or, for a set
//!   without that name, its first condition made by the `original`
//!   method, else its first condition: the same background for every
//!   condition, so the paths of different conditions are drawn on one
//!   picture; the target sits in the same place in all of them), one
//!   colour per condition, an open circle at the path's start
//!   and a filled one at its end, where the click was. The image is the
//!   one the sessions' stimulus-set manifest lists, checked against the
//!   sidecar's manifest SHA-256 and the manifest's image SHA-256
//!   ([`crate::stimuli::set::verify_file`]) before anything is drawn on it;
//!   the set is found by `layout_figures::find_stimulus_set` (the
//!   sidecars' folder, or `--stimuli DIR` for data that were moved).
//! - **Per-layout figures**, `layout-<id>_dwell.png` and
//!   `layout-<id>_scanpaths.png`: [`super::layout_figures`].
//! - **Dwell heat maps**, `heatmap-<condition>.png`: [`dwell_map`], the
//!   time the cursor spent at each place, pooled over subjects and layouts,
//!   Gaussian-smoothed with [`HEATMAP_SIGMA_PX`] and scaled to a maximum of
//!   1, as a colour map (dark: never; bright yellow: longest).
//!
//! The work is bounded: at most [`MAX_PATH_POINTS`] points per path
//! (decimated deterministically, [`decimate`]), [`MAX_SCANPATH_FIGURES`]
//! scan-path figures and [`MAX_CURSOR_FILE_BYTES`] per cursor file.
//! Data without cursor files (other tools' CSVs) get no such figures, and
//! the report says why.

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::figures::CursorTrial;
use super::layout_figures::{find_stimulus_set, FoundSet, RecordedSet};
use super::order::ConditionOrder;
use super::plot::{plot_error, register_font, FONT};
use super::{Analysis, AnalysisError};
use crate::condition::{Condition, Method};
use crate::experiment::flow::CursorScreen;
use crate::experiment::session::format::{
    read_cursor_rows, CursorFormatError, SessionFile, SessionFileName,
};
use crate::experiment::session::SessionPaths;
use crate::stimuli::manifest::Manifest;
use crate::texture::Plane;

/// The most points drawn per path; longer paths are decimated.
pub const MAX_PATH_POINTS: usize = 2000;
/// The most scan-path figures (layouts) one report draws.
pub const MAX_SCANPATH_FIGURES: usize = 200;
/// The largest cursor file read, bytes (compressed).
pub const MAX_CURSOR_FILE_BYTES: u64 = 256 << 20;
/// The largest stimulus side drawn on, pixels.
pub const MAX_STIMULUS_SIDE_PX: u32 = 8192;
/// The heat maps' smoothing, stimulus pixels: about 1° of visual angle in
/// Su (2005)'s set-up (1024 pixels over 30°, §5.2.1), the usual width of a
/// fixation map's kernel (Wooding 2002).
pub const HEATMAP_SIGMA_PX: f64 = 34.0;
/// The heat maps' grid cell, stimulus pixels (the map is computed and drawn
/// at this resolution; far finer than the smoothing).
pub const HEATMAP_CELL_PX: usize = 4;

/// One cursor position of a stimulus screen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Seconds since stimulus onset.
    pub t_s: f64,
    /// Horizontal position, stimulus pixels from the left edge.
    pub x_px: f64,
    /// Vertical position, stimulus pixels from the top edge.
    pub y_px: f64,
}

/// A cursor file's stimulus-screen paths.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CursorFile {
    /// Per trial (the `trial` column's value), its positions in order.
    pub paths: HashMap<String, Vec<Sample>>,
    /// Bytes after the last complete gzip member: a torn member left by a
    /// crash, which `run --resume` would move aside; ignored here too.
    pub torn_bytes: usize,
}

/// Why a cursor file, or the sidecar beside it, could not be used.
#[derive(Debug, thiserror::Error)]
pub enum CursorError {
    /// The file could not be read, or is not a cursor file.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A row of the file is malformed.
    #[error("{path}: line {line} (of the decompressed file): {message}")]
    Row {
        /// The file.
        path: PathBuf,
        /// 1-based line in the decompressed text (1 is the header).
        line: usize,
        /// What was expected.
        message: String,
    },
    /// The stimulus set named with `--stimuli` is not the one the sessions
    /// used: its manifest has another SHA-256.
    #[error("{}: this stimulus set is not the one the sessions used: its manifest.json has SHA-256 {found}, the sessions' sidecars record {recorded}", dir.display())]
    StimuliMismatch {
        /// The folder given.
        dir: PathBuf,
        /// SHA-256 of its `manifest.json`.
        found: String,
        /// The SHA-256 the sidecars recorded.
        recorded: String,
    },
}

/// Parses a cursor file's `bytes` (`path` is for messages) with
/// [`read_cursor_rows`], keeping the stimulus screens' positions. A torn
/// last member is left out and counted, the rule `run --resume` applies.
///
/// # Errors
/// [`CursorError::File`] when no header member decodes (not a gzip file,
/// or not a cursor file); [`CursorError::Row`] for a row without five
/// fields, or with a trial, screen, time or position that is not one.
pub fn parse_cursor_file(path: &Path, bytes: &[u8]) -> Result<CursorFile, CursorError> {
    let mut out = CursorFile::default();
    let read = read_cursor_rows(bytes, |row, _| {
        if row.sample.screen == CursorScreen::Stimulus {
            out.paths
                .entry(row.trial.to_string())
                .or_default()
                .push(Sample {
                    t_s: row.sample.t_s,
                    x_px: row.sample.x_px,
                    y_px: row.sample.y_px,
                });
        }
    })
    .map_err(|e| match e {
        CursorFormatError::Row { line, message } => CursorError::Row {
            path: path.to_path_buf(),
            line,
            message,
        },
        e @ CursorFormatError::NotCursorFile(_) => CursorError::File {
            path: path.to_path_buf(),
            message: e.to_string(),
        },
    })?;
    out.torn_bytes = read.torn_bytes;
    Ok(out)
}

/// Reads and parses the cursor file at `path` ([`parse_cursor_file`]).
///
/// # Errors
/// [`CursorError`] naming the file: missing, unreadable, larger than
/// [`MAX_CURSOR_FILE_BYTES`], or corrupt.
pub fn read_cursor_file(path: &Path) -> Result<CursorFile, CursorError> {
    let file_error = |message: String| CursorError::File {
        path: path.to_path_buf(),
        message,
    };
    let bytes = crate::bounded::read_file(path, MAX_CURSOR_FILE_BYTES).map_err(file_error)?;
    parse_cursor_file(path, &bytes)
}

/// At most `max` (≥ 2) of `points`: every k-th from the first, with k the
/// smallest step that fits, and always the last.
#[must_use]
pub fn decimate<T: Copy>(points: &[T], max: usize) -> Vec<T> {
    let max = max.max(2);
    if points.len() <= max {
        return points.to_vec();
    }
    let step = (points.len() - 1).div_ceil(max - 1);
    let mut out: Vec<T> = points.iter().step_by(step).copied().collect();
    if (points.len() - 1) % step != 0 {
        out.push(points[points.len() - 1]);
    }
    out
}

/// The dwell map of `paths` on a `width_px` × `height_px` stimulus:
/// [`dwell_density`] scaled so its maximum is 1 (all zeros when no time
/// was spent on the image).
///
/// # Panics
/// If `cell_px` is 0.
#[must_use]
pub fn dwell_map(
    paths: &[(&[Sample], f64)],
    width_px: usize,
    height_px: usize,
    cell_px: usize,
    sigma_px: f64,
) -> Plane {
    let mut map = dwell_density(paths, width_px, height_px, cell_px, sigma_px);
    let max = map.data().iter().copied().fold(0.0f32, f32::max);
    let scale = if max > 0.0 { 1.0 / max } else { 0.0 };
    map.data_mut().iter_mut().for_each(|v| *v *= scale);
    map
}

/// The time the cursor spent at each place of a `width_px` × `height_px`
/// stimulus, s per cell: each path is its samples and the time it ended
/// (the click), s. Each sample weighs the time until the next one (the
/// last one until the end), is binned into cells of `cell_px` pixels, and
/// the sum is smoothed with [`smooth`] (σ = `sigma_px` stimulus pixels).
/// Positions beside the image are left out.
///
/// # Panics
/// If `cell_px` is 0.
#[must_use]
pub fn dwell_density(
    paths: &[(&[Sample], f64)],
    width_px: usize,
    height_px: usize,
    cell_px: usize,
    sigma_px: f64,
) -> Plane {
    assert!(cell_px > 0, "cell_px must be positive");
    let (w, h) = (
        width_px.div_ceil(cell_px).max(1),
        height_px.div_ceil(cell_px).max(1),
    );
    let mut grid = vec![0.0f64; w * h];
    for (samples, end_t_s) in paths {
        for (k, s) in samples.iter().enumerate() {
            let next = samples.get(k + 1).map_or(*end_t_s, |n| n.t_s);
            let dwell_s = (next - s.t_s).max(0.0);
            if dwell_s == 0.0
                || !(0.0..width_px as f64).contains(&s.x_px)
                || !(0.0..height_px as f64).contains(&s.y_px)
            {
                continue;
            }
            let (cx, cy) = (s.x_px as usize / cell_px, s.y_px as usize / cell_px);
            grid[cy * w + cx] += dwell_s;
        }
    }
    let map = smooth(&grid, w, h, sigma_px / cell_px as f64);
    Plane::new(w, h, map.iter().map(|&v| v as f32).collect())
}

/// Convolves the `w` × `h` grid (row-major) with a Gaussian of
/// `sigma_cells` (truncated at 4σ, weights summing to one), separably, the
/// grid taken as zero outside: a density estimate, so no dwell time is
/// mirrored back in at the borders (which would move a peak near an edge).
/// `sigma_cells` ≤ 0 or not finite returns the grid unchanged.
#[must_use]
pub fn smooth(grid: &[f64], w: usize, h: usize, sigma_cells: f64) -> Vec<f64> {
    if !(sigma_cells.is_finite() && sigma_cells > 0.0) {
        return grid.to_vec();
    }
    let radius = (4.0 * sigma_cells).ceil() as isize;
    let mut kernel: Vec<f64> = (-radius..=radius)
        .map(|d| (-((d * d) as f64) / (2.0 * sigma_cells * sigma_cells)).exp())
        .collect();
    let total: f64 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= total);
    let pass = |src: &[f64], along_x: bool| {
        let mut dst = vec![0.0f64; w * h];
        for y in 0..h {
            for x in 0..w {
                let v = src[y * w + x];
                if v == 0.0 {
                    continue;
                }
                for (k, &weight) in kernel.iter().enumerate() {
                    let d = k as isize - radius;
                    let (tx, ty) = if along_x {
                        (x as isize + d, y as isize)
                    } else {
                        (x as isize, y as isize + d)
                    };
                    if (0..w as isize).contains(&tx) && (0..h as isize).contains(&ty) {
                        dst[ty as usize * w + tx as usize] += v * weight;
                    }
                }
            }
        }
        dst
    };
    pass(&pass(grid, true), false)
}

/// Viridis (matplotlib's), at nine stops, linearly interpolated: dark blue
/// for 0 through green to yellow for 1; perceptually uniform and readable
/// in grey.
#[must_use]
pub fn viridis(v: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 9] = [
        [68.0, 1.0, 84.0],
        [71.0, 44.0, 122.0],
        [59.0, 81.0, 139.0],
        [44.0, 113.0, 142.0],
        [33.0, 144.0, 141.0],
        [39.0, 173.0, 129.0],
        [92.0, 200.0, 99.0],
        [170.0, 220.0, 50.0],
        [253.0, 231.0, 37.0],
    ];
    let x = v.clamp(0.0, 1.0) * 8.0;
    let i = (x.floor() as usize).min(7);
    let f = x - i as f32;
    let mix = |c: usize| (STOPS[i][c] + f * (STOPS[i + 1][c] - STOPS[i][c])).round() as u8;
    [mix(0), mix(1), mix(2)]
}

/// The height of the strip under a figure that holds its caption.
const STRIP_PX: u32 = 56;

/// A file-name-safe form of a layout id.
pub(crate) fn file_stem(id: &str) -> String {
    id.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// A grey image as an RGB canvas with a white strip of `strip_px` below.
fn canvas(gray: &[u8], width: u32, height: u32, strip_px: u32) -> Vec<u8> {
    let mut rgb = vec![255u8; (width * (height + strip_px) * 3) as usize];
    for (k, &g) in gray.iter().enumerate() {
        rgb[3 * k..3 * k + 3].fill(g);
    }
    rgb
}

/// `rgb` (`width` × `height`, 8-bit RGB) as PNG bytes.
pub(crate) fn encode_png(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>, AnalysisError> {
    let mut out = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut out),
        rgb,
        width,
        height,
        image::ExtendedColorType::Rgb8,
    )
    .map_err(plot_error)?;
    Ok(out)
}

/// A path to draw: its condition, and its points in stimulus pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct DrawnPath {
    /// The condition, for the colour.
    pub condition: Condition,
    /// The positions, in order (already decimated).
    pub points: Vec<(f64, f64)>,
}

/// Draws `paths` over the grey `background` (`width` × `height`, row-major)
/// with a caption strip below; returns PNG bytes. Points beside the image
/// are drawn at its edge.
///
/// # Errors
/// [`AnalysisError::Plot`] if drawing or encoding fails.
pub fn scanpath_png(
    background: &[u8],
    width: u32,
    height: u32,
    paths: &[DrawnPath],
    order: &ConditionOrder,
    caption: &str,
) -> Result<Vec<u8>, AnalysisError> {
    register_font();
    let key = ColourKey::new(order, width);
    let strip_px = STRIP_PX + KEY_ROW_PX * (key.rows - 1);
    let mut rgb = canvas(background, width, height, strip_px);
    let total_h = height + strip_px;
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, total_h)).into_drawing_area();
        let clamp = |(x, y): (f64, f64)| {
            (
                x.clamp(0.0, f64::from(width - 1)).round() as i32,
                y.clamp(0.0, f64::from(height - 1)).round() as i32,
            )
        };
        for p in paths {
            let colour = order.colour(p.condition);
            let pts: Vec<(i32, i32)> = p.points.iter().copied().map(clamp).collect();
            root.draw(&PathElement::new(pts.clone(), colour.stroke_width(2)))
                .map_err(plot_error)?;
            if let (Some(&first), Some(&last)) = (pts.first(), pts.last()) {
                root.draw(&Circle::new(first, 7, colour.stroke_width(2)))
                    .map_err(plot_error)?;
                root.draw(&Circle::new(last, 5, colour.filled()))
                    .map_err(plot_error)?;
            }
        }
        draw_strip(&root, height, caption, Some(&key))?;
        root.present().map_err(plot_error)?;
    }
    encode_png(&rgb, width, total_h)
}

/// The colour key of a scan-path figure: the conditions in the figures'
/// order with their colours, [`KEY_ENTRY_PX`] (or more for a long name)
/// apart, on as many rows as a figure `width` pixels wide needs.
struct ColourKey {
    /// Each entry: condition, colour, position in the strip (x, row).
    entries: Vec<(Condition, RGBColor, i32, u32)>,
    /// Rows used (at least one).
    rows: u32,
}

/// The width of a key entry, pixels (a long name takes more).
const KEY_ENTRY_PX: i32 = 130;
/// The height of each key row after the first, pixels.
const KEY_ROW_PX: u32 = 24;

impl ColourKey {
    fn new(order: &ConditionOrder, width: u32) -> ColourKey {
        let right = i32::try_from(width).unwrap_or(i32::MAX);
        let (mut x, mut row) = (8, 0);
        let mut entries = Vec::new();
        let conditions = order.figure_order();
        // The thesis's five always stay on one row, as they always were.
        let wrap = conditions.len() > 5;
        for c in conditions {
            // 28 px of line and gap, about 9 px per character of the name.
            let drawn = 28 + 9 * c.name().len() as i32;
            let w = KEY_ENTRY_PX.max(drawn + 12);
            if wrap && x > 8 && x + drawn > right {
                x = 8;
                row += 1;
            }
            entries.push((c, order.colour(c), x, row));
            x += w;
        }
        ColourKey {
            entries,
            rows: row + 1,
        }
    }
}

/// The caption strip below a figure of `height` pixels: the caption, and
/// (for scan paths) a colour key of the conditions.
fn draw_strip<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    height: u32,
    caption: &str,
    key: Option<&ColourKey>,
) -> Result<(), AnalysisError> {
    let y = height as i32 + 6;
    let style = TextStyle::from((FONT, 16).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Top));
    root.draw(&Text::new(caption.to_string(), (8, y), style.clone()))
        .map_err(plot_error)?;
    for &(c, colour, x, row) in key.map_or(&[][..], |k| &k.entries[..]) {
        let y = y + (KEY_ROW_PX * row) as i32;
        root.draw(&PathElement::new(
            vec![(x, y + 33), (x + 22, y + 33)],
            colour.stroke_width(4),
        ))
        .map_err(plot_error)?;
        root.draw(&Text::new(c.name(), (x + 28, y + 25), style.clone()))
            .map_err(plot_error)?;
    }
    Ok(())
}

/// Draws a dwell map (values 0–1) as a colour map, each cell
/// `cell_px` pixels square, with a caption strip below; returns PNG bytes.
///
/// # Errors
/// [`AnalysisError::Plot`] if drawing or encoding fails.
pub fn heatmap_png(map: &Plane, cell_px: usize, caption: &str) -> Result<Vec<u8>, AnalysisError> {
    register_font();
    let (w, h) = (
        (map.width() * cell_px) as u32,
        (map.height() * cell_px) as u32,
    );
    let mut rgb = vec![255u8; (w * (h + STRIP_PX) * 3) as usize];
    for y in 0..h as usize {
        for x in 0..w as usize {
            let c = viridis(map.get(x / cell_px, y / cell_px));
            let k = 3 * (y * w as usize + x);
            rgb[k..k + 3].copy_from_slice(&c);
        }
    }
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h + STRIP_PX)).into_drawing_area();
        draw_strip(&root, h, caption, None)?;
        root.present().map_err(plot_error)?;
    }
    encode_png(&rgb, w, h + STRIP_PX)
}

/// The cursor files beside session CSVs: `sub-<id>_ses-<n>.csv` →
/// `sub-<id>_ses-<n>_cursor.tsv.gz` (and the sidecar `.json`); `None` for
/// a file not named like a session.
pub(crate) fn session_files(csv: &Path) -> Option<(PathBuf, PathBuf)> {
    let name = SessionFileName::parse(csv.file_name()?.to_str()?)?;
    if name.file != SessionFile::Csv || name.torn.is_some() {
        return None;
    }
    let paths = SessionPaths::new(csv.parent()?, &name.subject, name.session);
    Some((paths.cursor, paths.sidecar))
}

/// The cursor figures and the report lines about them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CursorFigures {
    /// File names and bytes.
    pub files: Vec<(String, Vec<u8>)>,
    /// Markdown list items (each a line) for the report's "Figures".
    pub markdown: String,
}

/// One analysed trial with its cursor path.
pub(crate) struct PathTrial<'a> {
    /// The trial.
    pub trial: &'a CursorTrial,
    /// Its stimulus-screen cursor positions.
    pub samples: &'a [Sample],
}

/// Reads the cursor files of `a`'s sessions and draws the scan-path and
/// heat-map figures.
///
/// # Errors
/// [`AnalysisError::Cursor`] for a missing or corrupt cursor file or
/// sidecar of a session whose folder has cursor files;
/// [`AnalysisError::Plot`] if drawing fails.
pub fn render(a: &Analysis) -> Result<CursorFigures, AnalysisError> {
    let mut out = CursorFigures::default();
    // The session files of every CSV that has analysed trials.
    let mut used: Vec<u32> = a.figures.cursor_trials.iter().map(|t| t.file).collect();
    used.sort_unstable();
    used.dedup();
    let sessions: Vec<(u32, PathBuf, PathBuf)> = used
        .iter()
        .filter_map(|&f| {
            let (cursor, sidecar) = session_files(&a.files[f as usize])?;
            Some((f, cursor, sidecar))
        })
        .collect();
    if !sessions.iter().any(|(_, c, _)| c.exists()) {
        out.markdown = "- No scan paths or dwell heat maps: the data files have no texsearch cursor files (`sub-<id>_ses-<n>_cursor.tsv.gz`) beside them.\n".to_string();
        return Ok(out);
    }
    let mut cursor_files: HashMap<u32, CursorFile> = HashMap::new();
    let mut sidecars: Vec<SessionStimuli> = Vec::new();
    let mut torn = Vec::new();
    for (f, cursor, sidecar) in &sessions {
        let file = read_cursor_file(cursor)?;
        if file.torn_bytes > 0 {
            torn.push(format!("{} ({} bytes)", cursor.display(), file.torn_bytes));
        }
        cursor_files.insert(*f, file);
        sidecars.push(read_session_stimuli(sidecar)?);
    }
    let size = (
        sidecars[0].stimulus_set.width_px,
        sidecars[0].stimulus_set.height_px,
    );
    if let Some(other) = sidecars
        .iter()
        .find(|s| (s.stimulus_set.width_px, s.stimulus_set.height_px) != size)
    {
        out.markdown = format!(
            "- No scan paths or dwell heat maps: the sessions' stimuli differ in size ({}×{} and {}×{} pixels).\n",
            size.0, size.1, other.stimulus_set.width_px, other.stimulus_set.height_px
        );
        return Ok(out);
    }
    if size.0 == 0 || size.1 == 0 || size.0 > MAX_STIMULUS_SIDE_PX || size.1 > MAX_STIMULUS_SIDE_PX
    {
        out.markdown = format!(
            "- No scan paths or dwell heat maps: the sidecars give a stimulus of {}×{} pixels (at most {MAX_STIMULUS_SIDE_PX} a side is drawn).\n",
            size.0, size.1
        );
        return Ok(out);
    }
    let trials: Vec<PathTrial<'_>> = a
        .figures
        .cursor_trials
        .iter()
        .filter_map(|t| {
            let samples = cursor_files.get(&t.file)?.paths.get(&t.trial)?;
            (!samples.is_empty()).then_some(PathTrial { trial: t, samples })
        })
        .collect();
    let _ = writeln!(
        out.markdown,
        "- Cursor paths: {} of the {} analysed trials have one, from {} session{}.",
        trials.len(),
        a.n_analysed,
        sessions.len(),
        if sessions.len() == 1 { "" } else { "s" }
    );
    if !torn.is_empty() {
        let _ = writeln!(
            out.markdown,
            "- A torn last gzip member (a crash while writing) was left out, as `run --resume` would cut it: {}.",
            torn.join(", ")
        );
    }
    let recorded: Vec<RecordedSet> = sidecars.into_iter().map(|s| s.stimulus_set).collect();
    let options = &a.options.layout_figures;
    let set = find_stimulus_set(&recorded, options.stimuli_dir.as_deref())?;
    let order = &a.figures.order;
    scanpaths(&trials, &set, size, order, &mut out)?;
    super::layout_figures::render(
        &trials,
        &set,
        size,
        order,
        options,
        &mut out.files,
        &mut out.markdown,
    )?;
    heatmaps(&trials, size, order, &mut out)?;
    Ok(out)
}

/// The part of a session's sidecar the figures need.
#[derive(serde::Deserialize)]
struct SessionStimuli {
    stimulus_set: RecordedSet,
}

/// The largest sidecar read, bytes (it holds the experiment file and the
/// schedule; a few hundred KB in practice).
const MAX_SIDECAR_BYTES: u64 = 64 << 20;

/// Reads the stimulus set's record from the sidecar at `path`.
fn read_session_stimuli(path: &Path) -> Result<SessionStimuli, CursorError> {
    read_sidecar(path).map_err(|message| CursorError::File {
        path: path.to_path_buf(),
        message: format!("the session's sidecar (needed for the stimulus set and size): {message}"),
    })
}

/// Reads the part `T` of the session sidecar at `path` (at most
/// [`MAX_SIDECAR_BYTES`]); the error in words, without the path.
pub(crate) fn read_sidecar<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, String> {
    let bytes = crate::bounded::read_file(path, MAX_SIDECAR_BYTES)?;
    serde_json::from_slice(&bytes).map_err(|e| e.to_string())
}

/// The condition whose image the scan paths are drawn over: Original, or
/// for a set without it the first made by the `original` method, else
/// the set's first.
fn background_condition(manifest: &Manifest) -> Condition {
    let set = manifest.condition_set();
    if set.get(Condition::ORIGINAL).is_some() {
        return Condition::ORIGINAL;
    }
    set.specs()
        .iter()
        .find(|s| matches!(s.method, Method::Original))
        .or_else(|| set.specs().first())
        .map_or(Condition::ORIGINAL, |s| s.condition)
}

fn scanpaths(
    trials: &[PathTrial<'_>],
    set: &FoundSet,
    (width, height): (u32, u32),
    order: &ConditionOrder,
    out: &mut CursorFigures,
) -> Result<(), AnalysisError> {
    let (dir, manifest) = match set {
        Ok(m) => m,
        Err(reason) => {
            let _ = writeln!(out.markdown, "- No scan paths: {reason}.");
            return Ok(());
        }
    };
    let background = background_condition(manifest);
    let mut by_layout: BTreeMap<&str, Vec<&PathTrial<'_>>> = BTreeMap::new();
    for t in trials {
        by_layout.entry(&t.trial.layout).or_default().push(t);
    }
    let n_layouts = by_layout.len();
    let mut drawn = 0;
    let mut skipped = Vec::new();
    for (layout, paths) in by_layout.into_iter().take(MAX_SCANPATH_FIGURES) {
        let Some(entry) = manifest.image(layout, background) else {
            skipped.push(format!("{layout} (not in the manifest)"));
            continue;
        };
        let image = crate::stimuli::set::verify_file(dir, &entry.file, &entry.sha256)
            .map_err(|e| e.to_string())
            .and_then(|bytes| {
                crate::imageio::decode_grey8_png(&dir.join(&entry.file), &bytes)
                    .map_err(|e| e.to_string())
            });
        let gray = match image {
            Ok(img) if img.width_px == width && img.height_px == height => {
                image::GrayImage::from_raw(width, height, img.pixels)
                    .expect("a decoded image holds its pixels")
            }
            Ok(img) => {
                skipped.push(format!(
                    "{layout} ({} is {}×{}, the sessions' stimuli {width}×{height})",
                    entry.file, img.width_px, img.height_px
                ));
                continue;
            }
            Err(reason) => {
                skipped.push(format!("{layout} ({reason})"));
                continue;
            }
        };
        let mut subjects: Vec<&str> = paths.iter().map(|p| p.trial.subject.as_str()).collect();
        subjects.sort_unstable();
        subjects.dedup();
        let drawn_paths: Vec<DrawnPath> = paths
            .iter()
            .map(|p| DrawnPath {
                condition: p.trial.condition,
                points: decimate(p.samples, MAX_PATH_POINTS)
                    .iter()
                    .map(|s| (s.x_px, s.y_px))
                    .collect(),
            })
            .collect();
        let caption = format!(
            "Layout {layout}: {} cursor paths of {} subjects over the {background}; ○ start, ● click",
            drawn_paths.len(),
            subjects.len()
        );
        let png = scanpath_png(gray.as_raw(), width, height, &drawn_paths, order, &caption)?;
        out.files
            .push((format!("scanpath-{}.png", file_stem(layout)), png));
        drawn += 1;
    }
    let _ = write!(
        out.markdown,
        "- `scanpath-<layout>.png` ({drawn} figure{}): every analysed cursor path on the layout, drawn over its {background} image, one colour per condition, open circle at the start, filled circle at the click; at most {MAX_PATH_POINTS} points per path",
        if drawn == 1 { "" } else { "s" }
    );
    if n_layouts > MAX_SCANPATH_FIGURES {
        let _ = write!(
            out.markdown,
            "; only the first {MAX_SCANPATH_FIGURES} of {n_layouts} layouts (by id) are drawn"
        );
    }
    out.markdown.push_str(".\n");
    if !skipped.is_empty() {
        let _ = writeln!(out.markdown, "- No scan path for {}.", skipped.join("; "));
    }
    Ok(())
}

fn heatmaps(
    trials: &[PathTrial<'_>],
    (width, height): (u32, u32),
    order: &ConditionOrder,
    out: &mut CursorFigures,
) -> Result<(), AnalysisError> {
    let mut drawn = Vec::new();
    for c in order.figure_order() {
        let paths: Vec<(&[Sample], f64)> = trials
            .iter()
            .filter(|t| t.trial.condition == c)
            .map(|t| (t.samples, t.trial.rt_s))
            .collect();
        if paths.is_empty() {
            continue;
        }
        let map = dwell_map(
            &paths,
            width as usize,
            height as usize,
            HEATMAP_CELL_PX,
            HEATMAP_SIGMA_PX,
        );
        let caption = format!(
            "{}: cursor dwell time, {} trials pooled over subjects and layouts; σ = {HEATMAP_SIGMA_PX} px; bright = longest",
            c.name(),
            paths.len()
        );
        out.files.push((
            format!("heatmap-{}.png", c.name()),
            heatmap_png(&map, HEATMAP_CELL_PX, &caption)?,
        ));
        drawn.push(c.name());
    }
    let _ = writeln!(
        out.markdown,
        "- `heatmap-<condition>.png` ({}): where the cursor dwelt on the stimulus — each position weighted by the time until the next one (the last until the click), pooled over subjects and layouts, smoothed with a Gaussian of σ = {HEATMAP_SIGMA_PX} px, scaled to a maximum of 1 (viridis: dark never, yellow longest).",
        drawn.join(", ")
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gz(text: &str) -> Vec<u8> {
        use std::io::Write as _;
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        e.write_all(text.as_bytes()).unwrap();
        e.finish().unwrap()
    }

    #[test]
    fn decimation_keeps_the_ends_and_the_cap() {
        let v: Vec<usize> = (0..10).collect();
        assert_eq!(decimate(&v, 20), v);
        assert_eq!(decimate(&v, 4), vec![0, 3, 6, 9]);
        assert_eq!(decimate(&v, 3), vec![0, 5, 9]);
        let long: Vec<usize> = (0..100_001).collect();
        let d = decimate(&long, MAX_PATH_POINTS);
        assert!(d.len() <= MAX_PATH_POINTS);
        assert_eq!((d[0], *d.last().unwrap()), (0, 100_000));
    }

    #[test]
    fn dwell_map_peaks_where_the_cursor_stayed_longest() {
        let s = |t_s, x_px, y_px| Sample { t_s, x_px, y_px };
        // 0.1 s at (40, 40), 2 s at (300, 200), 0.5 s at (500, 100).
        let path = [
            s(0.0, 40.0, 40.0),
            s(0.1, 300.0, 200.0),
            s(2.1, 500.0, 100.0),
        ];
        let map = dwell_map(&[(&path, 2.6)], 640, 480, 4, 16.0);
        let (k, &max) = map
            .data()
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap();
        assert_eq!(max, 1.0);
        assert_eq!((k % map.width(), k / map.width()), (75, 50));
        assert!(map.get(125, 25) < 0.5 && map.get(125, 25) > 0.1);
    }

    #[test]
    fn smoothing_an_impulse_gives_the_sampled_gaussian() {
        let (w, h, sigma) = (41, 31, 3.0);
        let mut grid = vec![0.0; w * h];
        grid[15 * w + 20] = 2.0;
        let out = smooth(&grid, w, h, sigma);
        let g = |d: f64| (-d * d / (2.0 * sigma * sigma)).exp();
        let norm: f64 = (-12..=12).map(|d| g(f64::from(d))).sum();
        for (y, x) in [(15, 20), (15, 23), (18, 17), (10, 30)] {
            let dx = x as f64 - 20.0;
            let dy = y as f64 - 15.0;
            let expect = 2.0 * g(dx) * g(dy) / (norm * norm);
            assert!((out[y * w + x] - expect).abs() < 1e-12, "{x},{y}");
        }
        // Nothing is lost away from the borders.
        assert!((out.iter().sum::<f64>() - 2.0).abs() < 1e-12);
    }

    #[test]
    fn a_torn_last_member_is_left_out_and_counted() {
        let mut bytes = gz("trial\tscreen\tt_s\tx_px\ty_px\n");
        bytes.extend(gz("1\tcalibration\t0.1\t5\t5\n1\tstimulus\t0.0\t10\t20\n"));
        let whole = gz("2\tstimulus\t0.0\t1\t2\n");
        bytes.extend(&whole[..whole.len() / 2]);
        let f = parse_cursor_file(Path::new("c.tsv.gz"), &bytes).unwrap();
        assert_eq!(f.torn_bytes, whole.len() / 2);
        assert_eq!(f.paths.len(), 1);
        assert_eq!(
            f.paths["1"],
            vec![Sample {
                t_s: 0.0,
                x_px: 10.0,
                y_px: 20.0
            }]
        );
    }

    #[test]
    fn corrupt_files_are_errors_naming_the_file_and_line() {
        let p = Path::new("sub-1_ses-1_cursor.tsv.gz");
        let e = parse_cursor_file(p, b"not gzip at all")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("sub-1_ses-1_cursor.tsv.gz: not a cursor file"),
            "{e}"
        );
        let e = parse_cursor_file(p, &gz("a\tb\n")).unwrap_err().to_string();
        assert!(e.contains("first line is \"a\\tb\""), "{e}");
        let mut bytes = gz("trial\tscreen\tt_s\tx_px\ty_px\n");
        bytes.extend(gz("1\tstimulus\t0.0\t10\t20\n1\tstimulus\tNaN\t10\t20\n"));
        let e = parse_cursor_file(p, &bytes).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("column t_s"), "{e}");
    }

    #[test]
    fn viridis_runs_from_dark_blue_to_yellow() {
        assert_eq!(viridis(0.0), [68, 1, 84]);
        assert_eq!(viridis(1.0), [253, 231, 37]);
        assert_eq!(viridis(2.0), viridis(1.0));
    }
}
