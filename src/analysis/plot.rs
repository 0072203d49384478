//! The figure: mean search time per condition with 95% CI error bars, and
//! Su (2005)'s published means where shown, as PNG and SVG. The interval
//! is either the table's (the mean over the pooled trials) or, with
//! `--ci within`, the Cousineau–Morey within-subject interval around the
//! mean of the subjects' means ([`super::figures::cousineau_morey`]); the
//! legend says which. Search times are in seconds whatever `--log-rt`
//! says, as in the table.
//!
//! Conditions run along the x axis from the most sharpened target to the
//! most blurred (Sharper, Sharp, Original, Blurry, Blurrier), the order of
//! the emphasis manipulation, so a monotone effect reads as a slope. Text is
//! rendered with the bundled DejaVu Sans (`assets/fonts/`, Bitstream Vera
//! licence), so the figure looks the same on every machine and needs no
//! system font libraries.

use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::FontStyle;

use super::figures::WithinCi;
use super::order::ConditionOrder;
use super::table::ConditionRow;
use super::AnalysisError;

/// The font every text in the figure uses.
static FONT_BYTES: &[u8] = crate::assets::DEJAVU_SANS_TTF;
pub(crate) const FONT: &str = "sans-serif";

/// PNG size in pixels: 6.4 × 4.8 inches at 200 dpi.
pub const PNG_SIZE_PX: (u32, u32) = (1280, 960);
/// SVG size in (CSS) pixels.
pub const SVG_SIZE_PX: (u32, u32) = (640, 480);

pub(crate) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES)
            .unwrap_or_else(|_| panic!("the bundled DejaVu Sans is a valid font"));
    });
}

/// Draws `chart`'s series labels at `position` in the style every figure
/// shares (a light box, 16-pixel labels at `scale`).
pub(crate) fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
    scale: f64,
) -> Result<(), AnalysisError> {
    let px = |v: f64| (v * scale).round() as u32;
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.9))
        .border_style(RGBColor(200, 200, 200))
        .label_font((FONT, px(16.0)).into_font().color(&BLACK))
        .margin(px(8.0))
        .draw()
        .map_err(plot_error)
}

/// The frame every chart shares — the conditions plot, the
/// distributions, the power curves: a light grid, black axes and the
/// bundled font, sized for `scale` (1 for SVG, 2 for PNG).
pub(crate) struct FrameStyle {
    /// The grid lines at the labelled values.
    pub grid: ShapeStyle,
    /// The axes.
    pub axis: ShapeStyle,
    /// The tick labels.
    pub label: TextStyle<'static>,
    /// The axis titles.
    pub axis_desc: TextStyle<'static>,
}

/// The [`FrameStyle`] at `scale`.
pub(crate) fn frame_style(scale: f64) -> FrameStyle {
    let px = |v: f64| (v * scale).round() as u32;
    FrameStyle {
        grid: RGBColor(225, 225, 225).stroke_width(px(1.0)),
        axis: BLACK.stroke_width(px(1.0).max(1)),
        label: (FONT, px(17.0)).into_font().color(&BLACK),
        axis_desc: (FONT, px(19.0)).into_font().color(&BLACK),
    }
}

pub(crate) fn plot_error<E: std::fmt::Debug>(e: E) -> AnalysisError {
    AnalysisError::Plot(format!("{e:?}"))
}

