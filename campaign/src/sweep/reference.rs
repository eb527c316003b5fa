//! The reference the streamed aggregates are checked against: the printed summary and the
//! figures' points as they were computed before the sweep streamed, from every row in memory
//! (the code of `summary.rs` and `figures.rs` then, unchanged but for its names).

use super::row::num;
use super::{counts, tracks, Counts, Row, Status};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// The printed summary: counts per controller, then, per varied axis, the share of runs that
/// tracked in each part of its range.
pub(super) fn summary_text(columns: &[String], rows: &[Row], tracking_rms_rad: f64) -> String {
    let mut s = String::new();
    let counts = counts(rows, tracking_rms_rad);
    counts_table(&mut s, &counts, tracking_rms_rad);
    let controllers: Vec<&String> = counts.keys().filter(|k| *k != "all").collect();
    for (i, col) in columns.iter().enumerate() {
        axis_table(&mut s, i, col, rows, &controllers, tracking_rms_rad);
    }
    s
}

/// The counts per controller (every key of `counts` but `all`), one line each under a header.
fn counts_table(s: &mut String, counts: &BTreeMap<String, Counts>, tracking_rms_rad: f64) {
    let _ = writeln!(
        s,
        "{:<10} {:>8} {:>8} {:>10} {:>9} {:>14} {:>14}   (tracked: ok and worst-joint RMS <= {tracking_rms_rad:e} rad)",
        "controller", "runs", "ok", "saturated", "diverged", "unstable-gain", "tracked"
    );
    for (name, c) in counts.iter().filter(|(k, _)| *k != "all") {
        let g = |k: &str| c.status.get(k).copied().unwrap_or(0);
        let _ = writeln!(
            s,
            "{:<10} {:>8} {:>8} {:>10} {:>9} {:>14} {:>8} ({:>3.0}%)",
            name.to_uppercase(),
            c.runs,
            g("ok"),
            g("saturated"),
            g("diverged"),
            g("unstable-gain"),
            c.tracked,
            100.0 * c.tracked as f64 / c.runs.max(1) as f64
        );
    }
}

/// The share of runs that tracked along the varied axis `i` (`col`), per controller: a numeric
/// axis by its values or its range in five parts, a text axis by its values.
fn axis_table(
    s: &mut String,
    i: usize,
    col: &str,
    rows: &[Row],
    controllers: &[&String],
    tracking_rms_rad: f64,
) {
    let xs: Vec<Option<f64>> = rows.iter().map(|r| r.values[i].parse().ok()).collect();
    let finite: Vec<f64> = xs
        .iter()
        .flatten()
        .copied()
        .filter(|x| x.is_finite())
        .collect();
    let (Some(lo), Some(hi)) = (
        finite.iter().copied().reduce(f64::min),
        finite.iter().copied().reduce(f64::max),
    ) else {
        text_axis_table(s, i, col, rows, controllers, tracking_rms_rad);
        return;
    };
    let bins = bins(&finite, lo, hi);
    axis_header(s, col, controllers);
    for (bi, (a, z, label)) in bins.iter().enumerate() {
        let last = bi + 1 == bins.len();
        axis_line(s, label, controllers, |c| {
            let inside = rows
                .iter()
                .zip(&xs)
                .filter(|(r, x)| r.controller == c && x.is_some_and(|x| in_bin(x, *a, *z, last)))
                .map(|(r, _)| r);
            tracked_among(inside, tracking_rms_rad)
        });
    }
}

/// A text axis (e.g. controller.ansmc.friction_feedforward = ["none", "desired"]): by its
/// values; nothing for an axis of no value or of more than 8.
fn text_axis_table(
    s: &mut String,
    i: usize,
    col: &str,
    rows: &[Row],
    controllers: &[&String],
    tracking_rms_rad: f64,
) {
    let mut distinct: Vec<&str> = rows
        .iter()
        .map(|r| r.values[i].as_str())
        .filter(|v| !v.is_empty())
        .collect();
    distinct.sort_unstable();
    distinct.dedup();
    if distinct.is_empty() || distinct.len() > 8 {
        return;
    }
    axis_header(s, col, controllers);
    for v in distinct {
        axis_line(s, v, controllers, |c| {
            let inside = rows
                .iter()
                .filter(|r| r.controller == c && r.values[i] == v);
            tracked_among(inside, tracking_rms_rad)
        });
    }
}

