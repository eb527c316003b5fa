//! The fault schedule of a run (the scenario's `[plant] disturbance` and `[[fault]]` tables
//! plus `--inject`), turned into the commands the plant and the controller receive, the
//! supervisor's own actions (killing the controller), the `/log` lines at each fault's start
//! and end, and, after the run, each fault's measured effect for `summary.json`.

use crate::mcap_log::{Level, LogRecord};
use crate::record::RunRecord;
use puma_model::disturbance::DisturbanceEntry;
use puma_runtime::faults::FaultSpec;
use puma_runtime::messages::{
    ControllerFault, ControllerFaultKind, DisturbanceCommand, DisturbanceOp, PlantFault,
    PlantFaultKind,
};
use puma_runtime::scenario::{DisturbanceChoice, Scenario};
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
    /// Ticks at which the supervisor kills the controller.
    pub kills: Vec<u64>,
    /// `/log` lines by tick (start and end of each fault), in tick order.
    pub log: Vec<(u64, LogRecord)>,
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
        if let Some(kind) = paper {
            faults.push(ScheduledFault {
                spec: FaultSpec::Disturbance(DisturbanceEntry {
                    profile: kind as u32,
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
                }),
                FaultSpec::ControllerKill { .. } => s.kills.push(stack_tick(t0)),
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
        s
    }

    /// Number of commands the plant acknowledges.
    pub fn plant_commands(&self) -> u32 {
        (self.disturbances.len() + self.plant_faults.len()) as u32
    }

    /// Whether any fault needs separate processes.
    pub fn needs_processes(&self) -> Option<&ScheduledFault> {
        self.faults
            .iter()
            .find(|f| matches!(f.spec, FaultSpec::ControllerKill { .. }))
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

/// Each fault's effect on the run.
pub fn effects(record: &RunRecord, schedule: &Schedule, completed: bool) -> Vec<FaultReport> {
    let dt = record.meta.dt_s;
    let n = record.ticks.len();
    let seq_index = |tick: u64| record.ticks.partition_point(|t| t.tick.seq < tick);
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
                let e = record.error(k);
                for j in 0..6 {
                    peak[j] = peak[j].max(e[j].abs());
                }
            }
            let w0 = seq_index(t0.saturating_sub((PRE_FAULT_WINDOW_S / dt).round() as u64));
            let pre = (i0 > w0).then(|| {
                let mut sq = [0.0; 6];
                for k in w0..i0 {
                    let e = record.error(k);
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
                        let e = record.error(k);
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
                },
            }
        })
        .collect()
}
