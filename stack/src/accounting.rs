//! The supervisor's per-tick bookkeeping of a process run: the samples of the ticks in flight in
//! a fixed ring, deadline misses, skipped ticks, latency histograms and the events to log. Each
//! tick, once complete, goes to the run's [`TickSink`] and leaves the ring, so memory does not
//! grow with the run. Everything is allocated before the loop; the per-tick methods never
//! allocate.

use puma_messages::{State, Tick, Voltage, NO_SEQ};
use puma_record::record::{RunCounters, TickRecord, TickSink};
pub use puma_record::stats::{LatencyHistogram, Percentiles};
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

/// Ticks in flight the accountant holds (a power of two; 8 s at 1 kHz). A tick leaves the ring
/// when a later state completes it; one still waiting when its slot is needed again is settled
/// then (its latency samples as lost).
pub const RING: usize = 8192;

/// The samples of one tick in flight.
#[derive(Debug, Clone, Copy)]
struct Slot {
    /// The tick this slot holds (`u64::MAX`: none).
    seq: u64,
    tick: Option<Tick>,
    state: Option<State>,
    voltage: Option<Voltage>,
    /// The controller answered (a voltage, or a withheld one's marker).
    answered: bool,
    /// Release time, ns (0: no clock).
    release: u64,
    /// One of the run's ticks (not a safe-stop or shutdown tick).
    counted: bool,
    /// How many of the run's ticks were released up to and including this one.
    ordinal: u64,
}

const EMPTY: Slot = Slot {
    seq: u64::MAX,
    tick: None,
    state: None,
    voltage: None,
    answered: false,
    release: 0,
    counted: false,
    ordinal: 0,
};

/// The loop of a realtime run, hop by hop (one sample per released tick that has both ends).
pub struct Hops {
    /// Release -> the plant received the tick (its wake-up).
    pub release_to_plant: LatencyHistogram,
    /// The plant received the tick -> state published (the step and the publish).
    pub plant_step: LatencyHistogram,
    /// State published -> the controller received it (its wake-up).
    pub state_to_controller: LatencyHistogram,
    /// The controller received the state -> voltage published (the law and the publish).
    pub controller_step: LatencyHistogram,
    /// Voltage published -> the plant received it (its wake-up).
    pub voltage_to_plant: LatencyHistogram,
}

impl Hops {
    fn new() -> Self {
        Hops {
            release_to_plant: LatencyHistogram::new(),
            plant_step: LatencyHistogram::new(),
            state_to_controller: LatencyHistogram::new(),
            controller_step: LatencyHistogram::new(),
            voltage_to_plant: LatencyHistogram::new(),
        }
    }

    /// Their percentiles, µs.
    pub fn percentiles(&self) -> HopsSummary {
        HopsSummary {
            release_to_plant: self.release_to_plant.percentiles(),
            plant_step: self.plant_step.percentiles(),
            state_to_controller: self.state_to_controller.percentiles(),
            controller_step: self.controller_step.percentiles(),
            voltage_to_plant: self.voltage_to_plant.percentiles(),
        }
    }
}

/// [`Hops`] in `summary.json` (`timing.hops_us`) and `puma-bench loop` (`stack.hops_us`), µs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HopsSummary {
    /// Release -> the plant received the tick.
    pub release_to_plant: Percentiles,
    /// The plant received the tick -> state published.
    pub plant_step: Percentiles,
    /// State published -> the controller received it.
    pub state_to_controller: Percentiles,
    /// The controller received the state -> voltage published.
    pub controller_step: Percentiles,
    /// Voltage published -> the plant received it.
    pub voltage_to_plant: Percentiles,
}

