//! `puma-bench controllers`: what a controller costs on the realtime tick (the built-in ones
//! and the same PD in Python).

use crate::cli::{Cli, Rt};
use crate::output::emit;
use anyhow::Result;

/// Runs `puma-bench controllers`: `rounds` of the three controllers, each `seconds` on
/// `scenario`, the Python one started by `python_cmd`.
pub(crate) fn run(
    cli: &Cli,
    seconds: f64,
    rounds: usize,
    scenario: &str,
    python_cmd: &str,
) -> Result<()> {
    // The package from the repository when it is not installed.
    let python = std::path::Path::new("python");
    if python.join("puma_rt").is_dir() {
        let abs = std::fs::canonicalize(python)?;
        let path = match std::env::var_os("PYTHONPATH") {
            Some(p) if !p.is_empty() => {
                format!("{}:{}", abs.display(), p.to_string_lossy())
            }
            _ => abs.display().to_string(),
        };
        // Before any thread of the benchmark exists.
        std::env::set_var("PYTHONPATH", path);
    }
    let opts = puma_bench::controllersbench::ControllersOptions {
        scenario: scenario.to_string(),
        seconds,
        rounds,
        rt: Some(cli.rt == Rt::On),
        python_cmd: python_cmd.to_string(),
    };
    let r = puma_bench::controllersbench::run(&opts, &|f| eprint!("\r{:3.0} %", f * 100.0))?;
    eprintln!();
    emit(
        cli.json,
        "controllers",
        cli.rt,
        r,
        puma_bench::controllersbench::table,
    )
}
