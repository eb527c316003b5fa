//! [`plot_success_map`]: where in the plane of two varied keys the runs of a sweep succeed, one
//! panel per controller: a dot per run, or cells coloured by their share of successes.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::markers::{marker_key, marker_of_key, DOT_R, LAYER_OK};
use super::scales::{
    grid_of, jitter, keyed, sweep_mesh, ticks_label_area, Grid, PxMap, SweepAxis, JITTER_MAP_X,
    JITTER_MAP_Y, STRIP_SHARE,
};
use super::{
    controller_index, count, is_ok, percent, runs, sweep_controllers, StatusCounts,
    SweepController, SweepPoint, EXTRA_C, GREEN_C, GREY_C, ORANGE_C,
};
use crate::draw::axis::{clamp_value, finite_bounds, Bounds, T_LABELS, Y_LABELS};
use crate::draw::font::{fitted_font, FONT, PANEL_TITLE_FONT, TICK_FONT};
use crate::draw::legend::{sweep_header, Key, Sample};
use crate::draw::marks::{draw_marker, Marker};
use crate::draw::panel::no_data_in;
use crate::draw::render::{check_dir, render, Area, DResult, PlotError};
use crate::draw::style::RED_C;

/// Size of the success map, px.
const SWEEP_MAP_SIZE: (u32, u32) = (1800, 950);

/// Above this many runs in a panel, the success map is binned.
const MAP_DOTS_MAX: usize = 20_000;

/// Cells along a continuous axis of a binned success map, at most.
const MAP_MAX_BINS: usize = 50;

/// Width of the colour scale of a binned success map, px.
const SCALE_W: u32 = 170;

/// `file` (e.g. `success-map.png`) in `dir` (which must exist): where in the plane of two
/// varied keys (`x` and `y` of each [`SweepPoint`], e.g. `plant.delta_m` and
/// `plant.disturbance_scale`) the runs succeed, one panel per controller side by side (ANSMC
/// first) on the same axes. Returns the path written.
///
/// - Up to 20 000 runs in every panel, each run is a dot coloured by its status: `ok` green,
///   `saturated` orange, `diverged` red, `unstable-gain` grey, others purple, brown, ...; the
///   most frequent status is drawn first, the rarer ones over it. The legend counts the runs
///   per status, each panel's caption those of its controller.
/// - With more runs in a panel, the plane is cut into cells (one per value of a grid axis, up
///   to 50 equal bins of a continuous one) coloured by the share of ok runs among the runs in
///   the cell, from red (none) through yellow to green (all), with its scale at the right;
///   cells without a run stay white, and where the cells are large enough the share is written
///   in them.
/// - A grid axis (at most 16 distinct values, each taken by two runs or more on average) is
///   labelled at its values, and the dots are spread deterministically (by a low-discrepancy
///   sequence of their index in `points`) over +-35 % of the spacing around each value, so that
///   the runs of a value do not hide each other.
/// - Runs with a non-finite x or y are not drawn; the legend counts them.
pub fn plot_success_map(
    title: &str,
    x_desc: &str,
    y_desc: &str,
    points: &[SweepPoint<'_>],
    dir: &Path,
    file: &str,
) -> Result<PathBuf, PlotError> {
    check_dir(dir)?;
    let path = dir.join(file);
    let figure = MapFigure::new(points);
    let rows = figure.legend();
    render(&path, SWEEP_MAP_SIZE, |root| {
        figure.draw(root, title, &rows, (x_desc, y_desc))
    })
    .map(|()| path)
}

/// The runs of a sweep drawn on a success map: those with a finite x and y, with their index in
/// `points`.
fn drawn<'p, 'a>(
    points: &'p [SweepPoint<'a>],
) -> impl Iterator<Item = (usize, &'p SweepPoint<'a>)> {
    points
        .iter()
        .enumerate()
        .filter(|(_, p)| p.x.is_finite() && p.y.is_finite())
}

/// The cells of a binned success map: their edges along each axis and, per panel, the ok and
/// total runs of each cell (row by row from the bottom).
struct Cells {
    xe: Vec<f64>,
    ye: Vec<f64>,
    counts: Vec<Vec<(u32, u32)>>,
}

