//! The axes of the sweep figures: grid axes (a few distinct values, each run spread over the
//! strip of its controller beside its value), linear and log axes ([`SweepAxis`]), their
//! plotters coordinates and mesh, the mapping to pixels ([`PxMap`]) and where a metric goes on
//! the y axis ([`YScale`]).

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::draw::axis::{
    clamp_value, padded_range, sci_number, short_number, tick_label, Bounds, MARGIN, Y_LABELS,
};
use crate::draw::font::{AXIS_DESC_FONT, FONT, TICK_FONT};
use crate::draw::render::{Area, DResult};
use crate::draw::style::{GRID_BOLD, GRID_LIGHT};

/// At most this many distinct values make a grid axis.
pub(super) const GRID_MAX_VALUES: usize = 16;

/// Share of a grid axis's spacing taken by the strips of one value (all controllers).
pub(super) const GRID_SPREAD: f64 = 0.8;

/// Share of its slot a strip's runs are spread over.
pub(super) const STRIP_SHARE: f64 = 0.7;

/// The jitter sequences: `i a mod 1` spreads any number of runs evenly (golden ratio for one
/// axis; the R2 sequence's two numbers for the two axes of a success map).
pub(super) const JITTER_X: f64 = 0.618_033_988_749_894_9;
pub(super) const JITTER_MAP_X: f64 = 0.754_877_666_246_692_7;
pub(super) const JITTER_MAP_Y: f64 = 0.569_840_290_998_053_2;

/// The distinct values of a grid axis, ascending, and their smallest spacing.
#[derive(Debug, Clone)]
pub(super) struct Grid {
    pub(super) values: Vec<f64>,
    pub(super) gap: f64,
}

impl Grid {
    /// The index of a value of the grid.
    pub(super) fn index(&self, v: f64) -> Option<usize> {
        let v = clamp_value(v);
        self.values
            .binary_search_by(|d| d.partial_cmp(&v).unwrap_or(std::cmp::Ordering::Less))
            .ok()
    }
}

/// The grid of some values if they make one: at most [`GRID_MAX_VALUES`] distinct finite
/// values, each taken by two of them or more on average (non-finite values are left out).
pub(super) fn grid_of(values: impl Iterator<Item = f64>) -> Option<Grid> {
    let mut distinct: Vec<f64> = Vec::new();
    let mut n = 0usize;
    for v in values.filter(|v| v.is_finite()).map(clamp_value) {
        n += 1;
        if !distinct.contains(&v) {
            if distinct.len() == GRID_MAX_VALUES {
                return None;
            }
            distinct.push(v);
        }
    }
    if distinct.is_empty() || n < 2 * distinct.len() {
        return None;
    }
    distinct.sort_by(f64::total_cmp);
    let gap = distinct
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(f64::INFINITY, f64::min);
    let gap = if gap.is_finite() && gap > 0.0 {
        gap
    } else if distinct[0] != 0.0 {
        distinct[0].abs() * 0.2
    } else {
        1.0
    };
    Some(Grid {
        values: distinct,
        gap,
    })
}

/// Width of the slot of one controller at a value of a grid axis, in x units.
pub(super) fn strip_slot(g: &Grid, n_ctrl: usize) -> f64 {
    GRID_SPREAD * g.gap / n_ctrl as f64
}

/// Where a run goes on a grid axis: in the strip of its controller `c` (of `n_ctrl`, side by
/// side) beside its value `g.values[ix]`, spread across it by the jitter sequence of its index
/// `i` (`None`: the strip's centre).
pub(super) fn strip_x(g: &Grid, ix: usize, c: usize, n_ctrl: usize, i: Option<usize>) -> f64 {
    let slot = strip_slot(g, n_ctrl);
    let centre = g.values[ix] + (c as f64 - (n_ctrl as f64 - 1.0) / 2.0) * slot;
    match i {
        Some(i) => centre + (jitter(i, JITTER_X) - 0.5) * STRIP_SHARE * slot,
        None => centre,
    }
}

/// The `i`-th number of the sequence `0.5 + i a mod 1`, in [0, 1).
pub(super) fn jitter(i: usize, a: f64) -> f64 {
    (0.5 + i as f64 * a).fract()
}

/// An axis of a sweep figure, in plotted units (the decimal logarithm of the values on a log
/// axis): its range, its labelled ticks, its light grid lines, and its values if it is a grid.
#[derive(Debug, Clone)]
pub(super) struct SweepAxis {
    pub(super) range: (f64, f64),
    pub(super) ticks: Vec<(f64, String)>,
    pub(super) light: Vec<f64>,
    pub(super) grid: Option<Grid>,
}

