//! The figures of a sweep: many runs of one scenario with some of its keys varied (a grid or a
//! Monte Carlo sweep). [`plot_sweep_axis`] draws a metric of every run over one varied key,
//! [`plot_success_map`] where in the plane of two keys the runs succeed.
//!
//! Here: a run as the figures see it ([`SweepPoint`]), the controllers and their colours, the
//! counts of runs per status. Their axes are in [`scales`], their markers in [`markers`].

use plotters::prelude::*;
use puma_messages::ControllerKind;

use crate::draw::style::{BLUE_C, RED_C};

mod axis_figure;
mod markers;
mod scales;
mod success_map;
#[cfg(test)]
mod tests;

pub use axis_figure::plot_sweep_axis;
pub use success_map::plot_success_map;

/// One run of a sweep, as its figures need it.
#[derive(Debug, Clone, Copy)]
pub struct SweepPoint<'a> {
    /// The control law (`ansmc`, `smc`, ...; matched ignoring case, shown in upper case).
    pub controller: &'a str,
    /// The value of the varied key on the x axis.
    pub x: f64,
    /// [`plot_sweep_axis`]: the metric (e.g. `worst_rms_rad`); [`plot_success_map`]: the value
    /// of the second varied key.
    pub y: f64,
    /// The outcome of the run: `ok` is a success, anything else (`diverged`, `saturated`,
    /// `unstable-gain`, ...) is not.
    pub status: &'a str,
}

/// The colours of the statuses `ok`, `saturated` and `unstable-gain` (`diverged` is red).
const GREEN_C: RGBColor = RGBColor(44, 160, 44);
const ORANGE_C: RGBColor = RGBColor(255, 127, 14);
const GREY_C: RGBColor = RGBColor(140, 140, 140);

/// Colours of controllers other than ANSMC and SMC, and of unknown statuses.
const EXTRA_C: [RGBColor; 5] = [
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// The legend sample of the summaries (drawn in a darker shade of each controller's colour).
const SUMMARY_KEY_C: RGBColor = RGBColor(60, 60, 60);

/// Whether a run succeeded.
fn is_ok(status: &str) -> bool {
    status.eq_ignore_ascii_case("ok")
}

/// A controller of a sweep: its name (as first spelt), legend label and colour.
struct SweepController<'a> {
    name: &'a str,
    label: String,
    color: RGBColor,
}

/// The controllers of some runs: ANSMC, SMC, then the others in the order they come.
fn sweep_controllers<'a>(points: &[SweepPoint<'a>]) -> Vec<SweepController<'a>> {
    let mut names: Vec<&'a str> = Vec::new();
    let mut last: Option<&str> = None;
    for p in points {
        if last.is_some_and(|l| l.eq_ignore_ascii_case(p.controller)) {
            continue;
        }
        if !names.iter().any(|n| n.eq_ignore_ascii_case(p.controller)) {
            names.push(p.controller);
        }
        last = Some(p.controller);
    }
    let rank = |n: &str| {
        [ControllerKind::Ansmc, ControllerKind::Smc]
            .iter()
            .position(|k| k.name().eq_ignore_ascii_case(n))
            .unwrap_or(2)
    };
    names.sort_by_key(|n| rank(n));
    let mut extra = 0;
    names
        .into_iter()
        .map(|name| {
            let color = match rank(name) {
                0 => BLUE_C,
                1 => RED_C,
                _ => {
                    extra += 1;
                    EXTRA_C[(extra - 1) % EXTRA_C.len()]
                }
            };
            let label = if name.is_empty() {
                "?".to_string()
            } else {
                name.to_uppercase()
            };
            SweepController { name, label, color }
        })
        .collect()
}

/// The index of a controller in [`sweep_controllers`].
fn controller_index(ctrls: &[SweepController<'_>], name: &str) -> usize {
    ctrls
        .iter()
        .position(|c| c.name.eq_ignore_ascii_case(name))
        .unwrap_or(0)
}

/// Runs per status.
#[derive(Debug, Clone, Default)]
struct StatusCounts<'a> {
    counts: Vec<(&'a str, usize)>,
}

impl<'a> StatusCounts<'a> {
    fn add(&mut self, status: &'a str) {
        match self
            .counts
            .iter_mut()
            .find(|(s, _)| s.eq_ignore_ascii_case(status))
        {
            Some(e) => e.1 += 1,
            None => self.counts.push((status, 1)),
        }
    }

    fn total(&self) -> usize {
        self.counts.iter().map(|e| e.1).sum()
    }

    fn ok(&self) -> usize {
        self.counts.iter().filter(|e| is_ok(e.0)).map(|e| e.1).sum()
    }

    /// The statuses in the order of the figures: ok, saturated, diverged, unstable-gain, then
    /// the others in the order they came.
    fn sorted(&self) -> Vec<(&'a str, usize)> {
        let rank = |s: &str| {
            ["ok", "saturated", "diverged", "unstable-gain"]
                .iter()
                .position(|k| k.eq_ignore_ascii_case(s))
                .unwrap_or(4)
        };
        let mut out = self.counts.clone();
        out.sort_by_key(|e| rank(e.0));
        out
    }
}

/// "1 run", "12 runs".
fn runs(n: usize) -> String {
    match n {
        1 => "1 run".into(),
        n => format!("{} runs", count(n)),
    }
}

/// A count with its thousands set apart by thin spaces ("1 000 000").
fn count(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::with_capacity(digits.len() + 8);
    for (i, ch) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push('\u{2009}');
        }
        out.push(ch);
    }
    out
}

/// `k` of `n` as a percentage, 0.1 % resolution, rounded down (99.96 % is not "100 %").
fn percent(k: usize, n: usize) -> String {
    if n == 0 {
        "-".into()
    } else if k == n {
        "100 %".into()
    } else if k == 0 {
        "0 %".into()
    } else {
        let p = (1000.0 * k as f64 / n as f64).floor() / 10.0;
        if p < 0.1 {
            "< 0.1 %".into()
        } else {
            format!("{p:.1} %")
        }
    }
}
