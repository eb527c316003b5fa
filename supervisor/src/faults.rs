//! The fault schedule of a run (the scenario's `[plant] disturbance` and `[[fault]]` tables
//! plus `--inject`), turned into the commands the plant and the controller receive, the
//! supervisor's own actions (killing the controller or the plant), the `/log` lines at each fault's start
//! and end, and each fault's measured effect for `summary.json`: on-line, tick by tick, in
//! constant memory ([`FaultTracker`]), or from a whole run record ([`effects`]).

use crate::mcap_log::{Level, LogRecord};
use crate::record::{RunRecord, TickRecord};
use puma_model::disturbance::DisturbanceEntry;
use puma_runtime::faults::FaultSpec;
use puma_runtime::messages::{
    ControllerFault, ControllerFaultKind, DisturbanceCommand, DisturbanceOp, PlantFault,
    PlantFaultKind,
};
use puma_runtime::scenario::{DisturbanceChoice, Scenario};
use puma_runtime::topology::Role;
use serde::Serialize;
use std::collections::BTreeMap;

/// A fault and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct ScheduledFault {
    /// The fault.
    pub spec: FaultSpec,
    /// `scenario`, `scenario fault[i]` or `--inject`.
    pub origin: String,
}

/// Everything a run's faults make happen.
#[derive(Debug, Clone, Default)]
pub struct Schedule {
    /// The faults.
    pub faults: Vec<ScheduledFault>,
    /// Commands for the plant's disturbance service.
    pub disturbances: Vec<DisturbanceCommand>,
    /// Commands for the plant-fault service.
    pub plant_faults: Vec<PlantFault>,
    /// Commands for the controller-fault service.
    pub controller_faults: Vec<ControllerFault>,
    /// The processes the supervisor kills, in the order of their ticks.
    pub kills: Vec<Kill>,
    /// `/log` lines by tick (start and end of each fault), in tick order.
    pub log: Vec<(u64, LogRecord)>,
}

/// A process the supervisor kills (SIGKILL) at a tick (`controller-kill`, `plant-kill`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Kill {
    /// The tick before whose release it is killed.
    pub tick: u64,
    /// Which process.
    pub role: Role,
    /// The fault's index in [`Schedule::faults`].
    pub fault: usize,
}

/// The tick at or after time `t`.
pub fn tick_at(t: f64, dt: f64) -> u64 {
    if t.is_infinite() {
        return u64::MAX;
    }
    ((t / dt) - 1e-9).ceil().max(0.0) as u64
}

