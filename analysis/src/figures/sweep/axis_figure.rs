//! [`plot_sweep_axis`]: the metric of every run of a sweep over one varied key.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::markers::{
    marker_key, marker_of_key, unit_hash, Pinned, CROSS_R, DOT_R, LAYER_BOTTOM, LAYER_FAILED,
    LAYER_OK, LAYER_SHIFT, LAYER_TOP, PIN_INSET, PIN_R,
};
use super::scales::{
    grid_of, keyed, strip_slot, strip_x, sweep_mesh, ticks_label_area, Grid, PxMap, SweepAxis, YAt,
    YScale, STRIP_SHARE,
};
use super::{
    controller_index, count, is_ok, runs, sweep_controllers, StatusCounts, SweepController,
    SweepPoint, SUMMARY_KEY_C,
};
use crate::draw::axis::{
    clamp_value, finite_bounds, short_number, union_bounds, Bounds, T_LABELS, Y_LABELS,
};
use crate::draw::legend::{sweep_header, Key, Sample};
use crate::draw::line::{round_px, segments, stroke, stroke_styled};
use crate::draw::marks::{draw_marker, outline_points, text_box, text_box_style, Marker};
use crate::draw::panel::no_data_in;
use crate::draw::render::{check_dir, render, Area, DResult, PlotError};
use crate::draw::style::{LineStyle, LINE_W};

/// Size of the figure of a sweep over one axis, px.
const SWEEP_AXIS_SIZE: (u32, u32) = (1600, 900);

/// Markers drawn per controller: beyond this many runs, a deterministic sample of them, with
/// at least MIN_FAILED_SHOWN of its failures (all of them if there are fewer).
const MARKERS_PER_KIND: usize = 10_000;
const MIN_FAILED_SHOWN: usize = 1_000;

/// Decades a log axis extends beyond the ok runs to show the others.
const OFF_SCALE_DECADES: f64 = 3.0;

/// Fewest ok runs a strip or bin needs for its quartiles or median to be drawn.
const MIN_SUMMARY: usize = 5;

/// Opacity of the dots of ok runs (up to 2 000 of a controller; lower for more, down to
/// MIN_DOT_ALPHA, so that a dense cloud keeps its shape).
const DOT_ALPHA: f64 = 0.5;
const MIN_DOT_ALPHA: f64 = 0.15;

/// `file` (e.g. `sweep-plant.delta_m.png`) in `dir` (which must exist): the metric `y` of every
/// run of a sweep (e.g. the worst joint's RMS tracking error) over one varied key `x`. Returns
/// the path written.
///
/// - One colour per controller, those of the comparison figures: ANSMC blue, SMC red (then
///   green, purple, ...). A run whose status is `ok` is a translucent dot, any other a cross (×)
///   of its controller's colour, drawn over the dots. The legend counts both per controller,
///   the failures per status.
/// - Axes: `x_desc` (the dotted key and its unit, e.g. `fault[0].mass (kg)`), `y_desc` (e.g.
///   `worst-joint RMS error (rad)`). With `log_y`, y is on a log axis labelled at the decades
///   (1e-5, 1e-4, ..., light lines at 2..9 x 10^k), or at 1, 2, 5 x 10^k within 3.5 decades.
/// - A grid axis (at most 16 distinct x values, each taken by two runs or more on average, e.g.
///   `controller.ansmc.eta` in [10, 20, 30]) is labelled at its values. At each value every
///   controller has its own strip, side by side; its runs are spread across the strip
///   deterministically (by a golden-ratio sequence of their index in `points`: the same points
///   give the same figure), and a box shows the quartiles and the median of its ok runs. On a
///   continuous axis, a line shows the median of each controller's ok runs over equal x bins.
/// - `threshold` `(value, label)` (e.g. `(3e-4, "requirement 3e-4 rad")`): a dashed
///   horizontal line, labelled `label` at whichever end (above or below it) hides the fewest
///   markers; the legend counts each controller's runs below it (of those drawn).
/// - The y range covers the ok runs, and the others up to 3 decades (log axis) or one span of
///   the ok runs (linear axis) beyond them, so that one diverged run at 1e6 rad does not
///   flatten the rest. Runs whose y is NaN, +inf or above the range are pinned at the top edge
///   (▲), those whose y is <= 0 (log axis), -inf or below the range at the bottom edge (▼); the
///   legend counts them. Runs with a non-finite x are not drawn; the legend counts them.
/// - Bounded time and memory for up to millions of runs: the runs are placed in one pass; the
///   markers of a controller with more than 10 000 runs are those of a deterministic sample of
///   10 000 of them (by a hash of their index), with at least 1 000 of its failures (all of
///   them if there are fewer); the dots are the lighter the more of them there are; markers
///   falling on the same pixel are drawn once. The counts, medians and quartiles are those of
///   all the runs.
#[allow(clippy::too_many_arguments)] // the brief's data-in, file-out signature
pub fn plot_sweep_axis(
    title: &str,
    x_desc: &str,
    y_desc: &str,
    points: &[SweepPoint<'_>],
    log_y: bool,
    threshold: Option<(f64, &str)>,
    dir: &Path,
    file: &str,
) -> Result<PathBuf, PlotError> {
    check_dir(dir)?;
    let path = dir.join(file);
    let figure = AxisFigure::new(points, log_y, threshold);
    let rows = figure.legend();
    render(&path, SWEEP_AXIS_SIZE, |root| {
        figure.draw(root, title, &rows, (x_desc, y_desc))
    })
    .map(|()| path)
}

/// The runs of a sweep drawn on a figure: those with a finite x, with their index in `points`.
fn drawn<'p, 'a>(
    points: &'p [SweepPoint<'a>],
) -> impl Iterator<Item = (usize, &'p SweepPoint<'a>)> {
    points.iter().enumerate().filter(|(_, p)| p.x.is_finite())
}

