//! The simulated arm and its per-tick protocol, shared by the in-process runner and the
//! `puma-plant` process.
//!
//! Tick `k` (simulated time `k * dt`): integrate from the previous tick `p` to `k` with voltage
//! `p` held (zero-order hold; normally `p = k - 1`, one RK4 step) and produce state `k`. When the
//! supervisor skipped ticks (`k - p > 1`) the plant integrates `k - p` steps with the same held
//! voltage, so simulated time stays `seq * dt`. Voltages are never trusted: a non-finite one is
//! rejected (the last voltage is held), an out-of-range one saturates, a stale or out-of-order
//! one is ignored. No NaN or inf reaches the state.

use puma_messages::{
    DisturbanceCommand, DisturbanceOp, PlantFault, PlantFaultKind, State, Tick, TickMode, Voltage,
    NO_SEQ, STATE_FLAG_BRAKED, STATE_FLAG_FAULT, STATE_FLAG_VOLTAGE_HELD, VOLTAGE_FLAG_WITHHELD,
};
use puma_model::disturbance::{DisturbanceEntry, DisturbanceError, DisturbanceSet};
use puma_model::integrator::{Disturbance, JointState, PlantDynamics};
use puma_model::{Vec6, N_JOINTS};
use puma_scenario::{DisturbanceChoice, Scenario};

/// What the plant made of a received voltage sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VoltageVerdict {
    /// Kept; it will be applied on the next tick if it answers the previous one.
    Accepted,
    /// Not finite: rejected, the last voltage stays.
    Rejected,
    /// The same seq as the newest accepted one (a repeat): ignored, not counted.
    Duplicate,
    /// Older than one already accepted (stale or out of order): ignored and counted.
    Stale,
    /// A withheld command (a `voltage-drop` fault): nothing to apply.
    Withheld,
}

/// A voltage received and not applied yet.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pending {
    seq: u64,
    v: Vec6,
    /// When the plant received it, CLOCK_MONOTONIC ns (its own clock: the deadline is decided
    /// on it).
    received_ns: u64,
}

/// Why a tick could not be integrated.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PlantError {
    /// The integration produced a non-finite state (the state was kept and the brakes engaged).
    #[error("the integration at tick {seq} produced a non-finite state; brakes engaged")]
    NonFinite {
        /// The tick.
        seq: u64,
    },
    /// A plant-fault command with an unknown kind or invalid values.
    #[error("plant fault command {seq} is invalid (unknown kind or non-finite values)")]
    InvalidFault {
        /// The command.
        seq: u64,
    },
    /// More plant faults than can wait at once.
    #[error("more than {MAX_PLANT_FAULTS} plant faults pending")]
    TooManyFaults,
}

/// Parameter changes applied to the plant only, from a given tick (faults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorGainFault {
    /// Joint index 0..6.
    pub joint: usize,
    /// Remaining share of the gain (e.g. 0.5 = half the torque per volt).
    pub factor: f64,
}

/// The simulated PUMA 560.
#[derive(Debug, Clone, PartialEq)]
pub struct Plant {
    dynamics: PlantDynamics,
    dt: f64,
    state: JointState,
    /// Seq of the state held (`None` before tick 0).
    seq: Option<u64>,
    /// Voltage held over the next step (after saturation), V.
    v_held: Vec6,
    /// Saturated joints of `v_held`.
    saturated: [bool; N_JOINTS],
    /// The newest accepted voltage not applied yet.
    pending: Option<Pending>,
    /// Seq of the newest voltage accepted (applied or pending).
    newest_accepted: Option<u64>,
    /// The newest voltage dropped as too late since the last state: (seq, received at, ns).
    late: Option<(u64, u64)>,
    disturbances: DisturbanceSet,
    /// Gain multiplier per joint (motor faults), 1 when healthy.
    gain_factor: Vec6,
    braked: bool,
    rejected: u64,
    stale: u64,
    rt_granted: u32,
    fault: Option<PlantError>,
    /// Plant faults waiting for their tick.
    pending_faults: [Option<PlantFault>; MAX_PLANT_FAULTS],
    /// Disturbance and plant-fault commands applied so far.
    commands_applied: u32,
}

/// Plant faults that can wait for their tick at once.
pub const MAX_PLANT_FAULTS: usize = 16;

