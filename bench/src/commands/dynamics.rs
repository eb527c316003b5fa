//! `puma-bench dynamics`: per-call time of the model's functions.

use crate::cli::Cli;
use crate::output::{emit, progress_bar};
use anyhow::Result;
use puma_bench::dynamics;
use serde::Serialize;

/// Runs `puma-bench dynamics`.
pub(crate) fn run(cli: &Cli) -> Result<()> {
    #[derive(Serialize)]
    struct D {
        ns_per_call: std::collections::BTreeMap<&'static str, f64>,
    }
    let pb = progress_bar(3.0);
    let r = D {
        ns_per_call: dynamics::run(&|f| {
            if let Some(pb) = &pb {
                pb.set_position((f * 1000.0) as u64)
            }
        }),
    };
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }
    emit(cli.json, "dynamics", cli.rt, r, |r| {
        let mut s = String::from("function              ns per call (median of 31 batches)\n");
        for (k, v) in &r.ns_per_call {
            s.push_str(&format!("{k:<22}{v:>10.1}\n"));
        }
        s
    })
}
