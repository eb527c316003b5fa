//! `puma-bench ipc`: one-way and round-trip latency between two processes over every
//! transport and placement, back to back and at the loop's cadence.

use crate::cli::{Cli, Rt};
use crate::output::{emit, progress_bar};
use anyhow::Result;
use puma_bench::ipc::{self, IpcOptions, Placement, Transport};
use serde::Serialize;

/// Runs `puma-bench ipc`: `iterations` round trips back to back (after `warmup`), then, unless
/// `cadence_us` is 0, `cadence_iterations` at one per `cadence_us` in each of the `keep_awake`
/// settings (alternated per transport and placement).
pub(crate) fn run(
    cli: &Cli,
    iterations: usize,
    warmup: usize,
    (cadence_us, cadence_iterations): (u64, usize),
    keep_awake: Vec<bool>,
) -> Result<()> {
    #[derive(Serialize)]
    struct I {
        payload_bytes: usize,
        iterations: usize,
        entries: Vec<ipc::IpcEntry>,
        rt_granted: Vec<ipc::RtReport>,
    }
    let opts = every_ipc_path(iterations, warmup, cli.rt == Rt::On);
    let pb = progress_bar(4.0);
    if let Some(pb) = &pb {
        pb.set_length(8);
    }
    let mut entries = ipc::run(&opts, &mut |done, total| {
        if let Some(pb) = &pb {
            pb.set_length(total as u64);
            pb.set_position(done as u64);
        }
    })?;
    if cadence_us > 0 {
        entries.extend(ipc::run(
            &IpcOptions {
                iterations: cadence_iterations,
                warmup: cadence_iterations / 10,
                period_us: Some(cadence_us),
                keep_awake,
                ..opts.clone()
            },
            &mut |_, _| {},
        )?);
    }
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }
    emit(
        cli.json,
        "ipc",
        cli.rt,
        I {
            payload_bytes: std::mem::size_of::<puma_messages::State>(),
            iterations,
            entries,
            rt_granted: ipc::last_rt_granted(),
        },
        |r| ipc::table(&r.entries),
    )
}

/// Every IPC transport in both placements, back to back.
pub(crate) fn every_ipc_path(iterations: usize, warmup: usize, rt: bool) -> IpcOptions {
    IpcOptions {
        iterations,
        warmup,
        rt,
        transports: Transport::ALL.to_vec(),
        placements: vec![Placement::SameCore, Placement::CrossCore],
        period_us: None,
        keep_awake: vec![false],
    }
}
