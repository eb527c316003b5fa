//! `timing` in `summary.json`: the accountant's counters and its verdicts' aggregate, the real-time
//! knobs granted, and the readable table the run prints.

use super::{Accountant, Percentiles};
use puma_record::timing::{HopsLost, HopsSummary};
use serde::Serialize;

/// The real-time knobs granted, as `summary.json` reports them: each is true when every
/// process that asked for it got it (`null` when none asked), with the details per process.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RtSummary {
    /// SCHED_FIFO.
    pub sched_fifo: Option<bool>,
    /// mlockall.
    pub mlockall: Option<bool>,
    /// Core pinning.
    pub affinity: Option<bool>,
    /// /dev/cpu_dma_latency held at 0.
    pub pm_qos: Option<bool>,
    /// Timer slack 1 ns.
    pub timer_slack: Option<bool>,
    /// Per process.
    pub per_process: puma_record::outcome::RtByProcess,
    /// How each thread of the supervisor ran: `loop`, `recorder`, `live`, `dead-node-scan`,
    /// `progress`, `keep-awake-<core>` (absent when the thread did not exist).
    pub threads: std::collections::BTreeMap<String, puma_runtime::rt::ThreadSched>,
    /// Whether, where and why the control cores were kept out of halt (`None`: not a process
    /// run).
    pub keep_awake: Option<puma_runtime::keep_awake::KeepAwakeReport>,
}

impl RtSummary {
    /// Combine the knobs of the three processes.
    pub fn of(rt: &puma_record::outcome::RtByProcess) -> Self {
        use puma_messages::RtGranted;
        let all = |f: fn(&RtGranted) -> Option<bool>| {
            let v: Vec<bool> = [&rt.supervisor, &rt.plant, &rt.controller]
                .iter()
                .filter_map(|g| f(g))
                .collect();
            (!v.is_empty()).then(|| v.iter().all(|x| *x))
        };
        RtSummary {
            sched_fifo: all(|g| g.sched_fifo),
            mlockall: all(|g| g.mlockall),
            affinity: all(|g| g.affinity),
            pm_qos: all(|g| g.pm_qos),
            timer_slack: all(|g| g.timer_slack),
            per_process: *rt,
            threads: Default::default(),
            keep_awake: None,
        }
    }
}

/// `timing` in `summary.json` (process modes).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimingSummary {
    /// Overshoot of the supervisor's timer sleep: return time minus requested wake time,
    /// before any spin (realtime) — the quantity `puma-bench timer` measures for a bare timer.
    pub wake_latency_us: Percentiles,
    /// Timer sleeps that overshot by more than 100 µs (realtime).
    pub wake_over_100us: u64,
    /// Timer sleeps that overshot by more than 1 ms, a whole period (realtime).
    pub wake_over_1ms: u64,
    /// Actual minus scheduled release, after the bounded spin (realtime).
    pub release_error_us: Percentiles,
    /// Release -> state published (realtime).
    pub state_latency_us: Percentiles,
    /// Release -> voltage received at the plant (realtime), one sample per released tick: late
    /// voltages at their real lateness, a voltage that never came as at least one period.
    pub loop_latency_us: Percentiles,
    /// The loop hop by hop (realtime): one sample per released tick that has both ends of the
    /// hop (a lost state or voltage has no hop; the loop latency counts it, and
    /// `hops_lost` says how many ticks each hop lacks).
    pub hops_us: HopsSummary,
    /// Released ticks without a sample of each hop (one of its ends never came).
    pub hops_lost: HopsLost,
    /// How plant and controller waited for their inputs (`event`, `timed-poll`; `none`
    /// in-process).
    pub handoff: &'static str,
    /// CPU time each process spent polling for its inputs, µs per released tick (0 unless
    /// `timed-poll`).
    pub poll_us_per_tick: PollSummary,
    /// The plant's step.
    pub plant_compute_us: Percentiles,
    /// The control law.
    pub controller_compute_us: Percentiles,
    /// Released ticks whose voltage did not reach the plant before the next release.
    pub deadline_misses: u64,
    /// Ticks skipped because their release came more than a period late.
    pub skipped_ticks: u64,
    /// Longest run of consecutive misses.
    pub max_consecutive_misses: u32,
    /// Periods the plant integrated with a held voltage, whoever caused it: the deadline
    /// misses (the released ticks it merged into a later step included) and the releases the
    /// supervisor skipped.
    pub held_ticks: u64,
    /// Longest run of held periods in a row (what `realtime.max_consecutive_misses` acts on).
    pub max_consecutive_held: u32,
    /// Released ticks whose voltage never reached the plant (a subset of the misses).
    pub voltages_lost: u64,
    /// Released ticks whose state never came.
    pub states_lost: u64,
    /// Ticks the scenario asked for.
    pub ticks_scheduled: u64,
    /// Ticks released (`ticks_released + skipped_ticks = ticks_scheduled` for a full run).
    pub ticks_released: u64,
    /// Released ticks whose voltage the plant applied (`+ deadline_misses = ticks_released`).
    pub voltages_received: u64,
    /// Ticks per second of wall time (lockstep; also given for realtime).
    pub ticks_per_s: f64,
    /// States that arrived out of order (must be 0).
    pub reordered_states: u64,
    /// Log events that did not fit the preallocated log.
    pub events_dropped: u64,
    /// What was granted.
    pub rt: RtSummary,
}

