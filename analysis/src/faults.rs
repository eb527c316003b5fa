//! Each fault's measured effect for `summary.json`: on-line, tick by tick, in constant memory
//! ([`FaultTracker`]), or from a whole run record ([`effects`]). The schedule itself is
//! `puma_record::schedule`.

use puma_record::record::{RunRecord, TickRecord};
use puma_record::schedule::{tick_at, Schedule};
use serde::Serialize;
use std::collections::BTreeMap;

/// Recovery after a fault.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Recovery {
    /// Seconds from the end of the fault (or its start, for a permanent change) until every
    /// joint's error is within twice its pre-fault RMS (at least 10 µrad) and stays there for
    /// 0.25 s.
    Seconds(f64),
    /// The errors never settled back (or the run stopped).
    Text(&'static str),
}

/// A fault's measured effect.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Effect {
    /// Largest |e| per joint while the fault acted, rad.
    pub peak_error_rad: [f64; 6],
    /// The worst of them, rad.
    pub peak_error_worst_rad: f64,
    /// RMS of e per joint over the 0.5 s before the fault, rad (null without such a window).
    pub pre_fault_rms_rad: Option<[f64; 6]>,
    /// Recovery time, s, or `not recovered`.
    pub recovery_time_s: Recovery,
    /// Deadline misses while the fault acted, and after its end until the first voltage the
    /// plant applied on time (for a permanent fault: every miss from its start on), by the one
    /// deadline rule (`Accountant::state`). `null` in-process, where nothing decides deadlines.
    pub deadline_misses: Option<u64>,
}

/// One entry of `faults` in `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultReport {
    /// Kind.
    pub kind: &'static str,
    /// Where it came from.
    pub origin: String,
    /// Its parameters.
    pub parameters: BTreeMap<&'static str, String>,
    /// First tick it acts on.
    pub start_tick: u64,
    /// First tick it no longer acts on (null: to the end of the run).
    pub end_tick: Option<u64>,
    /// What it did.
    pub effect: Effect,
}

/// Smallest recovery threshold, rad: the pre-fault RMS of a resting arm is numerical noise.
pub const MIN_THRESHOLD_RAD: f64 = 1e-5;
/// Length of the pre-fault window, s.
pub const PRE_FAULT_WINDOW_S: f64 = 0.5;
/// How long the errors must stay within the band to count as recovered, s.
pub const RECOVERY_HOLD_S: f64 = 0.25;

/// Each fault's effect on the run: the record's ticks pushed, in order, through a
/// [`FaultTracker`] (the one implementation of the measurement).
pub fn effects(record: &RunRecord, schedule: &Schedule, completed: bool) -> Vec<FaultReport> {
    let mut tracker = FaultTracker::new(schedule, record.meta.dt_s);
    for rec in &record.ticks {
        tracker.push(rec);
    }
    tracker.reports(completed)
}

/// The effect of a run's faults measured on-line, in constant memory: fed every [`TickRecord`]
/// of the run once, in order of `seq` (gaps allowed: skipped ticks), it can report at any
/// moment exactly what [`effects`] would report on the record of the ticks pushed so far.
///
/// Each fault's tick indices are those [`effects`] finds with a `partition_point` on `seq`
/// (the index of tick `t` is the number of records with `seq < t`): as the records arrive in
/// `seq` order, each of them is simply counted against the fault's thresholds. The pre-fault
/// window is known in advance, so its squares are summed as its ticks pass, and the recovery
/// search runs over the ticks from its start on, keeping only the current run of ticks within
/// the band.
#[derive(Debug, Clone)]
pub struct FaultTracker {
    /// Step, s.
    dt: f64,
    /// Ticks the recovery band must hold (at least 1).
    hold: usize,
    /// Records pushed so far.
    n: usize,
    /// One per scheduled fault, in schedule order.
    faults: Vec<Track>,
}

/// The on-line state of one fault.
#[derive(Debug, Clone)]
struct Track {
    kind: &'static str,
    origin: String,
    parameters: BTreeMap<&'static str, String>,
    /// First tick the fault acts on.
    t0: u64,
    /// First tick it no longer acts on (none: to the end of the run).
    t1: Option<u64>,
    /// First tick of the pre-fault window.
    tw: u64,
    /// Records with `seq < tw` (the window's first index).
    w0: usize,
    /// Records with `seq < t0` (the fault's first index).
    i0: usize,
    /// Records with `seq < t1` (the fault's end index; unused without `t1`).
    i1: usize,
    /// Largest |e| per joint over the records of `[t0, t1)`.
    peak: [f64; 6],
    /// Sum of e² per joint over the records of `[tw, t0)`, in order.
    sq: [f64; 6],
    /// The recovery band, once the search has started (none without a pre-fault window).
    thr: Option<[f64; 6]>,
    /// Whether the recovery search has started (a record at or after its first tick came).
    searching: bool,
    /// Consecutive records within the band, up to the current one.
    run: usize,
    /// Index of the first record of the first run that held the band for the hold time.
    found: Option<usize>,
    /// Deadline misses counted so far (none: nobody decides deadlines, e.g. in-process).
    misses: Option<u64>,
    /// The fault has ended and a voltage was applied on time since: no more misses are its.
    misses_closed: bool,
}