/// What [`plot_success_map`] draws, computed before drawing: the axes, the runs per status
/// over all panels (the legend, the colours) and per panel, and the cells if it is binned.
struct MapFigure<'p, 'a> {
    points: &'p [SweepPoint<'a>],
    ctrls: Vec<SweepController<'a>>,
    x_axis: SweepAxis,
    y_axis: SweepAxis,
    /// Per panel (controller), its runs per status.
    tallies: Vec<StatusCounts<'a>>,
    /// The statuses of all the runs drawn, in the order of [`StatusCounts::sorted`], and
    /// their colours.
    statuses: Vec<(&'a str, usize)>,
    colors: Vec<RGBColor>,
    n_drawn: usize,
    /// `Some` if the map is binned (a panel has more than [`MAP_DOTS_MAX`] runs).
    cells: Option<Cells>,
}

impl<'p, 'a> MapFigure<'p, 'a> {
    fn new(points: &'p [SweepPoint<'a>]) -> Self {
        let ctrls = sweep_controllers(points);
        let x_bounds = finite_bounds(drawn(points).map(|(_, p)| p.x));
        let y_bounds = finite_bounds(drawn(points).map(|(_, p)| p.y));
        let axis = |grid: Option<Grid>, bounds: Bounds, n: usize| match grid {
            Some(g) => SweepAxis::grid(g),
            None => SweepAxis::linear(bounds, n),
        };
        let x_axis = axis(grid_of(drawn(points).map(|(_, p)| p.x)), x_bounds, T_LABELS);
        let y_axis = axis(grid_of(drawn(points).map(|(_, p)| p.y)), y_bounds, Y_LABELS);

        // The tallies: over all panels (the legend, the colours) and per panel.
        let mut all = StatusCounts::default();
        let mut tallies = vec![StatusCounts::default(); ctrls.len()];
        for (_, p) in drawn(points) {
            all.add(p.status);
            tallies[controller_index(&ctrls, p.controller)].add(p.status);
        }
        let statuses = all.sorted();
        let colors = status_colors(&statuses);
        let binned = tallies.iter().any(|t| t.total() > MAP_DOTS_MAX);
        let mut figure = MapFigure {
            points,
            ctrls,
            x_axis,
            y_axis,
            tallies,
            statuses,
            colors,
            n_drawn: all.total(),
            cells: None,
        };
        if binned {
            figure.cells = Some(figure.count_cells(x_bounds, y_bounds));
        }
        figure
    }

    /// Binned: the ok and total runs per cell of each panel.
    fn count_cells(&self, x_bounds: Bounds, y_bounds: Bounds) -> Cells {
        let most = self
            .tallies
            .iter()
            .map(StatusCounts::total)
            .max()
            .unwrap_or(0);
        let n = ((most as f64 / 25.0).sqrt() as usize).clamp(10, MAP_MAX_BINS);
        let xe = cell_edges(&self.x_axis, x_bounds, n);
        let ye = cell_edges(&self.y_axis, y_bounds, n);
        let (nx, ny) = (xe.len() - 1, ye.len() - 1);
        let mut counts = vec![vec![(0u32, 0u32); nx * ny]; self.ctrls.len()];
        for (_, p) in drawn(self.points) {
            let c = controller_index(&self.ctrls, p.controller);
            let cell = &mut counts[c][cell_of(&ye, p.y) * nx + cell_of(&xe, p.x)];
            cell.1 += 1;
            if is_ok(p.status) {
                cell.0 += 1;
            }
        }
        Cells { xe, ye, counts }
    }

    /// The index of a status in `statuses`.
    fn status_index(&self, s: &str) -> usize {
        self.statuses
            .iter()
            .position(|(n, _)| n.eq_ignore_ascii_case(s))
            .unwrap_or(0)
    }

    /// The legend: the runs per status (with their colours, or in one line if binned), then
    /// what the cells are and the runs not drawn.
    fn legend(&self) -> Vec<Vec<Key>> {
        let binned = self.cells.is_some();
        let n_drawn = self.n_drawn;
        let mut keys = Vec::new();
        let share = |n: usize| percent(n, n_drawn);
        if binned {
            let counts = self
                .statuses
                .iter()
                .map(|(s, n)| format!("{s} {} ({})", count(*n), share(*n)))
                .collect::<Vec<_>>();
            keys.push(Key {
                sample: Sample::Text,
                label: format!("{}: {}", runs(n_drawn), counts.join(", ")),
            });
        } else {
            for ((s, n), color) in self.statuses.iter().zip(&self.colors) {
                keys.push(Key {
                    sample: Sample::Marker(Marker::Dot, color.to_rgba()),
                    label: format!("{s}: {} ({})", count(*n), share(*n)),
                });
            }
        }
        let mut extra = Vec::new();
        if binned {
            extra.push(Key {
                sample: Sample::Text,
                label: "cells coloured by the share of ok runs in them (scale at the right); \
                        white: no run"
                    .into(),
            });
        }
        let skipped = self.points.len() - n_drawn;
        if skipped > 0 {
            extra.push(Key {
                sample: Sample::Text,
                label: format!("{} with a non-finite x or y not drawn", runs(skipped)),
            });
        }
        vec![keys, extra]
    }

    /// The figure: the header, a panel per controller side by side and, if binned, the colour
    /// scale at the right.
    fn draw(
        &self,
        root: &Area<'_>,
        title: &str,
        rows: &[Vec<Key>],
        descs: (&str, &str),
    ) -> DResult<()> {
        let body = sweep_header(root, title, rows)?;
        let (w, _) = body.dim_in_pixel();
        let (panels, scale_area) = if self.cells.is_some() {
            let (p, s) = body.split_horizontally(w.saturating_sub(SCALE_W));
            (p, Some(s))
        } else {
            (body, None)
        };
        let label_w = ticks_label_area(root, &self.y_axis)?;
        let n_panels = self.ctrls.len().max(1);
        let mut plot_rows = None;
        for (k, cell) in panels.split_evenly((1, n_panels)).iter().enumerate() {
            plot_rows = Some(self.draw_panel(cell, k, label_w, descs)?);
        }
        if let (Some(s), Some((top, bottom))) = (scale_area, plot_rows) {
            share_scale(&s, top, bottom)?;
        }
        Ok(())
    }

    /// The panel of controller `k` in `cell`; returns the pixel rows of its plotting area (top,
    /// bottom).
    fn draw_panel(
        &self,
        cell: &Area<'_>,
        k: usize,
        label_w: u32,
        (x_desc, y_desc): (&str, &str),
    ) -> DResult<(i32, i32)> {
        let caption = match (self.ctrls.get(k), self.tallies.get(k)) {
            (Some(ctrl), Some(t)) => panel_caption(&ctrl.label, t),
            _ => "no run".to_string(),
        };
        let (cw, _) = cell.dim_in_pixel();
        let size = fitted_font(cell, &caption, PANEL_TITLE_FONT, cw.saturating_sub(40))?;
        let mut chart = ChartBuilder::on(cell)
            .margin(8)
            .margin_right(28)
            .x_label_area_size(62)
            .y_label_area_size(label_w)
            .caption(&caption, (FONT, size))
            .build_cartesian_2d(keyed(&self.x_axis), keyed(&self.y_axis))?;
        sweep_mesh(&mut chart, &self.x_axis, &self.y_axis, x_desc, y_desc)?;
        let map = PxMap::of(&chart);
        let area = chart.plotting_area().strip_coord_spec();
        let (_, ay) = area.get_base_pixel();
        let (_, ah) = area.dim_in_pixel();
        let plot_rows = (ay, ay + ah as i32);
        if self.tallies.get(k).is_none_or(|t| t.total() == 0) {
            no_data_in(&area)?;
            return Ok(plot_rows);
        }
        match &self.cells {
            Some(cells) => draw_cells(&area, &map, &cells.xe, &cells.ye, &cells.counts[k])?,
            None => self.draw_dots(&area, &map, k)?,
        }
        Ok(plot_rows)
    }

    /// The runs of controller `k` as dots coloured by their status, the most frequent status
    /// first (the rare ones stay visible), one per pixel.
    fn draw_dots(&self, area: &Area<'_>, map: &PxMap, k: usize) -> DResult<()> {
        let statuses = &self.statuses;
        let mut order = (0..statuses.len()).collect::<Vec<_>>();
        order.sort_by_key(|&s| std::cmp::Reverse(statuses[s].1));
        let mut rank = vec![0usize; statuses.len()];
        for (r, &s) in order.iter().enumerate() {
            rank[s] = r;
        }
        let mut keys = Vec::with_capacity(self.tallies[k].total());
        for (i, p) in drawn(self.points) {
            if controller_index(&self.ctrls, p.controller) != k {
                continue;
            }
            let x = map.x(jitter_at(&self.x_axis, p.x, i, JITTER_MAP_X));
            let y = map.y(jitter_at(&self.y_axis, p.y, i, JITTER_MAP_Y));
            keys.push(marker_key(
                LAYER_OK,
                rank[self.status_index(p.status)],
                (x, y),
            ));
        }
        keys.sort_unstable();
        keys.dedup();
        for k in keys {
            let (_, r, at) = marker_of_key(k);
            draw_marker(
                area,
                at,
                Marker::Dot,
                self.colors[order[r]].to_rgba(),
                DOT_R,
            )?;
        }
        Ok(())
    }
}

