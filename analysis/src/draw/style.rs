//! Colours and line styles: how a line is drawn ([`LineStyle`]); the named styles of each family
//! of figures are defined beside those figures.

use plotters::prelude::*;

/// Width of a line, px.
pub(crate) const LINE_W: u32 = 2;

pub(crate) const BLUE_C: RGBColor = RGBColor(31, 101, 180);
pub(crate) const RED_C: RGBColor = RGBColor(214, 39, 40);
pub(crate) const GRID_BOLD: RGBColor = RGBColor(200, 200, 200);

/// The zero line of a difference strip.
pub(crate) const GRID_ZERO: RGBColor = RGBColor(130, 130, 130);

/// Light grid lines (the minor decades of a log axis).
pub(crate) const GRID_LIGHT: RGBColor = RGBColor(232, 232, 232);

/// `c` drawn with opacity `alpha` over white.
pub(crate) fn over_white(c: RGBColor, alpha: f64) -> RGBAColor {
    let mix = |v: u8| (f64::from(v) * alpha + 255.0 * (1.0 - alpha)).round() as u8;
    RGBAColor(mix(c.0), mix(c.1), mix(c.2), 1.0)
}

/// How one line is drawn.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LineStyle {
    pub(crate) color: RGBAColor,
    pub(crate) width: u32,
    pub(crate) dashed: bool,
}
