//! `puma-supervisor`: the command users run. Exit status: 0 success, 1 the run failed or went
//! to safe stop (`replay`/`resim`: the recording was not reproduced), 2 bad input (a file, flag or value that cannot be used), 3 completed with an
//! incomplete recording (README, "Operating it"), 128 + n when signal n stopped it.

use clap::Parser;
use puma_scenario::ScenarioError;
use puma_supervisor::cli::{Cli, Command};
use puma_supervisor::commands;
use puma_supervisor::output::BadInput;
use std::process::ExitCode;

fn main() -> ExitCode {
    // A fixed mmap threshold: glibc's adaptive one lets the recorder's chunk buffers move into
    // the heap, which then grows with the run (measured); with it fixed, large buffers go back
    // to the system when freed and the supervisor's memory stays flat.
    // SAFETY: mallopt only changes the allocator's parameters.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 * 1024);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 256 * 1024);
    }
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Run(a) => commands::run(a),
        Command::Compare(a) => commands::compare(a),
        Command::Faults => {
            print!("{}", puma_scenario::faults::describe_kinds());
            return ExitCode::SUCCESS;
        }
        Command::Info { file } => commands::info(file),
        Command::Recover { input, output } => commands::recover(input, output),
        Command::Review { file, out } => commands::review(file, out.as_deref()),
        Command::Replay(a) => commands::replay(a),
        Command::Resim(a) => commands::resim(a),
        Command::Sweep(a) => commands::sweep(a),
        Command::SweepMerge(a) => commands::sweep_merge(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            let bad_input = e
                .chain()
                .any(|c| c.is::<BadInput>() || c.is::<ScenarioError>());
            eprintln!("error: {e:#}");
            ExitCode::from(if bad_input { 2 } else { 1 })
        }
    }
}
