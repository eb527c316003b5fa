//! `puma-bench loop`: the three-process stack in real time, with the bare timer in the same
//! invocation.

use crate::cli::{Cli, Rt};
use crate::output::{emit, pct_header, pct_row, progress_bar};
use anyhow::Result;
use puma_bench::stackbench::{self, StackOptions};
use puma_scenario::Handoff;

/// Runs `puma-bench loop` (each part `seconds` long) on `scenario`.
pub(crate) fn run(
    cli: &Cli,
    seconds: f64,
    scenario: &str,
    wake_lead_us: Option<u64>,
    rate_hz: Option<f64>,
    handoff: Option<Handoff>,
) -> Result<()> {
    let opts = StackOptions {
        scenario: scenario.to_string(),
        seconds,
        rt: Some(cli.rt == Rt::On),
        wake_lead_us,
        rate_hz,
        handoff,
    };
    let pb = progress_bar(2.0 * seconds);
    let r = stackbench::run_loop(&opts, &|f| {
        if let Some(pb) = &pb {
            pb.set_position((f * 1000.0) as u64)
        }
    })?;
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }
    emit(cli.json, "loop", cli.rt, r, |r| {
        format!(
            "{} s bare timer, then {} s of the three-process stack ({}, {} Hz, hand-off {}), same run\n{}{}{}{}{}{}{}\
             stack: {} ticks, {} deadline misses, {} skipped; {}\n\
             bare-timer wake-ups later than one period ({:.0} us): {}\n\
             timer sleeps later than 100 us / 1 ms: bare timer {} / {}, stack {} / {}\n\
             wake p99 ratio stack / timer (both timer-sleep overshoots): {:.2}; the supervisor wakes {} us early and spins to the release\n",
            seconds, seconds, scenario, r.rate_hz, r.handoff, pct_header(),
            pct_row("timer: wake (sleep overshoot)", &r.timer.wake_latency_us),
            pct_row("stack: wake (sleep overshoot)", &r.stack.wake_latency_us),
            pct_row("stack: release error", &r.stack.release_error_us),
            pct_row("stack: state latency", &r.stack.state_latency_us),
            pct_row("stack: loop latency", &r.stack.loop_latency_us),
            pct_row("  hop release -> plant", &r.stack.hops_us.release_to_plant)
                + &pct_row("  hop plant step", &r.stack.hops_us.plant_step)
                + &pct_row("  hop state -> controller", &r.stack.hops_us.state_to_controller)
                + &pct_row("  hop controller step", &r.stack.hops_us.controller_step)
                + &pct_row("  hop voltage -> plant", &r.stack.hops_us.voltage_to_plant)
                + &format!(
                    "floor (p50): {:.1} us = plant {:.1} + controller {:.1} + 3 x {:.2} ({}); loop p50 / floor {:.2}\npolling, us per tick: plant {:.1}, controller {:.1}\n",
                    r.floor_us, r.floor.plant_compute_us, r.floor.controller_compute_us,
                    r.floor.handoff_one_way_us.p50, r.floor.handoff_path, r.loop_to_floor,
                    r.stack.poll_us_per_tick.plant, r.stack.poll_us_per_tick.controller
                ),
            r.stack.ticks, r.stack.deadline_misses, r.stack.skipped_ticks, r.stack.outcome,
            1e6 / r.rate_hz, r.timer.over_period,
            r.timer.over_100us, r.timer.over_1ms, r.stack.over_100us, r.stack.over_1ms,
            r.wake_p99_ratio, r.stack.wake_lead_us
        )
    })
}
