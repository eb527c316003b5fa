//! The figures of a sweep: the worst-joint RMS error over each numeric axis, and the map of
//! the runs that tracked over the first two axes.

use super::{tracks, Row, Status};
use puma_analysis::plots::{self, SweepPoint};
use std::path::{Path, PathBuf};

/// The figures of a sweep in `dir` (`title` names the campaign): the worst-joint RMS error over
/// each numeric axis of at least two values, and with two axes or more the map of the runs that
/// tracked over the first two; the files written and what failed.
pub fn figures(
    title: &str,
    columns: &[String],
    rows: &[Row],
    tracking_rms_rad: f64,
    dir: &Path,
) -> (Vec<PathBuf>, Vec<String>) {
    let (mut wrote, mut failed) = (Vec::new(), Vec::new());
    let mut keep = |r: Result<PathBuf, plots::PlotError>| match r {
        Ok(p) => wrote.push(p),
        Err(e) => failed.push(e.to_string()),
    };
    for (i, col) in columns.iter().enumerate() {
        if let Some(r) = rms_over_axis(title, col, &axis(rows, i), rows, tracking_rms_rad, dir) {
            keep(r);
        }
    }
    if columns.len() >= 2 {
        keep(success_map(title, columns, rows, tracking_rms_rad, dir));
    }
    (wrote, failed)
}

/// The values of axis `i` of every row as numbers (NaN: not a number).
fn axis(rows: &[Row], i: usize) -> Vec<f64> {
    rows.iter()
        .map(|r| r.values[i].parse::<f64>().unwrap_or(f64::NAN))
        .collect()
}

/// `rms_over_<col>.png`: the worst-joint RMS error of every row over axis `col` (values `x`);
/// `None` for an axis of no number or one value, nothing to plot over.
fn rms_over_axis(
    title: &str,
    col: &str,
    x: &[f64],
    rows: &[Row],
    tracking_rms_rad: f64,
    dir: &Path,
) -> Option<Result<PathBuf, plots::PlotError>> {
    let mut distinct: Vec<f64> = x.iter().copied().filter(|v| !v.is_nan()).collect();
    distinct.sort_by(f64::total_cmp);
    distinct.dedup();
    if distinct.len() < 2 {
        // Not numbers, or one value: nothing to plot over.
        return None;
    }
    let status_of = |r: &Row| -> &'static str {
        if r.status == Status::Ok && !tracks(r, tracking_rms_rad) {
            "ok"
        } else {
            r.status.name()
        }
    };
    let points: Vec<SweepPoint> = rows
        .iter()
        .zip(x)
        .map(|(r, x)| SweepPoint {
            controller: r.controller.as_str(),
            x: *x,
            y: r.summary.map_or(f64::NAN, |m| m.worst_rms()),
            status: status_of(r),
        })
        .collect();
    let file = format!("rms_over_{}.png", file_stem(col));
    Some(plots::plot_sweep_axis(
        &format!("{title} · worst-joint RMS error over {col}"),
        col,
        "worst-joint RMS error (rad)",
        &points,
        true,
        Some((tracking_rms_rad, "tracking criterion")),
        dir,
        &file,
    ))
}

/// `success_map.png`: the runs over the first two axes, by whether they tracked.
fn success_map(
    title: &str,
    columns: &[String],
    rows: &[Row],
    tracking_rms_rad: f64,
    dir: &Path,
) -> Result<PathBuf, plots::PlotError> {
    let (x, y) = (axis(rows, 0), axis(rows, 1));
    let points: Vec<SweepPoint> = rows
        .iter()
        .enumerate()
        .map(|(k, r)| SweepPoint {
            controller: r.controller.as_str(),
            x: x[k],
            y: y[k],
            status: if tracks(r, tracking_rms_rad) {
                "ok"
            } else if r.status == Status::Ok {
                "untracked"
            } else {
                r.status.name()
            },
        })
        .collect();
    plots::plot_success_map(
        &format!(
            "{title} · runs that tracked (worst-joint RMS <= {tracking_rms_rad:e} rad, no saturation)"
        ),
        &columns[0],
        &columns[1],
        &points,
        dir,
        "success_map.png",
    )
}

fn file_stem(key: &str) -> String {
    key.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}
