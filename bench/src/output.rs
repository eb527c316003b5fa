//! What every subcommand shares: the progress bar, the JSON envelope or the table on stdout
//! ([`emit`]), and the percentile rows of the text tables.

use crate::cli::Rt;
use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::io::IsTerminal;

/// The JSON envelope: the command, what it ran on, and its results.
#[derive(Serialize)]
struct Envelope<T: Serialize> {
    command: &'static str,
    machine: puma_runtime::system::Machine,
    git: &'static str,
    rt: &'static str,
    #[serde(flatten)]
    result: T,
}

pub(crate) fn progress_bar(expected_s: f64) -> Option<ProgressBar> {
    (std::io::stdout().is_terminal() && expected_s > 2.0).then(|| {
        let pb = ProgressBar::new(1000);
        pb.set_style(
            ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} {percent}% {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        pb
    })
}

pub(crate) fn emit<T: Serialize>(
    json: bool,
    command: &'static str,
    rt: Rt,
    result: T,
    table: impl FnOnce(&T) -> String,
) -> Result<()> {
    if json {
        let env = Envelope {
            command,
            machine: puma_runtime::system::machine(),
            git: puma_messages::GIT_REVISION,
            rt: if rt == Rt::On { "on" } else { "off" },
            result,
        };
        println!("{}", serde_json::to_string_pretty(&env)?);
    } else {
        print!("{}", table(&result));
    }
    Ok(())
}

pub(crate) fn pct_row(name: &str, p: &puma_stack::accounting::Percentiles) -> String {
    format!(
        "{name:<28}{:>9.1}{:>9.1}{:>9.1}{:>9.1}{:>10.1}{:>9}\n",
        p.p50, p.p90, p.p99, p.p999, p.max, p.count
    )
}

pub(crate) fn pct_header() -> String {
    format!(
        "{:<28}{:>9}{:>9}{:>9}{:>9}{:>10}{:>9}\n",
        "latency (us)", "p50", "p90", "p99", "p99.9", "max", "count"
    )
}
