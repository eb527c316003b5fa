//! `puma-bench`: latency, jitter and throughput of the stack next to baselines measured in the
//! same run. Each subcommand prints a table, or with `--json` one JSON object.
//!
//! [`cli`] is the command line, [`commands`] has one module per subcommand (what it runs and
//! prints), [`output`] what they share (progress bar, table or JSON envelope); [`run`] only
//! dispatches. The benchmarks themselves are the `puma_bench` library's.

mod cli;
mod commands;
mod output;

use anyhow::Result;
use clap::Parser;
use cli::{Cli, Cmd};
use std::process::ExitCode;

/// Runs the subcommand of `cli`.
fn run(cli: &Cli) -> Result<()> {
    let machine = puma_runtime::system::machine();
    match &cli.command {
        Cmd::Timer { seconds } => commands::timer::run(cli, &machine, *seconds),
        Cmd::Loop {
            seconds,
            scenario,
            wake_lead_us,
            rate_hz,
            handoff,
        } => commands::loop_::run(cli, *seconds, scenario, *wake_lead_us, *rate_hz, *handoff),
        Cmd::Sim { seconds, scenario } => commands::sim::run(cli, *seconds, scenario),
        Cmd::Record {
            seconds,
            scenario,
            lockstep,
            durations,
            dir,
        } => commands::record::run(
            cli,
            *seconds,
            scenario,
            *lockstep,
            (durations, dir.as_deref()),
        ),
        Cmd::Review {
            durations,
            scenario,
            dir,
            commands,
        } => commands::review::run(cli, durations, scenario, dir, commands),
        Cmd::Sweep {
            campaign,
            runs,
            repeats,
            memory_runs,
            memory_small_runs,
        } => commands::sweep::run(
            cli,
            campaign,
            *runs,
            *repeats,
            (*memory_small_runs, *memory_runs),
        ),
        Cmd::Dynamics => commands::dynamics::run(cli),
        Cmd::Ipc {
            iterations,
            warmup,
            cadence_us,
            cadence_iterations,
            keep_awake,
        } => commands::ipc::run(
            cli,
            *iterations,
            *warmup,
            (*cadence_us, *cadence_iterations),
            keep_awake.settings(),
        ),
        Cmd::All {
            seconds,
            iterations,
        } => commands::all::run(cli, &machine, *seconds, *iterations),
        Cmd::Live {
            seconds,
            rounds,
            scenario,
        } => commands::live::run(cli, *seconds, *rounds, scenario),
        Cmd::Controllers {
            seconds,
            rounds,
            scenario,
            python_cmd,
        } => commands::controllers::run(cli, *seconds, *rounds, scenario, python_cmd),
        Cmd::Remote {
            seconds,
            scenario,
            rates,
        } => commands::remote::run(cli, *seconds, scenario, rates),
        Cmd::RemoteEcho { udp, zenoh } => commands::remote::echo(udp.as_deref(), zenoh.as_deref()),
        Cmd::RemoteProbe {
            udp,
            zenoh,
            seconds,
            cadence_us,
        } => commands::remote::probe(udp.as_deref(), zenoh.as_deref(), *seconds, *cadence_us),
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    if let Some(code) = puma_bench::ipc::maybe_run_echo(&args) {
        return ExitCode::from(code.clamp(0, 255) as u8);
    }
    let cli = Cli::parse();
    if cfg!(debug_assertions) {
        eprintln!(
            "puma-bench: refusing to run from a debug build: its timings would measure the debug \
             profile, not the code; run `cargo run --release -p puma-bench -- ...`"
        );
        return ExitCode::from(2);
    }
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