/// Where run `i` goes along an axis of a success map: at its value, spread by the jitter
/// sequence `a` over the spacing of a grid axis.
fn jitter_at(axis: &SweepAxis, v: f64, i: usize, a: f64) -> f64 {
    match &axis.grid {
        Some(g) => clamp_value(v) + (jitter(i, a) - 0.5) * STRIP_SHARE * g.gap,
        None => clamp_value(v),
    }
}

/// The colours of statuses (in the order of [`StatusCounts::sorted`]).
fn status_colors(statuses: &[(&str, usize)]) -> Vec<RGBColor> {
    let mut extra = 0;
    statuses
        .iter()
        .map(|(s, _)| match s.to_ascii_lowercase().as_str() {
            "ok" => GREEN_C,
            "saturated" => ORANGE_C,
            "diverged" => RED_C,
            "unstable-gain" => GREY_C,
            _ => {
                // Not green (ok).
                extra += 1;
                EXTRA_C[1 + (extra - 1) % (EXTRA_C.len() - 1)]
            }
        })
        .collect()
}

/// Caption of a success map's panel: the controller, its runs, their share of successes and
/// the failures per status.
fn panel_caption(label: &str, t: &StatusCounts<'_>) -> String {
    let total = t.total();
    if total == 0 {
        return format!("{label}: no run drawn");
    }
    let mut caption = format!(
        "{label}: {}, ok {} ({})",
        runs(total),
        count(t.ok()),
        percent(t.ok(), total)
    );
    for (s, n) in t.sorted().into_iter().filter(|(s, _)| !is_ok(s)) {
        caption.push_str(&format!(", {s} {}", count(n)));
    }
    caption
}

