//! `puma-bench live`: loop latency of the realtime stack with a live viewer connected vs
//! without.

use crate::cli::{Cli, Rt};
use crate::output::emit;
use anyhow::Result;

/// Runs `puma-bench live`: `rounds` of the three conditions, each `seconds` on `scenario`.
pub(crate) fn run(cli: &Cli, seconds: f64, rounds: usize, scenario: &str) -> Result<()> {
    let opts = puma_bench::livebench::LiveBenchOptions {
        scenario: scenario.to_string(),
        seconds,
        rounds,
        rt: Some(cli.rt == Rt::On),
    };
    let r = puma_bench::livebench::run(&opts, &|f| eprint!("\r{:3.0} %", f * 100.0))?;
    eprintln!();
    emit(cli.json, "live", cli.rt, r, puma_bench::livebench::table)
}
