//! Per-layout figures: for each layout, its conditions side by side, each
//! panel the stimulus image the subjects saw (grey, in stimulus
//! coordinates) with what the cursor did on it — the mouse-tracking
//! counterparts of Su (2005)'s Figure 5-8 (fixation maps) and Figure 5-7
//! (scan paths with fixations as circles sized by their duration).
//!
//! - `layout-<id>_dwell.png`: per condition, the cursor's dwell time per
//!   trial ([`super::cursor::dwell_density`], σ =
//!   [`super::cursor::HEATMAP_SIGMA_PX`]) as a translucent viridis overlay
//!   on the image, one scale for all panels of the layout (the brightest
//!   place of the figure is where the cursor spent the most time per
//!   trial), the target outlined.
//! - `layout-<id>_scanpaths.png`: per condition, every analysed trial's
//!   cursor path in the condition's colour, each pause ([`pauses`]: the
//!   cursor within [`PAUSE_RADIUS_PX`] for at least [`PAUSE_MIN_S`]) as a
//!   circle whose area is proportional to its duration
//!   ([`pause_circle_radius_px`]), the click (the path's last position) as
//!   a cross, the target outlined.
//!
//! Panels run from Sharper to Blurrier, like every figure of the report;
//! each is captioned with the condition, the layout and its number of
//! trials. The images are read from the sessions' stimulus set, found by
//! `find_stimulus_set` (the sidecars' folder, or `--stimuli DIR`) and
//! accepted only when its `manifest.json` has the SHA-256 the sidecars
//! recorded; each image must then have the SHA-256 the manifest lists.
//! Without the set the figures are skipped and the report says why.
//!
//! The output is bounded: at most [`LayoutFigureOptions::max_layouts`]
//! layouts (the first by id; [`DEFAULT_LAYOUT_FIGURES`] by default, at
//! most [`MAX_LAYOUT_FIGURES`]), panels of [`PANEL_SIDE_PX`] on their
//! longer side whatever the stimulus size.
//!
//! ```
//! use texsearch::analysis::cursor::Sample;
//! use texsearch::analysis::layout_figures::{pauses, pause_circle_radius_px};
//! let s = |t_s, x_px, y_px| Sample { t_s, x_px, y_px };
//! // Still at (50, 40) from 0.0625 s to 1.0625 s, then off to the click.
//! let path = [s(0.0, 10.0, 10.0), s(0.0625, 50.0, 40.0), s(1.0625, 90.0, 70.0)];
//! let p = pauses(&path, 1.125, 4.0, 0.1);
//! assert_eq!(p.len(), 1);
//! assert_eq!((p[0].x_px, p[0].y_px, p[0].duration_s), (50.0, 40.0, 1.0));
//! // Four times the duration, twice the radius.
//! assert_eq!(pause_circle_radius_px(4.0), 2.0 * pause_circle_radius_px(1.0));
//! ```

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::cursor::{
    dwell_density, encode_png, file_stem, viridis, CursorError, PathTrial, Sample, HEATMAP_CELL_PX,
    HEATMAP_SIGMA_PX, MAX_PATH_POINTS,
};
use super::order::ConditionOrder;
use super::plot::{plot_error, register_font, FONT};
use super::AnalysisError;
use crate::condition::Condition;
use crate::stimuli::manifest::{Manifest, Region, MANIFEST_FILE};
use crate::texture::{resample, Plane, Resampling};

/// A pause's shortest duration, s: the cursor still for 100 ms, about
/// the shortest fixation an eye tracker's analysis counts (Salvucci &
/// Goldberg 2000 use 100–200 ms).
pub const PAUSE_MIN_S: f64 = 0.1;
/// How far the cursor may drift during a pause, stimulus pixels (from the
/// pause's first position).
pub const PAUSE_RADIUS_PX: f64 = 4.0;
/// The circle of a 1-second pause, radius in figure pixels; a pause of
/// `d` seconds gets `√d` times this (area proportional to duration).
pub const PAUSE_CIRCLE_PX_PER_SQRT_S: f64 = 9.0;
/// The largest pause circle drawn, radius in figure pixels (a pause of
/// about 20 s); longer pauses are drawn at this size.
pub const PAUSE_CIRCLE_MAX_PX: f64 = 40.0;
/// A panel's longer side, figure pixels: the stimulus is resampled to it.
pub const PANEL_SIDE_PX: u32 = 320;
/// The space between and around panels, figure pixels.
pub const PANEL_GAP_PX: u32 = 8;
/// The caption under each panel, figure pixels.
const CAPTION_PX: u32 = 42;
/// The legend line under the panels, figure pixels.
const LEGEND_PX: u32 = 26;
/// The dwell overlay's opacity at the figure's largest dwell time (0–1);
/// it falls linearly to 0 where the cursor never was.
pub const DWELL_OVERLAY_MAX_ALPHA: f32 = 0.75;
/// Layouts drawn when `--layout-figures` is not given.
pub const DEFAULT_LAYOUT_FIGURES: u32 = 50;
/// The most layouts `--layout-figures` may ask for.
pub const MAX_LAYOUT_FIGURES: u32 = 500;

