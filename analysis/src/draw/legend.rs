//! The headers of the figures: the title and a legend of line samples ([`header`]), or rows of
//! keys with line, marker or box samples, wrapped when wider than the figure
//! ([`sweep_header`]).

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::font::{FONT, LEGEND_FONT, TITLE_FONT};
use super::line::{stroke, stroke_styled};
use super::marks::{draw_marker, Marker};
use super::render::{Area, DResult};
use super::style::LineStyle;

/// Height of the header (title and legend), px.
pub(crate) const HEADER_H: u32 = 100;

/// Legend entries at least this wide are drawn as a box (a shaded region), px.
pub(crate) const BOX_W: u32 = 12;

/// An entry of a figure's legend.
pub(crate) struct LegendEntry {
    pub(crate) label: String,
    pub(crate) style: LineStyle,
}

/// Split off the header, draw the title and the legend in it, return the rest.
pub(crate) fn header<'a>(
    root: &Area<'a>,
    title: &str,
    legend: &[LegendEntry],
) -> DResult<Area<'a>> {
    let (head, body) = root.split_vertically(HEADER_H);
    let (w, _) = head.dim_in_pixel();
    let title_style = TextStyle::from((FONT, TITLE_FONT).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Center, VPos::Top));
    head.draw_text(title, &title_style, (w as i32 / 2, 14))?;

    let text = TextStyle::from((FONT, LEGEND_FONT).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    let sample = 56;
    let gap = 12;
    let sep = 48;
    let mut widths = Vec::with_capacity(legend.len());
    for e in legend {
        widths.push(head.estimate_text_size(&e.label, &text)?.0 as i32);
    }
    let total: i32 =
        widths.iter().map(|tw| sample + gap + tw).sum::<i32>() + sep * (legend.len() as i32 - 1);
    let mut x = (w as i32 - total).max(0) / 2;
    let y = 70;
    for (e, tw) in legend.iter().zip(widths) {
        let style = LineStyle {
            width: e.style.width + 1,
            ..e.style
        };
        let pts = [
            (f64::from(x), f64::from(y)),
            (f64::from(x + sample), f64::from(y)),
        ];
        if e.style.width >= BOX_W {
            let r = (e.style.width / 2) as i32;
            head.draw(&Rectangle::new(
                [(x, y - r), (x + sample, y + r)],
                e.style.color.filled(),
            ))?;
        } else {
            stroke_styled(&head, &pts, style, false)?;
        }
        head.draw_text(&e.label, &text, (x + sample + gap, y))?;
        x += sample + gap + tw + sep;
    }
    Ok(body)
}

/// The sample drawn before a label of a sweep figure's legend.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Sample {
    Marker(Marker, RGBAColor),
    Line(LineStyle),
    /// A box with a median line.
    Quartiles(RGBColor),
    /// None: the label only.
    Text,
}

/// An entry of a sweep figure's legend.
pub(crate) struct Key {
    pub(crate) sample: Sample,
    pub(crate) label: String,
}

/// Top of the legend rows in a sweep figure's header, and the height of a row, px.
pub(crate) const KEY_TOP: u32 = 56;
pub(crate) const KEY_ROW_H: u32 = 34;

/// Split off the header of a sweep figure, draw its title and legend in it (each row centred,
/// wrapped if it is wider than the figure), return the rest.
pub(crate) fn sweep_header<'a>(
    root: &Area<'a>,
    title: &str,
    rows: &[Vec<Key>],
) -> DResult<Area<'a>> {
    let (w, _) = root.dim_in_pixel();
    let text = TextStyle::from((FONT, LEGEND_FONT).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    let (sample_w, gap, sep) = (36, 10, 44);
    let room = w as i32 - 40;
    let mut lines: Vec<Vec<(&Key, i32)>> = Vec::new();
    for row in rows {
        let mut line: Vec<(&Key, i32)> = Vec::new();
        let mut used = 0;
        for key in row {
            let tw = root.estimate_text_size(&key.label, &text)?.0 as i32;
            let kw = match key.sample {
                Sample::Text => tw,
                _ => sample_w + gap + tw,
            };
            if !line.is_empty() && used + sep + kw > room {
                lines.push(std::mem::take(&mut line));
            }
            used = if line.is_empty() { kw } else { used + sep + kw };
            line.push((key, kw));
        }
        if !line.is_empty() {
            lines.push(line);
        }
    }
    let head_h = KEY_TOP + KEY_ROW_H * lines.len() as u32 + 8;
    let (head, body) = root.split_vertically(head_h);
    let title_style = TextStyle::from((FONT, TITLE_FONT).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Center, VPos::Top));
    head.draw_text(title, &title_style, (w as i32 / 2, 14))?;
    for (r, line) in lines.iter().enumerate() {
        let total = line.iter().map(|(_, kw)| kw).sum::<i32>() + sep * (line.len() as i32 - 1);
        let mut x = (w as i32 - total).max(0) / 2;
        let y = (KEY_TOP + KEY_ROW_H * r as u32 + KEY_ROW_H / 2) as i32;
        for (key, kw) in line {
            let label_x = match key.sample {
                Sample::Text => x,
                sample => {
                    draw_sample(&head, sample, (x, y), sample_w)?;
                    x + sample_w + gap
                }
            };
            head.draw_text(&key.label, &text, (label_x, y))?;
            x += kw + sep;
        }
    }
    Ok(body)
}

/// Draw a legend sample `w` px wide from `(x, y)` (its left middle).
pub(crate) fn draw_sample(
    area: &Area<'_>,
    sample: Sample,
    (x, y): (i32, i32),
    w: i32,
) -> DResult<()> {
    match sample {
        Sample::Marker(m, c) => draw_marker(area, (x + w / 2, y), m, c, 6),
        Sample::Line(style) => stroke_styled(
            area,
            &[
                (f64::from(x), f64::from(y)),
                (f64::from(x + w), f64::from(y)),
            ],
            LineStyle {
                width: style.width + 1,
                ..style
            },
            false,
        ),
        Sample::Quartiles(c) => {
            area.draw(&Rectangle::new(
                [(x + 8, y - 11), (x + w - 8, y + 11)],
                c.stroke_width(2),
            ))?;
            stroke(
                area,
                &[(x + 8, y + 2), (x + w - 8, y + 2)],
                LineStyle {
                    color: c.to_rgba(),
                    width: 3,
                    dashed: false,
                },
            )
        }
        Sample::Text => Ok(()),
    }
}