/// Add a payload to link 6 of `model`: `mass` kg at `com_z` m along link 6's z axis, a uniform
/// inertia `inertia` kg m^2 about its own centre of mass.
pub fn add_payload(model: &mut puma_model::Puma560, mass: f64, com_z: f64, inertia: f64) {
    use puma_model::{Mat3, Vec3};
    let l = &mut model.links[N_JOINTS - 1];
    let rp = Vec3::new(0.0, 0.0, com_z);
    let origin_p = Mat3::identity() * inertia
        + (Mat3::identity() * rp.norm_squared() - rp * rp.transpose()) * mass;
    l.inertia_origin += origin_p;
    l.first_moment += rp * mass;
    l.m += mass;
    l.r = l.first_moment / l.m;
    l.inertia_com =
        l.inertia_origin - (Mat3::identity() * l.r.norm_squared() - l.r * l.r.transpose()) * l.m;
}

impl Plant {
    /// A plant with `dynamics`, step `dt`, starting at `initial`.
    pub fn new(dynamics: PlantDynamics, dt: f64, initial: JointState) -> Self {
        Plant {
            dynamics,
            dt,
            state: initial,
            seq: None,
            v_held: Vec6::zeros(),
            saturated: [false; N_JOINTS],
            pending: None,
            newest_accepted: None,
            late: None,
            disturbances: DisturbanceSet::new(),
            gain_factor: Vec6::repeat(1.0),
            braked: false,
            rejected: 0,
            stale: 0,
            rt_granted: 0,
            fault: None,
            pending_faults: [None; MAX_PLANT_FAULTS],
            commands_applied: 0,
        }
    }

    /// The plant a scenario describes. Its disturbances and faults are not part of it: the
    /// supervisor sends them at run time ([`Plant::command_disturbance`],
    /// [`Plant::command_fault`]).
    pub fn from_scenario(scenario: &Scenario) -> Self {
        Self::new(
            scenario.plant_dynamics(),
            scenario.dt_s,
            scenario.initial_state(),
        )
    }

    /// Apply a disturbance command from the supervisor (counted in `commands_applied`).
    pub fn command_disturbance(
        &mut self,
        cmd: &DisturbanceCommand,
    ) -> Result<(), DisturbanceError> {
        self.commands_applied += 1;
        match DisturbanceOp::from_wire(cmd.op) {
            Some(DisturbanceOp::Add) => self.disturbances.push(cmd.entry.0),
            Some(DisturbanceOp::Clear) => {
                self.disturbances.clear();
                Ok(())
            }
            None => Err(DisturbanceError::Invalid("unknown disturbance command")),
        }
    }

    /// Schedule a plant fault from the supervisor (counted in `commands_applied`); it applies
    /// to the steps from its `at_tick` on.
    pub fn command_fault(&mut self, fault: &PlantFault) -> Result<(), PlantError> {
        self.commands_applied += 1;
        let ok = match PlantFaultKind::from_wire(fault.kind) {
            Some(PlantFaultKind::Payload) => {
                fault.mass.is_finite()
                    && fault.mass >= 0.0
                    && fault.com_z.is_finite()
                    && fault.inertia.is_finite()
                    && fault.inertia >= 0.0
            }
            Some(PlantFaultKind::MotorGain) => {
                (fault.joint as usize) < N_JOINTS && fault.factor.is_finite()
            }
            Some(PlantFaultKind::Stall) => fault.stall_ms.is_finite() && fault.stall_ms > 0.0,
            None => false,
        };
        if !ok {
            return Err(PlantError::InvalidFault { seq: fault.seq });
        }
        match self.pending_faults.iter_mut().find(|f| f.is_none()) {
            Some(slot) => {
                *slot = Some(*fault);
                Ok(())
            }
            None => Err(PlantError::TooManyFaults),
        }
    }

    /// Apply the parameter changes due at step `j` (the step starting at tick `j`). Stalls are
    /// not the physics' business: they wait for [`Plant::take_stall`].
    fn apply_due_faults(&mut self, j: u64) {
        for slot in self.pending_faults.iter_mut() {
            if let Some(f) = *slot {
                if f.at_tick > j {
                    continue;
                }
                match PlantFaultKind::from_wire(f.kind) {
                    Some(PlantFaultKind::Payload) => {
                        add_payload(&mut self.dynamics.model, f.mass, f.com_z, f.inertia)
                    }
                    Some(PlantFaultKind::MotorGain) => {
                        self.gain_factor[f.joint as usize] = f.factor
                    }
                    Some(PlantFaultKind::Stall) | None => continue,
                }
                *slot = None;
            }
        }
    }

