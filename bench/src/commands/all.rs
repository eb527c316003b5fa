//! `puma-bench all`: everything (dynamics, sim, record, ipc, loop with its timer, the loop at
//! every rate in every hand-off mode) in one invocation, as the README's Performance table
//! ([`performance`]).

use super::ipc::every_ipc_path;
use super::performance::performance_table;
use crate::cli::{Cli, Rt};
use crate::output::{emit, progress_bar};
use anyhow::Result;
use puma_bench::ipc::{self, IpcOptions};
use puma_bench::stackbench::{self, StackOptions};
use puma_bench::{dynamics, record};
use puma_runtime::system::Machine;
use serde::Serialize;

/// `all` in the JSON.
#[derive(Serialize)]
pub(super) struct All {
    pub(super) dynamics: std::collections::BTreeMap<&'static str, f64>,
    pub(super) sim: stackbench::SimReport,
    pub(super) record: record::RecordReport,
    pub(super) ipc: Vec<ipc::IpcEntry>,
    pub(super) ipc_rt_granted: Vec<ipc::RtReport>,
    #[serde(rename = "loop")]
    pub(super) loop_: stackbench::LoopReport,
    /// The loop at every rate in every hand-off mode.
    pub(super) loops: Vec<stackbench::LoopReport>,
    /// The loop at 1 kHz in every hand-off mode with keep-awake off and on, alternated.
    pub(super) keep_awake: Vec<stackbench::LoopReport>,
}

/// The hand-off modes `all` measures.
const ALL_HANDOFFS: [puma_scenario::Handoff; 3] = puma_scenario::Handoff::ALL;

/// Runs `puma-bench all`: the loop's parts `seconds` long, `iterations` round trips per IPC
/// transport and placement.
pub(crate) fn run(cli: &Cli, machine: &Machine, seconds: f64, iterations: usize) -> Result<()> {
    let pb = progress_bar(2.0 * seconds + 32.0);
    let set = |f: f64| {
        if let Some(pb) = &pb {
            pb.set_position((f * 1000.0) as u64)
        }
    };
    let dynamics = dynamics::run(&|f| set(0.05 * f));
    let opts = StackOptions {
        scenario: "joint-uncertain".into(),
        seconds,
        rt: Some(cli.rt == Rt::On),
        wake_lead_us: None,
        rate_hz: None,
        handoff: None,
        keep_awake: None,
    };
    let sim = stackbench::run_sim(
        &StackOptions {
            seconds: 10.0,
            ..opts.clone()
        },
        5,
        &|f| set(0.05 + 0.05 * f),
    )?;
    let rec = record::run(
        &record::RecordOptions {
            scenario: "joint-uncertain".into(),
            seconds: 60.0,
            lockstep: false,
        },
        &|f| set(0.1 + 0.02 * f),
    )?;
    let entries = every_ipc_entry(iterations, cli.rt == Rt::On, &set)?;
    let loops = every_loop(&opts, &set)?;
    let lp = scenario_loop(&opts, &loops)?;
    let keep_awake =
        stackbench::run_keep_awake_pairs(&opts, &ALL_HANDOFFS, 1, &|f| set(0.95 + 0.05 * f))?;
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }
    let all = All {
        dynamics,
        sim,
        record: rec,
        ipc: entries,
        ipc_rt_granted: ipc::last_rt_granted(),
        loop_: lp,
        loops,
        keep_awake,
    };
    emit(cli.json, "all", cli.rt, all, |a| {
        performance_table(a, machine, seconds)
    })
}

/// Every IPC path back to back (`iterations` round trips each), then at 1 per 1000 µs with
/// keep-awake off and on, alternated.
fn every_ipc_entry(
    iterations: usize,
    rt: bool,
    set: &(dyn Fn(f64) + Sync),
) -> Result<Vec<ipc::IpcEntry>> {
    let ipc_opts = every_ipc_path(iterations, iterations / 10, rt);
    let mut entries = ipc::run(&ipc_opts, &mut |d, t| {
        set(0.12 + 0.1 * d as f64 / t.max(1) as f64)
    })?;
    entries.extend(ipc::run(
        &IpcOptions {
            iterations: 2_000,
            warmup: 200,
            period_us: Some(1_000),
            keep_awake: vec![false, true],
            ..ipc_opts.clone()
        },
        &mut |d, t| set(0.22 + 0.08 * d as f64 / t.max(1) as f64),
    )?);
    Ok(entries)
}

/// The loop of `opts` at every rate in every hand-off mode.
fn every_loop(
    opts: &StackOptions,
    set: &(dyn Fn(f64) + Sync),
) -> Result<Vec<stackbench::LoopReport>> {
    // Every rate in every hand-off mode; `loop` is the scenario's own (1 kHz, its mode).
    let mut loops = Vec::new();
    let plan: Vec<(f64, puma_scenario::Handoff)> = [1000.0, 2000.0, 4000.0]
        .into_iter()
        .flat_map(|hz| ALL_HANDOFFS.map(|h| (hz, h)))
        .collect();
    for (i, &(hz, h)) in plan.iter().enumerate() {
        let base = 0.3 + 0.7 * i as f64 / plan.len() as f64;
        let r = stackbench::run_loop(
            &StackOptions {
                rate_hz: Some(hz),
                handoff: Some(h),
                ..opts.clone()
            },
            &|f| set(base + 0.7 * f / plan.len() as f64),
        )?;
        loops.push(r);
    }
    Ok(loops)
}

/// `loop`: the one of `loops` at 1 kHz in the scenario's own hand-off mode.
fn scenario_loop(
    opts: &StackOptions,
    loops: &[stackbench::LoopReport],
) -> Result<stackbench::LoopReport> {
    let default = puma_stack::scenarios::resolve(Some(&opts.scenario))?
        .realtime
        .handoff;
    loops
        .iter()
        .find(|l| l.rate_hz == 1000.0 && l.handoff == default.name())
        .cloned()
        .ok_or_else(|| anyhow::anyhow!("no 1 kHz loop in the scenario's hand-off"))
}
