//! The topics of `run.mcap`, their schemas, and the JSON messages written on them.

use puma_messages::TickMode;
use puma_model::N_JOINTS;
use puma_record::timing::TimingRow;
use serde::Serialize;

/// Per-tick topics: one message per tick each.
pub const PER_TICK_TOPICS: [&str; 5] = [
    "/joint_states",
    "/joint_states/desired",
    "/control",
    "/tracking",
    "/plant/disturbance",
];
/// Per-tick topic of process runs only.
pub const TIMING_TOPIC: &str = "/timing";
/// Every sample the controller published, in order of arrival (what `replay` feeds back).
pub const VOLTAGE_TOPIC: &str = "/voltage";
/// The version of what a recording holds for `replay` and `resim` (`run` metadata
/// `replay_format`): `/voltage`, and `tick_mode`, `applied_voltage_seq` and `state_flags` in
/// `/control`.
pub const REPLAY_FORMAT: &str = "1";
/// Every `TF_DECIMATION`-th tick gets a `/tf` message (100 Hz at 1 ms).
pub const TF_DECIMATION: u64 = 10;

/// The schemas, by name: (name, JSON text).
pub const SCHEMAS: [(&str, &str); 8] = [
    (
        "foxglove.JointStates",
        include_str!("../schemas/foxglove/JointStates.json"),
    ),
    (
        "foxglove.FrameTransforms",
        include_str!("../schemas/foxglove/FrameTransforms.json"),
    ),
    ("foxglove.Log", include_str!("../schemas/foxglove/Log.json")),
    ("puma.Control", include_str!("../schemas/puma.Control.json")),
    (
        "puma.Tracking",
        include_str!("../schemas/puma.Tracking.json"),
    ),
    (
        "puma.Disturbance",
        include_str!("../schemas/puma.Disturbance.json"),
    ),
    ("puma.Timing", include_str!("../schemas/puma.Timing.json")),
    ("puma.Voltage", include_str!("../schemas/puma.Voltage.json")),
];

/// Topic -> schema name.
pub const TOPIC_SCHEMAS: [(&str, &str); 9] = [
    ("/joint_states", "foxglove.JointStates"),
    ("/joint_states/desired", "foxglove.JointStates"),
    ("/control", "puma.Control"),
    ("/tracking", "puma.Tracking"),
    ("/plant/disturbance", "puma.Disturbance"),
    ("/timing", "puma.Timing"),
    ("/voltage", "puma.Voltage"),
    ("/tf", "foxglove.FrameTransforms"),
    ("/log", "foxglove.Log"),
];

/// Joint names (as in the URDF).
pub const JOINT_NAMES: [&str; N_JOINTS] =
    ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"];

#[derive(Serialize, Clone, Copy)]
pub(crate) struct Time {
    pub(crate) sec: u64,
    pub(crate) nsec: u32,
}

impl Time {
    pub(crate) fn of_ns(ns: u64) -> Self {
        Time {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

#[derive(Serialize)]
pub(crate) struct JointMsg {
    pub(crate) name: &'static str,
    pub(crate) position: f64,
    pub(crate) velocity: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) acceleration: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) effort: Option<f64>,
}

#[derive(Serialize)]
pub(crate) struct JointStatesMsg {
    pub(crate) timestamp: Time,
    pub(crate) joints: [JointMsg; N_JOINTS],
}

/// A non-finite number is written as `null` (JSON has no NaN); the schema allows it for v_cmd.
pub(crate) fn finite_or_null(v: &[f64; N_JOINTS]) -> [Option<f64>; N_JOINTS] {
    v.map(|x| x.is_finite().then_some(x))
}

#[derive(Serialize)]
pub(crate) struct ControlMsg<'a> {
    pub(crate) timestamp: Time,
    pub(crate) seq: u64,
    pub(crate) controller: &'a str,
    pub(crate) voltage_received: bool,
    pub(crate) v_cmd: [Option<f64>; N_JOINTS],
    pub(crate) v_applied: [f64; N_JOINTS],
    pub(crate) saturated: [bool; N_JOINTS],
    pub(crate) sigma: [f64; N_JOINTS],
    pub(crate) u_eq: [f64; N_JOINTS],
    pub(crate) corrective: [f64; N_JOINTS],
    pub(crate) weight_norm: f64,
    pub(crate) tick_mode: &'static str,
    pub(crate) applied_voltage_seq: Option<u64>,
    pub(crate) state_flags: u32,
}

/// The name of a tick mode in `/control`.
pub fn tick_mode_name(mode: u32) -> &'static str {
    match TickMode::from_wire(mode) {
        Some(TickMode::Hello) => "hello",
        Some(TickMode::Run) => "run",
        Some(TickMode::SafeStop) => "safe-stop",
        Some(TickMode::Shutdown) => "shutdown",
        None => "unknown",
    }
}

#[derive(Serialize)]
pub(crate) struct VoltageMsg<'a> {
    pub(crate) timestamp: Time,
    pub(crate) seq: u64,
    pub(crate) controller: &'a str,
    pub(crate) withheld: bool,
    pub(crate) v: [Option<f64>; N_JOINTS],
    pub(crate) sigma: [Option<f64>; N_JOINTS],
    pub(crate) u_eq: [Option<f64>; N_JOINTS],
    pub(crate) corrective: [Option<f64>; N_JOINTS],
    pub(crate) weight_norm: f64,
    pub(crate) compute_us: f64,
}

#[derive(Serialize)]
pub(crate) struct TrackingMsg {
    pub(crate) timestamp: Time,
    pub(crate) seq: u64,
    pub(crate) e: [f64; N_JOINTS],
    pub(crate) ed: [f64; N_JOINTS],
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) x_d: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) x: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) distance_mm: Option<f64>,
}

#[derive(Serialize)]
pub(crate) struct DisturbanceMsg {
    pub(crate) timestamp: Time,
    pub(crate) seq: u64,
    pub(crate) d: [f64; N_JOINTS],
}

#[derive(Serialize)]
pub(crate) struct TimingMsg {
    pub(crate) timestamp: Time,
    pub(crate) seq: u64,
    #[serde(flatten)]
    pub(crate) row: TimingRow,
}

#[derive(Serialize)]
pub(crate) struct Vec3Msg {
    pub(crate) x: f64,
    pub(crate) y: f64,
    pub(crate) z: f64,
}

#[derive(Serialize)]
pub(crate) struct QuatMsg {
    pub(crate) x: f64,
    pub(crate) y: f64,
    pub(crate) z: f64,
    pub(crate) w: f64,
}

#[derive(Serialize)]
pub(crate) struct TransformMsg {
    pub(crate) timestamp: Time,
    pub(crate) parent_frame_id: &'static str,
    pub(crate) child_frame_id: &'static str,
    pub(crate) translation: Vec3Msg,
    pub(crate) rotation: QuatMsg,
}

#[derive(Serialize)]
pub(crate) struct TransformsMsg {
    pub(crate) transforms: Vec<TransformMsg>,
}

#[derive(Serialize)]
pub(crate) struct LogMsg<'a> {
    pub(crate) timestamp: Time,
    pub(crate) level: u8,
    pub(crate) message: &'a str,
    pub(crate) name: &'a str,
    pub(crate) file: &'a str,
    pub(crate) line: u32,
}
