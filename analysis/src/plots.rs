//! Figures of a run, like the paper's: desired vs actual joint positions, tracking errors,
//! control voltages, the wrist-centre path of the Cartesian (butterfly) reference and its
//! error, side-by-side comparisons of two runs (e.g. ANSMC vs SMC) of one scenario, and the
//! comparison of two per-joint series tick by tick (a replay's commands vs the recorded ones,
//! [`plot_comparison`]), and the figures of a sweep of many runs: a metric over one varied key
//! ([`plot_sweep_axis`]) and where in the plane of two keys the runs succeed
//! ([`plot_success_map`]).
//!
//! Everything is drawn with `plotters` into PNG files. The font (DejaVu Sans) is embedded in the
//! binary and registered with plotters' `ab_glyph` support, so no system font is needed.
//!
//! The plots are robust to degenerate data: no tick at all or a single one (an empty figure
//! saying "no data" is written), constant signals (the y range is padded), NaN values (skipped,
//! the line is broken there) and huge values (ranges are clamped to stay finite). The figures
//! are drawn from a [`PlotEnvelope`] (fixed size, built tick by tick or from a record): at most
//! [`crate::online::ENVELOPE_BUCKETS`] buckets of first/min/max/last per series, and decimated
//! again for drawing (min/max per pixel column), which keeps the envelope of a chattering
//! signal. The axes are those of the full data (the envelope's bounds are exact).
//!
//! This module is the figures' public face: each family of figures has its module in
//! `crate::figures` (a run, two runs, two per-joint series, a sweep), drawn with the generic
//! kit of `crate::draw` (fonts, line styles, axes, legends, panels, the PNG plumbing).
//!
//! [`PlotEnvelope`]: crate::online::PlotEnvelope

pub use crate::draw::render::PlotError;
pub use crate::figures::compare_runs::{compare_figures, plot_compare, plot_compare_envelopes};
pub use crate::figures::compare_series::{
    plot_comparison, plot_comparison_paired, plot_comparison_streams, JointSeries,
};
pub use crate::figures::run::{envelope_figures, plot_envelope, plot_run};
pub use crate::figures::sweep::{plot_success_map, plot_sweep_axis, SweepPoint};
pub use crate::figures::Figures;
