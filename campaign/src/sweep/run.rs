//! Running the rows of a campaign: one in this thread ([`run_one`]), or all (or a [`Shard`] of
//! them) on a pool of threads ([`sweep`]), given to a sink in index order as they finish.

use super::row::value_text;
use super::{Metrics, Row, Status};
use crate::campaign::{Campaign, RunSpec};
use puma_analysis::online::OnlineSummary;
use puma_model::N_JOINTS;
use puma_record::record::RunMeta;
use puma_record::schedule::Schedule;
use puma_scenario::ControllerChoice;
use puma_stack::inprocess::{self, EachError};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Condvar, Mutex};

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
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Swept {
    /// The rows run (each given to the sink, in index order).
    pub runs: u64,
    /// Wall time, s (monotonic clock, from the first run's start to the last run's end).
    pub wall_s: f64,
    /// When the first run started, s since the Unix epoch.
    pub started_unix_s: f64,
    /// When the last run ended, s since the Unix epoch.
    pub ended_unix_s: f64,
    /// Threads used.
    pub jobs: usize,
}

/// Where the rows of a sweep go, one at a time in index order (e.g. a line of `results.csv`
/// and the [`Aggregates`](super::Aggregates)); an error stops the sweep.
pub type Sink<'s> = dyn FnMut(Row) -> Result<(), String> + Send + 's;

/// Rows a thread may run ahead of the lowest row not yet given to the sink, per thread: the
/// rows held for the sink's index order, at most this times the threads.
pub const REORDER_PER_JOB: u64 = 64;

/// Now, s since the Unix epoch (0 before it).
fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Run the rows of `shard` (all without) on `jobs` threads, each given to `sink` in index
/// order as soon as the rows before it are done; `progress` gets the runs done.
pub fn sweep(
    c: &Campaign,
    jobs: usize,
    shard: Option<Shard>,
    progress: &(dyn Fn(u64, u64) + Sync),
    sink: &mut Sink<'_>,
) -> Result<Swept, String> {
    let (first, step) = shard.map_or((0, 1), |s| (s.i, s.n));
    let total = c.runs().saturating_sub(first).div_ceil(step);
    sweep_indices(c, total, &|k| first + k * step, jobs, progress, sink)
}

/// Run the rows `indices` (in increasing order) on `jobs` threads into `sink` (the benchmark
/// runs a subset).
pub fn sweep_rows(
    c: &Campaign,
    indices: &[u64],
    jobs: usize,
    progress: &(dyn Fn(u64, u64) + Sync),
    sink: &mut Sink<'_>,
) -> Result<Swept, String> {
    sweep_indices(
        c,
        indices.len() as u64,
        &|k| indices[k as usize],
        jobs,
        progress,
        sink,
    )
}

/// The rows in flight: the next to hand out, those done but waiting for an earlier one, and
/// the sink they go to in order.
struct InFlight<'a, 's> {
    /// The next row (position in the sweep) to hand out.
    next: u64,
    /// Rows given to the sink.
    written: u64,
    /// Rows done, waiting for the rows before them.
    done: BTreeMap<u64, Row>,
    /// The first error: no row is handed out after it.
    failed: Option<String>,
    sink: &'a mut Sink<'s>,
}

impl InFlight<'_, '_> {
    /// Row `k` is done: give it, and every row after it already done, to the sink in order.
    fn finish(&mut self, k: u64, row: Result<Row, String>) {
        match row {
            Ok(row) => {
                self.done.insert(k, row);
            }
            Err(e) => {
                self.failed.get_or_insert(e);
                return;
            }
        }
        while let Some(row) = self.done.remove(&self.written) {
            if let Err(e) = (self.sink)(row) {
                self.failed.get_or_insert(e);
                return;
            }
            self.written += 1;
        }
    }
}

/// Run the `total` rows `index_of(0..total)` on `jobs` threads into `sink`, in index order:
/// each thread takes the next row, at most `REORDER_PER_JOB * jobs` past the lowest one not
/// yet given to the sink (memory: that many rows, whatever the number of runs).
fn sweep_indices(
    c: &Campaign,
    total: u64,
    index_of: &(dyn Fn(u64) -> u64 + Sync),
    jobs: usize,
    progress: &(dyn Fn(u64, u64) + Sync),
    sink: &mut Sink<'_>,
) -> Result<Swept, String> {
    let jobs = jobs.max(1);
    let window = REORDER_PER_JOB * jobs as u64;
    let done = AtomicU64::new(0);
    let state = Mutex::new(InFlight {
        next: 0,
        written: 0,
        done: BTreeMap::new(),
        failed: None,
        sink,
    });
    let moved = Condvar::new();
    let lock = || state.lock().unwrap_or_else(|e| e.into_inner());
    let worker = || loop {
        let k = {
            let mut s = lock();
            while s.failed.is_none() && s.next < total && s.next >= s.written + window {
                s = moved.wait(s).unwrap_or_else(|e| e.into_inner());
            }
            if s.failed.is_some() || s.next >= total {
                return;
            }
            s.next += 1;
            s.next - 1
        };
        let row = run_one(c, &c.run_spec(index_of(k)));
        progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
        lock().finish(k, row);
        moved.notify_all();
    };
    let started_unix_s = unix_now();
    let start = std::time::Instant::now();
    std::thread::scope(|scope| {
        let threads: Vec<_> = (0..jobs)
            .map(|i| {
                std::thread::Builder::new()
                    .name(format!("puma-sweep-{i}"))
                    .spawn_scoped(scope, worker)
                    .map_err(|e| {
                        let e = format!("starting thread {i} of {jobs}: {e}");
                        lock().failed.get_or_insert(e.clone());
                        moved.notify_all();
                        e
                    })
            })
            .collect();
        threads.into_iter().try_for_each(|t| t.map(drop))
    })?;
    let wall_s = start.elapsed().as_secs_f64();
    let ended_unix_s = unix_now();
    let s = state.into_inner().unwrap_or_else(|e| e.into_inner());
    if let Some(e) = s.failed {
        return Err(e);
    }
    Ok(Swept {
        runs: s.written,
        wall_s,
        started_unix_s,
        ended_unix_s,
        jobs,
    })
}
