//! `puma-bench timer`: a bare 1 ms absolute-deadline loop (the cyclictest equivalent).

use crate::cli::{Cli, Rt};
use crate::output::{emit, pct_header, pct_row, progress_bar};
use anyhow::Result;
use puma_bench::timer;
use puma_runtime::keep_awake::Spinners;
use puma_runtime::rt::RtRequest;
use puma_runtime::system::Machine;
use serde::Serialize;

/// `timer` in the JSON: the bare timer (its keys at the top level, as before), then the same
/// with a `SCHED_IDLE` spinner on its core (`null` when the timer is not pinned: `--rt off`).
#[derive(Serialize)]
struct TimerBench {
    #[serde(flatten)]
    quiet: timer::TimerReport,
    /// With the timer's core kept out of halt.
    keep_awake: Option<timer::TimerReport>,
}

/// Runs `puma-bench timer` for `seconds`, then again with its core kept awake.
pub(crate) fn run(cli: &Cli, machine: &Machine, seconds: f64) -> Result<()> {
    let rt = timer_rt(cli.rt);
    let parts = if rt.core.is_some() { 2.0 } else { 1.0 };
    let pb = progress_bar(seconds * parts);
    let set = |f: f64| {
        if let Some(pb) = &pb {
            pb.set_position((f * 1000.0) as u64)
        }
    };
    let opts = timer::TimerOptions {
        seconds,
        period_ns: 1_000_000,
        rt,
    };
    let quiet = timer::run(&opts, &|f| set(f / parts));
    let keep_awake = rt.core.map(|core| {
        let (spinners, warnings) = Spinners::start(&[core]);
        warnings.iter().for_each(|w| eprintln!("warning: {w}"));
        let r = timer::run(&opts, &|f| set((1.0 + f) / parts));
        spinners.stop();
        r
    });
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }
    let bench = TimerBench { quiet, keep_awake };
    emit(cli.json, "timer", cli.rt, bench, |b| {
        let r = &b.quiet;
        let mut s = format!(
            "bare 1 ms absolute-deadline timer, {} wake-ups ({}; {} cores; cpuidle {})\n{}{}",
            r.wakes,
            machine.cpu_model,
            machine.cores,
            machine.cpuidle_driver,
            pct_header(),
            pct_row("wake latency", &r.wake_latency_us)
        );
        if let Some(k) = &b.keep_awake {
            s += &pct_row("wake latency, core kept awake", &k.wake_latency_us);
        }
        s += &format!("over 100 us: {}, over 1 ms: {}\n", r.over_100us, r.over_1ms);
        if let Some(k) = &b.keep_awake {
            let (q, a) = (r.wake_latency_us.p50, k.wake_latency_us.p50);
            s += &format!(
                "kept awake: over 100 us: {}, over 1 ms: {}; the halt's share of the wake-up p50: {:.1} us of {:.1} ({:.0} %)\n",
                k.over_100us, k.over_1ms, q - a, q, 100.0 * (q - a) / q.max(1e-9)
            );
        }
        s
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