/// Where the per-layout figures find the stimulus set and how many they
/// draw (`analyze --stimuli`, `--layout-figures`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LayoutFigureOptions {
    /// The set's folder when the data were moved from where the sidecars
    /// say it was; accepted only with the recorded manifest SHA-256.
    pub stimuli_dir: Option<PathBuf>,
    /// The most layouts drawn (the first by id); 0 draws none.
    pub max_layouts: u32,
}

impl Default for LayoutFigureOptions {
    /// The sidecars' folder, [`DEFAULT_LAYOUT_FIGURES`] layouts.
    fn default() -> Self {
        LayoutFigureOptions {
            stimuli_dir: None,
            max_layouts: DEFAULT_LAYOUT_FIGURES,
        }
    }
}

/// A pause of the cursor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pause {
    /// Where, stimulus pixels: the positions' mean, each weighted by the
    /// time the cursor stayed there.
    pub x_px: f64,
    /// Where, stimulus pixels (see `x_px`).
    pub y_px: f64,
    /// When it began, s since stimulus onset.
    pub start_s: f64,
    /// How long it lasted, s.
    pub duration_s: f64,
}

/// The pauses of a path: each maximal run of consecutive `samples` within
/// `radius_px` of the run's first one that lasts, from that first
/// sample's time to the next sample's (or to `end_t_s`, the click, for the
/// last run), at least `min_s` seconds. A cursor that is not moved writes
/// no samples, so a still cursor is one sample followed by a gap.
#[must_use]
pub fn pauses(samples: &[Sample], end_t_s: f64, radius_px: f64, min_s: f64) -> Vec<Pause> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < samples.len() {
        let first = samples[i];
        let mut j = i;
        while samples
            .get(j + 1)
            .is_some_and(|s| (s.x_px - first.x_px).hypot(s.y_px - first.y_px) <= radius_px)
        {
            j += 1;
        }
        let end_s = samples.get(j + 1).map_or(end_t_s, |s| s.t_s);
        let duration_s = end_s - first.t_s;
        if duration_s >= min_s {
            let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
            for k in i..=j {
                let next = samples.get(k + 1).map_or(end_t_s, |s| s.t_s);
                let w = (next - samples[k].t_s).max(0.0);
                sx += w * samples[k].x_px;
                sy += w * samples[k].y_px;
                sw += w;
            }
            let (x_px, y_px) = if sw > 0.0 {
                (sx / sw, sy / sw)
            } else {
                (first.x_px, first.y_px)
            };
            out.push(Pause {
                x_px,
                y_px,
                start_s: first.t_s,
                duration_s,
            });
        }
        i = j + 1;
    }
    out
}

/// The radius, figure pixels, of the circle of a pause of `duration_s`:
/// [`PAUSE_CIRCLE_PX_PER_SQRT_S`] · √duration, so the circle's area is
/// proportional to the duration; at most [`PAUSE_CIRCLE_MAX_PX`].
#[must_use]
pub fn pause_circle_radius_px(duration_s: f64) -> f64 {
    (PAUSE_CIRCLE_PX_PER_SQRT_S * duration_s.max(0.0).sqrt()).min(PAUSE_CIRCLE_MAX_PX)
}

/// Where the panels of a per-layout figure lie.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PanelGrid {
    /// A panel's width, figure pixels.
    pub panel_width_px: u32,
    /// A panel's height, figure pixels.
    pub panel_height_px: u32,
    /// Figure pixels per stimulus pixel.
    pub scale: f64,
    /// Panels, left to right, then row by row.
    pub panels: u32,
    /// Panels per row: all of them up to [`MAX_PANELS_PER_ROW`], else
    /// as few rows as that allows, filled evenly.
    pub columns: u32,
}

/// The most panels side by side in one row of a per-layout figure.
pub const MAX_PANELS_PER_ROW: u32 = 6;

