//! `puma-bench sim`: in-process and lock-step throughput on a scenario.

use crate::cli::{Cli, Rt};
use crate::output::{emit, progress_bar};
use anyhow::Result;
use puma_bench::stackbench::{self, StackOptions};

/// Runs `puma-bench sim` (`seconds` simulated) on `scenario`.
pub(crate) fn run(cli: &Cli, seconds: f64, scenario: &str) -> Result<()> {
    let opts = StackOptions {
        scenario: scenario.to_string(),
        seconds,
        rt: Some(cli.rt == Rt::On),
        wake_lead_us: None,
        rate_hz: None,
        handoff: None,
        keep_awake: None,
    };
    let pb = progress_bar(1.5);
    let r = stackbench::run_sim(&opts, 5, &|f| {
        if let Some(pb) = &pb {
            pb.set_position((f * 1000.0) as u64)
        }
    })?;
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }
    emit(cli.json, "sim", cli.rt, r, |r| {
        let mut s = format!(
            "{} ({} ticks)\n{:<12}{:>14}{:>14}{:>12}\n",
            r.scenario, r.ticks, "", "ticks/s", "x real time", "wall (s)"
        );
        for (k, v) in &r.runs {
            s.push_str(&format!(
                "{k:<12}{:>14.0}{:>14.1}{:>12.4}\n",
                v.ticks_per_s, v.x_real_time, v.wall_s
            ));
        }
        s
    })
}
