//! The figures, one family per module, drawn with the kit of `crate::draw` and reached through
//! `crate::plots`:
//!
//! - [`run`]: the figures of one run, from its [`PlotEnvelope`];
//! - [`compare_runs`]: two runs of one scenario side by side on the same axes;
//! - [`compare_series`]: two per-joint series tick by tick (a replay's commands vs the recorded
//!   ones), with their differences;
//! - [`sweep`]: the figures of a campaign's sweep of many runs.
//!
//! Here: what a set of figures gave ([`Figures`]) and what the run and comparison figures share
//! (their line styles, titles, time and error axes).

use std::path::PathBuf;

use plotters::prelude::*;
use puma_messages::ControllerKind;
use puma_model::N_JOINTS;

use crate::draw::axis::{clamp_value, Bounds, MAX_ABS};
use crate::draw::render::PlotError;
use crate::draw::style::{over_white, LineStyle, BLUE_C, LINE_W, RED_C};
use crate::online::{PlotEnvelope, Series, XyPath};

pub(crate) mod compare_runs;
pub(crate) mod compare_series;
pub(crate) mod run;
pub(crate) mod sweep;
#[cfg(test)]
mod testing;

/// What drawing a set of figures gave: the files written and, for each one that could not be
/// (a full disk, ...), why (naming the file). A figure that fails does not stop the others.
#[derive(Debug, Default)]
pub struct Figures {
    /// The files written.
    pub written: Vec<PathBuf>,
    /// The figures that could not be written.
    pub failed: Vec<PlotError>,
}

impl Figures {
    fn keep(&mut self, path: PathBuf, r: Result<(), PlotError>) {
        match r {
            Ok(()) => self.written.push(path),
            Err(e) => self.failed.push(e),
        }
    }

    /// The files written, or the first failure.
    pub fn into_result(self) -> Result<Vec<PathBuf>, PlotError> {
        match self.failed.into_iter().next() {
            Some(e) => Err(e),
            None => Ok(self.written),
        }
    }
}

// The line styles of the run and comparison figures.
impl LineStyle {
    fn desired() -> Self {
        LineStyle {
            color: BLACK.to_rgba(),
            width: LINE_W,
            dashed: true,
        }
    }

    fn actual() -> Self {
        LineStyle {
            color: BLUE_C.to_rgba(),
            width: LINE_W,
            dashed: false,
        }
    }

    /// The second run of a comparison: light (as if semi-transparent over the white
    /// background, but opaque, so a dense chattering band does not darken where it overlaps
    /// itself); it is drawn first, under the other run.
    fn other() -> Self {
        LineStyle {
            color: over_white(RED_C, 0.6),
            width: LINE_W,
            dashed: false,
        }
    }
}

/// Upper-case name of a control law, for titles and legends.
fn controller_label(kind: ControllerKind) -> String {
    kind.label().to_string()
}

/// The time axis covering every tick of the runs (tick `k` covers `[t_k, t_k + dt)`), s.
fn time_range(envs: &[&PlotEnvelope]) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (l, h) in envs.iter().filter_map(|e| e.time_bounds()) {
        lo = lo.min(l);
        hi = hi.max(h);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let (lo, hi) = (lo.clamp(-MAX_ABS, MAX_ABS), hi.clamp(-MAX_ABS, MAX_ABS));
    if hi - lo > 0.0 {
        (lo, hi)
    } else {
        // A single instant: a window around it.
        let pad = envs
            .iter()
            .map(|e| e.meta().dt_s)
            .find(|d| d.is_finite() && *d > 0.0)
            .unwrap_or(1.0)
            .max(lo.abs() * 1e-9);
        (lo - pad, hi + pad)
    }
}

/// Scale of the error axis: mrad when every (finite) error is below 0.1 rad.
fn error_unit(envs: &[&PlotEnvelope]) -> (f64, &'static str) {
    let max = envs
        .iter()
        .flat_map(|e| (0..N_JOINTS).filter_map(|j| e.bounds(Series::Error(j))))
        .map(|(lo, hi)| lo.abs().max(hi.abs()))
        .fold(0.0f64, f64::max);
    if max < 0.1 {
        (1e3, "mrad")
    } else {
        (1.0, "rad")
    }
}

fn scaled(points: &[(f64, f64)], scale: f64) -> Vec<(f64, f64)> {
    points.iter().map(|&(t, v)| (t, v * scale)).collect()
}

/// The x and y bounds of x-y paths (clamped to the plotted magnitudes), `None` when none has a
/// finite point.
fn path_bounds(paths: &[(&PlotEnvelope, XyPath)]) -> (Bounds, Bounds) {
    let union = |acc: Bounds, (lo, hi): (f64, f64)| {
        let (lo, hi) = (clamp_value(lo), clamp_value(hi));
        Some(match acc {
            None => (lo, hi),
            Some((a, b)) => (a.min(lo), b.max(hi)),
        })
    };
    let mut out = (None, None);
    for (env, p) in paths {
        if let Some((xb, yb)) = env.path_bounds(*p) {
            out = (union(out.0, xb), union(out.1, yb));
        }
    }
    out
}