impl PanelGrid {
    /// The grid of `panels` panels of a `width_px` × `height_px` stimulus,
    /// each scaled so its longer side is [`PANEL_SIDE_PX`], in rows of at
    /// most [`MAX_PANELS_PER_ROW`].
    #[must_use]
    pub fn new(width_px: u32, height_px: u32, panels: u32) -> PanelGrid {
        let scale = f64::from(PANEL_SIDE_PX) / f64::from(width_px.max(height_px).max(1));
        let side = |v: u32| ((f64::from(v) * scale).round() as u32).max(1);
        PanelGrid {
            panel_width_px: side(width_px),
            panel_height_px: side(height_px),
            scale,
            panels,
            columns: panels
                .div_ceil(panels.div_ceil(MAX_PANELS_PER_ROW).max(1))
                .max(1),
        }
    }

    /// Rows of panels.
    #[must_use]
    pub fn rows(&self) -> u32 {
        self.panels.div_ceil(self.columns).max(1)
    }

    /// The top-left corner of panel `k` (0-based), figure pixels.
    #[must_use]
    pub fn panel_origin(&self, k: u32) -> (u32, u32) {
        let (column, row) = (k % self.columns, k / self.columns);
        (
            PANEL_GAP_PX + column * (self.panel_width_px + PANEL_GAP_PX),
            PANEL_GAP_PX + row * (self.panel_height_px + CAPTION_PX),
        )
    }

    /// The figure's size, figure pixels.
    #[must_use]
    pub fn figure_size(&self) -> (u32, u32) {
        (
            PANEL_GAP_PX + self.columns * (self.panel_width_px + PANEL_GAP_PX),
            PANEL_GAP_PX + self.rows() * (self.panel_height_px + CAPTION_PX) + LEGEND_PX,
        )
    }

    /// Stimulus pixels `(x, y)` in panel `k`, figure pixels.
    #[must_use]
    pub fn to_figure(&self, k: u32, (x, y): (f64, f64)) -> (f64, f64) {
        let (ox, oy) = self.panel_origin(k);
        (
            f64::from(ox) + x * self.scale,
            f64::from(oy) + y * self.scale,
        )
    }
}

/// The stimulus set as a session's sidecar records it; the manifest hash
/// may be absent in sidecars of other writers.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
pub(crate) struct RecordedSet {
    /// The set's folder when the session ran.
    pub dir: PathBuf,
    /// SHA-256 of its `manifest.json`.
    #[serde(default)]
    pub manifest_sha256: Option<String>,
    /// Stimulus width.
    pub width_px: u32,
    /// Stimulus height.
    pub height_px: u32,
}

/// The stimulus set the figures draw on, or why there is none.
pub(crate) type FoundSet = Result<(PathBuf, Manifest), String>;

/// Finds the stimulus set of `recorded` (one per session): `given`
/// (`--stimuli`) when named, else the folder the sidecars recorded. The
/// set is accepted only if its `manifest.json` has the SHA-256 every
/// sidecar recorded. `Ok(Err(reason))` when there is no set to draw on
/// (sessions of different sets, no hash recorded, the recorded folder
/// missing or changed): the figures are skipped and the report says why.
///
/// # Errors
/// [`CursorError::StimuliMismatch`] when `given` holds a set with another
/// manifest; [`CursorError::File`] when its manifest cannot be read.
pub(crate) fn find_stimulus_set(
    recorded: &[RecordedSet],
    given: Option<&Path>,
) -> Result<FoundSet, CursorError> {
    let Some(first) = recorded.first() else {
        return Ok(Err("no session records a stimulus set".to_string()));
    };
    if let Some(other) = recorded
        .iter()
        .find(|r| r.manifest_sha256 != first.manifest_sha256)
    {
        return Ok(Err(format!(
            "the sessions used different stimulus sets ({} and {})",
            first.dir.display(),
            other.dir.display()
        )));
    }
    let Some(expected) = first.manifest_sha256.as_deref() else {
        return Ok(Err(format!(
            "the sidecars record no SHA-256 of the stimulus set's manifest, so the set ({}) cannot be checked",
            first.dir.display()
        )));
    };
    if let Some(dir) = given {
        let path = dir.join(MANIFEST_FILE);
        let bytes = crate::bounded::read_file(&path, MAX_MANIFEST_BYTES).map_err(|message| {
            CursorError::File {
                path: path.clone(),
                message: format!("the stimulus set given with --stimuli: {message}"),
            }
        })?;
        let found = crate::provenance::sha256_hex(&bytes);
        if found != expected {
            return Err(CursorError::StimuliMismatch {
                dir: dir.to_path_buf(),
                found,
                recorded: expected.to_string(),
            });
        }
        let manifest = Manifest::parse(&path, &bytes).map_err(|e| CursorError::File {
            path: path.clone(),
            message: e.to_string(),
        })?;
        return Ok(Ok((dir.to_path_buf(), manifest)));
    }
    let path = first.dir.join(MANIFEST_FILE);
    let bytes = match crate::bounded::read_file(&path, MAX_MANIFEST_BYTES) {
        Ok(bytes) => bytes,
        Err(message) => {
            return Ok(Err(format!(
                "the stimulus set the sessions used is not where their sidecars say ({}: {message}); if the data were moved, name the set's folder with `--stimuli DIR`",
                path.display()
            )))
        }
    };
    let found = crate::provenance::sha256_hex(&bytes);
    if found != expected {
        return Ok(Err(format!(
            "the stimulus set's manifest {} has changed since the sessions ran (SHA-256 {found}, the sidecars say {expected}); name the set they used with `--stimuli DIR`",
            path.display()
        )));
    }
    Ok(Manifest::parse(&path, &bytes)
        .map(|m| (first.dir.clone(), m))
        .map_err(|e| e.to_string()))
}