/// What [`plot_sweep_axis`] draws, computed before drawing: the axes, the tallies of one pass
/// over the runs, and the share of the runs drawn as markers.
struct AxisFigure<'p, 'a> {
    points: &'p [SweepPoint<'a>],
    threshold: Option<(f64, &'p str)>,
    ctrls: Vec<SweepController<'a>>,
    /// The number of controllers, at least 1.
    nc: usize,
    /// The runs with a finite x.
    n_drawn: usize,
    axes: Axes,
    tally: Tally<'a>,
    /// Per controller, the shares of its ok and of its failed runs drawn as markers.
    sample: Vec<(f64, f64)>,
    /// Per controller, the opacity of the dots of its ok runs.
    alpha: Vec<f64>,
}

/// The axes of a sweep figure over one key.
struct Axes {
    x: XGroups,
    scale: YScale,
    y: SweepAxis,
    /// The threshold, in plotted units.
    th_value: Option<f64>,
}

impl Axes {
    /// Where a metric goes on the y axis.
    fn place(&self, y: f64) -> YAt {
        self.scale.place(y, self.y.range)
    }
}

/// The x axis of a sweep figure and the groups of runs summarised along it: the values of a
/// grid axis, or equal bins of a continuous one (the bins of the median lines).
struct XGroups {
    axis: SweepAxis,
    bins: usize,
    x_lo: f64,
    /// Bins per x unit.
    x_per_bin: f64,
    n_groups: usize,
    /// The number of controllers, at least 1.
    nc: usize,
}