/// Draws the figure onto `root`; `scale` multiplies every size so the PNG
/// and the SVG share one layout.
fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[ConditionRow],
    order: &ConditionOrder,
    label: &str,
    scale: f64,
) -> Result<(), AnalysisError> {
    let px = |v: f64| (v * scale).round() as u32;
    // Along the x axis from the most emphasised target to the most hidden
    // (the emphasis order reversed) where that order is known.
    let rows: Vec<&ConditionRow> = order
        .figure_order()
        .iter()
        .filter_map(|c| rows.iter().find(|r| r.condition == *c))
        .collect();
    let k = rows.len() as i32;
    // More names than the thesis's five may not fit side by side: every
    // other one is set a line lower.
    let stagger = k > 5;
    let lo = |r: &ConditionRow| r.ci95_s.map_or(r.mean_s, |c| c[0]);
    let hi = |r: &ConditionRow| r.ci95_s.map_or(r.mean_s, |c| c[1]);
    let mut y_min = rows
        .iter()
        .map(|r| lo(r).min(r.published_mean_s.unwrap_or(f64::MAX)))
        .fold(f64::MAX, f64::min);
    let mut y_max = rows
        .iter()
        .map(|r| hi(r).max(r.published_mean_s.unwrap_or(f64::MIN)))
        .fold(f64::MIN, f64::max);
    if !(y_max - y_min).is_finite() || y_max - y_min < 1e-9 * y_max.abs().max(1.0) {
        // A degenerate span (or a non-finite one) would give the axis no
        // room for ticks; centre the points on a unit span instead.
        let mid = if y_max.is_finite() { y_max } else { 0.0 };
        y_min = mid - 0.5;
        y_max = mid + 0.5;
    }
    let pad = ((y_max - y_min) * 0.15).max(0.05);
    y_min = ((y_min - pad) * 10.0).floor() / 10.0;
    y_max = ((y_max + pad) * 10.0).ceil() / 10.0;
    let y_min = y_min.max(0.0);

    root.fill(&WHITE).map_err(plot_error)?;
    let mut chart = ChartBuilder::on(root)
        .margin(px(16.0))
        .margin_right(px(24.0))
        .x_label_area_size(px(if stagger { 78.0 } else { 56.0 }))
        .y_label_area_size(px(72.0))
        .build_cartesian_2d(-0.5..(f64::from(k) - 0.5), y_min..y_max)
        .map_err(plot_error)?;
    // The x axis is categorical: no numeric labels; the condition names and
    // their ticks are drawn below at the integer positions.
    let frame = frame_style(scale);
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .light_line_style(TRANSPARENT)
        .bold_line_style(frame.grid)
        .axis_style(frame.axis)
        .y_labels(8)
        .y_label_formatter(&|v| format!("{v:.1}"))
        .label_style(frame.label)
        .axis_desc_style(frame.axis_desc)
        .x_desc("Condition")
        .y_desc("Search time (s)")
        .draw()
        .map_err(plot_error)?;
    let label_style = TextStyle::from((FONT, px(17.0)).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Center, VPos::Top));
    for (i, r) in rows.iter().enumerate() {
        let (x, y) = chart.backend_coord(&(i as f64, y_min));
        let tick = px(6.0) as i32;
        root.draw(&PathElement::new(
            vec![(x, y), (x, y + tick)],
            BLACK.stroke_width(px(1.0).max(1)),
        ))
        .map_err(plot_error)?;
        let lower = if stagger && i % 2 == 1 { px(21.0) } else { 0 };
        root.draw(&Text::new(
            r.condition.name(),
            (x, y + tick + (px(4.0) + lower) as i32),
            label_style.clone(),
        ))
        .map_err(plot_error)?;
    }

    // With the published means beside them, ours sit slightly left so
    // neither marker hides the other.
    let has_published = rows.iter().any(|r| r.published_mean_s.is_some());
    let offset = if has_published { 0.09 } else { 0.0 };
    let ink = BLACK.stroke_width(px(2.0).max(1));
    let cap = 0.07;
    for (i, r) in rows.iter().enumerate() {
        let x = i as f64 - offset;
        if r.ci95_s.is_some() {
            let (l, h) = (lo(r), hi(r));
            chart
                .draw_series([
                    PathElement::new(vec![(x, l), (x, h)], ink),
                    PathElement::new(vec![(x - cap, l), (x + cap, l)], ink),
                    PathElement::new(vec![(x - cap, h), (x + cap, h)], ink),
                ])
                .map_err(plot_error)?;
        }
    }
    chart
        .draw_series(
            rows.iter()
                .enumerate()
                .map(|(i, r)| Circle::new((i as f64 - offset, r.mean_s), px(5.5), BLACK.filled())),
        )
        .map_err(plot_error)?
        .label(label)
        .legend(move |(x, y)| Circle::new((x, y), px(5.5), BLACK.filled()));

    let published: Vec<(f64, f64)> = rows
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.published_mean_s.map(|m| (i as f64 + offset, m)))
        .collect();
    if !published.is_empty() {
        let grey = RGBColor(120, 120, 120).filled();
        chart
            .draw_series(
                published
                    .iter()
                    .map(|&(x, m)| TriangleMarker::new((x, m), px(7.0), grey)),
            )
            .map_err(plot_error)?
            .label("Su (2005), Table 5.1")
            .legend(move |(x, y)| TriangleMarker::new((x, y), px(7.0), grey));
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, scale)?;
    root.present().map_err(plot_error)?;
    Ok(())
}

