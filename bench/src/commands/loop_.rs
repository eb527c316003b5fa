//! `puma-bench loop`: the three-process stack in real time, with the bare timer in the same
//! invocation.

use crate::cli::{Cli, Rt};
use crate::output::{emit, pct_header, pct_row, progress_bar};
use anyhow::Result;
use puma_bench::stackbench::{self, LoopReport, StackOptions};
use puma_scenario::Handoff;
use serde::Serialize;
use std::fmt::Write as _;

/// `loop` in the JSON: the scenario's loop (as before, its keys at the top level) and the
/// keep-awake rows of the same invocation.
#[derive(Serialize)]
struct LoopBench {
    #[serde(flatten)]
    scenario: LoopReport,
    /// Every hand-off (or the one given) with keep-awake off and on, alternated twice.
    keep_awake: Vec<LoopReport>,
}

/// Rounds of off/on per hand-off.
const KEEP_AWAKE_ROUNDS: usize = 2;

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
        keep_awake: None,
    };
    let handoffs: Vec<Handoff> = handoff.map_or(Handoff::ALL.to_vec(), |h| vec![h]);
    let rows = 1 + 2 * KEEP_AWAKE_ROUNDS * handoffs.len();
    let pb = progress_bar(2.0 * seconds * rows as f64);
    let set = |f: f64| {
        if let Some(pb) = &pb {
            pb.set_position((f * 1000.0) as u64)
        }
    };
    let r = stackbench::run_loop(&opts, &|f| set(f / rows as f64))?;
    let keep_awake = stackbench::run_keep_awake_pairs(&opts, &handoffs, KEEP_AWAKE_ROUNDS, &|f| {
        set((1.0 + f * (rows - 1) as f64) / rows as f64)
    })?;
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }
    let bench = LoopBench {
        scenario: r,
        keep_awake,
    };
    emit(cli.json, "loop", cli.rt, bench, |b| {
        scenario_table(&b.scenario, seconds, scenario) + &keep_awake_table(&b.keep_awake, seconds)
    })
}

/// The keep-awake rows: each hand-off off and on, alternated, with the bare timer of each row.
pub(crate) fn keep_awake_table(rows: &[LoopReport], seconds: f64) -> String {
    let mut s = format!(
        "\nkeep-awake off and on, alternated ({seconds} s of bare timer then {seconds} s of stack per row):\n\
         | hand-off | keep-awake | loop p50 | p90 | p99 | max | misses | skipped | timer wake p50 | p99 |\n\
         |---|---|---|---|---|---|---|---|---|---|\n"
    );
    for r in rows {
        let l = &r.stack.loop_latency_us;
        let t = &r.timer.wake_latency_us;
        let k = if r.keep_awake.on {
            let cpus: Vec<String> = r.keep_awake.cpus.iter().map(|c| c.to_string()).collect();
            format!("on (cpu {})", cpus.join(","))
        } else {
            "off".to_string()
        };
        let _ = writeln!(
            s,
            "| {} | {k} | {:.1} us | {:.1} | {:.1} | {:.1} | {} | {} | {:.1} us | {:.1} |",
            r.handoff,
            l.p50,
            l.p90,
            l.p99,
            l.max,
            r.stack.deadline_misses,
            r.stack.skipped_ticks,
            t.p50,
            t.p99
        );
    }
    s
}

/// The scenario's own loop, as `loop` always printed it.
fn scenario_table(r: &LoopReport, seconds: f64, scenario: &str) -> String {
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
}
