//! The on-line fault measurement (issue #12, constant memory): a [`FaultTracker`] fed tick by
//! tick gives, at every moment and bit for bit, what the original batch `effects` algorithm
//! (copied below, unchanged but for reading a slice of records) gives on the record so far.
//! Real in-process runs with faults; records with skipped ticks are cut out of them. No timing
//! assertions.

use puma_analysis::faults::{
    effects, Effect, FaultReport, FaultTracker, Recovery, MIN_THRESHOLD_RAD, PRE_FAULT_WINDOW_S,
    RECOVERY_HOLD_S,
};
use puma_model::Vec6;
use puma_record::alloc_counter::{count_allocations, CountingAllocator};
use puma_record::record::{RunRecord, TickRecord};
use puma_record::schedule::{tick_at, Schedule};
use puma_scenario::faults::parse_inject;
use puma_scenario::{ControllerChoice, Scenario};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// `RunRecord::error` of record `k`.
fn error(ticks: &[TickRecord], k: usize) -> Vec6 {
    let r = &ticks[k];
    Vec6::from(r.tick.q_d) - Vec6::from(r.state.q)
}

/// The batch algorithm `faults::effects` had before the tracker, on the records `ticks` of a
/// run of step `dt` (`record.meta.dt_s`, `record.ticks`, `record.error(k)`).
fn old_effects(
    dt: f64,
    ticks: &[TickRecord],
    schedule: &Schedule,
    completed: bool,
) -> Vec<FaultReport> {
    let n = ticks.len();
    let seq_index = |tick: u64| ticks.partition_point(|t| t.tick.seq < tick);
    schedule
        .faults
        .iter()
        .map(|f| {
            let (start, end) = f.spec.interval();
            let t0 = tick_at(start, dt);
            let t1 = if end.is_finite() {
                Some(tick_at(end, dt).max(t0 + 1))
            } else {
                None
            };
            let (i0, i1) = (seq_index(t0), t1.map(seq_index).unwrap_or(n));
            let mut peak = [0.0f64; 6];
            for k in i0..i1.max(i0).min(n) {
                let e = error(ticks, k);
                for j in 0..6 {
                    peak[j] = peak[j].max(e[j].abs());
                }
            }
            let w0 = seq_index(t0.saturating_sub((PRE_FAULT_WINDOW_S / dt).round() as u64));
            let pre = (i0 > w0).then(|| {
                let mut sq = [0.0; 6];
                for k in w0..i0 {
                    let e = error(ticks, k);
                    for j in 0..6 {
                        sq[j] += e[j] * e[j];
                    }
                }
                sq.map(|s| (s / (i0 - w0) as f64).sqrt())
            });
            let recovery = match pre {
                None => Recovery::Text(
                    "not applicable: no pre-fault window (the fault acts from the start)",
                ),
                Some(rms) => {
                    let thr = rms.map(|r| (2.0 * r).max(MIN_THRESHOLD_RAD));
                    let from = if t1.is_some() { i1 } else { i0 };
                    let hold = ((RECOVERY_HOLD_S / dt).round() as usize).max(1);
                    let within = |k: usize| {
                        let e = error(ticks, k);
                        (0..6).all(|j| e[j].abs() <= thr[j])
                    };
                    // The first tick from which the errors stay within the band for the hold time.
                    let mut run = 0usize;
                    let mut found = None;
                    for k in from..n {
                        run = if within(k) { run + 1 } else { 0 };
                        if run >= hold {
                            found = Some(k + 1 - hold);
                            break;
                        }
                    }
                    match found {
                        Some(r) if completed || r + hold <= n => {
                            Recovery::Seconds((r - from) as f64 * dt)
                        }
                        _ => Recovery::Text("not recovered"),
                    }
                }
            };
            FaultReport {
                kind: f.spec.kind(),
                origin: f.origin.clone(),
                parameters: f.spec.params(),
                start_tick: t0,
                end_tick: t1,
                effect: Effect {
                    peak_error_worst_rad: peak.iter().fold(0.0, |m, x| m.max(*x)),
                    peak_error_rad: peak,
                    pre_fault_rms_rad: pre,
                    recovery_time_s: recovery,
                    // In-process: nobody decides deadlines.
                    deadline_misses: None,
                },
            }
        })
        .collect()
}

fn json(reports: &[FaultReport]) -> String {
    serde_json::to_string(reports).unwrap()
}

