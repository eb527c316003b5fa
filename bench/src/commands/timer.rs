//! `puma-bench timer`: a bare 1 ms absolute-deadline loop (the cyclictest equivalent).

use crate::cli::{Cli, Rt};
use crate::output::{emit, pct_header, pct_row, progress_bar};
use anyhow::Result;
use puma_bench::timer;
use puma_runtime::rt::RtRequest;
use puma_runtime::system::Machine;

/// Runs `puma-bench timer` for `seconds`.
pub(crate) fn run(cli: &Cli, machine: &Machine, seconds: f64) -> Result<()> {
    let pb = progress_bar(seconds);
    let r = timer::run(
        &timer::TimerOptions {
            seconds,
            period_ns: 1_000_000,
            rt: timer_rt(cli.rt),
        },
        &|f| {
            if let Some(pb) = &pb {
                pb.set_position((f * 1000.0) as u64)
            }
        },
    );
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }
    emit(cli.json, "timer", cli.rt, r, |r| {
        format!(
            "bare 1 ms absolute-deadline timer, {} wake-ups ({}; {} cores; cpuidle {})\n{}{}over 100 us: {}, over 1 ms: {}\n",
            r.wakes, machine.cpu_model, machine.cores, machine.cpuidle_driver,
            pct_header(), pct_row("wake latency", &r.wake_latency_us), r.over_100us, r.over_1ms
        )
    })
}

/// The bare timer's real-time knobs: all of them (SCHED_FIFO 80 on core 1, mlockall, timer
/// slack, PM QoS) with `--rt on`, none with `off`.
fn timer_rt(rt: Rt) -> RtRequest {
    let on = rt == Rt::On;
    RtRequest {
        fifo_priority: on.then_some(80),
        core: on.then_some(1),
        mlockall: on,
        timer_slack: on,
        pm_qos: on,
    }
}
