//! The on-line aggregates of a sweep ([`Aggregates`]): what `sweep.json`, the printed summary,
//! the figures and `--record-failures` need, gathered row by row in memory that does not grow
//! with the number of runs.
//!
//! Fed the rows in index order ([`Aggregates::push`]), it keeps the counts, per varied axis the
//! lowest and highest finite values, up to 8 distinct values (numbers and texts) with the runs
//! and tracked runs of each controller at each, the figures' sample ([`FigureSample`]) and the
//! first failures. An axis of more than 8 distinct numbers is summarised over five equal parts
//! of its range, known only at the end: those tallies come from a second pass over the rows
//! ([`Aggregates::needs_second_pass`], [`Aggregates::push_second`]), a stream of `results.csv`.

use super::figures::FigureSample;
use super::{tracks, Counts, Row, Status};
use std::collections::BTreeMap;

/// Failed rows (diverged or saturated) kept for `--record-failures`, the first by index.
pub const FAILURES_KEPT: usize = 100;

/// Distinct values an axis is summarised by (more: by five parts of its range).
pub(super) const MAX_VALUES: usize = 8;

/// Per controller: (runs, runs that tracked).
pub(super) type Shares = BTreeMap<String, (u64, u64)>;

/// Count a run of `controller` (tracked or not) in `s`.
fn add_share(s: &mut Shares, controller: &str, tracked: bool) {
    let e = match s.get_mut(controller) {
        Some(e) => e,
        None => s.entry(controller.to_string()).or_default(),
    };
    e.0 += 1;
    e.1 += u64::from(tracked);
}

/// What the summary and the figures need of one varied axis.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct AxisTally {
    /// The lowest and highest finite values.
    pub(super) bounds: Option<(f64, f64)>,
    /// The distinct finite values (equal ones merged as `==` does, keeping the first in total
    /// order: -0.0 before 0.0) and their shares; `None` once there are more than 8.
    pub(super) values: Option<Vec<(f64, Shares)>>,
    /// The distinct non-empty texts and their shares; `None` once there are more than 8.
    pub(super) texts: Option<BTreeMap<String, Shares>>,
    /// Distinct numbers that are not NaN, up to two (a figure needs two).
    pub(super) plotted: Vec<f64>,
    /// The five parts of the range (second pass), their shares.
    pub(super) parts: Vec<Shares>,
}

impl AxisTally {
    fn new() -> Self {
        AxisTally {
            values: Some(Vec::new()),
            texts: Some(BTreeMap::new()),
            ..AxisTally::default()
        }
    }

    /// Count the value `text` of a run of `controller`.
    fn push(&mut self, text: &str, controller: &str, tracked: bool) {
        let x = text.parse::<f64>().ok();
        if let Some(x) = x.filter(|x| x.is_finite()) {
            self.bounds = Some(self.bounds.map_or((x, x), |(l, h)| (l.min(x), h.max(x))));
            if let Some(v) = &mut self.values {
                let full = v.len() >= MAX_VALUES;
                match v.iter_mut().find(|(y, _)| *y == x) {
                    Some((y, s)) => {
                        if x.total_cmp(y).is_lt() {
                            *y = x;
                        }
                        add_share(s, controller, tracked);
                    }
                    None if !full => {
                        let mut s = Shares::new();
                        add_share(&mut s, controller, tracked);
                        v.push((x, s));
                    }
                    None => self.values = None,
                }
            }
        }
        if let Some(x) = x.filter(|x| !x.is_nan()) {
            if self.plotted.len() < 2 && !self.plotted.contains(&x) {
                self.plotted.push(x);
            }
        }
        if let (Some(t), false) = (&mut self.texts, text.is_empty()) {
            let full = t.len() >= MAX_VALUES;
            match t.get_mut(text) {
                Some(s) => add_share(s, controller, tracked),
                None if !full => {
                    let mut s = Shares::new();
                    add_share(&mut s, controller, tracked);
                    t.insert(text.to_string(), s);
                }
                None => self.texts = None,
            }
        }
    }

    /// Whether the summary of this axis needs the second pass: more than 8 distinct numbers.
    fn needs_parts(&self) -> bool {
        self.bounds.is_some() && self.values.is_none()
    }

    /// The five parts of the range: (from, to) each.
    pub(super) fn part_edges(&self) -> Vec<(f64, f64)> {
        let Some((lo, hi)) = self.bounds else {
            return Vec::new();
        };
        (0..5)
            .map(|b| {
                let a = lo + (hi - lo) * b as f64 / 5.0;
                let z = lo + (hi - lo) * (b + 1) as f64 / 5.0;
                (a, z)
            })
            .collect()
    }

