//! `puma-bench sweep`: campaign throughput, runs per second on one thread and on every core,
//! measured in the same invocation over the same rows (alternating, median of the repeats), and
//! the ratio: how well `puma-supervisor sweep` uses the machine.

use puma_campaign::campaign::Campaign;
use serde::Serialize;
use std::path::Path;

/// The result.
#[derive(Debug, Clone, Serialize)]
pub struct SweepReport {
    /// The campaign.
    pub campaign: String,
    /// Rows run per measurement (the first ones of the campaign).
    pub runs: u64,
    /// Repeats of each measurement.
    pub repeats: usize,
    /// Threads of the parallel measurement.
    pub jobs: usize,
    /// Median runs/s on one thread.
    pub runs_per_s_1: f64,
    /// Median runs/s on `jobs` threads.
    pub runs_per_s_all: f64,
    /// `runs_per_s_all / runs_per_s_1`.
    pub speedup: f64,
    /// Median wall time of one run on one thread, ms.
    pub ms_per_run_1: f64,
}

/// Measure.
pub fn run(campaign: &Path, runs: u64, repeats: usize) -> Result<SweepReport, String> {
    let c = Campaign::load(campaign).map_err(|e| e.to_string())?;
    let n = runs.min(c.runs());
    let rows: Vec<u64> = (0..n).collect();
    let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    let (mut one, mut all) = (Vec::new(), Vec::new());
    for _ in 0..repeats.max(1) {
        for (j, out) in [(1, &mut one), (jobs, &mut all)] {
            let s = puma_campaign::sweep::sweep_rows(&c, &rows, j, &|_, _| {})?;
            out.push(n as f64 / s.wall_s.max(1e-9));
        }
    }
    let (r1, ra) = (crate::rounds::middle(one), crate::rounds::middle(all));
    Ok(SweepReport {
        campaign: campaign.display().to_string(),
        runs: n,
        repeats: repeats.max(1),
        jobs,
        runs_per_s_1: r1,
        runs_per_s_all: ra,
        speedup: ra / r1,
        ms_per_run_1: 1e3 / r1,
    })
}

/// The table.
pub fn table(r: &SweepReport) -> String {
    format!(
        "sweep of {} ({} runs, {}):\n  1 thread      {:>8.1} runs/s ({:.1} ms per run)\n  {} threads     {:>8.1} runs/s\n  speed-up      {:>8.2}x\n",
        r.campaign, r.runs, crate::rounds::middle_words(r.repeats, "repeat"), r.runs_per_s_1, r.ms_per_run_1, r.jobs, r.runs_per_s_all, r.speedup
    )
}