impl HopsSummary {
    /// Each hop with its name, in the loop's order.
    pub fn named(&self) -> [(&'static str, &Percentiles); 5] {
        [
            ("release -> plant", &self.release_to_plant),
            ("plant step", &self.plant_step),
            ("state -> controller", &self.state_to_controller),
            ("controller step", &self.controller_step),
            ("voltage -> plant", &self.voltage_to_plant),
        ]
    }
}

/// Bookkeeping of one run, handing complete ticks to `S`.
pub struct Accountant<S> {
    ring: Vec<Slot>,
    /// Ticks `< limit` are the run's record (`u64::MAX`: a run without an end).
    limit: u64,
    /// The first tick not yet handed to the tally.
    emit_cursor: u64,
    /// Where complete ticks go.
    pub sink: S,
    /// The controller's real-time knobs, from its newest voltage.
    pub controller_rt_bits: Option<u32>,
    /// Overshoot of the supervisor's timer sleep at each release (return minus requested wake
    /// time, before any spin).
    pub wake: LatencyHistogram,
    /// Actual minus scheduled release (what the bounded spin leaves).
    pub release_error: LatencyHistogram,
    /// Timer sleeps that overshot by more than 100 µs.
    pub wake_over_100us: u64,
    /// Timer sleeps that overshot by more than 1 ms.
    pub wake_over_1ms: u64,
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
    /// Current run of consecutive misses, as the plant decided them.
    pub consecutive_misses: u32,
    /// Longest run of consecutive misses.
    pub max_consecutive_misses: u32,
    /// Seq of the newest state accounted.
    last_state_seq: Option<u64>,
    /// The ordinal (released ticks up to it) of the tick of the newest state.
    answered_ordinal: u64,
    /// Seq of the newest tick released.
    last_released: Option<u64>,
    /// States whose seq went backwards or repeated (must stay 0).
    pub reordered_states: u64,
    events: Vec<Event>,
    /// Events that did not fit the preallocated log.
    pub events_dropped: u64,
    /// The period, ns (0: no clock, no latency samples).
    period_ns: u64,
    /// The first released tick still waiting for its loop-latency sample.
    loop_cursor: u64,
    /// The first released tick still waiting for its state-latency sample.
    state_cursor: u64,
    /// Released ticks whose voltage never reached the plant (each a loop-latency sample of at
    /// least one period).
    pub voltages_lost: u64,
    /// The loop hop by hop, from the samples' own time stamps (one clock for all processes).
    pub hops: Hops,
    /// The hand-off mode of the run (`None`: no processes, in-process).
    pub handoff: Option<puma_scenario::Handoff>,
    /// Time the plant process spent polling, from its newest state, ns.
    pub plant_poll_ns: u64,
    /// Time the controller process spent polling, from its newest voltage, ns.
    pub controller_poll_ns: u64,
    /// Released ticks whose state never came (each a state-latency sample of at least one
    /// period).
    pub states_lost: u64,
    /// [`Accountant::finish`] ran.
    finished: bool,
}

/// Deadline misses the plant decided with one state (for the `/log` lines).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Missed {
    /// The first tick whose voltage was not applied.
    pub first: u64,
    /// How many ticks from `first`.
    pub count: u64,
    /// Consecutive misses after them.
    pub run: u32,
}

/// Capacity of the event log.
const MAX_EVENTS: usize = 8192;

impl<S: TickSink> Accountant<S> {
    /// A run of `ticks` ticks without a clock, handing complete ticks to `sink`.
    pub fn new(ticks: u64, sink: S) -> Self {
        Self::with_period(ticks, 0, sink)
    }

