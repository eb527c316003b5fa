//! # puma-messages
//!
//! The fixed-size samples the three processes exchange over iceoryx2 (zero-copy, `#[repr(C)]`,
//! self-contained: no pointers, no heap). Defined once, here, with a pinned `type_name`, so every
//! binary agrees on the layout.
//!
//! One tick `k` (simulated time `k * dt`):
//! 1. the supervisor publishes [`Tick`] `k` with the reference at `k * dt`;
//! 2. the plant integrates one step with [`Voltage`] `k - 1` held (zero-order hold) and publishes
//!    [`State`] `k`;
//! 3. the controller computes [`Voltage`] `k` from state `k` and reference `k`.
//!
//! Timestamps are `CLOCK_MONOTONIC` nanoseconds (shared by every process on the machine); `0`
//! means "not measured" (e.g. in the in-process runner). Modes and flags are integers, validated
//! on receipt.

use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use puma_model::trajectory::ReferenceSample;
use puma_model::{Vec3, Vec6, N_JOINTS};

mod build;
mod role;
mod rt_granted;

pub use build::{build_id, BUILD_ID, BUILD_ID_HEX, GIT_REVISION};
pub use role::Role;
pub use rt_granted::RtGranted;

/// `seq` value meaning "none" (e.g. no voltage applied yet).
pub const NO_SEQ: u64 = u64::MAX;

/// The step in whole nanoseconds.
#[inline]
pub fn dt_ns(dt_s: f64) -> u64 {
    (dt_s * 1e9).round() as u64
}

/// Simulated time of tick `k`, ns: `k` whole steps (the only time the physics sees).
#[inline]
pub fn sim_time_ns(k: u64, dt_s: f64) -> u64 {
    k * dt_ns(dt_s)
}

/// What a [`Tick`] asks of the plant and the controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum TickMode {
    /// Start-up handshake: answer with the initial state / a first voltage, do not integrate.
    Hello = 0,
    /// Normal tick: integrate, control.
    Run = 1,
    /// Safe stop: the plant sets V = 0 and engages the brakes; the controller sends nothing.
    SafeStop = 2,
    /// End of the run: exit cleanly.
    Shutdown = 3,
}

impl TickMode {
    /// Decode a wire value; `None` for anything unknown.
    pub fn from_wire(v: u32) -> Option<Self> {
        match v {
            0 => Some(TickMode::Hello),
            1 => Some(TickMode::Run),
            2 => Some(TickMode::SafeStop),
            3 => Some(TickMode::Shutdown),
            _ => None,
        }
    }
}

/// [`Tick::flags`] bit: the reference is Cartesian and `x_d` is valid.
pub const TICK_FLAG_CARTESIAN: u32 = 1;
/// [`Tick::flags`] bit: lock-step mode; the controller and the plant also wake the supervisor.
pub const TICK_FLAG_LOCKSTEP: u32 = 2;

/// Supervisor -> plant, controller: release of tick `seq` with the reference at `seq * dt`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("puma::Tick")]
#[repr(C)]
pub struct Tick {
    /// Tick number `k` (0 is the first tick of the run).
    pub seq: u64,
    /// [`TickMode`] as `u32`.
    pub mode: u32,
    /// Bit set of `TICK_FLAG_*`.
    pub flags: u32,
    /// Scheduled release time of this tick, CLOCK_MONOTONIC ns (0 when there is no clock).
    pub t_release_ns: u64,
    /// When the supervisor published this sample, CLOCK_MONOTONIC ns.
    pub t_sent_ns: u64,
    /// Simulated time `k * dt`, ns.
    pub sim_time_ns: u64,
    /// Desired joint positions q_d, rad.
    pub q_d: [f64; N_JOINTS],
    /// Desired joint velocities qd_d, rad/s.
    pub qd_d: [f64; N_JOINTS],
    /// Desired joint accelerations qdd_d, rad/s^2.
    pub qdd_d: [f64; N_JOINTS],
    /// Desired wrist centre in the base frame, m (valid with `TICK_FLAG_CARTESIAN`).
    pub x_d: [f64; 3],
}

impl Tick {
    /// A tick carrying `reference`.
    pub fn new(seq: u64, mode: TickMode, sim_time_ns: u64, reference: &ReferenceSample) -> Self {
        let (flags, x_d) = match reference.cartesian {
            Some(x) => (TICK_FLAG_CARTESIAN, [x.x, x.y, x.z]),
            None => (0, [0.0; 3]),
        };
        Tick {
            seq,
            mode: mode as u32,
            flags,
            t_release_ns: 0,
            t_sent_ns: 0,
            sim_time_ns,
            q_d: reference.q.into(),
            qd_d: reference.qd.into(),
            qdd_d: reference.qdd.into(),
            x_d,
        }
    }

