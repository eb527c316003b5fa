//! Marks drawn over a chart: the markers of runs (dot, cross, triangles), text on a translucent
//! box, and the points along lines that such a label should not hide.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::font::{FONT, TICK_FONT};
use super::render::{Area, DResult};

/// How the runs of a sweep figure are marked.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Marker {
    /// An ok run (or any run of a success map): a dot.
    Dot,
    /// A failed run: a cross.
    Cross,
    /// A run pinned at the top edge: a triangle pointing up.
    Up,
    /// A run pinned at the bottom edge: a triangle pointing down.
    Down,
}

/// Draw a marker of half-width `r` px centred at `(x, y)` (pixels of `area`).
pub(crate) fn draw_marker(
    area: &Area<'_>,
    (x, y): (i32, i32),
    marker: Marker,
    color: RGBAColor,
    r: i32,
) -> DResult<()> {
    match marker {
        Marker::Dot => area.draw(&Circle::new((x, y), r.max(1) as u32, color.filled())),
        Marker::Cross => {
            for (dx, dy) in [(0, 0), (1, 0), (0, 1)] {
                for (a, b) in [((-r, -r), (r, r)), ((-r, r), (r, -r))] {
                    area.draw(&PathElement::new(
                        vec![(x + a.0 + dx, y + a.1 + dy), (x + b.0 + dx, y + b.1 + dy)],
                        color.stroke_width(1),
                    ))?;
                }
            }
            Ok(())
        }
        Marker::Up => area.draw(&Polygon::new(
            vec![(x, y - r), (x - r, y + r - 1), (x + r, y + r - 1)],
            color.filled(),
        )),
        Marker::Down => area.draw(&Polygon::new(
            vec![(x, y + r), (x - r, y - r + 1), (x + r, y - r + 1)],
            color.filled(),
        )),
    }
}

/// Points every few pixels along two polylines (pixels): where a label would hide them.
pub(crate) fn outline_points(a: &[(f64, f64)], b: &[(f64, f64)]) -> Vec<(i32, i32)> {
    let mut out = Vec::new();
    for line in [a, b] {
        for w in line.windows(2) {
            let d = (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1);
            let n = (d / 6.0).ceil().clamp(1.0, 1e4) as usize;
            out.extend((0..=n).map(|k| {
                let f = k as f64 / n as f64;
                let p = (
                    w[0].0 + (w[1].0 - w[0].0) * f,
                    w[0].1 + (w[1].1 - w[0].1) * f,
                );
                (
                    p.0.clamp(-1e6, 1e6).round() as i32,
                    p.1.clamp(-1e6, 1e6).round() as i32,
                )
            }));
        }
    }
    out
}

/// The style of the text of [`text_box`].
pub(crate) fn text_box_style() -> TextStyle<'static> {
    TextStyle::from((FONT, TICK_FONT).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Top))
}

/// Text on a translucent white box (readable over markers) whose top left corner is `at`.
pub(crate) fn text_box(area: &Area<'_>, text: &str, at: (i32, i32)) -> DResult<()> {
    let style = text_box_style();
    let (tw, th) = area.estimate_text_size(text, &style)?;
    area.draw(&Rectangle::new(
        [at, (at.0 + tw as i32 + 8, at.1 + th as i32 + 4)],
        WHITE.mix(0.85).filled(),
    ))?;
    area.draw_text(text, &style, (at.0 + 4, at.1 + 2))
}