    /// A run of `ticks` ticks (`u64::MAX`: without an end) on a clock of period `period_ns`
    /// (0: none), handing complete ticks to `sink`.
    pub fn with_period(ticks: u64, period_ns: u64, sink: S) -> Self {
        Accountant {
            ring: vec![EMPTY; RING],
            limit: ticks,
            emit_cursor: 0,
            sink,
            controller_rt_bits: None,
            wake: LatencyHistogram::new(),
            release_error: LatencyHistogram::new(),
            wake_over_100us: 0,
            wake_over_1ms: 0,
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
            answered_ordinal: 0,
            last_released: None,
            reordered_states: 0,
            events: Vec::with_capacity(MAX_EVENTS),
            events_dropped: 0,
            period_ns,
            loop_cursor: 0,
            state_cursor: 0,
            voltages_lost: 0,
            hops: Hops::new(),
            handoff: None,
            plant_poll_ns: 0,
            controller_poll_ns: 0,
            states_lost: 0,
            finished: false,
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
        let ordinal = self.released + u64::from(counted);
        let Some(slot) = self.claim(t.seq, release_ns) else {
            return;
        };
        if slot.tick.is_some() {
            // A repeat (the start-up hello): the first release counts.
            return;
        }
        slot.tick = Some(*t);
        slot.release = release_ns;
        slot.counted = counted;
        slot.ordinal = ordinal;
        self.released = ordinal;
        self.last_released = self.last_released.max(Some(t.seq));
    }

    /// Everything before `seq` leaves the ring: handed to the tally if complete, latency
    /// samples of at least a period (at `now_ns`) if still waiting.
    fn settle_before(&mut self, seq: u64, now_ns: u64) {
        self.emit_before(seq);
        while self.loop_cursor < seq {
            self.lost_voltage(self.loop_cursor, now_ns);
            self.loop_cursor += 1;
        }
        while self.state_cursor < seq {
            self.lost_state(self.state_cursor, now_ns);
            self.state_cursor += 1;
        }
    }

    /// Hand every complete tick before `seq` (and of the run's record) to the tally.
    #[inline]
    fn emit_before(&mut self, seq: u64) {
        let end = seq.min(self.limit);
        while self.emit_cursor < end {
            let k = self.emit_cursor;
            if let Some(slot) = self.slot(k) {
                if let (Some(tick), Some(state)) = (slot.tick, slot.state) {
                    if tick.mode() == Some(puma_messages::TickMode::Shutdown) {
                        // The end of the run, not one of its ticks (as in the recording).
                        self.emit_cursor += 1;
                        continue;
                    }
                    let rec = TickRecord {
                        tick,
                        state,
                        voltage: slot.voltage,
                        withheld: slot.answered && slot.voltage.is_none(),
                    };
                    self.sink.push(&rec);
                }
            }
            self.emit_cursor += 1;
        }
    }

    /// The slot of tick `seq`, if the ring still holds it.
    #[inline]
    fn slot(&self, seq: u64) -> Option<&Slot> {
        let s = &self.ring[seq as usize % RING];
        (s.seq == seq).then_some(s)
    }

    #[inline]
    fn slot_mut(&mut self, seq: u64) -> Option<&mut Slot> {
        let s = &mut self.ring[seq as usize % RING];
        (s.seq == seq).then_some(s)
    }

    /// The slot of tick `seq`, taking it over if it holds an older tick (settled first: its
    /// samples as lost at `now_ns`); `None` for a tick older than the ring holds.
    #[inline]
    fn claim(&mut self, seq: u64, now_ns: u64) -> Option<&mut Slot> {
        let i = seq as usize % RING;
        let held = self.ring[i].seq;
        if held != seq {
            if held != u64::MAX && held > seq {
                return None;
            }
            if held != u64::MAX {
                // RING ticks old and still not complete: settle it now.
                self.settle_before(held + 1, now_ns);
            }
            self.ring[i] = Slot { seq, ..EMPTY };
        }
        Some(&mut self.ring[i])
    }

    /// The run's counters so far, without allocating.
    #[inline]
    pub fn counters(&self) -> RunCounters {
        RunCounters {
            ticks_released: self.released,
            skipped_ticks: self.skipped,
            deadline_misses: self.deadline_misses,
            voltages_lost: self.voltages_lost,
        }
    }

    /// The supervisor's timer sleep before a release overshot by `ns`.
    #[inline]
    pub fn woke(&mut self, ns: u64) {
        self.wake.record_ns(ns);
        self.wake_over_100us += u64::from(ns > 100_000);
        self.wake_over_1ms += u64::from(ns > 1_000_000);
    }

    /// The start-up handshake is over: tick 0 (the hello) was answered before the clock
    /// started, so on the clock (its nominal release is the loop's start) its state and voltage
    /// were at the plant with no delay. One sample of 0 each, so that every released tick has
    /// its sample; nothing without a clock.
    pub fn handshake_done(&mut self) {
        if self.period_ns == 0 {
            return;
        }
        if self.state_cursor == 1 && self.has_state(0) {
            self.state.record_ns(0);
        }
        if self.loop_cursor == 0 && self.has_voltage(0, 0) {
            self.loop_latency.record_ns(0);
            self.loop_cursor = 1;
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
        self.controller_poll_ns = self.controller_poll_ns.max(v.poll_ns);
        let carries = v.carries_voltage();
        let Some(slot) = self.claim(v.seq, v.t_sent_ns) else {
            return;
        };
        slot.answered = true;
        if !carries {
            return;
        }
        let first = slot.voltage.is_none();
        slot.voltage = Some(*v);
        let has_state = slot.state.is_some();
        if first {
            self.controller_compute.record_ns(v.compute_ns);
            if has_state {
                self.controller_hops(v.seq);
            }
        }
        self.controller_rt_bits = Some(v.rt_granted);
    }

    /// Whether voltage `seq` was received in time for a release at `deadline_ns` (0: no clock).
    #[inline]
    pub fn has_voltage(&self, seq: u64, deadline_ns: u64) -> bool {
        match self.voltage_of(seq) {
            Some(v) => deadline_ns == 0 || v.t_sent_ns <= deadline_ns,
            None => false,
        }
    }

    /// Whether the controller answered tick `seq` at all (a voltage, or a withheld one's marker).
    #[inline]
    pub fn has_answer(&self, seq: u64) -> bool {
        self.slot(seq).is_some_and(|s| s.answered)
    }

    /// Voltage `seq`, if received.
    pub fn voltage_of(&self, seq: u64) -> Option<Voltage> {
        self.slot(seq).and_then(|s| s.voltage)
    }

    /// Whether state `seq` was received.
    #[inline]
    pub fn has_state(&self, seq: u64) -> bool {
        self.slot(seq).is_some_and(|s| s.state.is_some())
    }

    /// Whether tick `i` takes latency samples: one of the run's ticks, released on the clock.
    #[inline]
    fn clocked(&self, i: u64) -> bool {
        self.slot(i).is_some_and(|s| s.counted && s.release != 0)
    }

    /// The release time of tick `i` (0: none or no longer held).
    #[inline]
    fn release_of(&self, i: u64) -> u64 {
        self.slot(i).map_or(0, |s| s.release)
    }

    /// Whether tick `i` is one of the run's ticks.
    #[inline]
    fn counted(&self, i: u64) -> bool {
        self.slot(i).is_some_and(|s| s.counted)
    }

    /// Tick `i`'s voltage never reached the plant: a sample of at least a period.
    #[inline]
    fn lost_voltage(&mut self, i: u64, now_ns: u64) {
        if self.clocked(i) {
            let late = now_ns.saturating_sub(self.release_of(i));
            self.loop_latency.record_ns(late.max(self.period_ns));
            self.voltages_lost += 1;
        }
    }

    /// Tick `i`'s state never came: a sample of at least a period.
    #[inline]
    fn lost_state(&mut self, i: u64, now_ns: u64) {
        if self.clocked(i) {
            let late = now_ns.saturating_sub(self.release_of(i));
            self.state.record_ns(late.max(self.period_ns));
            self.states_lost += 1;
        }
    }

    /// Evidence that voltage `seq` reached the plant at `received_ns` (applied or too late):
    /// its loop-latency sample, and a sample of at least one period for every earlier released
    /// tick still waiting (the controller answers in order: those voltages never come).
    #[inline]
    fn voltage_reached_plant(&mut self, seq: u64, received_ns: u64) {
        while self.loop_cursor < seq {
            self.lost_voltage(self.loop_cursor, received_ns);
            self.loop_cursor += 1;
        }
        if self.loop_cursor == seq {
            if self.clocked(seq) {
                self.loop_latency
                    .record_ns(received_ns.saturating_sub(self.release_of(seq)));
                if let Some(v) = self.voltage_of(seq) {
                    self.hops
                        .voltage_to_plant
                        .record_ns(received_ns.saturating_sub(v.t_sent_ns));
                }
            }
            self.loop_cursor += 1;
        }
    }

    /// The controller's two hops of tick `seq`, once its state and its voltage are both in.
    #[inline]
    fn controller_hops(&mut self, seq: u64) {
        if !self.clocked(seq) {
            return;
        }
        let Some(slot) = self.slot(seq) else { return };
        if let (Some(s), Some(v)) = (slot.state, slot.voltage) {
            if v.t_state_received_ns != 0 {
                self.hops
                    .state_to_controller
                    .record_ns(v.t_state_received_ns.saturating_sub(s.t_sent_ns));
                self.hops
                    .controller_step
                    .record_ns(v.t_sent_ns.saturating_sub(v.t_state_received_ns));
            }
        }
    }

    /// State `seq` was published at `sent_ns`: its state-latency sample, and one of at least a
    /// period for every earlier released tick whose state never came (merged by the plant).
    #[inline]
    fn state_published(&mut self, seq: u64, sent_ns: u64) {
        while self.state_cursor < seq {
            self.lost_state(self.state_cursor, sent_ns);
            self.state_cursor += 1;
        }
        if self.state_cursor == seq {
            if self.clocked(seq) {
                self.state
                    .record_ns(sent_ns.saturating_sub(self.release_of(seq)));
            }
            self.state_cursor += 1;
        }
    }

    /// A deadline decision of the plant for released tick `seq`.
    #[inline]
    fn decided(&mut self, seq: u64, applied: bool, missed: &mut Option<Missed>) {
        self.sink.decided(seq, applied);
        if applied {
            self.voltages_applied += 1;
            self.consecutive_misses = 0;
            return;
        }
        self.deadline_misses += 1;
        self.consecutive_misses += 1;
        self.max_consecutive_misses = self.max_consecutive_misses.max(self.consecutive_misses);
        let run = self.consecutive_misses;
        self.event(Event::DeadlineMiss { seq, run });
        match missed {
            Some(m) if m.first + m.count == seq => {
                m.count += 1;
                m.run = run;
            }
            _ => {
                *missed = Some(Missed {
                    first: seq,
                    count: 1,
                    run,
                })
            }
        }
    }

    /// A state sample arrived. It carries the plant's deadline decision for the previous
    /// released tick (`applied_voltage_seq`): the one rule every count, the run of consecutive
    /// misses, the safe stop and the `/log` lines follow. Returns the misses it decided.
    #[inline]
    pub fn state(&mut self, s: &State) -> Option<Missed> {
        self.plant_poll_ns = self.plant_poll_ns.max(s.poll_ns);
        if let Some(last) = self.last_state_seq {
            if s.seq < last {
                self.reordered_states += 1;
                return None;
            }
            if s.seq == last {
                // A repeated start-up answer: keep the newest (it has seen every command).
                if let Some(slot) = self.slot_mut(s.seq) {
                    slot.state = Some(*s);
                }
                return None;
            }
        }
        // Every tick before this state is complete now.
        self.emit_before(s.seq);
        let slot = self.claim(s.seq, s.t_sent_ns)?;
        slot.state = Some(*s);
        let has_voltage = slot.voltage.is_some();
        if self.clocked(s.seq) && s.t_tick_received_ns != 0 {
            let release = self.release_of(s.seq);
            self.hops
                .release_to_plant
                .record_ns(s.t_tick_received_ns.saturating_sub(release));
            self.hops
                .plant_step
                .record_ns(s.t_sent_ns.saturating_sub(s.t_tick_received_ns));
        }
        if has_voltage {
            // The voltage came first (drained before the state that it answers).
            self.controller_hops(s.seq);
        }
        self.state_published(s.seq, s.t_sent_ns);
        self.plant_compute.record_ns(s.compute_ns);
        // What reached the plant, lower seq first (a higher one proves the lower ones lost).
        let applied = (s.applied_voltage_seq != NO_SEQ && s.t_voltage_received_ns != 0)
            .then_some((s.applied_voltage_seq, s.t_voltage_received_ns));
        let late = (s.late_voltage_seq != NO_SEQ && s.t_late_voltage_received_ns != 0)
            .then_some((s.late_voltage_seq, s.t_late_voltage_received_ns));
        let (lo, hi) = match (applied, late) {
            (Some(a), Some(l)) if l.0 > a.0 => (Some(a), Some(l)),
            (a, l) => (l, a),
        };
        for (seq, t) in [lo, hi].into_iter().flatten() {
            self.voltage_reached_plant(seq, t);
        }
        let mut missed = None;
        if let Some(prev) = self.last_state_seq {
            // In order of seq. The voltage of the previous answered tick was due for this step.
            if self.counted(prev) {
                let on_time = s.applied_voltage_seq == prev && s.applied_voltage_seq != NO_SEQ;
                self.decided(prev, on_time, &mut missed);
            }
            // Released ticks the plant never answered (it found a newer tick waiting and merged
            // them into this step): their voltages were never applied.
            for t in prev + 1..s.seq {
                if self.counted(t) {
                    self.decided(t, false, &mut missed);
                }
            }
        }
        self.last_state_seq = Some(s.seq);
        if let Some(x) = self.slot(s.seq).filter(|x| x.tick.is_some()) {
            self.answered_ordinal = x.ordinal;
        }
        missed
    }

    /// At a release, once `due` (the tick released before) should have its state back: the run
    /// of misses to act on — the plant's consecutive misses plus the released ticks whose state
    /// is overdue (a stalled or dead plant decides nothing). Records a missing state.
    #[inline]
    pub fn miss_streak(&mut self, due: u64) -> u32 {
        // Released ticks only: a skipped release is no tick the plant could answer.
        let overdue = match self.last_released {
            Some(last) if last == due => self.released.saturating_sub(self.answered_ordinal),
            _ => due.saturating_sub(self.last_state_seq.unwrap_or(0)),
        };
        if overdue > 0 {
            self.event(Event::StateMissing { seq: due });
        }
        self.consecutive_misses
            .saturating_add(overdue.min(u32::MAX as u64) as u32)
    }

    /// The run is over at `end_ns`: every released tick still waiting for a sample gets one of
    /// at least a period (its voltage or state never came), and every released tick the plant
    /// never decided (no state came after it: the plant died or never woke again) is a deadline
    /// miss, its voltage never applied — so `voltages_applied + deadline_misses = released`
    /// holds for every run.
    pub fn finish(&mut self, end_ns: u64) {
        let Some(last) = self.last_released.max(self.last_state_seq) else {
            return;
        };
        if !std::mem::replace(&mut self.finished, true) {
            // The newest state decides nothing about its own tick: the next state would.
            let mut missed = None;
            for t in self.last_state_seq.unwrap_or(0)..=last {
                if self.counted(t) {
                    self.decided(t, false, &mut missed);
                }
            }
        }
        self.settle_before(last + 1, end_ns);
    }

    /// The seq of the newest tick released.
    pub fn last_released(&self) -> Option<u64> {
        self.last_released
    }

    /// The seq of the state accounted last.
    pub fn last_state_seq(&self) -> Option<u64> {
        self.last_state_seq
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use puma_messages::{ControllerKind, TickMode};
    use puma_model::trajectory::ReferenceSample;
    use puma_model::Vec6;
    use puma_record::alloc_counter::count_allocations;

    /// A sink that counts complete ticks and keeps the deadline decisions (room allocated up
    /// front, so the sink itself never allocates).
    struct Seen {
        ticks: u64,
        decided: Vec<(u64, bool)>,
    }

    impl TickSink for Seen {
        fn push(&mut self, _: &TickRecord) {
            self.ticks += 1;
        }
        fn decided(&mut self, seq: u64, applied: bool) {
            self.decided.push((seq, applied));
        }
    }

    fn tally() -> Seen {
        Seen {
            ticks: 0,
            decided: Vec::with_capacity(1024),
        }
    }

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
    fn every_released_tick_has_one_latency_sample_late_and_lost_ones_included() {
        let ms = 1_000_000u64;
        let mut a = Accountant::with_period(20, ms, tally());
        let r = |k: u64| 10 * ms + k * ms;
        a.released(&tick(0), 0, true);
        a.state(&state(0, NO_SEQ));
        let st = |k: u64, applied: u64, recv: u64, late: Option<(u64, u64)>| State {
            applied_voltage_seq: applied,
            t_voltage_received_ns: recv,
            late_voltage_seq: late.map_or(NO_SEQ, |l| l.0),
            t_late_voltage_received_ns: late.map_or(0, |l| l.1),
            t_sent_ns: r(k) + 10_000,
            ..state(k, applied)
        };
        for k in 1..=5 {
            a.released(&tick(k), r(k), true);
        }
        a.state(&st(1, 0, 1, None)); // hello's voltage: no clock, no sample
        a.state(&st(2, 1, r(1) + 20_000, None)); // voltage 1 on time
        a.state(&st(3, NO_SEQ, 0, None)); // voltage 2 missing at release 3
        a.state(&st(4, NO_SEQ, 0, Some((2, r(2) + 2_500_000)))); // voltage 2 came, too late
        a.state(&st(5, 4, r(4) + 20_000, None)); // voltage 4 applied: voltage 3 never came
        a.finish(r(5) + 5 * ms); // voltage 5 never came
        let l = a.loop_latency.percentiles();
        assert_eq!(
            l.count,
            a.released - 1,
            "one sample per clocked released tick"
        );
        assert_eq!(a.voltages_lost, 2);
        assert!(
            l.max >= 2500.0,
            "the late voltage at its real lateness: {l:?}"
        );
        assert_eq!(
            a.deadline_misses, 3,
            "voltages 2 and 3, and 5 (no later state applied it)"
        );
        assert_eq!(a.voltages_applied + a.deadline_misses, a.released);
        assert_eq!(a.state.percentiles().count, 5);
        assert_eq!(a.states_lost, 0);
    }

    #[test]
    fn ticks_a_dead_plant_never_decided_are_misses_and_reach_the_sink() {
        let mut a = Accountant::new(100, tally());
        for k in 0..3u64 {
            a.released(&tick(k), 0, true);
            a.state(&state(k, if k == 0 { NO_SEQ } else { k - 1 }));
        }
        // Killed before tick 3: ticks 3 and 4 released, no state ever again.
        a.released(&tick(3), 0, true);
        a.released(&tick(4), 0, true);
        a.finish(0);
        assert_eq!(a.released, 5);
        assert_eq!(a.voltages_applied, 2);
        assert_eq!(a.deadline_misses, 3, "voltages 2, 3 and 4 never applied");
        a.finish(0);
        assert_eq!(a.deadline_misses, 3, "finish decides once");
        assert_eq!(
            a.sink.decided,
            [(0, true), (1, true), (2, false), (3, false), (4, false)],
            "every decision, in order, reaches the sink (the faults' reports)"
        );
    }

    #[test]
    fn every_released_tick_is_accounted_and_nothing_allocates() {
        let mut a = Accountant::new(100, tally());
        let (_, n) = count_allocations(|| {
            for k in 0..10u64 {
                a.released(&tick(k), 0, true);
                // Voltage 4 is missing.
                if k != 4 {
                    a.voltage(&Voltage::zeroed(k, ControllerKind::Ansmc));
                }
                let applied = if k == 0 || k == 5 { NO_SEQ } else { k - 1 };
                a.state(&state(k, applied));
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
        let mut b = Accountant::new(10, tally());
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

    #[test]
    fn the_loop_is_measured_hop_by_hop_whichever_sample_comes_first() {
        let us = 1_000u64;
        let mut a = Accountant::with_period(20, 1_000 * us, tally());
        let r = |k: u64| 10_000 * us + k * 1_000 * us;
        for k in 1..=4u64 {
            a.released(&tick(k), r(k), true);
        }
        // Tick k: plant woken 10 us after the release, state out 5 us later, controller woken
        // 20 us after that, voltage out 3 us later, at the plant 7 us after that.
        let st = |k: u64| State {
            t_tick_received_ns: r(k) + 10 * us,
            t_sent_ns: r(k) + 15 * us,
            t_voltage_received_ns: if k > 1 { r(k - 1) + 45 * us } else { 0 },
            ..state(k, if k > 1 { k - 1 } else { NO_SEQ })
        };
        let v = |k: u64| Voltage {
            t_state_received_ns: r(k) + 35 * us,
            t_sent_ns: r(k) + 38 * us,
            ..Voltage::zeroed(k, ControllerKind::Ansmc)
        };
        a.state(&st(1));
        a.voltage(&v(1));
        // Tick 2: the voltage drained before its state.
        a.voltage(&v(2));
        a.state(&st(2));
        a.state(&st(3));
        let h = a.hops.percentiles();
        assert_eq!(h.release_to_plant.count, 3);
        assert_eq!(
            h.state_to_controller.count, 2,
            "ticks 1 and 2, in either order"
        );
        assert_eq!(
            h.voltage_to_plant.count, 2,
            "voltages 1 and 2 reached the plant"
        );
        let near = |p: &Percentiles, x: f64| (p.p50 - x).abs() < 0.1;
        assert!(near(&h.release_to_plant, 10.0), "{h:?}");
        assert!(near(&h.plant_step, 5.0), "{h:?}");
        assert!(near(&h.state_to_controller, 20.0), "{h:?}");
        assert!(near(&h.controller_step, 3.0), "{h:?}");
        assert!(near(&h.voltage_to_plant, 7.0), "{h:?}");
    }

    #[test]
    fn the_overdue_streak_counts_released_ticks_not_skipped_releases() {
        let mut a = Accountant::new(100, tally());
        for k in 0..3u64 {
            a.released(&tick(k), 0, true);
            a.state(&state(k, if k == 0 { NO_SEQ } else { k - 1 }));
        }
        assert_eq!(a.miss_streak(2), 0);
        // The plant stalls after state 2: tick 3 released, ticks 4 and 5 skipped, 6 and 7 released.
        a.released(&tick(3), 0, true);
        a.skip(4, 2);
        a.released(&tick(6), 0, true);
        a.released(&tick(7), 0, true);
        assert_eq!(
            a.miss_streak(7),
            3,
            "ticks 3, 6 and 7 are overdue; 4 and 5 never existed"
        );
        // It wakes and answers tick 7, merging 3 and 6: the decided run agrees.
        a.state(&state(7, NO_SEQ));
        assert_eq!(a.consecutive_misses, 3, "voltages 2 (due at 3), 3 and 6");
        assert_eq!(a.miss_streak(7), 3);
    }
}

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
    /// How each thread of the supervisor ran: `loop`, `recorder`, `progress` (absent when the
    /// thread did not exist).
    pub threads: std::collections::BTreeMap<String, puma_runtime::rt::ThreadSched>,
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
    /// The loop hop by hop (realtime): the ticks whose hops all happened (a lost sample has no
    /// hop; the loop latency counts it).
    pub hops_us: HopsSummary,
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
            state_latency_us: a.state.percentiles(),
            loop_latency_us: a.loop_latency.percentiles(),
            hops_us: a.hops.percentiles(),
            handoff: a.handoff.map_or("none", |h| h.name()),
            poll_us_per_tick: PollSummary::of(a),
            plant_compute_us: a.plant_compute.percentiles(),
            controller_compute_us: a.controller_compute.percentiles(),
            deadline_misses: a.deadline_misses,
            skipped_ticks: a.skipped,
            max_consecutive_misses: a.max_consecutive_misses,
            voltages_lost: a.voltages_lost,
            states_lost: a.states_lost,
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
            "ticks: {} scheduled, {} released, {} skipped; voltages: {} on time, {} deadline misses (longest run {}, {} never reached the plant); {:.0} ticks/s",
            self.ticks_scheduled, self.ticks_released, self.skipped_ticks, self.voltages_received, self.deadline_misses, self.max_consecutive_misses, self.voltages_lost, self.ticks_per_s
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
        }
        s
    }
}
