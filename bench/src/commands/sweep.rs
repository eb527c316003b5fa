//! `puma-bench sweep`: campaign throughput, one thread against every core.

use crate::cli::Cli;
use crate::output::emit;
use anyhow::Result;
use std::path::Path;

/// Runs `puma-bench sweep` over `runs` rows of `campaign`, `repeats` times.
pub(crate) fn run(cli: &Cli, campaign: &Path, runs: u64, repeats: usize) -> Result<()> {
    let r = puma_bench::sweepbench::run(campaign, runs, repeats).map_err(anyhow::Error::msg)?;
    emit(cli.json, "sweep", cli.rt, r, puma_bench::sweepbench::table)
}
