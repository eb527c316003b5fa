//! The supervisor's per-tick bookkeeping of a process run: every sample stored by `seq`,
//! deadline misses, skipped ticks, latency histograms and the events to log. Everything is
//! allocated before the loop; the per-tick methods never allocate.

use crate::record::{RunMeta, RunRecord, TickRecord};
use puma_runtime::messages::{State, Tick, Voltage, NO_SEQ};
pub use puma_runtime::stats::{LatencyHistogram, Percentiles};
use serde::Serialize;

/// Something the log must say, recorded in the loop as a fixed-size value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// Voltage `seq` did not reach the plant before the next release.
    DeadlineMiss {
        /// The tick whose voltage was missing.
        seq: u64,
        /// Consecutive misses so far.
        run: u32,
    },
    /// The release came more than a period late; `count` ticks from `first` were skipped.
    Skipped {
        /// First skipped tick.
        first: u64,
        /// How many.
        count: u64,
    },
    /// State `seq` did not arrive before the next release.
    StateMissing {
        /// The tick.
        seq: u64,
    },
}

/// Bookkeeping of one run.
pub struct Accountant {
    ticks: Vec<Option<Tick>>,
    states: Vec<Option<State>>,
    voltages: Vec<Option<Voltage>>,
    /// Whether the controller answered each tick.
    answered: Vec<bool>,
    /// Release time of each released tick, ns (0: not released).
    releases: Vec<u64>,
    /// Whether each released tick is one of the run's ticks (not safe stop or shutdown).
    counted: Vec<bool>,
    /// Wake latency of the supervisor at each release.
    pub wake: LatencyHistogram,
    /// Release -> state published.
    pub state: LatencyHistogram,
    /// Release -> voltage received by the plant.
    pub loop_latency: LatencyHistogram,
    /// Plant compute time per tick.
    pub plant_compute: LatencyHistogram,
    /// Controller compute time per tick.
    pub controller_compute: LatencyHistogram,
    /// Ticks released (published).
    pub released: u64,
    /// Ticks skipped (their release came more than a period late).
    pub skipped: u64,
    /// Released ticks whose voltage the plant applied on time (from `State::applied_voltage_seq`).
    pub voltages_applied: u64,
    /// Released ticks whose voltage the plant did not get in time (authoritative count).
    pub deadline_misses: u64,
    /// Current run of consecutive misses (fast path: the supervisor's own view at each release).
    pub consecutive_misses: u32,
    /// Longest run of consecutive misses.
    pub max_consecutive_misses: u32,
    /// Seq of the newest state accounted.
    last_state_seq: Option<u64>,
    /// Seq of the newest tick released.
    last_released: Option<u64>,
    /// States whose seq went backwards or repeated (must stay 0).
    pub reordered_states: u64,
    events: Vec<Event>,
    /// Events that did not fit the preallocated log.
    pub events_dropped: u64,
}

/// Capacity of the event log.
const MAX_EVENTS: usize = 8192;

impl Accountant {
    /// Room for `ticks` ticks (plus the final accounting tick).
    pub fn new(ticks: u64) -> Self {
        let n = ticks as usize + 2;
        Accountant {
            ticks: vec![None; n],
            states: vec![None; n],
            voltages: vec![None; n],
            answered: vec![false; n],
            releases: vec![0; n],
            counted: vec![false; n],
            wake: LatencyHistogram::new(),
            state: LatencyHistogram::new(),
            loop_latency: LatencyHistogram::new(),
            plant_compute: LatencyHistogram::new(),
            controller_compute: LatencyHistogram::new(),
            released: 0,
            skipped: 0,
            voltages_applied: 0,
            deadline_misses: 0,
            consecutive_misses: 0,
            max_consecutive_misses: 0,
            last_state_seq: None,
            last_released: None,
            reordered_states: 0,
            events: Vec::with_capacity(MAX_EVENTS),
            events_dropped: 0,
        }
    }

    #[inline]
    fn event(&mut self, e: Event) {
        if self.events.len() < self.events.capacity() {
            self.events.push(e);
        } else {
            self.events_dropped += 1;
        }
    }

    /// The events recorded.
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// Tick `t` was published (released at `release_ns`, 0 without a clock). `counted`: one of
    /// the run's ticks (not a safe-stop or shutdown tick). Repeats of the start-up hello are not
    /// counted again.
    #[inline]
    pub fn released(&mut self, t: &Tick, release_ns: u64, counted: bool) {
        let i = t.seq as usize;
        if i < self.ticks.len() && self.ticks[i].is_none() {
            self.ticks[i] = Some(*t);
            self.releases[i] = release_ns;
            self.counted[i] = counted;
            if counted {
                self.released += 1;
            }
            self.last_released = self.last_released.max(Some(t.seq));
        }
    }