impl SweepAxis {
    /// A grid axis: labelled at its values.
    pub(super) fn grid(grid: Grid) -> Self {
        let half = 0.6 * grid.gap;
        let range = (
            grid.values[0] - half,
            grid.values[grid.values.len() - 1] + half,
        );
        let ticks = grid_labels(&grid.values);
        SweepAxis {
            range,
            ticks,
            light: Vec::new(),
            grid: Some(grid),
        }
    }

    /// A linear axis over `bounds`, with a margin.
    pub(super) fn linear(bounds: Bounds, n_labels: usize) -> Self {
        let range = padded_range(bounds);
        let ticks = RangedCoordf64::from(range.0..range.1)
            .key_points(n_labels)
            .into_iter()
            .map(|v| (v, tick_label(v, range, n_labels)))
            .collect();
        SweepAxis {
            range,
            ticks,
            light: Vec::new(),
            grid: None,
        }
    }

    /// A log axis over `bounds` (decimal logarithms), with a margin: labelled at the decades
    /// (every second or third one beyond ten), light lines at 2..9 x 10^k (up to six decades);
    /// within 3.5 decades, labelled at 1, 2, 5 x 10^k (or 1..9 x 10^k, or at linear ticks
    /// within less than a factor of two).
    pub(super) fn log(bounds: Bounds) -> Self {
        let range = match bounds {
            None => (-1.0, 1.0),
            Some((lo, hi)) if hi - lo > 1e-9 => {
                let m = MARGIN * (hi - lo);
                (lo - m, hi + m)
            }
            Some((lo, hi)) => (lo - 0.5, hi + 0.5),
        };
        let (lo, hi) = range;
        let (k0, k1) = (lo.ceil() as i32, hi.floor() as i32);
        let within = |v: &f64| *v >= lo && *v <= hi;
        let times = |ms: &[u32]| {
            ((lo.floor() as i32)..=(hi.ceil() as i32))
                .flat_map(|k| ms.iter().map(move |&m| f64::from(k) + f64::from(m).log10()))
                .filter(within)
                .collect::<Vec<_>>()
        };
        let all: Vec<u32> = (1..=9).collect();
        let (bold, light) = if k1 > k0 && hi - lo > 3.5 {
            let decades = k1 - k0 + 1;
            let step = (decades + 9) / 10;
            let bold = (k0..=k1)
                .filter(|k| k.rem_euclid(step) == 0)
                .map(f64::from)
                .collect::<Vec<_>>();
            let light = if step == 1 && decades <= 6 {
                times(&all[1..])
            } else {
                Vec::new()
            };
            (bold, light)
        } else {
            let bold = [&[1, 2, 5][..], &all[..]]
                .iter()
                .map(|ms| times(ms))
                .find(|b| b.len() >= 3);
            match bold {
                Some(bold) => {
                    let light = times(&all)
                        .into_iter()
                        .filter(|v| !bold.contains(v))
                        .collect();
                    (bold, light)
                }
                None => {
                    // Less than a factor of two: ticks of the values themselves.
                    let (a, b) = (10f64.powf(lo), 10f64.powf(hi));
                    let bold = RangedCoordf64::from(a..b)
                        .key_points(Y_LABELS)
                        .into_iter()
                        .filter(|v| *v > 0.0)
                        .map(f64::log10)
                        .filter(within)
                        .collect();
                    (bold, Vec::new())
                }
            }
        };
        let plain = bold.iter().all(|v| (1e-3..1e5).contains(&10f64.powf(*v)));
        let ticks = bold
            .iter()
            .map(|&v| {
                let a = 10f64.powf(v);
                (
                    v,
                    if plain {
                        short_number(a)
                    } else {
                        sci_number(a)
                    },
                )
            })
            .collect();
        SweepAxis {
            range,
            ticks,
            light,
            grid: None,
        }
    }

    /// The label of a tick.
    pub(super) fn label(&self, v: f64) -> String {
        self.ticks
            .iter()
            .find(|t| t.0 == v)
            .map_or_else(|| short_number(v), |t| t.1.clone())
    }
}

/// The labels of the values of a grid axis: as [`short_number`] writes them, with the same
/// number of decimals for all (0.0, 0.2, 0.25 gives "0.00", "0.20", "0.25").
pub(super) fn grid_labels(values: &[f64]) -> Vec<(f64, String)> {
    let short = values.iter().map(|&v| short_number(v)).collect::<Vec<_>>();
    let plain = short.iter().all(|l| !l.contains('e'));
    let decimals = short
        .iter()
        .map(|l| l.split_once('.').map_or(0, |(_, d)| d.len()))
        .max()
        .unwrap_or(0);
    values
        .iter()
        .zip(short)
        .map(|(&v, l)| (v, if plain { format!("{v:.decimals$}") } else { l }))
        .collect()
}

/// A linear axis of a sweep chart with the ticks of a [`SweepAxis`] (bold, labelled; light, not
/// labelled). Log axes are plotted as decimal logarithms on it.
pub(super) struct Keyed {
    pub(super) linear: RangedCoordf64,
    pub(super) bold: Vec<f64>,
    pub(super) light: Vec<f64>,
}