impl XGroups {
    fn new(points: &[SweepPoint<'_>], n_drawn: usize, nc: usize) -> Self {
        let x_bounds = finite_bounds(points.iter().map(|p| p.x));
        let axis = match grid_of(points.iter().map(|p| p.x)) {
            Some(g) => SweepAxis::grid(g),
            None => SweepAxis::linear(x_bounds, T_LABELS),
        };
        // Continuous axis: the bins of the median lines.
        let bins = (n_drawn / nc / 30).clamp(4, 30);
        let x_lo = x_bounds.map_or(0.0, |b| b.0);
        let x_per_bin = x_bounds.map_or(1.0, |(lo, hi)| {
            if hi > lo {
                bins as f64 / (hi - lo)
            } else {
                0.0
            }
        });
        let n_groups = axis.grid.as_ref().map_or(bins, |g| g.values.len());
        XGroups {
            axis,
            bins,
            x_lo,
            x_per_bin,
            n_groups,
            nc,
        }
    }

    /// The bin of a value of a continuous axis.
    fn bin_of(&self, x: f64) -> usize {
        (((clamp_value(x) - self.x_lo) * self.x_per_bin)
            .floor()
            .max(0.0) as usize)
            .min(self.bins - 1)
    }

    /// The centre of bin `b` of a continuous axis.
    fn bin_centre(&self, b: usize) -> f64 {
        self.x_lo + (b as f64 + 0.5) / self.x_per_bin.max(f64::MIN_POSITIVE)
    }

    /// The group of a run: its value of a grid axis, its bin of a continuous one.
    fn group_of(&self, x: f64) -> usize {
        match &self.axis.grid {
            Some(g) => g.index(x).unwrap_or(0),
            None => self.bin_of(x),
        }
    }

    /// Where run `i` of controller `c` goes on the x axis.
    fn x_of(&self, i: usize, c: usize, x: f64) -> f64 {
        match &self.axis.grid {
            Some(g) => strip_x(g, g.index(x).unwrap_or(0), c, self.nc, Some(i)),
            None => clamp_value(x),
        }
    }
}

/// The y data range of a sweep figure (plotted units): the ok runs, and the others up to
/// [`OFF_SCALE_DECADES`] (log axis) or one span of the ok runs (linear axis) beyond them.
fn y_data(points: &[SweepPoint<'_>], scale: YScale) -> Bounds {
    let ok_bounds = finite_bounds(
        drawn(points)
            .filter(|(_, p)| is_ok(p.status))
            .filter_map(|(_, p)| scale.value(p.y)),
    );
    let all_bounds = finite_bounds(drawn(points).filter_map(|(_, p)| scale.value(p.y)));
    match (ok_bounds, all_bounds) {
        (Some((lo, hi)), Some((all_lo, all_hi))) => {
            let ext = if scale.log {
                OFF_SCALE_DECADES
            } else {
                let e = (hi - lo).max(0.5 * lo.abs().max(hi.abs()));
                if e > 0.0 {
                    e
                } else {
                    1.0
                }
            };
            if all_lo >= lo - ext && all_hi <= hi + ext {
                Some((all_lo, all_hi))
            } else {
                // The runs within reach (the others are pinned at the edges).
                finite_bounds(
                    drawn(points)
                        .filter_map(|(_, p)| scale.value(p.y))
                        .filter(|v| (lo - ext..=hi + ext).contains(v)),
                )
            }
        }
        (_, b) => b,
    }
}

/// What one pass over the drawn runs gives: per controller its runs per status and those below
/// the threshold, the runs pinned at an edge, and the quartiles of the ok runs of each strip or
/// bin (`summaries[c * n_groups + group]`).
struct Tally<'a> {
    tallies: Vec<StatusCounts<'a>>,
    below: Vec<usize>,
    pinned: Pinned,
    summaries: Vec<Option<(f64, f64, f64)>>,
}

impl<'a> Tally<'a> {
    fn of(
        points: &[SweepPoint<'a>],
        ctrls: &[SweepController<'_>],
        axes: &Axes,
        threshold: Option<(f64, &str)>,
    ) -> Self {
        let (nc, n_groups) = (axes.x.nc, axes.x.n_groups);
        let mut tallies = vec![StatusCounts::default(); nc];
        let mut below = vec![0usize; nc];
        let mut pinned = Pinned::default();
        let mut groups: Vec<Vec<f64>> = vec![Vec::new(); nc * n_groups];
        for (_, p) in drawn(points) {
            let c = controller_index(ctrls, p.controller);
            tallies[c].add(p.status);
            if let Some((t, _)) = threshold {
                if p.y.is_finite() && p.y < t {
                    below[c] += 1;
                }
            }
            match axes.place(p.y) {
                YAt::In(v) => {
                    if is_ok(p.status) {
                        groups[c * n_groups + axes.x.group_of(p.x)].push(v);
                    }
                }
                pin => pinned.add(pin, p.y, axes.scale.log),
            }
        }
        let summaries = groups.iter_mut().map(|g| quartiles(g)).collect::<Vec<_>>();
        Tally {
            tallies,
            below,
            pinned,
            summaries,
        }
    }
}

/// Per controller, the shares of its ok and of its failed runs drawn as markers: beyond
/// [`MARKERS_PER_KIND`] runs a deterministic sample of them, with at least
/// [`MIN_FAILED_SHOWN`] of its failures; and the opacity of its dots, the lower the more of
/// them there are.
fn marker_shares(tallies: &[StatusCounts<'_>]) -> (Vec<(f64, f64)>, Vec<f64>) {
    let share_of = |n: usize| (MARKERS_PER_KIND as f64 / n.max(1) as f64).min(1.0);
    let sample = tallies
        .iter()
        .map(|t| {
            let all = share_of(t.total());
            let failed = t.total() - t.ok();
            // The failures in proportion, or at least MIN_FAILED_SHOWN of them.
            let failed_share = all.max((MIN_FAILED_SHOWN as f64 / failed.max(1) as f64).min(1.0));
            (all, failed_share)
        })
        .collect::<Vec<_>>();
    let alpha = sample
        .iter()
        .zip(tallies)
        .map(|(s, t)| {
            let shown = s.0 * t.ok() as f64;
            (DOT_ALPHA * (2000.0 / shown.max(1.0)).sqrt()).clamp(MIN_DOT_ALPHA, DOT_ALPHA)
        })
        .collect::<Vec<_>>();
    (sample, alpha)
}

impl<'p, 'a> AxisFigure<'p, 'a> {
    fn new(points: &'p [SweepPoint<'a>], log_y: bool, threshold: Option<(f64, &'p str)>) -> Self {
        let ctrls = sweep_controllers(points);
        let nc = ctrls.len().max(1);
        let n_drawn = drawn(points).count();
        let x = XGroups::new(points, n_drawn, nc);
        let scale = YScale { log: log_y };
        let th_value = threshold.and_then(|(t, _)| scale.value(t));
        let data = union_bounds(y_data(points, scale), th_value);
        let y = if log_y {
            SweepAxis::log(data)
        } else {
            SweepAxis::linear(data, Y_LABELS)
        };
        let axes = Axes {
            x,
            scale,
            y,
            th_value,
        };
        let tally = Tally::of(points, &ctrls, &axes, threshold);
        let (sample, alpha) = marker_shares(&tally.tallies);
        AxisFigure {
            points,
            threshold,
            ctrls,
            nc,
            n_drawn,
            axes,
            tally,
            sample,
            alpha,
        }
    }

    /// The legend: a row per controller, then the other marks.
    fn legend(&self) -> Vec<Vec<Key>> {
        let mut rows = self
            .ctrls
            .iter()
            .enumerate()
            .map(|(c, ctrl)| self.controller_keys(c, ctrl))
            .collect::<Vec<_>>();
        rows.push(self.other_keys());
        rows
    }

    /// The legend row of a controller: its ok runs and the others, per status.
    fn controller_keys(&self, c: usize, ctrl: &SweepController<'_>) -> Vec<Key> {
        let t = &self.tally.tallies[c];
        let failed = t
            .sorted()
            .into_iter()
            .filter(|(s, _)| !is_ok(s))
            .map(|(s, n)| format!("{} {s}", count(n)))
            .collect::<Vec<_>>();
        let failed = if failed.is_empty() {
            "0".to_string()
        } else {
            format!("{} ({})", count(t.total() - t.ok()), failed.join(", "))
        };
        vec![
            Key {
                sample: Sample::Marker(Marker::Dot, dot_color(ctrl.color)),
                label: format!(
                    "{} ok: {} of {}",
                    ctrl.label,
                    count(t.ok()),
                    count(t.total())
                ),
            },
            Key {
                sample: Sample::Marker(Marker::Cross, ctrl.color.to_rgba()),
                label: format!("{} not ok: {failed}", ctrl.label),
            },
        ]
    }

    /// The last row of the legend: the summaries, the threshold, the pinned runs, the runs not
    /// drawn, the sample of the markers.
    fn other_keys(&self) -> Vec<Key> {
        let mut extra = Vec::new();
        if self.tally.summaries.iter().any(Option::is_some) {
            extra.push(match self.axes.x.axis.grid {
                Some(_) => Key {
                    sample: Sample::Quartiles(SUMMARY_KEY_C),
                    label: "box: quartiles and median of the ok runs".into(),
                },
                None => Key {
                    sample: Sample::Line(LineStyle {
                        color: SUMMARY_KEY_C.to_rgba(),
                        width: 3,
                        dashed: false,
                    }),
                    label: "median of the ok runs per x bin".into(),
                },
            });
        }
        extra.extend(self.threshold_key());
        extra.extend(self.tally.pinned.keys(self.axes.scale.log));
        let skipped = self.points.len() - self.n_drawn;
        if skipped > 0 {
            extra.push(Key {
                sample: Sample::Text,
                label: format!("{} with a non-finite x not drawn", runs(skipped)),
            });
        }
        // Beyond MARKERS_PER_KIND ok (failed) runs of a controller, a deterministic sample of
        // them.
        if self.sample.iter().any(|s| s.0 < 1.0 || s.1 < 1.0) {
            extra.push(Key {
                sample: Sample::Text,
                label: format!(
                    "markers: a deterministic sample of {} runs per controller, at least {} of \
                     its failures (counts, medians, quartiles: all runs)",
                    count(MARKERS_PER_KIND),
                    count(MIN_FAILED_SHOWN)
                ),
            });
        }
        extra
    }

    /// The legend entry of the threshold: its label and each controller's runs below it.
    fn threshold_key(&self) -> Option<Key> {
        let (t, label) = self.threshold.filter(|_| self.n_drawn > 0)?;
        let below = self
            .ctrls
            .iter()
            .enumerate()
            .map(|(c, ctrl)| {
                format!(
                    "{} {} of {}",
                    ctrl.label,
                    count(self.tally.below[c]),
                    count(self.tally.tallies[c].total())
                )
            })
            .collect::<Vec<_>>();
        let label = if label.is_empty() {
            short_number(t)
        } else {
            label.to_string()
        };
        Some(Key {
            sample: Sample::Line(LineStyle::threshold()),
            label: format!("{label}; below it: {}", below.join(", ")),
        })
    }

    /// The figure: the header, the axes, the markers of the ok runs, the threshold, the other
    /// markers, the summaries of the ok runs and the threshold's label.
    fn draw(
        &self,
        root: &Area<'_>,
        title: &str,
        rows: &[Vec<Key>],
        (x_desc, y_desc): (&str, &str),
    ) -> DResult<()> {
        let body = sweep_header(root, title, rows)?;
        let label_w = ticks_label_area(root, &self.axes.y)?;
        let mut chart = ChartBuilder::on(&body)
            .margin(8)
            .margin_top(12)
            .margin_right(32)
            .x_label_area_size(62)
            .y_label_area_size(label_w)
            .build_cartesian_2d(keyed(&self.axes.x.axis), keyed(&self.axes.y))?;
        sweep_mesh(&mut chart, &self.axes.x.axis, &self.axes.y, x_desc, y_desc)?;
        let map = PxMap::of(&chart);
        let area = chart.plotting_area().strip_coord_spec();
        if self.n_drawn == 0 {
            return no_data_in(&area);
        }
        let keys = self.marker_keys(&area, &map);
        let first_failed = keys.partition_point(|k| k >> LAYER_SHIFT == LAYER_OK);
        self.draw_markers(&area, &keys[..first_failed])?;

        // The threshold, over the ok runs and under the failures.
        if let Some(v) = self.axes.th_value {
            let (w, _) = area.dim_in_pixel();
            let y = map.yf(v);
            stroke_styled(
                &area,
                &[(0.0, y), (f64::from(w), y)],
                LineStyle::threshold(),
                false,
            )?;
        }
        self.draw_markers(&area, &keys[first_failed..])?;
        let threshold_label = match (self.axes.th_value, self.threshold) {
            (Some(v), Some((_, label))) if !label.is_empty() => Some((map.y(v), label)),
            _ => None,
        };

        // The summaries of the ok runs, on top; what the threshold's label must not hide.
        let mut obstacles = keys.iter().map(|&k| marker_of_key(k).2).collect::<Vec<_>>();
        self.draw_summaries(&area, &map, &mut obstacles)?;
        if let Some((y, label)) = threshold_label {
            draw_threshold_label(&area, y, label, &obstacles)?;
        }
        Ok(())
    }

    /// The markers (one per pixel), sorted by layer and controller.
    fn marker_keys(&self, area: &Area<'_>, map: &PxMap) -> Vec<u64> {
        let nc = self.nc;
        let (_, h) = area.dim_in_pixel();
        let (top, bottom) = (PIN_INSET, h as i32 - 1 - PIN_INSET);
        let mut keys = Vec::with_capacity(self.n_drawn.min(4 * nc * MARKERS_PER_KIND));
        for (i, p) in drawn(self.points) {
            let c = controller_index(&self.ctrls, p.controller);
            let ok = is_ok(p.status);
            let (layer, py) = match self.axes.place(p.y) {
                YAt::In(v) => {
                    let share = if ok {
                        self.sample[c].0
                    } else {
                        self.sample[c].1
                    };
                    if share < 1.0 && unit_hash(i) >= share {
                        continue;
                    }
                    (if ok { LAYER_OK } else { LAYER_FAILED }, map.y(v))
                }
                YAt::Top => (LAYER_TOP, top),
                YAt::Bottom => (LAYER_BOTTOM, bottom),
            };
            let px = map.x(self.axes.x.x_of(i, c, p.x));
            // ANSMC (the first controller) is drawn last, on top.
            keys.push(marker_key(layer, nc - 1 - c, (px, py)));
        }
        keys.sort_unstable();
        keys.dedup();
        keys
    }

    /// Draw the markers of some keys of [`Self::marker_keys`].
    fn draw_markers(&self, area: &Area<'_>, keys: &[u64]) -> DResult<()> {
        for &k in keys {
            let (layer, series, at) = marker_of_key(k);
            let c = self.nc - 1 - series;
            let color = self.ctrls[c].color;
            match layer {
                LAYER_OK => draw_marker(
                    area,
                    at,
                    Marker::Dot,
                    RGBAColor(color.0, color.1, color.2, self.alpha[c]),
                    DOT_R,
                ),
                LAYER_FAILED => draw_marker(area, at, Marker::Cross, color.to_rgba(), CROSS_R),
                LAYER_TOP => draw_marker(area, at, Marker::Up, color.to_rgba(), PIN_R),
                _ => draw_marker(area, at, Marker::Down, color.to_rgba(), PIN_R),
            }?;
        }
        Ok(())
    }

    /// The summaries of the ok runs of each controller: boxes of quartiles on a grid axis, a
    /// median line on a continuous one. Adds to `obstacles` what they cover.
    fn draw_summaries(
        &self,
        area: &Area<'_>,
        map: &PxMap,
        obstacles: &mut Vec<(i32, i32)>,
    ) -> DResult<()> {
        for c in 0..self.ctrls.len() {
            match &self.axes.x.axis.grid {
                Some(g) => self.draw_boxes(area, map, g, c, obstacles)?,
                None => self.draw_median_line(area, map, c, obstacles)?,
            }
        }
        Ok(())
    }

    /// The summaries of controller `c` in the strips of groups.
    fn summaries_of(&self, c: usize) -> &[Option<(f64, f64, f64)>] {
        let n_groups = self.axes.x.n_groups;
        &self.tally.summaries[c * n_groups..(c + 1) * n_groups]
    }

    /// The boxes of quartiles and the medians of controller `c` in its strips of a grid axis.
    fn draw_boxes(
        &self,
        area: &Area<'_>,
        map: &PxMap,
        g: &Grid,
        c: usize,
        obstacles: &mut Vec<(i32, i32)>,
    ) -> DResult<()> {
        let nc = self.nc;
        let dark = darker(self.ctrls[c].color);
        for (ix, q) in self.summaries_of(c).iter().enumerate() {
            let Some((q1, med, q3)) = *q else { continue };
            let half = STRIP_SHARE / 2.0 * strip_slot(g, nc);
            let centre = strip_x(g, ix, c, nc, None);
            let (x0, x1) = (map.xf(centre - half), map.xf(centre + half));
            let (y1, y3) = (map.y(q1), map.y(q3));
            area.draw(&Rectangle::new(
                [(x0.round() as i32, y3), (x1.round() as i32, y1)],
                dark.stroke_width(2),
            ))?;
            let ym = map.yf(med);
            obstacles.extend(outline_points(
                &[(x0, f64::from(y3)), (x1, f64::from(y3))],
                &[(x0, f64::from(y1)), (x1, f64::from(y1))],
            ));
            stroke(
                area,
                &round_px(&[(x0, ym), (x1, ym)]),
                LineStyle {
                    color: dark.to_rgba(),
                    width: 3,
                    dashed: false,
                },
            )?;
        }
        Ok(())
    }

    /// The line of the medians of controller `c` over the bins of a continuous axis.
    fn draw_median_line(
        &self,
        area: &Area<'_>,
        map: &PxMap,
        c: usize,
        obstacles: &mut Vec<(i32, i32)>,
    ) -> DResult<()> {
        let dark = darker(self.ctrls[c].color);
        let line = self
            .summaries_of(c)
            .iter()
            .enumerate()
            .map(|(b, q)| {
                let x = self.axes.x.bin_centre(b);
                q.map_or((f64::NAN, f64::NAN), |(_, m, _)| (map.xf(x), map.yf(m)))
            })
            .collect::<Vec<_>>();
        let style = LineStyle {
            color: dark.to_rgba(),
            width: 3,
            dashed: false,
        };
        for seg in segments(&line) {
            if seg.len() > 1 {
                obstacles.extend(outline_points(&seg, &[]));
                stroke_styled(area, &seg, style, false)?;
            }
        }
        Ok(())
    }
}

/// The threshold's label at height `y`, along the line where it hides the fewest `obstacles`
/// (markers and summaries; at the right end, above it, if nothing is in the way).
fn draw_threshold_label(
    area: &Area<'_>,
    y: i32,
    label: &str,
    obstacles: &[(i32, i32)],
) -> DResult<()> {
    let (w, _) = area.dim_in_pixel();
    let (tw, th) = area.estimate_text_size(label, &text_box_style())?;
    let (tw, th) = (tw as i32 + 8, th as i32 + 4);
    let right = (w as i32 - 10 - tw).max(10);
    let spots = (0..=(right - 10) / 16)
        .flat_map(|k| [(right - 16 * k, y - 5 - th), (right - 16 * k, y + 5)]);
    let hidden = |(x0, y0): (i32, i32)| {
        obstacles
            .iter()
            .filter(|p| (x0..x0 + tw).contains(&p.0) && (y0..y0 + th).contains(&p.1))
            .count()
    };
    let best = spots
        .enumerate()
        .min_by_key(|&(rank, s)| (hidden(s), rank))
        .map_or((right, y - 5 - th), |(_, s)| s);
    text_box(area, label, best)
}

impl LineStyle {
    /// A threshold of a sweep figure.
    fn threshold() -> Self {
        LineStyle {
            color: BLACK.to_rgba(),
            width: LINE_W,
            dashed: true,
        }
    }
}

/// The colour of an ok run's dot: its controller's, translucent.
fn dot_color(c: RGBColor) -> RGBAColor {
    RGBAColor(c.0, c.1, c.2, DOT_ALPHA)
}

/// A darker shade of a colour (the summaries of the ok runs).
fn darker(c: RGBColor) -> RGBColor {
    let d = |v: u8| (f64::from(v) * 0.55).round() as u8;
    RGBColor(d(c.0), d(c.1), d(c.2))
}

/// Quartiles and median of some values (reordered), `None` if there are too few.
fn quartiles(v: &mut [f64]) -> Option<(f64, f64, f64)> {
    if v.len() < MIN_SUMMARY {
        return None;
    }
    let mut at = |q: f64| {
        let k = (q * (v.len() - 1) as f64).round() as usize;
        *v.select_nth_unstable_by(k, f64::total_cmp).1
    };
    Some((at(0.25), at(0.5), at(0.75)))
}
