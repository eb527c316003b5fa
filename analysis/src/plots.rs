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

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{register_font, FontStyle};
use puma_messages::ControllerKind;
use puma_model::{Puma560, N_JOINTS};

use crate::online::{PlotEnvelope, Series, XyPath};
use puma_record::record::RunRecord;

/// Why a figure could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The output directory cannot be used, or a figure's file could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The directory or file concerned.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// Drawing or encoding the figure failed (this includes failing to save the PNG file).
    #[error("cannot draw {path}: {message}")]
    Draw {
        /// The figure file being written.
        path: PathBuf,
        /// What plotters reported.
        message: String,
    },
    /// The embedded font could not be loaded.
    #[error("the embedded plot font could not be loaded (while writing {path})")]
    Font {
        /// The figure file being written.
        path: PathBuf,
    },
}

/// The embedded font, registered as plotters' "sans-serif".
const FONT_BYTES: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/DejaVuSans.ttf"
));
/// Family name the font is registered under.
const FONT: &str = "sans-serif";

/// Register the embedded font once; `false` if it could not be parsed.
fn font_ready() -> bool {
    static READY: OnceLock<bool> = OnceLock::new();
    *READY.get_or_init(|| register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok())
}

// ---------------------------------------------------------------------------------------------
// Look.

/// Size of the six-panel figures, px.
const GRID_SIZE: (u32, u32) = (1600, 1200);
/// Size of the single-panel time figures, px.
const WIDE_SIZE: (u32, u32) = (1600, 700);
/// Size of the x-y path figures, px.
const PATH_SIZE: (u32, u32) = (1400, 1200);
/// Height of the header (title and legend), px.
const HEADER_H: u32 = 100;
const TITLE_FONT: u32 = 28;
const LEGEND_FONT: u32 = 22;
const PANEL_TITLE_FONT: u32 = 24;
const AXIS_DESC_FONT: u32 = 20;
const TICK_FONT: u32 = 18;
const LINE_W: u32 = 2;
/// Largest magnitude plotted; beyond it values are clamped (keeps every range finite).
const MAX_ABS: f64 = 1e150;
/// Relative margin added on each side of a data range.
const MARGIN: f64 = 0.05;

const BLUE_C: RGBColor = RGBColor(31, 101, 180);
const RED_C: RGBColor = RGBColor(214, 39, 40);
const GRID_BOLD: RGBColor = RGBColor(200, 200, 200);
/// The zero line of a difference strip.
const GRID_ZERO: RGBColor = RGBColor(130, 130, 130);

/// `c` drawn with opacity `alpha` over white.
fn over_white(c: RGBColor, alpha: f64) -> RGBAColor {
    let mix = |v: u8| (f64::from(v) * alpha + 255.0 * (1.0 - alpha)).round() as u8;
    RGBAColor(mix(c.0), mix(c.1), mix(c.2), 1.0)
}

/// How one line is drawn.
#[derive(Debug, Clone, Copy)]
struct LineStyle {
    color: RGBAColor,
    width: u32,
    dashed: bool,
}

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

/// A line of a panel: points in data units (NaN coordinates break the line).
struct Line {
    points: Vec<(f64, f64)>,
    style: LineStyle,
}

/// One panel of a figure.
struct Panel {
    /// Panel title (`None` for single-panel figures, whose header says it all).
    title: Option<String>,
    x_desc: String,
    y_desc: String,
    /// Drawn in order (the last one is on top).
    lines: Vec<Line>,
}

/// An entry of a figure's legend.
struct LegendEntry {
    label: String,
    style: LineStyle,
}

// ---------------------------------------------------------------------------------------------
// Public API.

/// Plots of one run, like the paper's figures. Writes into `dir` (which must exist) and returns
/// the paths written:
/// - `joints.png`: desired (black dashed) vs actual (blue) joint positions q_d, q (rad) over
///   time (s), one panel per joint (3 rows x 2 columns);
/// - `errors.png`: tracking error e = q_d - q per joint over time, in mrad when it is small;
/// - `voltages.png`: the voltage applied to each motor over time (V);
/// - `butterfly.png` (Cartesian runs only): the wrist-centre path in the x-y plane, desired vs
///   actual, mm, equal aspect ratio;
/// - `cartesian_error.png` (Cartesian runs only): the wrist-centre distance |x_d - x| (mm) over
///   time.
///
/// A record with no tick (or one) gives figures that say "no data" rather than an error. The
/// figures are drawn from the record's [`PlotEnvelope`] ([`plot_envelope`]).
pub fn plot_run(record: &RunRecord, dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    check_dir(dir)?;
    plot_envelope(&PlotEnvelope::of_record(record, Puma560::plant()), dir)
}

/// The figures of [`plot_run`] from the envelope of a run (built tick by tick during the run,
/// in fixed memory): the same files, titles and axes. Each time series is drawn through the
/// first, lowest, highest and last value of every bucket, which is a band between min and max
/// where the signal is dense (chattering) and a line where it is smooth.
pub fn plot_envelope(env: &PlotEnvelope, dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    check_dir(dir)?;
    envelope_figures(env, dir).into_result()
}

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

/// The figures of [`plot_envelope`], each tried even if another one failed.
pub fn envelope_figures(env: &PlotEnvelope, dir: &Path) -> Figures {
    if let Err(e) = check_dir(dir) {
        return Figures {
            written: Vec::new(),
            failed: vec![e],
        };
    }
    let meta = env.meta();
    let who = format!("{} · {}", meta.scenario, controller_label(meta.controller));
    let t_range = time_range(&[env]);
    let mut figures = Figures::default();

    // Joint positions.
    let path = dir.join("joints.png");
    let panels = (0..N_JOINTS)
        .map(|j| Panel {
            title: Some(format!("joint {}", j + 1)),
            x_desc: "t (s)".into(),
            y_desc: "q (rad)".into(),
            lines: vec![
                Line {
                    points: env.points(Series::Q(j)),
                    style: LineStyle::actual(),
                },
                Line {
                    points: env.points(Series::DesiredQ(j)),
                    style: LineStyle::desired(),
                },
            ],
        })
        .collect::<Vec<_>>();
    let legend = [
        LegendEntry {
            label: "desired q_d".into(),
            style: LineStyle::desired(),
        },
        LegendEntry {
            label: "actual q".into(),
            style: LineStyle::actual(),
        },
    ];
    let r = grid_figure(
        &path,
        &format!("{who} · desired vs actual joint positions"),
        &legend,
        &panels,
        t_range,
    );
    figures.keep(path, r);

    // Tracking errors.
    let path = dir.join("errors.png");
    let (scale, unit) = error_unit(&[env]);
    let panels = (0..N_JOINTS)
        .map(|j| Panel {
            title: Some(format!("joint {}", j + 1)),
            x_desc: "t (s)".into(),
            y_desc: format!("e ({unit})"),
            lines: vec![Line {
                points: scaled(&env.points(Series::Error(j)), scale),
                style: LineStyle::actual(),
            }],
        })
        .collect::<Vec<_>>();
    let legend = [LegendEntry {
        label: "e = q_d - q".into(),
        style: LineStyle::actual(),
    }];
    let r = grid_figure(
        &path,
        &format!("{who} · joint tracking errors"),
        &legend,
        &panels,
        t_range,
    );
    figures.keep(path, r);

    // Voltages.
    let path = dir.join("voltages.png");
    let panels = (0..N_JOINTS)
        .map(|j| Panel {
            title: Some(format!("joint {}", j + 1)),
            x_desc: "t (s)".into(),
            y_desc: "V (V)".into(),
            lines: vec![Line {
                points: env.points(Series::Voltage(j)),
                style: LineStyle::actual(),
            }],
        })
        .collect::<Vec<_>>();
    let legend = [LegendEntry {
        label: "applied voltage".into(),
        style: LineStyle::actual(),
    }];
    let r = grid_figure(
        &path,
        &format!("{who} · motor voltages"),
        &legend,
        &panels,
        t_range,
    );
    figures.keep(path, r);

    if meta.cartesian {
        let path = dir.join("butterfly.png");
        let legend = [
            LegendEntry {
                label: "desired".into(),
                style: LineStyle::desired(),
            },
            LegendEntry {
                label: "actual".into(),
                style: LineStyle::actual(),
            },
        ];
        let lines = vec![
            Line {
                points: env.path_points(XyPath::Actual),
                style: LineStyle::actual(),
            },
            Line {
                points: env.path_points(XyPath::Desired),
                style: LineStyle::desired(),
            },
        ];
        let r = path_figure(
            &path,
            &format!("{who} · wrist-centre path, x-y plane"),
            &legend,
            lines,
            path_bounds(&[(env, XyPath::Actual), (env, XyPath::Desired)]),
        );
        figures.keep(path, r);

        let path = dir.join("cartesian_error.png");
        let legend = [LegendEntry {
            label: "|x_d - x|".into(),
            style: LineStyle::actual(),
        }];
        let panel = Panel {
            title: None,
            x_desc: "t (s)".into(),
            y_desc: "|x_d - x| (mm)".into(),
            lines: vec![Line {
                points: env.points(Series::CartesianError),
                style: LineStyle::actual(),
            }],
        };
        let r = single_figure(
            &path,
            &format!("{who} · wrist-centre position error"),
            &legend,
            &panel,
            t_range,
        );
        figures.keep(path, r);
    }
    figures
}

/// Side-by-side comparison of two runs of the same scenario (e.g. ANSMC vs SMC) on the same
/// axes, with a legend naming each run by its controller. Writes into `dir` (which must exist)
/// and returns the paths written:
/// - `compare-voltages.png`: both runs' applied voltages per joint (6 panels);
/// - `compare-errors.png`: both runs' tracking errors per joint (6 panels);
/// - `compare-butterfly.png` (if either run is Cartesian): the desired wrist-centre path and
///   both actual paths, x-y plane, mm, equal aspect ratio.
///
/// The ANSMC is drawn in blue on top, the SMC in semi-transparent red underneath (its voltage
/// chatters into a dense band that must not hide the ANSMC line). Two runs of the same law are
/// told apart by a suffix, the first in blue. Drawn from the records' envelopes
/// ([`plot_compare_envelopes`]).
pub fn plot_compare(a: &RunRecord, b: &RunRecord, dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    check_dir(dir)?;
    plot_compare_envelopes(
        &PlotEnvelope::of_record(a, Puma560::plant()),
        &PlotEnvelope::of_record(b, Puma560::plant()),
        dir,
    )
}

/// The figures of [`plot_compare`] from the envelopes of the two runs.
pub fn plot_compare_envelopes(
    a: &PlotEnvelope,
    b: &PlotEnvelope,
    dir: &Path,
) -> Result<Vec<PathBuf>, PlotError> {
    check_dir(dir)?;
    compare_figures(a, b, dir).into_result()
}

/// The figures of [`plot_compare_envelopes`], each tried even if another one failed.
pub fn compare_figures(a: &PlotEnvelope, b: &PlotEnvelope, dir: &Path) -> Figures {
    if let Err(e) = check_dir(dir) {
        return Figures {
            written: Vec::new(),
            failed: vec![e],
        };
    }
    let (ma, mb) = (a.meta(), b.meta());
    let runs = compare_order(a, b);
    let scenario = if ma.scenario == mb.scenario {
        ma.scenario.clone()
    } else {
        format!("{} / {}", ma.scenario, mb.scenario)
    };
    let who = format!("{scenario} · {} vs {}", runs[0].label, runs[1].label);
    let t_range = time_range(&[a, b]);
    // Drawn bottom first: the run in the "other" style, then the one in blue.
    let draw_order = [1usize, 0];
    let legend = runs
        .iter()
        .map(|r| LegendEntry {
            label: r.label.clone(),
            style: r.style,
        })
        .collect::<Vec<_>>();
    let mut figures = Figures::default();

    // Voltages.
    let path = dir.join("compare-voltages.png");
    let panels = (0..N_JOINTS)
        .map(|j| Panel {
            title: Some(format!("joint {}", j + 1)),
            x_desc: "t (s)".into(),
            y_desc: "V (V)".into(),
            lines: draw_order
                .iter()
                .map(|&i| Line {
                    points: runs[i].env.points(Series::Voltage(j)),
                    style: runs[i].style,
                })
                .collect(),
        })
        .collect::<Vec<_>>();
    let r = grid_figure(
        &path,
        &format!("{who} · motor voltages"),
        &legend,
        &panels,
        t_range,
    );
    figures.keep(path, r);

    // Tracking errors.
    let path = dir.join("compare-errors.png");
    let (scale, unit) = error_unit(&[runs[0].env, runs[1].env]);
    let panels = (0..N_JOINTS)
        .map(|j| Panel {
            title: Some(format!("joint {}", j + 1)),
            x_desc: "t (s)".into(),
            y_desc: format!("e ({unit})"),
            lines: draw_order
                .iter()
                .map(|&i| Line {
                    points: scaled(&runs[i].env.points(Series::Error(j)), scale),
                    style: runs[i].style,
                })
                .collect(),
        })
        .collect::<Vec<_>>();
    let r = grid_figure(
        &path,
        &format!("{who} · joint tracking errors e = q_d - q"),
        &legend,
        &panels,
        t_range,
    );
    figures.keep(path, r);

    if ma.cartesian || mb.cartesian {
        let path = dir.join("compare-butterfly.png");
        // The desired path of the first run that has one.
        let desired_from = if runs[0].env.has_desired_path() {
            runs[0].env
        } else {
            runs[1].env
        };
        let mut lines = draw_order
            .iter()
            .map(|&i| Line {
                points: runs[i].env.path_points(XyPath::Actual),
                style: runs[i].style,
            })
            .collect::<Vec<_>>();
        lines.push(Line {
            points: desired_from.path_points(XyPath::Desired),
            style: LineStyle::desired(),
        });
        let bounds = path_bounds(&[
            (runs[1].env, XyPath::Actual),
            (runs[0].env, XyPath::Actual),
            (desired_from, XyPath::Desired),
        ]);
        let mut legend_path = vec![LegendEntry {
            label: "desired".into(),
            style: LineStyle::desired(),
        }];
        legend_path.extend(runs.iter().map(|r| LegendEntry {
            label: r.label.clone(),
            style: r.style,
        }));
        let r = path_figure(
            &path,
            &format!("{who} · wrist-centre path, x-y plane"),
            &legend_path,
            lines,
            bounds,
        );
        figures.keep(path, r);
    }
    figures
}

// ---------------------------------------------------------------------------------------------
// Comparison of two per-joint series (e.g. recorded vs replayed voltages).

/// One series of a comparison figure: a label and, per sample, the time (s) and six values.
#[derive(Debug, Clone, Copy)]
pub struct JointSeries<'a> {
    /// Legend label (e.g. "recorded command").
    pub label: &'a str,
    /// Per sample, `(t_s, values per joint)`, in increasing time.
    pub points: &'a [(f64, [f64; N_JOINTS])],
}