impl Ranged for Keyed {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.linear.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.bold.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.linear.range()
    }
}

/// The coordinates of a sweep figure's charts.
pub(super) type SweepCoord = Cartesian2d<Keyed, Keyed>;

pub(super) type SweepChart<'a> = ChartContext<'a, BitMapBackend<'a>, SweepCoord>;

/// The coordinate of a sweep axis, with its ticks.
pub(super) fn keyed(axis: &SweepAxis) -> Keyed {
    Keyed {
        linear: (axis.range.0..axis.range.1).into(),
        bold: axis.ticks.iter().map(|t| t.0).collect(),
        light: axis.light.clone(),
    }
}

/// Axis labels and grid of a sweep chart.
pub(super) fn sweep_mesh(
    chart: &mut SweepChart<'_>,
    x: &SweepAxis,
    y: &SweepAxis,
    x_desc: &str,
    y_desc: &str,
) -> DResult<()> {
    let fx = |v: &f64| x.label(*v);
    let fy = |v: &f64| y.label(*v);
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .axis_desc_style((FONT, AXIS_DESC_FONT))
        .label_style((FONT, TICK_FONT))
        .bold_line_style(GRID_BOLD)
        .light_line_style(GRID_LIGHT)
        .axis_style(BLACK.stroke_width(1))
        .draw()
}

/// Width of the y label area fitting the tick labels of `axis` and its description, px.
pub(super) fn ticks_label_area(area: &Area<'_>, axis: &SweepAxis) -> DResult<u32> {
    let style = TextStyle::from((FONT, TICK_FONT).into_font());
    let mut widest = 0;
    for (_, label) in &axis.ticks {
        widest = widest.max(area.estimate_text_size(label, &style)?.0);
    }
    Ok((widest + 20 + AXIS_DESC_FONT + 24).max(90))
}

/// The mapping of a chart from data to the pixels of its plotting area, in floating point.
pub(super) struct PxMap {
    pub(super) data0: (f64, f64),
    pub(super) px0: (f64, f64),
    pub(super) scale: (f64, f64),
}

impl PxMap {
    pub(super) fn of(chart: &SweepChart<'_>) -> Self {
        let base = chart.plotting_area().strip_coord_spec().get_base_pixel();
        let (xr, yr) = (chart.x_range(), chart.y_range());
        let c0 = chart.backend_coord(&(xr.start, yr.start));
        let c1 = chart.backend_coord(&(xr.end, yr.end));
        let per = |a: i32, b: i32, w: f64| if w > 0.0 { f64::from(b - a) / w } else { 0.0 };
        PxMap {
            data0: (xr.start, yr.start),
            px0: (f64::from(c0.0 - base.0), f64::from(c0.1 - base.1)),
            scale: (
                per(c0.0, c1.0, xr.end - xr.start),
                per(c0.1, c1.1, yr.end - yr.start),
            ),
        }
    }

    pub(super) fn xf(&self, x: f64) -> f64 {
        self.px0.0 + (x - self.data0.0) * self.scale.0
    }

    pub(super) fn yf(&self, y: f64) -> f64 {
        self.px0.1 + (y - self.data0.1) * self.scale.1
    }

    pub(super) fn x(&self, x: f64) -> i32 {
        self.xf(x).clamp(-1e6, 1e6).round() as i32
    }

    pub(super) fn y(&self, y: f64) -> i32 {
        self.yf(y).clamp(-1e6, 1e6).round() as i32
    }
}

/// Where a run's metric goes on the y axis of a sweep figure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum YAt {
    /// At this height (plotted units).
    In(f64),
    /// Pinned at the top edge.
    Top,
    /// Pinned at the bottom edge.
    Bottom,
}

/// The y scale of a sweep figure.
#[derive(Debug, Clone, Copy)]
pub(super) struct YScale {
    pub(super) log: bool,
}

impl YScale {
    /// A metric in plotted units: its decimal logarithm on a log axis; `None` if it has no
    /// place on the axis (non-finite, or <= 0 on a log axis).
    pub(super) fn value(self, y: f64) -> Option<f64> {
        if !y.is_finite() || (self.log && y <= 0.0) {
            None
        } else if self.log {
            Some(y.log10())
        } else {
            Some(clamp_value(y))
        }
    }

    pub(super) fn place(self, y: f64, (lo, hi): (f64, f64)) -> YAt {
        match self.value(y) {
            Some(v) if v > hi => YAt::Top,
            Some(v) if v < lo => YAt::Bottom,
            Some(v) => YAt::In(v),
            None if y.is_nan() || y > 0.0 => YAt::Top,
            None => YAt::Bottom,
        }
    }
}
