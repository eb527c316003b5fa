//! `puma-supervisor sweep` and `sweep-merge`: a campaign's in-process runs on a rayon pool,
//! one row each in `results.csv`, their counts in `sweep.json`, and the figures (README,
//! "Campaigns").
//!
//! A run is the in-process runner (`inprocess::run_each`, the code the processes run) with the
//! metrics computed tick by tick in fixed memory ([`OnlineSummary`]), nothing recorded unless
//! asked. Rows are sorted by index and printed so that they read back bit for bit (`{:?}` of an
//! `f64` is its shortest exact form), so `--jobs`, `--shard` and merging never change a byte.

use crate::campaign::{Campaign, RunSpec};
use puma_analysis::metrics::RunSummary;
use puma_analysis::online::OnlineSummary;
use puma_model::N_JOINTS;
use puma_record::record::RunMeta;
use puma_record::schedule::Schedule;
use puma_scenario::ControllerChoice;
use puma_stack::inprocess::{self, EachError};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Status {
    /// Tracked to the end without saturating.
    Ok,
    /// Its error grew past the campaign's `diverged_max_rad` or its state stopped being
    /// finite.
    Diverged,
    /// At least one step had a voltage clipped at the limit.
    Saturated,
    /// The ANSMC learning rate is beyond the stability limit: not run.
    UnstableGain,
}

impl Status {
    /// The name in `results.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Diverged => "diverged",
            Status::Saturated => "saturated",
            Status::UnstableGain => "unstable-gain",
        }
    }

    /// Every status, in the order of the counts.
    pub const ALL: [Status; 4] = [
        Status::Ok,
        Status::Diverged,
        Status::Saturated,
        Status::UnstableGain,
    ];

    fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|x| x.name() == s)
    }
}

/// One row of `results.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Run index.
    pub index: u64,
    /// Control law.
    pub controller: String,
    /// The varied values, as written (TOML values: numbers, strings, arrays).
    pub values: Vec<String>,
    /// How it ended.
    pub status: Status,
    /// The metrics (`None`: not run).
    pub summary: Option<Metrics>,
}

/// The numbers of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Metrics {
    /// RMS error per joint, rad.
    pub rms_rad: [f64; N_JOINTS],
    /// Max error per joint, rad.
    pub max_rad: [f64; N_JOINTS],
    /// Wrist-centre RMS error, mm (Cartesian references).
    pub cartesian_rms_mm: Option<f64>,
    /// Peak |V| per joint.
    pub peak_abs_v: [f64; N_JOINTS],
    /// Share of steps saturated per joint.
    pub saturated_fraction: [f64; N_JOINTS],
    /// Energy summed over the joints, V^2 s.
    pub energy_v2s: f64,
    /// Total variation summed over the joints, V/s.
    pub total_variation_v_per_s: f64,
    /// Ticks run.
    pub ticks: u64,
}

impl Metrics {
    fn of(s: &RunSummary) -> Self {
        Metrics {
            rms_rad: s.tracking.rms_rad,
            max_rad: s.tracking.max_rad,
            cartesian_rms_mm: s.tracking.cartesian_rms_mm,
            peak_abs_v: s.control.peak_abs_v,
            saturated_fraction: s.control.saturated_fraction,
            energy_v2s: s.control.energy_sum(),
            total_variation_v_per_s: s.control.total_variation_sum(),
            ticks: s.ticks,
        }
    }

    /// Worst joint's RMS error, rad.
    pub fn worst_rms(&self) -> f64 {
        worst(&self.rms_rad)
    }

    /// Worst joint's max error, rad.
    pub fn worst_max(&self) -> f64 {
        worst(&self.max_rad)
    }
}

fn worst(v: &[f64; N_JOINTS]) -> f64 {
    // NaN wins: a run that produced one is not a good run.
    v.iter().fold(0.0f64, |m, x| {
        if x.is_nan() || m.is_nan() {
            f64::NAN
        } else {
            m.max(*x)
        }
    })
}

