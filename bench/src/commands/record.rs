//! `puma-bench record`: throughput and memory of the MCAP recorder, for recordings of 1 min,
//! 10 min and 1 h (or one length, `--seconds`).

use crate::cli::{Cli, Rt};
use crate::output::{emit, progress_bar};
use anyhow::Result;
use puma_bench::record;
use std::path::Path;

/// Runs `puma-bench record` on `scenario`: `seconds` simulated in this process, else each of
/// `durations` in a child process of its own; the recordings in `dir` (default: the system's
/// temporary folder).
pub(crate) fn run(
    cli: &Cli,
    seconds: Option<f64>,
    scenario: &str,
    lockstep: bool,
    (durations, dir): (&[f64], Option<&Path>),
) -> Result<()> {
    let opts = record::RecordOptions {
        scenario: scenario.to_string(),
        seconds: seconds.unwrap_or(0.0),
        lockstep,
    };
    let expected_s = seconds.map_or_else(|| durations.iter().sum::<f64>() / 20.0, |s| s / 20.0);
    let pb = progress_bar(expected_s);
    let progress = |f: f64| {
        if let Some(pb) = &pb {
            pb.set_position((f * 1000.0) as u64)
        }
    };
    let r = match seconds {
        Some(_) => {
            let mut r = record::run_in(&opts, dir, &progress)?;
            // This process measured nothing else: its peak is the writer's.
            r.peak_rss_mb = record::peak_rss_mb();
            r.lengths = vec![r.length()];
            r
        }
        None => {
            let exe = std::env::current_exe()?;
            let rt = if cli.rt == Rt::On { "on" } else { "off" };
            record::run_lengths(&exe, &opts, durations, (rt, dir), &progress)?
        }
    };
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }
    emit(cli.json, "record", cli.rt, r, record::table)
}