fn scenario(name: &str) -> Scenario {
    puma_stack::scenarios::resolve(Some(name))
        .unwrap()
        .with_duration(3.0, "test")
        .unwrap()
}

/// The schedule of `scenario` plus `injects`.
fn schedule(scenario: &Scenario, injects: &[&str]) -> Schedule {
    let injected: Vec<_> = injects
        .iter()
        .map(|s| parse_inject(s, scenario.seed).unwrap_or_else(|e| panic!("{s}: {e}")))
        .collect();
    Schedule::build(scenario, &injected)
}

/// What the final reports of all the checked records showed, to prove the cases were covered.
#[derive(Default)]
struct Seen {
    recovered: usize,
    not_recovered: usize,
    not_applicable: usize,
    pre_window: usize,
}

impl Seen {
    fn add(&mut self, reports: &[FaultReport]) {
        for r in reports {
            match r.effect.recovery_time_s {
                Recovery::Seconds(_) => self.recovered += 1,
                Recovery::Text(t) if t.starts_with("not applicable") => self.not_applicable += 1,
                Recovery::Text(_) => self.not_recovered += 1,
            }
            if r.effect.pre_fault_rms_rad.is_some() {
                self.pre_window += 1;
            }
        }
    }
}

/// Feed `ticks` one by one to a tracker; before the first and after every push, its reports
/// (completed or not) must be those of the old algorithm on the records so far; the pushes must
/// not allocate; at the end, `effects` on the whole record must agree too.
fn check(what: &str, meta_record: &RunRecord, ticks: &[TickRecord], schedule: &Schedule) -> Seen {
    let dt = meta_record.meta.dt_s;
    let mut tracker = FaultTracker::new(schedule, dt);
    let mut push_allocations = 0;
    for k in 0..=ticks.len() {
        let so_far = &ticks[..k];
        for completed in [false, true] {
            let got = json(&tracker.reports(completed));
            let want = json(&old_effects(dt, so_far, schedule, completed));
            assert_eq!(
                got, want,
                "{what}: after {k} records (completed: {completed})"
            );
        }
        if let Some(rec) = ticks.get(k) {
            push_allocations += count_allocations(|| tracker.push(rec)).1;
        }
    }
    assert_eq!(push_allocations, 0, "{what}: FaultTracker::push allocated");
    let record = RunRecord {
        meta: meta_record.meta.clone(),
        ticks: ticks.to_vec(),
    };
    let mut seen = Seen::default();
    for completed in [false, true] {
        let want = old_effects(dt, ticks, schedule, completed);
        assert_eq!(
            json(&effects(&record, schedule, completed)),
            json(&want),
            "{what}: effects (completed: {completed})"
        );
        assert_eq!(json(&tracker.reports(completed)), json(&want), "{what}");
        if completed {
            seen.add(&want);
        }
    }
    seen
}

/// The record of a run and variants with skipped ticks: scattered single ticks, blocks over
/// fault starts, ends and pre-fault windows, a record that starts late and one with a gap
/// longer than a pre-fault window.
fn variants(record: &RunRecord) -> Vec<(&'static str, Vec<TickRecord>)> {
    type Keep = fn(u64) -> bool;
    let keeps: [(&str, Keep); 5] = [
        ("whole", |_| true),
        ("every 7th skipped", |s| s % 7 != 3),
        ("blocks skipped", |s| {
            !((300..320).contains(&s)
                || (480..530).contains(&s)
                || (990..1010).contains(&s)
                || s == 1200
                || (1495..1505).contains(&s)
                || (1790..1830).contains(&s)
                || (1990..2001).contains(&s)
                || s % 50 == 49)
        }),
        ("starts at 0.7 s", |s| s >= 700),
        ("0.9-1.9 s missing", |s| !(900..1900).contains(&s)),
    ];
    keeps
        .iter()
        .map(|(name, keep)| {
            let ticks = record
                .ticks
                .iter()
                .filter(|t| keep(t.tick.seq))
                .copied()
                .collect();
            (*name, ticks)
        })
        .collect()
}