/// Run one row of a campaign (in this thread).
pub fn run_one(c: &Campaign, spec: &RunSpec) -> Result<Row, String> {
    let scenario = c
        .scenario(spec)
        .map_err(|e| format!("run {}: {e}", spec.index))?;
    let values = spec.values.iter().map(value_text).collect();
    let controller = spec.controller.kind().name().to_string();
    if spec.controller == ControllerChoice::Ansmc
        && puma_controller::stability::check(&scenario).is_err()
    {
        return Ok(Row {
            index: spec.index,
            controller,
            values,
            status: Status::UnstableGain,
            summary: None,
        });
    }
    let schedule = Schedule::build(&scenario, &[]);
    let meta = RunMeta::of(&scenario, spec.controller.kind(), "inprocess");
    let mut online = OnlineSummary::new(meta, scenario.nominal_model());
    // Far past the divergence limit: the rest of the run would only cost time.
    let give_up = 10.0 * c.diverged_max_rad;
    let mut blew_up = false;
    let r = inprocess::run_each(&scenario, spec.controller, &schedule, &mut |rec| {
        online.push(rec);
        let far = (0..N_JOINTS).any(|j| {
            let e = rec.tick.q_d[j] - rec.state.q[j];
            !e.is_finite() || e.abs() > give_up
        });
        blew_up |= far;
        Ok::<bool, std::convert::Infallible>(!far)
    });
    let failed = match r {
        Ok(_) => false,
        Err(EachError::Run(inprocess::InprocessError::Plant(_))) => true,
        Err(EachError::Run(e)) => return Err(format!("run {}: {e}", spec.index)),
        Err(EachError::Sink(never)) => match never {},
    };
    let m = Metrics::of(&online.summary());
    let status = if failed
        || blew_up
        || m.worst_max().is_nan()
        || m.worst_max() > c.diverged_max_rad
        || !m.worst_rms().is_finite()
    {
        Status::Diverged
    } else if m.saturated_fraction.iter().any(|s| *s > 0.0) {
        Status::Saturated
    } else {
        Status::Ok
    };
    Ok(Row {
        index: spec.index,
        controller,
        values,
        status,
        summary: Some(m),
    })
}

/// A TOML value as a CSV field: numbers in their exact shortest form, strings bare.
fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(x) => num(*x),
        toml::Value::Integer(i) => i.to_string(),
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// An `f64` that reads back bit for bit.
fn num(x: f64) -> String {
    format!("{x:?}")
}

/// A shard: rows `index % n == i`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard.
    pub i: u64,
    /// Of how many.
    pub n: u64,
}

impl Shard {
    /// Parse `I/N`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let bad = || format!("--shard {s:?}: accepted I/N with 0 <= I < N, e.g. 0/4");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (i, n): (u64, u64) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if n == 0 || i >= n {
            return Err(bad());
        }
        Ok(Shard { i, n })
    }
}

/// What `sweep` did.
pub struct Swept {
    /// The rows, sorted by index.
    pub rows: Vec<Row>,
    /// Wall time, s.
    pub wall_s: f64,
    /// Threads used.
    pub jobs: usize,
}

