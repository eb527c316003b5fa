//! `puma-bench record`: throughput of the MCAP recorder.

use crate::cli::Cli;
use crate::output::{emit, progress_bar};
use anyhow::Result;
use puma_bench::record;

/// Runs `puma-bench record` (`seconds` simulated) on `scenario`.
pub(crate) fn run(cli: &Cli, seconds: f64, scenario: &str, lockstep: bool) -> Result<()> {
    let pb = progress_bar(3.0);
    let r = record::run(
        &record::RecordOptions {
            scenario: scenario.to_string(),
            seconds,
            lockstep,
        },
        &|f| {
            if let Some(pb) = &pb {
                pb.set_position((f * 1000.0) as u64)
            }
        },
    )?;
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }
    emit(cli.json, "record", cli.rt, r, record::table)
}
