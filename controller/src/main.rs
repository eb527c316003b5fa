//! `puma-controller`: the controller process of a puma-rt run. Normally started by
//! `puma-supervisor`; `puma-controller --help` shows how to start it by hand.

use clap::Parser;
use puma_runtime::child::ChildArgs;

fn main() -> std::process::ExitCode {
    let args = ChildArgs::parse();
    match puma_controller::process::run(&args) {
        Ok(code) => std::process::ExitCode::from(code as u8),
        Err(e) => {
            eprintln!("puma-controller: error: {e}");
            std::process::ExitCode::from(1)
        }
    }
}