/// Run the rows of `shard` (all without) on `jobs` threads; `progress` gets the runs done.
pub fn sweep(
    c: &Campaign,
    jobs: usize,
    shard: Option<Shard>,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Swept, String> {
    let indices: Vec<u64> = match shard {
        Some(s) => (s.i..c.runs()).step_by(s.n as usize).collect(),
        None => (0..c.runs()).collect(),
    };
    sweep_rows(c, &indices, jobs, progress)
}

/// Run the rows `indices` on `jobs` threads (the benchmark runs a subset).
pub fn sweep_rows(
    c: &Campaign,
    indices: &[u64],
    jobs: usize,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Swept, String> {
    let total = indices.len() as u64;
    let done = AtomicU64::new(0);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .thread_name(|i| format!("puma-sweep-{i}"))
        .build()
        .map_err(|e| format!("starting {jobs} threads: {e}"))?;
    let start = std::time::Instant::now();
    let rows: Result<Vec<Row>, String> = pool.install(|| {
        indices
            .par_iter()
            .map(|&i| {
                let r = run_one(c, &c.run_spec(i));
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
                r
            })
            .collect()
    });
    let mut rows = rows?;
    rows.sort_by_key(|r| r.index);
    Ok(Swept {
        rows,
        wall_s: start.elapsed().as_secs_f64(),
        jobs,
    })
}

/// The header of `results.csv`.
pub fn header(c: &[String]) -> Vec<String> {
    let mut h: Vec<String> = ["index", "controller"].map(String::from).to_vec();
    h.extend(c.iter().cloned());
    h.extend(
        [
            "status",
            "worst_rms_rad",
            "worst_max_rad",
            "cartesian_rms_mm",
            "peak_abs_v",
            "energy_v2s",
            "total_variation_v_per_s",
            "saturated_fraction",
            "ticks",
        ]
        .map(String::from),
    );
    for name in ["rms_rad", "max_rad", "peak_abs_v", "saturated_fraction"] {
        for j in 1..=N_JOINTS {
            h.push(format!("{name}_{j}"));
        }
    }
    h
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// `results.csv` of `rows` (sorted by index) with the varied `columns`.
pub fn csv(columns: &[String], rows: &[Row]) -> String {
    let mut out = header(columns)
        .iter()
        .map(|h| csv_field(h))
        .collect::<Vec<_>>()
        .join(",");
    out.push('\n');
    for r in rows {
        let mut f: Vec<String> = vec![r.index.to_string(), r.controller.clone()];
        f.extend(r.values.iter().map(|v| csv_field(v)));
        f.push(r.status.name().to_string());
        match &r.summary {
            Some(m) => {
                f.push(num(m.worst_rms()));
                f.push(num(m.worst_max()));
                f.push(m.cartesian_rms_mm.map(num).unwrap_or_default());
                f.push(num(worst(&m.peak_abs_v)));
                f.push(num(m.energy_v2s));
                f.push(num(m.total_variation_v_per_s));
                f.push(num(worst(&m.saturated_fraction)));
                f.push(m.ticks.to_string());
                for a in [&m.rms_rad, &m.max_rad, &m.peak_abs_v, &m.saturated_fraction] {
                    f.extend(a.iter().map(|x| num(*x)));
                }
            }
            None => f.extend(std::iter::repeat_n(String::new(), 8 + 4 * N_JOINTS)),
        }
        out.push_str(&f.join(","));
        out.push('\n');
    }
    out
}

/// Split a CSV line (the fields `csv_field` writes).
fn split_csv(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(ch) = chars.next() {
        match ch {
            '"' if quoted && chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            _ => cur.push(ch),
        }
    }
    out.push(cur);
    out
}

/// Read `results.csv` back: the varied columns and the rows.
pub fn read_csv(text: &str, file: &Path) -> Result<(Vec<String>, Vec<Row>), String> {
    let bad = |line: usize, what: String| format!("{}: line {line}: {what}", file.display());
    let mut lines = text.lines();
    let head = split_csv(lines.next().ok_or_else(|| bad(1, "empty".into()))?);
    let status_at = head.iter().position(|h| h == "status").ok_or_else(|| {
        bad(
            1,
            "no `status` column: not a results.csv of puma-supervisor sweep".into(),
        )
    })?;
    let columns: Vec<String> = head[2..status_at].to_vec();
    if head != header(&columns) {
        return Err(bad(
            1,
            "the header is not that of puma-supervisor sweep".into(),
        ));
    }
    let mut rows = Vec::new();
    for (n, line) in lines.enumerate() {
        let f = split_csv(line);
        if f.len() != head.len() {
            return Err(bad(
                n + 2,
                format!("{} fields, {} expected", f.len(), head.len()),
            ));
        }
        let index = f[0]
            .parse()
            .map_err(|_| bad(n + 2, format!("index {:?} is not an integer", f[0])))?;
        let status = Status::parse(&f[status_at])
            .ok_or_else(|| bad(n + 2, format!("status {:?} unknown", f[status_at])))?;
        let m = &f[status_at + 1..];
        let x = |s: &str| -> Result<f64, String> {
            s.parse::<f64>()
                .map_err(|_| bad(n + 2, format!("{s:?} is not a number")))
        };
        let joints = |k: usize| -> Result<[f64; N_JOINTS], String> {
            let mut a = [0.0; N_JOINTS];
            for (j, v) in a.iter_mut().enumerate() {
                *v = x(&m[8 + k * N_JOINTS + j])?;
            }
            Ok(a)
        };
        let summary = if m[0].is_empty() {
            None
        } else {
            Some(Metrics {
                rms_rad: joints(0)?,
                max_rad: joints(1)?,
                cartesian_rms_mm: if m[2].is_empty() {
                    None
                } else {
                    Some(x(&m[2])?)
                },
                peak_abs_v: joints(2)?,
                saturated_fraction: joints(3)?,
                energy_v2s: x(&m[4])?,
                total_variation_v_per_s: x(&m[5])?,
                ticks: m[7]
                    .parse()
                    .map_err(|_| bad(n + 2, format!("ticks {:?}", m[7])))?,
            })
        };
        rows.push(Row {
            index,
            controller: f[1].clone(),
            values: f[2..status_at].to_vec(),
            status,
            summary,
        });
    }
    Ok((columns, rows))
}

/// Counts of the runs by status, all and per controller.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Counts {
    /// Runs.
    pub runs: u64,
    /// Runs per status (`ok`, `diverged`, `saturated`, `unstable-gain`).
    pub status: BTreeMap<String, u64>,
    /// Runs that tracked: `ok` and worst-joint RMS <= the campaign's `tracking_rms_rad`.
    pub tracked: u64,
}

/// Counts over `rows`, all and per controller.
pub fn counts(rows: &[Row], tracking_rms_rad: f64) -> BTreeMap<String, Counts> {
    let mut m: BTreeMap<String, Counts> = BTreeMap::new();
    for r in rows {
        for key in ["all", r.controller.as_str()] {
            let c = m.entry(key.to_string()).or_insert_with(|| Counts {
                status: Status::ALL
                    .iter()
                    .map(|s| (s.name().to_string(), 0))
                    .collect(),
                ..Counts::default()
            });
            c.runs += 1;
            *c.status.entry(r.status.name().into()).or_default() += 1;
            if tracks(r, tracking_rms_rad) {
                c.tracked += 1;
            }
        }
    }
    m
}

/// A run that tracked: ok, and worst-joint RMS within the criterion.
pub fn tracks(r: &Row, tracking_rms_rad: f64) -> bool {
    r.status == Status::Ok && r.summary.is_some_and(|m| m.worst_rms() <= tracking_rms_rad)
}

/// `sweep.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SweepFile {
    /// The campaign file.
    pub campaign: String,
    /// Its fingerprint (shards of one campaign share it).
    pub campaign_fingerprint: String,
    /// Its text.
    pub campaign_text: String,
    /// Runs in the campaign.
    pub campaign_runs: u64,
    /// The shard these rows are (null: all).
    pub shard: Option<Shard>,
    /// The shards merged into these rows (`sweep-merge`).
    #[serde(default)]
    pub merged_shards: Vec<Shard>,
    /// The varied keys (the CSV's columns).
    pub columns: Vec<String>,
    /// The tracking criterion of `counts.*.tracked`, rad.
    pub tracking_rms_rad: f64,
    /// Counts, all (`all`) and per controller.
    pub counts: BTreeMap<String, Counts>,
    /// Wall time, s (merged: the longest shard's).
    pub wall_s: f64,
    /// Runs per second of wall time.
    pub runs_per_s: f64,
    /// Threads.
    pub jobs: usize,
}

/// The printed summary: counts per controller, then, per varied axis, the share of runs that
/// tracked in each part of its range.
pub fn summary_text(columns: &[String], rows: &[Row], tracking_rms_rad: f64) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let counts = counts(rows, tracking_rms_rad);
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
    let controllers: Vec<&String> = counts.keys().filter(|k| *k != "all").collect();
    for (i, col) in columns.iter().enumerate() {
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
            // A text axis (e.g. controller.ansmc.friction_feedforward = ["none", "desired"]):
            // by its values.
            let mut distinct: Vec<&str> = rows
                .iter()
                .map(|r| r.values[i].as_str())
                .filter(|v| !v.is_empty())
                .collect();
            distinct.sort_unstable();
            distinct.dedup();
            if distinct.is_empty() || distinct.len() > 8 {
                continue;
            }
            let _ = writeln!(s, "\ntracked, by {col}:");
            let _ = write!(s, "  {:<22}", col);
            for c in &controllers {
                let _ = write!(s, " {:>12}", c.to_uppercase());
            }
            s.push('\n');
            for v in distinct {
                let _ = write!(s, "  {v:<22}");
                for c in &controllers {
                    let mut n = 0u64;
                    let mut t = 0u64;
                    for r in rows
                        .iter()
                        .filter(|r| &r.controller == *c && r.values[i] == v)
                    {
                        n += 1;
                        t += u64::from(tracks(r, tracking_rms_rad));
                    }
                    let share = tracked_share(t, n);
                    let _ = write!(s, " {share:>12}");
                }
                s.push('\n');
            }
            continue;
        };
        let mut distinct: Vec<f64> = finite.clone();
        distinct.sort_by(f64::total_cmp);
        distinct.dedup();
        // A grid axis by its values, a range in five equal parts.
        let bins: Vec<(f64, f64, String)> = if distinct.len() <= 8 {
            distinct.iter().map(|v| (*v, *v, num(*v))).collect()
        } else {
            (0..5)
                .map(|b| {
                    let a = lo + (hi - lo) * b as f64 / 5.0;
                    let z = lo + (hi - lo) * (b + 1) as f64 / 5.0;
                    (a, z, format!("{a:.3}..{z:.3}"))
                })
                .collect()
        };
        let _ = writeln!(s, "\ntracked, by {col}:");
        let _ = write!(s, "  {:<22}", col);
        for c in &controllers {
            let _ = write!(s, " {:>12}", c.to_uppercase());
        }
        s.push('\n');
        for (bi, (a, z, label)) in bins.iter().enumerate() {
            let last = bi + 1 == bins.len();
            let _ = write!(s, "  {label:<22}");
            for c in &controllers {
                let (mut n, mut t) = (0u64, 0u64);
                for (r, x) in rows.iter().zip(&xs) {
                    let Some(x) = x else { continue };
                    let inside = if a == z {
                        x == a
                    } else {
                        *x >= *a && (*x < *z || (last && *x <= *z))
                    };
                    if &r.controller == *c && inside {
                        n += 1;
                        t += u64::from(tracks(r, tracking_rms_rad));
                    }
                }
                let share = tracked_share(t, n);
                let _ = write!(s, " {share:>12}");
            }
            s.push('\n');
        }
    }
    s
}

