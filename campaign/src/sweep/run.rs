//! Running the rows of a campaign: one in this thread ([`run_one`]), or all (or a [`Shard`] of
//! them) on a rayon pool ([`sweep`]).

use super::row::value_text;
use super::{Metrics, Row, Status};
use crate::campaign::{Campaign, RunSpec};
use puma_analysis::online::OnlineSummary;
use puma_model::N_JOINTS;
use puma_record::record::RunMeta;
use puma_record::schedule::Schedule;
use puma_scenario::ControllerChoice;
use puma_stack::inprocess::{self, EachError};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};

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
