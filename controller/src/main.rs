//! `puma-controller`: the controller process of a puma-rt run. Normally started by
//! `puma-supervisor`; `puma-controller --help` shows how to start it by hand, and
//! `puma-controller --remote ENDPOINT` runs it on another host than the plant's.

use clap::Parser;
use puma_runtime::child::ChildArgs;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args = ChildArgs::parse();
    if let Err(e) = args.check() {
        eprintln!("puma-controller: error: {e}");
        return ExitCode::from(2);
    }
    let ran = match args.remote.as_deref() {
        #[cfg(feature = "remote")]
        Some(ep) if args.is_remote_controller() => {
            puma_controller::remote::run(&args, ep).map_err(|e| e.to_string())
        }
        #[cfg(feature = "remote")]
        Some(ep) => puma_controller::bridge::run(&args, ep).map_err(|e| e.to_string()),
        #[cfg(not(feature = "remote"))]
        Some(_) => {
            Err("--remote: this puma-controller is built without the `remote` feature".into())
        }
        None => puma_controller::process::run(&args).map_err(|e| e.to_string()),
    };
    match ran {
        Ok(code) => ExitCode::from(code as u8),
        Err(e) => {
            eprintln!("puma-controller: error: {e}");
            ExitCode::from(1)
        }
    }
}
