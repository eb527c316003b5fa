//! The one timing rule of a tick. What the supervisor observed of tick `k` ([`TickFacts`]:
//! its release, the plant's deadline decision, when its state and its voltage reached the end
//! of their hop or were known lost) becomes the tick's verdict ([`tick_timing`]: miss or not,
//! loop and state latency, the five hops, compute times) in exactly one function. The
//! accountant of a run calls it when the tick is settled and aggregates the verdicts
//! ([`TimingTally`]: `timing` in `summary.json`); the recorder writes each verdict as the
//! tick's `/timing` row ([`TimingRow`]); the reader turns every row back into the same verdict
//! and aggregates it with the same [`TimingTally`] (`review`). So a complete recording reviews
//! to the run's own figures, value for value.
//!
//! Every released tick of the run is one sample of the loop and state latencies: a voltage or a
//! state that never came counts at least one period, at the time it was known lost, so a miss is
//! in the tail, never left out.

use crate::stats::{LatencyHistogram, Percentiles};
use puma_messages::{State, Voltage};
use serde::{Deserialize, Serialize};

/// How one end of a tick's loop was settled (CLOCK_MONOTONIC ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum End {
    /// Not yet.
    #[default]
    Open,
    /// It happened then: the state was published, the voltage reached the plant.
    At(u64),
    /// It never happened; the supervisor knew at this time (a later sample came instead, or the
    /// run ended).
    Lost(u64),
    /// The start-up hello, answered before the clock started: on the clock, at no delay.
    Hello,
}

impl End {
    /// Settled one way or the other.
    #[inline]
    pub fn is_settled(self) -> bool {
        self != End::Open
    }
}

/// How the supervisor woke for a release.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Woke {
    /// The timer sleep's overshoot (return time minus the requested wake time), ns.
    pub overshoot_ns: u64,
    /// When the tick was released (after the bounded spin), ns.
    pub released_ns: u64,
}

/// What the supervisor knows of tick `k` once it is settled: the inputs of [`tick_timing`].
#[derive(Debug, Clone, Copy)]
pub struct TickFacts<'a> {
    /// The tick.
    pub seq: u64,
    /// One of the run's ticks (not a safe-stop or shutdown tick).
    pub counted: bool,
    /// Its scheduled release, ns (0: no clock).
    pub release_ns: u64,
    /// The period, ns (0: no clock).
    pub period_ns: u64,
    /// How the supervisor woke for it (realtime).
    pub wake: Option<Woke>,
    /// State `k`, if it came.
    pub state: Option<&'a State>,
    /// Voltage `k` as the supervisor got it, if it did.
    pub voltage: Option<&'a Voltage>,
    /// State `k` published, or lost.
    pub state_end: End,
    /// Voltage `k` at the plant (applied or too late), or lost.
    pub voltage_end: End,
    /// The plant's deadline decision: voltage `k` applied on time for step `k + 1` (`None`: no
    /// decision, for a tick that is not counted).
    pub applied: Option<bool>,
    /// Releases the supervisor skipped right before this one.
    pub skipped_before: u64,
    /// Released ticks right before this one whose state never came.
    pub unanswered_before: u64,
}