    /// A `plant-stall` due at tick `seq` (scheduled for it or an earlier tick): how long the
    /// plant process must not answer, ms. Each stall is taken once. The physics never sleeps:
    /// the process does (the in-process runner never asks, so a stall has no effect there).
    /// Does not allocate.
    pub fn take_stall(&mut self, seq: u64) -> Option<f64> {
        self.pending_faults.iter_mut().find_map(|slot| match *slot {
            Some(f) if f.kind == PlantFaultKind::Stall as u32 && f.at_tick <= seq => {
                *slot = None;
                Some(f.stall_ms)
            }
            _ => None,
        })
    }

    /// Current state.
    pub fn state(&self) -> &JointState {
        &self.state
    }

    /// Whether the brakes are engaged.
    pub fn braked(&self) -> bool {
        self.braked
    }

    /// Voltages rejected as non-finite so far.
    pub fn rejected_voltages(&self) -> u64 {
        self.rejected
    }

    /// Voltages ignored as stale or out of order so far.
    pub fn stale_voltages(&self) -> u64 {
        self.stale
    }

    /// Add a disturbance profile.
    pub fn add_disturbance(&mut self, entry: DisturbanceEntry) -> Result<(), DisturbanceError> {
        self.disturbances.push(entry)
    }

    /// Replace every disturbance profile.
    pub fn set_disturbances(&mut self, set: DisturbanceSet) {
        self.disturbances = set;
    }

    /// The disturbance profiles acting.
    pub fn disturbances(&self) -> &DisturbanceSet {
        &self.disturbances
    }

    /// Scale joint `joint`'s motor gain by `factor` from now on (a motor losing torque).
    pub fn set_motor_gain_factor(&mut self, joint: usize, factor: f64) {
        if joint < N_JOINTS && factor.is_finite() {
            self.gain_factor[joint] = factor;
        }
    }

    /// The plant's dynamics (e.g. to add a payload).
    pub fn dynamics_mut(&mut self) -> &mut PlantDynamics {
        &mut self.dynamics
    }

    /// Report the plant process's real-time knobs in every state.
    pub fn set_rt_granted(&mut self, bits: u32) {
        self.rt_granted = bits;
    }

    /// Take a voltage sample from the controller.
    pub fn receive_voltage(&mut self, v: &Voltage, received_ns: u64) -> VoltageVerdict {
        if v.flags & VOLTAGE_FLAG_WITHHELD != 0 {
            // No voltage in it: the controller withheld this tick's command.
            return VoltageVerdict::Withheld;
        }
        match self.newest_accepted {
            Some(s) if v.seq == s => return VoltageVerdict::Duplicate,
            Some(s) if v.seq < s => {
                self.stale += 1;
                return VoltageVerdict::Stale;
            }
            _ => {}
        }
        if !v.v.iter().all(|x| x.is_finite()) {
            self.rejected += 1;
            return VoltageVerdict::Rejected;
        }
        self.newest_accepted = Some(v.seq);
        if let Some(old) = self.pending {
            // Superseded before any step could use it: it arrived, too late.
            self.note_late(&old);
        }
        self.pending = Some(Pending {
            seq: v.seq,
            v: Vec6::from(v.v),
            received_ns,
        });
        VoltageVerdict::Accepted
    }

    /// Remember a voltage dropped as too late (the newest one wins).
    #[inline]
    fn note_late(&mut self, v: &Pending) {
        if self.late.is_none_or(|(s, _)| v.seq > s) {
            self.late = Some((v.seq, v.received_ns));
        }
    }

    /// Engage the brakes: V = 0 and every joint held where it is.
    pub fn engage_brakes(&mut self) {
        self.braked = true;
        self.v_held = Vec6::zeros();
        self.saturated = [false; N_JOINTS];
        self.state.qd = Vec6::zeros();
    }

    /// The integration failure that engaged the brakes, if any (latched).
    pub fn fault(&self) -> Option<PlantError> {
        self.fault
    }

