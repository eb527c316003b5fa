//! The layout of a comparison figure: six joint panels (3 rows x 2 columns), each over its
//! difference strip if there are strips, with the times of non-finite values shaded.

use std::path::Path;

use plotters::prelude::*;

use crate::draw::axis::{mesh, y_label_area, T_LABELS, Y_LABELS};
use crate::draw::font::{fitted_font, FONT, PANEL_TITLE_FONT};
use crate::draw::legend::{header, LegendEntry};
use crate::draw::line::{draw_lines, has_data, Line};
use crate::draw::panel::{no_data, panel_y_range, Panel, GRID_SIZE};
use crate::draw::render::{render, Area, Chart, DResult, PlotError};
use crate::draw::style::{LineStyle, GRID_ZERO};

/// A joint panel of a comparison: its signals and the spans of non-finite values.
pub(super) struct JointPanel {
    pub(super) panel: Panel,
    pub(super) non_finite: Vec<(f64, f64)>,
}

/// The difference strip of a joint panel.
pub(super) struct DiffStrip {
    pub(super) caption: String,
    pub(super) y_desc: String,
    pub(super) y_range: (f64, f64),
    pub(super) line: Line,
    pub(super) non_finite: Vec<(f64, f64)>,
}

/// Size of the comparison figure with difference strips, px.
pub(super) const COMPARE_DIFF_SIZE: (u32, u32) = (1600, 1700);

/// Share of a joint's cell taken by its signals panel (the difference strip has the rest).
pub(super) const SIGNAL_SHARE: f64 = 0.6;

/// Tick labels asked for on the y axis of a difference strip.
pub(super) const DIFF_Y_LABELS: usize = 5;
pub(super) const DIFF_CAPTION_FONT: u32 = 20;

/// Narrowest shading of non-finite values, px.
pub(super) const MIN_SHADE_PX: f64 = 3.0;

/// A comparison figure: six joint panels (3 rows x 2 columns), each over its difference strip
/// if there are strips (the strip then carries the time axis).
pub(super) fn comparison_grid(
    path: &Path,
    title: &str,
    legend: &[LegendEntry],
    joints: &[JointPanel],
    strips: Option<&[DiffStrip]>,
    t_range: (f64, f64),
) -> Result<(), PlotError> {
    let size = if strips.is_some() {
        COMPARE_DIFF_SIZE
    } else {
        GRID_SIZE
    };
    render(path, size, |root| {
        let body = header(root, title, legend)?;
        let cols = 2;
        let rows = joints.len().div_ceil(cols);
        // The same label area everywhere, so that the time axes line up.
        let mut label_w = 0;
        for j in joints {
            label_w = label_w.max(y_label_area(root, panel_y_range(&j.panel), Y_LABELS)?);
        }
        for s in strips.unwrap_or_default() {
            label_w = label_w.max(y_label_area(root, s.y_range, DIFF_Y_LABELS)?);
        }
        let cells = body.split_evenly((rows, cols));
        for (i, (cell, joint)) in cells.iter().zip(joints).enumerate() {
            match strips.and_then(|s| s.get(i)) {
                Some(strip) => {
                    let (_, h) = cell.dim_in_pixel();
                    let (top, bottom) = cell.split_vertically((f64::from(h) * SIGNAL_SHARE) as u32);
                    signal_panel(&top, joint, t_range, label_w, false)?;
                    diff_strip(&bottom, strip, t_range, label_w)?;
                }
                None => signal_panel(cell, joint, t_range, label_w, true)?,
            }
        }
        Ok(())
    })
}

/// Shade the spans of non-finite values over the whole height of a chart.
pub(super) fn shade(chart: &Chart<'_>, spans: &[(f64, f64)]) -> DResult<()> {
    if spans.is_empty() {
        return Ok(());
    }
    let (xr, yr) = (chart.x_range(), chart.y_range());
    let (w, _) = chart.plotting_area().dim_in_pixel();
    let half = MIN_SHADE_PX / 2.0 * (xr.end - xr.start) / f64::from(w.max(1));
    let color = LineStyle::non_finite().color.filled();
    for &(a, z) in spans {
        let mid = (a + z) / 2.0;
        let (a, z) = (a.min(mid - half), z.max(mid + half));
        chart
            .plotting_area()
            .draw(&Rectangle::new([(a, yr.start), (z, yr.end)], color))?;
    }
    Ok(())
}

/// The signals of a joint; with `x_axis`, its time labels (otherwise its difference strip,
/// below, has them).
pub(super) fn signal_panel(
    area: &Area<'_>,
    joint: &JointPanel,
    t_range: (f64, f64),
    label_w: u32,
    x_axis: bool,
) -> DResult<()> {
    let panel = &joint.panel;
    let y_range = panel_y_range(panel);
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(8)
        .margin_right(24)
        .y_label_area_size(label_w);
    if x_axis {
        builder.x_label_area_size(58);
    } else {
        builder.margin_bottom(2).x_label_area_size(0);
    }
    if let Some(t) = &panel.title {
        let (w, _) = area.dim_in_pixel();
        let size = fitted_font(area, t, PANEL_TITLE_FONT, w.saturating_sub(32))?;
        builder.caption(t, (FONT, size));
    }
    let mut chart = builder.build_cartesian_2d(t_range.0..t_range.1, y_range.0..y_range.1)?;
    shade(&chart, &joint.non_finite)?;
    let x_desc = if x_axis { panel.x_desc.as_str() } else { "" };
    mesh(
        &mut chart,
        x_desc,
        &panel.y_desc,
        t_range,
        y_range,
        (T_LABELS, Y_LABELS),
    )?;
    if has_data(&panel.lines) {
        draw_lines(&chart, &panel.lines, true)?;
    } else {
        no_data(&chart)?;
    }
    Ok(())
}

/// A difference strip: its caption, a zero line, the difference.
pub(super) fn diff_strip(
    area: &Area<'_>,
    strip: &DiffStrip,
    t_range: (f64, f64),
    label_w: u32,
) -> DResult<()> {
    let y_range = strip.y_range;
    let (w, _) = area.dim_in_pixel();
    let size = fitted_font(
        area,
        &strip.caption,
        DIFF_CAPTION_FONT,
        w.saturating_sub(32),
    )?;
    let mut chart = ChartBuilder::on(area)
        .margin(8)
        .margin_top(4)
        .margin_right(24)
        .x_label_area_size(58)
        .y_label_area_size(label_w)
        .caption(&strip.caption, (FONT, size))
        .build_cartesian_2d(t_range.0..t_range.1, y_range.0..y_range.1)?;
    shade(&chart, &strip.non_finite)?;
    mesh(
        &mut chart,
        "t (s)",
        &strip.y_desc,
        t_range,
        y_range,
        (T_LABELS, DIFF_Y_LABELS),
    )?;
    let lines = std::slice::from_ref(&strip.line);
    if has_data(lines) {
        let zero = Line {
            points: vec![(t_range.0, 0.0), (t_range.1, 0.0)],
            style: LineStyle {
                color: GRID_ZERO.to_rgba(),
                width: 1,
                dashed: false,
            },
        };
        draw_lines(&chart, &[zero], false)?;
        draw_lines(&chart, lines, true)?;
    } else {
        no_data(&chart)?;
    }
    Ok(())
}
