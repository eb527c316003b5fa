//! `puma-plant`: the plant process of a puma-rt run. Normally started by `puma-supervisor`;
//! `puma-plant --help` shows how to start it by hand.

use clap::Parser;
use puma_runtime::child::ChildArgs;

fn main() -> std::process::ExitCode {
    let args = ChildArgs::parse();
    if let Err(e) = args.check() {
        eprintln!("puma-plant: error: {e}");
        return std::process::ExitCode::from(2);
    }
    if args.remote.is_some() {
        eprintln!("puma-plant: error: --remote: only the controller runs on another host");
        return std::process::ExitCode::from(2);
    }
    match puma_plant::process::run(&args) {
        Ok(code) => std::process::ExitCode::from(code as u8),
        Err(e) => {
            eprintln!("puma-plant: error: {e}");
            std::process::ExitCode::from(1)
        }
    }
}