/// The parts of a numeric axis whose finite values are `finite` (from `lo` to `hi`): a grid
/// axis by its values (8 at most), a range in five equal parts; (from, to, label) each.
fn bins(finite: &[f64], lo: f64, hi: f64) -> Vec<(f64, f64, String)> {
    let mut distinct: Vec<f64> = finite.to_vec();
    distinct.sort_by(f64::total_cmp);
    distinct.dedup();
    if distinct.len() <= 8 {
        distinct.iter().map(|v| (*v, *v, num(*v))).collect()
    } else {
        (0..5)
            .map(|b| {
                let a = lo + (hi - lo) * b as f64 / 5.0;
                let z = lo + (hi - lo) * (b + 1) as f64 / 5.0;
                (a, z, format!("{a:.3}..{z:.3}"))
            })
            .collect()
    }
}

/// Whether `x` is in the part from `a` to `z` (a value, or a range whose end only the `last`
/// part includes).
fn in_bin(x: f64, a: f64, z: f64, last: bool) -> bool {
    if a == z {
        x == a
    } else {
        x >= a && (x < z || (last && x <= z))
    }
}

/// The header of an axis's table: its name, then the controllers.
fn axis_header(s: &mut String, col: &str, controllers: &[&String]) {
    let _ = writeln!(s, "\ntracked, by {col}:");
    let _ = write!(s, "  {:<22}", col);
    for c in controllers {
        let _ = write!(s, " {:>12}", c.to_uppercase());
    }
    s.push('\n');
}

/// One line of an axis's table: `label`, then `share` of each controller.
fn axis_line(s: &mut String, label: &str, controllers: &[&String], share: impl Fn(&str) -> String) {
    let _ = write!(s, "  {label:<22}");
    for c in controllers {
        let share = share(c.as_str());
        let _ = write!(s, " {share:>12}");
    }
    s.push('\n');
}

/// The share of `runs` that tracked, as the summary prints it.
fn tracked_among<'a>(runs: impl Iterator<Item = &'a Row>, tracking_rms_rad: f64) -> String {
    let (mut n, mut t) = (0u64, 0u64);
    for r in runs {
        n += 1;
        t += u64::from(tracks(r, tracking_rms_rad));
    }
    tracked_share(t, n)
}

/// `t` tracked of `n` runs, as the summary prints it (`-` for none).
fn tracked_share(t: u64, n: u64) -> String {
    if n == 0 {
        "-".to_string()
    } else {
        format!("{:.0}% of {n}", 100.0 * t as f64 / n as f64)
    }
}

/// The points of `rms_over_<column i>.png` as (controller, x, y, status), or `None` for an
/// axis of no number or one value.
pub(super) fn axis_points(
    rows: &[Row],
    i: usize,
    tracking_rms_rad: f64,
) -> Option<Vec<(String, f64, f64, &'static str)>> {
    let x = axis(rows, i);
    let mut distinct: Vec<f64> = x.iter().copied().filter(|v| !v.is_nan()).collect();
    distinct.sort_by(f64::total_cmp);
    distinct.dedup();
    if distinct.len() < 2 {
        return None;
    }
    let status_of = |r: &Row| -> &'static str {
        if r.status == Status::Ok && !tracks(r, tracking_rms_rad) {
            "ok"
        } else {
            r.status.name()
        }
    };
    Some(
        rows.iter()
            .zip(x)
            .map(|(r, x)| {
                let y = r.summary.map_or(f64::NAN, |m| m.worst_rms());
                (r.controller.clone(), x, y, status_of(r))
            })
            .collect(),
    )
}

/// The points of `success_map.png`.
pub(super) fn map_points(
    rows: &[Row],
    tracking_rms_rad: f64,
) -> Vec<(String, f64, f64, &'static str)> {
    let (x, y) = (axis(rows, 0), axis(rows, 1));
    rows.iter()
        .enumerate()
        .map(|(k, r)| {
            let status = if tracks(r, tracking_rms_rad) {
                "ok"
            } else if r.status == Status::Ok {
                "untracked"
            } else {
                r.status.name()
            };
            (r.controller.clone(), x[k], y[k], status)
        })
        .collect()
}

/// The values of axis `i` of every row as numbers (NaN: not a number).
fn axis(rows: &[Row], i: usize) -> Vec<f64> {
    rows.iter()
        .map(|r| r.values[i].parse::<f64>().unwrap_or(f64::NAN))
        .collect()
}
