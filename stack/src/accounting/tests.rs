//! The accountant's rules on hand-made sample sequences.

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
    a.released(&tick(0), 0, true, None);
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
        a.released(&tick(k), r(k), true, None);
    }
    a.state(&st(1, 0, 1, None)); // hello's voltage: no clock, no sample
    a.state(&st(2, 1, r(1) + 20_000, None)); // voltage 1 on time
    a.state(&st(3, NO_SEQ, 0, None)); // voltage 2 missing at release 3
    a.state(&st(4, NO_SEQ, 0, Some((2, r(2) + 2_500_000)))); // voltage 2 came, too late
    a.state(&st(5, 4, r(4) + 20_000, None)); // voltage 4 applied: voltage 3 never came
    a.finish(r(5) + 5 * ms); // voltage 5 never came
    let l = a.timing.loop_latency.percentiles();
    assert_eq!(
        l.count,
        a.released - 1,
        "one sample per clocked released tick"
    );
    assert_eq!(a.timing.voltages_lost, 2);
    assert!(
        l.max >= 2500.0,
        "the late voltage at its real lateness: {l:?}"
    );
    assert_eq!(
        a.deadline_misses, 3,
        "voltages 2 and 3, and 5 (no later state applied it)"
    );
    assert_eq!(a.voltages_applied + a.deadline_misses, a.released);
    assert_eq!(a.timing.state.percentiles().count, 5);
    assert_eq!(a.timing.states_lost, 0);
}

#[test]
fn ticks_a_dead_plant_never_decided_are_misses_and_reach_the_sink() {
    let mut a = Accountant::new(100, tally());
    for k in 0..3u64 {
        a.released(&tick(k), 0, true, None);
        a.state(&state(k, if k == 0 { NO_SEQ } else { k - 1 }));
    }
    // Killed before tick 3: ticks 3 and 4 released, no state ever again.
    a.released(&tick(3), 0, true, None);
    a.released(&tick(4), 0, true, None);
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
            a.released(&tick(k), 0, true, None);
            // Voltage 4 is missing.
            if k != 4 {
                a.voltage(&Voltage::zeroed(k, ControllerKind::Ansmc));
            }
            let applied = if k == 0 || k == 5 { NO_SEQ } else { k - 1 };
            a.state(&state(k, applied));
        }
        // Final accounting tick.
        a.released(&tick(10), 0, false, None);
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
        b.released(&tick(k), 0, true, None);
    }
    b.state(&state(0, NO_SEQ));
    b.state(&state(1, 0));
    b.state(&state(3, 1)); // tick 2 was never answered
    b.released(&tick(4), 0, false, None);
    b.state(&state(4, 3));
    assert_eq!(b.voltages_applied + b.deadline_misses, b.released);
    assert_eq!(b.deadline_misses, 1);
    // The counter really counts in this test binary.
    let (_, n) = count_allocations(|| std::hint::black_box(vec![0u8; 8]));
    assert_eq!(n, 1);
}

#[test]
fn every_miss_of_one_state_is_handed_out_for_its_log_line_even_with_a_gap() {
    // Ticks 0, 1, 3, 4 count; 2 does not (a safe-stop tick, say). State 4 decides 1 (its
    // voltage was not applied) and 3 (never answered): two runs of misses with 2 between.
    let mut a = Accountant::new(10, tally());
    for k in 0..5u64 {
        a.released(&tick(k), 0, k != 2, None);
    }
    a.state(&state(0, NO_SEQ));
    a.state(&state(1, 0));
    assert_eq!(a.take_misses().count(), 0);
    a.state(&state(4, NO_SEQ));
    let runs: Vec<(u64, u64)> = a.take_misses().map(|m| (m.first, m.count)).collect();
    assert_eq!(runs, vec![(1, 1), (3, 1)]);
    assert_eq!(a.deadline_misses, 2);
    // Taken once: the next state hands out only its own.
    a.finish(0);
    let rest: u64 = a.take_misses().map(|m| m.count).sum();
    assert_eq!(2 + rest, a.deadline_misses);
}

#[test]
fn the_loop_is_measured_hop_by_hop_whichever_sample_comes_first() {
    let us = 1_000u64;
    let mut a = Accountant::with_period(20, 1_000 * us, tally());
    let r = |k: u64| 10_000 * us + k * 1_000 * us;
    for k in 1..=4u64 {
        a.released(&tick(k), r(k), true, None);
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
    // A tick's figures come together, once it is settled: ticks 1 and 2 are.
    assert_eq!(a.timing.hops.percentiles().release_to_plant.count, 2);
    a.finish(r(4) + 5_000 * us);
    let h = a.timing.hops.percentiles();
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
fn the_held_streak_counts_every_period_without_a_new_command_whoever_caused_it() {
    let mut a = Accountant::new(100, tally());
    for k in 0..3u64 {
        a.released(&tick(k), 0, true, None);
        a.state(&state(k, if k == 0 { NO_SEQ } else { k - 1 }));
    }
    assert_eq!(a.held_streak(2), 0);
    // The plant stalls after state 2: tick 3 released, ticks 4 and 5 skipped (the supervisor
    // was late too), 6 and 7 released.
    a.released(&tick(3), 0, true, None);
    a.skip(4, 2);
    a.released(&tick(6), 0, true, None);
    a.released(&tick(7), 0, true, None);
    assert_eq!(
        a.held_streak(7),
        5,
        "ticks 3, 6 and 7 are overdue and 4 and 5 were never released: 5 periods held"
    );
    // It wakes and answers tick 7, merging 3 and 6: the decided run agrees.
    a.state(&state(7, NO_SEQ));
    assert_eq!(a.consecutive_misses, 3, "voltages 2 (due at 3), 3 and 6");
    assert_eq!(
        a.consecutive_held, 5,
        "voltage 2, 3, the skipped 4 and 5, and 6"
    );
    assert_eq!(a.held_streak(7), 5);
    // A voltage applied on time ends the run; the longest stays.
    a.released(&tick(8), 0, true, None);
    a.state(&state(8, 7));
    assert_eq!((a.consecutive_held, a.max_consecutive_held), (0, 5));
}

#[test]
fn a_supervisor_stall_is_a_held_run_at_once_and_the_hello_is_never_a_missing_state() {
    let mut a = Accountant::new(100, tally());
    a.released(&tick(0), 0, true, None);
    a.state(&state(0, NO_SEQ));
    assert_eq!(a.held_streak(0), 0);
    assert!(a.events().is_empty(), "{:?}", a.events());
    for k in 1..=10u64 {
        a.released(&tick(k), 0, true, None);
        a.state(&state(k, k - 1));
    }
    // The supervisor stalls: 30 releases skipped, nothing else happened yet.
    a.skip(11, 30);
    assert_eq!(
        a.held_streak(10),
        30,
        "every skipped period is held at once"
    );
    // It releases tick 41; the plant applies voltage 10 to the first of the steps (it was on
    // time) and holds it over the other 30.
    a.released(&tick(41), 0, true, None);
    a.state(&state(41, 10));
    assert_eq!(a.deadline_misses, 0, "no released tick missed");
    a.released(&tick(42), 0, true, None);
    a.state(&state(42, 41));
    assert_eq!(a.max_consecutive_held, 30);
    assert_eq!(a.consecutive_held, 0);
    a.skip(43, 57);
    a.finish(0);
    assert_eq!(
        a.max_consecutive_held, 58,
        "voltage 42 (no state after it applied it) and the 57 releases skipped at the end"
    );
}