/// The verdict on one tick: what every timing figure counts of it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TickTiming {
    /// The tick.
    pub seq: u64,
    /// Overshoot of the supervisor's timer sleep before this release, ns.
    pub wake_latency_ns: Option<u64>,
    /// Actual minus scheduled release, ns.
    pub release_error_ns: Option<u64>,
    /// Release -> state published, ns (at least a period if it never came).
    pub state_latency_ns: Option<u64>,
    /// The state never came (it is in [`TickTiming::state_latency_ns`] as at least a period).
    pub state_lost: bool,
    /// Release -> voltage at the plant, ns (late ones at their real lateness, at least a period
    /// if it never came).
    pub loop_latency_ns: Option<u64>,
    /// The voltage never reached the plant.
    pub voltage_lost: bool,
    /// The loop hop by hop, ns ([`HOPS`]); a hop whose ends are not both there has none.
    pub hops_ns: [Option<u64>; 5],
    /// The plant's step, ns.
    pub plant_compute_ns: Option<u64>,
    /// The control law, ns.
    pub controller_compute_ns: Option<u64>,
    /// One of the run's ticks (counts in `ticks_released`).
    pub counted: bool,
    /// One of the run's ticks released on the clock: it has a sample of every hop, or that
    /// hop is lost (an end never came).
    pub clocked: bool,
    /// The voltage missed its deadline (the plant held the last one over step `k + 1`).
    pub miss: bool,
    /// State `k` came (a tick the plant merged into a later step has none).
    pub answered: bool,
    /// Releases the supervisor skipped right before this one.
    pub skipped_before: u64,
    /// Released ticks right before this one whose state never came.
    pub unanswered_before: u64,
}

/// The names of the five hops of the loop, in order ([`TickTiming::hops_ns`],
/// [`HopsSummary`]).
pub const HOPS: [&str; 5] = [
    "release -> plant",
    "plant step",
    "state -> controller",
    "controller step",
    "voltage -> plant",
];

/// The one rule: the verdict on a settled tick.
///
/// - A tick takes latency samples when it is one of the run's ticks released on the clock
///   (the start-up hello, answered before the clock starts, takes samples of 0).
/// - State latency: state published minus release; a state that never came, at least a period
///   (its loss time minus the release).
/// - Loop latency: the plant's receipt of the voltage minus the release, a late voltage at its
///   real lateness; a voltage that never reached the plant, at least a period.
/// - Miss: the plant did not apply the voltage on time (its own decision).
/// - Hops: release -> plant woke, plant step, state -> controller woke, controller step, voltage
///   -> plant, each from the samples' own stamps, when both of its ends are there.
#[inline]
pub fn tick_timing(f: &TickFacts) -> TickTiming {
    let clocked = f.counted && f.release_ns != 0 && f.period_ns != 0;
    let hello = f.counted && f.period_ns != 0;
    let r = f.release_ns;
    let sample = |end: End| match end {
        End::At(t) if clocked => Some(t.saturating_sub(r)),
        End::Lost(at) if clocked => Some(at.saturating_sub(r).max(f.period_ns)),
        End::Hello if hello => Some(0),
        _ => None,
    };
    let lost = |end: End| clocked && matches!(end, End::Lost(_));
    let d = |a: u64, b: u64| (a != 0 && b != 0).then(|| a.saturating_sub(b));
    let mut hops = [None; 5];
    if clocked {
        if let Some(s) = f.state {
            hops[0] = d(s.t_tick_received_ns, r);
            hops[1] = d(s.t_sent_ns, s.t_tick_received_ns);
            if let Some(v) = f.voltage {
                hops[2] = d(v.t_state_received_ns, s.t_sent_ns);
                hops[3] = d(v.t_sent_ns, v.t_state_received_ns);
            }
        }
        if let (End::At(t), Some(v)) = (f.voltage_end, f.voltage) {
            hops[4] = d(t, v.t_sent_ns);
        }
    }
    TickTiming {
        seq: f.seq,
        wake_latency_ns: f.wake.filter(|_| clocked).map(|w| w.overshoot_ns),
        release_error_ns: f
            .wake
            .filter(|_| clocked)
            .map(|w| w.released_ns.saturating_sub(r)),
        state_latency_ns: sample(f.state_end),
        state_lost: lost(f.state_end),
        loop_latency_ns: sample(f.voltage_end),
        voltage_lost: lost(f.voltage_end),
        hops_ns: hops,
        plant_compute_ns: f.state.map(|s| s.compute_ns),
        controller_compute_ns: f.voltage.map(|v| v.compute_ns),
        counted: f.counted,
        clocked,
        miss: f.counted && f.applied == Some(false),
        answered: f.state.is_some(),
        skipped_before: f.skipped_before,
        unanswered_before: f.unanswered_before,
    }
}