    /// The reference this tick carries.
    pub fn reference(&self) -> ReferenceSample {
        ReferenceSample {
            q: Vec6::from(self.q_d),
            qd: Vec6::from(self.qd_d),
            qdd: Vec6::from(self.qdd_d),
            cartesian: (self.flags & TICK_FLAG_CARTESIAN != 0).then(|| Vec3::from(self.x_d)),
        }
    }

    /// The decoded mode, `None` if the wire value is unknown.
    pub fn mode(&self) -> Option<TickMode> {
        TickMode::from_wire(self.mode)
    }
}

/// [`State::flags`] bit: the brakes are engaged (safe stop).
pub const STATE_FLAG_BRAKED: u32 = 1;
/// [`State::flags`] bit: the voltage for this step was missing or rejected and the last one was
/// held.
pub const STATE_FLAG_VOLTAGE_HELD: u32 = 2;
/// [`State::flags`] bit: the integration failed (non-finite result); the state is the last good
/// one and the brakes are engaged.
pub const STATE_FLAG_FAULT: u32 = 4;

/// Plant -> controller, supervisor: the joint state at the end of tick `seq`'s step.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("puma::State")]
#[repr(C)]
pub struct State {
    /// Tick number `k`: this is the state at simulated time `k * dt`.
    pub seq: u64,
    /// `seq` of the voltage applied over the step that produced this state, [`NO_SEQ`] if none
    /// (tick 0, or nothing received yet).
    pub applied_voltage_seq: u64,
    /// When the plant received that voltage, CLOCK_MONOTONIC ns (for the loop latency).
    pub t_voltage_received_ns: u64,
    /// When the plant received tick `seq`, CLOCK_MONOTONIC ns.
    pub t_tick_received_ns: u64,
    /// When this sample was published, CLOCK_MONOTONIC ns.
    pub t_sent_ns: u64,
    /// Time the plant spent integrating the step, ns.
    pub compute_ns: u64,
    /// `seq` of the newest voltage the plant received too late for its step and dropped since
    /// the previous state, [`NO_SEQ`] if none (the loop latency counts it at its real lateness).
    pub late_voltage_seq: u64,
    /// When the plant received that late voltage, CLOCK_MONOTONIC ns (0: none).
    pub t_late_voltage_received_ns: u64,
    /// Voltages rejected so far because they were not finite.
    pub rejected_voltages: u64,
    /// Voltages ignored so far because they were stale or out of order.
    pub stale_voltages: u64,
    /// Time the plant process has spent polling for its inputs so far (`timed-poll`), ns.
    pub poll_ns: u64,
    /// The build the plant binary is of ([`BUILD_ID`]): the supervisor refuses a plant of
    /// another build at the start-up hello.
    pub build_id: u64,
    /// Bit set of `STATE_FLAG_*`.
    pub flags: u32,
    /// Bit `i` set: joint `i`'s applied voltage was clipped at the limit.
    pub saturated_mask: u32,
    /// The plant's real-time knobs, [`RtGranted::to_bits`].
    pub rt_granted: u32,
    /// Disturbance and plant-fault commands applied so far (the supervisor's start-up waits
    /// for this acknowledgement).
    pub commands_applied: u32,
    /// Joint positions q, rad.
    pub q: [f64; N_JOINTS],
    /// Joint velocities qd, rad/s.
    pub qd: [f64; N_JOINTS],
    /// Voltage applied over the step (after saturation), V.
    pub v_applied: [f64; N_JOINTS],
    /// Motor torque `K V` applied over the step (joint side), N m.
    pub tau_motor: [f64; N_JOINTS],
    /// Disturbance torque `d` at the start of the step, N m.
    pub disturbance: [f64; N_JOINTS],
}

