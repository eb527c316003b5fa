//! Panels and the usual layouts: a [`Panel`] of lines over time, a figure of six of them
//! ([`grid_figure`]) or of one ([`single_figure`]), an x-y path with the same scale on both axes
//! ([`path_figure`]), and "no data" where there is nothing to draw.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::axis::{finite_bounds, mesh, padded_range, y_label_area, Bounds, T_LABELS, Y_LABELS};
use super::font::{FONT, PANEL_TITLE_FONT};
use super::legend::{header, LegendEntry};
use super::line::{draw_lines, has_data, Line};
use super::render::{render, Area, Chart, DResult, PlotError};

/// Size of the six-panel figures, px.
pub(crate) const GRID_SIZE: (u32, u32) = (1600, 1200);

/// Size of the single-panel time figures, px.
pub(crate) const WIDE_SIZE: (u32, u32) = (1600, 700);

/// Size of the x-y path figures, px.
pub(crate) const PATH_SIZE: (u32, u32) = (1400, 1200);

/// One panel of a figure.
pub(crate) struct Panel {
    /// Panel title (`None` for single-panel figures, whose header says it all).
    pub(crate) title: Option<String>,
    pub(crate) x_desc: String,
    pub(crate) y_desc: String,
    /// Drawn in order (the last one is on top).
    pub(crate) lines: Vec<Line>,
}

/// The y range of a time panel: its data with a margin.
pub(crate) fn panel_y_range(panel: &Panel) -> (f64, f64) {
    padded_range(finite_bounds(
        panel
            .lines
            .iter()
            .flat_map(|l| l.points.iter().map(|p| p.1)),
    ))
}

/// One time panel: lines over `t_range`, the y range from the data, a y label area `label_w`
/// px wide.
pub(crate) fn time_panel(
    area: &Area<'_>,
    panel: &Panel,
    t_range: (f64, f64),
    label_w: u32,
) -> DResult<()> {
    let y_range = panel_y_range(panel);
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(8)
        .margin_right(24)
        .x_label_area_size(58)
        .y_label_area_size(label_w);
    if let Some(t) = &panel.title {
        builder.caption(t, (FONT, PANEL_TITLE_FONT));
    }
    let mut chart = builder.build_cartesian_2d(t_range.0..t_range.1, y_range.0..y_range.1)?;
    mesh(
        &mut chart,
        &panel.x_desc,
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

/// A figure of six time panels (3 rows x 2 columns).
pub(crate) fn grid_figure(
    path: &Path,
    title: &str,
    legend: &[LegendEntry],
    panels: &[Panel],
    t_range: (f64, f64),
) -> Result<(), PlotError> {
    render(path, GRID_SIZE, |root| {
        let body = header(root, title, legend)?;
        let cols = 2;
        let rows = panels.len().div_ceil(cols);
        // The same label area on every panel, so that the time axes line up.
        let mut label_w = 0;
        for panel in panels {
            label_w = label_w.max(y_label_area(root, panel_y_range(panel), Y_LABELS)?);
        }
        for (area, panel) in body.split_evenly((rows, cols)).iter().zip(panels) {
            time_panel(area, panel, t_range, label_w)?;
        }
        Ok(())
    })
}

/// A figure of one time panel.
pub(crate) fn single_figure(
    path: &Path,
    title: &str,
    legend: &[LegendEntry],
    panel: &Panel,
    t_range: (f64, f64),
) -> Result<(), PlotError> {
    render(path, WIDE_SIZE, |root| {
        let body = header(root, title, legend)?;
        let label_w = y_label_area(root, panel_y_range(panel), Y_LABELS)?;
        time_panel(&body, panel, t_range, label_w)
    })
}

/// Number of tick labels asked for on each axis of the x-y path figures.
pub(crate) const PATH_LABELS: usize = 10;

/// An x-y path figure (mm), with the same scale on both axes.
pub(crate) fn path_figure(
    path: &Path,
    title: &str,
    legend: &[LegendEntry],
    lines: Vec<Line>,
    (xb, yb): (Bounds, Bounds),
) -> Result<(), PlotError> {
    render(path, PATH_SIZE, |root| {
        let body = header(root, title, legend)?;
        let (x0, x1) = padded_range(xb);
        let (y0, y1) = padded_range(yb);
        // Labels of the widened range may be a little longer: some slack.
        let label_w = y_label_area(root, (y0, y1), PATH_LABELS)? + 12;

        let build = |xr: (f64, f64), yr: (f64, f64)| {
            ChartBuilder::on(&body)
                .margin(16)
                .margin_right(40)
                .x_label_area_size(60)
                .y_label_area_size(label_w)
                .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        };
        // The plotting area does not depend on the ranges: measure it, then widen the range of
        // one axis so that a millimetre is as many pixels on both.
        let (pw, ph) = build((x0, x1), (y0, y1))?.plotting_area().dim_in_pixel();
        let (pw, ph) = (pw.max(1) as f64, ph.max(1) as f64);
        let mm_per_px = ((x1 - x0) / pw).max((y1 - y0) / ph);
        let (xc, yc) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        let xr = (xc - mm_per_px * pw / 2.0, xc + mm_per_px * pw / 2.0);
        let yr = (yc - mm_per_px * ph / 2.0, yc + mm_per_px * ph / 2.0);
        let mut chart = build(xr, yr)?;
        mesh(
            &mut chart,
            "x (mm)",
            "y (mm)",
            xr,
            yr,
            (PATH_LABELS, PATH_LABELS),
        )?;
        if xb.is_some() {
            draw_lines(&chart, &lines, false)?;
        } else {
            no_data(&chart)?;
        }
        Ok(())
    })
}

/// "no data" in the middle of the plotting area.
pub(crate) fn no_data(chart: &Chart<'_>) -> DResult<()> {
    no_data_in(&chart.plotting_area().strip_coord_spec())
}

/// "no data" in the middle of an area.
pub(crate) fn no_data_in(area: &Area<'_>) -> DResult<()> {
    let (w, h) = area.dim_in_pixel();
    let style = TextStyle::from((FONT, PANEL_TITLE_FONT).into_font())
        .color(&RGBColor(120, 120, 120))
        .pos(Pos::new(HPos::Center, VPos::Center));
    area.draw_text("no data", &style, (w as i32 / 2, h as i32 / 2))
}
