//! The messages of a recording as the reader takes them back ([`parse`]), and what each puts
//! into its tick's parts (the plant's [`State`], the supervisor's [`Tick`], the [`Voltage`]).

use super::ReadError;
use puma_messages::{ControllerKind, State, Tick, TickMode, Voltage, TICK_FLAG_CARTESIAN};
use puma_model::N_JOINTS;
use serde::Deserialize;
use std::path::Path;

#[derive(Deserialize)]
struct JointIn {
    position: f64,
    velocity: f64,
    #[serde(default)]
    acceleration: Option<f64>,
    #[serde(default)]
    effort: Option<f64>,
}

/// A `/joint_states` or `/joint_states/desired` message.
#[derive(Deserialize)]
pub(super) struct JointStatesIn {
    joints: Vec<JointIn>,
}

impl JointStatesIn {
    /// `/joint_states`: the plant's joints (position, velocity, motor torque).
    pub(super) fn measured_into(&self, state: &mut State) {
        for (i, x) in self.joints.iter().take(N_JOINTS).enumerate() {
            state.q[i] = x.position;
            state.qd[i] = x.velocity;
            state.tau_motor[i] = x.effort.unwrap_or(0.0);
        }
    }

    /// `/joint_states/desired`: the reference (position, velocity, acceleration).
    pub(super) fn desired_into(&self, tick: &mut Tick) {
        for (i, x) in self.joints.iter().take(N_JOINTS).enumerate() {
            tick.q_d[i] = x.position;
            tick.qd_d[i] = x.velocity;
            tick.qdd_d[i] = x.acceleration.unwrap_or(0.0);
        }
    }
}

/// A `/control` message.
#[derive(Deserialize)]
pub(super) struct ControlIn {
    controller: String,
    voltage_received: bool,
    v_cmd: [Option<f64>; N_JOINTS],
    v_applied: [f64; N_JOINTS],
    saturated: [bool; N_JOINTS],
    sigma: [f64; N_JOINTS],
    u_eq: [f64; N_JOINTS],
    corrective: [f64; N_JOINTS],
    weight_norm: f64,
    /// Recordings with replay data (`replay_format` 1 and later).
    #[serde(default)]
    tick_mode: Option<String>,
    #[serde(default)]
    applied_voltage_seq: Option<u64>,
    #[serde(default)]
    state_flags: Option<u32>,
}

impl ControlIn {
    /// Tick `seq`'s applied voltage, saturation and flags into `state`, its mode into `tick`;
    /// returns the voltage the supervisor received for it, if it received one.
    pub(super) fn apply(&self, seq: u64, state: &mut State, tick: &mut Tick) -> Option<Voltage> {
        state.v_applied = self.v_applied;
        state.saturated_mask =
            self.saturated
                .iter()
                .enumerate()
                .fold(0, |a, (i, s)| if *s { a | (1 << i) } else { a });
        let voltage = self.voltage_received.then(|| {
            let kind = controller_kind(&self.controller);
            let mut v = Voltage::zeroed(seq, kind);
            v.v = self.v_cmd.map(|x| x.unwrap_or(f64::NAN));
            v.sigma = self.sigma;
            v.u_eq = self.u_eq;
            v.corrective = self.corrective;
            v.weight_norm = self.weight_norm;
            v
        });
        if let Some(mode) = self.tick_mode.as_deref() {
            tick.mode = match mode {
                "hello" => TickMode::Hello,
                "safe-stop" => TickMode::SafeStop,
                "shutdown" => TickMode::Shutdown,
                _ => TickMode::Run,
            } as u32;
        }
        state.applied_voltage_seq = self.applied_voltage_seq.unwrap_or(puma_messages::NO_SEQ);
        state.flags = self.state_flags.unwrap_or(0);
        voltage
    }
}

/// A `/voltage` message.
#[derive(Deserialize)]
pub(super) struct VoltageIn {
    seq: u64,
    controller: String,
    withheld: bool,
    v: [Option<f64>; N_JOINTS],
    sigma: [Option<f64>; N_JOINTS],
    u_eq: [Option<f64>; N_JOINTS],
    corrective: [Option<f64>; N_JOINTS],
    weight_norm: f64,
    compute_us: f64,
}

/// The kind a recording names (recordings older than the names' list were ANSMC or SMC).
pub(super) fn controller_kind(name: &str) -> ControllerKind {
    ControllerKind::from_name(name).unwrap_or(ControllerKind::Ansmc)
}

impl VoltageIn {
    pub(super) fn voltage(&self) -> Voltage {
        let nan = |a: &[Option<f64>; N_JOINTS]| a.map(|x| x.unwrap_or(f64::NAN));
        let mut v = Voltage::zeroed(self.seq, controller_kind(&self.controller));
        if self.withheld {
            v.flags = puma_messages::VOLTAGE_FLAG_WITHHELD;
        }
        v.v = nan(&self.v);
        v.sigma = nan(&self.sigma);
        v.u_eq = nan(&self.u_eq);
        v.corrective = nan(&self.corrective);
        v.weight_norm = self.weight_norm;
        v.compute_ns = (self.compute_us * 1000.0).round() as u64;
        v
    }
}

/// A `/tracking` message.
#[derive(Deserialize)]
pub(super) struct TrackingIn {
    #[serde(default)]
    x_d: Option<[f64; 3]>,
}

impl TrackingIn {
    /// The Cartesian reference into `tick`, if the run had one.
    pub(super) fn apply(&self, tick: &mut Tick) {
        if let Some(x) = self.x_d {
            tick.x_d = x;
            tick.flags |= TICK_FLAG_CARTESIAN;
        }
    }
}

/// A `/plant/disturbance` message.
#[derive(Deserialize)]
pub(super) struct DisturbanceIn {
    pub(super) d: [f64; N_JOINTS],
}

/// A `/log` message.
#[derive(Deserialize)]
pub(super) struct LogIn {
    pub(super) level: u8,
    pub(super) message: String,
}

/// A message of a file: its topic, log time (ns) and JSON payload.
#[derive(Clone, Copy)]
pub(super) struct Message<'a> {
    pub(super) topic: &'a str,
    pub(super) log_time: u64,
    pub(super) data: &'a [u8],
}

/// A message's JSON as `T` (an error names its topic and log time).
pub(super) fn parse<'a, T: Deserialize<'a>>(path: &Path, m: Message<'a>) -> Result<T, ReadError> {
    serde_json::from_slice(m.data).map_err(|e| ReadError::NotARun {
        path: path.to_path_buf(),
        detail: format!(
            "a {} message at log time {} ns does not have the expected fields: {e}",
            m.topic, m.log_time
        ),
    })
}