impl State {
    /// A state of zeros for tick `seq` (no voltage applied yet).
    pub fn zeroed(seq: u64) -> Self {
        State {
            seq,
            applied_voltage_seq: NO_SEQ,
            t_voltage_received_ns: 0,
            t_tick_received_ns: 0,
            t_sent_ns: 0,
            compute_ns: 0,
            late_voltage_seq: NO_SEQ,
            t_late_voltage_received_ns: 0,
            rejected_voltages: 0,
            stale_voltages: 0,
            poll_ns: 0,
            build_id: build_id(),
            flags: 0,
            saturated_mask: 0,
            rt_granted: 0,
            commands_applied: 0,
            q: [0.0; N_JOINTS],
            qd: [0.0; N_JOINTS],
            v_applied: [0.0; N_JOINTS],
            tau_motor: [0.0; N_JOINTS],
            disturbance: [0.0; N_JOINTS],
        }
    }
}

/// Which control law produced a [`Voltage`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum ControllerKind {
    /// Adaptive neuro-sliding-mode control (eq. 5-14).
    Ansmc = 0,
    /// Classical sliding-mode control (eq. 30).
    Smc = 1,
    /// A proportional-derivative law on the joint errors (a reference for external
    /// controllers: `python/examples/pd.py` is the same law in Python).
    Pd = 2,
    /// A controller process that is not this project's (`--controller-cmd`, e.g. Python).
    External = 3,
}

impl ControllerKind {
    /// Decode a wire value.
    pub fn from_wire(v: u32) -> Option<Self> {
        match v {
            0 => Some(ControllerKind::Ansmc),
            1 => Some(ControllerKind::Smc),
            2 => Some(ControllerKind::Pd),
            3 => Some(ControllerKind::External),
            _ => None,
        }
    }

    /// The name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Ansmc => "ansmc",
            ControllerKind::Smc => "smc",
            ControllerKind::Pd => "pd",
            ControllerKind::External => "external",
        }
    }

    /// How titles, legends and tables name it: `ANSMC`, `SMC`, `PD`, `external`.
    pub fn label(self) -> &'static str {
        match self {
            ControllerKind::Ansmc => "ANSMC",
            ControllerKind::Smc => "SMC",
            ControllerKind::Pd => "PD",
            ControllerKind::External => "external",
        }
    }

    /// Every kind, in wire order.
    pub const ALL: [ControllerKind; 4] = [
        ControllerKind::Ansmc,
        ControllerKind::Smc,
        ControllerKind::Pd,
        ControllerKind::External,
    ];

    /// The kind named `name` ([`ControllerKind::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }
}

/// [`Voltage::flags`] bit: this tick's command was withheld (a `voltage-drop` fault). The
/// sample carries no voltage: the plant ignores it (it holds the last one), and in lock-step it
/// tells the supervisor the controller is done with the tick.
pub const VOLTAGE_FLAG_WITHHELD: u32 = 1;

/// Controller -> plant, supervisor: the voltage command of tick `seq`, with the controller's
/// internals for logging.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("puma::Voltage")]
#[repr(C)]
pub struct Voltage {
    /// Tick number `k` this command answers (computed from state `k` and reference `k`).
    pub seq: u64,
    /// When the controller received state `seq`, CLOCK_MONOTONIC ns.
    pub t_state_received_ns: u64,
    /// When this sample was published, CLOCK_MONOTONIC ns.
    pub t_sent_ns: u64,
    /// Time the control law took, ns.
    pub compute_ns: u64,
    /// Time the controller process has spent polling for its inputs so far (`timed-poll`), ns.
    pub poll_ns: u64,
    /// The build the controller binary is of ([`BUILD_ID`]; 0 from a controller that is no
    /// build of this workspace, e.g. one in Python): the supervisor refuses a built-in
    /// controller of another build at the start-up hello.
    pub build_id: u64,
    /// [`ControllerKind`] as `u32`.
    pub controller: u32,
    /// The controller's real-time knobs, [`RtGranted::to_bits`].
    pub rt_granted: u32,
    /// Controller-fault commands received so far (the supervisor's start-up waits for it).
    pub faults_applied: u32,
    /// Bit set of `VOLTAGE_FLAG_*`.
    pub flags: u32,
    /// Commanded voltage, V (before the plant's saturation).
    pub v: [f64; N_JOINTS],
    /// Sliding surface sigma = ed + Lambda e, rad/s.
    pub sigma: [f64; N_JOINTS],
    /// Equivalent-control part of the command, V (ANSMC: the ADALINE estimate; SMC: the
    /// model-based u_eq).
    pub u_eq: [f64; N_JOINTS],
    /// Corrective part of the command, V (ANSMC: (GB)^-1 D sigma; SMC: K' sign(sigma)).
    pub corrective: [f64; N_JOINTS],
    /// Frobenius norm of the ADALINE weights [W w0] (0 for the SMC).
    pub weight_norm: f64,
}

