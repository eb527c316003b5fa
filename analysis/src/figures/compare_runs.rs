//! Two runs of one scenario (e.g. ANSMC vs SMC) side by side on the same axes: their voltages,
//! their tracking errors and, if either is Cartesian, their wrist-centre paths.

use std::path::{Path, PathBuf};

use puma_messages::ControllerKind;
use puma_model::{Puma560, N_JOINTS};
use puma_record::record::RunRecord;

use super::{controller_label, error_unit, path_bounds, scaled, time_range, Figures};
use crate::draw::legend::LegendEntry;
use crate::draw::line::Line;
use crate::draw::panel::{grid_figure, path_figure, Panel};
use crate::draw::render::{check_dir, PlotError};
use crate::draw::style::LineStyle;
use crate::online::{PlotEnvelope, Series, XyPath};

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
    let legend = runs
        .iter()
        .map(|r| LegendEntry {
            label: r.label.clone(),
            style: r.style,
        })
        .collect::<Vec<_>>();
    let mut figures = Figures::default();

    let path = dir.join("compare-voltages.png");
    let r = voltages_figure(&path, &runs, &who, &legend, t_range);
    figures.keep(path, r);

    let path = dir.join("compare-errors.png");
    let r = errors_figure(&path, &runs, &who, &legend, t_range);
    figures.keep(path, r);

    if ma.cartesian || mb.cartesian {
        let path = dir.join("compare-butterfly.png");
        let r = butterfly_figure(&path, &runs, &who);
        figures.keep(path, r);
    }
    figures
}

/// The order the runs of a comparison are drawn in, bottom first: the run in the "other"
/// style, then the one in blue.
const DRAW_ORDER: [usize; 2] = [1, 0];

/// `compare-voltages.png`: both runs' applied voltages.
fn voltages_figure(
    path: &Path,
    runs: &[CompareRun<'_>; 2],
    who: &str,
    legend: &[LegendEntry],
    t_range: (f64, f64),
) -> Result<(), PlotError> {
    let panels = (0..N_JOINTS)
        .map(|j| Panel {
            title: Some(format!("joint {}", j + 1)),
            x_desc: "t (s)".into(),
            y_desc: "V (V)".into(),
            lines: DRAW_ORDER
                .iter()
                .map(|&i| Line {
                    points: runs[i].env.points(Series::Voltage(j)),
                    style: runs[i].style,
                })
                .collect(),
        })
        .collect::<Vec<_>>();
    grid_figure(
        path,
        &format!("{who} · motor voltages"),
        legend,
        &panels,
        t_range,
    )
}

/// `compare-errors.png`: both runs' tracking errors, in mrad when they are small.
fn errors_figure(
    path: &Path,
    runs: &[CompareRun<'_>; 2],
    who: &str,
    legend: &[LegendEntry],
    t_range: (f64, f64),
) -> Result<(), PlotError> {
    let (scale, unit) = error_unit(&[runs[0].env, runs[1].env]);
    let panels = (0..N_JOINTS)
        .map(|j| Panel {
            title: Some(format!("joint {}", j + 1)),
            x_desc: "t (s)".into(),
            y_desc: format!("e ({unit})"),
            lines: DRAW_ORDER
                .iter()
                .map(|&i| Line {
                    points: scaled(&runs[i].env.points(Series::Error(j)), scale),
                    style: runs[i].style,
                })
                .collect(),
        })
        .collect::<Vec<_>>();
    grid_figure(
        path,
        &format!("{who} · joint tracking errors e = q_d - q"),
        legend,
        &panels,
        t_range,
    )
}

/// `compare-butterfly.png`: the desired wrist-centre path and both actual paths.
fn butterfly_figure(path: &Path, runs: &[CompareRun<'_>; 2], who: &str) -> Result<(), PlotError> {
    // The desired path of the first run that has one.
    let desired_from = if runs[0].env.has_desired_path() {
        runs[0].env
    } else {
        runs[1].env
    };
    let mut lines = DRAW_ORDER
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
    path_figure(
        path,
        &format!("{who} · wrist-centre path, x-y plane"),
        &legend_path,
        lines,
        bounds,
    )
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figures::run::plot_run;
    use crate::figures::testing::{assert_pngs, smooth, temp_dir};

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
}
