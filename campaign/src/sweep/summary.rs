//! The printed summary of a sweep: the counts per controller, then per varied axis the share
//! of runs that tracked in each part of its range (or by its values), from the on-line
//! [`Aggregates`].

use super::aggregate::{AxisTally, Shares};
use super::row::num;
use super::{Aggregates, Counts, Row};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// No run.
static NONE: Shares = BTreeMap::new();

/// The printed summary of `rows` in memory: [`Aggregates::summary_text`] of them.
pub fn summary_text(columns: &[String], rows: &[Row], tracking_rms_rad: f64) -> String {
    Aggregates::of_rows(columns, rows, tracking_rms_rad).summary_text()
}

impl Aggregates {
    /// The printed summary: counts per controller, then, per varied axis, the share of runs
    /// that tracked in each part of its range (after the second pass, if
    /// [`Aggregates::needs_second_pass`]).
    pub fn summary_text(&self) -> String {
        let mut s = String::new();
        counts_table(&mut s, &self.counts, self.tracking_rms_rad);
        let controllers: Vec<&String> = self.counts.keys().filter(|k| *k != "all").collect();
        for (col, axis) in self.columns.iter().zip(&self.axes) {
            axis_table(&mut s, col, axis, &controllers);
        }
        s
    }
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

/// The share of runs that tracked along the varied axis `col` (its tallies `axis`), per
/// controller: a numeric axis by its values (8 at most) or its range in five parts, a text
/// axis by its values (nothing for one of no value or of more than 8).
fn axis_table(s: &mut String, col: &str, axis: &AxisTally, controllers: &[&String]) {
    let lines: Vec<(String, &Shares)> = match (&axis.bounds, &axis.values, &axis.texts) {
        (Some(_), Some(values), _) => {
            let mut v: Vec<&(f64, Shares)> = values.iter().collect();
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            v.into_iter().map(|(x, sh)| (num(*x), sh)).collect()
        }
        (Some(_), None, _) => axis
            .part_edges()
            .iter()
            .enumerate()
            .map(|(b, (a, z))| {
                (
                    format!("{a:.3}..{z:.3}"),
                    axis.parts.get(b).unwrap_or(&NONE),
                )
            })
            .collect(),
        (None, _, Some(texts)) if !texts.is_empty() => {
            texts.iter().map(|(t, sh)| (t.clone(), sh)).collect()
        }
        (None, _, _) => return,
    };
    axis_header(s, col, controllers);
    for (label, shares) in lines {
        let _ = write!(s, "  {label:<22}");
        for c in controllers {
            let (n, t) = shares.get(c.as_str()).copied().unwrap_or((0, 0));
            let share = tracked_share(t, n);
            let _ = write!(s, " {share:>12}");
        }
        s.push('\n');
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

/// `t` tracked of `n` runs, as the summary prints it (`-` for none).
fn tracked_share(t: u64, n: u64) -> String {
    if n == 0 {
        "-".to_string()
    } else {
        format!("{:.0}% of {n}", 100.0 * t as f64 / n as f64)
    }
}