    /// Handle tick `tick`: integrate up to it and return state `tick.seq`. `now_ns` stamps the
    /// sample (pass `|| 0` where time is not measured). If the integration fails the brakes are
    /// engaged, [`Plant::fault`] says why, and the state reports the last good one with
    /// `STATE_FLAG_FAULT`.
    pub fn on_tick(
        &mut self,
        tick: &Tick,
        t_tick_received_ns: u64,
        now_ns: impl Fn() -> u64,
    ) -> State {
        let start = now_ns();
        let k = tick.seq;
        let mode = tick.mode();
        if mode == Some(TickMode::SafeStop) && !self.braked {
            self.engage_brakes();
        }
        let mut flags = 0;
        let mut applied_seq = NO_SEQ;
        let mut t_voltage_received_ns = 0;
        match self.seq {
            // The first tick (normally the start-up hello): the initial state, no integration.
            None => {}
            Some(p) if k > p => {
                // The voltage computed from state p is the one to hold from p on, if it was at
                // the plant before this tick's release: the deadline, on the plant's own clock
                // (when it received the sample), never on a stamp the controller wrote. No
                // clock: no deadline.
                let on_time =
                    |v: &Pending| tick.t_release_ns == 0 || v.received_ns <= tick.t_release_ns;
                match self.pending {
                    Some(v) if v.seq == p && on_time(&v) => {
                        let (applied, saturated) = self.dynamics.saturate(&v.v);
                        self.v_held = applied;
                        self.saturated = saturated;
                        applied_seq = v.seq;
                        t_voltage_received_ns = v.received_ns;
                        self.pending = None;
                    }
                    Some(v) if v.seq <= p => {
                        // Late for its step: drop it, hold the last voltage.
                        self.note_late(&v);
                        self.pending = None;
                        flags |= STATE_FLAG_VOLTAGE_HELD;
                    }
                    _ => flags |= STATE_FLAG_VOLTAGE_HELD,
                }
                if self.braked {
                    self.v_held = Vec6::zeros();
                    self.saturated = [false; N_JOINTS];
                } else if let Err(e) = self.integrate(p, k) {
                    self.fault = Some(e);
                }
            }
            // A repeated or older tick: report the state held, do not integrate.
            Some(_) => {}
        }
        if self.seq.is_none_or(|p| k > p) {
            self.seq = Some(k);
        }
        if self.braked {
            flags |= STATE_FLAG_BRAKED;
        }
        if self.fault.is_some() {
            flags |= STATE_FLAG_FAULT;
        }
        let held_seq = self.seq.unwrap_or(k);
        let (late_voltage_seq, t_late_voltage_received_ns) =
            self.late.take().unwrap_or((NO_SEQ, 0));
        let t = held_seq as f64 * self.dt;
        let tau_motor = self.motor_torque();
        let saturated_mask =
            self.saturated
                .iter()
                .enumerate()
                .fold(0u32, |m, (i, s)| if *s { m | (1 << i) } else { m });
        State {
            seq: held_seq,
            applied_voltage_seq: applied_seq,
            t_voltage_received_ns,
            t_tick_received_ns,
            t_sent_ns: 0,
            compute_ns: now_ns().saturating_sub(start),
            late_voltage_seq,
            t_late_voltage_received_ns,
            rejected_voltages: self.rejected,
            stale_voltages: self.stale,
            poll_ns: 0,
            build_id: puma_messages::build_id(),
            flags,
            saturated_mask,
            rt_granted: self.rt_granted,
            commands_applied: self.commands_applied,
            q: self.state.q.into(),
            qd: self.state.qd.into(),
            v_applied: self.v_held.into(),
            tau_motor: tau_motor.into(),
            disturbance: self.disturbances.torque(t).into(),
        }
    }

    /// The motor torque `K V` of the held voltage, with any motor-gain fault.
    #[inline]
    fn motor_torque(&self) -> Vec6 {
        self.dynamics
            .model
            .actuators
            .gain
            .component_mul(&self.gain_factor)
            .component_mul(&self.v_held)
    }

    /// Integrate from tick `from` to tick `to` with the held voltage.
    fn integrate(&mut self, from: u64, to: u64) -> Result<(), PlantError> {
        for j in from..to {
            self.apply_due_faults(j);
            let tau = self.motor_torque();
            let t = j as f64 * self.dt;
            let next =
                self.dynamics
                    .rk4_step_torque(&self.state, &tau, &self.disturbances, t, self.dt);
            match next {
                Ok(s) if s.is_finite() => self.state = s,
                _ => {
                    self.engage_brakes();
                    return Err(PlantError::NonFinite { seq: to });
                }
            }
        }
        Ok(())
    }
}

/// The disturbance a scenario's `[plant] disturbance` names, as a profile for the whole run.
pub fn scenario_disturbance(scenario: &Scenario) -> Option<DisturbanceEntry> {
    use puma_model::disturbance::ProfileKind;
    let kind = match scenario.plant.disturbance {
        DisturbanceChoice::None => return None,
        DisturbanceChoice::Paper => ProfileKind::Paper,
        DisturbanceChoice::PaperLiteral => ProfileKind::PaperLiteral,
    };
    let scale = scenario.plant.disturbance_scale;
    (scale != 0.0).then(|| DisturbanceEntry {
        profile: kind as u32,
        amp: if scale == 1.0 { 0.0 } else { scale },
        ..DisturbanceEntry::paper_all_joints()
    })
}
