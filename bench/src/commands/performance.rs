//! The README's Performance table (markdown) that `puma-bench all` prints: the machine, one
//! row per measurement next to its baseline, then the loop at each rate and hand-off mode.

use super::all::All;
use puma_bench::{ipc, record, stackbench};
use puma_runtime::system::Machine;
use puma_stack::accounting::Percentiles;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// The README's Performance table (markdown).
pub(super) fn performance_table(a: &All, machine: &Machine, seconds: f64) -> String {
    let mut s = String::new();
    write_header(&mut s, machine);
    write_stack_rows(&mut s, &a.loop_, seconds);
    write_ipc_rows(&mut s, &a.ipc);
    write_throughput_rows(&mut s, &a.sim, &a.record, &a.dynamics);
    write_loops(&mut s, &a.loops, seconds);
    s.push_str(&super::loop_::keep_awake_table(&a.keep_awake, seconds));
    s
}

/// The machine and the table's header.
fn write_header(s: &mut String, machine: &Machine) {
    let _ = writeln!(
        s,
        "machine: {} ({} cores, kernel {}, cpuidle {}), git {}\n",
        machine.cpu_model,
        machine.cores,
        machine.kernel,
        machine.cpuidle_driver,
        puma_messages::GIT_REVISION
    );
    let _ = writeln!(
        s,
        "| measurement | p50 | p99 | p99.9 | max | baseline in the same run | ratio |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
}

/// One row of percentiles, with its baseline and ratio.
fn row(s: &mut String, name: &str, p: &Percentiles, base: &str, ratio: &str) {
    let _ = writeln!(
        s,
        "| {name} | {:.1} us | {:.1} us | {:.1} us | {:.1} us | {base} | {ratio} |",
        p.p50, p.p99, p.p999, p.max
    );
}

/// The bare timer and the stack of the scenario's own loop (`lp`), next to the timer.
fn write_stack_rows(s: &mut String, lp: &stackbench::LoopReport, seconds: f64) {
    let t = &lp.timer.wake_latency_us;
    row(
        s,
        &format!(
            "bare 1 ms timer: wake, sleep overshoot ({seconds} s; {} over 100 us, {} over 1 ms)",
            lp.timer.over_100us, lp.timer.over_1ms
        ),
        t,
        "-",
        "-",
    );
    let st = &lp.stack;
    row(
        s,
        &format!(
            "stack: wake, sleep overshoot ({} over 100 us, {} over 1 ms)",
            st.over_100us, st.over_1ms
        ),
        &st.wake_latency_us,
        &format!("timer p99 {:.1} us", t.p99),
        &format!("{:.2}x", lp.wake_p99_ratio),
    );
    row(
        s,
        &format!(
            "stack: release error (wakes {} us early, spins)",
            st.wake_lead_us
        ),
        &st.release_error_us,
        "",
        "",
    );
    row(
        s,
        "stack: release -> state published",
        &st.state_latency_us,
        "",
        "",
    );
    row(
        s,
        "stack: loop latency (release -> voltage at plant)",
        &st.loop_latency_us,
        &format!("timer p50 {:.1} us", t.p50),
        &format!("{:.1}x", st.loop_latency_us.p50 / t.p50.max(1e-9)),
    );
    let _ = writeln!(
        s,
        "| stack: deadline misses / skipped / ticks | {} / {} / {} | | | | timer over 1 ms: {} | |",
        st.deadline_misses, st.skipped_ticks, st.ticks, lp.timer.over_1ms
    );
}

/// One row per IPC entry (one way, with the round trip's p50 beside it).
fn write_ipc_rows(s: &mut String, ipc: &[ipc::IpcEntry]) {
    for e in ipc {
        let _ = writeln!(
            s,
            "| ipc {} {} {}: one way | {:.2} us | {:.2} us | {:.1} us | {:.1} us | round trip p50 {:.2} us | |",
            e.transport, e.placement, e.period_us.map_or("back to back".to_string(), |p| format!("1 per {p} us")) + if e.keep_awake { ", core kept awake" } else { "" }, e.one_way_us.p50, e.one_way_us.p99, e.one_way_us.p999, e.one_way_us.max, e.round_trip_us.p50
        );
    }
}

/// The simulator's, the recorder's and the model functions' throughput.
fn write_throughput_rows(
    s: &mut String,
    sim: &stackbench::SimReport,
    rec: &record::RecordReport,
    dynamics: &BTreeMap<&'static str, f64>,
) {
    for (k, v) in &sim.runs {
        let _ = writeln!(
            s,
            "| {k}: {} ticks of {} | {:.0} ticks/s | | | | {:.1}x real time | |",
            sim.ticks, sim.scenario, v.ticks_per_s, v.x_real_time
        );
    }
    let _ = writeln!(
        s,
        "| recorder: MCAP writer throughput ({} records, {} ticks of {}, lossless) | {:.0} records/s | | | | {:.1}x real time at 1 kHz ({:.0} ticks/s) | |",
        rec.records, rec.ticks, rec.scenario, rec.records_per_s, rec.x_real_time_1khz, rec.ticks_per_s
    );
    for (k, v) in dynamics {
        let _ = writeln!(s, "| {k} (per call, median) | {v:.0} ns | | | | | |");
    }
}

/// The second table: the loop at each rate and hand-off mode.
fn write_loops(s: &mut String, loops: &[stackbench::LoopReport], seconds: f64) {
    let _ = writeln!(
        s,
        "\nThe loop at each rate and hand-off mode ({seconds} s each, the bare timer of the same invocation beside it):\n"
    );
    let _ = writeln!(
        s,
        "| rate | hand-off | loop p50 | loop p99 | floor p50 | loop / floor | misses | bare-timer wake-ups later than a period | polling us/tick (plant, controller) | hops p50: release->plant, plant step, state->controller, controller step, voltage->plant (us) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    for l in loops {
        let h = &l.stack.hops_us;
        let _ = writeln!(
            s,
            "| {:.0} Hz | {} | {:.1} us | {:.1} us | {:.1} us | {:.2} | {} | {} | {:.1}, {:.1} | {:.1}, {:.1}, {:.1}, {:.1}, {:.1} |",
            l.rate_hz,
            l.handoff,
            l.stack.loop_latency_us.p50,
            l.stack.loop_latency_us.p99,
            l.floor_us,
            l.loop_to_floor,
            l.stack.deadline_misses,
            l.timer.over_period,
            l.stack.poll_us_per_tick.plant,
            l.stack.poll_us_per_tick.controller,
            h.release_to_plant.p50,
            h.plant_step.p50,
            h.state_to_controller.p50,
            h.controller_step.p50,
            h.voltage_to_plant.p50
        );
    }
}