impl Track {
    /// RMS of e per joint over the pre-fault window of the records so far.
    fn pre(&self) -> Option<[f64; 6]> {
        (self.i0 > self.w0).then(|| self.sq.map(|s| (s / (self.i0 - self.w0) as f64).sqrt()))
    }
}

impl FaultTracker {
    /// A tracker of `schedule`'s faults in a run of step `dt_s`, before its first tick.
    pub fn new(schedule: &Schedule, dt_s: f64) -> Self {
        let dt = dt_s;
        let window = (PRE_FAULT_WINDOW_S / dt).round() as u64;
        let faults = schedule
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
                Track {
                    kind: f.spec.kind(),
                    origin: f.origin.clone(),
                    parameters: f.spec.params(),
                    t0,
                    t1,
                    tw: t0.saturating_sub(window),
                    w0: 0,
                    i0: 0,
                    i1: 0,
                    peak: [0.0; 6],
                    sq: [0.0; 6],
                    thr: None,
                    searching: false,
                    run: 0,
                    found: None,
                    misses: None,
                    misses_closed: false,
                }
            })
            .collect();
        FaultTracker {
            dt,
            hold: ((RECOVERY_HOLD_S / dt).round() as usize).max(1),
            n: 0,
            faults,
        }
    }

    /// Count each fault's deadline misses from now on (process runs: the accountant then
    /// reports every deadline decision through [`FaultTracker::decided`]).
    pub fn count_misses(&mut self) {
        for f in &mut self.faults {
            f.misses.get_or_insert(0);
        }
    }

    /// The plant's deadline decision for released tick `seq` (voltage `seq` applied on time or
    /// not), in order of `seq`. Does not allocate; O(number of faults).
    #[inline]
    pub fn decided(&mut self, seq: u64, applied: bool) {
        for f in &mut self.faults {
            let Some(m) = &mut f.misses else { continue };
            if seq < f.t0 || f.misses_closed {
                continue;
            }
            if f.t1.is_none_or(|t1| seq < t1) || !applied {
                *m += u64::from(!applied);
            } else {
                f.misses_closed = true;
            }
        }
    }

    /// Account for the next record of the run (records come in order of `seq`). Does not
    /// allocate; O(number of faults).
    pub fn push(&mut self, rec: &TickRecord) {
        let k = self.n;
        let seq = rec.tick.seq;
        let mut e = [0.0f64; 6];
        for j in 0..6 {
            e[j] = rec.tick.q_d[j] - rec.state.q[j];
        }
        let hold = self.hold;
        for f in &mut self.faults {
            if seq < f.tw {
                f.w0 += 1;
            }
            if seq < f.t0 {
                f.i0 += 1;
                if seq >= f.tw {
                    for j in 0..6 {
                        f.sq[j] += e[j] * e[j];
                    }
                }
            } else if f.t1.is_none_or(|t1| seq < t1) {
                for j in 0..6 {
                    f.peak[j] = f.peak[j].max(e[j].abs());
                }
            }
            if f.t1.is_some_and(|t1| seq < t1) {
                f.i1 += 1;
            }
            // The recovery search covers the records from the fault's end (or its start, for
            // a permanent change) on; by then the pre-fault window is complete.
            if f.found.is_none() && seq >= f.t1.unwrap_or(f.t0) {
                if !f.searching {
                    f.searching = true;
                    f.thr = f
                        .pre()
                        .map(|rms| rms.map(|r| (2.0 * r).max(MIN_THRESHOLD_RAD)));
                }
                if let Some(thr) = f.thr {
                    let within = (0..6).all(|j| e[j].abs() <= thr[j]);
                    f.run = if within { f.run + 1 } else { 0 };
                    if f.run >= hold {
                        f.found = Some(k + 1 - hold);
                    }
                }
            }
        }
        self.n = k + 1;
    }

    /// Each fault's effect on the records pushed so far: exactly [`effects`] of that record.
    /// `completed`: whether the run ran to its end.
    pub fn reports(&self, completed: bool) -> Vec<FaultReport> {
        let n = self.n;
        self.faults
            .iter()
            .map(|f| {
                let pre = f.pre();
                let recovery = match pre {
                    None => Recovery::Text(
                        "not applicable: no pre-fault window (the fault acts from the start)",
                    ),
                    Some(_) => {
                        let from = if f.t1.is_some() { f.i1 } else { f.i0 };
                        match f.found {
                            Some(r) if completed || r + self.hold <= n => {
                                Recovery::Seconds((r - from) as f64 * self.dt)
                            }
                            _ => Recovery::Text("not recovered"),
                        }
                    }
                };
                FaultReport {
                    kind: f.kind,
                    origin: f.origin.clone(),
                    parameters: f.parameters.clone(),
                    start_tick: f.t0,
                    end_tick: f.t1,
                    effect: Effect {
                        peak_error_worst_rad: f.peak.iter().fold(0.0, |m, x| m.max(*x)),
                        peak_error_rad: f.peak,
                        pre_fault_rms_rad: pre,
                        recovery_time_s: recovery,
                        deadline_misses: f.misses,
                    },
                }
            })
            .collect()
    }
}
