//! The supervisor's per-tick bookkeeping of a process run: the samples of the ticks in flight in
//! a fixed ring, deadline misses, skipped ticks, and the events to log.
//!
//! A tick leaves the ring twice: its record (tick, state, voltage) goes to the run's
//! [`TickSink`] as soon as a later state completes it; its timing verdict, once the tick is
//! settled (the plant decided its deadline, its state and its voltage reached the end of their
//! hop or were known lost), is computed by the one rule, [`tick_timing`], aggregated into
//! [`Accountant::timing`] (`timing` in `summary.json`) and handed to the sink too (the
//! recorder writes it as the tick's `/timing` row). Memory does not grow with the run:
//! everything is allocated before the loop; the per-tick methods never allocate.

mod summary;
#[cfg(test)]
mod tests;

pub use puma_record::stats::{LatencyHistogram, Percentiles};
pub use puma_record::timing::HopsSummary;
pub use summary::{PollSummary, RtSummary, TimingSummary};

use puma_messages::{State, Tick, TickMode, Voltage, NO_SEQ};
use puma_record::record::{RunCounters, TickRecord, TickSink};
use puma_record::timing::{tick_timing, End, TickFacts, TimingTally, Woke};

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
/// when it is complete and settled; one still waiting when its slot is needed again is settled
/// then (what it still lacks, as lost).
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
    /// How the supervisor woke for it.
    wake: Option<Woke>,
    /// State published, or lost.
    state_end: End,
    /// Voltage at the plant, or lost.
    voltage_end: End,
    /// The plant's deadline decision.
    applied: Option<bool>,
    /// Releases skipped right before this one.
    skipped_before: u64,
    /// Of those, the ones not yet counted into the held run (they are, with its decision).
    skipped_before_unheld: u64,
    /// Released ticks right before this one whose state never came.
    unanswered_before: u64,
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
    wake: None,
    state_end: End::Open,
    voltage_end: End::Open,
    applied: None,
    skipped_before: 0,
    skipped_before_unheld: 0,
    unanswered_before: 0,
};

impl Slot {
    /// Everything its verdict needs is in.
    #[inline]
    fn settled(&self) -> bool {
        self.state_end.is_settled()
            && self.voltage_end.is_settled()
            && (self.applied.is_some() || !self.counted)
    }
}

/// Bookkeeping of one run, handing complete ticks and their verdicts to `S`.
pub struct Accountant<S> {
    ring: Vec<Slot>,
    /// Ticks `< limit` are the run's record (`u64::MAX`: a run without an end).
    limit: u64,
    /// The first tick whose record is not yet handed to the sink.
    emit_cursor: u64,
    /// The first tick whose verdict is not yet given.
    timing_cursor: u64,
    /// Where complete ticks and verdicts go.
    pub sink: S,
    /// The run's timing figures, from the verdicts of its settled ticks.
    pub timing: TimingTally,
    /// The controller's real-time knobs, from its newest voltage.
    pub controller_rt_bits: Option<u32>,
    /// Overshoot of the supervisor's timer sleep at each release attempt (return minus
    /// requested wake time, before any spin), skipped releases included.
    pub wake: LatencyHistogram,
    /// Actual minus scheduled release at each release attempt (what the bounded spin leaves).
    pub release_error: LatencyHistogram,
    /// Timer sleeps that overshot by more than 100 µs.
    pub wake_over_100us: u64,
    /// Timer sleeps that overshot by more than 1 ms.
    pub wake_over_1ms: u64,
    /// Ticks released (published).
    pub released: u64,
    /// Ticks skipped (their release came more than a period late).
    pub skipped: u64,
    /// Releases skipped since the last released tick.
    skipped_pending: u64,
    /// Released ticks whose voltage the plant applied on time (from `State::applied_voltage_seq`).
    pub voltages_applied: u64,
    /// Released ticks whose voltage the plant did not get in time (authoritative count).
    pub deadline_misses: u64,
    /// Current run of consecutive misses, as the plant decided them.
    pub consecutive_misses: u32,
    /// Longest run of consecutive misses.
    pub max_consecutive_misses: u32,
    /// Current run of consecutive held periods (the plant held the last voltage over them:
    /// a miss, or a release the supervisor skipped), in order of `seq`, through the newest
    /// tick the plant decided.
    pub consecutive_held: u32,
    /// Longest run of consecutive held periods.
    pub max_consecutive_held: u32,
    /// Skipped releases already counted into the held run (the others are after the newest
    /// decided tick).
    skips_consumed: u64,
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
    /// The first released tick whose voltage end is still open.
    loop_cursor: u64,
    /// The first released tick whose state end is still open.
    state_cursor: u64,
    /// The hand-off mode of the run (`None`: no processes, in-process).
    pub handoff: Option<puma_scenario::Handoff>,
    /// Time the plant process spent polling, from its newest state, ns.
    pub plant_poll_ns: u64,
    /// Time the controller process spent polling, from its newest voltage, ns.
    pub controller_poll_ns: u64,
    /// [`Accountant::finish`] ran.
    finished: bool,
    /// The misses decided and not yet taken ([`Accountant::take_misses`]), in order of `seq`;
    /// room for a whole ring, allocated up front.
    misses: Vec<Missed>,
}