/// The largest `manifest.json` read, bytes.
const MAX_MANIFEST_BYTES: u64 = 64 << 20;

/// A layout's images, one per condition in the figures' order, resampled
/// to the panel.
struct Panel {
    condition: Condition,
    colour: RGBColor,
    grey: Vec<u8>,
    target: Region,
}

/// Reads and checks the images of `layout` in the figures' order and
/// resamples each to the panel; `Err` holds the reason for the report.
fn load_panels(
    dir: &Path,
    manifest: &Manifest,
    layout: &str,
    (width, height): (u32, u32),
    grid: &PanelGrid,
    order: &ConditionOrder,
) -> Result<Vec<Panel>, String> {
    let mut out = Vec::new();
    for condition in order.figure_order() {
        let entry = manifest
            .image(layout, condition)
            .ok_or_else(|| format!("no {condition} image in the manifest"))?;
        let bytes = crate::stimuli::set::verify_file(dir, &entry.file, &entry.sha256)
            .map_err(|e| e.to_string())?;
        let img = crate::imageio::decode_grey8_png(&dir.join(&entry.file), &bytes)
            .map_err(|e| e.to_string())?;
        if (img.width_px, img.height_px) != (width, height) {
            return Err(format!(
                "{} is {}×{}, the sessions' stimuli {width}×{height}",
                entry.file, img.width_px, img.height_px
            ));
        }
        let plane = Plane::new(
            width as usize,
            height as usize,
            img.pixels.iter().map(|&g| f32::from(g)).collect(),
        );
        let scaled = resample(
            &plane,
            grid.panel_width_px as usize,
            grid.panel_height_px as usize,
            Resampling::Bilinear,
        );
        out.push(Panel {
            condition,
            colour: order.colour(condition),
            grey: scaled
                .data()
                .iter()
                .map(|&v| v.round().clamp(0.0, 255.0) as u8)
                .collect(),
            target: entry.target.clone(),
        });
    }
    Ok(out)
}

/// The figure's RGB buffer: white, with each panel's grey image in place.
fn panel_canvas(grid: &PanelGrid, panels: &[Panel]) -> Vec<u8> {
    let (fw, fh) = grid.figure_size();
    let mut rgb = vec![255u8; (fw * fh * 3) as usize];
    for (k, panel) in panels.iter().enumerate() {
        let (ox, oy) = grid.panel_origin(k as u32);
        for y in 0..grid.panel_height_px {
            for x in 0..grid.panel_width_px {
                let g = panel.grey[(y * grid.panel_width_px + x) as usize];
                let at = 3 * ((oy + y) * fw + ox + x) as usize;
                rgb[at..at + 3].fill(g);
            }
        }
    }
    rgb
}

/// Blends the dwell maps (one per panel, values 0–1 of the figure's
/// maximum, cells of [`HEATMAP_CELL_PX`] stimulus pixels) over the panels.
fn blend_dwell(rgb: &mut [u8], grid: &PanelGrid, maps: &[Option<Plane>]) {
    let (fw, _) = grid.figure_size();
    for (k, map) in maps.iter().enumerate() {
        let Some(map) = map else { continue };
        let (ox, oy) = grid.panel_origin(k as u32);
        for y in 0..grid.panel_height_px {
            for x in 0..grid.panel_width_px {
                let v = map_at(map, grid.scale, x, y);
                if v <= 0.0 {
                    continue;
                }
                let alpha = DWELL_OVERLAY_MAX_ALPHA * v.min(1.0);
                let colour = viridis(v);
                let at = 3 * ((oy + y) * fw + ox + x) as usize;
                for c in 0..3 {
                    let under = f32::from(rgb[at + c]);
                    rgb[at + c] =
                        (under * (1.0 - alpha) + f32::from(colour[c]) * alpha).round() as u8;
                }
            }
        }
    }
}