/// The loop hop by hop, one histogram per hop ([`HOPS`]).
#[derive(Debug, Clone, Default)]
pub struct Hops(pub [LatencyHistogram; 5]);

/// [`Hops`] in `summary.json` (`timing.hops_us`), `review.json` and `puma-bench loop`
/// (`stack.hops_us`), µs.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct HopsSummary {
    /// Release -> the plant received the tick (its wake-up).
    pub release_to_plant: Percentiles,
    /// The plant received the tick -> state published (the step and the publish).
    pub plant_step: Percentiles,
    /// State published -> the controller received it (its wake-up).
    pub state_to_controller: Percentiles,
    /// The controller received the state -> voltage published (the law and the publish).
    pub controller_step: Percentiles,
    /// Voltage published -> the plant received it (its wake-up).
    pub voltage_to_plant: Percentiles,
}

impl HopsSummary {
    /// Each hop with its name, in the loop's order.
    pub fn named(&self) -> [(&'static str, &Percentiles); 5] {
        [
            (HOPS[0], &self.release_to_plant),
            (HOPS[1], &self.plant_step),
            (HOPS[2], &self.state_to_controller),
            (HOPS[3], &self.controller_step),
            (HOPS[4], &self.voltage_to_plant),
        ]
    }
}

/// The released ticks without a sample of each hop (one of its ends never came: a state or a
/// voltage lost, a controller stamp missing), beside [`HopsSummary`] (`timing.hops_lost`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct HopsLost {
    /// Release -> the plant received the tick.
    pub release_to_plant: u64,
    /// The plant received the tick -> state published.
    pub plant_step: u64,
    /// State published -> the controller received it.
    pub state_to_controller: u64,
    /// The controller received the state -> voltage published.
    pub controller_step: u64,
    /// Voltage published -> the plant received it.
    pub voltage_to_plant: u64,
}

impl HopsLost {
    fn of(n: &[u64; 5]) -> Self {
        HopsLost {
            release_to_plant: n[0],
            plant_step: n[1],
            state_to_controller: n[2],
            controller_step: n[3],
            voltage_to_plant: n[4],
        }
    }

    /// Ticks without a sample of any hop, over all five.
    pub fn total(&self) -> u64 {
        self.release_to_plant
            + self.plant_step
            + self.state_to_controller
            + self.controller_step
            + self.voltage_to_plant
    }
}

impl Hops {
    /// Their percentiles, µs.
    pub fn percentiles(&self) -> HopsSummary {
        let p = |i: usize| self.0[i].percentiles();
        HopsSummary {
            release_to_plant: p(0),
            plant_step: p(1),
            state_to_controller: p(2),
            controller_step: p(3),
            voltage_to_plant: p(4),
        }
    }
}

/// The timing figures of a run, from its ticks' verdicts: the accountant feeds it as ticks
/// settle, the reader as it reads `/timing` rows. Allocated once; `push` never allocates.
#[derive(Debug, Clone, Default)]
pub struct TimingTally {
    /// Release -> state published.
    pub state: LatencyHistogram,
    /// Release -> voltage at the plant.
    pub loop_latency: LatencyHistogram,
    /// The loop hop by hop.
    pub hops: Hops,
    /// Clocked ticks without a sample of each hop.
    pub hops_lost_counts: [u64; 5],
    /// The plant's step.
    pub plant_compute: LatencyHistogram,
    /// The control law.
    pub controller_compute: LatencyHistogram,
    /// Timer overshoot before each release, over the released ticks.
    pub wake: LatencyHistogram,
    /// Actual minus scheduled release, over the released ticks.
    pub release_error: LatencyHistogram,
    /// Verdicts of the run's ticks.
    pub ticks: u64,
    /// Deadline misses.
    pub misses: u64,
    /// States that never came.
    pub states_lost: u64,
    /// Voltages that never reached the plant.
    pub voltages_lost: u64,
    /// Releases skipped.
    pub skipped: u64,
}

