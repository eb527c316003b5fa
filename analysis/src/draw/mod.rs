//! The drawing kit of the figures: plotting helpers on top of `plotters` that know nothing of
//! the robot, of a run or of a sweep; only of drawing areas, lines, axes, legends and PNG
//! files. The figures themselves are in `crate::figures`.
//!
//! - [`render`]: the error type ([`render::PlotError`]), the check of the output directory and
//!   the rendering of one figure into a PNG file;
//! - [`font`]: the embedded font (DejaVu Sans) and the font sizes;
//! - [`style`]: the colours and the line styles;
//! - [`line`](mod@line): lines in pixels: finite segments, dashes, decimation by pixel column, strokes;
//! - [`axis`]: ranges, bounds, tick labels, short numbers, meshes;
//! - [`legend`]: the headers of the figures (title and legend);
//! - [`panel`]: panels and the usual layouts (a grid of time panels, one time panel, an x-y
//!   path), "no data";
//! - [`marks`]: markers, text boxes and the outlines a label must not hide.

pub(crate) mod axis;
pub(crate) mod font;
pub(crate) mod legend;
pub(crate) mod line;
pub(crate) mod marks;
pub(crate) mod panel;
pub(crate) mod render;
pub(crate) mod style;