/// A run of deadline misses, consecutive in `seq` (for the `/log` lines): what
/// [`Accountant::take_misses`] hands out.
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
            timing_cursor: 0,
            sink,
            timing: TimingTally::new(),
            controller_rt_bits: None,
            wake: LatencyHistogram::new(),
            release_error: LatencyHistogram::new(),
            wake_over_100us: 0,
            wake_over_1ms: 0,
            released: 0,
            skipped: 0,
            skipped_pending: 0,
            voltages_applied: 0,
            deadline_misses: 0,
            consecutive_misses: 0,
            max_consecutive_misses: 0,
            consecutive_held: 0,
            max_consecutive_held: 0,
            skips_consumed: 0,
            last_state_seq: None,
            answered_ordinal: 0,
            last_released: None,
            reordered_states: 0,
            events: Vec::with_capacity(MAX_EVENTS),
            events_dropped: 0,
            period_ns,
            loop_cursor: 0,
            state_cursor: 0,
            handoff: None,
            plant_poll_ns: 0,
            controller_poll_ns: 0,
            finished: false,
            misses: Vec::with_capacity(RING),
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

    /// Tick `t` was published (released at `release_ns`, 0 without a clock; `wake`: how the
    /// supervisor woke for it). `counted`: one of the run's ticks (not a safe-stop or shutdown
    /// tick). Repeats of the start-up hello are not counted again.
    #[inline]
    pub fn released(&mut self, t: &Tick, release_ns: u64, counted: bool, wake: Option<Woke>) {
        let ordinal = self.released + u64::from(counted);
        let skipped = if counted { self.skipped_pending } else { 0 };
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
        slot.wake = wake;
        slot.skipped_before = skipped;
        slot.skipped_before_unheld = skipped;
        if counted {
            self.skipped_pending = 0;
        }
        self.released = ordinal;
        self.last_released = self.last_released.max(Some(t.seq));
    }

    /// Everything before `seq` leaves the ring: records handed to the sink if complete, what
    /// is still open settled as lost at `now_ns`, undecided deadlines as misses, verdicts given.
    fn settle_before(&mut self, seq: u64, now_ns: u64) {
        self.emit_before(seq);
        while self.loop_cursor < seq {
            self.end_voltage(self.loop_cursor, End::Lost(now_ns));
            self.loop_cursor += 1;
        }
        while self.state_cursor < seq {
            self.end_state(self.state_cursor, End::Lost(now_ns));
            self.state_cursor += 1;
        }
        for t in self.timing_cursor..seq {
            if self.undecided(t) {
                self.decided(t, false);
            }
        }
        self.emit_timings();
    }

    /// Hand every complete tick before `seq` (and of the run's record) to the sink.
    #[inline]
    fn emit_before(&mut self, seq: u64) {
        let end = seq.min(self.limit);
        while self.emit_cursor < end {
            let k = self.emit_cursor;
            if let Some(slot) = self.slot(k) {
                if let (Some(tick), Some(state)) = (slot.tick, slot.state) {
                    // The shutdown tick is the end of the run, not one of its ticks.
                    if tick.mode() != Some(TickMode::Shutdown) {
                        let rec = TickRecord {
                            tick,
                            state,
                            voltage: slot.voltage,
                            withheld: slot.answered && slot.voltage.is_none(),
                        };
                        self.sink.push(&rec);
                    }
                }
            }
            self.emit_cursor += 1;
        }
    }

    /// Give the verdict of every settled tick, in order (a skipped tick has none).
    #[inline]
    fn emit_timings(&mut self) {
        let Some(last) = self.last_released else {
            return;
        };
        while self.timing_cursor <= last {
            let k = self.timing_cursor;
            if let Some(slot) = self.slot(k) {
                if !slot.settled() {
                    return;
                }
                let shutdown = slot
                    .tick
                    .is_some_and(|t| t.mode() == Some(TickMode::Shutdown));
                if slot.tick.is_some() && !shutdown {
                    let t = tick_timing(&TickFacts {
                        seq: k,
                        counted: slot.counted,
                        release_ns: slot.release,
                        period_ns: self.period_ns,
                        wake: slot.wake,
                        state: slot.state.as_ref(),
                        voltage: slot.voltage.as_ref(),
                        state_end: slot.state_end,
                        voltage_end: slot.voltage_end,
                        applied: slot.applied,
                        skipped_before: slot.skipped_before,
                        unanswered_before: slot.unanswered_before,
                    });
                    self.timing.push(&t);
                    self.sink.timing(&t);
                }
            }
            self.timing_cursor += 1;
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

    /// The slot of tick `seq`, taking it over if it holds an older tick (settled first, what it
    /// lacks as lost at `now_ns`); `None` for a tick older than the ring holds.
    #[inline]
    fn claim(&mut self, seq: u64, now_ns: u64) -> Option<&mut Slot> {
        let i = seq as usize % RING;
        let held = self.ring[i].seq;
        if held != seq {
            if held != u64::MAX && held > seq {
                return None;
            }
            if held != u64::MAX {
                // RING ticks old and still not settled: settle it now.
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
            voltages_lost: self.timing.voltages_lost,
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
    /// were at the plant with no delay: one sample of 0 each, so that every released tick has
    /// its sample. Nothing without a clock.
    pub fn handshake_done(&mut self) {
        if self.period_ns == 0 {
            return;
        }
        let (state, voltage) = (self.has_state(0), self.has_voltage(0));
        let (sc, lc) = (self.state_cursor, self.loop_cursor);
        if let Some(slot) = self.slot_mut(0) {
            if sc == 1 && state {
                slot.state_end = End::Hello;
            }
            if lc == 0 && voltage {
                slot.voltage_end = End::Hello;
            }
        }
        if lc == 0 && voltage {
            self.loop_cursor = 1;
        }
    }

    /// `count` ticks from `first` were skipped.
    #[inline]
    pub fn skip(&mut self, first: u64, count: u64) {
        self.skipped += count;
        self.skipped_pending += count;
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
        if carries {
            slot.voltage = Some(*v);
            self.controller_rt_bits = Some(v.rt_granted);
        }
    }

    /// Whether the supervisor received voltage `seq`.
    #[inline]
    pub fn has_voltage(&self, seq: u64) -> bool {
        self.voltage_of(seq).is_some()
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

    /// Whether tick `i` is one of the run's ticks.
    #[inline]
    fn counted(&self, i: u64) -> bool {
        self.slot(i).is_some_and(|s| s.counted)
    }

    /// Whether tick `i` is one of the run's ticks still waiting for the plant's decision.
    #[inline]
    fn undecided(&self, i: u64) -> bool {
        self.slot(i)
            .is_some_and(|s| s.counted && s.applied.is_none())
    }

    /// Tick `i`'s voltage reached the plant, or was known lost.
    #[inline]
    fn end_voltage(&mut self, i: u64, end: End) {
        if let Some(s) = self.slot_mut(i) {
            if !s.voltage_end.is_settled() {
                s.voltage_end = end;
            }
        }
    }

    /// Tick `i`'s state was published, or was known lost.
    #[inline]
    fn end_state(&mut self, i: u64, end: End) {
        if let Some(s) = self.slot_mut(i) {
            if !s.state_end.is_settled() {
                s.state_end = end;
            }
        }
    }

    /// Evidence that voltage `seq` reached the plant at `received_ns` (applied or too late),
    /// which also proves lost every earlier voltage still open (the controller answers in
    /// order: those never come).
    #[inline]
    fn voltage_reached_plant(&mut self, seq: u64, received_ns: u64) {
        while self.loop_cursor < seq {
            self.end_voltage(self.loop_cursor, End::Lost(received_ns));
            self.loop_cursor += 1;
        }
        if self.loop_cursor == seq {
            self.end_voltage(seq, End::At(received_ns));
            self.loop_cursor += 1;
        }
    }

    /// State `seq` was published at `sent_ns`, which proves lost every earlier state still open
    /// (merged by the plant).
    #[inline]
    fn state_published(&mut self, seq: u64, sent_ns: u64) {
        while self.state_cursor < seq {
            self.end_state(self.state_cursor, End::Lost(sent_ns));
            self.state_cursor += 1;
        }
        if self.state_cursor == seq {
            self.end_state(seq, End::At(sent_ns));
            self.state_cursor += 1;
        }
    }

    /// `n` more held periods in a row.
    #[inline]
    fn held(&mut self, n: u64) {
        self.consecutive_held = self
            .consecutive_held
            .saturating_add(n.min(u32::MAX as u64) as u32);
        self.max_consecutive_held = self.max_consecutive_held.max(self.consecutive_held);
    }

    /// A deadline decision of the plant for released tick `seq`. In order of `seq`: the
    /// releases skipped right before it were held periods, then its own is held or not.
    #[inline]
    fn decided(&mut self, seq: u64, applied: bool) {
        let mut skipped = 0;
        if let Some(s) = self.slot_mut(seq) {
            s.applied = Some(applied);
            skipped = std::mem::take(&mut s.skipped_before_unheld);
        }
        self.skips_consumed += skipped;
        self.held(skipped);
        self.sink.decided(seq, applied);
        if applied {
            self.voltages_applied += 1;
            self.consecutive_misses = 0;
            self.consecutive_held = 0;
            return;
        }
        self.held(1);
        self.deadline_misses += 1;
        self.consecutive_misses += 1;
        self.max_consecutive_misses = self.max_consecutive_misses.max(self.consecutive_misses);
        let run = self.consecutive_misses;
        self.event(Event::DeadlineMiss { seq, run });
        match self.misses.last_mut() {
            Some(m) if m.first + m.count == seq => {
                m.count += 1;
                m.run = run;
            }
            _ => self.misses.push(Missed {
                first: seq,
                count: 1,
                run,
            }),
        }
    }

    /// What reached the plant according to state `s`, lower seq first (a higher one proves the
    /// lower ones lost).
    #[inline]
    fn voltages_at_plant(&mut self, s: &State) {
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
    }

    /// A state sample arrived. It carries the plant's deadline decision for the previous
    /// released tick (`applied_voltage_seq`): the one rule every count, the run of consecutive
    /// misses, the safe stop and the `/log` lines follow; the misses it decided wait in
    /// [`Accountant::take_misses`].
    #[inline]
    pub fn state(&mut self, s: &State) {
        self.plant_poll_ns = self.plant_poll_ns.max(s.poll_ns);
        if let Some(last) = self.last_state_seq {
            if s.seq < last {
                self.reordered_states += 1;
                return;
            }
            if s.seq == last {
                // A repeated start-up answer: keep the newest (it has seen every command).
                if let Some(slot) = self.slot_mut(s.seq) {
                    slot.state = Some(*s);
                }
                return;
            }
        }
        // Every tick before this state is complete now.
        self.emit_before(s.seq);
        let Some(slot) = self.claim(s.seq, s.t_sent_ns) else {
            return;
        };
        slot.state = Some(*s);
        self.state_published(s.seq, s.t_sent_ns);
        self.voltages_at_plant(s);
        let mut unanswered = 0;
        if let Some(prev) = self.last_state_seq {
            // In order of seq. The voltage of the previous answered tick was due for this step.
            if self.undecided(prev) {
                let on_time = s.applied_voltage_seq == prev && s.applied_voltage_seq != NO_SEQ;
                self.decided(prev, on_time);
            }
            // Released ticks the plant never answered (it found a newer tick waiting and merged
            // them into this step): their voltages were never applied.
            for t in prev + 1..s.seq {
                if self.counted(t) {
                    unanswered += 1;
                }
                if self.undecided(t) {
                    self.decided(t, false);
                }
            }
        }
        self.last_state_seq = Some(s.seq);
        if let Some(x) = self.slot_mut(s.seq) {
            x.unanswered_before = unanswered;
        }
        if let Some(x) = self.slot(s.seq).filter(|x| x.tick.is_some()) {
            self.answered_ordinal = x.ordinal;
        }
        self.emit_timings();
    }

    /// The misses decided since the last call (by states, [`Accountant::finish`], or ticks
    /// leaving the ring undecided), as runs consecutive in `seq`, in order: one `/log` line
    /// each miss. Every miss is in exactly one run handed out (`deadline_misses` is their sum).
    pub fn take_misses(&mut self) -> std::vec::Drain<'_, Missed> {
        self.misses.drain(..)
    }

    /// Skipped releases after the newest tick the plant decided (held periods, not yet in
    /// [`Accountant::consecutive_held`]).
    #[inline]
    pub fn skips_undecided(&self) -> u64 {
        self.skipped.saturating_sub(self.skips_consumed)
    }

    /// Released ticks after the tick of the newest state: their state is overdue once a later
    /// release is due.
    #[inline]
    pub fn states_overdue(&self, due: u64) -> u64 {
        match self.last_released {
            Some(last) if last == due => self.released.saturating_sub(self.answered_ordinal),
            _ => due.saturating_sub(self.last_state_seq.unwrap_or(0)),
        }
    }

    /// At a release, once `due` (the tick released before) should have its state back: the run
    /// of held periods to act on — every period in a row the plant went without a new command,
    /// whoever caused it: the plant's held run, the releases the supervisor skipped since, and
    /// the released ticks whose state is overdue (a stalled or dead plant decides nothing).
    /// Records a missing state (the start-up hello, answered before the clock started, never
    /// is one).
    #[inline]
    pub fn held_streak(&mut self, due: u64) -> u32 {
        let overdue = if due == 0 {
            0
        } else {
            self.states_overdue(due)
        };
        if overdue > 0 {
            self.event(Event::StateMissing { seq: due });
        }
        let pending = overdue.saturating_add(self.skips_undecided());
        self.consecutive_held
            .saturating_add(pending.min(u32::MAX as u64) as u32)
    }

    /// The run is over at `end_ns`: every released tick still open gets its samples as lost
    /// (its voltage or state never came), and every released tick the plant never decided (no
    /// state came after it: the plant died or never woke again) is a deadline miss, its voltage
    /// never applied — so `voltages_applied + deadline_misses = released` holds for every run,
    /// and every released tick has its verdict. The misses it decided wait in
    /// [`Accountant::take_misses`].
    pub fn finish(&mut self, end_ns: u64) {
        let Some(last) = self.last_released.max(self.last_state_seq) else {
            return;
        };
        if !std::mem::replace(&mut self.finished, true) {
            // The newest state decides nothing about its own tick: the next state would.
            for t in self.last_state_seq.unwrap_or(0)..=last {
                if self.undecided(t) {
                    self.decided(t, false);
                }
            }
        }
        self.settle_before(last + 1, end_ns);
        // Releases skipped at the very end (no released tick after them to decide them).
        let tail = self.skips_undecided();
        self.skips_consumed += tail;
        self.held(tail);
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