    /// `count` ticks from `first` were skipped.
    #[inline]
    pub fn skip(&mut self, first: u64, count: u64) {
        self.skipped += count;
        self.event(Event::Skipped { first, count });
    }

    /// A voltage sample arrived (or the marker of a withheld one).
    #[inline]
    pub fn voltage(&mut self, v: &Voltage) {
        let i = v.seq as usize;
        if i < self.voltages.len() {
            if !v.carries_voltage() {
                self.answered[i] = true;
                return;
            }
            if self.voltages[i].is_none() {
                self.controller_compute.record_ns(v.compute_ns);
            }
            self.voltages[i] = Some(*v);
            self.answered[i] = true;
        }
    }

    /// Whether voltage `seq` was received in time for a release at `deadline_ns` (0: no clock).
    #[inline]
    pub fn has_voltage(&self, seq: u64, deadline_ns: u64) -> bool {
        match self.voltages.get(seq as usize).copied().flatten() {
            Some(v) => deadline_ns == 0 || v.t_sent_ns <= deadline_ns,
            None => false,
        }
    }

    /// Whether the controller answered tick `seq` at all (a voltage, or a withheld one's marker).
    #[inline]
    pub fn has_answer(&self, seq: u64) -> bool {
        self.answered.get(seq as usize).copied().unwrap_or(false)
    }

    /// Voltage `seq`, if received.
    pub fn voltage_of(&self, seq: u64) -> Option<Voltage> {
        self.voltages.get(seq as usize).copied().flatten()
    }

    /// Whether state `seq` was received.
    #[inline]
    pub fn has_state(&self, seq: u64) -> bool {
        self.states.get(seq as usize).is_some_and(|s| s.is_some())
    }

    /// A state sample arrived: the authoritative account of the previous released tick's voltage.
    #[inline]
    pub fn state(&mut self, s: &State) {
        if let Some(last) = self.last_state_seq {
            if s.seq < last {
                self.reordered_states += 1;
                return;
            }
            if s.seq == last {
                // A repeated start-up answer: keep the newest (it has seen every command).
                if let Some(slot) = self.states.get_mut(s.seq as usize) {
                    *slot = Some(*s);
                }
                return;
            }
        }
        let i = s.seq as usize;
        if i >= self.states.len() {
            return;
        }
        self.states[i] = Some(*s);
        let release = self.releases[i];
        if release != 0 {
            self.state.record_ns(s.t_sent_ns.saturating_sub(release));
        }
        self.plant_compute.record_ns(s.compute_ns);
        if let Some(prev) = self.last_state_seq.filter(|p| self.counted[*p as usize]) {
            // The voltage of the previous released tick was due for this step.
            if s.applied_voltage_seq == prev && s.applied_voltage_seq != NO_SEQ {
                self.voltages_applied += 1;
                let r = self.releases[prev as usize];
                if r != 0 && s.t_voltage_received_ns != 0 {
                    self.loop_latency
                        .record_ns(s.t_voltage_received_ns.saturating_sub(r));
                }
            } else {
                self.deadline_misses += 1;
            }
        }
        if let Some(prev) = self.last_state_seq {
            // Released ticks the plant never answered (it found a newer tick waiting and merged
            // them into this step): their voltages were never applied.
            for t in prev + 1..s.seq {
                let t = t as usize;
                if t < self.counted.len() && self.counted[t] {
                    self.deadline_misses += 1;
                }
            }
        }
        self.last_state_seq = Some(s.seq);
    }

    /// The supervisor's fast view at a release: was voltage `seq` in time? Updates the run of
    /// consecutive misses and returns it.
    #[inline]
    pub fn check_deadline(&mut self, seq: u64, deadline_ns: u64) -> u32 {
        if self.has_voltage(seq, deadline_ns) {
            self.consecutive_misses = 0;
        } else {
            self.consecutive_misses += 1;
            self.max_consecutive_misses = self.max_consecutive_misses.max(self.consecutive_misses);
            let run = self.consecutive_misses;
            self.event(Event::DeadlineMiss { seq, run });
            if !self.has_state(seq) {
                self.event(Event::StateMissing { seq });
            }
        }
        self.consecutive_misses
    }

    /// The seq of the newest tick released.
    pub fn last_released(&self) -> Option<u64> {
        self.last_released
    }

    /// The seq of the state accounted last.
    pub fn last_state_seq(&self) -> Option<u64> {
        self.last_state_seq
    }