    /// Count the value `text` of a run of `controller` in its part of the range.
    fn push_part(&mut self, text: &str, controller: &str, tracked: bool) {
        let Ok(x) = text.parse::<f64>() else { return };
        let edges = self.part_edges();
        if self.parts.len() != edges.len() {
            self.parts = vec![Shares::new(); edges.len()];
        }
        let last = edges.len().saturating_sub(1);
        if let Some(b) = (0..edges.len()).find(|b| in_part(x, edges[*b], *b == last)) {
            add_share(&mut self.parts[b], controller, tracked);
        }
    }
}

/// Whether `x` is in the part `(a, z)` of a range (its end included only in the `last`).
pub(super) fn in_part(x: f64, (a, z): (f64, f64), last: bool) -> bool {
    x >= a && (x < z || (last && x <= z))
}

/// The on-line aggregates of a sweep's rows (see the module).
#[derive(Debug, Clone, PartialEq)]
pub struct Aggregates {
    pub(super) columns: Vec<String>,
    pub(super) tracking_rms_rad: f64,
    pub(super) counts: BTreeMap<String, Counts>,
    pub(super) axes: Vec<AxisTally>,
    pub(super) sample: FigureSample,
    failures: Vec<Row>,
    failed: u64,
}

impl Aggregates {
    /// None yet, of a sweep over the varied `columns` with the tracking criterion
    /// `tracking_rms_rad`.
    pub fn new(columns: &[String], tracking_rms_rad: f64) -> Self {
        Aggregates {
            columns: columns.to_vec(),
            tracking_rms_rad,
            counts: BTreeMap::new(),
            axes: columns.iter().map(|_| AxisTally::new()).collect(),
            sample: FigureSample::new(columns.len()),
            failures: Vec::new(),
            failed: 0,
        }
    }

    /// Of `rows` in memory (both passes).
    pub fn of_rows(columns: &[String], rows: &[Row], tracking_rms_rad: f64) -> Self {
        let mut a = Aggregates::new(columns, tracking_rms_rad);
        rows.iter().for_each(|r| a.push(r));
        if a.needs_second_pass() {
            rows.iter().for_each(|r| a.push_second(r));
        }
        a
    }

    /// Count row `r` (rows come in index order).
    pub fn push(&mut self, r: &Row) {
        let tracked = tracks(r, self.tracking_rms_rad);
        add_count(&mut self.counts, r, tracked);
        for (axis, v) in self.axes.iter_mut().zip(&r.values) {
            axis.push(v, &r.controller, tracked);
        }
        self.sample.push(r, tracked);
        if matches!(r.status, Status::Diverged | Status::Saturated) {
            self.failed += 1;
            if self.failures.len() < FAILURES_KEPT {
                self.failures.push(r.clone());
            }
        }
    }

    /// Whether the summary needs a second pass over the rows ([`Aggregates::push_second`]): an
    /// axis of more than 8 distinct numbers, summarised over five parts of its range.
    pub fn needs_second_pass(&self) -> bool {
        self.axes.iter().any(AxisTally::needs_parts)
    }

    /// Count row `r` again, in the second pass.
    pub fn push_second(&mut self, r: &Row) {
        let tracked = tracks(r, self.tracking_rms_rad);
        for (axis, v) in self.axes.iter_mut().zip(&r.values) {
            if axis.needs_parts() {
                axis.push_part(v, &r.controller, tracked);
            }
        }
    }

    /// The counts, all (`all`) and per controller (`sweep.json`'s `counts`).
    pub fn counts(&self) -> &BTreeMap<String, Counts> {
        &self.counts
    }

    /// The rows counted.
    pub fn rows(&self) -> u64 {
        self.counts.get("all").map_or(0, |c| c.runs)
    }

    /// The first [`FAILURES_KEPT`] rows that diverged or saturated, by index, and how many did.
    pub fn failures(&self) -> (&[Row], u64) {
        (&self.failures, self.failed)
    }

    /// The rows the figures draw.
    pub fn figure_sample(&self) -> &FigureSample {
        &self.sample
    }

    /// The varied columns.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    /// The tracking criterion, rad.
    pub fn tracking_rms_rad(&self) -> f64 {
        self.tracking_rms_rad
    }
}

/// Count row `r` (`tracked` or not) in `m`, all and under its controller.
fn add_count(m: &mut BTreeMap<String, Counts>, r: &Row, tracked: bool) {
    for key in ["all", r.controller.as_str()] {
        let c = match m.get_mut(key) {
            Some(c) => c,
            None => m.entry(key.to_string()).or_insert_with(|| Counts {
                status: Status::ALL
                    .iter()
                    .map(|s| (s.name().to_string(), 0))
                    .collect(),
                ..Counts::default()
            }),
        };
        c.runs += 1;
        *c.status.entry(r.status.name().into()).or_default() += 1;
        c.tracked += u64::from(tracked);
    }
}

/// Counts over `rows`, all and per controller.
pub fn counts(rows: &[Row], tracking_rms_rad: f64) -> BTreeMap<String, Counts> {
    let mut m = BTreeMap::new();
    for r in rows {
        add_count(&mut m, r, tracks(r, tracking_rms_rad));
    }
    m
}
