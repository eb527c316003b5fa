//! Figures of a run, like the paper's: desired vs actual joint positions, tracking errors,
//! control voltages, the wrist-centre path of the Cartesian (butterfly) reference and its
//! error, side-by-side comparisons of two runs (e.g. ANSMC vs SMC) of one scenario, and the
//! comparison of two per-joint series tick by tick (a replay's commands vs the recorded ones,
//! [`plot_comparison`]).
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

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{register_font, FontStyle};
use puma_model::{Puma560, N_JOINTS};
use puma_runtime::messages::ControllerKind;

use crate::online::{PlotEnvelope, Series, XyPath};
use crate::record::RunRecord;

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
    kind.name().to_uppercase()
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
    let area = chart.plotting_area().strip_coord_spec();
    let (w, h) = area.dim_in_pixel();
    let style = TextStyle::from((FONT, PANEL_TITLE_FONT).into_font())
        .color(&RGBColor(120, 120, 120))
        .pos(Pos::new(HPos::Center, VPos::Center));
    area.draw_text("no data", &style, (w as i32 / 2, h as i32 / 2))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::{RunMeta, TickRecord};
    use puma_model::trajectory::ReferenceSample;
    use puma_model::{Vec3, Vec6};
    use puma_runtime::messages::{State, Tick, TickMode, Voltage, NO_SEQ};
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
}
