//! `puma-supervisor`: the command users run. Exit status: 0 success, 1 the run failed,
//! 2 bad input (a file, flag or value that cannot be used).

use clap::Parser;
use puma_shared::scenario::ScenarioError;
use puma_supervisor::cli::{Cli, Command};
use puma_supervisor::commands;
use puma_supervisor::output::BadInput;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Run(a) => commands::run(a),
        Command::Compare(a) => commands::compare(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let bad_input = e
                .chain()
                .any(|c| c.is::<BadInput>() || c.is::<ScenarioError>());
            eprintln!("error: {e:#}");
            ExitCode::from(if bad_input { 2 } else { 1 })
        }
    }
}