    /// The record of the run: every tick `< ticks` that was released, with its state and voltage.
    pub fn take_record(&mut self, meta: RunMeta, ticks: u64) -> RunRecord {
        let mut record = RunRecord::with_capacity(meta, ticks as usize);
        for i in 0..(ticks as usize).min(self.ticks.len()) {
            if let (Some(tick), Some(state)) = (self.ticks[i], self.states[i]) {
                record.ticks.push(TickRecord {
                    tick,
                    state,
                    voltage: self.voltages[i],
                });
            }
        }
        record
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use puma_model::trajectory::ReferenceSample;
    use puma_model::Vec6;
    use puma_runtime::alloc_counter::count_allocations;
    use puma_runtime::messages::{ControllerKind, TickMode};

    fn tick(k: u64) -> Tick {
        let r = ReferenceSample {
            q: Vec6::zeros(),
            qd: Vec6::zeros(),
            qdd: Vec6::zeros(),
            cartesian: None,
        };
        Tick::new(k, TickMode::Run, k * 1_000_000, &r)
    }

    fn state(k: u64, applied: u64) -> State {
        State {
            applied_voltage_seq: applied,
            compute_ns: 10,
            ..State::zeroed(k)
        }
    }

    #[test]
    fn every_released_tick_is_accounted_and_nothing_allocates() {
        let mut a = Accountant::new(100);
        let (_, n) = count_allocations(|| {
            for k in 0..10u64 {
                a.released(&tick(k), 0, true);
                // Voltage 4 is missing.
                if k != 4 {
                    a.voltage(&Voltage::zeroed(k, ControllerKind::Ansmc));
                }
                let applied = if k == 0 || k == 5 { NO_SEQ } else { k - 1 };
                a.state(&state(k, applied));
                a.check_deadline(k, 0);
            }
            // Final accounting tick.
            a.released(&tick(10), 0, false);
            a.state(&state(10, 9));
        });
        assert_eq!(n, 0);
        assert_eq!(a.released, 10);
        assert_eq!(a.voltages_applied + a.deadline_misses, a.released);
        assert_eq!(a.deadline_misses, 1);
        assert_eq!(a.max_consecutive_misses, 1);
        assert_eq!(a.events(), &[Event::DeadlineMiss { seq: 4, run: 1 }]);
        // A released tick the plant merged into the next step counts as a miss.
        let mut b = Accountant::new(10);
        for k in 0..4u64 {
            b.released(&tick(k), 0, true);
        }
        b.state(&state(0, NO_SEQ));
        b.state(&state(1, 0));
        b.state(&state(3, 1)); // tick 2 was never answered
        b.released(&tick(4), 0, false);
        b.state(&state(4, 3));
        assert_eq!(b.voltages_applied + b.deadline_misses, b.released);
        assert_eq!(b.deadline_misses, 1);
        // The counter really counts in this test binary.
        let (_, n) = count_allocations(|| std::hint::black_box(vec![0u8; 8]));
        assert_eq!(n, 1);
    }
}

/// The real-time knobs granted, as `summary.json` reports them: each is true when every
/// process that asked for it got it (`null` when none asked), with the details per process.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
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
    pub per_process: crate::stack::RtByProcess,
}

impl RtSummary {
    /// Combine the knobs of the three processes.
    pub fn of(rt: &crate::stack::RtByProcess) -> Self {
        use puma_runtime::rt::RtGranted;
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
        }
    }
}

/// `timing` in `summary.json` (process modes).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimingSummary {
    /// Actual - scheduled release (realtime).
    pub wake_latency_us: Percentiles,
    /// Release -> state published (realtime).
    pub state_latency_us: Percentiles,
    /// Release -> voltage received at the plant (realtime).
    pub loop_latency_us: Percentiles,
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

impl TimingSummary {
    /// The timing of a process run.
    pub fn of(run: &crate::stack::StackRun) -> Self {
        let a = &run.accountant;
        TimingSummary {
            wake_latency_us: a.wake.percentiles(),
            state_latency_us: a.state.percentiles(),
            loop_latency_us: a.loop_latency.percentiles(),
            plant_compute_us: a.plant_compute.percentiles(),
            controller_compute_us: a.controller_compute.percentiles(),
            deadline_misses: a.deadline_misses,
            skipped_ticks: a.skipped,
            max_consecutive_misses: a.max_consecutive_misses,
            ticks_scheduled: run.ticks_scheduled,
            ticks_released: a.released,
            voltages_received: a.voltages_applied,
            ticks_per_s: if run.loop_wall_s > 0.0 {
                a.released as f64 / run.loop_wall_s
            } else {
                0.0
            },
            reordered_states: a.reordered_states,
            events_dropped: a.events_dropped,
            rt: RtSummary::of(&run.rt),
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
            row("wake latency", &self.wake_latency_us);
            row("state latency", &self.state_latency_us);
            row("loop latency", &self.loop_latency_us);
        }
        row("plant compute", &self.plant_compute_us);
        row("controller compute", &self.controller_compute_us);
        let _ = writeln!(
            s,
            "ticks: {} scheduled, {} released, {} skipped; voltages: {} on time, {} deadline misses (longest run {}); {:.0} ticks/s",
            self.ticks_scheduled, self.ticks_released, self.skipped_ticks, self.voltages_received, self.deadline_misses, self.max_consecutive_misses, self.ticks_per_s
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
        s
    }
}