/// `file` (e.g. `replay_voltages.png`) in `dir` (which must exist): six panels (joint 1..6)
/// over time, each with the `recorded` series (blue, wide) and the `replayed` series drawn over
/// it (red: its min/max envelope dashed on top, the series itself in light red underneath), so
/// that identical curves, and identical chattering bands, both stay visible. Title: `title`; y
/// axis of the joint panels: `y_desc` (e.g. "u (V)"). Returns the path written.
///
/// With `show_difference`, each joint panel has a strip below it with Δ = `replayed -
/// recorded`, in the unit of `y_desc` (read from its last parentheses), on its own auto-scaled
/// axis that always includes zero, so that a difference of 1e-12 stands out when everything
/// else is zero. The strip's caption says when Δ first differs from zero and its largest
/// magnitude, or "identical" when every difference is exactly zero. The difference is taken
/// between samples of equal time (a replay's ticks are those of the recording); samples found
/// in one series only are not compared.
///
/// Long runs are reduced in one pass and fixed memory: the time axis is cut into
/// [`crate::online::ENVELOPE_BUCKETS`] equal buckets and each series keeps, per bucket, its
/// earliest, lowest, highest and latest finite sample, which is decimated again by pixel column
/// when drawn; a chattering signal keeps its envelope and a single-tick spike its height.
/// Non-finite values (NaN, infinities: a corrupted command) are skipped: not drawn (the line is
/// broken there), left out of the axis ranges, shaded in orange where they occur and counted in
/// the panel's caption. The axes are those of the full data.
pub fn plot_comparison(
    title: &str,
    y_desc: &str,
    recorded: JointSeries<'_>,
    replayed: JointSeries<'_>,
    show_difference: bool,
    dir: &Path,
    file: &str,
) -> Result<PathBuf, PlotError> {
    check_dir(dir)?;
    let path = dir.join(file);
    let t_range = sample_time_range(&[recorded.points, replayed.points]);
    let rec = reduce_joints(recorded.points.iter().copied(), t_range);
    let rep = reduce_joints(replayed.points.iter().copied(), t_range);
    let diff = show_difference.then(|| reduce_joints(differences(&recorded, &replayed), t_range));

    let mut legend = vec![
        LegendEntry {
            label: recorded.label.to_string(),
            style: LineStyle::recorded(),
        },
        LegendEntry {
            label: replayed.label.to_string(),
            style: LineStyle::replayed(),
        },
    ];
    if show_difference {
        legend.push(LegendEntry {
            label: format!("Δ = {} − {}", replayed.label, recorded.label),
            style: LineStyle::difference(),
        });
    }
    if rec.iter().chain(&rep).any(|r| r.non_finite > 0) {
        legend.push(LegendEntry {
            label: "non-finite (skipped)".into(),
            style: LineStyle::non_finite(),
        });
    }
    let joints = (0..N_JOINTS)
        .map(|j| JointPanel {
            panel: Panel {
                title: Some(joint_caption(j, &rec[j], &rep[j])),
                x_desc: "t (s)".into(),
                y_desc: y_desc.into(),
                lines: vec![
                    Line {
                        points: rep[j].points(),
                        style: LineStyle::replayed_fill(),
                    },
                    Line {
                        points: rec[j].points(),
                        style: LineStyle::recorded(),
                    },
                    Line {
                        points: rep[j].edge_points(false),
                        style: LineStyle::replayed(),
                    },
                    Line {
                        points: rep[j].edge_points(true),
                        style: LineStyle::replayed(),
                    },
                ],
            },
            non_finite: non_finite_spans(&[&rec[j], &rep[j]]),
        })
        .collect::<Vec<_>>();
    let unit = unit_of(y_desc);
    let strips = diff.map(|diff| {
        diff.iter()
            .map(|d| DiffStrip {
                caption: diff_caption(d, unit),
                y_desc: match unit {
                    Some(u) => format!("Δ ({u})"),
                    None => "Δ".into(),
                },
                y_range: padded_range(d.bounds.map(|(lo, hi)| (lo.min(0.0), hi.max(0.0)))),
                line: Line {
                    points: d.points(),
                    style: LineStyle::difference(),
                },
                non_finite: non_finite_spans(&[d]),
            })
            .collect::<Vec<_>>()
    });
    comparison_grid(&path, title, &legend, &joints, strips.as_deref(), t_range).map(|()| path)
}

/// Legend entries at least this wide are drawn as a box (a shaded region), px.
const BOX_W: u32 = 12;
const NON_FINITE_C: RGBColor = RGBColor(255, 150, 0);

impl LineStyle {
    /// The recorded series of a comparison: wide, underneath.
    fn recorded() -> Self {
        LineStyle {
            color: BLUE_C.to_rgba(),
            width: LINE_W + 1,
            dashed: false,
        }
    }

    /// The min/max envelope of the replayed series of a comparison: dashed, narrower, on top
    /// (the recorded one shows between the dashes and on both sides of them).
    fn replayed() -> Self {
        LineStyle {
            color: RED_C.to_rgba(),
            width: LINE_W,
            dashed: true,
        }
    }

    /// The replayed series itself, under the recorded one: shows where it leaves it.
    fn replayed_fill() -> Self {
        LineStyle {
            color: over_white(RED_C, 0.45),
            width: LINE_W,
            dashed: false,
        }
    }

    /// The difference of a comparison.
    fn difference() -> Self {
        LineStyle {
            color: BLACK.to_rgba(),
            width: LINE_W,
            dashed: false,
        }
    }

    /// The shading of the times of non-finite values (a box in the legend).
    fn non_finite() -> Self {
        LineStyle {
            color: over_white(NON_FINITE_C, 0.3),
            width: BOX_W,
            dashed: false,
        }
    }
}

/// The time axis of the samples of some series: their finite times, a window around a single
/// instant, `(0, 1)` when there is none.
fn sample_time_range(series: &[&[(f64, [f64; N_JOINTS])]]) -> (f64, f64) {
    let bounds = finite_bounds(series.iter().flat_map(|s| s.iter().map(|p| p.0)));
    match bounds {
        None => (0.0, 1.0),
        Some((lo, hi)) if hi - lo > lo.abs().max(hi.abs()) * 1e-12 => (lo, hi),
        Some((lo, hi)) => {
            let pad = 1e-3f64.max(lo.abs() * 1e-9);
            (lo - pad, hi + pad)
        }
    }
}

/// `replayed - recorded` at the times found in both series (both in increasing time), per
/// joint (non-finite where either value is), computed as it is consumed.
fn differences<'a>(
    recorded: &JointSeries<'a>,
    replayed: &JointSeries<'a>,
) -> impl Iterator<Item = (f64, [f64; N_JOINTS])> + 'a {
    let (a, b) = (recorded.points, replayed.points);
    let (mut i, mut k) = (0, 0);
    std::iter::from_fn(move || {
        while i < a.len() && k < b.len() {
            let (ta, tb) = (a[i].0, b[k].0);
            if !ta.is_finite() || ta < tb {
                i += 1;
            } else if !tb.is_finite() || tb < ta {
                k += 1;
            } else {
                let d = std::array::from_fn(|j| b[k].1[j] - a[i].1[j]);
                i += 1;
                k += 1;
                return Some((ta, d));
            }
        }
        None
    })
}

/// One bucket of a [`Reduced`] series: its earliest, lowest, highest and latest finite samples
/// `(t, value)`, and the times of its earliest and latest non-finite values.
#[derive(Debug, Clone, Copy, Default)]
struct Bucket {
    finite: Option<[(f64, f64); 4]>,
    non_finite: Option<(f64, f64)>,
}

/// A time series reduced to equal buckets of a time axis, with the exact bounds and
/// statistics of its samples.
#[derive(Debug, Clone)]
struct Reduced {
    t0: f64,
    /// Buckets per second.
    per_s: f64,
    buckets: Vec<Bucket>,
    /// `(min, max)` of the finite values (clamped to the plotted magnitudes).
    bounds: Bounds,
    /// Finite samples.
    finite: usize,
    /// Samples with a non-finite time or value.
    non_finite: usize,
    /// The finite sample of largest magnitude, `(t, value)` (the earliest of equal ones).
    peak: Option<(f64, f64)>,
    /// Time of the earliest finite non-zero sample.
    first_nonzero: Option<f64>,
}

impl Reduced {
    fn new((t0, t1): (f64, f64), n: usize) -> Self {
        Reduced {
            t0,
            per_s: n as f64 / (t1 - t0),
            buckets: vec![Bucket::default(); n],
            bounds: None,
            finite: 0,
            non_finite: 0,
            peak: None,
            first_nonzero: None,
        }
    }

    fn push(&mut self, t: f64, v: f64) {
        if !t.is_finite() {
            self.non_finite += 1;
            return;
        }
        let n = self.buckets.len();
        // NaN (from huge times) goes to bucket 0; the cast saturates.
        let b = (((t - self.t0) * self.per_s).floor().max(0.0) as usize).min(n - 1);
        let bucket = &mut self.buckets[b];
        if !v.is_finite() {
            self.non_finite += 1;
            bucket.non_finite = Some(match bucket.non_finite {
                None => (t, t),
                Some((a, z)) => (a.min(t), z.max(t)),
            });
            return;
        }
        let v = clamp_value(v);
        let p = (t, v);
        self.finite += 1;
        self.bounds = Some(match self.bounds {
            None => (v, v),
            Some((lo, hi)) => (lo.min(v), hi.max(v)),
        });
        if self
            .peak
            .is_none_or(|q| v.abs() > q.1.abs() || (v.abs() == q.1.abs() && t < q.0))
        {
            self.peak = Some(p);
        }
        if v != 0.0 && self.first_nonzero.is_none_or(|f| t < f) {
            self.first_nonzero = Some(t);
        }
        bucket.finite = Some(match bucket.finite {
            None => [p; 4],
            Some([first, lo, hi, last]) => [
                if t < first.0 { p } else { first },
                if v < lo.1 { p } else { lo },
                if v > hi.1 { p } else { hi },
                if t >= last.0 { p } else { last },
            ],
        });
    }

    /// Points `(t, value)` to draw as a line, in time order: per bucket its earliest, lowest,
    /// highest and latest sample, and NaN points (breaking the line) at the times of its
    /// non-finite values.
    fn points(&self) -> Vec<(f64, f64)> {
        let mut out: Vec<(f64, f64)> = Vec::with_capacity(4 * self.buckets.len());
        let mut events: Vec<(f64, f64)> = Vec::with_capacity(6);
        for bucket in &self.buckets {
            events.clear();
            if let Some(pts) = bucket.finite {
                events.extend(pts);
            }
            if let Some((a, z)) = bucket.non_finite {
                events.extend([(a, f64::NAN), (z, f64::NAN)]);
            }
            events.sort_by(|p, q| p.0.total_cmp(&q.0));
            for &p in &events {
                let same = out
                    .last()
                    .is_some_and(|q| q.0 == p.0 && (q.1 == p.1 || (q.1.is_nan() && p.1.is_nan())));
                if !same {
                    out.push(p);
                }
            }
        }
        out
    }

    /// The upper (`true`) or the lower edge of the series, over [`EDGE_GROUPS`] groups of
    /// buckets (about a pixel column each): per group its highest (lowest) sample, and NaN
    /// points at the times of its non-finite values. Where the series is a dense band
    /// (chattering), these are its edges; where it is a line, they run along it.
    fn edge_points(&self, upper: bool) -> Vec<(f64, f64)> {
        let per_group = self.buckets.len().div_ceil(EDGE_GROUPS).max(1);
        let mut out: Vec<(f64, f64)> = Vec::with_capacity(3 * EDGE_GROUPS);
        let mut events: Vec<(f64, f64)> = Vec::with_capacity(3);
        for group in self.buckets.chunks(per_group) {
            events.clear();
            let extreme = group
                .iter()
                .filter_map(|b| b.finite.map(|p| if upper { p[2] } else { p[1] }))
                .reduce(|a, b| match (upper, b.1 > a.1, b.1 < a.1) {
                    (true, true, _) | (false, _, true) => b,
                    _ => a,
                });
            events.extend(extreme);
            let bad = group.iter().filter_map(|b| b.non_finite);
            if let Some(a) = bad.clone().map(|s| s.0).reduce(f64::min) {
                events.push((a, f64::NAN));
            }
            if let Some(z) = bad.map(|s| s.1).reduce(f64::max) {
                events.push((z, f64::NAN));
            }
            events.sort_by(|p, q| p.0.total_cmp(&q.0));
            out.extend_from_slice(&events);
        }
        out
    }
}

/// Groups of buckets over which the edges of a replayed series are taken (about one per pixel
/// column of a panel).
const EDGE_GROUPS: usize = 512;

/// Each joint of `points` reduced over `t_range`, in one pass.
fn reduce_joints(
    points: impl IntoIterator<Item = (f64, [f64; N_JOINTS])>,
    t_range: (f64, f64),
) -> Vec<Reduced> {
    let mut out = vec![Reduced::new(t_range, crate::online::ENVELOPE_BUCKETS); N_JOINTS];
    for (t, v) in points {
        for (r, x) in out.iter_mut().zip(v) {
            r.push(t, x);
        }
    }
    out
}

/// The time spans of the buckets of some series holding non-finite values, merged.
fn non_finite_spans(series: &[&Reduced]) -> Vec<(f64, f64)> {
    let mut spans = series
        .iter()
        .flat_map(|r| r.buckets.iter().filter_map(|b| b.non_finite))
        .collect::<Vec<_>>();
    spans.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(spans.len());
    for (a, z) in spans {
        match out.last_mut() {
            Some(last) if a <= last.1 => last.1 = last.1.max(z),
            _ => out.push((a, z)),
        }
    }
    out
}

