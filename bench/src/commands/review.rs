//! `puma-bench review`: the writer and the readers of a recording at 1 min, 10 min and 1 h.

use crate::cli::Cli;
use crate::output::{emit, progress_bar};
use anyhow::Result;
use puma_bench::reviewbench;

/// Runs `puma-bench review` over recordings of `durations` seconds of `scenario`.
pub(crate) fn run(
    cli: &Cli,
    durations: &[f64],
    scenario: &str,
    dir: &std::path::Path,
    commands: &[String],
) -> Result<()> {
    let exe = std::env::current_exe()?;
    let supervisor = exe.with_file_name("puma-supervisor");
    if !supervisor.exists() {
        anyhow::bail!(
            "{} not found: build it first (`cargo build --release`)",
            supervisor.display()
        );
    }
    let pb = progress_bar(durations.iter().sum::<f64>() / 10.0);
    let r = reviewbench::run(
        &reviewbench::ReviewOptions {
            supervisor,
            scenario: scenario.to_string(),
            durations_s: durations.to_vec(),
            dir: dir.to_path_buf(),
            commands: commands.to_vec(),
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
    emit(cli.json, "review", cli.rt, r, reviewbench::table)
}