/// The dwell map at figure pixel `(x, y)` of a panel of `scale` figure
/// pixels per stimulus pixel: bilinear between the centres of the map's
/// cells, so the cells' grid does not show.
fn map_at(map: &Plane, scale: f64, x: u32, y: u32) -> f32 {
    let cell = |v: u32| ((f64::from(v) + 0.5) / scale / HEATMAP_CELL_PX as f64 - 0.5).max(0.0);
    let (fx, fy) = (cell(x), cell(y));
    let (x0, y0) = (fx as usize, fy as usize);
    let (x0, y0) = (x0.min(map.width() - 1), y0.min(map.height() - 1));
    let (x1, y1) = (
        (x0 + 1).min(map.width() - 1),
        (y0 + 1).min(map.height() - 1),
    );
    let (tx, ty) = ((fx - x0 as f64) as f32, (fy - y0 as f64) as f32);
    let (tx, ty) = (tx.clamp(0.0, 1.0), ty.clamp(0.0, 1.0));
    let top = map.get(x0, y0) * (1.0 - tx) + map.get(x1, y0) * tx;
    let bottom = map.get(x0, y1) * (1.0 - tx) + map.get(x1, y1) * tx;
    top * (1.0 - ty) + bottom * ty
}

/// What one panel shows: its condition's trials on the layout.
struct PanelTrials<'a> {
    trials: Vec<&'a PathTrial<'a>>,
}

/// Draws the target outlines, the captions and the legend; `draw_panel`
/// adds each panel's marks on top of the outline.
fn decorate<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    grid: &PanelGrid,
    layout: &str,
    panels: &[Panel],
    counts: &[usize],
    legend: &str,
    mut draw_panel: impl FnMut(
        &DrawingArea<DB, plotters::coord::Shift>,
        u32,
    ) -> Result<(), AnalysisError>,
) -> Result<(), AnalysisError> {
    const GREY: RGBColor = RGBColor(80, 80, 80);
    let caption_style = |colour: &'static RGBColor| {
        TextStyle::from((FONT, 15).into_font())
            .color(colour)
            .pos(Pos::new(HPos::Left, VPos::Top))
    };
    for (k, panel) in panels.iter().enumerate() {
        let k = k as u32;
        let outline: Vec<(i32, i32)> = panel
            .target
            .polygon
            .iter()
            .chain(panel.target.polygon.first())
            .map(|&[x, y]| {
                let (fx, fy) = grid.to_figure(k, (x, y));
                (fx.round() as i32, fy.round() as i32)
            })
            .collect();
        root.draw(&PathElement::new(outline.clone(), BLACK.stroke_width(3)))
            .map_err(plot_error)?;
        root.draw(&PathElement::new(outline, WHITE.stroke_width(1)))
            .map_err(plot_error)?;
        draw_panel(root, k)?;
        let (ox, oy) = grid.panel_origin(k);
        let y = (oy + grid.panel_height_px + 4) as i32;
        let colour = panel.colour;
        root.draw(&Rectangle::new(
            [(ox as i32, y + 2), (ox as i32 + 12, y + 14)],
            colour.filled(),
        ))
        .map_err(plot_error)?;
        root.draw(&Text::new(
            panel.condition.name().to_string(),
            (ox as i32 + 18, y),
            caption_style(&BLACK),
        ))
        .map_err(plot_error)?;
        let n = counts[k as usize];
        root.draw(&Text::new(
            format!(
                "layout {layout}, {n} trial{}",
                if n == 1 { "" } else { "s" }
            ),
            (ox as i32, y + 19),
            caption_style(&GREY),
        ))
        .map_err(plot_error)?;
    }
    let (_, fh) = grid.figure_size();
    root.draw(&Text::new(
        legend.to_string(),
        (PANEL_GAP_PX as i32, (fh - LEGEND_PX + 4) as i32),
        TextStyle::from((FONT, 14).into_font())
            .color(&BLACK)
            .pos(Pos::new(HPos::Left, VPos::Top)),
    ))
    .map_err(plot_error)?;
    Ok(())
}

