//! `puma-bench sweep`: campaign throughput, one thread against every core, and the peak RSS of
//! `puma-supervisor sweep` over a small and a large campaign.

use crate::cli::Cli;
use crate::output::emit;
use anyhow::{Context, Result};
use std::path::Path;

/// Runs `puma-bench sweep` over `runs` rows of `campaign`, `repeats` times, and the memory
/// measurement over `(small, large)` runs (`large` 0: none).
pub(crate) fn run(
    cli: &Cli,
    campaign: &Path,
    runs: u64,
    repeats: usize,
    (small, large): (u64, u64),
) -> Result<()> {
    let exe = if large > 0 {
        let dir = puma_stack::children::bin_dir().context("the folder of the binaries")?;
        let exe = dir.join("puma-supervisor");
        if !exe.is_file() {
            anyhow::bail!(
                "{} is not there (the memory measurement runs it): build every binary of the \
                 workspace together (`cargo build --release --workspace`), set {} to the folder \
                 that holds it, or pass --memory-runs 0",
                exe.display(),
                puma_stack::children::BIN_DIR_ENV
            );
        }
        Some(exe)
    } else {
        None
    };
    let memory = exe.as_deref().map(|e| (e, small, large));
    let r =
        puma_bench::sweepbench::run(campaign, runs, repeats, memory).map_err(anyhow::Error::msg)?;
    emit(cli.json, "sweep", cli.rt, r, puma_bench::sweepbench::table)
}