/// Run `scenario` with the ANSMC and `injects`, check the tracker on the run and its variants.
fn run_and_check(scenario_name: &str, injects: &[&str]) -> Seen {
    let scenario = scenario(scenario_name);
    let schedule = schedule(&scenario, injects);
    let record =
        puma_stack::inprocess::run_with(&scenario, ControllerChoice::Ansmc, &schedule).unwrap();
    assert_eq!(record.ticks.len(), 3000);
    let mut total = Seen::default();
    for (variant, ticks) in variants(&record) {
        let seen = check(
            &format!("{scenario_name} {injects:?} ({variant})"),
            &record,
            &ticks,
            &schedule,
        );
        total.recovered += seen.recovered;
        total.not_recovered += seen.not_recovered;
        total.not_applicable += seen.not_applicable;
        total.pre_window += seen.pre_window;
    }
    total
}

#[test]
fn joint_uncertain_disturbances_payload_and_motor_gain() {
    // The scenario's own eq. 29 disturbance acts from t = 0 on every joint: no pre-fault window.
    let seen = run_and_check(
        "joint-uncertain",
        &[
            "disturbance:joint=2,profile=step,amp=20,start=1,end=1.5",
            "disturbance:joint=3,profile=sine,amp=10,freq=2,start=0.8,end=1.8",
            "disturbance:joint=1,profile=impulse,amp=50,start=1.2,width=0.02",
            "payload:mass=2.5,at=2",
            "motor-gain:joint=3,factor=0.5,at=1.9",
            // Ends 0.1 s before the run: too late to hold the band for 0.25 s.
            "disturbance:joint=4,profile=step,amp=30,start=2.8,end=2.9",
        ],
    );
    assert!(seen.not_applicable > 0, "a fault from t = 0");
    assert!(seen.recovered > 0, "a fault recovered from");
    assert!(seen.not_recovered > 0, "a fault never recovered from");
    assert!(seen.pre_window > 0);
}

#[test]
fn joint_uncertain_ramp_noise_and_voltage_faults() {
    let seen = run_and_check(
        "joint-uncertain",
        &[
            "disturbance:joint=all,profile=ramp,amp=5,start=0.6,end=1.6",
            "disturbance:joint=5,profile=noise,amp=2,freq=20,start=0.5,end=1.0",
            "voltage-delay:ticks=3,start=1.0,end=1.4",
            "voltage-drop:share=0.2,start=2.0,end=2.3,seed=7",
            "motor-gain:joint=6,factor=1.5,at=2.5",
        ],
    );
    assert!(seen.not_applicable > 0 && seen.pre_window > 0);
}

#[test]
fn butterfly_nominal_faults_from_the_start_and_one_never_recovered() {
    let seen = run_and_check(
        "butterfly-nominal",
        &[
            // From t = 0: no pre-fault window.
            "disturbance:joint=1,profile=step,amp=10,start=0,end=0.4",
            "motor-gain:joint=2,factor=0.7,at=0",
            // Pre-fault window shorter than 0.5 s (it starts at t = 0).
            "disturbance:joint=5,profile=impulse,amp=20,start=0.3,width=0.01",
            "disturbance:joint=2,profile=noise,amp=3,start=0.7,end=1.7",
            "payload:mass=5,at=1",
            // To the end of the run, large: never recovered.
            "disturbance:joint=all,profile=sine,amp=40,freq=1,start=2",
        ],
    );
    assert!(seen.not_applicable > 0, "a fault from t = 0");
    assert!(seen.not_recovered > 0, "a fault never recovered from");
    assert!(seen.recovered > 0, "a fault recovered from");
}

#[test]
fn butterfly_nominal_steps_and_a_late_permanent_change() {
    let seen = run_and_check(
        "butterfly-nominal",
        &[
            "disturbance:joint=3,profile=step,amp=5,start=0.6,end=0.8",
            "voltage-delay:ticks=2,start=1.5,end=1.6",
            "disturbance:joint=2,profile=sine,amp=5,freq=3,start=1.9,end=2.2",
            "disturbance:joint=6,profile=step,amp=2,start=2.9",
        ],
    );
    assert!(seen.recovered > 0, "a fault recovered from");
    assert!(seen.not_recovered > 0, "the step at 2.9 s");
}

#[test]
fn a_fresh_tracker_reports_like_an_empty_record() {
    let scenario = scenario("joint-uncertain");
    let schedule = schedule(&scenario, &["payload:mass=1,at=1"]);
    let tracker = FaultTracker::new(&schedule, scenario.dt_s);
    for completed in [false, true] {
        assert_eq!(
            json(&tracker.reports(completed)),
            json(&old_effects(scenario.dt_s, &[], &schedule, completed))
        );
    }
    assert_eq!(tracker.reports(true).len(), 2);
}
