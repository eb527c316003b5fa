//! Axes: data bounds and ranges (clamped to finite magnitudes, padded when of zero width), tick
//! labels with as many decimals as their step needs, short numbers, and the mesh (labels and
//! grid) of a chart.

use plotters::coord::ranged1d::Ranged;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::font::{AXIS_DESC_FONT, FONT, TICK_FONT};
use super::render::{Area, Chart, DResult};
use super::style::GRID_BOLD;

/// Largest magnitude plotted; beyond it values are clamped (keeps every range finite).
pub(crate) const MAX_ABS: f64 = 1e150;

/// Relative margin added on each side of a data range.
pub(crate) const MARGIN: f64 = 0.05;

/// `(min, max)` of some data, `None` when there is none.
pub(crate) type Bounds = Option<(f64, f64)>;

/// Clamp a value into the plotted range of magnitudes (NaN stays NaN).
pub(crate) fn clamp_value(v: f64) -> f64 {
    if v.is_nan() {
        v
    } else {
        v.clamp(-MAX_ABS, MAX_ABS)
    }
}

/// `(min, max)` of the finite values, `None` if there is none.
pub(crate) fn finite_bounds(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .map(clamp_value)
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// `bounds` extended to `v`.
pub(crate) fn union_bounds(bounds: Bounds, v: Option<f64>) -> Bounds {
    match (bounds, v) {
        (Some((lo, hi)), Some(v)) => Some((lo.min(v), hi.max(v))),
        (None, Some(v)) => Some((v, v)),
        (b, None) => b,
    }
}

/// An axis range from data bounds: a margin on each side, padded if of zero width, finite.
pub(crate) fn padded_range(bounds: Option<(f64, f64)>) -> (f64, f64) {
    let Some((lo, hi)) = bounds else {
        return (-1.0, 1.0);
    };
    let width = hi - lo;
    let scale = lo.abs().max(hi.abs());
    let (lo, hi) = if width > scale * 1e-9 && width > f64::MIN_POSITIVE {
        (lo - MARGIN * width, hi + MARGIN * width)
    } else {
        // Constant (or numerically constant) signal.
        let pad = if scale > 0.0 { scale * MARGIN } else { 1.0 };
        (lo - pad, hi + pad)
    };
    (lo.max(-2.0 * MAX_ABS), hi.min(2.0 * MAX_ABS))
}

/// Label of an axis tick: as many decimals as the tick step needs, scientific notation for very
/// large or very small magnitudes.
pub(crate) fn tick_label(v: f64, range: (f64, f64), n_labels: usize) -> String {
    let span = range.1 - range.0;
    // A tick a rounding error away from zero is zero (not "-1e-20").
    let v = if v.abs() <= span.abs() * 1e-9 { 0.0 } else { v };
    let mag = range.0.abs().max(range.1.abs());
    let scientific = mag >= 1e6 || (mag > 0.0 && mag < 1e-3);
    let format = |x: f64, d: usize| {
        if scientific {
            format!("{x:.d$e}")
        } else {
            format!("{x:.d$}")
        }
    };
    // As many digits as the tick values plotters will label need (the same for all of them).
    let needed = |x: f64| {
        (0..12usize)
            .find(|&d| {
                format(x, d)
                    .parse::<f64>()
                    .is_ok_and(|y| (y - x).abs() <= span.abs() * 1e-6)
            })
            .unwrap_or(12)
    };
    let digits = RangedCoordf64::from(range.0..range.1)
        .key_points(n_labels)
        .into_iter()
        .chain(std::iter::once(v))
        .map(|x| if x.abs() <= span.abs() * 1e-9 { 0.0 } else { x })
        .map(needed)
        .max()
        .unwrap_or(0);
    if v == 0.0 && scientific {
        return "0".into();
    }
    let s = format(v, digits);
    // No "-0".
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

/// A short number: 4 significant digits without trailing zeros, scientific notation for very
/// large or small magnitudes.
pub(crate) fn short_number(v: f64) -> String {
    let a = v.abs();
    let trim = |s: String| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if a == 0.0 {
        "0".into()
    } else if (1e-3..1e5).contains(&a) {
        let decimals = (3 - a.log10().floor() as i32).max(0) as usize;
        trim(format!("{v:.decimals$}"))
    } else {
        let s = format!("{v:.3e}");
        match s.split_once('e') {
            Some((m, e)) => format!("{}e{e}", trim(m.to_string())),
            None => s,
        }
    }
}

/// A number in scientific notation, 4 significant digits without trailing zeros ("2e-5",
/// "2.5e-4").
pub(crate) fn sci_number(v: f64) -> String {
    let s = format!("{v:.3e}");
    match s.split_once('e') {
        Some((m, e)) => {
            let m = if m.contains('.') {
                m.trim_end_matches('0').trim_end_matches('.')
            } else {
                m
            };
            format!("{m}e{e}")
        }
        None => s,
    }
}

/// Number of tick labels asked for on the time axis and on the y axis of time panels.
pub(crate) const T_LABELS: usize = 8;
pub(crate) const Y_LABELS: usize = 6;

/// Width of the y label area fitting the tick labels of `range` and the axis description, px.
pub(crate) fn y_label_area(area: &Area<'_>, range: (f64, f64), n_labels: usize) -> DResult<u32> {
    let style = TextStyle::from((FONT, TICK_FONT).into_font());
    let mut widest = 0;
    for v in RangedCoordf64::from(range.0..range.1).key_points(n_labels) {
        let label = tick_label(v, range, n_labels);
        widest = widest.max(area.estimate_text_size(&label, &style)?.0);
    }
    // Tick marks, gaps and the (rotated) axis description.
    Ok((widest + 20 + AXIS_DESC_FONT + 24).max(90))
}

/// Axis labels and grid of a chart.
pub(crate) fn mesh(
    chart: &mut Chart<'_>,
    x_desc: &str,
    y_desc: &str,
    x_range: (f64, f64),
    y_range: (f64, f64),
    n_labels: (usize, usize),
) -> DResult<()> {
    let fx = move |v: &f64| tick_label(*v, x_range, n_labels.0);
    let fy = move |v: &f64| tick_label(*v, y_range, n_labels.1);
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_labels(n_labels.0)
        .y_labels(n_labels.1)
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .axis_desc_style((FONT, AXIS_DESC_FONT))
        .label_style((FONT, TICK_FONT))
        .bold_line_style(GRID_BOLD)
        .light_line_style(TRANSPARENT)
        .axis_style(BLACK.stroke_width(1))
        .draw()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_are_tidy() {
        assert_eq!(tick_label(0.30000000000000004, (0.0, 1.0), 6), "0.3");
        assert_eq!(tick_label(-0.0, (-1.0, 1.0), 6), "0.0");
        assert_eq!(tick_label(-0.0, (-1.0, 1.0), 3), "0");
        assert_eq!(tick_label(2.0, (0.0, 12.0), 8), "2");
        assert_eq!(tick_label(0.1, (-0.0137, 0.289), 6), "0.10");
        assert_eq!(tick_label(0.05, (-0.0137, 0.289), 6), "0.05");
        assert_eq!(tick_label(2e7, (0.0, 1e8), 6), "2e7");
        assert_eq!(tick_label(2.5e7, (0.0, 1e8), 12), "2.5e7");
        assert_eq!(tick_label(0.0, (-1e150, 1e150), 6), "0");
        assert_eq!(tick_label(1e6 + 0.5, (1e6, 1e6 + 1.0), 3), "1.0000005e6");
        // Rounding noise around zero on a small symmetric axis is zero.
        assert_eq!(tick_label(-1e-20, (-2e-4, 2e-4), 5), "0");
    }
}