impl TimingTally {
    /// An empty tally.
    pub fn new() -> Self {
        Self::default()
    }

    /// The clocked ticks without a sample of each hop.
    pub fn hops_lost(&self) -> HopsLost {
        HopsLost::of(&self.hops_lost_counts)
    }

    /// One tick's verdict.
    #[inline]
    pub fn push(&mut self, t: &TickTiming) {
        let rec = |h: &mut LatencyHistogram, v: Option<u64>| {
            if let Some(v) = v {
                h.record_ns(v);
            }
        };
        rec(&mut self.state, t.state_latency_ns);
        rec(&mut self.loop_latency, t.loop_latency_ns);
        for (i, (h, v)) in self.hops.0.iter_mut().zip(t.hops_ns).enumerate() {
            rec(h, v);
            self.hops_lost_counts[i] += u64::from(t.clocked && v.is_none());
        }
        rec(&mut self.plant_compute, t.plant_compute_ns);
        rec(&mut self.controller_compute, t.controller_compute_ns);
        rec(&mut self.wake, t.wake_latency_ns);
        rec(&mut self.release_error, t.release_error_ns);
        self.ticks += u64::from(t.counted);
        self.misses += u64::from(t.miss);
        self.states_lost += u64::from(t.state_lost);
        self.voltages_lost += u64::from(t.voltage_lost);
        self.skipped += t.skipped_before;
    }
}

/// A tick's verdict as its `/timing` row (`puma.Timing`): latencies in µs, so that the file
/// reads in Foxglove as the summary does. `Option`s are absent in older recordings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct TimingRow {
    /// Overshoot of the supervisor's timer sleep (return minus requested wake time), µs.
    pub wake_latency_us: Option<f64>,
    /// Actual minus scheduled release, µs.
    #[serde(default)]
    pub release_error_us: Option<f64>,
    /// Release -> state published, µs (at least a period when it never came).
    pub state_latency_us: Option<f64>,
    /// Release -> voltage received at the plant, µs (late ones at their real lateness, at least
    /// a period when it never came).
    pub loop_latency_us: Option<f64>,
    /// Plant step, µs.
    pub plant_compute_us: Option<f64>,
    /// Control law, µs.
    pub controller_compute_us: Option<f64>,
    /// The voltage missed its deadline.
    pub miss: bool,
    /// Releases the supervisor skipped right before this one.
    pub skipped_ticks: u64,
    /// Ticks missing from the recording right before this one, lost on the way (the writer of
    /// older recordings; 0 now: the reader finds the gaps itself).
    #[serde(default)]
    pub recording_gap_ticks: Option<u64>,
    /// Released ticks right before this one whose state never came (the plant merged them into
    /// a later step; each has a row of its own, with `answered` false).
    #[serde(default)]
    pub unanswered_ticks: Option<u64>,
    /// Whether the voltage missed cannot be told (older recordings; always false now: the
    /// accountant decides every tick).
    #[serde(default)]
    pub miss_undecided: Option<bool>,
    /// The state never came (its latency is at least a period).
    #[serde(default)]
    pub state_lost: Option<bool>,
    /// The voltage never reached the plant (its loop latency is at least a period).
    #[serde(default)]
    pub voltage_lost: Option<bool>,
    /// State `k` came.
    #[serde(default)]
    pub answered: Option<bool>,
    /// One of the run's ticks (not a safe-stop tick).
    #[serde(default)]
    pub counted: Option<bool>,
    /// One of the run's ticks released on the clock (its hops are samples, or lost).
    #[serde(default)]
    pub clocked: Option<bool>,
    /// The loop hop by hop, µs.
    #[serde(default)]
    pub hops_us: Option<HopsRow>,
}

