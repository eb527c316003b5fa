//! The figures of one run, like the paper's: desired vs actual joint positions, tracking errors,
//! motor voltages and, for Cartesian runs, the wrist-centre path and its error, drawn from the
//! run's [`PlotEnvelope`].

use std::path::{Path, PathBuf};

use puma_model::{Puma560, N_JOINTS};
use puma_record::record::RunRecord;

use super::{controller_label, error_unit, path_bounds, scaled, time_range, Figures};
use crate::draw::legend::LegendEntry;
use crate::draw::line::Line;
use crate::draw::panel::{grid_figure, path_figure, single_figure, Panel};
use crate::draw::render::{check_dir, PlotError};
use crate::draw::style::LineStyle;
use crate::online::{PlotEnvelope, Series, XyPath};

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

    let path = dir.join("joints.png");
    let r = joints_figure(&path, env, &who, t_range);
    figures.keep(path, r);

    let path = dir.join("errors.png");
    let r = errors_figure(&path, env, &who, t_range);
    figures.keep(path, r);

    let path = dir.join("voltages.png");
    let r = voltages_figure(&path, env, &who, t_range);
    figures.keep(path, r);

    if meta.cartesian {
        let path = dir.join("butterfly.png");
        let r = butterfly_figure(&path, env, &who);
        figures.keep(path, r);

        let path = dir.join("cartesian_error.png");
        let r = cartesian_error_figure(&path, env, &who, t_range);
        figures.keep(path, r);
    }
    figures
}

/// `joints.png`: desired vs actual joint positions.
fn joints_figure(
    path: &Path,
    env: &PlotEnvelope,
    who: &str,
    t_range: (f64, f64),
) -> Result<(), PlotError> {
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
    grid_figure(
        path,
        &format!("{who} · desired vs actual joint positions"),
        &legend,
        &panels,
        t_range,
    )
}

/// `errors.png`: the tracking errors, in mrad when they are small.
fn errors_figure(
    path: &Path,
    env: &PlotEnvelope,
    who: &str,
    t_range: (f64, f64),
) -> Result<(), PlotError> {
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
    grid_figure(
        path,
        &format!("{who} · joint tracking errors"),
        &legend,
        &panels,
        t_range,
    )
}

/// `voltages.png`: the applied voltages.
fn voltages_figure(
    path: &Path,
    env: &PlotEnvelope,
    who: &str,
    t_range: (f64, f64),
) -> Result<(), PlotError> {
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
    grid_figure(
        path,
        &format!("{who} · motor voltages"),
        &legend,
        &panels,
        t_range,
    )
}

/// `butterfly.png`: the desired and the actual wrist-centre paths in the x-y plane.
fn butterfly_figure(path: &Path, env: &PlotEnvelope, who: &str) -> Result<(), PlotError> {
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
    path_figure(
        path,
        &format!("{who} · wrist-centre path, x-y plane"),
        &legend,
        lines,
        path_bounds(&[(env, XyPath::Actual), (env, XyPath::Desired)]),
    )
}

/// `cartesian_error.png`: the wrist-centre distance |x_d - x| over time.
fn cartesian_error_figure(
    path: &Path,
    env: &PlotEnvelope,
    who: &str,
    t_range: (f64, f64),
) -> Result<(), PlotError> {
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
    single_figure(
        path,
        &format!("{who} · wrist-centre position error"),
        &legend,
        &panel,
        t_range,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figures::compare_runs::plot_compare;
    use crate::figures::testing::{assert_pngs, record, smooth, temp_dir};
    use puma_messages::ControllerKind;

    #[test]
    fn run_plots_are_written_as_png() {
        let dir = temp_dir("run");
        let r = smooth(ControllerKind::Ansmc, false, 40);
        let paths = plot_run(&r, &dir).unwrap();
        assert_pngs(&paths, &["joints.png", "errors.png", "voltages.png"]);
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
}