impl Voltage {
    /// The control law that produced it.
    pub fn controller_kind(&self) -> ControllerKind {
        ControllerKind::from_wire(self.controller).unwrap_or(ControllerKind::Ansmc)
    }

    /// Whether it carries a voltage (not the marker of a withheld command).
    pub fn carries_voltage(&self) -> bool {
        self.flags & VOLTAGE_FLAG_WITHHELD == 0
    }

    /// A command of zeros for tick `seq`.
    pub fn zeroed(seq: u64, controller: ControllerKind) -> Self {
        Voltage {
            seq,
            t_state_received_ns: 0,
            t_sent_ns: 0,
            compute_ns: 0,
            poll_ns: 0,
            build_id: build_id(),
            controller: controller as u32,
            rt_granted: 0,
            faults_applied: 0,
            flags: 0,
            v: [0.0; N_JOINTS],
            sigma: [0.0; N_JOINTS],
            u_eq: [0.0; N_JOINTS],
            corrective: [0.0; N_JOINTS],
            weight_norm: 0.0,
        }
    }
}

/// What a [`DisturbanceCommand`] does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum DisturbanceOp {
    /// Add `entry` to the profiles acting on the plant.
    Add = 0,
    /// Remove every profile.
    Clear = 1,
}

impl DisturbanceOp {
    /// Decode a wire value.
    pub fn from_wire(v: u32) -> Option<Self> {
        match v {
            0 => Some(DisturbanceOp::Add),
            1 => Some(DisturbanceOp::Clear),
            _ => None,
        }
    }
}

/// Supervisor -> plant: change the disturbance torques acting on the plant, at run time.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("puma::DisturbanceCommand")]
#[repr(C)]
pub struct DisturbanceCommand {
    /// Command number (1, 2, ...): the plant applies each once, in order.
    pub seq: u64,
    /// [`DisturbanceOp`] as `u32`.
    pub op: u32,
    /// Reserved, 0.
    pub reserved: u32,
    /// When the supervisor published it, CLOCK_MONOTONIC ns.
    pub t_sent_ns: u64,
    /// The profile (for `Add`).
    pub entry: WireDisturbance,
}

/// A [`DisturbanceEntry`](puma_model::disturbance::DisturbanceEntry) on the wire. The model
/// keeps its type free of IPC; the orphan rule lets only this crate's own type implement
/// iceoryx2's `ZeroCopySend`, so the runtime wraps it, unchanged in layout.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(transparent)]
pub struct WireDisturbance(pub puma_model::disturbance::DisturbanceEntry);

// SAFETY: `DisturbanceEntry` is `#[repr(C)]` with only `u32`, `f64` and `u64` fields (no
// pointers, no heap, no padding-dependent invariants), and `WireDisturbance` is
// `#[repr(transparent)]` over it, so every process maps the same bytes to the same value.
unsafe impl ZeroCopySend for WireDisturbance {
    unsafe fn type_name() -> &'static str {
        "puma::DisturbanceEntry"
    }
}

impl From<puma_model::disturbance::DisturbanceEntry> for WireDisturbance {
    fn from(e: puma_model::disturbance::DisturbanceEntry) -> Self {
        WireDisturbance(e)
    }
}

impl From<WireDisturbance> for puma_model::disturbance::DisturbanceEntry {
    fn from(w: WireDisturbance) -> Self {
        w.0
    }
}

/// What a [`PlantFault`] changes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum PlantFaultKind {
    /// A payload on link 6: `mass` kg at `com_z` m along the flange axis, `inertia` kg m^2.
    Payload = 0,
    /// Joint `joint`'s motor keeps `factor` of its gain.
    MotorGain = 1,
    /// The plant process stops answering for `stall_ms` ms when tick `at_tick` comes (a stack
    /// fault, not a change of the physics: the in-process plant ignores it).
    Stall = 2,
}

impl PlantFaultKind {
    /// Decode a wire value.
    pub fn from_wire(v: u32) -> Option<Self> {
        match v {
            0 => Some(Self::Payload),
            1 => Some(Self::MotorGain),
            2 => Some(Self::Stall),
            _ => None,
        }
    }
}