impl Schedule {
    /// The schedule of `scenario` plus `injected` (from `--inject`).
    pub fn build(scenario: &Scenario, injected: &[FaultSpec]) -> Self {
        let mut faults = Vec::new();
        let paper = match scenario.plant.disturbance {
            DisturbanceChoice::None => None,
            DisturbanceChoice::Paper => Some(puma_model::disturbance::ProfileKind::Paper),
            DisturbanceChoice::PaperLiteral => {
                Some(puma_model::disturbance::ProfileKind::PaperLiteral)
            }
        };
        let scale = scenario.plant.disturbance_scale;
        if let Some(kind) = paper.filter(|_| scale != 0.0) {
            faults.push(ScheduledFault {
                spec: FaultSpec::Disturbance(DisturbanceEntry {
                    profile: kind as u32,
                    // 0: the paper's amplitude, bit for bit.
                    amp: if scale == 1.0 { 0.0 } else { scale },
                    ..DisturbanceEntry::paper_all_joints()
                }),
                origin: "scenario [plant] disturbance".into(),
            });
        }
        for (i, f) in scenario.faults.iter().enumerate() {
            faults.push(ScheduledFault {
                spec: *f,
                origin: format!("scenario fault[{i}]"),
            });
        }
        for f in injected {
            faults.push(ScheduledFault {
                spec: *f,
                origin: "--inject".into(),
            });
        }
        let dt = scenario.dt_s;
        let mut s = Schedule {
            faults: faults.clone(),
            ..Default::default()
        };
        let mut seq = 0u64;
        let mut next = || {
            seq += 1;
            seq
        };
        for (i, f) in faults.iter().enumerate() {
            let (start, end) = f.spec.interval();
            let (t0, t1) = (tick_at(start, dt), tick_at(end, dt));
            // Stack faults act from the first tick after the start-up hello.
            let stack_tick = |t: u64| t.max(1);
            match f.spec {
                FaultSpec::Disturbance(entry) => s.disturbances.push(DisturbanceCommand {
                    seq: next(),
                    op: DisturbanceOp::Add as u32,
                    reserved: 0,
                    t_sent_ns: 0,
                    entry: entry.into(),
                }),
                FaultSpec::Payload {
                    mass,
                    com_z,
                    inertia,
                    ..
                } => s.plant_faults.push(PlantFault {
                    seq: next(),
                    kind: PlantFaultKind::Payload as u32,
                    joint: 5,
                    at_tick: t0,
                    mass,
                    com_z,
                    inertia,
                    factor: 1.0,
                    stall_ms: 0.0,
                }),
                FaultSpec::MotorGain { joint, factor, .. } => s.plant_faults.push(PlantFault {
                    seq: next(),
                    kind: PlantFaultKind::MotorGain as u32,
                    joint: joint as u32,
                    at_tick: t0,
                    mass: 0.0,
                    com_z: 0.0,
                    inertia: 0.0,
                    factor,
                    stall_ms: 0.0,
                }),
                FaultSpec::PlantStall { ms, .. } => s.plant_faults.push(PlantFault {
                    seq: next(),
                    kind: PlantFaultKind::Stall as u32,
                    joint: 0,
                    at_tick: stack_tick(t0),
                    mass: 0.0,
                    com_z: 0.0,
                    inertia: 0.0,
                    factor: 1.0,
                    stall_ms: ms,
                }),
                FaultSpec::ControllerKill { .. } => s.kills.push(Kill {
                    tick: stack_tick(t0),
                    role: Role::Controller,
                    fault: i,
                }),
                FaultSpec::PlantKill { .. } => s.kills.push(Kill {
                    tick: stack_tick(t0),
                    role: Role::Plant,
                    fault: i,
                }),
                FaultSpec::ControllerStall { ms, .. } => {
                    s.controller_faults.push(controller_fault(
                        i,
                        ControllerFaultKind::Stall,
                        stack_tick(t0),
                        stack_tick(t0) + 1,
                        ms,
                        0,
                    ))
                }
                FaultSpec::VoltageDelay { ticks, .. } => {
                    s.controller_faults.push(controller_fault(
                        i,
                        ControllerFaultKind::Delay,
                        stack_tick(t0),
                        t1,
                        ticks as f64,
                        0,
                    ))
                }
                FaultSpec::VoltageDrop { share, seed, .. } => {
                    s.controller_faults.push(controller_fault(
                        i,
                        ControllerFaultKind::Drop,
                        stack_tick(t0),
                        t1,
                        share,
                        seed,
                    ))
                }
                FaultSpec::VoltageCorrupt { value, .. } => {
                    s.controller_faults.push(controller_fault(
                        i,
                        ControllerFaultKind::Corrupt,
                        stack_tick(t0),
                        stack_tick(t0) + 1,
                        value,
                        0,
                    ))
                }
            }
            let text = format!(
                "fault {} ({}) starts: {}",
                i + 1,
                f.origin,
                f.spec.describe()
            );
            s.log.push((
                t0,
                LogRecord::Message {
                    tick: t0,
                    level: Level::Warning,
                    text,
                    flush: true,
                },
            ));
            if end.is_finite() && end > start {
                let text = format!("fault {} ends: {}", i + 1, f.spec.kind());
                s.log.push((
                    t1,
                    LogRecord::Message {
                        tick: t1,
                        level: Level::Info,
                        text,
                        flush: true,
                    },
                ));
            }
        }
        s.log.sort_by_key(|(t, _)| *t);
        s.kills.sort_by_key(|k| k.tick);
        s
    }

    /// Number of commands the plant acknowledges.
    pub fn plant_commands(&self) -> u32 {
        (self.disturbances.len() + self.plant_faults.len()) as u32
    }

    /// The first fault that needs separate processes (killing or stalling the plant, killing
    /// the controller), if any: the in-process mode has none to act on.
    pub fn needs_processes(&self) -> Option<&ScheduledFault> {
        self.faults.iter().find(|f| f.needs_process().is_some())
    }

    /// The longest `plant-stall`, ms (0: none).
    pub fn longest_plant_stall_ms(&self) -> f64 {
        self.faults
            .iter()
            .filter_map(|f| match f.spec {
                FaultSpec::PlantStall { ms, .. } => Some(ms),
                _ => None,
            })
            .fold(0.0, f64::max)
    }

    /// The longest stall of either child, ms (0: none): neither child's watchdog may take it
    /// for a hung supervisor.
    pub fn longest_stall_ms(&self) -> f64 {
        self.faults
            .iter()
            .filter_map(|f| match f.spec {
                FaultSpec::PlantStall { ms, .. } | FaultSpec::ControllerStall { ms, .. } => {
                    Some(ms)
                }
                _ => None,
            })
            .fold(0.0, f64::max)
    }
}

impl ScheduledFault {
    /// The process this fault needs to act on, if it needs one (`the plant`, `the controller`).
    pub fn needs_process(&self) -> Option<&'static str> {
        match self.spec {
            FaultSpec::ControllerKill { .. } => Some("the controller"),
            FaultSpec::PlantKill { .. } | FaultSpec::PlantStall { .. } => Some("the plant"),
            _ => None,
        }
    }
}

fn controller_fault(
    i: usize,
    kind: ControllerFaultKind,
    start: u64,
    end: u64,
    value: f64,
    seed: u64,
) -> ControllerFault {
    ControllerFault {
        seq: i as u64 + 1,
        kind: kind as u32,
        reserved: 0,
        start_tick: start,
        end_tick: end,
        value,
        seed,
    }
}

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
