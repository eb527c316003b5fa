//! Lines: a [`Line`] of a panel in data units, cut into its finite segments, mapped to pixels,
//! dashed (lengths measured along the line), decimated by pixel column (at most four points per
//! column, which keeps the envelope of a chattering signal) and stroked.

use plotters::prelude::*;

use super::axis::clamp_value;
use super::render::{Area, Chart, DResult};
use super::style::LineStyle;

/// A line of a panel: points in data units (NaN coordinates break the line).
pub(crate) struct Line {
    pub(crate) points: Vec<(f64, f64)>,
    pub(crate) style: LineStyle,
}

/// The finite runs of a line (a NaN or infinite point breaks it), clamped to the plotted
/// magnitudes.
pub(crate) fn segments(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    for &(x, y) in points {
        if x.is_finite() && y.is_finite() {
            current.push((clamp_value(x), clamp_value(y)));
        } else if !current.is_empty() {
            out.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        out.push(current);
    }
    out
}

/// Decimation in pixels: consecutive duplicates dropped and, with `columns` (time series), the
/// points of one pixel column reduced to the first, the lowest, the highest and the last, in
/// their order. What is drawn is unchanged (the envelope of a chattering signal is kept), with
/// at most four points per column.
pub(crate) fn compress(px: &[(i32, i32)], columns: bool) -> Vec<(i32, i32)> {
    let mut out: Vec<(i32, i32)> = Vec::with_capacity(px.len().min(8192));
    let mut i = 0;
    while i < px.len() {
        let mut j = i;
        if columns {
            while j + 1 < px.len() && px[j + 1].0 == px[i].0 {
                j += 1;
            }
        }
        let run = &px[i..=j];
        let (mut lo, mut hi) = (0, 0);
        for (k, p) in run.iter().enumerate() {
            if p.1 < run[lo].1 {
                lo = k;
            }
            if p.1 > run[hi].1 {
                hi = k;
            }
        }
        let (first, second) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        for k in [0, first, second, run.len() - 1] {
            if out.last() != Some(&run[k]) {
                out.push(run[k]);
            }
        }
        i = j + 1;
    }
    out
}

/// Dash length and gap of the dashed lines, px.
pub(crate) const DASH: (f64, f64) = (10.0, 8.0);

/// A polyline (pixel coordinates, not rounded) cut into dashes `on` px long separated by
/// `off` px gaps, measured along the line.
pub(crate) fn dashes(px: &[(f64, f64)], (on, off): (f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut current: Vec<(f64, f64)> = px.first().copied().into_iter().collect();
    let mut solid = true;
    // Length left in the current dash or gap.
    let mut left = on;
    for w in px.windows(2) {
        let (a, b) = (w[0], w[1]);
        let d = (b.0 - a.0).hypot(b.1 - a.1);
        let mut s = 0.0;
        while d - s > left {
            s += left;
            let f = s / d;
            current.push((a.0 + (b.0 - a.0) * f, a.1 + (b.1 - a.1) * f));
            if solid {
                out.push(std::mem::take(&mut current));
                left = off;
            } else {
                // `current` now holds the first point of the next dash.
                left = on;
            }
            solid = !solid;
        }
        left -= d - s;
        if solid {
            current.push(b);
        }
    }
    if solid && current.len() > 1 {
        out.push(current);
    }
    out
}

/// Round pixel coordinates (kept well inside `i32`).
pub(crate) fn round_px(px: &[(f64, f64)]) -> Vec<(i32, i32)> {
    let r = |v: f64| v.clamp(-1e6, 1e6).round() as i32;
    px.iter().map(|p| (r(p.0), r(p.1))).collect()
}

/// Draw a pixel polyline (coordinates of `area`) `width` px wide. Wide lines are drawn as
/// shifted copies of a 1 px line: plotters fills wide paths as one polygon, which goes wrong on
/// zigzags (a chattering voltage) and on sharp turns.
pub(crate) fn stroke(area: &Area<'_>, px: &[(i32, i32)], style: LineStyle) -> DResult<()> {
    match px.len() {
        0 => return Ok(()),
        1 => {
            let r = style.width.max(2);
            return area.draw(&Circle::new(px[0], r, style.color.filled()));
        }
        _ => {}
    }
    let offsets: &[(i32, i32)] = match style.width {
        0 | 1 => &[(0, 0)],
        2 => &[(0, 0), (1, 0), (0, 1)],
        _ => &[(0, 0), (1, 0), (0, 1), (-1, 0), (0, -1)],
    };
    for &(dx, dy) in offsets {
        let shifted = px.iter().map(|p| (p.0 + dx, p.1 + dy)).collect::<Vec<_>>();
        area.draw(&PathElement::new(shifted, style.color.stroke_width(1)))?;
    }
    Ok(())
}

/// Draw a polyline (pixel coordinates of `area`, not rounded), dashed or solid; `columns`
/// decimates it by pixel column (time series).
pub(crate) fn stroke_styled(
    area: &Area<'_>,
    px: &[(f64, f64)],
    style: LineStyle,
    columns: bool,
) -> DResult<()> {
    if style.dashed && px.len() > 1 {
        for dash in dashes(px, DASH) {
            let dash = compress(&round_px(&dash), columns);
            // A dash shorter than a pixel (the end of a line) would be drawn as a dot.
            if dash.len() > 1 {
                stroke(area, &dash, style)?;
            }
        }
        Ok(())
    } else {
        stroke(area, &compress(&round_px(px), columns), style)
    }
}

/// Draw the lines of a panel, in order, into a built chart; `time_series` decimates by pixel
/// column.
pub(crate) fn draw_lines(chart: &Chart<'_>, lines: &[Line], time_series: bool) -> DResult<()> {
    let area = chart.plotting_area().strip_coord_spec();
    let base = area.get_base_pixel();
    // The chart's mapping, in floating point (plotters rounds every point to a pixel, which
    // would break the dash lengths of dense lines).
    let (xr, yr) = (chart.x_range(), chart.y_range());
    let c0 = chart.backend_coord(&(xr.start, yr.start));
    let c1 = chart.backend_coord(&(xr.end, yr.end));
    let sx = f64::from(c1.0 - c0.0) / (xr.end - xr.start);
    let sy = f64::from(c1.1 - c0.1) / (yr.end - yr.start);
    let to_px = |p: &(f64, f64)| {
        (
            f64::from(c0.0 - base.0) + (p.0 - xr.start) * sx,
            f64::from(c0.1 - base.1) + (p.1 - yr.start) * sy,
        )
    };
    for line in lines {
        for seg in segments(&line.points) {
            let px = seg.iter().map(to_px).collect::<Vec<_>>();
            stroke_styled(&area, &px, line.style, time_series)?;
        }
    }
    Ok(())
}

/// Whether the panel has any finite point to draw.
pub(crate) fn has_data(lines: &[Line]) -> bool {
    lines
        .iter()
        .any(|l| l.points.iter().any(|p| p.0.is_finite() && p.1.is_finite()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn column_decimation_keeps_the_envelope() {
        // 40 points per pixel column, alternating between two rows.
        let px: Vec<_> = (0..4000)
            .map(|k| (k / 40, if k % 2 == 0 { 10 } else { 50 }))
            .collect();
        let c = compress(&px, true);
        assert!(c.len() <= 4 * 100);
        for x in 0..100 {
            assert!(c.contains(&(x, 10)) && c.contains(&(x, 50)));
        }
        assert_eq!(c.first(), px.first());
        assert_eq!(c.last(), px.last());
        // Paths only lose their repeated points.
        let path = [(0, 0), (0, 0), (1, 1), (0, 1), (0, 1)];
        assert_eq!(compress(&path, false), vec![(0, 0), (1, 1), (0, 1)]);
    }

    #[test]
    fn dashes_alternate() {
        let d = dashes(&[(0.0, 0.0), (100.0, 0.0)], (10.0, 8.0));
        assert_eq!(d.len(), 6);
        assert_eq!(round_px(&d[0]), vec![(0, 0), (10, 0)]);
        assert_eq!(round_px(&d[1]), vec![(18, 0), (28, 0)]);
        assert_eq!(round_px(&d[5]), vec![(90, 0), (100, 0)]);
        // Dense points: the lengths are measured along the line, not per point.
        let dense: Vec<_> = (0..=1000).map(|k| (k as f64 * 0.1, 0.0)).collect();
        let d = dashes(&dense, (10.0, 8.0));
        assert_eq!(d.len(), 6);
        assert!((d[1][0].0 - 18.0).abs() < 1e-9);
    }
}