/// The five hops of one tick in its `/timing` row, µs ([`HOPS`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct HopsRow {
    /// Release -> the plant received the tick.
    pub release_to_plant: Option<f64>,
    /// The plant received the tick -> state published.
    pub plant_step: Option<f64>,
    /// State published -> the controller received it.
    pub state_to_controller: Option<f64>,
    /// The controller received the state -> voltage published.
    pub controller_step: Option<f64>,
    /// Voltage published -> the plant received it.
    pub voltage_to_plant: Option<f64>,
}

fn us(ns: Option<u64>) -> Option<f64> {
    ns.map(|v| v as f64 / 1000.0)
}

/// µs back to the ns they were written from (exact: ns < 2^53 / 1000 round-trip).
fn ns(us: Option<f64>) -> Option<u64> {
    us.map(|v| (v * 1000.0).round().max(0.0) as u64)
}

impl From<&TickTiming> for TimingRow {
    fn from(t: &TickTiming) -> Self {
        let h = t.hops_ns;
        TimingRow {
            wake_latency_us: us(t.wake_latency_ns),
            release_error_us: us(t.release_error_ns),
            state_latency_us: us(t.state_latency_ns),
            loop_latency_us: us(t.loop_latency_ns),
            plant_compute_us: us(t.plant_compute_ns),
            controller_compute_us: us(t.controller_compute_ns),
            miss: t.miss,
            skipped_ticks: t.skipped_before,
            recording_gap_ticks: Some(0),
            unanswered_ticks: Some(t.unanswered_before),
            miss_undecided: Some(false),
            state_lost: Some(t.state_lost),
            voltage_lost: Some(t.voltage_lost),
            answered: Some(t.answered),
            counted: Some(t.counted),
            clocked: Some(t.clocked),
            hops_us: Some(HopsRow {
                release_to_plant: us(h[0]),
                plant_step: us(h[1]),
                state_to_controller: us(h[2]),
                controller_step: us(h[3]),
                voltage_to_plant: us(h[4]),
            }),
        }
    }
}