/// The rows to draw and the legend's label: `rows` as they are, or with
/// each mean and interval replaced by the within-subject one of `within`
/// (when not empty).
fn with_interval(rows: &[ConditionRow], within: &[WithinCi]) -> (Vec<ConditionRow>, &'static str) {
    if within.is_empty() {
        return (rows.to_vec(), "This study: mean ± 95% CI (pooled trials)");
    }
    let rows = rows
        .iter()
        .filter_map(|r| {
            let w = within.iter().find(|w| w.condition == r.condition)?;
            Some(ConditionRow {
                mean_s: w.mean_s,
                ci95_s: w.ci95_s,
                ..r.clone()
            })
        })
        .collect();
    (
        rows,
        "This study: mean ± 95% within-subject CI (Cousineau–Morey)",
    )
}

/// Renders the figure as PNG bytes, the conditions in `order`'s figure
/// order; `within` holds the within-subject intervals to draw instead of
/// the table's (empty for the table's).
///
/// # Errors
/// [`AnalysisError::Plot`] if drawing or encoding fails.
pub fn png(
    rows: &[ConditionRow],
    order: &ConditionOrder,
    within: &[WithinCi],
) -> Result<Vec<u8>, AnalysisError> {
    let (rows, label) = with_interval(rows, within);
    render_png(|root, scale| draw(root, &rows, order, label, scale))
}

/// Renders the figure as an SVG document (`order` and `within` as in
/// [`png`]).
///
/// # Errors
/// [`AnalysisError::Plot`] if drawing fails.
pub fn svg(
    rows: &[ConditionRow],
    order: &ConditionOrder,
    within: &[WithinCi],
) -> Result<String, AnalysisError> {
    let (rows, label) = with_interval(rows, within);
    render_svg(|root, scale| draw(root, &rows, order, label, scale))
}

/// Draws a figure of [`PNG_SIZE_PX`] with `draw(root, scale)` on an RGB
/// bitmap (bundled font registered) and encodes it as PNG. `scale` is the
/// PNG's size relative to [`SVG_SIZE_PX`], for line widths and text.
pub(crate) fn render_png(
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>, f64) -> Result<(), AnalysisError>,
) -> Result<Vec<u8>, AnalysisError> {
    register_font();
    let (w, h) = PNG_SIZE_PX;
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        draw(&root, f64::from(w) / f64::from(SVG_SIZE_PX.0))?;
    }
    let mut out = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut out),
        &rgb,
        w,
        h,
        image::ExtendedColorType::Rgb8,
    )
    .map_err(plot_error)?;
    Ok(out)
}

/// Draws a figure of [`SVG_SIZE_PX`] with `draw(root, 1.0)` as an SVG document.
pub(crate) fn render_svg(
    draw: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>, f64) -> Result<(), AnalysisError>,
) -> Result<String, AnalysisError> {
    register_font();
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, SVG_SIZE_PX).into_drawing_area();
        draw(&root, 1.0)?;
    }
    Ok(out)
}