pub fn figures(
    title: &str,
    columns: &[String],
    rows: &[Row],
    tracking_rms_rad: f64,
    dir: &Path,
) -> (Vec<PathBuf>, Vec<String>) {
    let (mut wrote, mut failed) = (Vec::new(), Vec::new());
    let status_of = |r: &Row| -> &'static str {
        if r.status == Status::Ok && !tracks(r, tracking_rms_rad) {
            "ok"
        } else {
            r.status.name()
        }
    };
    let xs = |i: usize| -> Vec<f64> {
        rows.iter()
            .map(|r| r.values[i].parse::<f64>().unwrap_or(f64::NAN))
            .collect()
    };
    for (i, col) in columns.iter().enumerate() {
        let x = xs(i);
        let mut distinct: Vec<f64> = x.iter().copied().filter(|v| !v.is_nan()).collect();
        distinct.sort_by(f64::total_cmp);
        distinct.dedup();
        if distinct.len() < 2 {
            // Not numbers, or one value: nothing to plot over.
            continue;
        }
        let points: Vec<puma_analysis::plots::SweepPoint> = rows
            .iter()
            .zip(&x)
            .map(|(r, x)| puma_analysis::plots::SweepPoint {
                controller: r.controller.as_str(),
                x: *x,
                y: r.summary.map_or(f64::NAN, |m| m.worst_rms()),
                status: status_of(r),
            })
            .collect();
        let file = format!("rms_over_{}.png", file_stem(col));
        match puma_analysis::plots::plot_sweep_axis(
            &format!("{title} · worst-joint RMS error over {col}"),
            col,
            "worst-joint RMS error (rad)",
            &points,
            true,
            Some((tracking_rms_rad, "tracking criterion")),
            dir,
            &file,
        ) {
            Ok(p) => wrote.push(p),
            Err(e) => failed.push(e.to_string()),
        }
    }
    if columns.len() >= 2 {
        let (x, y) = (xs(0), xs(1));
        let points: Vec<puma_analysis::plots::SweepPoint> = rows
            .iter()
            .enumerate()
            .map(|(k, r)| puma_analysis::plots::SweepPoint {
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
        match puma_analysis::plots::plot_success_map(
            &format!(
                "{title} · runs that tracked (worst-joint RMS <= {tracking_rms_rad:e} rad, no saturation)"
            ),
            &columns[0],
            &columns[1],
            &points,
            dir,
            "success_map.png",
        ) {
            Ok(p) => wrote.push(p),
            Err(e) => failed.push(e.to_string()),
        }
    }
    (wrote, failed)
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

/// `t` tracked of `n` runs, as the summary prints it (`-` for none).
fn tracked_share(t: u64, n: u64) -> String {
    if n == 0 {
        "-".to_string()
    } else {
        format!("{:.0}% of {n}", 100.0 * t as f64 / n as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_reads_back_bit_for_bit() {
        let m = Metrics {
            rms_rad: [1e-5, 0.1 + 0.2, f64::NAN, 3.0, 1e-300, 0.0],
            max_rad: [2.0; 6],
            cartesian_rms_mm: Some(0.123456789),
            peak_abs_v: [40.0; 6],
            saturated_fraction: [0.0, 0.5, 0.0, 0.0, 0.0, 0.0],
            energy_v2s: 12.5,
            total_variation_v_per_s: 7.0 / 3.0,
            ticks: 5000,
        };
        let rows = vec![
            Row {
                index: 0,
                controller: "ansmc".into(),
                values: vec!["0.30000000000000004".into(), "\"a,b\"".into()],
                status: Status::Saturated,
                summary: Some(m),
            },
            Row {
                index: 1,
                controller: "smc".into(),
                values: vec!["-0.1".into(), "x".into()],
                status: Status::UnstableGain,
                summary: None,
            },
        ];
        let cols = vec!["plant.delta_m".to_string(), "fault[0].kind".to_string()];
        let text = csv(&cols, &rows);
        let (c2, r2) = read_csv(&text, Path::new("r.csv")).unwrap();
        assert_eq!(c2, cols);
        assert_eq!(csv(&c2, &r2), text);
        let back = r2[0].summary.unwrap();
        assert_eq!(back.rms_rad[1].to_bits(), (0.1f64 + 0.2).to_bits());
        assert!(back.rms_rad[2].is_nan());
        assert_eq!(
            back.total_variation_v_per_s.to_bits(),
            (7.0f64 / 3.0).to_bits()
        );
        assert!(read_csv("a,b\n", Path::new("x.csv")).is_err());
    }

    #[test]
    fn a_text_axis_is_summarised_by_its_values() {
        let m = |rms: f64| Metrics {
            rms_rad: [rms; 6],
            max_rad: [rms; 6],
            cartesian_rms_mm: None,
            peak_abs_v: [10.0; 6],
            saturated_fraction: [0.0; 6],
            energy_v2s: 1.0,
            total_variation_v_per_s: 1.0,
            ticks: 100,
        };
        let rows: Vec<Row> = [("none", 5e-4), ("desired", 1e-4), ("desired", 2e-4)]
            .iter()
            .enumerate()
            .map(|(i, (v, rms))| Row {
                index: i as u64,
                controller: "ansmc".into(),
                values: vec![v.to_string()],
                status: Status::Ok,
                summary: Some(m(*rms)),
            })
            .collect();
        let cols = vec!["controller.ansmc.friction_feedforward".to_string()];
        let text = summary_text(&cols, &rows, 3e-4);
        assert!(
            text.contains("tracked, by controller.ansmc.friction_feedforward:"),
            "{text}"
        );
        let row = |v: &str| {
            text.lines()
                .find(|l| l.split_whitespace().next() == Some(v))
                .map(|l| l.split_whitespace().collect::<Vec<_>>().join(" "))
        };
        assert_eq!(
            row("desired").as_deref(),
            Some("desired 100% of 2"),
            "{text}"
        );
        assert_eq!(row("none").as_deref(), Some("none 0% of 1"), "{text}");
    }

    #[test]
    fn shards_parse() {
        assert_eq!(Shard::parse("1/4"), Ok(Shard { i: 1, n: 4 }));
        for bad in ["4/4", "1", "a/b", "0/0", "-1/3"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
    }
}