/// A short number: 4 significant digits without trailing zeros, scientific notation for very
/// large or small magnitudes.
fn short_number(v: f64) -> String {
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

/// Caption of a joint panel of a comparison: the joint and the non-finite values skipped.
fn joint_caption(j: usize, rec: &Reduced, rep: &Reduced) -> String {
    let mut caption = format!("joint {}", j + 1);
    let skipped = [("recorded", rec), ("replayed", rep)]
        .into_iter()
        .filter(|(_, r)| r.non_finite > 0)
        .map(|(name, r)| format!("{} {name}", r.non_finite))
        .collect::<Vec<_>>();
    if !skipped.is_empty() {
        caption.push_str(" · non-finite skipped: ");
        caption.push_str(&skipped.join(", "));
    }
    caption
}

/// The unit in the last parentheses of an axis description ("u (V)" gives "V").
fn unit_of(desc: &str) -> Option<&str> {
    let open = desc.rfind('(')?;
    let close = open + desc[open..].find(')')?;
    Some(desc[open + 1..close].trim()).filter(|u| !u.is_empty())
}

/// Caption of a difference strip: when Δ first differs from zero and its largest magnitude,
/// or "identical".
fn diff_caption(d: &Reduced, unit: Option<&str>) -> String {
    let unit = unit.map(|u| format!(" {u}")).unwrap_or_default();
    let skipped = if d.non_finite > 0 {
        format!(", {} non-finite skipped", d.non_finite)
    } else {
        String::new()
    };
    let compared = match d.finite {
        1 => "the only sample compared".to_string(),
        n => format!("all {n} samples compared"),
    };
    match (d.peak, d.first_nonzero) {
        (None, _) => format!("Δ: no sample in common{skipped}"),
        (Some(_), None) => format!("identical: Δ = 0 at {compared}{skipped}"),
        (Some((t, v)), Some(t0)) => format!(
            "Δ ≠ 0 from t = {} s · max |Δ| = {}{unit} at t = {} s",
            short_number(t0),
            short_number(v.abs()),
            short_number(t)
        ),
    }
}

/// A joint panel of a comparison: its signals and the spans of non-finite values.
struct JointPanel {
    panel: Panel,
    non_finite: Vec<(f64, f64)>,
}

/// The difference strip of a joint panel.
struct DiffStrip {
    caption: String,
    y_desc: String,
    y_range: (f64, f64),
    line: Line,
    non_finite: Vec<(f64, f64)>,
}

/// Size of the comparison figure with difference strips, px.
const COMPARE_DIFF_SIZE: (u32, u32) = (1600, 1700);
/// Share of a joint's cell taken by its signals panel (the difference strip has the rest).
const SIGNAL_SHARE: f64 = 0.6;
/// Tick labels asked for on the y axis of a difference strip.
const DIFF_Y_LABELS: usize = 5;
const DIFF_CAPTION_FONT: u32 = 20;
/// Narrowest shading of non-finite values, px.
const MIN_SHADE_PX: f64 = 3.0;

/// A comparison figure: six joint panels (3 rows x 2 columns), each over its difference strip
/// if there are strips (the strip then carries the time axis).
fn comparison_grid(
    path: &Path,
    title: &str,
    legend: &[LegendEntry],
    joints: &[JointPanel],
    strips: Option<&[DiffStrip]>,
    t_range: (f64, f64),
) -> Result<(), PlotError> {
    let size = if strips.is_some() {
        COMPARE_DIFF_SIZE
    } else {
        GRID_SIZE
    };
    render(path, size, |root| {
        let body = header(root, title, legend)?;
        let cols = 2;
        let rows = joints.len().div_ceil(cols);
        // The same label area everywhere, so that the time axes line up.
        let mut label_w = 0;
        for j in joints {
            label_w = label_w.max(y_label_area(root, panel_y_range(&j.panel), Y_LABELS)?);
        }
        for s in strips.unwrap_or_default() {
            label_w = label_w.max(y_label_area(root, s.y_range, DIFF_Y_LABELS)?);
        }
        let cells = body.split_evenly((rows, cols));
        for (i, (cell, joint)) in cells.iter().zip(joints).enumerate() {
            match strips.and_then(|s| s.get(i)) {
                Some(strip) => {
                    let (_, h) = cell.dim_in_pixel();
                    let (top, bottom) = cell.split_vertically((f64::from(h) * SIGNAL_SHARE) as u32);
                    signal_panel(&top, joint, t_range, label_w, false)?;
                    diff_strip(&bottom, strip, t_range, label_w)?;
                }
                None => signal_panel(cell, joint, t_range, label_w, true)?,
            }
        }
        Ok(())
    })
}

/// The largest font size (at most `max`, at least 14) at which `text` fits in `width` px.
fn fitted_font(area: &Area<'_>, text: &str, max: u32, width: u32) -> DResult<u32> {
    let mut size = max;
    while size > 14 {
        let style = TextStyle::from((FONT, size).into_font());
        if area.estimate_text_size(text, &style)?.0 <= width {
            break;
        }
        size -= 1;
    }
    Ok(size)
}

/// Shade the spans of non-finite values over the whole height of a chart.
fn shade(chart: &Chart<'_>, spans: &[(f64, f64)]) -> DResult<()> {
    if spans.is_empty() {
        return Ok(());
    }
    let (xr, yr) = (chart.x_range(), chart.y_range());
    let (w, _) = chart.plotting_area().dim_in_pixel();
    let half = MIN_SHADE_PX / 2.0 * (xr.end - xr.start) / f64::from(w.max(1));
    let color = LineStyle::non_finite().color.filled();
    for &(a, z) in spans {
        let mid = (a + z) / 2.0;
        let (a, z) = (a.min(mid - half), z.max(mid + half));
        chart
            .plotting_area()
            .draw(&Rectangle::new([(a, yr.start), (z, yr.end)], color))?;
    }
    Ok(())
}

/// The signals of a joint; with `x_axis`, its time labels (otherwise its difference strip,
/// below, has them).
fn signal_panel(
    area: &Area<'_>,
    joint: &JointPanel,
    t_range: (f64, f64),
    label_w: u32,
    x_axis: bool,
) -> DResult<()> {
    let panel = &joint.panel;
    let y_range = panel_y_range(panel);
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(8)
        .margin_right(24)
        .y_label_area_size(label_w);
    if x_axis {
        builder.x_label_area_size(58);
    } else {
        builder.margin_bottom(2).x_label_area_size(0);
    }
    if let Some(t) = &panel.title {
        let (w, _) = area.dim_in_pixel();
        let size = fitted_font(area, t, PANEL_TITLE_FONT, w.saturating_sub(32))?;
        builder.caption(t, (FONT, size));
    }
    let mut chart = builder.build_cartesian_2d(t_range.0..t_range.1, y_range.0..y_range.1)?;
    shade(&chart, &joint.non_finite)?;
    let x_desc = if x_axis { panel.x_desc.as_str() } else { "" };
    mesh(
        &mut chart,
        x_desc,
        &panel.y_desc,
        t_range,
        y_range,
        (T_LABELS, Y_LABELS),
    )?;
    if has_data(&panel.lines) {
        draw_lines(&chart, &panel.lines, true)?;
    } else {
        no_data(&chart)?;
    }
    Ok(())
}

/// A difference strip: its caption, a zero line, the difference.
fn diff_strip(
    area: &Area<'_>,
    strip: &DiffStrip,
    t_range: (f64, f64),
    label_w: u32,
) -> DResult<()> {
    let y_range = strip.y_range;
    let (w, _) = area.dim_in_pixel();
    let size = fitted_font(
        area,
        &strip.caption,
        DIFF_CAPTION_FONT,
        w.saturating_sub(32),
    )?;
    let mut chart = ChartBuilder::on(area)
        .margin(8)
        .margin_top(4)
        .margin_right(24)
        .x_label_area_size(58)
        .y_label_area_size(label_w)
        .caption(&strip.caption, (FONT, size))
        .build_cartesian_2d(t_range.0..t_range.1, y_range.0..y_range.1)?;
    shade(&chart, &strip.non_finite)?;
    mesh(
        &mut chart,
        "t (s)",
        &strip.y_desc,
        t_range,
        y_range,
        (T_LABELS, DIFF_Y_LABELS),
    )?;
    let lines = std::slice::from_ref(&strip.line);
    if has_data(lines) {
        let zero = Line {
            points: vec![(t_range.0, 0.0), (t_range.1, 0.0)],
            style: LineStyle {
                color: GRID_ZERO.to_rgba(),
                width: 1,
                dashed: false,
            },
        };
        draw_lines(&chart, &[zero], false)?;
        draw_lines(&chart, lines, true)?;
    } else {
        no_data(&chart)?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Data extraction.

/// Upper-case name of a control law, for titles and legends.
fn controller_label(kind: ControllerKind) -> String {
    kind.label().to_string()
}

/// A run of a comparison with its legend label and style.
struct CompareRun<'a> {
    env: &'a PlotEnvelope,
    label: String,
    style: LineStyle,
}

/// The two runs, the one to draw in blue (on top) first: the ANSMC if there is exactly one.
fn compare_order<'a>(a: &'a PlotEnvelope, b: &'a PlotEnvelope) -> [CompareRun<'a>; 2] {
    let (first, second) = if a.meta().controller != ControllerKind::Ansmc
        && b.meta().controller == ControllerKind::Ansmc
    {
        (b, a)
    } else {
        (a, b)
    };
    let (mut l1, mut l2) = (
        controller_label(first.meta().controller),
        controller_label(second.meta().controller),
    );
    if l1 == l2 {
        l1.push_str(" (1)");
        l2.push_str(" (2)");
    }
    [
        CompareRun {
            env: first,
            label: l1,
            style: LineStyle::actual(),
        },
        CompareRun {
            env: second,
            label: l2,
            style: LineStyle::other(),
        },
    ]
}

/// `dir` must be an existing directory.
fn check_dir(dir: &Path) -> Result<(), PlotError> {
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => Ok(()),
        Ok(_) => Err(PlotError::Io {
            path: dir.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::NotADirectory, "not a directory"),
        }),
        Err(source) => Err(PlotError::Io {
            path: dir.to_path_buf(),
            source,
        }),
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

/// `(min, max)` of some data, `None` when there is none.
type Bounds = Option<(f64, f64)>;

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

// ---------------------------------------------------------------------------------------------
// Ranges, ticks, decimation.

/// Clamp a value into the plotted range of magnitudes (NaN stays NaN).
fn clamp_value(v: f64) -> f64 {
    if v.is_nan() {
        v
    } else {
        v.clamp(-MAX_ABS, MAX_ABS)
    }
}

/// `(min, max)` of the finite values, `None` if there is none.
fn finite_bounds(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .map(clamp_value)
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// An axis range from data bounds: a margin on each side, padded if of zero width, finite.
fn padded_range(bounds: Option<(f64, f64)>) -> (f64, f64) {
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
fn tick_label(v: f64, range: (f64, f64), n_labels: usize) -> String {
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

/// The finite runs of a line (a NaN or infinite point breaks it), clamped to the plotted
/// magnitudes.
fn segments(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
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
fn compress(px: &[(i32, i32)], columns: bool) -> Vec<(i32, i32)> {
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
const DASH: (f64, f64) = (10.0, 8.0);

/// A polyline (pixel coordinates, not rounded) cut into dashes `on` px long separated by
/// `off` px gaps, measured along the line.
fn dashes(px: &[(f64, f64)], (on, off): (f64, f64)) -> Vec<Vec<(f64, f64)>> {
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
fn round_px(px: &[(f64, f64)]) -> Vec<(i32, i32)> {
    let r = |v: f64| v.clamp(-1e6, 1e6).round() as i32;
    px.iter().map(|p| (r(p.0), r(p.1))).collect()
}

// ---------------------------------------------------------------------------------------------
// Drawing.

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type DResult<T> = DrawResult<T, BitMapBackend<'static>>;

/// The operating system's error named in plotters' text of a failed save ("... (os error 28)
/// ..." or "Os { code: 28, ..."): plotters' bitmap errors only show it in their debug text, and
/// their types are not reachable from here.
fn os_error_in(text: &str) -> Option<std::io::Error> {
    ["(os error ", "Os { code: "].iter().find_map(|tag| {
        let rest = &text[text.find(tag)? + tag.len()..];
        let end = rest.find(|c: char| !c.is_ascii_digit())?;
        let n: i32 = rest[..end].parse().ok()?;
        Some(std::io::Error::from_raw_os_error(n))
    })
}

/// Run `draw` on a fresh white bitmap of `size` and save it to `path`.
fn render(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> DResult<()>,
) -> Result<(), PlotError> {
    if !font_ready() {
        return Err(PlotError::Font {
            path: path.to_path_buf(),
        });
    }
    let to_err = |e: DrawingAreaErrorKind<_>| {
        let message = e.to_string();
        match os_error_in(&message) {
            // Saving the file failed (a full disk, ...): the operating system's words.
            Some(source) => PlotError::Io {
                path: path.to_path_buf(),
                source,
            },
            None => PlotError::Draw {
                path: path.to_path_buf(),
                message,
            },
        }
    };
    let r = (|| {
        let root = BitMapBackend::new(path, size).into_drawing_area();
        root.fill(&WHITE).map_err(to_err)?;
        draw(&root).map_err(to_err)?;
        root.present().map_err(to_err)
    })();
    if r.is_err() {
        // A half-written PNG (a full disk) is no figure: gone, and its space with it.
        let _ = std::fs::remove_file(path);
    }
    r
}

/// Split off the header, draw the title and the legend in it, return the rest.
fn header<'a>(root: &Area<'a>, title: &str, legend: &[LegendEntry]) -> DResult<Area<'a>> {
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

/// A figure of six time panels (3 rows x 2 columns).
fn grid_figure(
    path: &Path,
    title: &str,
    legend: &[LegendEntry],
    panels: &[Panel],
    t_range: (f64, f64),
) -> Result<(), PlotError> {
    render(path, GRID_SIZE, |root| {
        let body = header(root, title, legend)?;
        let cols = 2;
        let rows = panels.len().div_ceil(cols);
        // The same label area on every panel, so that the time axes line up.
        let mut label_w = 0;
        for panel in panels {
            label_w = label_w.max(y_label_area(root, panel_y_range(panel), Y_LABELS)?);
        }
        for (area, panel) in body.split_evenly((rows, cols)).iter().zip(panels) {
            time_panel(area, panel, t_range, label_w)?;
        }
        Ok(())
    })
}

/// A figure of one time panel.
fn single_figure(
    path: &Path,
    title: &str,
    legend: &[LegendEntry],
    panel: &Panel,
    t_range: (f64, f64),
) -> Result<(), PlotError> {
    render(path, WIDE_SIZE, |root| {
        let body = header(root, title, legend)?;
        let label_w = y_label_area(root, panel_y_range(panel), Y_LABELS)?;
        time_panel(&body, panel, t_range, label_w)
    })
}

/// The chart type of every panel.
type Chart<'a> = ChartContext<'a, BitMapBackend<'a>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draw a pixel polyline (coordinates of `area`) `width` px wide. Wide lines are drawn as
/// shifted copies of a 1 px line: plotters fills wide paths as one polygon, which goes wrong on
/// zigzags (a chattering voltage) and on sharp turns.
fn stroke(area: &Area<'_>, px: &[(i32, i32)], style: LineStyle) -> DResult<()> {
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
fn stroke_styled(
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
fn draw_lines(chart: &Chart<'_>, lines: &[Line], time_series: bool) -> DResult<()> {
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
fn has_data(lines: &[Line]) -> bool {
    lines
        .iter()
        .any(|l| l.points.iter().any(|p| p.0.is_finite() && p.1.is_finite()))
}

/// "no data" in the middle of the plotting area.
fn no_data(chart: &Chart<'_>) -> DResult<()> {
    no_data_in(&chart.plotting_area().strip_coord_spec())
}

/// Axis labels and grid of a chart.
fn mesh(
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

/// Number of tick labels asked for on the time axis and on the y axis of time panels.
const T_LABELS: usize = 8;
const Y_LABELS: usize = 6;

/// The y range of a time panel: its data with a margin.
fn panel_y_range(panel: &Panel) -> (f64, f64) {
    padded_range(finite_bounds(
        panel
            .lines
            .iter()
            .flat_map(|l| l.points.iter().map(|p| p.1)),
    ))
}

/// Width of the y label area fitting the tick labels of `range` and the axis description, px.
fn y_label_area(area: &Area<'_>, range: (f64, f64), n_labels: usize) -> DResult<u32> {
    let style = TextStyle::from((FONT, TICK_FONT).into_font());
    let mut widest = 0;
    for v in RangedCoordf64::from(range.0..range.1).key_points(n_labels) {
        let label = tick_label(v, range, n_labels);
        widest = widest.max(area.estimate_text_size(&label, &style)?.0);
    }
    // Tick marks, gaps and the (rotated) axis description.
    Ok((widest + 20 + AXIS_DESC_FONT + 24).max(90))
}

/// One time panel: lines over `t_range`, the y range from the data, a y label area `label_w`
/// px wide.
fn time_panel(area: &Area<'_>, panel: &Panel, t_range: (f64, f64), label_w: u32) -> DResult<()> {
    let y_range = panel_y_range(panel);
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(8)
        .margin_right(24)
        .x_label_area_size(58)
        .y_label_area_size(label_w);
    if let Some(t) = &panel.title {
        builder.caption(t, (FONT, PANEL_TITLE_FONT));
    }
    let mut chart = builder.build_cartesian_2d(t_range.0..t_range.1, y_range.0..y_range.1)?;
    mesh(
        &mut chart,
        &panel.x_desc,
        &panel.y_desc,
        t_range,
        y_range,
        (T_LABELS, Y_LABELS),
    )?;
    if has_data(&panel.lines) {
        draw_lines(&chart, &panel.lines, true)?;
    } else {
        no_data(&chart)?;
    }
    Ok(())
}

/// Number of tick labels asked for on each axis of the x-y path figures.
const PATH_LABELS: usize = 10;

/// An x-y path figure (mm), with the same scale on both axes.
fn path_figure(
    path: &Path,
    title: &str,
    legend: &[LegendEntry],
    lines: Vec<Line>,
    (xb, yb): (Bounds, Bounds),
) -> Result<(), PlotError> {
    render(path, PATH_SIZE, |root| {
        let body = header(root, title, legend)?;
        let (x0, x1) = padded_range(xb);
        let (y0, y1) = padded_range(yb);
        // Labels of the widened range may be a little longer: some slack.
        let label_w = y_label_area(root, (y0, y1), PATH_LABELS)? + 12;

        let build = |xr: (f64, f64), yr: (f64, f64)| {
            ChartBuilder::on(&body)
                .margin(16)
                .margin_right(40)
                .x_label_area_size(60)
                .y_label_area_size(label_w)
                .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        };
        // The plotting area does not depend on the ranges: measure it, then widen the range of
        // one axis so that a millimetre is as many pixels on both.
        let (pw, ph) = build((x0, x1), (y0, y1))?.plotting_area().dim_in_pixel();
        let (pw, ph) = (pw.max(1) as f64, ph.max(1) as f64);
        let mm_per_px = ((x1 - x0) / pw).max((y1 - y0) / ph);
        let (xc, yc) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        let xr = (xc - mm_per_px * pw / 2.0, xc + mm_per_px * pw / 2.0);
        let yr = (yc - mm_per_px * ph / 2.0, yc + mm_per_px * ph / 2.0);
        let mut chart = build(xr, yr)?;
        mesh(
            &mut chart,
            "x (mm)",
            "y (mm)",
            xr,
            yr,
            (PATH_LABELS, PATH_LABELS),
        )?;
        if xb.is_some() {
            draw_lines(&chart, &lines, false)?;
        } else {
            no_data(&chart)?;
        }
        Ok(())
    })
}

// ---------------------------------------------------------------------------------------------
// Sweep figures: many runs of one scenario with some of its keys varied (a grid or a Monte
// Carlo sweep).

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

/// `file` (e.g. `sweep-plant.delta_m.png`) in `dir` (which must exist): the metric `y` of every
/// run of a sweep (e.g. the worst joint's RMS tracking error) over one varied key `x`. Returns
/// the path written.
///
/// - One colour per controller, those of the comparison figures: ANSMC blue, SMC red (then
///   green, purple, ...). A run whose status is `ok` is a translucent dot, any other a cross (×)
///   of its controller's colour, drawn over the dots. The legend counts both per controller,
///   the failures per status.
/// - Axes: `x_desc` (the dotted key and its unit, e.g. `fault[0].mass (kg)`), `y_desc` (e.g.
///   `worst-joint RMS error (rad)`). With `log_y`, y is on a log axis labelled at the decades
///   (1e-5, 1e-4, ..., light lines at 2..9 x 10^k), or at 1, 2, 5 x 10^k within 3.5 decades.
/// - A grid axis (at most 16 distinct x values, each taken by two runs or more on average, e.g.
///   `controller.ansmc.eta` in [10, 20, 30]) is labelled at its values. At each value every
///   controller has its own strip, side by side; its runs are spread across the strip
///   deterministically (by a golden-ratio sequence of their index in `points`: the same points
///   give the same figure), and a box shows the quartiles and the median of its ok runs. On a
///   continuous axis, a line shows the median of each controller's ok runs over equal x bins.
/// - `threshold` `(value, label)` (e.g. `(3e-4, "requirement 3e-4 rad")`): a dashed
///   horizontal line, labelled `label` at whichever end (above or below it) hides the fewest
///   markers; the legend counts each controller's runs below it (of those drawn).
/// - The y range covers the ok runs, and the others up to 3 decades (log axis) or one span of
///   the ok runs (linear axis) beyond them, so that one diverged run at 1e6 rad does not
///   flatten the rest. Runs whose y is NaN, +inf or above the range are pinned at the top edge
///   (▲), those whose y is <= 0 (log axis), -inf or below the range at the bottom edge (▼); the
///   legend counts them. Runs with a non-finite x are not drawn; the legend counts them.
/// - Bounded time and memory for up to millions of runs: the runs are placed in one pass; the
///   markers of a controller with more than 10 000 runs are those of a deterministic sample of
///   10 000 of them (by a hash of their index), with at least 1 000 of its failures (all of
///   them if there are fewer); the dots are the lighter the more of them there are; markers
///   falling on the same pixel are drawn once. The counts, medians and quartiles are those of
///   all the runs.
#[allow(clippy::too_many_arguments)] // the brief's data-in, file-out signature
pub fn plot_sweep_axis(
    title: &str,
    x_desc: &str,
    y_desc: &str,
    points: &[SweepPoint<'_>],
    log_y: bool,
    threshold: Option<(f64, &str)>,
    dir: &Path,
    file: &str,
) -> Result<PathBuf, PlotError> {
    check_dir(dir)?;
    let path = dir.join(file);
    let ctrls = sweep_controllers(points);
    let nc = ctrls.len().max(1);
    let drawn = || points.iter().enumerate().filter(|(_, p)| p.x.is_finite());
    let n_drawn = drawn().count();

    // The x axis.
    let x_bounds = finite_bounds(points.iter().map(|p| p.x));
    let x_axis = match grid_of(points.iter().map(|p| p.x)) {
        Some(g) => SweepAxis::grid(g),
        None => SweepAxis::linear(x_bounds, T_LABELS),
    };
    // Continuous axis: the bins of the median lines.
    let bins = (n_drawn / nc / 30).clamp(4, 30);
    let x_lo = x_bounds.map_or(0.0, |b| b.0);
    let x_per_bin = x_bounds.map_or(1.0, |(lo, hi)| {
        if hi > lo {
            bins as f64 / (hi - lo)
        } else {
            0.0
        }
    });
    let bin_of =
        |x: f64| (((clamp_value(x) - x_lo) * x_per_bin).floor().max(0.0) as usize).min(bins - 1);
    let n_groups = x_axis.grid.as_ref().map_or(bins, |g| g.values.len());
    let group_of = |x: f64| match &x_axis.grid {
        Some(g) => g.index(x).unwrap_or(0),
        None => bin_of(x),
    };
    let x_of = |i: usize, c: usize, x: f64| match &x_axis.grid {
        Some(g) => strip_x(g, g.index(x).unwrap_or(0), c, nc, Some(i)),
        None => clamp_value(x),
    };

    // The y axis.
    let scale = YScale { log: log_y };
    let ok_bounds = finite_bounds(
        drawn()
            .filter(|(_, p)| is_ok(p.status))
            .filter_map(|(_, p)| scale.value(p.y)),
    );
    let all_bounds = finite_bounds(drawn().filter_map(|(_, p)| scale.value(p.y)));
    let data = match (ok_bounds, all_bounds) {
        (Some((lo, hi)), Some((all_lo, all_hi))) => {
            let ext = if log_y {
                OFF_SCALE_DECADES
            } else {
                let e = (hi - lo).max(0.5 * lo.abs().max(hi.abs()));
                if e > 0.0 {
                    e
                } else {
                    1.0
                }
            };
            if all_lo >= lo - ext && all_hi <= hi + ext {
                Some((all_lo, all_hi))
            } else {
                // The runs within reach (the others are pinned at the edges).
                finite_bounds(
                    drawn()
                        .filter_map(|(_, p)| scale.value(p.y))
                        .filter(|v| (lo - ext..=hi + ext).contains(v)),
                )
            }
        }
        (_, b) => b,
    };
    let th_value = threshold.and_then(|(t, _)| scale.value(t));
    let data = union_bounds(data, th_value);
    let y_axis = if log_y {
        SweepAxis::log(data)
    } else {
        SweepAxis::linear(data, Y_LABELS)
    };
    let place = |y: f64| scale.place(y, y_axis.range);

    // One pass: the tallies, the pinned runs, the ok runs of each strip or bin.
    let mut tallies = vec![StatusCounts::default(); nc];
    let mut below = vec![0usize; nc];
    let mut pinned = Pinned::default();
    let mut groups: Vec<Vec<f64>> = vec![Vec::new(); nc * n_groups];
    for (_, p) in drawn() {
        let c = controller_index(&ctrls, p.controller);
        tallies[c].add(p.status);
        if let Some((t, _)) = threshold {
            if p.y.is_finite() && p.y < t {
                below[c] += 1;
            }
        }
        match place(p.y) {
            YAt::In(v) => {
                if is_ok(p.status) {
                    groups[c * n_groups + group_of(p.x)].push(v);
                }
            }
            pin => pinned.add(pin, p.y, log_y),
        }
    }
    let summaries = groups.iter_mut().map(|g| quartiles(g)).collect::<Vec<_>>();
    drop(groups);

    // The legend: a row per controller, then the other marks.
    let mut rows = Vec::new();
    for (c, ctrl) in ctrls.iter().enumerate() {
        let t = &tallies[c];
        let failed = t
            .sorted()
            .into_iter()
            .filter(|(s, _)| !is_ok(s))
            .map(|(s, n)| format!("{} {s}", count(n)))
            .collect::<Vec<_>>();
        let failed = if failed.is_empty() {
            "0".to_string()
        } else {
            format!("{} ({})", count(t.total() - t.ok()), failed.join(", "))
        };
        rows.push(vec![
            Key {
                sample: Sample::Marker(Marker::Dot, dot_color(ctrl.color)),
                label: format!(
                    "{} ok: {} of {}",
                    ctrl.label,
                    count(t.ok()),
                    count(t.total())
                ),
            },
            Key {
                sample: Sample::Marker(Marker::Cross, ctrl.color.to_rgba()),
                label: format!("{} not ok: {failed}", ctrl.label),
            },
        ]);
    }
    let mut extra = Vec::new();
    if summaries.iter().any(Option::is_some) {
        extra.push(match x_axis.grid {
            Some(_) => Key {
                sample: Sample::Quartiles(SUMMARY_KEY_C),
                label: "box: quartiles and median of the ok runs".into(),
            },
            None => Key {
                sample: Sample::Line(LineStyle {
                    color: SUMMARY_KEY_C.to_rgba(),
                    width: 3,
                    dashed: false,
                }),
                label: "median of the ok runs per x bin".into(),
            },
        });
    }
    if let Some((t, label)) = threshold.filter(|_| n_drawn > 0) {
        let below = ctrls
            .iter()
            .enumerate()
            .map(|(c, ctrl)| {
                format!(
                    "{} {} of {}",
                    ctrl.label,
                    count(below[c]),
                    count(tallies[c].total())
                )
            })
            .collect::<Vec<_>>();
        let label = if label.is_empty() {
            short_number(t)
        } else {
            label.to_string()
        };
        extra.push(Key {
            sample: Sample::Line(LineStyle::threshold()),
            label: format!("{label}; below it: {}", below.join(", ")),
        });
    }
    extra.extend(pinned.keys(log_y));
    let skipped = points.len() - n_drawn;
    if skipped > 0 {
        extra.push(Key {
            sample: Sample::Text,
            label: format!("{} with a non-finite x not drawn", runs(skipped)),
        });
    }
    rows.push(extra);

    // Beyond MARKERS_PER_KIND ok (failed) runs of a controller, a deterministic sample of them.
    let share_of = |n: usize| (MARKERS_PER_KIND as f64 / n.max(1) as f64).min(1.0);
    let sample = tallies
        .iter()
        .map(|t| {
            let all = share_of(t.total());
            let failed = t.total() - t.ok();
            // The failures in proportion, or at least MIN_FAILED_SHOWN of them.
            let failed_share = all.max((MIN_FAILED_SHOWN as f64 / failed.max(1) as f64).min(1.0));
            (all, failed_share)
        })
        .collect::<Vec<_>>();
    let alpha = sample
        .iter()
        .zip(&tallies)
        .map(|(s, t)| {
            let shown = s.0 * t.ok() as f64;
            (DOT_ALPHA * (2000.0 / shown.max(1.0)).sqrt()).clamp(MIN_DOT_ALPHA, DOT_ALPHA)
        })
        .collect::<Vec<_>>();
    if let Some(last) = rows
        .last_mut()
        .filter(|_| sample.iter().any(|s| s.0 < 1.0 || s.1 < 1.0))
    {
        last.push(Key {
            sample: Sample::Text,
            label: format!(
                "markers: a deterministic sample of {} runs per controller, at least {} of its \
                 failures (counts, medians, quartiles: all runs)",
                count(MARKERS_PER_KIND),
                count(MIN_FAILED_SHOWN)
            ),
        });
    }
    render(&path, SWEEP_AXIS_SIZE, |root| {
        let body = sweep_header(root, title, &rows)?;
        let label_w = ticks_label_area(root, &y_axis)?;
        let mut chart = ChartBuilder::on(&body)
            .margin(8)
            .margin_top(12)
            .margin_right(32)
            .x_label_area_size(62)
            .y_label_area_size(label_w)
            .build_cartesian_2d(keyed(&x_axis), keyed(&y_axis))?;
        sweep_mesh(&mut chart, &x_axis, &y_axis, x_desc, y_desc)?;
        let map = PxMap::of(&chart);
        let area = chart.plotting_area().strip_coord_spec();
        if n_drawn == 0 {
            return no_data_in(&area);
        }
        let (_, h) = area.dim_in_pixel();
        let (top, bottom) = (PIN_INSET, h as i32 - 1 - PIN_INSET);

        // The markers (one per pixel), sorted by layer and controller.
        let mut keys = Vec::with_capacity(n_drawn.min(4 * nc * MARKERS_PER_KIND));
        for (i, p) in drawn() {
            let c = controller_index(&ctrls, p.controller);
            let ok = is_ok(p.status);
            let (layer, py) = match place(p.y) {
                YAt::In(v) => {
                    let share = if ok { sample[c].0 } else { sample[c].1 };
                    if share < 1.0 && unit_hash(i) >= share {
                        continue;
                    }
                    (if ok { LAYER_OK } else { LAYER_FAILED }, map.y(v))
                }
                YAt::Top => (LAYER_TOP, top),
                YAt::Bottom => (LAYER_BOTTOM, bottom),
            };
            let px = map.x(x_of(i, c, p.x));
            // ANSMC (the first controller) is drawn last, on top.
            keys.push(marker_key(layer, nc - 1 - c, (px, py)));
        }
        keys.sort_unstable();
        keys.dedup();
        let first_failed = keys.partition_point(|k| k >> LAYER_SHIFT == LAYER_OK);
        let draw_keys = |keys: &[u64]| -> DResult<()> {
            for &k in keys {
                let (layer, series, at) = marker_of_key(k);
                let c = nc - 1 - series;
                let color = ctrls[c].color;
                match layer {
                    LAYER_OK => draw_marker(
                        &area,
                        at,
                        Marker::Dot,
                        RGBAColor(color.0, color.1, color.2, alpha[c]),
                        DOT_R,
                    ),
                    LAYER_FAILED => draw_marker(&area, at, Marker::Cross, color.to_rgba(), CROSS_R),
                    LAYER_TOP => draw_marker(&area, at, Marker::Up, color.to_rgba(), PIN_R),
                    _ => draw_marker(&area, at, Marker::Down, color.to_rgba(), PIN_R),
                }?;
            }
            Ok(())
        };
        draw_keys(&keys[..first_failed])?;

        // The threshold, over the ok runs and under the failures.
        if let Some(v) = th_value {
            let (w, _) = area.dim_in_pixel();
            let y = map.yf(v);
            stroke_styled(
                &area,
                &[(0.0, y), (f64::from(w), y)],
                LineStyle::threshold(),
                false,
            )?;
        }
        draw_keys(&keys[first_failed..])?;
        let threshold_label = match (th_value, threshold) {
            (Some(v), Some((_, label))) if !label.is_empty() => Some((map.y(v), label)),
            _ => None,
        };

        // The summaries of the ok runs, on top; what the threshold's label must not hide.
        let mut obstacles = keys.iter().map(|&k| marker_of_key(k).2).collect::<Vec<_>>();
        for (c, ctrl) in ctrls.iter().enumerate() {
            let dark = darker(ctrl.color);
            let of = &summaries[c * n_groups..(c + 1) * n_groups];
            match &x_axis.grid {
                Some(g) => {
                    for (ix, q) in of.iter().enumerate() {
                        let Some((q1, med, q3)) = *q else { continue };
                        let half = STRIP_SHARE / 2.0 * strip_slot(g, nc);
                        let centre = strip_x(g, ix, c, nc, None);
                        let (x0, x1) = (map.xf(centre - half), map.xf(centre + half));
                        let (y1, y3) = (map.y(q1), map.y(q3));
                        area.draw(&Rectangle::new(
                            [(x0.round() as i32, y3), (x1.round() as i32, y1)],
                            dark.stroke_width(2),
                        ))?;
                        let ym = map.yf(med);
                        obstacles.extend(outline_points(
                            &[(x0, f64::from(y3)), (x1, f64::from(y3))],
                            &[(x0, f64::from(y1)), (x1, f64::from(y1))],
                        ));
                        stroke(
                            &area,
                            &round_px(&[(x0, ym), (x1, ym)]),
                            LineStyle {
                                color: dark.to_rgba(),
                                width: 3,
                                dashed: false,
                            },
                        )?;
                    }
                }
                None => {
                    let line = of
                        .iter()
                        .enumerate()
                        .map(|(b, q)| {
                            let x = x_lo + (b as f64 + 0.5) / x_per_bin.max(f64::MIN_POSITIVE);
                            q.map_or((f64::NAN, f64::NAN), |(_, m, _)| (map.xf(x), map.yf(m)))
                        })
                        .collect::<Vec<_>>();
                    let style = LineStyle {
                        color: dark.to_rgba(),
                        width: 3,
                        dashed: false,
                    };
                    for seg in segments(&line) {
                        if seg.len() > 1 {
                            obstacles.extend(outline_points(&seg, &[]));
                            stroke_styled(&area, &seg, style, false)?;
                        }
                    }
                }
            }
        }
        // The threshold's label, along the line where it hides the fewest markers and
        // summaries (at the right end, above it, if nothing is in the way).
        if let Some((y, label)) = threshold_label {
            let (w, _) = area.dim_in_pixel();
            let (tw, th) = area.estimate_text_size(label, &text_box_style())?;
            let (tw, th) = (tw as i32 + 8, th as i32 + 4);
            let right = (w as i32 - 10 - tw).max(10);
            let spots = (0..=(right - 10) / 16)
                .flat_map(|k| [(right - 16 * k, y - 5 - th), (right - 16 * k, y + 5)]);
            let hidden = |(x0, y0): (i32, i32)| {
                obstacles
                    .iter()
                    .filter(|p| (x0..x0 + tw).contains(&p.0) && (y0..y0 + th).contains(&p.1))
                    .count()
            };
            let best = spots
                .enumerate()
                .min_by_key(|&(rank, s)| (hidden(s), rank))
                .map_or((right, y - 5 - th), |(_, s)| s);
            text_box(&area, label, best)?;
        }
        Ok(())
    })
    .map(|()| path)
}

/// `file` (e.g. `success-map.png`) in `dir` (which must exist): where in the plane of two
/// varied keys (`x` and `y` of each [`SweepPoint`], e.g. `plant.delta_m` and
/// `plant.disturbance_scale`) the runs succeed, one panel per controller side by side (ANSMC
/// first) on the same axes. Returns the path written.
///
/// - Up to 20 000 runs in every panel, each run is a dot coloured by its status: `ok` green,
///   `saturated` orange, `diverged` red, `unstable-gain` grey, others purple, brown, ...; the
///   most frequent status is drawn first, the rarer ones over it. The legend counts the runs
///   per status, each panel's caption those of its controller.
/// - With more runs in a panel, the plane is cut into cells (one per value of a grid axis, up
///   to 50 equal bins of a continuous one) coloured by the share of ok runs among the runs in
///   the cell, from red (none) through yellow to green (all), with its scale at the right;
///   cells without a run stay white, and where the cells are large enough the share is written
///   in them.
/// - A grid axis (at most 16 distinct values, each taken by two runs or more on average) is
///   labelled at its values, and the dots are spread deterministically (by a low-discrepancy
///   sequence of their index in `points`) over +-35 % of the spacing around each value, so that
///   the runs of a value do not hide each other.
/// - Runs with a non-finite x or y are not drawn; the legend counts them.
pub fn plot_success_map(
    title: &str,
    x_desc: &str,
    y_desc: &str,
    points: &[SweepPoint<'_>],
    dir: &Path,
    file: &str,
) -> Result<PathBuf, PlotError> {
    check_dir(dir)?;
    let path = dir.join(file);
    let ctrls = sweep_controllers(points);
    let drawn = || {
        points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.x.is_finite() && p.y.is_finite())
    };
    let x_bounds = finite_bounds(drawn().map(|(_, p)| p.x));
    let y_bounds = finite_bounds(drawn().map(|(_, p)| p.y));
    let axis = |grid: Option<Grid>, bounds: Bounds, n: usize| match grid {
        Some(g) => SweepAxis::grid(g),
        None => SweepAxis::linear(bounds, n),
    };
    let x_axis = axis(grid_of(drawn().map(|(_, p)| p.x)), x_bounds, T_LABELS);
    let y_axis = axis(grid_of(drawn().map(|(_, p)| p.y)), y_bounds, Y_LABELS);

    // The tallies: over all panels (the legend, the colours) and per panel.
    let mut all = StatusCounts::default();
    let mut tallies = vec![StatusCounts::default(); ctrls.len()];
    for (_, p) in drawn() {
        all.add(p.status);
        tallies[controller_index(&ctrls, p.controller)].add(p.status);
    }
    let statuses = all.sorted();
    let colors = status_colors(&statuses);
    let status_index = |s: &str| {
        statuses
            .iter()
            .position(|(n, _)| n.eq_ignore_ascii_case(s))
            .unwrap_or(0)
    };
    let n_drawn = all.total();
    let binned = tallies.iter().any(|t| t.total() > MAP_DOTS_MAX);

    // Binned: ok and total runs per cell of each panel.
    let cells = binned.then(|| {
        let most = tallies.iter().map(StatusCounts::total).max().unwrap_or(0);
        let n = ((most as f64 / 25.0).sqrt() as usize).clamp(10, MAP_MAX_BINS);
        let xe = cell_edges(&x_axis, x_bounds, n);
        let ye = cell_edges(&y_axis, y_bounds, n);
        let (nx, ny) = (xe.len() - 1, ye.len() - 1);
        let mut counts = vec![vec![(0u32, 0u32); nx * ny]; ctrls.len()];
        for (_, p) in drawn() {
            let c = controller_index(&ctrls, p.controller);
            let cell = &mut counts[c][cell_of(&ye, p.y) * nx + cell_of(&xe, p.x)];
            cell.1 += 1;
            if is_ok(p.status) {
                cell.0 += 1;
            }
        }
        (xe, ye, counts)
    });

    // The legend.
    let mut keys = Vec::new();
    let share = |n: usize| percent(n, n_drawn);
    if binned {
        let counts = statuses
            .iter()
            .map(|(s, n)| format!("{s} {} ({})", count(*n), share(*n)))
            .collect::<Vec<_>>();
        keys.push(Key {
            sample: Sample::Text,
            label: format!("{}: {}", runs(n_drawn), counts.join(", ")),
        });
    } else {
        for ((s, n), color) in statuses.iter().zip(&colors) {
            keys.push(Key {
                sample: Sample::Marker(Marker::Dot, color.to_rgba()),
                label: format!("{s}: {} ({})", count(*n), share(*n)),
            });
        }
    }
    let mut extra = Vec::new();
    if binned {
        extra.push(Key {
            sample: Sample::Text,
            label: "cells coloured by the share of ok runs in them (scale at the right); \
                    white: no run"
                .into(),
        });
    }
    let skipped = points.len() - n_drawn;
    if skipped > 0 {
        extra.push(Key {
            sample: Sample::Text,
            label: format!("{} with a non-finite x or y not drawn", runs(skipped)),
        });
    }
    let rows = vec![keys, extra];

    let jitter_at = |axis: &SweepAxis, v: f64, i: usize, a: f64| match &axis.grid {
        Some(g) => clamp_value(v) + (jitter(i, a) - 0.5) * STRIP_SHARE * g.gap,
        None => clamp_value(v),
    };
    render(&path, SWEEP_MAP_SIZE, |root| {
        let body = sweep_header(root, title, &rows)?;
        let (w, _) = body.dim_in_pixel();
        let (panels, scale_area) = if binned {
            let (p, s) = body.split_horizontally(w.saturating_sub(SCALE_W));
            (p, Some(s))
        } else {
            (body, None)
        };
        let label_w = ticks_label_area(root, &y_axis)?;
        let n_panels = ctrls.len().max(1);
        let mut plot_rows = None;
        for (k, cell) in panels.split_evenly((1, n_panels)).iter().enumerate() {
            let caption = match (ctrls.get(k), tallies.get(k)) {
                (Some(ctrl), Some(t)) => panel_caption(&ctrl.label, t),
                _ => "no run".to_string(),
            };
            let (cw, _) = cell.dim_in_pixel();
            let size = fitted_font(cell, &caption, PANEL_TITLE_FONT, cw.saturating_sub(40))?;
            let mut chart = ChartBuilder::on(cell)
                .margin(8)
                .margin_right(28)
                .x_label_area_size(62)
                .y_label_area_size(label_w)
                .caption(&caption, (FONT, size))
                .build_cartesian_2d(keyed(&x_axis), keyed(&y_axis))?;
            sweep_mesh(&mut chart, &x_axis, &y_axis, x_desc, y_desc)?;
            let map = PxMap::of(&chart);
            let area = chart.plotting_area().strip_coord_spec();
            let (_, ay) = area.get_base_pixel();
            let (_, ah) = area.dim_in_pixel();
            plot_rows = Some((ay, ay + ah as i32));
            if tallies.get(k).is_none_or(|t| t.total() == 0) {
                no_data_in(&area)?;
                continue;
            }
            match &cells {
                Some((xe, ye, counts)) => {
                    draw_cells(&area, &map, xe, ye, &counts[k])?;
                }
                None => {
                    // Most frequent status first: the rare ones stay visible.
                    let mut order = (0..statuses.len()).collect::<Vec<_>>();
                    order.sort_by_key(|&s| std::cmp::Reverse(statuses[s].1));
                    let mut rank = vec![0usize; statuses.len()];
                    for (r, &s) in order.iter().enumerate() {
                        rank[s] = r;
                    }
                    let mut keys = Vec::with_capacity(tallies[k].total());
                    for (i, p) in drawn() {
                        if controller_index(&ctrls, p.controller) != k {
                            continue;
                        }
                        let x = map.x(jitter_at(&x_axis, p.x, i, JITTER_MAP_X));
                        let y = map.y(jitter_at(&y_axis, p.y, i, JITTER_MAP_Y));
                        keys.push(marker_key(LAYER_OK, rank[status_index(p.status)], (x, y)));
                    }
                    keys.sort_unstable();
                    keys.dedup();
                    for k in keys {
                        let (_, r, at) = marker_of_key(k);
                        draw_marker(&area, at, Marker::Dot, colors[order[r]].to_rgba(), DOT_R)?;
                    }
                }
            }
        }
        if let (Some(s), Some((top, bottom))) = (scale_area, plot_rows) {
            share_scale(&s, top, bottom)?;
        }
        Ok(())
    })
    .map(|()| path)
}

/// Size of the figure of a sweep over one axis, px.
const SWEEP_AXIS_SIZE: (u32, u32) = (1600, 900);
/// Size of the success map, px.
const SWEEP_MAP_SIZE: (u32, u32) = (1800, 950);
/// At most this many distinct values make a grid axis.
const GRID_MAX_VALUES: usize = 16;
/// Above this many runs in a panel, the success map is binned.
const MAP_DOTS_MAX: usize = 20_000;
/// Cells along a continuous axis of a binned success map, at most.
const MAP_MAX_BINS: usize = 50;
/// Markers drawn per controller: beyond this many runs, a deterministic sample of them, with
/// at least MIN_FAILED_SHOWN of its failures (all of them if there are fewer).
const MARKERS_PER_KIND: usize = 10_000;
const MIN_FAILED_SHOWN: usize = 1_000;
/// Decades a log axis extends beyond the ok runs to show the others.
const OFF_SCALE_DECADES: f64 = 3.0;
/// Share of a grid axis's spacing taken by the strips of one value (all controllers).
const GRID_SPREAD: f64 = 0.8;
/// Share of its slot a strip's runs are spread over.
const STRIP_SHARE: f64 = 0.7;
/// The jitter sequences: `i a mod 1` spreads any number of runs evenly (golden ratio for one
/// axis; the R2 sequence's two numbers for the two axes of a success map).
const JITTER_X: f64 = 0.618_033_988_749_894_9;
const JITTER_MAP_X: f64 = 0.754_877_666_246_692_7;
const JITTER_MAP_Y: f64 = 0.569_840_290_998_053_2;
/// Marker sizes, px: dot radius, cross and pinned triangle half-widths.
const DOT_R: i32 = 3;
const CROSS_R: i32 = 4;
const PIN_R: i32 = 5;
/// Distance of the pinned markers from the edge of the plotting area, px.
const PIN_INSET: i32 = 7;
/// Fewest ok runs a strip or bin needs for its quartiles or median to be drawn.
const MIN_SUMMARY: usize = 5;
/// Opacity of the dots of ok runs (up to 2 000 of a controller; lower for more, down to
/// MIN_DOT_ALPHA, so that a dense cloud keeps its shape).
const DOT_ALPHA: f64 = 0.5;
const MIN_DOT_ALPHA: f64 = 0.15;
/// Width of the colour scale of a binned success map, px.
const SCALE_W: u32 = 170;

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
/// Light grid lines (the minor decades of a log axis).
const GRID_LIGHT: RGBColor = RGBColor(232, 232, 232);
/// The legend sample of the summaries (drawn in a darker shade of each controller's colour).
const SUMMARY_KEY_C: RGBColor = RGBColor(60, 60, 60);

/// Marker layers of a sweep figure, in drawing order.
const LAYER_OK: u64 = 0;
const LAYER_FAILED: u64 = 1;
const LAYER_TOP: u64 = 2;
const LAYER_BOTTOM: u64 = 3;
const LAYER_SHIFT: u32 = 60;

impl LineStyle {
    /// A threshold of a sweep figure.
    fn threshold() -> Self {
        LineStyle {
            color: BLACK.to_rgba(),
            width: LINE_W,
            dashed: true,
        }
    }
}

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

/// The colour of an ok run's dot: its controller's, translucent.
fn dot_color(c: RGBColor) -> RGBAColor {
    RGBAColor(c.0, c.1, c.2, DOT_ALPHA)
}

/// A darker shade of a colour (the summaries of the ok runs).
fn darker(c: RGBColor) -> RGBColor {
    let d = |v: u8| (f64::from(v) * 0.55).round() as u8;
    RGBColor(d(c.0), d(c.1), d(c.2))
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

/// The colours of statuses (in the order of [`StatusCounts::sorted`]).
fn status_colors(statuses: &[(&str, usize)]) -> Vec<RGBColor> {
    let mut extra = 0;
    statuses
        .iter()
        .map(|(s, _)| match s.to_ascii_lowercase().as_str() {
            "ok" => GREEN_C,
            "saturated" => ORANGE_C,
            "diverged" => RED_C,
            "unstable-gain" => GREY_C,
            _ => {
                // Not green (ok).
                extra += 1;
                EXTRA_C[1 + (extra - 1) % (EXTRA_C.len() - 1)]
            }
        })
        .collect()
}

/// Caption of a success map's panel: the controller, its runs, their share of successes and
/// the failures per status.
fn panel_caption(label: &str, t: &StatusCounts<'_>) -> String {
    let total = t.total();
    if total == 0 {
        return format!("{label}: no run drawn");
    }
    let mut caption = format!(
        "{label}: {}, ok {} ({})",
        runs(total),
        count(t.ok()),
        percent(t.ok(), total)
    );
    for (s, n) in t.sorted().into_iter().filter(|(s, _)| !is_ok(s)) {
        caption.push_str(&format!(", {s} {}", count(n)));
    }
    caption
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

/// The distinct values of a grid axis, ascending, and their smallest spacing.
#[derive(Debug, Clone)]
struct Grid {
    values: Vec<f64>,
    gap: f64,
}

impl Grid {
    /// The index of a value of the grid.
    fn index(&self, v: f64) -> Option<usize> {
        let v = clamp_value(v);
        self.values
            .binary_search_by(|d| d.partial_cmp(&v).unwrap_or(std::cmp::Ordering::Less))
            .ok()
    }
}

/// The grid of some values if they make one: at most [`GRID_MAX_VALUES`] distinct finite
/// values, each taken by two of them or more on average (non-finite values are left out).
fn grid_of(values: impl Iterator<Item = f64>) -> Option<Grid> {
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
fn strip_slot(g: &Grid, n_ctrl: usize) -> f64 {
    GRID_SPREAD * g.gap / n_ctrl as f64
}

/// Where a run goes on a grid axis: in the strip of its controller `c` (of `n_ctrl`, side by
/// side) beside its value `g.values[ix]`, spread across it by the jitter sequence of its index
/// `i` (`None`: the strip's centre).
fn strip_x(g: &Grid, ix: usize, c: usize, n_ctrl: usize, i: Option<usize>) -> f64 {
    let slot = strip_slot(g, n_ctrl);
    let centre = g.values[ix] + (c as f64 - (n_ctrl as f64 - 1.0) / 2.0) * slot;
    match i {
        Some(i) => centre + (jitter(i, JITTER_X) - 0.5) * STRIP_SHARE * slot,
        None => centre,
    }
}

/// The `i`-th number of the sequence `0.5 + i a mod 1`, in [0, 1).
fn jitter(i: usize, a: f64) -> f64 {
    (0.5 + i as f64 * a).fract()
}

/// `bounds` extended to `v`.
fn union_bounds(bounds: Bounds, v: Option<f64>) -> Bounds {
    match (bounds, v) {
        (Some((lo, hi)), Some(v)) => Some((lo.min(v), hi.max(v))),
        (None, Some(v)) => Some((v, v)),
        (b, None) => b,
    }
}

/// An axis of a sweep figure, in plotted units (the decimal logarithm of the values on a log
/// axis): its range, its labelled ticks, its light grid lines, and its values if it is a grid.
#[derive(Debug, Clone)]
struct SweepAxis {
    range: (f64, f64),
    ticks: Vec<(f64, String)>,
    light: Vec<f64>,
    grid: Option<Grid>,
}

impl SweepAxis {
    /// A grid axis: labelled at its values.
    fn grid(grid: Grid) -> Self {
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
    fn linear(bounds: Bounds, n_labels: usize) -> Self {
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
    fn log(bounds: Bounds) -> Self {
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
    fn label(&self, v: f64) -> String {
        self.ticks
            .iter()
            .find(|t| t.0 == v)
            .map_or_else(|| short_number(v), |t| t.1.clone())
    }
}

/// The labels of the values of a grid axis: as [`short_number`] writes them, with the same
/// number of decimals for all (0.0, 0.2, 0.25 gives "0.00", "0.20", "0.25").
fn grid_labels(values: &[f64]) -> Vec<(f64, String)> {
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

/// A number in scientific notation, 4 significant digits without trailing zeros ("2e-5",
/// "2.5e-4").
fn sci_number(v: f64) -> String {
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

/// A linear axis of a sweep chart with the ticks of a [`SweepAxis`] (bold, labelled; light, not
/// labelled). Log axes are plotted as decimal logarithms on it.
struct Keyed {
    linear: RangedCoordf64,
    bold: Vec<f64>,
    light: Vec<f64>,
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
type SweepCoord = Cartesian2d<Keyed, Keyed>;
type SweepChart<'a> = ChartContext<'a, BitMapBackend<'a>, SweepCoord>;

/// The coordinate of a sweep axis, with its ticks.
fn keyed(axis: &SweepAxis) -> Keyed {
    Keyed {
        linear: (axis.range.0..axis.range.1).into(),
        bold: axis.ticks.iter().map(|t| t.0).collect(),
        light: axis.light.clone(),
    }
}

/// Axis labels and grid of a sweep chart.
fn sweep_mesh(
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
fn ticks_label_area(area: &Area<'_>, axis: &SweepAxis) -> DResult<u32> {
    let style = TextStyle::from((FONT, TICK_FONT).into_font());
    let mut widest = 0;
    for (_, label) in &axis.ticks {
        widest = widest.max(area.estimate_text_size(label, &style)?.0);
    }
    Ok((widest + 20 + AXIS_DESC_FONT + 24).max(90))
}

/// The mapping of a chart from data to the pixels of its plotting area, in floating point.
struct PxMap {
    data0: (f64, f64),
    px0: (f64, f64),
    scale: (f64, f64),
}

impl PxMap {
    fn of(chart: &SweepChart<'_>) -> Self {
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

    fn xf(&self, x: f64) -> f64 {
        self.px0.0 + (x - self.data0.0) * self.scale.0
    }

    fn yf(&self, y: f64) -> f64 {
        self.px0.1 + (y - self.data0.1) * self.scale.1
    }

    fn x(&self, x: f64) -> i32 {
        self.xf(x).clamp(-1e6, 1e6).round() as i32
    }

    fn y(&self, y: f64) -> i32 {
        self.yf(y).clamp(-1e6, 1e6).round() as i32
    }
}

/// A number in [0, 1) from an index, evenly spread and unrelated to its neighbours'
/// (SplitMix64): the sample of the runs to draw.
fn unit_hash(i: usize) -> f64 {
    let mut z = (i as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

/// The sort key of a marker: its layer, then its series (drawn in this order), then its pixel.
fn marker_key(layer: u64, series: usize, (x, y): (i32, i32)) -> u64 {
    let px = |v: i32| (i64::from(v).clamp(-(1 << 23), (1 << 23) - 1) + (1 << 23)) as u64;
    (layer << LAYER_SHIFT) | ((series.min(0xFFF) as u64) << 48) | (px(x) << 24) | px(y)
}

/// The layer, series and pixel of a [`marker_key`].
fn marker_of_key(k: u64) -> (u64, usize, (i32, i32)) {
    let px = |v: u64| ((v & 0xFF_FFFF) as i64 - (1 << 23)) as i32;
    (
        k >> LAYER_SHIFT,
        ((k >> 48) & 0xFFF) as usize,
        (px(k >> 24), px(k)),
    )
}

/// How the runs of a sweep figure are marked.
#[derive(Debug, Clone, Copy)]
enum Marker {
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
fn draw_marker(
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
fn outline_points(a: &[(f64, f64)], b: &[(f64, f64)]) -> Vec<(i32, i32)> {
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
fn text_box_style() -> TextStyle<'static> {
    TextStyle::from((FONT, TICK_FONT).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Top))
}

/// Text on a translucent white box (readable over markers) whose top left corner is `at`.
fn text_box(area: &Area<'_>, text: &str, at: (i32, i32)) -> DResult<()> {
    let style = text_box_style();
    let (tw, th) = area.estimate_text_size(text, &style)?;
    area.draw(&Rectangle::new(
        [at, (at.0 + tw as i32 + 8, at.1 + th as i32 + 4)],
        WHITE.mix(0.85).filled(),
    ))?;
    area.draw_text(text, &style, (at.0 + 4, at.1 + 2))
}

/// Where a run's metric goes on the y axis of a sweep figure.
#[derive(Debug, Clone, Copy, PartialEq)]
enum YAt {
    /// At this height (plotted units).
    In(f64),
    /// Pinned at the top edge.
    Top,
    /// Pinned at the bottom edge.
    Bottom,
}

/// The y scale of a sweep figure.
#[derive(Debug, Clone, Copy)]
struct YScale {
    log: bool,
}

impl YScale {
    /// A metric in plotted units: its decimal logarithm on a log axis; `None` if it has no
    /// place on the axis (non-finite, or <= 0 on a log axis).
    fn value(self, y: f64) -> Option<f64> {
        if !y.is_finite() || (self.log && y <= 0.0) {
            None
        } else if self.log {
            Some(y.log10())
        } else {
            Some(clamp_value(y))
        }
    }

    fn place(self, y: f64, (lo, hi): (f64, f64)) -> YAt {
        match self.value(y) {
            Some(v) if v > hi => YAt::Top,
            Some(v) if v < lo => YAt::Bottom,
            Some(v) => YAt::In(v),
            None if y.is_nan() || y > 0.0 => YAt::Top,
            None => YAt::Bottom,
        }
    }
}

/// The runs of a sweep figure pinned at an edge, by reason.
#[derive(Debug, Clone, Copy, Default)]
struct Pinned {
    non_finite: usize,
    above: usize,
    not_positive: usize,
    below: usize,
}

impl Pinned {
    fn add(&mut self, at: YAt, y: f64, log: bool) {
        match at {
            YAt::In(_) => {}
            YAt::Top if y.is_finite() => self.above += 1,
            YAt::Top => self.non_finite += 1,
            YAt::Bottom if y.is_finite() && !(log && y <= 0.0) => self.below += 1,
            YAt::Bottom => self.not_positive += 1,
        }
    }

    /// Their legend entries (none if no run is pinned).
    fn keys(&self, log: bool) -> Vec<Key> {
        let join = |parts: &[(usize, &str)]| {
            parts
                .iter()
                .filter(|(n, _)| *n > 0)
                .map(|(n, why)| format!("{} {why}", count(*n)))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let mut out = Vec::new();
        let top = join(&[
            (self.non_finite, "NaN or +inf"),
            (self.above, "above the axis"),
        ]);
        if !top.is_empty() {
            out.push(Key {
                sample: Sample::Marker(Marker::Up, SUMMARY_KEY_C.to_rgba()),
                label: format!("pinned at the top: {top}"),
            });
        }
        let low = if log { "with y ≤ 0" } else { "-inf" };
        let bottom = join(&[(self.not_positive, low), (self.below, "below the axis")]);
        if !bottom.is_empty() {
            out.push(Key {
                sample: Sample::Marker(Marker::Down, SUMMARY_KEY_C.to_rgba()),
                label: format!("pinned at the bottom: {bottom}"),
            });
        }
        out
    }
}

/// Quartiles and median of some values (reordered), `None` if there are too few.
fn quartiles(v: &mut [f64]) -> Option<(f64, f64, f64)> {
    if v.len() < MIN_SUMMARY {
        return None;
    }
    let mut at = |q: f64| {
        let k = (q * (v.len() - 1) as f64).round() as usize;
        *v.select_nth_unstable_by(k, f64::total_cmp).1
    };
    Some((at(0.25), at(0.5), at(0.75)))
}

/// The sample drawn before a label of a sweep figure's legend.
#[derive(Debug, Clone, Copy)]
enum Sample {
    Marker(Marker, RGBAColor),
    Line(LineStyle),
    /// A box with a median line.
    Quartiles(RGBColor),
    /// None: the label only.
    Text,
}

/// An entry of a sweep figure's legend.
struct Key {
    sample: Sample,
    label: String,
}

/// Top of the legend rows in a sweep figure's header, and the height of a row, px.
const KEY_TOP: u32 = 56;
const KEY_ROW_H: u32 = 34;

/// Split off the header of a sweep figure, draw its title and legend in it (each row centred,
/// wrapped if it is wider than the figure), return the rest.
fn sweep_header<'a>(root: &Area<'a>, title: &str, rows: &[Vec<Key>]) -> DResult<Area<'a>> {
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
fn draw_sample(area: &Area<'_>, sample: Sample, (x, y): (i32, i32), w: i32) -> DResult<()> {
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

/// "no data" in the middle of an area.
fn no_data_in(area: &Area<'_>) -> DResult<()> {
    let (w, h) = area.dim_in_pixel();
    let style = TextStyle::from((FONT, PANEL_TITLE_FONT).into_font())
        .color(&RGBColor(120, 120, 120))
        .pos(Pos::new(HPos::Center, VPos::Center));
    area.draw_text("no data", &style, (w as i32 / 2, h as i32 / 2))
}

/// The edges of the cells of a binned success map along one axis: midway between the values
/// of a grid axis, `n` equal bins over the data of a continuous one.
fn cell_edges(axis: &SweepAxis, bounds: Bounds, n: usize) -> Vec<f64> {
    match &axis.grid {
        Some(g) => {
            let v = &g.values;
            let mut e = Vec::with_capacity(v.len() + 1);
            e.push(v[0] - g.gap / 2.0);
            e.extend(v.windows(2).map(|w| (w[0] + w[1]) / 2.0));
            e.push(v[v.len() - 1] + g.gap / 2.0);
            e
        }
        None => match bounds {
            Some((lo, hi)) if hi > lo => (0..=n)
                .map(|k| lo + (hi - lo) * k as f64 / n as f64)
                .collect(),
            _ => vec![axis.range.0, axis.range.1],
        },
    }
}

/// The cell of a value along an axis with these edges.
fn cell_of(edges: &[f64], v: f64) -> usize {
    let v = clamp_value(v);
    edges[1..edges.len() - 1].partition_point(|e| *e <= v)
}

/// The colour of a share of successes: red (none), yellow (half), green (all).
fn share_color(share: f64) -> RGBColor {
    const STOPS: [(f64, (f64, f64, f64)); 3] = [
        (0.0, (215.0, 48.0, 39.0)),
        (0.5, (254.0, 224.0, 139.0)),
        (1.0, (26.0, 152.0, 80.0)),
    ];
    let s = if share.is_finite() {
        share.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (a, b) = if s <= 0.5 {
        (STOPS[0], STOPS[1])
    } else {
        (STOPS[1], STOPS[2])
    };
    let f = (s - a.0) / (b.0 - a.0);
    let mix = |p: f64, q: f64| (p + (q - p) * f).round() as u8;
    RGBColor(
        mix(a.1 .0, b.1 .0),
        mix(a.1 .1, b.1 .1),
        mix(a.1 .2, b.1 .2),
    )
}

/// Draw the cells of a binned success map (`counts`: ok and total runs per cell, row by row
/// from the bottom), with their share written in them where they are large enough.
fn draw_cells(
    area: &Area<'_>,
    map: &PxMap,
    xe: &[f64],
    ye: &[f64],
    counts: &[(u32, u32)],
) -> DResult<()> {
    let nx = xe.len() - 1;
    let px = |i: usize, j: usize| (map.x(xe[i]), map.y(ye[j]));
    let (cw, ch) = {
        let (a, b) = (px(0, 0), px(1, 1));
        ((b.0 - a.0).abs(), (b.1 - a.1).abs())
    };
    let filled = counts.iter().filter(|c| c.1 > 0).count();
    let write = filled <= 400 && cw >= 48 && ch >= 24;
    let text = TextStyle::from((FONT, TICK_FONT - 2).into_font())
        .pos(Pos::new(HPos::Center, VPos::Center));
    for (k, &(ok, total)) in counts.iter().enumerate() {
        if total == 0 {
            continue;
        }
        let (i, j) = (k % nx, k / nx);
        let share = f64::from(ok) / f64::from(total);
        let color = share_color(share);
        let (a, b) = (px(i, j), px(i + 1, j + 1));
        area.draw(&Rectangle::new([(a.0, b.1), (b.0, a.1)], color.filled()))?;
        if write {
            let lum = 0.299 * f64::from(color.0)
                + 0.587 * f64::from(color.1)
                + 0.114 * f64::from(color.2);
            let ink = if lum < 140.0 { WHITE } else { BLACK };
            let label = percent(ok as usize, total as usize);
            area.draw_text(
                &label,
                &text.color(&ink),
                ((a.0 + b.0) / 2, (a.1 + b.1) / 2),
            )?;
        }
    }
    Ok(())
}

/// The colour scale of a binned success map, from `top` to `bottom` (pixel rows of the
/// backend, those of the plotting areas).
fn share_scale(area: &Area<'_>, top: i32, bottom: i32) -> DResult<()> {
    let base = area.get_base_pixel().1;
    let (top, bottom) = (top - base, bottom - base);
    let (x0, x1) = (24, 52);
    let h = (bottom - top).max(1);
    for y in top..bottom {
        let share = f64::from(bottom - y) / f64::from(h);
        area.draw(&Rectangle::new(
            [(x0, y), (x1, y + 1)],
            share_color(share).filled(),
        ))?;
    }
    area.draw(&Rectangle::new(
        [(x0, top), (x1, bottom)],
        BLACK.stroke_width(1),
    ))?;
    let text = TextStyle::from((FONT, TICK_FONT).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    for k in 0..=4 {
        let y = bottom - h * k / 4;
        area.draw(&PathElement::new(
            vec![(x1, y), (x1 + 6, y)],
            BLACK.stroke_width(1),
        ))?;
        area.draw_text(&format!("{} %", 25 * k), &text, (x1 + 10, y))?;
    }
    let title = TextStyle::from((FONT, TICK_FONT).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Bottom));
    area.draw_text("share ok", &title, (x0 - 8, top - 14))
}

#[cfg(test)]
mod tests {
    use super::*;
    use puma_messages::{State, Tick, TickMode, Voltage, NO_SEQ};
    use puma_model::trajectory::ReferenceSample;
    use puma_model::{Vec3, Vec6};
    use puma_record::record::{RunMeta, TickRecord};
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// A fresh, empty directory under the system temp dir.
    fn temp_dir(name: &str) -> PathBuf {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let dir = std::env::temp_dir().join(format!(
            "puma-plots-{name}-{}-{n}-{nanos}",
            std::process::id()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn tick(seq: u64, q_d: [f64; 6], x_d: Option<[f64; 3]>) -> Tick {
        let reference = ReferenceSample {
            q: Vec6::from(q_d),
            qd: Vec6::zeros(),
            qdd: Vec6::zeros(),
            cartesian: x_d.map(Vec3::from),
        };
        Tick::new(seq, TickMode::Run, seq * 1_000_000, &reference)
    }

    fn state(seq: u64, q: [f64; 6], v: [f64; 6]) -> State {
        // SAFETY: `State` is a `#[repr(C)]` wire sample made of integers and floats only (no
        // pointers, references, enums or bools), so all-zero bytes are a valid value. Zeroing
        // and setting the fields used here keeps the tests independent of the sample's other
        // fields.
        let mut s: State = unsafe { std::mem::zeroed() };
        s.seq = seq;
        s.applied_voltage_seq = if seq == 0 { NO_SEQ } else { seq - 1 };
        s.q = q;
        s.v_applied = v;
        s
    }

    fn meta(controller: ControllerKind, cartesian: bool) -> RunMeta {
        RunMeta {
            scenario: "test".into(),
            controller,
            mode: "inprocess".into(),
            dt_s: 1e-3,
            seed: 1,
            cartesian,
        }
    }

    /// `n` ticks with `f(k) = (q_d, q, v)`.
    fn record(
        controller: ControllerKind,
        cartesian: bool,
        n: u64,
        f: impl Fn(u64) -> ([f64; 6], [f64; 6], [f64; 6]),
    ) -> RunRecord {
        let mut r = RunRecord::with_capacity(meta(controller, cartesian), n as usize);
        for k in 0..n {
            let (q_d, q, v) = f(k);
            let x_d = cartesian.then_some([0.35 + 1e-4 * k as f64, 0.2, 1.1]);
            let mut voltage = Voltage::zeroed(k, controller);
            voltage.v = v;
            r.ticks.push(TickRecord {
                tick: tick(k, q_d, x_d),
                state: state(k, q, v),
                voltage: Some(voltage),
                withheld: false,
            });
        }
        r
    }

    fn smooth(controller: ControllerKind, cartesian: bool, n: u64) -> RunRecord {
        record(controller, cartesian, n, |k| {
            let t = k as f64 * 1e-3;
            let q_d = [0.1 * t, 0.2 * t, -0.1 * t, 0.3 * t, 0.0, 0.5 * t];
            let mut q = q_d;
            for (j, x) in q.iter_mut().enumerate() {
                *x -= 1e-4 * (j as f64 + 1.0) * (-t).exp();
            }
            let v = [t.sin(), t.cos(), 2.0 * t, -t, 0.5, 3.0 * t.sin()];
            (q_d, q, v)
        })
    }

    fn assert_pngs(paths: &[PathBuf], names: &[&str]) {
        let got: Vec<_> = paths
            .iter()
            .map(|p| p.file_name().unwrap().to_str().unwrap().to_string())
            .collect();
        assert_eq!(got, names);
        for p in paths {
            let bytes = std::fs::read(p).unwrap();
            assert!(bytes.len() > 1000, "{} is too small", p.display());
            assert_eq!(
                &bytes[..8],
                b"\x89PNG\r\n\x1a\n",
                "{} is not a PNG",
                p.display()
            );
        }
    }

    #[test]
    fn run_plots_are_written_as_png() {
        let dir = temp_dir("run");
        let r = smooth(ControllerKind::Ansmc, false, 40);
        let paths = plot_run(&r, &dir).unwrap();
        assert_pngs(&paths, &["joints.png", "errors.png", "voltages.png"]);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn cartesian_and_compare_plots_are_written_as_png() {
        let dir = temp_dir("cartesian");
        let a = smooth(ControllerKind::Ansmc, true, 40);
        let b = smooth(ControllerKind::Smc, true, 30);
        let paths = plot_run(&a, &dir).unwrap();
        assert_pngs(
            &paths,
            &[
                "joints.png",
                "errors.png",
                "voltages.png",
                "butterfly.png",
                "cartesian_error.png",
            ],
        );
        let paths = plot_compare(&b, &a, &dir).unwrap();
        assert_pngs(
            &paths,
            &[
                "compare-voltages.png",
                "compare-errors.png",
                "compare-butterfly.png",
            ],
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn constant_signals_do_not_panic() {
        let dir = temp_dir("constant");
        let r = record(ControllerKind::Smc, true, 20, |_| {
            ([0.5; 6], [0.5; 6], [0.0; 6])
        });
        assert_eq!(plot_run(&r, &dir).unwrap().len(), 5);
        assert_eq!(plot_compare(&r, &r, &dir).unwrap().len(), 3);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn empty_and_single_tick_records_give_valid_plots() {
        let dir = temp_dir("empty");
        for n in [0, 1] {
            let r = smooth(ControllerKind::Ansmc, true, n);
            let paths = plot_run(&r, &dir).unwrap();
            assert_eq!(paths.len(), 5);
            assert_pngs(&paths[..1], &["joints.png"]);
            plot_compare(&r, &r, &dir).unwrap();
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn nan_and_huge_values_do_not_panic() {
        let dir = temp_dir("nan");
        let r = record(ControllerKind::Ansmc, true, 50, |k| {
            let x = match k % 7 {
                0 => f64::NAN,
                1 => 1e300,
                2 => -f64::MAX,
                3 => f64::INFINITY,
                _ => k as f64,
            };
            ([x; 6], [0.1; 6], [x; 6])
        });
        assert_eq!(plot_run(&r, &dir).unwrap().len(), 5);
        let all_nan = record(ControllerKind::Smc, false, 10, |_| {
            ([f64::NAN; 6], [f64::NAN; 6], [f64::NAN; 6])
        });
        assert_eq!(plot_run(&all_nan, &dir).unwrap().len(), 3);
        assert_eq!(plot_compare(&all_nan, &r, &dir).unwrap().len(), 3);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn missing_directory_is_an_error() {
        let dir = temp_dir("missing").join("does-not-exist");
        let r = smooth(ControllerKind::Ansmc, false, 5);
        assert!(matches!(plot_run(&r, &dir), Err(PlotError::Io { .. })));
    }

    #[test]
    fn a_failed_save_is_named_in_the_operating_system_s_words() {
        for text in [
            r#"Drawing backend error: ImageError(IoError(Custom { kind: Other, error: "No space left on device (os error 28)" }))"#,
            r#"Drawing backend error: ImageError(IoError(Os { code: 28, kind: StorageFull, message: "No space left on device" }))"#,
        ] {
            let e = os_error_in(text).expect(text);
            assert_eq!(e.raw_os_error(), Some(28));
        }
        assert!(os_error_in("font not found").is_none());
    }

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

    /// One series of a comparison: per sample, the time and six values.
    type Rows = Vec<(f64, [f64; 6])>;

    /// Samples of a replay comparison, 1 kHz over `secs` s: `(t, recorded, replayed)` from `f`.
    fn replay_rows(secs: f64, f: impl Fn(f64) -> ([f64; 6], [f64; 6])) -> (Rows, Rows) {
        let n = (secs * 1e3).round() as usize + 1;
        (0..n)
            .map(|k| {
                let t = k as f64 * 1e-3;
                let (a, b) = f(t);
                ((t, a), (t, b))
            })
            .unzip()
    }

    /// Voltages like a controller's: smooth, with some chatter on joints 4-6.
    fn command(t: f64) -> [f64; 6] {
        let chatter = |k: f64| if ((t * 1e3) as u64) % 2 == 0 { k } else { -k };
        [
            2.0 * (1.5 * t).sin(),
            -1.0 + 0.5 * t,
            0.8 * (3.0 * t).cos(),
            0.3 + chatter(0.4),
            -0.2 + chatter(0.05) + 0.1 * t,
            0.5 * (t * 2.0).sin() + chatter(0.02),
        ]
    }

    fn compare(dir: &Path, file: &str, rows: &(Rows, Rows), show_difference: bool) -> PathBuf {
        let path = plot_comparison(
            "test · replay of the recorded states · motor voltages",
            "u (V)",
            JointSeries {
                label: "recorded command",
                points: &rows.0,
            },
            JointSeries {
                label: "replayed command",
                points: &rows.1,
            },
            show_difference,
            dir,
            file,
        )
        .unwrap();
        assert_eq!(path, dir.join(file));
        let bytes = std::fs::read(&path).unwrap();
        assert!(bytes.len() > 20_000, "{} is too small", path.display());
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
        path
    }

    #[test]
    fn comparison_plots_are_written_as_png() {
        let dir = temp_dir("replay");
        // (a) Identical.
        let same = replay_rows(2.0, |t| (command(t), command(t)));
        compare(&dir, "replay_identical.png", &same, true);
        compare(&dir, "replay_identical_no_diff.png", &same, false);
        // (b) Different after t = 1 s: by 1e-12 V (joint 1), not at all (joint 2), by an offset
        // (joint 3), by a sign flip of the chatter (joint 4), by a drift (joints 5, 6).
        let differ = replay_rows(2.0, |t| {
            let rec = command(t);
            let mut rep = rec;
            if t > 1.0 {
                rep[0] += 1e-12;
                rep[2] += 0.3;
                rep[3] = 0.6 - rep[3];
                rep[4] += 0.02 * (t - 1.0);
                rep[5] *= 1.0 + 1e-6;
            }
            (rec, rep)
        });
        compare(&dir, "replay_differ.png", &differ, true);
        // (c) Corrupted commands: NaN and infinities in the replay (and one in the recording).
        let corrupted = replay_rows(2.0, |t| {
            let rec = command(t);
            let mut rep = rec;
            let k = (t * 1e3).round() as u64;
            if k % 97 == 0 {
                rep[1] = f64::NAN;
            }
            if (500..=520).contains(&k) {
                rep = [f64::NAN; 6];
            }
            if k == 1500 {
                rep[2] = f64::INFINITY;
                rep[3] = f64::NEG_INFINITY;
            }
            let mut rec = rec;
            if k == 1200 {
                rec[5] = f64::NAN;
            }
            (rec, rep)
        });
        compare(&dir, "replay_nan.png", &corrupted, true);
        // Degenerate: nothing at all, a single sample, everything NaN.
        let empty = (Vec::new(), Vec::new());
        plot_comparison(
            "empty",
            "u (V)",
            JointSeries {
                label: "a",
                points: &empty.0,
            },
            JointSeries {
                label: "b",
                points: &empty.1,
            },
            true,
            &dir,
            "empty.png",
        )
        .unwrap();
        let one = replay_rows(0.0, |t| (command(t), command(t)));
        compare(&dir, "one.png", &one, true);
        let all_nan = replay_rows(0.1, |_| ([f64::NAN; 6], [f64::INFINITY; 6]));
        compare(&dir, "all_nan.png", &all_nan, true);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_difference_of_1e_12_is_not_zero() {
        let rows = replay_rows(2.0, |t| {
            let v = command(t);
            let mut w = v;
            if t > 1.0 {
                w[0] += 1e-12;
            }
            (v, w)
        });
        let (rec, rep) = (
            JointSeries {
                label: "recorded",
                points: &rows.0,
            },
            JointSeries {
                label: "replayed",
                points: &rows.1,
            },
        );
        let d = reduce_joints(
            differences(&rec, &rep),
            sample_time_range(&[&rows.0, &rows.1]),
        );
        let (lo, hi) = d[0].bounds.unwrap();
        assert!(lo >= 0.0 && (hi - 1e-12).abs() < 1e-15);
        let range = padded_range(Some((lo.min(0.0), hi.max(0.0))));
        assert!(
            range.0 < 0.0 && range.1 > hi && range.1 < 2e-12,
            "{range:?}"
        );
        let caption = diff_caption(&d[0], Some("V"));
        assert_eq!(
            caption,
            "Δ ≠ 0 from t = 1.001 s · max |Δ| = 1e-12 V at t = 1.001 s"
        );
        assert_eq!(
            diff_caption(&d[1], Some("V")),
            "identical: Δ = 0 at all 2001 samples compared"
        );
        assert_eq!(short_number(0.30000000001), "0.3");
        assert_eq!(short_number(-4.7381e-7), "-4.738e-7");
        assert_eq!(short_number(1234.6), "1235");
        assert_eq!(unit_of("u (V)"), Some("V"));
        assert_eq!(unit_of("q"), None);
    }

    #[test]
    fn long_comparisons_are_reduced_to_fixed_size() {
        // 2 million samples of a chattering signal with one spike and some NaN.
        let n = 2_000_000usize;
        let mut r = Reduced::new((0.0, n as f64 * 1e-3), crate::online::ENVELOPE_BUCKETS);
        for k in 0..n {
            let t = k as f64 * 1e-3;
            let v = match k {
                1_234_567 => 50.0,
                k if k % 100_003 == 0 => f64::NAN,
                k if k % 2 == 0 => 1.0,
                _ => -1.0,
            };
            r.push(t, v);
        }
        let pts = r.points();
        assert!(
            pts.len() <= 6 * crate::online::ENVELOPE_BUCKETS,
            "{}",
            pts.len()
        );
        assert_eq!(r.bounds, Some((-1.0, 50.0)));
        assert_eq!(r.peak, Some((1_234_567.0 * 1e-3, 50.0)));
        assert!(pts.iter().any(|p| p.1 == 50.0));
        assert_eq!(r.non_finite, 20);
        assert_eq!(non_finite_spans(&[&r]).len(), 20);
        // Time order, NaN breaks included.
        assert!(pts.windows(2).all(|w| w[0].0 <= w[1].0));
        assert!(pts.iter().any(|p| p.1.is_nan()));
    }

    /// A deterministic uniform generator in [0, 1) (SplitMix64).
    struct Uniform(u64);

    impl Uniform {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// One synthetic run: the varied keys and the outcome.
    struct Run {
        controller: &'static str,
        delta_m: f64,
        disturbance: f64,
        eta: f64,
        status: &'static str,
        rms: f64,
    }

    /// `n` runs per controller (ANSMC, SMC): `plant.delta_m` uniform in [-0.3, 0.5],
    /// `plant.disturbance_scale` uniform in [0, 3], `controller.ansmc.eta` from [10, 20, 30];
    /// the worst RMS error grows with both, the SMC's is larger; some runs saturate, diverge (a
    /// huge or NaN error) or have an unstable gain (NaN).
    fn synthetic_sweep(n: usize) -> Vec<Run> {
        let mut u = Uniform(7);
        let mut runs = Vec::with_capacity(2 * n);
        for k in 0..n {
            let delta_m = -0.3 + 0.8 * u.next();
            let disturbance = 3.0 * u.next();
            let eta = [10.0, 20.0, 30.0][k % 3];
            for controller in ["ansmc", "smc"] {
                let smc = controller == "smc";
                let noise = (0.6 * (u.next() - 0.5)).exp();
                let mut rms = 4e-5
                    * (1.0 + 4.0 * delta_m.abs())
                    * (1.0 + disturbance)
                    * (20.0 / eta)
                    * noise
                    * if smc { 4.0 } else { 1.0 };
                let mut status = "ok";
                if smc && delta_m > 0.35 && disturbance > 2.0 {
                    status = "diverged";
                    rms = if k % 2 == 0 {
                        f64::NAN
                    } else {
                        10.0 + 1e3 * u.next()
                    };
                } else if disturbance > 2.8 {
                    status = "saturated";
                    rms *= 3.0;
                } else if !smc && eta == 30.0 && delta_m < -0.25 {
                    status = "unstable-gain";
                    rms = f64::NAN;
                }
                runs.push(Run {
                    controller,
                    delta_m,
                    disturbance,
                    eta,
                    status,
                    rms,
                });
            }
        }
        runs
    }

    fn assert_png(path: &Path, min_bytes: usize) {
        let bytes = std::fs::read(path).unwrap();
        assert!(bytes.len() > min_bytes, "{} is too small", path.display());
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
    }

    fn axis_points(runs: &[Run], x: impl Fn(&Run) -> f64) -> Vec<SweepPoint<'static>> {
        runs.iter()
            .map(|r| SweepPoint {
                controller: r.controller,
                x: x(r),
                y: r.rms,
                status: r.status,
            })
            .collect()
    }

    #[test]
    fn sweep_figures_are_written_as_png() {
        let dir = temp_dir("sweep");
        let runs = synthetic_sweep(500);
        let th = Some((3e-4, "requirement 3e-4 rad"));
        let rms = "worst-joint RMS error (rad)";
        let delta_m = axis_points(&runs, |r| r.delta_m);
        let eta = axis_points(&runs, |r| r.eta);
        let files = [
            plot_sweep_axis(
                "test sweep · worst-joint RMS error over plant.delta_m",
                "plant.delta_m (relative mass error, -)",
                rms,
                &delta_m,
                true,
                th,
                &dir,
                "rms_delta_m.png",
            ),
            plot_sweep_axis(
                "test sweep · worst-joint RMS error over controller.ansmc.eta",
                "controller.ansmc.eta (-)",
                rms,
                &eta,
                true,
                th,
                &dir,
                "rms_eta.png",
            ),
            plot_sweep_axis(
                "test sweep · linear y",
                "plant.delta_m (-)",
                rms,
                &delta_m,
                false,
                None,
                &dir,
                "rms_delta_m_linear.png",
            ),
        ];
        for (f, name) in
            files
                .iter()
                .zip(["rms_delta_m.png", "rms_eta.png", "rms_delta_m_linear.png"])
        {
            let f = f.as_ref().unwrap();
            assert_eq!(*f, dir.join(name));
            assert_png(f, 30_000);
        }
        let map = |x: fn(&Run) -> f64, y: fn(&Run) -> f64| {
            runs.iter()
                .map(|r| SweepPoint {
                    controller: r.controller,
                    x: x(r),
                    y: y(r),
                    status: r.status,
                })
                .collect::<Vec<_>>()
        };
        let f = plot_success_map(
            "test sweep · success map",
            "plant.delta_m (-)",
            "plant.disturbance_scale (-)",
            &map(|r| r.delta_m, |r| r.disturbance),
            &dir,
            "success_delta_m_disturbance.png",
        )
        .unwrap();
        assert_png(&f, 30_000);
        let f = plot_success_map(
            "test sweep · success map over a grid axis",
            "controller.ansmc.eta (-)",
            "plant.delta_m (-)",
            &map(|r| r.eta, |r| r.delta_m),
            &dir,
            "success_eta_delta_m.png",
        )
        .unwrap();
        assert_png(&f, 30_000);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn degenerate_sweeps_give_valid_figures() {
        let dir = temp_dir("sweep-degenerate");
        let p = |controller, x, y, status| SweepPoint {
            controller,
            x,
            y,
            status,
        };
        let cases: [Vec<SweepPoint<'static>>; 5] = [
            Vec::new(),
            vec![p("ansmc", 0.1, 1e-4, "ok")],
            vec![p("smc", f64::NAN, f64::NAN, "diverged"); 10],
            vec![
                p("ansmc", 0.0, 0.0, "ok"),
                p("ansmc", 1.0, -1.0, "ok"),
                p("SMC", 2.0, f64::INFINITY, "diverged"),
                p("pid", 3.0, f64::NEG_INFINITY, "weird"),
                p("pid", f64::INFINITY, 1.0, "ok"),
            ],
            // The same value everywhere.
            vec![p("ansmc", 5.0, 2e-4, "ok"); 20],
        ];
        for (k, points) in cases.iter().enumerate() {
            for log_y in [true, false] {
                let f = plot_sweep_axis(
                    "degenerate",
                    "x (-)",
                    "y (rad)",
                    points,
                    log_y,
                    Some((3e-4, "threshold")),
                    &dir,
                    &format!("axis-{k}-{log_y}.png"),
                )
                .unwrap();
                assert_png(&f, 1000);
            }
            let f = plot_success_map(
                "degenerate",
                "x (-)",
                "y (-)",
                points,
                &dir,
                &format!("map-{k}.png"),
            )
            .unwrap();
            assert_png(&f, 1000);
        }
        let missing = dir.join("does-not-exist");
        assert!(matches!(
            plot_success_map("t", "x", "y", &cases[1], &missing, "m.png"),
            Err(PlotError::Io { .. })
        ));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_million_runs_are_drawn_in_bounded_time() {
        let dir = temp_dir("sweep-million");
        let runs = synthetic_sweep(500_000);
        assert_eq!(runs.len(), 1_000_000);
        let points = axis_points(&runs, |r| r.delta_m);
        let f = plot_sweep_axis(
            "a million runs",
            "plant.delta_m (-)",
            "worst-joint RMS error (rad)",
            &points,
            true,
            Some((3e-4, "requirement 3e-4 rad")),
            &dir,
            "million_axis.png",
        )
        .unwrap();
        assert_png(&f, 30_000);
        let points = axis_points(&runs, |r| r.eta);
        let f = plot_sweep_axis(
            "a million runs over a grid axis",
            "controller.ansmc.eta (-)",
            "worst-joint RMS error (rad)",
            &points,
            true,
            None,
            &dir,
            "million_eta.png",
        )
        .unwrap();
        assert_png(&f, 30_000);
        let points = runs
            .iter()
            .map(|r| SweepPoint {
                controller: r.controller,
                x: r.delta_m,
                y: r.disturbance,
                status: r.status,
            })
            .collect::<Vec<_>>();
        let f = plot_success_map(
            "a million runs · success map",
            "plant.delta_m (-)",
            "plant.disturbance_scale (-)",
            &points,
            &dir,
            "million_map.png",
        )
        .unwrap();
        assert_png(&f, 30_000);
        // Two grid axes: few large cells, their share written in them.
        let points = runs
            .iter()
            .map(|r| SweepPoint {
                controller: r.controller,
                x: r.eta,
                y: (r.delta_m * 5.0).round() / 5.0,
                status: r.status,
            })
            .collect::<Vec<_>>();
        let f = plot_success_map(
            "a million runs · success map over two grid axes",
            "controller.ansmc.eta (-)",
            "plant.delta_m, rounded to 0.2 (-)",
            &points,
            &dir,
            "million_map_grid.png",
        )
        .unwrap();
        assert_png(&f, 30_000);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn sweep_axes_are_tidy() {
        // Log axis over 1e-6 .. 1e-2: labelled at the decades.
        let a = SweepAxis::log(Some((-6.0, -2.0)));
        let labels = a.ticks.iter().map(|t| t.1.as_str()).collect::<Vec<_>>();
        assert_eq!(labels, ["1e-6", "1e-5", "1e-4", "1e-3", "1e-2"]);
        assert!(a.light.len() >= 4 * 8);
        // Over 1e-4 .. 1e-2: at 1, 2, 5 x 10^k.
        let a = SweepAxis::log(Some((-4.0, -2.0)));
        let labels = a.ticks.iter().map(|t| t.1.as_str()).collect::<Vec<_>>();
        assert_eq!(
            labels,
            ["1e-4", "2e-4", "5e-4", "1e-3", "2e-3", "5e-3", "1e-2"]
        );
        // Within a decade: 1, 2, 5 x 10^k.
        let a = SweepAxis::log(Some((2e-4f64.log10(), 9e-4f64.log10())));
        let labels = a.ticks.iter().map(|t| t.1.as_str()).collect::<Vec<_>>();
        assert_eq!(
            labels,
            ["2e-4", "3e-4", "4e-4", "5e-4", "6e-4", "7e-4", "8e-4", "9e-4"]
        );
        // Plain numbers when they are all short.
        let a = SweepAxis::log(Some((1e-3f64.log10(), 0.5f64.log10())));
        let labels = a.ticks.iter().map(|t| t.1.as_str()).collect::<Vec<_>>();
        assert_eq!(
            labels,
            ["0.001", "0.002", "0.005", "0.01", "0.02", "0.05", "0.1", "0.2", "0.5"]
        );
        // A grid: labelled at its values.
        let g = grid_of([10.0, 20.0, 30.0, 10.0, 20.0, 30.0].into_iter()).unwrap();
        assert_eq!(g.values, [10.0, 20.0, 30.0]);
        assert_eq!(g.gap, 10.0);
        assert_eq!(g.index(20.0), Some(1));
        let a = SweepAxis::grid(g);
        assert_eq!(
            a.ticks.iter().map(|t| t.1.as_str()).collect::<Vec<_>>(),
            ["10", "20", "30"]
        );
        let labels = grid_labels(&[-0.2, 0.0, 0.25]);
        assert_eq!(
            labels.iter().map(|t| t.1.as_str()).collect::<Vec<_>>(),
            ["-0.20", "0.00", "0.25"]
        );
        // Random values are no grid, nor are a few values taken once each.
        assert!(grid_of((0..100).map(|k| k as f64 * 0.37)).is_none());
        assert!(grid_of([1.0, 2.0, 3.0].into_iter()).is_none());
        // The jitter stays in its strip and is deterministic.
        let g = grid_of([10.0, 20.0, 30.0, 10.0, 20.0, 30.0].into_iter()).unwrap();
        for i in 0..1000 {
            let x = strip_x(&g, 1, 0, 2, Some(i));
            assert!(x > 15.0 && x < 20.0, "{x}");
            assert_eq!(x, strip_x(&g, 1, 0, 2, Some(i)));
        }
        // Pinned runs.
        let s = YScale { log: true };
        assert_eq!(s.place(f64::NAN, (-5.0, -2.0)), YAt::Top);
        assert_eq!(s.place(0.0, (-5.0, -2.0)), YAt::Bottom);
        assert_eq!(s.place(1e3, (-5.0, -2.0)), YAt::Top);
        assert_eq!(s.place(1e-4, (-5.0, -2.0)), YAt::In(-4.0));
        assert_eq!(count(1_000_000), "1\u{2009}000\u{2009}000");
        assert_eq!(percent(999, 1000), "99.9 %");
        assert_eq!(percent(9999, 10000), "99.9 %");
        // Marker keys round-trip.
        for at in [(0, 0), (-12, 900), (1599, -3)] {
            assert_eq!(
                marker_of_key(marker_key(LAYER_TOP, 3, at)),
                (LAYER_TOP, 3, at)
            );
        }
    }
}