/// CPU time spent polling, µs per released tick, per process.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PollSummary {
    /// The plant's.
    pub plant: f64,
    /// The controller's.
    pub controller: f64,
}

impl PollSummary {
    fn of<S>(a: &Accountant<S>) -> Self {
        let per_tick = |ns: u64| {
            if a.released == 0 {
                0.0
            } else {
                ns as f64 * 1e-3 / a.released as f64
            }
        };
        PollSummary {
            plant: per_tick(a.plant_poll_ns),
            controller: per_tick(a.controller_poll_ns),
        }
    }
}

impl TimingSummary {
    /// The timing of a process run.
    pub fn of<S>(
        a: &Accountant<S>,
        ticks_scheduled: u64,
        loop_wall_s: f64,
        rt: &puma_record::outcome::RtByProcess,
    ) -> Self {
        TimingSummary {
            wake_latency_us: a.wake.percentiles(),
            wake_over_100us: a.wake_over_100us,
            wake_over_1ms: a.wake_over_1ms,
            release_error_us: a.release_error.percentiles(),
            state_latency_us: a.timing.state.percentiles(),
            loop_latency_us: a.timing.loop_latency.percentiles(),
            hops_us: a.timing.hops.percentiles(),
            hops_lost: a.timing.hops_lost(),
            handoff: a.handoff.map_or("none", |h| h.name()),
            poll_us_per_tick: PollSummary::of(a),
            plant_compute_us: a.timing.plant_compute.percentiles(),
            controller_compute_us: a.timing.controller_compute.percentiles(),
            deadline_misses: a.deadline_misses,
            skipped_ticks: a.skipped,
            max_consecutive_misses: a.max_consecutive_misses,
            held_ticks: a.deadline_misses + a.skipped,
            max_consecutive_held: a.max_consecutive_held,
            voltages_lost: a.timing.voltages_lost,
            states_lost: a.timing.states_lost,
            ticks_scheduled,
            ticks_released: a.released,
            voltages_received: a.voltages_applied,
            ticks_per_s: if loop_wall_s > 0.0 {
                a.released as f64 / loop_wall_s
            } else {
                0.0
            },
            reordered_states: a.reordered_states,
            events_dropped: a.events_dropped,
            rt: RtSummary::of(rt),
        }
    }

    /// A readable table.
    pub fn table(&self, mode: &str) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{:<26}{:>9}{:>9}{:>9}{:>9}{:>10}{:>8}",
            "timing (us)", "p50", "p90", "p99", "p99.9", "max", "count"
        );
        let mut row = |name: &str, p: &Percentiles| {
            let _ = writeln!(
                s,
                "{:<26}{:>9.1}{:>9.1}{:>9.1}{:>9.1}{:>10.1}{:>8}",
                name, p.p50, p.p90, p.p99, p.p999, p.max, p.count
            );
        };
        if mode == "realtime" {
            row("wake (timer overshoot)", &self.wake_latency_us);
            row("release error", &self.release_error_us);
            row("state latency", &self.state_latency_us);
            row("loop latency", &self.loop_latency_us);
        }
        row("plant compute", &self.plant_compute_us);
        row("controller compute", &self.controller_compute_us);
        let _ = writeln!(
            s,
            "ticks: {} scheduled, {} released, {} skipped; voltages: {} on time, {} deadline misses (longest run {}, {} never reached the plant); {} periods held (longest run {}); {:.0} ticks/s",
            self.ticks_scheduled, self.ticks_released, self.skipped_ticks, self.voltages_received, self.deadline_misses, self.max_consecutive_misses, self.voltages_lost, self.held_ticks, self.max_consecutive_held, self.ticks_per_s
        );
        let knob = |v: Option<bool>| match v {
            Some(true) => "yes",
            Some(false) => "REFUSED",
            None => "off",
        };
        let _ = writeln!(
            s,
            "rt: sched_fifo {}, affinity {}, mlockall {}, timer_slack {}, pm_qos {}",
            knob(self.rt.sched_fifo),
            knob(self.rt.affinity),
            knob(self.rt.mlockall),
            knob(self.rt.timer_slack),
            knob(self.rt.pm_qos)
        );
        if let Some(k) = &self.rt.keep_awake {
            // The same line: `rt: ..., keep_awake on (cpu 1: why)`.
            s.pop();
            let _ = writeln!(s, ", {}", k.line());
        }
        if mode == "realtime" {
            let h = &self.hops_us;
            let _ = writeln!(
                s,
                "hand-off: {} (polling, us per tick: plant {:.1}, controller {:.1}); loop hop by hop, p50 us: release -> plant {:.1}, plant step {:.1}, state -> controller {:.1}, controller step {:.1}, voltage -> plant {:.1}",
                self.handoff,
                self.poll_us_per_tick.plant,
                self.poll_us_per_tick.controller,
                h.release_to_plant.p50,
                h.plant_step.p50,
                h.state_to_controller.p50,
                h.controller_step.p50,
                h.voltage_to_plant.p50
            );
            let lost = &self.hops_lost;
            if lost.total() > 0 {
                let _ = writeln!(
                    s,
                    "released ticks without a hop (an end never came): release -> plant {}, plant step {}, state -> controller {}, controller step {}, voltage -> plant {}",
                    lost.release_to_plant,
                    lost.plant_step,
                    lost.state_to_controller,
                    lost.controller_step,
                    lost.voltage_to_plant
                );
            }
        }
        s
    }
}