/// Supervisor -> plant: a change of the plant's parameters from tick `at_tick` on (plant only;
/// the controller keeps its nominal model), or a stall of the plant process at `at_tick`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("puma::PlantFault")]
#[repr(C)]
pub struct PlantFault {
    /// Command number (1, 2, ...), shared with the disturbance commands' numbering.
    pub seq: u64,
    /// [`PlantFaultKind`] as `u32`.
    pub kind: u32,
    /// Joint index 0..6 (motor gain).
    pub joint: u32,
    /// First step it applies to (the step that starts at this tick).
    pub at_tick: u64,
    /// Payload mass, kg.
    pub mass: f64,
    /// Payload centre of mass along link 6's z axis, m.
    pub com_z: f64,
    /// Payload inertia about its centre of mass, each axis, kg m^2.
    pub inertia: f64,
    /// Remaining share of the motor gain.
    pub factor: f64,
    /// How long the plant does not answer, ms (stall; 0 otherwise).
    pub stall_ms: f64,
}

/// What a [`ControllerFault`] makes the controller do (stack faults driven by the supervisor).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum ControllerFaultKind {
    /// Stall (busy, not answering) for `value` ms when tick `start_tick` arrives.
    Stall = 0,
    /// Send each voltage `value` ticks late (as a command for its own tick) in
    /// `[start_tick, end_tick)`.
    Delay = 1,
    /// Drop a share `value` (0..1) of the voltages in `[start_tick, end_tick)`, seeded.
    Drop = 2,
    /// Replace the voltage of tick `start_tick` by `value` V on every joint (NaN, inf, ...).
    Corrupt = 3,
    /// A remote controller's link (`--controller-remote`) delays each voltage by `value` ms in
    /// `[start_tick, end_tick)`: applied by the plant side's bridge, never by a controller.
    LinkDelay = 4,
    /// A remote controller's link loses a share `value` (0..1) of the voltages in
    /// `[start_tick, end_tick)`, seeded: applied by the plant side's bridge.
    LinkDrop = 5,
}

impl ControllerFaultKind {
    /// Decode a wire value.
    pub fn from_wire(v: u32) -> Option<Self> {
        match v {
            0 => Some(Self::Stall),
            1 => Some(Self::Delay),
            2 => Some(Self::Drop),
            3 => Some(Self::Corrupt),
            4 => Some(Self::LinkDelay),
            5 => Some(Self::LinkDrop),
            _ => None,
        }
    }
}

/// Supervisor -> controller: a stack fault to apply to the controller's output path.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("puma::ControllerFault")]
#[repr(C)]
pub struct ControllerFault {
    /// Command number (1, 2, ...).
    pub seq: u64,
    /// [`ControllerFaultKind`] as `u32`.
    pub kind: u32,
    /// Reserved, 0.
    pub reserved: u32,
    /// First tick affected.
    pub start_tick: u64,
    /// First tick no longer affected.
    pub end_tick: u64,
    /// The fault's parameter (ms, ticks, share or volts, see the kind).
    pub value: f64,
    /// Seed (drop).
    pub seed: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_are_pinned() {
        // The names are a contract between binaries built separately.
        unsafe {
            assert_eq!(<Tick as ZeroCopySend>::type_name(), "puma::Tick");
            assert_eq!(<State as ZeroCopySend>::type_name(), "puma::State");
            assert_eq!(<Voltage as ZeroCopySend>::type_name(), "puma::Voltage");
        }
    }

    #[test]
    fn layouts_have_no_implicit_padding() {
        // repr(C) with 8-byte fields first and u32 pairs: the sizes are the sums of the fields.
        assert_eq!(
            core::mem::size_of::<Tick>(),
            8 + 4 + 4 + 3 * 8 + 3 * 48 + 24
        );
        assert_eq!(core::mem::size_of::<State>(), 12 * 8 + 4 * 4 + 5 * 48);
        assert_eq!(core::mem::size_of::<PlantFault>(), 8 + 4 + 4 + 8 + 5 * 8);
        assert_eq!(core::mem::size_of::<Voltage>(), 6 * 8 + 4 * 4 + 4 * 48 + 8);
    }

    #[test]
    fn tick_round_trips_the_reference() {
        let r = ReferenceSample {
            q: Vec6::repeat(1.0),
            qd: Vec6::repeat(2.0),
            qdd: Vec6::repeat(3.0),
            cartesian: Some(Vec3::new(0.1, 0.2, 0.3)),
        };
        let t = Tick::new(7, TickMode::Run, 7_000_000, &r);
        assert_eq!(t.reference(), r);
        assert_eq!(t.mode(), Some(TickMode::Run));
        assert_eq!(TickMode::from_wire(17), None);
    }
}