/// The dwell figure of one layout: PNG bytes.
fn dwell_png(
    grid: &PanelGrid,
    layout: &str,
    panels: &[Panel],
    by_panel: &[PanelTrials<'_>],
    (width, height): (u32, u32),
) -> Result<Vec<u8>, AnalysisError> {
    // Dwell time per trial, one scale for the whole figure.
    let mut maps: Vec<Option<Plane>> = by_panel
        .iter()
        .map(|p| {
            if p.trials.is_empty() {
                return None;
            }
            let paths: Vec<(&[Sample], f64)> =
                p.trials.iter().map(|t| (t.samples, t.trial.rt_s)).collect();
            let mut map = dwell_density(
                &paths,
                width as usize,
                height as usize,
                HEATMAP_CELL_PX,
                HEATMAP_SIGMA_PX,
            );
            let per_trial = 1.0 / p.trials.len() as f32;
            map.data_mut().iter_mut().for_each(|v| *v *= per_trial);
            Some(map)
        })
        .collect();
    let max = maps
        .iter()
        .flatten()
        .flat_map(|m| m.data().iter().copied())
        .fold(0.0f32, f32::max);
    if max > 0.0 {
        for map in maps.iter_mut().flatten() {
            map.data_mut().iter_mut().for_each(|v| *v /= max);
        }
    }
    let mut rgb = panel_canvas(grid, panels);
    blend_dwell(&mut rgb, grid, &maps);
    let counts: Vec<usize> = by_panel.iter().map(|p| p.trials.len()).collect();
    let legend = format!(
        "Cursor dwell time per trial (smoothed, σ = {HEATMAP_SIGMA_PX} px), one scale for the {} panels: clear = never, yellow = longest. White outline: the target.",
        super::report::count_word(panels.len())
    );
    draw_figure(&mut rgb, grid, |root| {
        decorate(root, grid, layout, panels, &counts, &legend, |_, _| Ok(()))
    })
}

/// The scan-path figure of one layout: PNG bytes.
fn scanpaths_png(
    grid: &PanelGrid,
    layout: &str,
    panels: &[Panel],
    by_panel: &[PanelTrials<'_>],
) -> Result<Vec<u8>, AnalysisError> {
    let mut rgb = panel_canvas(grid, panels);
    let counts: Vec<usize> = by_panel.iter().map(|p| p.trials.len()).collect();
    let legend = format!(
        "Cursor path of each trial; circles: pauses (still within {PAUSE_RADIUS_PX} px for ≥ {} ms), area ∝ duration (1 s: radius {PAUSE_CIRCLE_PX_PER_SQRT_S} px); ×: the click. White outline: the target.",
        (PAUSE_MIN_S * 1000.0).round()
    );
    draw_figure(&mut rgb, grid, |root| {
        decorate(root, grid, layout, panels, &counts, &legend, |root, k| {
            let panel = &panels[k as usize];
            let colour = panel.colour;
            let (ox, oy) = grid.panel_origin(k);
            let (x1, y1) = (
                f64::from(ox + grid.panel_width_px - 1),
                f64::from(oy + grid.panel_height_px - 1),
            );
            let at = |p: (f64, f64)| {
                let (x, y) = grid.to_figure(k, p);
                (
                    x.clamp(f64::from(ox), x1).round() as i32,
                    y.clamp(f64::from(oy), y1).round() as i32,
                )
            };
            for t in &by_panel[k as usize].trials {
                let points: Vec<(i32, i32)> = super::cursor::decimate(t.samples, MAX_PATH_POINTS)
                    .iter()
                    .map(|s| at((s.x_px, s.y_px)))
                    .collect();
                root.draw(&PathElement::new(points.clone(), colour.stroke_width(2)))
                    .map_err(plot_error)?;
                for p in pauses(t.samples, t.trial.rt_s, PAUSE_RADIUS_PX, PAUSE_MIN_S) {
                    let r = pause_circle_radius_px(p.duration_s).round().max(1.0) as u32;
                    let centre = at((p.x_px, p.y_px));
                    root.draw(&Circle::new(centre, r, colour.mix(0.25).filled()))
                        .map_err(plot_error)?;
                    root.draw(&Circle::new(centre, r, colour.stroke_width(2)))
                        .map_err(plot_error)?;
                }
                if let Some(&click) = points.last() {
                    root.draw(&Cross::new(click, 5, BLACK.stroke_width(4)))
                        .map_err(plot_error)?;
                    root.draw(&Cross::new(click, 5, WHITE.stroke_width(2)))
                        .map_err(plot_error)?;
                }
            }
            Ok(())
        })
    })
}

/// How the report names the figures' order: "Sharper to Blurrier" (the
/// most emphasised target first) when an emphasis order is known, else
/// "in the order A, B, C".
fn figure_order_phrase(order: &ConditionOrder) -> String {
    let figure_order = order.figure_order();
    match (order.emphasis(), figure_order.first(), figure_order.last()) {
        (Some(_), Some(first), Some(last)) => format!("{first} to {last}"),
        _ => format!(
            "in the order {}",
            figure_order
                .iter()
                .map(|c| c.name())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// Runs `draw` on the figure's buffer and encodes it as a PNG.
fn draw_figure(
    rgb: &mut [u8],
    grid: &PanelGrid,
    draw: impl FnOnce(
        &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    ) -> Result<(), AnalysisError>,
) -> Result<Vec<u8>, AnalysisError> {
    register_font();
    let (fw, fh) = grid.figure_size();
    {
        let root = BitMapBackend::with_buffer(rgb, (fw, fh)).into_drawing_area();
        draw(&root)?;
        root.present().map_err(plot_error)?;
    }
    encode_png(rgb, fw, fh)
}

/// Draws the per-layout figures of `trials` on the stimulus set `set`
/// (stimuli of `size` pixels) into `files`, and the report's lines about
/// them into `markdown`.
///
/// # Errors
/// [`AnalysisError::Plot`] if drawing fails.
pub(crate) fn render(
    trials: &[PathTrial<'_>],
    set: &FoundSet,
    size: (u32, u32),
    order: &ConditionOrder,
    options: &LayoutFigureOptions,
    files: &mut Vec<(String, Vec<u8>)>,
    markdown: &mut String,
) -> Result<(), AnalysisError> {
    if options.max_layouts == 0 {
        markdown.push_str("- No per-layout figures: `--layout-figures 0`.\n");
        return Ok(());
    }
    let (dir, manifest) = match set {
        Ok(found) => found,
        Err(reason) => {
            let _ = writeln!(
                markdown,
                "- No per-layout figures (`layout-<id>_dwell.png`, `layout-<id>_scanpaths.png`): {reason}."
            );
            return Ok(());
        }
    };
    let mut by_layout: BTreeMap<&str, Vec<&PathTrial<'_>>> = BTreeMap::new();
    for t in trials {
        by_layout.entry(&t.trial.layout).or_default().push(t);
    }
    let n_layouts = by_layout.len();
    let figure_order = order.figure_order();
    let grid = PanelGrid::new(size.0, size.1, figure_order.len() as u32);
    let mut drawn = 0usize;
    let mut skipped = Vec::new();
    for (layout, layout_trials) in by_layout.into_iter().take(options.max_layouts as usize) {
        let panels = match load_panels(dir, manifest, layout, size, &grid, order) {
            Ok(p) => p,
            Err(reason) => {
                skipped.push(format!("{layout} ({reason})"));
                continue;
            }
        };
        let by_panel: Vec<PanelTrials<'_>> = figure_order
            .iter()
            .map(|c| PanelTrials {
                trials: layout_trials
                    .iter()
                    .copied()
                    .filter(|t| t.trial.condition == *c)
                    .collect(),
            })
            .collect();
        let stem = file_stem(layout);
        files.push((
            format!("layout-{stem}_dwell.png"),
            dwell_png(&grid, layout, &panels, &by_panel, size)?,
        ));
        files.push((
            format!("layout-{stem}_scanpaths.png"),
            scanpaths_png(&grid, layout, &panels, &by_panel)?,
        ));
        drawn += 1;
    }
    let _ = write!(
        markdown,
        "- `layout-<id>_dwell.png` and `layout-<id>_scanpaths.png` ({drawn} layout{}, from the stimulus set in {}): per layout its {} conditions side by side, {}, each over the image the subjects saw; the dwell time per trial as a translucent overlay on one scale per figure, and every trial's cursor path with its pauses (still within {PAUSE_RADIUS_PX} px for ≥ {} ms) as circles of area proportional to their duration, the click as a cross, the target outlined",
        if drawn == 1 { "" } else { "s" },
        dir.display(),
        super::report::count_word(figure_order.len()),
        figure_order_phrase(order),
        (PAUSE_MIN_S * 1000.0).round()
    );
    if n_layouts > options.max_layouts as usize {
        let _ = write!(
            markdown,
            "; only the first {} of {n_layouts} layouts (by id) are drawn (`--layout-figures N`)",
            options.max_layouts
        );
    }
    markdown.push_str(".\n");
    if !skipped.is_empty() {
        let _ = writeln!(
            markdown,
            "- No per-layout figures for {}.",
            skipped.join("; ")
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(t_s: f64, x_px: f64, y_px: f64) -> Sample {
        Sample { t_s, x_px, y_px }
    }

    #[test]
    fn a_still_cursor_between_moves_is_one_pause_of_the_gap() {
        // Moves 5 px every 10 ms, then still at (100, 50) (a jitter of
        // 2 px) from 0.2 s to 1.0 s, then moves on and clicks at 1.3 s.
        let mut path: Vec<Sample> = (0..20)
            .map(|k| s(f64::from(k) * 0.01, f64::from(k) * 5.0, 50.0))
            .collect();
        path.push(s(0.2, 100.0, 50.0));
        path.push(s(0.6, 102.0, 50.0));
        path.push(s(1.0, 140.0, 60.0));
        path.push(s(1.01, 150.0, 60.0));
        let p = pauses(&path, 1.3, PAUSE_RADIUS_PX, PAUSE_MIN_S);
        assert_eq!(p.len(), 2, "{p:?}");
        assert!((p[0].duration_s - 0.8).abs() < 1e-12);
        assert_eq!(p[0].start_s, 0.2);
        // 0.4 s at 100 and 0.4 s at 102: the time-weighted mean.
        assert!((p[0].x_px - 101.0).abs() < 1e-9 && p[0].y_px == 50.0);
        // The last position waits for the click: 1.01 s → 1.3 s. Moving
        // 5 px a sample never makes a pause.
        assert!((p[1].duration_s - 0.29).abs() < 1e-12 && p[1].x_px == 150.0);
    }

    #[test]
    fn pauses_shorter_than_the_minimum_or_drifting_are_not_pauses() {
        // Every position 5 px from the last, 0.09 s each; the last one
        // lasts until the click.
        let path = [s(0.0, 0.0, 0.0), s(0.09, 5.0, 0.0), s(0.18, 10.0, 0.0)];
        assert!(pauses(&path, 0.2, 4.0, 0.1).is_empty());
        assert_eq!(pauses(&path, 0.3, 4.0, 0.1).len(), 1);
        assert!(pauses(&[], 1.0, 4.0, 0.1).is_empty());
    }

    #[test]
    fn circle_area_is_proportional_to_duration_up_to_the_cap() {
        let area = |d: f64| std::f64::consts::PI * pause_circle_radius_px(d).powi(2);
        assert!((area(2.0) / area(0.5) - 4.0).abs() < 1e-12);
        assert_eq!(pause_circle_radius_px(1.0), PAUSE_CIRCLE_PX_PER_SQRT_S);
        assert_eq!(pause_circle_radius_px(1e6), PAUSE_CIRCLE_MAX_PX);
        assert_eq!(pause_circle_radius_px(-1.0), 0.0);
    }

    #[test]
    fn panels_keep_the_stimulus_aspect_and_tile_left_to_right() {
        let g = PanelGrid::new(1024, 768, 5);
        assert_eq!((g.panel_width_px, g.panel_height_px), (320, 240));
        assert_eq!(g.panel_origin(0), (PANEL_GAP_PX, PANEL_GAP_PX));
        assert_eq!(g.panel_origin(2).0, PANEL_GAP_PX + 2 * (320 + PANEL_GAP_PX));
        assert_eq!(g.figure_size().0, g.panel_origin(4).0 + 320 + PANEL_GAP_PX);
        assert_eq!(
            g.to_figure(1, (512.0, 384.0)),
            (8.0 + 328.0 + 160.0, 8.0 + 120.0)
        );
        let small = PanelGrid::new(64, 48, 5);
        assert_eq!((small.scale, small.panel_height_px), (5.0, 240));
    }

    fn recorded(dir: &Path, sha: Option<&str>) -> RecordedSet {
        RecordedSet {
            dir: dir.to_path_buf(),
            manifest_sha256: sha.map(str::to_string),
            width_px: 4,
            height_px: 4,
        }
    }

    #[test]
    fn a_set_is_found_by_its_manifest_hash_never_by_its_name() {
        let dir = tempfile::tempdir().unwrap();
        let gone = dir.path().join("gone");
        let other = dir.path().join("other");
        std::fs::create_dir(&other).unwrap();
        std::fs::write(other.join(MANIFEST_FILE), b"{}").unwrap();
        let sha = crate::provenance::sha256_hex(b"{}");
        let want = "0".repeat(64);
        // The recorded folder is gone: skipped, and the note names --stimuli.
        let r = find_stimulus_set(&[recorded(&gone, Some(&want))], None).unwrap();
        assert!(r.unwrap_err().contains("--stimuli DIR"));
        // A folder given whose manifest differs: an error naming both.
        let e = find_stimulus_set(&[recorded(&gone, Some(&want))], Some(&other))
            .unwrap_err()
            .to_string();
        assert!(e.contains(&sha) && e.contains(&want), "{e}");
        // No hash recorded, or two sets: skipped.
        let r = find_stimulus_set(&[recorded(&other, None)], Some(&other)).unwrap();
        assert!(r.unwrap_err().contains("no SHA-256"));
        let r = find_stimulus_set(
            &[recorded(&other, Some(&sha)), recorded(&gone, Some(&want))],
            None,
        )
        .unwrap();
        assert!(r.unwrap_err().contains("different stimulus sets"));
    }
}
