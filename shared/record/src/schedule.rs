//! The fault schedule of a run: the scenario's `[plant] disturbance` and `[[fault]]` tables plus
//! `--inject`, turned into the commands the plant and the controller receive, the supervisor's
//! own actions (killing the controller or the plant) and the `/log` lines at each fault's start
//! and end. Each fault's measured effect is `puma_analysis::faults`.

use crate::log::{Level, LogRecord};
use puma_messages::Role;
use puma_messages::{
    ControllerFault, ControllerFaultKind, DisturbanceCommand, DisturbanceOp, PlantFault,
    PlantFaultKind,
};
use puma_model::disturbance::DisturbanceEntry;
use puma_scenario::faults::FaultSpec;
use puma_scenario::{DisturbanceChoice, Scenario};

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
    /// The supervisor's own stalls (`supervisor-stall`), in the order of their ticks.
    pub supervisor_stalls: Vec<Stall>,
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

/// A stall of the supervisor itself before the release of a tick (`supervisor-stall`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stall {
    /// The tick before whose release the supervisor stops.
    pub tick: u64,
    /// For how long, ms.
    pub ms: f64,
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
        let faults = scheduled_faults(scenario, injected);
        let dt = scenario.dt_s;
        let mut s = Schedule {
            faults: faults.clone(),
            ..Default::default()
        };
        for (i, f) in faults.iter().enumerate() {
            let (start, end) = f.spec.interval();
            let (t0, t1) = (tick_at(start, dt), tick_at(end, dt));
            s.add_commands(i, f.spec, t0, t1);
            s.add_log_lines(i, f, (start, end), (t0, t1));
        }
        s.log.sort_by_key(|(t, _)| *t);
        s.kills.sort_by_key(|k| k.tick);
        s.supervisor_stalls.sort_by_key(|k| k.tick);
        s
    }

    /// What fault `i` (`spec`, acting from tick `t0` to tick `t1`) tells the plant, the
    /// controller or the supervisor to do.
    fn add_commands(&mut self, i: usize, spec: FaultSpec, t0: u64, t1: u64) {
        // The plant numbers its commands (disturbances and plant faults) 1, 2, ... in the
        // order of the faults.
        let seq = (self.disturbances.len() + self.plant_faults.len()) as u64 + 1;
        match spec {
            FaultSpec::Disturbance(entry) => self.disturbances.push(DisturbanceCommand {
                seq,
                op: DisturbanceOp::Add as u32,
                reserved: 0,
                t_sent_ns: 0,
                entry: entry.into(),
            }),
            FaultSpec::Payload { .. }
            | FaultSpec::MotorGain { .. }
            | FaultSpec::PlantStall { .. } => self.plant_faults.extend(plant_fault(spec, seq, t0)),
            FaultSpec::ControllerKill { .. } | FaultSpec::PlantKill { .. } => {
                self.kills.extend(kill(spec, i, t0))
            }
            FaultSpec::SupervisorStall { ms, .. } => self.supervisor_stalls.push(Stall {
                // From the first tick after the start-up hello, as the other stack faults.
                tick: t0.max(1),
                ms,
                fault: i,
            }),
            FaultSpec::ControllerStall { .. }
            | FaultSpec::VoltageDelay { .. }
            | FaultSpec::VoltageDrop { .. }
            | FaultSpec::VoltageCorrupt { .. }
            | FaultSpec::LinkDelay { .. }
            | FaultSpec::LinkDrop { .. } => self
                .controller_faults
                .extend(controller_command(spec, i, t0, t1)),
        }
    }

    /// The `/log` lines of fault `i`: a warning at its start (tick `t0`) and, if it ends
    /// within the run after it starts, a note at its end (tick `t1`).
    fn add_log_lines(
        &mut self,
        i: usize,
        f: &ScheduledFault,
        (start, end): (f64, f64),
        (t0, t1): (u64, u64),
    ) {
        let text = format!(
            "fault {} ({}) starts: {}",
            i + 1,
            f.origin,
            f.spec.describe()
        );
        self.log.push((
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
            self.log.push((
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

    /// The longest stall of a child or of the supervisor, ms (0: none): neither child's
    /// watchdog may take it for a hung supervisor.
    pub fn longest_stall_ms(&self) -> f64 {
        self.faults
            .iter()
            .filter_map(|f| match f.spec {
                FaultSpec::PlantStall { ms, .. }
                | FaultSpec::ControllerStall { ms, .. }
                | FaultSpec::SupervisorStall { ms, .. } => Some(ms),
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
            FaultSpec::SupervisorStall { .. } => Some("the supervisor"),
            _ => None,
        }
    }
}

/// The faults of a run in order: the scenario's `[plant] disturbance`, its `[[fault]]`
/// tables, then `injected` (`--inject`).
fn scheduled_faults(scenario: &Scenario, injected: &[FaultSpec]) -> Vec<ScheduledFault> {
    let mut faults = Vec::new();
    faults.extend(plant_disturbance(scenario));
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
    faults
}

/// The scenario's `[plant] disturbance` (eq. 29 on every joint, scaled) as a fault, if it has
/// one and its scale is not 0.
fn plant_disturbance(scenario: &Scenario) -> Option<ScheduledFault> {
    let paper = match scenario.plant.disturbance {
        DisturbanceChoice::None => None,
        DisturbanceChoice::Paper => Some(puma_model::disturbance::ProfileKind::Paper),
        DisturbanceChoice::PaperLiteral => Some(puma_model::disturbance::ProfileKind::PaperLiteral),
    };
    let scale = scenario.plant.disturbance_scale;
    paper.filter(|_| scale != 0.0).map(|kind| ScheduledFault {
        spec: FaultSpec::Disturbance(DisturbanceEntry {
            profile: kind as u32,
            // 0: the paper's amplitude, bit for bit.
            amp: if scale == 1.0 { 0.0 } else { scale },
            ..DisturbanceEntry::paper_all_joints()
        }),
        origin: "scenario [plant] disturbance".into(),
    })
}

/// Stack faults act from the first tick after the start-up hello.
fn stack_tick(t: u64) -> u64 {
    t.max(1)
}

/// The plant-fault command (number `seq`) of a `payload`, `motor-gain` or `plant-stall`
/// starting at tick `t0`; none for another kind.
fn plant_fault(spec: FaultSpec, seq: u64, t0: u64) -> Option<PlantFault> {
    let fault = match spec {
        FaultSpec::Payload {
            mass,
            com_z,
            inertia,
            ..
        } => PlantFault {
            seq,
            kind: PlantFaultKind::Payload as u32,
            joint: 5,
            at_tick: t0,
            mass,
            com_z,
            inertia,
            factor: 1.0,
            stall_ms: 0.0,
        },
        FaultSpec::MotorGain { joint, factor, .. } => PlantFault {
            seq,
            kind: PlantFaultKind::MotorGain as u32,
            joint: joint as u32,
            at_tick: t0,
            mass: 0.0,
            com_z: 0.0,
            inertia: 0.0,
            factor,
            stall_ms: 0.0,
        },
        FaultSpec::PlantStall { ms, .. } => PlantFault {
            seq,
            kind: PlantFaultKind::Stall as u32,
            joint: 0,
            at_tick: stack_tick(t0),
            mass: 0.0,
            com_z: 0.0,
            inertia: 0.0,
            factor: 1.0,
            stall_ms: ms,
        },
        _ => return None,
    };
    Some(fault)
}

/// The supervisor's kill of fault `i`, a `controller-kill` or `plant-kill` starting at tick
/// `t0`; none for another kind.
fn kill(spec: FaultSpec, i: usize, t0: u64) -> Option<Kill> {
    let role = match spec {
        FaultSpec::ControllerKill { .. } => Role::Controller,
        FaultSpec::PlantKill { .. } => Role::Plant,
        _ => return None,
    };
    Some(Kill {
        tick: stack_tick(t0),
        role,
        fault: i,
    })
}

/// The controller-fault command of fault `i`, a `controller-stall` or a voltage fault acting
/// from tick `t0` to tick `t1` (a stall and a corrupted voltage: one tick); none for another
/// kind.
fn controller_command(spec: FaultSpec, i: usize, t0: u64, t1: u64) -> Option<ControllerFault> {
    let start = stack_tick(t0);
    let (kind, end, value, seed) = match spec {
        FaultSpec::ControllerStall { ms, .. } => (ControllerFaultKind::Stall, start + 1, ms, 0),
        FaultSpec::VoltageDelay { ticks, .. } => (ControllerFaultKind::Delay, t1, ticks as f64, 0),
        FaultSpec::VoltageDrop { share, seed, .. } => (ControllerFaultKind::Drop, t1, share, seed),
        FaultSpec::VoltageCorrupt { value, .. } => {
            (ControllerFaultKind::Corrupt, start + 1, value, 0)
        }
        FaultSpec::LinkDelay { ms, .. } => (ControllerFaultKind::LinkDelay, t1, ms, 0),
        FaultSpec::LinkDrop { p, seed, .. } => (ControllerFaultKind::LinkDrop, t1, p, seed),
        _ => return None,
    };
    Some(controller_fault(i, kind, start, end, value, seed))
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