impl TimingRow {
    /// The verdict of tick `seq` this row was written from (an older row gives what it has:
    /// no hops, nothing lost, every tick counted and answered).
    pub fn timing(&self, seq: u64) -> TickTiming {
        let h = self.hops_us.unwrap_or_default();
        TickTiming {
            seq,
            wake_latency_ns: ns(self.wake_latency_us),
            release_error_ns: ns(self.release_error_us),
            state_latency_ns: ns(self.state_latency_us),
            state_lost: self.state_lost.unwrap_or(false),
            loop_latency_ns: ns(self.loop_latency_us),
            voltage_lost: self.voltage_lost.unwrap_or(false),
            hops_ns: [
                ns(h.release_to_plant),
                ns(h.plant_step),
                ns(h.state_to_controller),
                ns(h.controller_step),
                ns(h.voltage_to_plant),
            ],
            plant_compute_ns: ns(self.plant_compute_us),
            controller_compute_ns: ns(self.controller_compute_us),
            counted: self.counted.unwrap_or(true),
            // An older row: its hops were never recorded, none is lost.
            clocked: self.clocked.unwrap_or(false),
            miss: self.miss,
            answered: self.answered.unwrap_or(true),
            skipped_before: self.skipped_ticks,
            unanswered_before: self.unanswered_ticks.unwrap_or(0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn facts<'a>(state: Option<&'a State>, voltage: Option<&'a Voltage>) -> TickFacts<'a> {
        TickFacts {
            seq: 5,
            counted: true,
            release_ns: 10_000_000,
            period_ns: 1_000_000,
            wake: Some(Woke {
                overshoot_ns: 3_000,
                released_ns: 10_000_400,
            }),
            state,
            voltage,
            state_end: End::Open,
            voltage_end: End::Open,
            applied: Some(true),
            skipped_before: 0,
            unanswered_before: 0,
        }
    }

    #[test]
    fn a_lost_sample_counts_at_least_a_period_at_its_loss_time() {
        let f = TickFacts {
            state_end: End::At(10_020_000),
            voltage_end: End::Lost(10_300_000),
            applied: Some(false),
            ..facts(None, None)
        };
        let t = tick_timing(&f);
        assert_eq!(t.state_latency_ns, Some(20_000));
        assert_eq!(t.loop_latency_ns, Some(1_000_000), "at least a period");
        assert!(t.voltage_lost && !t.state_lost && t.miss);
        let late = tick_timing(&TickFacts {
            voltage_end: End::Lost(13_500_000),
            ..f
        });
        assert_eq!(
            late.loop_latency_ns,
            Some(3_500_000),
            "known lost 3.5 ms later"
        );
        assert_eq!(t.wake_latency_ns, Some(3_000));
        assert_eq!(t.release_error_ns, Some(400));
    }

    #[test]
    fn hops_come_from_the_samples_own_stamps_when_both_ends_are_there() {
        let s = State {
            t_tick_received_ns: 10_010_000,
            t_sent_ns: 10_015_000,
            ..State::zeroed(5)
        };
        let v = Voltage {
            t_state_received_ns: 10_035_000,
            t_sent_ns: 10_038_000,
            ..Voltage::zeroed(5, puma_messages::ControllerKind::Ansmc)
        };
        let f = TickFacts {
            state_end: End::At(10_015_000),
            voltage_end: End::At(10_045_000),
            ..facts(Some(&s), Some(&v))
        };
        let t = tick_timing(&f);
        assert_eq!(
            t.hops_ns,
            [
                Some(10_000),
                Some(5_000),
                Some(20_000),
                Some(3_000),
                Some(7_000)
            ]
        );
        // Without the controller's sample, its hops are not there (the loop latency is).
        let t = tick_timing(&TickFacts { voltage: None, ..f });
        assert_eq!(t.hops_ns, [Some(10_000), Some(5_000), None, None, None]);
        assert_eq!(t.loop_latency_ns, Some(45_000));
    }

    #[test]
    fn without_a_clock_nothing_is_a_latency_and_the_hello_is_zero_on_one() {
        let f = TickFacts {
            release_ns: 0,
            period_ns: 0,
            state_end: End::At(5),
            voltage_end: End::Lost(9),
            applied: Some(false),
            ..facts(None, None)
        };
        let t = tick_timing(&f);
        assert_eq!((t.state_latency_ns, t.loop_latency_ns), (None, None));
        assert!(
            t.miss && !t.voltage_lost,
            "a miss is a miss; no clock, nothing lost late"
        );
        let hello = tick_timing(&TickFacts {
            seq: 0,
            release_ns: 0,
            period_ns: 1_000_000,
            state_end: End::Hello,
            voltage_end: End::Hello,
            ..facts(None, None)
        });
        assert_eq!(
            (hello.state_latency_ns, hello.loop_latency_ns),
            (Some(0), Some(0))
        );
    }

    #[test]
    fn a_row_gives_back_the_verdict_it_was_written_from() {
        let s = State {
            t_tick_received_ns: 10_010_123,
            t_sent_ns: 10_015_457,
            compute_ns: 4_321,
            ..State::zeroed(5)
        };
        let t = tick_timing(&TickFacts {
            state_end: End::At(10_015_457),
            voltage_end: End::Lost(12_345_678_901),
            applied: Some(false),
            skipped_before: 3,
            unanswered_before: 2,
            ..facts(Some(&s), None)
        });
        let row = TimingRow::from(&t);
        let json = serde_json::to_string(&row).unwrap();
        let back: TimingRow = serde_json::from_str(&json).unwrap();
        assert_eq!(back.timing(5), t);
        let mut a = TimingTally::new();
        let mut b = TimingTally::new();
        a.push(&t);
        b.push(&back.timing(5));
        assert_eq!(a.loop_latency.percentiles(), b.loop_latency.percentiles());
        assert_eq!((b.misses, b.voltages_lost, b.skipped), (1, 1, 3));
    }
}