/// The edges of the cells of a binned success map along one axis: midway between the values
/// of a grid axis, `n` equal bins over the data of a continuous one.
fn cell_edges(axis: &SweepAxis, bounds: Bounds, n: usize) -> Vec<f64> {
    match &axis.grid {
        Some(g) => {
            let v = &g.values;
            let mut e = Vec::with_capacity(v.len() + 1);
            e.push(v[0] - g.gap / 2.0);
            e.extend(v.windows(2).map(|w| (w[0] + w[1]) / 2.0));
            e.push(v[v.len() - 1] + g.gap / 2.0);
            e
        }
        None => match bounds {
            Some((lo, hi)) if hi > lo => (0..=n)
                .map(|k| lo + (hi - lo) * k as f64 / n as f64)
                .collect(),
            _ => vec![axis.range.0, axis.range.1],
        },
    }
}

/// The cell of a value along an axis with these edges.
fn cell_of(edges: &[f64], v: f64) -> usize {
    let v = clamp_value(v);
    edges[1..edges.len() - 1].partition_point(|e| *e <= v)
}

/// The colour of a share of successes: red (none), yellow (half), green (all).
fn share_color(share: f64) -> RGBColor {
    const STOPS: [(f64, (f64, f64, f64)); 3] = [
        (0.0, (215.0, 48.0, 39.0)),
        (0.5, (254.0, 224.0, 139.0)),
        (1.0, (26.0, 152.0, 80.0)),
    ];
    let s = if share.is_finite() {
        share.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (a, b) = if s <= 0.5 {
        (STOPS[0], STOPS[1])
    } else {
        (STOPS[1], STOPS[2])
    };
    let f = (s - a.0) / (b.0 - a.0);
    let mix = |p: f64, q: f64| (p + (q - p) * f).round() as u8;
    RGBColor(
        mix(a.1 .0, b.1 .0),
        mix(a.1 .1, b.1 .1),
        mix(a.1 .2, b.1 .2),
    )
}

/// Draw the cells of a binned success map (`counts`: ok and total runs per cell, row by row
/// from the bottom), with their share written in them where they are large enough.
fn draw_cells(
    area: &Area<'_>,
    map: &PxMap,
    xe: &[f64],
    ye: &[f64],
    counts: &[(u32, u32)],
) -> DResult<()> {
    let nx = xe.len() - 1;
    let px = |i: usize, j: usize| (map.x(xe[i]), map.y(ye[j]));
    let (cw, ch) = {
        let (a, b) = (px(0, 0), px(1, 1));
        ((b.0 - a.0).abs(), (b.1 - a.1).abs())
    };
    let filled = counts.iter().filter(|c| c.1 > 0).count();
    let write = filled <= 400 && cw >= 48 && ch >= 24;
    let text = TextStyle::from((FONT, TICK_FONT - 2).into_font())
        .pos(Pos::new(HPos::Center, VPos::Center));
    for (k, &(ok, total)) in counts.iter().enumerate() {
        if total == 0 {
            continue;
        }
        let (i, j) = (k % nx, k / nx);
        let share = f64::from(ok) / f64::from(total);
        let color = share_color(share);
        let (a, b) = (px(i, j), px(i + 1, j + 1));
        area.draw(&Rectangle::new([(a.0, b.1), (b.0, a.1)], color.filled()))?;
        if write {
            let lum = 0.299 * f64::from(color.0)
                + 0.587 * f64::from(color.1)
                + 0.114 * f64::from(color.2);
            let ink = if lum < 140.0 { WHITE } else { BLACK };
            let label = percent(ok as usize, total as usize);
            area.draw_text(
                &label,
                &text.color(&ink),
                ((a.0 + b.0) / 2, (a.1 + b.1) / 2),
            )?;
        }
    }
    Ok(())
}

/// The colour scale of a binned success map, from `top` to `bottom` (pixel rows of the
/// backend, those of the plotting areas).
fn share_scale(area: &Area<'_>, top: i32, bottom: i32) -> DResult<()> {
    let base = area.get_base_pixel().1;
    let (top, bottom) = (top - base, bottom - base);
    let (x0, x1) = (24, 52);
    let h = (bottom - top).max(1);
    for y in top..bottom {
        let share = f64::from(bottom - y) / f64::from(h);
        area.draw(&Rectangle::new(
            [(x0, y), (x1, y + 1)],
            share_color(share).filled(),
        ))?;
    }
    area.draw(&Rectangle::new(
        [(x0, top), (x1, bottom)],
        BLACK.stroke_width(1),
    ))?;
    let text = TextStyle::from((FONT, TICK_FONT).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    for k in 0..=4 {
        let y = bottom - h * k / 4;
        area.draw(&PathElement::new(
            vec![(x1, y), (x1 + 6, y)],
            BLACK.stroke_width(1),
        ))?;
        area.draw_text(&format!("{} %", 25 * k), &text, (x1 + 10, y))?;
    }
    let title = TextStyle::from((FONT, TICK_FONT).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Bottom));
    area.draw_text("share ok", &title, (x0 - 8, top - 14))
}
