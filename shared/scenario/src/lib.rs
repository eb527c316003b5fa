//! # puma-scenario
//!
//! Scenario files (TOML): the reference, duration and step, plant options, controller and gains
//! of one run. Every process of a run reads the same file. Also the fault grammar of
//! `--inject` and `[[fault]]` ([`faults`]) and the built-in scenarios ([`builtin`]).
//!
//! No IPC: anything that only reads a scenario links this crate, `puma-model` and
//! `puma-messages`.
//!
//! Unknown keys, wrong types and out-of-range values are errors that name the file and the key
//! ([`ScenarioError`]); nothing falls back silently to a default.

pub mod builtin;
pub mod faults;

/// Bad input from the command line or a file that is not a scenario file (a flag, an address,
/// an output folder): the supervisor exits with status 2, as for a [`ScenarioError`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

use faults::FaultSpec;
use puma_messages::ControllerKind;
use puma_model::integrator::{JointState, PlantDynamics};
use puma_model::kinematics::{IkBranch, Sign};
use puma_model::model::Puma560;
use puma_model::params::{MotorParams, PUMA560_MOTORS, V_MAX};
use puma_model::trajectory::{Butterfly, JointElliptic, Reference};
use puma_model::{Vec6, N_JOINTS};
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// A scenario file could not be used. Names the file, the key and what is accepted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("scenario {}: {key}: {message}", file.display())]
pub struct ScenarioError {
    /// The file.
    pub file: PathBuf,
    /// The key (dotted path), or `-` for the file as a whole.
    pub key: String,
    /// What is wrong and what is accepted.
    pub message: String,
}

/// A per-joint gain: one number for every joint, or an array of six.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct JointGains(pub [f64; N_JOINTS]);

impl JointGains {
    /// The same value on every joint.
    pub const fn uniform(v: f64) -> Self {
        JointGains([v; N_JOINTS])
    }

    /// As a vector.
    pub fn vector(&self) -> Vec6 {
        Vec6::from(self.0)
    }
}

impl<'de> Deserialize<'de> for JointGains {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = JointGains;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number or an array of 6 numbers")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<JointGains, E> {
                Ok(JointGains::uniform(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<JointGains, E> {
                Ok(JointGains::uniform(v as f64))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<JointGains, E> {
                Ok(JointGains::uniform(v as f64))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<JointGains, A::Error> {
                let mut out = [0.0; N_JOINTS];
                for (i, slot) in out.iter_mut().enumerate() {
                    *slot = seq
                        .next_element::<f64>()?
                        .ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                if seq.next_element::<de::IgnoredAny>()?.is_some() {
                    return Err(de::Error::invalid_length(N_JOINTS + 1, &self));
                }
                Ok(JointGains(out))
            }
        }
        d.deserialize_any(V)
    }
}

/// The reference trajectory of a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum ReferenceSpec {
    /// Joint-space elliptic point-to-point motion (eq. 31).
    JointElliptic(#[serde(with = "elliptic_spec")] JointElliptic),
    /// Cartesian butterfly (eq. 32).
    Butterfly(#[serde(with = "butterfly_spec")] Butterfly),
}

/// Field-by-field defaults for the joint-elliptic reference (docs/paper.md values).
mod elliptic_spec {
    use super::*;
    #[derive(Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Spec {
        #[serde(default = "d_q0")]
        q0: [f64; N_JOINTS],
        #[serde(default = "d_qf")]
        qf: [f64; N_JOINTS],
        #[serde(default = "d_alpha")]
        alpha: f64,
        #[serde(default = "d_t0")]
        t0_s: f64,
        #[serde(default = "d_period")]
        period_s: f64,
    }
    fn d_q0() -> [f64; N_JOINTS] {
        JointElliptic::default().q0
    }
    fn d_qf() -> [f64; N_JOINTS] {
        JointElliptic::default().qf
    }
    fn d_alpha() -> f64 {
        JointElliptic::default().alpha
    }
    fn d_t0() -> f64 {
        JointElliptic::default().t0_s
    }
    fn d_period() -> f64 {
        JointElliptic::default().period_s
    }
    pub fn serialize<S: serde::Serializer>(v: &JointElliptic, s: S) -> Result<S::Ok, S::Error> {
        Spec {
            q0: v.q0,
            qf: v.qf,
            alpha: v.alpha,
            t0_s: v.t0_s,
            period_s: v.period_s,
        }
        .serialize(s)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<JointElliptic, D::Error> {
        let s = Spec::deserialize(d)?;
        Ok(JointElliptic {
            q0: s.q0,
            qf: s.qf,
            alpha: s.alpha,
            t0_s: s.t0_s,
            period_s: s.period_s,
        })
    }
}

/// Field-by-field defaults for the butterfly reference (eq. 32 and docs/paper.md values).
mod butterfly_spec {
    use super::*;
    #[derive(Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Spec {
        #[serde(default = "d_scale")]
        scale_m: f64,
        #[serde(default = "d_cx")]
        centre_x_m: f64,
        #[serde(default = "d_cy")]
        centre_y_m: f64,
        #[serde(default = "d_z")]
        z_above_shoulder_m: f64,
        #[serde(default = "d_rate")]
        rate_rad_per_s: f64,
        #[serde(default = "d_sign")]
        reach: Sign,
        #[serde(default = "d_sign")]
        elbow: Sign,
    }
    fn d_scale() -> f64 {
        Butterfly::default().scale_m
    }
    fn d_cx() -> f64 {
        Butterfly::default().centre_x_m
    }
    fn d_cy() -> f64 {
        Butterfly::default().centre_y_m
    }
    fn d_z() -> f64 {
        Butterfly::default().z_above_shoulder_m
    }
    fn d_rate() -> f64 {
        Butterfly::default().rate_rad_per_s
    }
    fn d_sign() -> Sign {
        Sign::Plus
    }
    pub fn serialize<S: serde::Serializer>(v: &Butterfly, s: S) -> Result<S::Ok, S::Error> {
        Spec {
            scale_m: v.scale_m,
            centre_x_m: v.centre_x_m,
            centre_y_m: v.centre_y_m,
            z_above_shoulder_m: v.z_above_shoulder_m,
            rate_rad_per_s: v.rate_rad_per_s,
            reach: v.branch.reach,
            elbow: v.branch.elbow,
        }
        .serialize(s)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Butterfly, D::Error> {
        let s = Spec::deserialize(d)?;
        Ok(Butterfly {
            scale_m: s.scale_m,
            centre_x_m: s.centre_x_m,
            centre_y_m: s.centre_y_m,
            z_above_shoulder_m: s.z_above_shoulder_m,
            rate_rad_per_s: s.rate_rad_per_s,
            branch: IkBranch {
                reach: s.reach,
                elbow: s.elbow,
            },
        })
    }
}

impl ReferenceSpec {
    /// The trajectory.
    pub fn reference(&self) -> Reference {
        match self {
            ReferenceSpec::JointElliptic(j) => Reference::JointElliptic(*j),
            ReferenceSpec::Butterfly(b) => Reference::Butterfly(*b),
        }
    }
}

/// The disturbance the plant applies for the whole run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DisturbanceChoice {
    /// None.
    #[default]
    None,
    /// Eq. 29 on every joint, as docs/paper.md reads it.
    Paper,
    /// Eq. 29 on every joint, as printed (constant second and third terms).
    PaperLiteral,
}

/// Plant options.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSpec {
    /// Relative error of M: the plant uses `(1 + delta_m) M_hat`.
    #[serde(default)]
    pub delta_m: f64,
    /// Relative error of h: the plant uses `(1 + delta_h) h_hat`.
    #[serde(default)]
    pub delta_h: f64,
    /// Amplifier limit, V.
    #[serde(default = "default_v_max")]
    pub v_max: f64,
    /// Disturbance torque.
    #[serde(default)]
    pub disturbance: DisturbanceChoice,
    /// Scale of the `paper` and `paper-literal` disturbance (eq. 29), 0..=10 (0: none; 1: the
    /// paper's).
    #[serde(default = "default_disturbance_scale")]
    pub disturbance_scale: f64,
    /// Initial joint positions, rad (default: the reference at t = 0, at rest).
    #[serde(default)]
    pub initial_q: Option<[f64; N_JOINTS]>,
}

fn default_v_max() -> f64 {
    V_MAX
}

fn default_disturbance_scale() -> f64 {
    1.0
}

impl Default for PlantSpec {
    fn default() -> Self {
        PlantSpec {
            delta_m: 0.0,
            delta_h: 0.0,
            v_max: V_MAX,
            disturbance: DisturbanceChoice::None,
            disturbance_scale: 1.0,
            initial_q: None,
        }
    }
}

/// Motor constants (low-confidence values, see `params`): they change the model both the plant
/// and the controller use.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// Torque constants, N m/A.
    #[serde(default)]
    pub km: Option<[f64; N_JOINTS]>,
    /// Back-EMF constants, V s/rad.
    #[serde(default)]
    pub ke: Option<[f64; N_JOINTS]>,
    /// Armature resistances, ohm.
    #[serde(default)]
    pub ra: Option<[f64; N_JOINTS]>,
}

impl ModelSpec {
    /// The motor constants, defaults where not given.
    pub fn motors(&self) -> MotorParams {
        MotorParams {
            km: self.km.unwrap_or(PUMA560_MOTORS.km),
            ke: self.ke.unwrap_or(PUMA560_MOTORS.ke),
            ra: self.ra.unwrap_or(PUMA560_MOTORS.ra),
        }
    }
}

/// ANSMC gains (eq. 5-14).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnsmcGains {
    /// Sliding-surface slope `alpha_i` (Lambda), 1/s.
    #[serde(default = "ansmc_lambda")]
    pub lambda: JointGains,
    /// Diagonal of D in `V_dot = -sigma^T D sigma`, 1/s.
    #[serde(default = "ansmc_d")]
    pub d: JointGains,
    /// Learning rate eta of the ADALINE weights.
    #[serde(default = "ansmc_eta")]
    pub eta: JointGains,
    /// Beyond the paper (issue 18): the nominal drivetrain velocity torque (Coulomb and viscous
    /// friction, back-EMF damping) added to u_eq: `none` (the paper's law, the default),
    /// `model`, `smooth` or `desired` (docs/paper.md, "Beyond the paper").
    #[serde(default)]
    pub friction_feedforward: FrictionFeedforward,
    /// Width `epsilon` of the smooth Coulomb sign `tanh(v / epsilon)` of `smooth` and
    /// `desired`, rad/s (unused otherwise).
    #[serde(default = "ansmc_friction_epsilon")]
    pub friction_epsilon: JointGains,
    /// Beyond the paper (issue 18): the nominal gravity torque added to u_eq: `none` (the
    /// paper's law, the default) or `desired` (at the desired position).
    #[serde(default)]
    pub gravity_feedforward: GravityFeedforward,
}

/// How the ANSMC compensates the drivetrain's velocity torque, `K^-1 f(v)` with
/// `f(v) = (G^2 B + G^2 Km Ke / Ra) v + |G| Tc(sign v)` (issue 18; the paper's law has none).
/// The equations are in docs/paper.md, "Beyond the paper".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FrictionFeedforward {
    /// None: the paper's ANSMC.
    #[default]
    None,
    /// `K^-1 f(qd)` at the measured velocity, Coulomb by `sign qd`.
    Model,
    /// As `model` with the Coulomb sign smoothed, `tanh(qd / epsilon)`.
    Smooth,
    /// As `smooth` at the desired velocity `qd_d`: no measured-velocity switching.
    Desired,
}

impl FrictionFeedforward {
    /// The name in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            FrictionFeedforward::None => "none",
            FrictionFeedforward::Model => "model",
            FrictionFeedforward::Smooth => "smooth",
            FrictionFeedforward::Desired => "desired",
        }
    }
}

/// Whether the ANSMC adds the nominal gravity torque `K^-1 g_hat(q_d)` to u_eq (issue 18; the
/// paper's law does not). docs/paper.md, "Beyond the paper".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GravityFeedforward {
    /// None: the paper's ANSMC.
    #[default]
    None,
    /// `K^-1 g_hat(q_d)` at the desired position.
    Desired,
}

impl GravityFeedforward {
    /// The name in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            GravityFeedforward::None => "none",
            GravityFeedforward::Desired => "desired",
        }
    }
}

impl AnsmcGains {
    /// The keys of `[controller.ansmc]` that go beyond the paper's law (issue 18); `none` in
    /// each is the paper's ANSMC.
    pub const BEYOND_PAPER_KEYS: [&'static str; 2] =
        ["friction_feedforward", "gravity_feedforward"];

    /// Whether these gains run the paper's law (every key of [`Self::BEYOND_PAPER_KEYS`] is
    /// `none`; `friction_epsilon` is then unused).
    pub fn is_paper_law(&self) -> bool {
        self.friction_feedforward == FrictionFeedforward::None
            && self.gravity_feedforward == GravityFeedforward::None
    }
}

fn ansmc_lambda() -> JointGains {
    JointGains::uniform(40.0)
}
fn ansmc_d() -> JointGains {
    JointGains::uniform(200.0)
}
fn ansmc_eta() -> JointGains {
    JointGains::uniform(20.0)
}
fn ansmc_friction_epsilon() -> JointGains {
    JointGains::uniform(FRICTION_EPSILON)
}

/// Default width of the ANSMC's smooth friction sign, rad/s (docs/paper.md, "Beyond the paper").
pub const FRICTION_EPSILON: f64 = 0.005;

impl Default for AnsmcGains {
    /// The gains docs/paper.md explains: alpha = 40, D = 200, eta = 20.
    fn default() -> Self {
        AnsmcGains {
            lambda: ansmc_lambda(),
            d: ansmc_d(),
            eta: ansmc_eta(),
            friction_feedforward: FrictionFeedforward::None,
            friction_epsilon: ansmc_friction_epsilon(),
            gravity_feedforward: GravityFeedforward::None,
        }
    }
}

/// Classical SMC gains (eq. 30).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SmcGains {
    /// Sliding-surface slope Lambda, 1/s.
    #[serde(default = "smc_lambda")]
    pub lambda: JointGains,
    /// Switching gain K', V.
    #[serde(default = "smc_k")]
    pub k: JointGains,
}

fn smc_lambda() -> JointGains {
    JointGains::uniform(40.0)
}
fn smc_k() -> JointGains {
    JointGains([5.0, 5.0, 5.0, 30.0, 30.0, 30.0])
}

impl Default for SmcGains {
    /// The gains docs/paper.md explains: Lambda = 40, K' = [5, 5, 5, 30, 30, 30] V.
    fn default() -> Self {
        SmcGains {
            lambda: smc_lambda(),
            k: smc_k(),
        }
    }
}

/// PD gains (`[controller.pd]`): `v = kp (q_d - q) + kd (qd_d - qd)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdGains {
    /// Proportional gain, V/rad.
    #[serde(default = "pd_kp")]
    pub kp: JointGains,
    /// Derivative gain, V/(rad/s).
    #[serde(default = "pd_kd")]
    pub kd: JointGains,
}

fn pd_kp() -> JointGains {
    JointGains([300.0, 300.0, 300.0, 100.0, 100.0, 100.0])
}
fn pd_kd() -> JointGains {
    JointGains([15.0, 15.0, 15.0, 3.0, 3.0, 3.0])
}

impl Default for PdGains {
    /// kp = [300, 300, 300, 100, 100, 100] V/rad, kd = [15, 15, 15, 3, 3, 3] V/(rad/s) (the same
    /// as `puma_rt.pd_defaults` of the Python package).
    fn default() -> Self {
        PdGains {
            kp: pd_kp(),
            kd: pd_kd(),
        }
    }
}

/// The controller section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// The control law run unless the command line names another.
    #[serde(default)]
    pub kind: ControllerChoice,
    /// ANSMC gains.
    #[serde(default)]
    pub ansmc: AnsmcGains,
    /// SMC gains.
    #[serde(default)]
    pub smc: SmcGains,
    /// PD gains.
    #[serde(default)]
    pub pd: PdGains,
}

/// A control law, as named in files and on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ControllerChoice {
    /// Adaptive neuro-sliding-mode control.
    #[default]
    Ansmc,
    /// Classical sliding-mode control.
    Smc,
    /// A PD law on the joint errors (`[controller.pd]`).
    Pd,
}

impl ControllerChoice {
    /// Every built-in law.
    pub const ALL: [ControllerChoice; 3] = [
        ControllerChoice::Ansmc,
        ControllerChoice::Smc,
        ControllerChoice::Pd,
    ];
    /// The names accepted, for error messages.
    pub const NAMES: &'static str = "ansmc, smc, pd";

    /// The wire kind.
    pub fn kind(self) -> ControllerKind {
        match self {
            ControllerChoice::Ansmc => ControllerKind::Ansmc,
            ControllerChoice::Smc => ControllerKind::Smc,
            ControllerChoice::Pd => ControllerKind::Pd,
        }
    }

    /// The law named `name` (`ansmc`, `smc`, `pd`).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.kind().name() == name)
    }
}

/// The process stack's real-time settings (`[realtime]`). Every knob is optional at run time:
/// a refused one gives a warning and the run goes on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeSpec {
    /// Consecutive deadline misses that trigger a safe stop.
    #[serde(default = "d_misses")]
    pub max_consecutive_misses: u32,
    /// Run the three processes with SCHED_FIFO.
    #[serde(default = "d_true")]
    pub sched_fifo: bool,
    /// SCHED_FIFO priority of the supervisor (1..99).
    #[serde(default = "d_prio_sup")]
    pub priority_supervisor: i32,
    /// SCHED_FIFO priority of the plant.
    #[serde(default = "d_prio_plant")]
    pub priority_plant: i32,
    /// SCHED_FIFO priority of the controller.
    #[serde(default = "d_prio_controller")]
    pub priority_controller: i32,
    /// Pin each process to its core.
    #[serde(default = "d_true")]
    pub pin: bool,
    /// Core of the supervisor ([`RealtimeSpec::cores`]: `timed-poll` moves the default layout).
    #[serde(default = "d_one")]
    pub core_supervisor: usize,
    /// Core of the plant.
    #[serde(default = "d_one")]
    pub core_plant: usize,
    /// Core of the controller.
    #[serde(default = "d_one")]
    pub core_controller: usize,
    /// How plant and controller learn that their input is there ([`Handoff`]).
    #[serde(default)]
    pub handoff: Handoff,
    /// `timed-poll`: a process starts polling this long before its input is due, µs.
    #[serde(default = "d_poll_lead")]
    pub poll_lead_us: u64,
    /// `timed-poll`: the longest a process polls for one input before it falls back to the
    /// event wait, µs.
    #[serde(default = "d_poll_window")]
    pub poll_window_us: u64,
    /// `timed-poll`: when the controller's state is due after the release, µs; 0 (the
    /// default): learnt (the smallest arrival of the previous 256 ticks).
    #[serde(default)]
    pub poll_offset_us: u64,
    /// mlockall in every process.
    #[serde(default = "d_true")]
    pub mlockall: bool,
    /// Timer slack 1 ns in every process.
    #[serde(default = "d_true")]
    pub timer_slack: bool,
    /// Hold /dev/cpu_dma_latency at 0 while the run lasts.
    #[serde(default = "d_true")]
    pub pm_qos: bool,
    /// The supervisor wakes this long before each release and spins to it (0: sleep straight
    /// to the release). The only busy-wait of the stack, bounded by this lead.
    #[serde(default = "d_lead")]
    pub wake_lead_us: u64,
}

fn d_misses() -> u32 {
    20
}
fn d_true() -> bool {
    true
}
fn d_prio_sup() -> i32 {
    80
}
fn d_prio_plant() -> i32 {
    75
}
fn d_prio_controller() -> i32 {
    78
}
fn d_one() -> usize {
    1
}
fn d_poll_lead() -> u64 {
    50
}
fn d_poll_window() -> u64 {
    150
}

/// How a reactive process (plant, controller) learns that its input is there. Every mode
/// publishes the same samples and notifies the same events; they differ in how the receiver
/// waits. Only realtime runs use `timed-poll`; lock-step and in-process runs have no clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Handoff {
    /// Block on the process's iceoryx2 wake-up event (iceoryx2's default trigger, a Unix
    /// datagram socket): what lock-step runs and runs with an external controller use.
    Event,
    /// Time-triggered: sleep on the absolute-time timer until shortly before the input is due
    /// by the tick schedule, poll the subscriber for a bounded window, then fall back to the
    /// event wait.
    TimedPoll,
    /// As `event`, with a POSIX semaphore in shared memory as the trigger of every wake-up
    /// event of the run instead of a socket (`topology::IpcSemaphore`, a futex on Linux). The
    /// default of realtime runs: the best mode that keeps all three processes on one core
    /// (`timed-poll` measures better still, but takes both cores of a 2-vCPU machine, leaving
    /// none for a lock-step run beside it; README, "Hand-off modes").
    #[default]
    EventSemaphore,
}

impl Handoff {
    /// Every mode, in the order the benchmark runs them.
    pub const ALL: [Handoff; 3] = [Handoff::Event, Handoff::EventSemaphore, Handoff::TimedPoll];

    /// The name in scenario files, on the command line and in the outputs.
    pub fn name(self) -> &'static str {
        match self {
            Handoff::Event => "event",
            Handoff::TimedPoll => "timed-poll",
            Handoff::EventSemaphore => "event-semaphore",
        }
    }

    /// Whether the run's wake-up events use the semaphore trigger.
    pub fn semaphore(self) -> bool {
        self == Handoff::EventSemaphore
    }

    /// The mode of a name, if it is one.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|h| h.name() == name)
    }

    /// The accepted names, for error messages.
    pub const NAMES: &'static str = "event, event-semaphore, timed-poll";

    /// The cores (supervisor, plant, controller) of this mode's default layout. Event wake-ups are cheapest within one core (a halted vCPU takes ~100 µs to wake), so
    /// the event modes keep all three processes on core 1 and leave core 0 to the recorder. A
    /// poller must have its core to itself while it polls, so `timed-poll` gives the plant core
    /// 0 and leaves the supervisor and the controller on core 1 (the controller only polls once
    /// the supervisor has released the tick and gone back to sleep).
    pub fn default_cores(self) -> [usize; 3] {
        match self {
            Handoff::Event | Handoff::EventSemaphore => [1, 1, 1],
            Handoff::TimedPoll => [1, 0, 1],
        }
    }
}

impl std::fmt::Display for Handoff {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl RealtimeSpec {
    /// The cores (supervisor, plant, controller) of a run with hand-off `handoff`: the
    /// scenario's, except that the default layout (all on core 1, which `timed-poll` cannot
    /// use: its plant polls for the controller's voltage) becomes the mode's own.
    pub fn cores(&self, handoff: Handoff) -> [usize; 3] {
        let given = [self.core_supervisor, self.core_plant, self.core_controller];
        if given == Handoff::Event.default_cores() {
            handoff.default_cores()
        } else {
            given
        }
    }
}
fn d_lead() -> u64 {
    30
}

impl Default for RealtimeSpec {
    fn default() -> Self {
        RealtimeSpec {
            max_consecutive_misses: d_misses(),
            sched_fifo: true,
            priority_supervisor: d_prio_sup(),
            priority_plant: d_prio_plant(),
            priority_controller: d_prio_controller(),
            pin: true,
            core_supervisor: 1,
            core_plant: 1,
            core_controller: 1,
            handoff: Handoff::EventSemaphore,
            poll_lead_us: d_poll_lead(),
            poll_window_us: d_poll_window(),
            poll_offset_us: 0,
            mlockall: true,
            timer_slack: true,
            pm_qos: true,
            wake_lead_us: d_lead(),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    description: Option<String>,
    duration_s: f64,
    #[serde(default = "default_dt")]
    dt_s: f64,
    #[serde(default)]
    seed: u64,
    reference: ReferenceSpec,
    #[serde(default)]
    plant: PlantSpec,
    #[serde(default)]
    model: ModelSpec,
    #[serde(default)]
    controller: ControllerSpec,
    #[serde(default)]
    realtime: RealtimeSpec,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    fault: Vec<BTreeMap<String, toml::Value>>,
}

fn default_dt() -> f64 {
    1e-3
}

/// A validated scenario.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scenario {
    /// Name (the file stem unless the file gives one).
    pub name: String,
    /// Free text.
    pub description: String,
    /// The file it came from.
    pub path: PathBuf,
    /// The file's text, verbatim.
    #[serde(skip)]
    pub source: String,
    /// Length of the run, s of simulated time.
    pub duration_s: f64,
    /// Step, s.
    pub dt_s: f64,
    /// Seed of every random choice of the run.
    pub seed: u64,
    /// Reference trajectory.
    pub reference: ReferenceSpec,
    /// Plant options.
    pub plant: PlantSpec,
    /// Motor constants.
    pub model: ModelSpec,
    /// Controller and gains.
    pub controller: ControllerSpec,
    /// Real-time settings of the process stack.
    pub realtime: RealtimeSpec,
    /// Faults of the `[[fault]]` tables.
    #[serde(skip)]
    pub faults: Vec<FaultSpec>,
    /// The `[[fault]]` tables as written.
    #[serde(skip)]
    fault_tables: Vec<BTreeMap<String, toml::Value>>,
}

/// Motor constants (`model.km`, `model.ke`, `model.ra`) are accepted within this factor of the
/// PUMA 560's.
pub const MOTOR_RANGE: f64 = 10.0;
/// Largest step accepted, s.
pub const MAX_DT_S: f64 = 0.01;
/// Longest run accepted, s: none (a run's memory does not grow with its length); `inf` runs
/// until a signal stops it.
pub const MAX_DURATION_S: f64 = f64::INFINITY;

impl Scenario {
    /// Read and validate a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError {
            file: path.to_path_buf(),
            key: "-".into(),
            message: format!("cannot read the file: {e}"),
        })?;
        Self::from_toml(&text, path)
    }

    /// Parse and validate scenario text; `path` names it in errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        let err = |key: String, message: String| ScenarioError {
            file: path.to_path_buf(),
            key,
            message,
        };
        let de = toml::Deserializer::parse(text).map_err(|e| {
            err(
                "-".into(),
                format!("TOML syntax error{}", toml_detail(text, &e)),
            )
        })?;
        let raw: ScenarioFile = serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            let inner = e.into_inner();
            let key = match key.as_str() {
                "." => "-".to_string(),
                // An empty key name (`'' = 1`), written as TOML writes it.
                _ => key
                    .split('.')
                    .map(|k| if k.is_empty() { "''" } else { k })
                    .collect::<Vec<_>>()
                    .join("."),
            };
            err(
                key,
                format!("{}{}", inner.message(), line_of(text, inner.span())),
            )
        })?;
        let name = raw.name.clone().unwrap_or_else(|| {
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "scenario".into())
        });
        let scenario = Scenario {
            name,
            description: raw.description.unwrap_or_default(),
            path: path.to_path_buf(),
            source: text.to_string(),
            duration_s: raw.duration_s,
            dt_s: raw.dt_s,
            seed: raw.seed,
            reference: raw.reference,
            plant: raw.plant,
            model: raw.model,
            controller: raw.controller,
            realtime: raw.realtime,
            faults: Vec::new(),
            fault_tables: raw.fault.clone(),
        };
        let mut scenario = scenario;
        for (i, table) in raw.fault.iter().enumerate() {
            let mut map = BTreeMap::new();
            for (k, v) in table {
                let text = match v {
                    toml::Value::String(s) => s.clone(),
                    toml::Value::Integer(n) => n.to_string(),
                    toml::Value::Float(x) => x.to_string(),
                    other => {
                        return Err(err(
                            format!("fault[{i}].{k}"),
                            format!(
                                "{other} is not accepted: a fault key takes a number or a string"
                            ),
                        ))
                    }
                };
                map.insert(k.clone(), text);
            }
            let f = faults::parse_table(&map, raw.seed)
                .map_err(|e| err(format!("fault[{i}].{}", e.key), e.message))?;
            scenario.faults.push(f);
        }
        scenario.validate()?;
        Ok(scenario)
    }

    fn error(&self, key: &str, message: String) -> ScenarioError {
        ScenarioError {
            file: self.path.clone(),
            key: key.to_string(),
            message,
        }
    }

    /// Check every value against its accepted range.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let positive = |key: &str, v: f64, max: f64, unit: &str| {
            if v.is_finite() && v > 0.0 && v <= max {
                Ok(())
            } else {
                Err(self.error(
                    key,
                    format!("{v} is out of range: accepted > 0 and <= {max} {unit}"),
                ))
            }
        };
        // Any positive length; `inf` (`--duration forever`) runs until a signal stops it.
        if self.duration_s.is_nan() || self.duration_s <= 0.0 {
            return Err(self.error(
                "duration_s",
                format!(
                    "{} is out of range: accepted > 0 s (or inf: run until stopped)",
                    self.duration_s
                ),
            ));
        }
        positive("dt_s", self.dt_s, MAX_DT_S, "s")?;
        if self.duration_s < self.dt_s {
            return Err(self.error(
                "duration_s",
                format!(
                    "{} s is shorter than one step (dt_s = {} s)",
                    self.duration_s, self.dt_s
                ),
            ));
        }
        let model = self.nominal_model();
        self.validate_reference(&model)?;
        self.validate_plant()?;
        self.validate_model()?;
        self.validate_gains()?;
        self.validate_realtime()?;
        for (i, f) in self.faults.iter().enumerate() {
            self.validate_fault_time(f, &format!("fault[{i}]"))?;
        }
        Ok(())
    }

    /// A fault must start within the run.
    pub fn validate_fault_time(&self, f: &FaultSpec, origin: &str) -> Result<(), ScenarioError> {
        let (start, _) = f.interval();
        if start >= self.duration_s {
            return Err(self.error(
                origin,
                format!(
                    "{} starts at {start} s, after the end of the run; accepted: a start in [0, {}) s",
                    f.kind(),
                    self.duration_s
                ),
            ));
        }
        Ok(())
    }

    fn validate_realtime(&self) -> Result<(), ScenarioError> {
        let r = &self.realtime;
        if r.wake_lead_us > 500 {
            return Err(self.error(
                "realtime.wake_lead_us",
                format!("{} is out of range: accepted 0..=500 us", r.wake_lead_us),
            ));
        }
        if r.max_consecutive_misses == 0 {
            return Err(self.error(
                "realtime.max_consecutive_misses",
                "0 is out of range: accepted >= 1".into(),
            ));
        }
        for (key, p) in [
            ("realtime.priority_supervisor", r.priority_supervisor),
            ("realtime.priority_plant", r.priority_plant),
            ("realtime.priority_controller", r.priority_controller),
        ] {
            if !(1..=99).contains(&p) {
                return Err(self.error(
                    key,
                    format!("{p} is out of range: accepted 1..=99 (SCHED_FIFO priorities)"),
                ));
            }
        }
        for (key, c) in [
            ("realtime.core_supervisor", r.core_supervisor),
            ("realtime.core_plant", r.core_plant),
            ("realtime.core_controller", r.core_controller),
        ] {
            if c >= 1024 {
                return Err(self.error(
                    key,
                    format!("{c} is out of range: accepted a core number < 1024"),
                ));
            }
        }
        if r.handoff == Handoff::TimedPoll {
            self.validate_poll()?;
        }
        Ok(())
    }

    /// The `timed-poll` knobs fit the period: a poll longer than a period would run into the
    /// next tick. (Checked for every scenario that asks for `timed-poll`, and by the supervisor
    /// when `--handoff timed-poll` asks for it.)
    pub fn validate_poll(&self) -> Result<(), ScenarioError> {
        let r = &self.realtime;
        let period_us = (self.dt_s * 1e6).floor() as u64;
        for (key, v) in [
            ("realtime.poll_lead_us", r.poll_lead_us),
            ("realtime.poll_window_us", r.poll_window_us),
        ] {
            if v == 0 || v >= period_us {
                return Err(self.error(
                    key,
                    format!(
                        "{v} is out of range: accepted 1..{period_us} us (more than 0, less than one period, dt_s = {} s)",
                        self.dt_s
                    ),
                ));
            }
        }
        if r.poll_offset_us >= period_us {
            return Err(self.error(
                "realtime.poll_offset_us",
                format!(
                    "{} is out of range: accepted 0..{period_us} us (0: learnt; else less than one period, dt_s = {} s)",
                    r.poll_offset_us, self.dt_s
                ),
            ));
        }
        // A poller takes its core while it polls: the process it waits for must not be the
        // one it keeps from running.
        let [sup, plant, controller] = r.cores(Handoff::TimedPoll);
        if plant == controller {
            return Err(self.error(
                "realtime.core_plant",
                format!(
                    "plant and controller share core {plant}; timed-poll needs them on different cores (the plant polls for the voltage the controller computes); accepted: realtime.core_plant != realtime.core_controller"
                ),
            ));
        }
        for (key, core, prio, who) in [
            ("realtime.priority_plant", plant, r.priority_plant, "plant"),
            (
                "realtime.priority_controller",
                controller,
                r.priority_controller,
                "controller",
            ),
        ] {
            if core == sup && prio >= r.priority_supervisor {
                return Err(self.error(
                    key,
                    format!(
                        "{prio}: the {who} shares core {core} with the supervisor and would poll ahead of it; timed-poll needs it below realtime.priority_supervisor ({}); accepted: 1..{}",
                        r.priority_supervisor, r.priority_supervisor
                    ),
                ));
            }
        }
        Ok(())
    }

    fn validate_reference(&self, model: &Puma560) -> Result<(), ScenarioError> {
        let (lo, hi) = model.joint_limits();
        match &self.reference {
            ReferenceSpec::JointElliptic(j) => {
                if !(j.alpha > 0.0 && j.alpha < 1.0) {
                    return Err(self.error(
                        "reference.alpha",
                        format!("{} is out of range: accepted 0 < alpha < 1", j.alpha),
                    ));
                }
                if !(j.period_s.is_finite() && j.period_s > 0.0) {
                    return Err(self.error(
                        "reference.period_s",
                        format!("{} is out of range: accepted > 0 s", j.period_s),
                    ));
                }
                if !(j.t0_s.is_finite() && j.t0_s >= 0.0) {
                    return Err(self.error(
                        "reference.t0_s",
                        format!("{} is out of range: accepted >= 0 s", j.t0_s),
                    ));
                }
                for (key, q) in [("reference.q0", &j.q0), ("reference.qf", &j.qf)] {
                    for i in 0..N_JOINTS {
                        if !(q[i].is_finite() && q[i] >= lo[i] && q[i] <= hi[i]) {
                            return Err(self.error(
                                key,
                                format!(
                                    "joint {} = {} rad is outside the joint limits [{:.4}, {:.4}] rad",
                                    i + 1,
                                    q[i],
                                    lo[i],
                                    hi[i]
                                ),
                            ));
                        }
                    }
                }
            }
            ReferenceSpec::Butterfly(b) => {
                for (key, v) in [
                    ("reference.scale_m", b.scale_m),
                    ("reference.rate_rad_per_s", b.rate_rad_per_s),
                ] {
                    if !(v.is_finite() && v > 0.0) {
                        return Err(self.error(key, format!("{v} is out of range: accepted > 0")));
                    }
                }
                for (key, v) in [
                    ("reference.centre_x_m", b.centre_x_m),
                    ("reference.centre_y_m", b.centre_y_m),
                    ("reference.z_above_shoulder_m", b.z_above_shoulder_m),
                ] {
                    if !v.is_finite() {
                        return Err(self.error(key, format!("{v} is not a finite number")));
                    }
                }
                // Every point of the run must be reachable: check the whole path once.
                let reference = self.reference.reference();
                let ticks = self.ticks();
                let stride = (ticks / 2000).max(1);
                for k in (0..ticks)
                    .step_by(stride as usize)
                    .chain(std::iter::once(ticks - 1))
                {
                    let t = k as f64 * self.dt_s;
                    if let Err(e) = reference.sample(model, t) {
                        return Err(self.error("reference", e.to_string()));
                    }
                }
            }
        }
        Ok(())
    }

    fn validate_plant(&self) -> Result<(), ScenarioError> {
        let p = &self.plant;
        if !(p.delta_m.is_finite() && p.delta_m > -0.9 && p.delta_m <= 10.0) {
            return Err(self.error(
                "plant.delta_m",
                format!(
                    "{} is out of range: accepted -0.9 < delta_m <= 10",
                    p.delta_m
                ),
            ));
        }
        if !(p.delta_h.is_finite() && p.delta_h >= -1.0 && p.delta_h <= 10.0) {
            return Err(self.error(
                "plant.delta_h",
                format!(
                    "{} is out of range: accepted -1 <= delta_h <= 10",
                    p.delta_h
                ),
            ));
        }
        if !(p.disturbance_scale.is_finite()
            && p.disturbance_scale >= 0.0
            && p.disturbance_scale <= 10.0)
        {
            return Err(self.error(
                "plant.disturbance_scale",
                format!(
                    "{} is out of range: accepted 0 <= disturbance_scale <= 10 (1: eq. 29 as in the paper)",
                    p.disturbance_scale
                ),
            ));
        }
        if !(p.v_max.is_finite() && p.v_max > 0.0 && p.v_max <= 1000.0) {
            return Err(self.error(
                "plant.v_max",
                format!("{} is out of range: accepted 0 < v_max <= 1000 V", p.v_max),
            ));
        }
        if let Some(q) = p.initial_q {
            let (lo, hi) = Puma560::plant().joint_limits();
            for i in 0..N_JOINTS {
                if !(q[i].is_finite() && q[i] >= lo[i] && q[i] <= hi[i]) {
                    return Err(self.error(
                        "plant.initial_q",
                        format!(
                            "joint {} = {} rad is outside the joint limits [{:.4}, {:.4}] rad",
                            i + 1,
                            q[i],
                            lo[i],
                            hi[i]
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    fn validate_model(&self) -> Result<(), ScenarioError> {
        // Within a factor MOTOR_RANGE of the PUMA 560's own constants: beyond that the motor's
        // back-EMF damping (g^2 km ke / ra) makes the plant's fixed-step integration diverge
        // (e.g. ke = 7.6e16 on every joint gave a non-finite state at tick 2).
        for (key, v, nominal) in [
            ("model.km", self.model.km, PUMA560_MOTORS.km),
            ("model.ke", self.model.ke, PUMA560_MOTORS.ke),
            ("model.ra", self.model.ra, PUMA560_MOTORS.ra),
        ] {
            if let Some(v) = v {
                let ok = |i: usize| {
                    v[i].is_finite()
                        && v[i] >= nominal[i] / MOTOR_RANGE
                        && v[i] <= nominal[i] * MOTOR_RANGE
                };
                if let Some(i) = (0..N_JOINTS).find(|&i| !ok(i)) {
                    return Err(self.error(
                        key,
                        format!(
                            "joint {} = {} is out of range: accepted {} to {} (the PUMA 560's {} \
                             within a factor of {MOTOR_RANGE})",
                            i + 1,
                            v[i],
                            nominal[i] / MOTOR_RANGE,
                            nominal[i] * MOTOR_RANGE,
                            nominal[i]
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    fn validate_gains(&self) -> Result<(), ScenarioError> {
        let a = &self.controller.ansmc;
        let s = &self.controller.smc;
        for (key, g) in [
            ("controller.ansmc.lambda", a.lambda),
            ("controller.ansmc.d", a.d),
            ("controller.ansmc.eta", a.eta),
            ("controller.ansmc.friction_epsilon", a.friction_epsilon),
            ("controller.smc.lambda", s.lambda),
            ("controller.smc.k", s.k),
        ] {
            if let Some(i) = g.0.iter().position(|x| !(x.is_finite() && *x > 0.0)) {
                return Err(self.error(
                    key,
                    format!(
                        "joint {} = {} is out of range: accepted a finite number > 0",
                        i + 1,
                        g.0[i]
                    ),
                ));
            }
        }
        let pd = &self.controller.pd;
        for (key, g) in [("controller.pd.kp", pd.kp), ("controller.pd.kd", pd.kd)] {
            if let Some(i) = g.0.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(self.error(
                    key,
                    format!(
                        "joint {} = {} is out of range: accepted a finite number >= 0",
                        i + 1,
                        g.0[i]
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Number of ticks of the run: `round(duration / dt)`.
    pub fn ticks(&self) -> u64 {
        (self.duration_s / self.dt_s).round().max(1.0) as u64
    }

    /// The model the controller knows (nominal, with the scenario's motor constants).
    pub fn nominal_model(&self) -> Puma560 {
        Puma560::plant_with_motors(&self.model.motors())
    }

    /// The plant's dynamics: the nominal model with the scenario's parameter error and limit.
    pub fn plant_dynamics(&self) -> PlantDynamics {
        PlantDynamics {
            model: self.nominal_model(),
            delta_m: self.plant.delta_m,
            delta_h: self.plant.delta_h,
            v_max: self.plant.v_max,
        }
    }

    /// The reference trajectory.
    pub fn reference(&self) -> Reference {
        self.reference.reference()
    }

    /// The initial state of the plant: at rest on `plant.initial_q`, or on the reference at t = 0.
    pub fn initial_state(&self) -> JointState {
        let q = match self.plant.initial_q {
            Some(q) => Vec6::from(q),
            None => self
                .reference()
                .sample(&self.nominal_model(), 0.0)
                .map(|r| r.q)
                .unwrap_or_else(|_| Vec6::zeros()),
        };
        JointState::at_rest(q)
    }

    /// Override the duration (e.g. `--duration`), re-validating it.
    pub fn with_duration(mut self, duration_s: f64, origin: &str) -> Result<Self, ScenarioError> {
        self.duration_s = duration_s;
        self.validate().map_err(|mut e| {
            if e.key == "duration_s" {
                e.key = origin.to_string();
            }
            e
        })?;
        Ok(self)
    }

    /// The effective configuration as TOML (defaults filled in).
    pub fn effective_toml(&self) -> String {
        self.try_effective_toml().unwrap_or_default()
    }

    fn try_effective_toml(&self) -> Result<String, toml::ser::Error> {
        let file = ScenarioFile {
            name: Some(self.name.clone()),
            description: Some(self.description.clone()),
            duration_s: self.duration_s,
            dt_s: self.dt_s,
            seed: self.seed,
            reference: self.reference,
            plant: self.plant,
            model: self.model,
            controller: self.controller,
            realtime: self.realtime,
            fault: self.fault_tables.clone(),
        };
        toml::to_string(&file)
    }

    /// This scenario with `KEY=VALUE` overrides (see [`parse_set`]) applied in order, then
    /// loaded again so every check of the loader applies. A key must be one the effective
    /// configuration has (or an optional one the loader accepts: `plant.initial_q`, `model.km`,
    /// `model.ke`, `model.ra`, a fault kind's keys); an integer where a number is expected is
    /// taken as that number. `origin` (e.g. `--set`) names the overrides in errors. The result
    /// keeps the name and path; its `source` is the overridden TOML.
    pub fn with_overrides(
        &self,
        sets: &[(String, toml::Value)],
        origin: &str,
    ) -> Result<Scenario, ScenarioError> {
        if sets.is_empty() {
            return Ok(self.clone());
        }
        let set_err = |key: &str, message: String| ScenarioError {
            file: PathBuf::from(origin),
            key: key.to_string(),
            message,
        };
        let effective = self.try_effective_toml().map_err(|e| {
            set_err(
                "-",
                format!("cannot write the effective configuration: {e}"),
            )
        })?;
        let mut table: toml::Table = effective.parse().map_err(|e: toml::de::Error| {
            set_err(
                "-",
                format!(
                    "cannot read the effective configuration back: {}",
                    e.message()
                ),
            )
        })?;
        for (key, value) in sets {
            let path = parse_key(key).map_err(|m| set_err(key, m))?;
            set_in(&mut table, &path, "", value.clone()).map_err(|m| set_err(key, m))?;
        }
        let text = toml::to_string(&table).map_err(|e| {
            set_err(
                "-",
                format!("cannot write the overridden configuration: {e}"),
            )
        })?;
        Scenario::from_toml(&text, &self.path).map_err(|mut e| {
            // Line numbers would point into the generated text, not into anything the user wrote.
            e.message = strip_line(&e.message).to_string();
            if let Some((k, v)) = sets.iter().rev().find(|(k, _)| related(k, &e.key)) {
                e.message = format!("{} (given by {origin} {k}={v})", e.message);
            }
            e
        })
    }
}

/// What `--set` accepts.
const SET_ACCEPTED: &str = "accepted KEY=VALUE, e.g. controller.ansmc.eta=10 or fault[0].mass=1.5 \
                            (KEY: dotted names of [A-Za-z0-9_-], an index as name[N]; VALUE: a TOML \
                            value, or else a bare string)";

/// Parse one `KEY=VALUE` override (`--set`): split at the first `=`; KEY is a dotted path of
/// names (`[A-Za-z0-9_-]+`, each optionally indexed as `name[N]`, e.g. `fault[0].mass`);
/// VALUE is a TOML value (`10`, `10.5`, `[1, 2, 3, 4, 5, 6]`, `true`, `"text"`), or else a bare
/// string (`controller.kind=smc`). `origin` (e.g. `--set`) names it in errors.
pub fn parse_set(text: &str, origin: &str) -> Result<(String, toml::Value), ScenarioError> {
    let err = |key: &str, message: String| ScenarioError {
        file: PathBuf::from(origin),
        key: key.to_string(),
        message,
    };
    let Some((key, value)) = text.split_once('=') else {
        return Err(err(text, format!("no `=`: {SET_ACCEPTED}")));
    };
    let key = key.trim();
    parse_key(key).map_err(|m| err(if key.is_empty() { text } else { key }, m))?;
    let value = value.trim();
    let parsed = format!("v = {value}")
        .parse::<toml::Table>()
        .ok()
        .filter(|t| t.len() == 1)
        .and_then(|mut t| t.remove("v"));
    let value = parsed.unwrap_or_else(|| toml::Value::String(value.to_string()));
    Ok((key.to_string(), value))
}

/// One name of a dotted key, with its index if any (`fault[0]`).
#[derive(Debug, Clone, PartialEq)]
struct KeySegment {
    name: String,
    index: Option<usize>,
}

fn parse_key(key: &str) -> Result<Vec<KeySegment>, String> {
    if key.is_empty() {
        return Err(format!("empty key: {SET_ACCEPTED}"));
    }
    let name_ok = |n: &str| {
        !n.is_empty()
            && n.bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
    };
    key.split('.')
        .map(|seg| {
            let (name, index) = match seg.split_once('[') {
                None => (seg, None),
                Some((name, rest)) => {
                    let digits = rest
                        .strip_suffix(']')
                        .filter(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()));
                    let index = digits.and_then(|d| d.parse::<usize>().ok());
                    match index {
                        Some(i) => (name, Some(i)),
                        None => {
                            return Err(format!("bad index in `{seg}`: {SET_ACCEPTED}"));
                        }
                    }
                }
            };
            if name_ok(name) {
                Ok(KeySegment {
                    name: name.to_string(),
                    index,
                })
            } else {
                Err(format!("bad name `{seg}`: {SET_ACCEPTED}"))
            }
        })
        .collect()
}

/// Keys the loader accepts at a level (indices left out: `fault` for a `[[fault]]` table) that
/// the effective configuration leaves out when unset, and whether they take numbers.
fn optional_keys(level: &str, table: &toml::Table) -> (Vec<&'static str>, bool) {
    match level {
        "" => (vec!["fault"], false),
        "plant" => (vec!["initial_q"], true),
        "model" => (vec!["km", "ke", "ra"], true),
        "fault" => {
            let kind = table.get("kind").and_then(toml::Value::as_str);
            let keys = faults::KINDS
                .iter()
                .find(|k| Some(k.kind) == kind)
                .map(|k| k.keys.iter().map(|d| d.key).collect())
                .unwrap_or_default();
            (keys, false)
        }
        _ => (Vec::new(), false),
    }
}

/// Set `path` (relative to `table`, which sits at `shown`, e.g. `controller.ansmc` or
/// `fault[0]`) to `value`. The error is a message; the caller names the key.
fn set_in(
    table: &mut toml::Table,
    path: &[KeySegment],
    shown: &str,
    value: toml::Value,
) -> Result<(), String> {
    let Some((seg, rest)) = path.split_first() else {
        return Err(format!("empty key: {SET_ACCEPTED}"));
    };
    let level: String = shown
        .split('.')
        .filter(|s| !s.is_empty())
        .map(|s| s.split('[').next().unwrap_or(s))
        .collect::<Vec<_>>()
        .join(".");
    let (optional, numeric) = optional_keys(&level, table);
    let here = if shown.is_empty() {
        seg.name.clone()
    } else {
        format!("{shown}.{}", seg.name)
    };
    if !table.contains_key(&seg.name) {
        if !optional.contains(&seg.name.as_str()) {
            let mut accepted: Vec<&str> = table.keys().map(String::as_str).collect();
            accepted.extend(optional.iter().copied());
            accepted.sort_unstable();
            accepted.dedup();
            let place = match shown {
                "" => "at the top level".to_string(),
                s if s.contains('[') => format!("in {s}"),
                s => format!("in [{s}]"),
            };
            return Err(format!(
                "no such key; accepted {place}: {}",
                accepted.join(", ")
            ));
        }
        if let Some(i) = seg.index {
            return Err(format!(
                "index {i} is out of range: the scenario has no {} entries",
                seg.name
            ));
        }
        if rest.is_empty() {
            let value = if numeric { to_float(value) } else { value };
            table.insert(seg.name.clone(), value);
            return Ok(());
        }
        table.insert(seg.name.clone(), toml::Value::Table(toml::Table::new()));
    }
    let mut slot = table
        .get_mut(&seg.name)
        .ok_or_else(|| "no such key".to_string())?;
    let mut here = here;
    if let Some(i) = seg.index {
        let toml::Value::Array(items) = slot else {
            return Err(format!(
                "{here} is {}, not an array: an index is accepted only on arrays",
                type_words(slot)
            ));
        };
        let n = items.len();
        slot = items.get_mut(i).ok_or_else(|| {
            format!(
                "index {i} is out of range: {here} has {n} entries (accepted {})",
                if n == 0 {
                    "none".to_string()
                } else {
                    format!("{here}[0] to {here}[{}]", n - 1)
                }
            )
        })?;
        here = format!("{here}[{i}]");
    }
    if rest.is_empty() {
        *slot = if takes_float(slot) {
            to_float(value)
        } else {
            value
        };
        return Ok(());
    }
    match slot {
        toml::Value::Table(inner) => set_in(inner, rest, &here, value),
        other => Err(format!(
            "{here} is {}, not a table: it has no keys below it",
            type_words(other)
        )),
    }
}

/// The value is a number, or an array of numbers (a per-joint gain, a joint vector).
fn takes_float(v: &toml::Value) -> bool {
    match v {
        toml::Value::Float(_) => true,
        toml::Value::Array(a) => !a.is_empty() && a.iter().all(toml::Value::is_float),
        _ => false,
    }
}

/// Integers (alone or in an array) as floats.
fn to_float(v: toml::Value) -> toml::Value {
    match v {
        toml::Value::Integer(n) => toml::Value::Float(n as f64),
        toml::Value::Array(a) => toml::Value::Array(
            a.into_iter()
                .map(|x| match x {
                    toml::Value::Integer(n) => toml::Value::Float(n as f64),
                    other => other,
                })
                .collect(),
        ),
        other => other,
    }
}

fn type_words(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) | toml::Value::Float(_) => "a number",
        toml::Value::Boolean(_) => "a boolean",
        toml::Value::Datetime(_) => "a date",
        toml::Value::Array(_) => "an array",
        toml::Value::Table(_) => "a table",
    }
}

/// One key is the other, or lies below it (`fault[0]` and `fault[0].at`).
fn related(a: &str, b: &str) -> bool {
    let below = |x: &str, y: &str| {
        x.strip_prefix(y)
            .is_some_and(|rest| rest.starts_with('.') || rest.starts_with('['))
    };
    a == b || below(a, b) || below(b, a)
}

/// A loader message without its ` (line N)` suffix.
fn strip_line(message: &str) -> &str {
    if let Some(i) = message.rfind(" (line ") {
        let tail = &message[i + " (line ".len()..];
        if let Some(digits) = tail.strip_suffix(')') {
            if !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) {
                return &message[..i];
            }
        }
    }
    message
}

fn line_of(text: &str, span: Option<std::ops::Range<usize>>) -> String {
    match span {
        Some(s) => {
            let line = text[..s.start.min(text.len())].matches('\n').count() + 1;
            format!(" (line {line})")
        }
        None => String::new(),
    }
}

fn toml_detail(text: &str, e: &toml::de::Error) -> String {
    format!("{}: {}", line_of(text, e.span()), e.message().trim())
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
duration_s = 2.0
[reference]
kind = "joint-elliptic"
"#;

    fn parse(text: &str) -> Result<Scenario, ScenarioError> {
        Scenario::from_toml(text, Path::new("test.toml"))
    }

    #[test]
    fn defaults_are_the_notes_values() {
        let s = parse(MINIMAL).unwrap();
        assert_eq!(s.dt_s, 1e-3);
        assert_eq!(s.controller.ansmc, AnsmcGains::default());
        assert_eq!(s.controller.smc.k.0, [5.0, 5.0, 5.0, 30.0, 30.0, 30.0]);
        assert_eq!(s.plant.v_max, 40.0);
        assert_eq!(s.ticks(), 2000);
        assert_eq!(s.name, "test");
        // The effective configuration parses back to the same scenario.
        let again = parse(&s.effective_toml()).unwrap();
        assert_eq!(again.reference, s.reference);
        assert_eq!(again.controller, s.controller);
    }

    #[test]
    fn integers_are_accepted_for_numbers() {
        let s = parse("duration_s = 2\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\neta = 10\n").unwrap();
        assert_eq!(s.duration_s, 2.0);
        assert_eq!(s.controller.ansmc.eta.0, [10.0; 6]);
    }

    #[test]
    fn friction_feedforward_is_off_by_default_and_set_by_file_or_override() {
        let s = parse(MINIMAL).unwrap();
        let a = &s.controller.ansmc;
        assert_eq!(a.friction_feedforward, FrictionFeedforward::None);
        assert_eq!(a.friction_epsilon, JointGains::uniform(FRICTION_EPSILON));
        assert_eq!(a.gravity_feedforward, GravityFeedforward::None);
        assert!(a.is_paper_law());
        let g = parse(&format!(
            "{MINIMAL}[controller.ansmc]\ngravity_feedforward = \"desired\"\n"
        ))
        .unwrap();
        assert_eq!(
            g.controller.ansmc.gravity_feedforward,
            GravityFeedforward::Desired
        );
        let set = parse_set("controller.ansmc.gravity_feedforward=desired", "--set").unwrap();
        let o = s.with_overrides(&[set], "--set").unwrap();
        assert_eq!(o.controller.ansmc.gravity_feedforward.name(), "desired");
        let file = parse(&format!(
            "{MINIMAL}[controller.ansmc]\nfriction_feedforward = \"desired\"\nfriction_epsilon = 0.05\n"
        ))
        .unwrap();
        assert_eq!(
            file.controller.ansmc.friction_feedforward,
            FrictionFeedforward::Desired
        );
        assert_eq!(file.controller.ansmc.friction_epsilon.0, [0.05; 6]);
        assert!(!file.controller.ansmc.is_paper_law());
        assert!(!g.controller.ansmc.is_paper_law());
        // The effective configuration names the mode and reads back to the same scenario.
        let again = parse(&file.effective_toml()).unwrap();
        assert_eq!(again.controller, file.controller);
        for mode in ["none", "model", "smooth", "desired"] {
            let set = parse_set(
                &format!("controller.ansmc.friction_feedforward={mode}"),
                "--set",
            )
            .unwrap();
            let o = s.with_overrides(&[set], "--set").unwrap();
            assert_eq!(o.controller.ansmc.friction_feedforward.name(), mode);
        }
        let eps = parse_set("controller.ansmc.friction_epsilon=0.02", "--set").unwrap();
        let o = s.with_overrides(&[eps], "--set").unwrap();
        assert_eq!(o.controller.ansmc.friction_epsilon.0, [0.02; 6]);
        for (text, needle) in [
            (
                "controller.ansmc.friction_feedforward=magic",
                "unknown variant `magic`, expected one of `none`, `model`, `smooth`, `desired` \
                 (given by --set controller.ansmc.friction_feedforward=\"magic\")",
            ),
            (
                "controller.ansmc.gravity_feedforward=measured",
                "unknown variant `measured`, expected `none` or `desired` (given by --set \
                 controller.ansmc.gravity_feedforward=\"measured\")",
            ),
            (
                "controller.ansmc.friction_epsilon=0",
                "joint 1 = 0 is out of range: accepted a finite number > 0 (given by --set \
                 controller.ansmc.friction_epsilon=0)",
            ),
        ] {
            let set = parse_set(text, "--set").unwrap();
            let e = s.with_overrides(&[set], "--set").unwrap_err();
            assert_eq!(e.key, text.split('=').next().unwrap(), "{e}");
            assert!(e.to_string().contains(needle), "{text}: {e}");
        }
    }

    #[test]
    fn errors_name_the_file_and_key() {
        let cases = [
            ("duration_s = 2.0\nbogus = 1\n[reference]\nkind = \"joint-elliptic\"\n", "bogus", "unknown field `bogus`"),
            ("''.a = 0\n", "''", "unknown field"),
            ("duration_s = \"long\"\n[reference]\nkind = \"joint-elliptic\"\n", "duration_s", "invalid type"),
            ("duration_s = -1.0\n[reference]\nkind = \"joint-elliptic\"\n", "duration_s", "accepted > 0"),
            ("duration_s = 1.0\ndt_s = 0\n[reference]\nkind = \"joint-elliptic\"\n", "dt_s", "accepted > 0"),
            ("duration_s = 1.0\n[reference]\nkind = \"spiral\"\n", "reference.kind", "unknown variant `spiral`"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\nalpha = 1.5\n", "reference.alpha", "0 < alpha < 1"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\neta = [1, 2]\n", "controller.ansmc.eta", "array of 6 numbers"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\nd = -3\n", "controller.ansmc.d", "accepted a finite number > 0"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller]\nkind = \"pid\"\n", "controller.kind", "unknown variant `pid`"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\nfriction_feedforward = \"magic\"\n", "controller.ansmc.friction_feedforward", "unknown variant `magic`, expected one of `none`, `model`, `smooth`, `desired`"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\ngravity_feedforward = \"yes\"\n", "controller.ansmc.gravity_feedforward", "unknown variant `yes`, expected `none` or `desired`"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\nfriction_feedforward = 1\n", "controller.ansmc.friction_feedforward", "wanted string or table (line 5)"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\nfriction_epsilon = 0\n", "controller.ansmc.friction_epsilon", "joint 1 = 0 is out of range: accepted a finite number > 0"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\nfriction_epsilon = [0.01, 0.01, -1, 0.01, 0.01, 0.01]\n", "controller.ansmc.friction_epsilon", "joint 3 = -1 is out of range"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\nfriction_epsilon = nan\n", "controller.ansmc.friction_epsilon", "joint 1 = NaN is out of range"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[controller.ansmc]\nfriction_epsilon = inf\n", "controller.ansmc.friction_epsilon", "joint 1 = inf is out of range"),
            ("duration_s = 1.0\n[reference]\nkind = \"butterfly\"\ncentre_x_m = 2.0\n", "reference", "out of the arm's reach"),
            ("duration_s = 1.0\n[reference\n", "-", "TOML syntax error (line 2)"),
            ("duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n[plant]\ndisturbance = \"storm\"\n", "plant.disturbance", "unknown variant `storm`"),
        ];
        let mut failures = Vec::new();
        for (text, key, needle) in cases {
            let e = parse(text).expect_err(text);
            let msg = e.to_string();
            if e.key != key || !msg.contains("test.toml") || !msg.contains(needle) {
                failures.push(format!(
                    "{text:?}: expected key {key} and {needle:?}, got {msg}"
                ));
            }
        }
        assert!(failures.is_empty(), "{}", failures.join("\n"));
    }
}

#[cfg(test)]
mod fault_table_tests {
    use super::*;

    #[test]
    fn fault_tables_use_the_inject_grammar() {
        let text = "duration_s = 4.0\n[reference]\nkind = \"joint-elliptic\"\n\n[[fault]]\nkind = \"disturbance\"\njoint = 2\nprofile = \"step\"\namp = 15\nstart = 2\nend = 3\n\n[[fault]]\nkind = \"voltage-corrupt\"\nvalue = \"nan\"\nat = 1.5\n";
        let s = Scenario::from_toml(text, Path::new("f.toml")).unwrap();
        assert_eq!(s.faults.len(), 2);
        assert_eq!(
            s.faults[0],
            faults::parse_inject("disturbance:joint=2,profile=step,amp=15,start=2,end=3", 0)
                .unwrap()
        );
        // The effective configuration keeps them.
        let again = Scenario::from_toml(&s.effective_toml(), Path::new("g.toml")).unwrap();
        assert_eq!(again.faults.len(), 2);
        for (bad, key) in [
            (
                "[[fault]]\nkind = \"disturbance\"\njoint = 9\nprofile = \"step\"\n",
                "fault[0].joint",
            ),
            ("[[fault]]\nkind = \"meteor\"\n", "fault[0].kind"),
            (
                "[[fault]]\nkind = \"controller-kill\"\nat = 9.0\n",
                "fault[0]",
            ),
            (
                "[[fault]]\nkind = \"controller-kill\"\nat = true\n",
                "fault[0].at",
            ),
        ] {
            let t = format!("duration_s = 4.0\n[reference]\nkind = \"joint-elliptic\"\n{bad}");
            let e = Scenario::from_toml(&t, Path::new("f.toml")).unwrap_err();
            assert_eq!(e.key, key, "{e}");
        }
    }
}

#[cfg(test)]
mod override_tests {
    use super::*;

    const BUILT_IN: [(&str, &str); 4] = [
        (
            "scenarios/joint-nominal.toml",
            include_str!("../../../scenarios/joint-nominal.toml"),
        ),
        (
            "scenarios/joint-uncertain.toml",
            include_str!("../../../scenarios/joint-uncertain.toml"),
        ),
        (
            "scenarios/butterfly-nominal.toml",
            include_str!("../../../scenarios/butterfly-nominal.toml"),
        ),
        (
            "scenarios/butterfly-uncertain.toml",
            include_str!("../../../scenarios/butterfly-uncertain.toml"),
        ),
    ];

    const PAYLOAD: &str = "\n[[fault]]\nkind = \"payload\"\nmass = 2.5\nat = 3\n\n[[fault]]\nkind = \"disturbance\"\njoint = 2\nprofile = \"step\"\namp = 15\nstart = 2\nend = 3\n";

    fn built_in(i: usize) -> Scenario {
        let (path, text) = BUILT_IN[i];
        Scenario::from_toml(text, Path::new(path)).unwrap()
    }

    fn with_faults() -> Scenario {
        let (path, text) = BUILT_IN[0];
        Scenario::from_toml(&format!("{text}{PAYLOAD}"), Path::new(path)).unwrap()
    }

    fn set(s: &Scenario, sets: &[&str]) -> Result<Scenario, ScenarioError> {
        let sets = sets
            .iter()
            .map(|t| parse_set(t, "--set"))
            .collect::<Result<Vec<_>, _>>()?;
        s.with_overrides(&sets, "--set")
    }

    /// Every field but `source`.
    fn assert_same(a: &Scenario, b: &Scenario) {
        let mut b = b.clone();
        b.source = a.source.clone();
        assert_eq!(*a, b);
    }

    fn gain_bits(s: &Scenario) -> Vec<u64> {
        let c = &s.controller;
        [
            c.ansmc.lambda,
            c.ansmc.d,
            c.ansmc.eta,
            c.smc.lambda,
            c.smc.k,
        ]
        .iter()
        .flat_map(|g| g.0.map(f64::to_bits))
        .collect()
    }

    #[test]
    fn effective_toml_round_trips_bit_identical() {
        let mut all: Vec<Scenario> = (0..BUILT_IN.len()).map(built_in).collect();
        all.push(with_faults());
        for i in [1, 2] {
            all.push(
                built_in(i)
                    .with_duration(f64::INFINITY, "--duration")
                    .unwrap(),
            );
        }
        for s in &all {
            let text = s.effective_toml();
            let again = Scenario::from_toml(&text, &s.path).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(again.effective_toml(), text);
            assert_same(s, &again);
            assert_eq!(again.duration_s.to_bits(), s.duration_s.to_bits());
            assert_eq!(again.dt_s.to_bits(), s.dt_s.to_bits());
            assert_eq!(again.seed, s.seed);
            assert_eq!(again.plant.delta_m.to_bits(), s.plant.delta_m.to_bits());
            assert_eq!(again.plant.delta_h.to_bits(), s.plant.delta_h.to_bits());
            assert_eq!(gain_bits(&again), gain_bits(s));
            assert_eq!(again.faults, s.faults);
            // No override: the same scenario, source verbatim.
            assert_eq!(s.with_overrides(&[], "--set").unwrap(), *s);
            // A value set to itself: the same scenario; the source is the overridden text.
            let same = set(s, &["seed=1"]).unwrap();
            assert_same(s, &same);
            assert_eq!(same.name, s.name);
            assert_eq!(same.path, s.path);
            assert_same(&Scenario::from_toml(&same.source, &s.path).unwrap(), &same);
        }
        assert!(all[5].effective_toml().contains("duration_s = inf"));
        assert_eq!(all[4].faults.len(), 2);
    }

    #[test]
    fn set_changes_exactly_that_value() {
        let s = built_in(1);
        let (key, value) = parse_set(" controller.ansmc.eta = 10 ", "--set").unwrap();
        assert_eq!(key, "controller.ansmc.eta");
        assert_eq!(value, toml::Value::Integer(10));
        let r = s.with_overrides(&[(key, value)], "--set").unwrap();
        let mut expected = s.clone();
        expected.controller.ansmc.eta = JointGains::uniform(10.0);
        assert_same(&expected, &r);
        assert_ne!(r.source, s.source);
        assert_same(&Scenario::from_toml(&r.source, &s.path).unwrap(), &r);

        let r = set(
            &s,
            &[
                "controller.smc.k=[1,2,3,4,5,6]",
                "controller.ansmc.lambda[3]=7",
                "controller.kind=smc",
                "plant.delta_m=0.25",
                "plant.initial_q=[0, 0.1, 0, 0, 0, 0]",
                "model.km=[0.2082, 0.2060, 0.2020, 0.0752, 0.0713, 0.0686]",
                "reference.alpha=0.25",
                "description=\"a = b\"",
            ],
        )
        .unwrap();
        let mut expected = s.clone();
        expected.controller.smc.k = JointGains([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        expected.controller.ansmc.lambda.0[3] = 7.0;
        expected.controller.kind = ControllerChoice::Smc;
        expected.plant.delta_m = 0.25;
        expected.plant.initial_q = Some([0.0, 0.1, 0.0, 0.0, 0.0, 0.0]);
        expected.model.km = Some([0.2082, 0.2060, 0.2020, 0.0752, 0.0713, 0.0686]);
        if let ReferenceSpec::JointElliptic(j) = &mut expected.reference {
            j.alpha = 0.25;
        }
        expected.description = "a = b".into();
        assert_same(&expected, &r);

        let r = set(&s, &["duration_s=inf"]).unwrap();
        assert_eq!(r.duration_s, f64::INFINITY);
    }

    #[test]
    fn fault_table_keys_are_overridden() {
        let s = with_faults();
        let r = set(&s, &["fault[0].mass=1.5"]).unwrap();
        assert_eq!(
            r.faults[0],
            faults::parse_inject("payload:mass=1.5,at=3", s.seed).unwrap()
        );
        assert_eq!(r.faults[1], s.faults[1]);
        // A key of the kind the table leaves out.
        let r = set(&s, &["fault[0].com=0.1", "fault[1].end=3.5"]).unwrap();
        assert_eq!(
            r.faults[0],
            faults::parse_inject("payload:mass=2.5,at=3,com=0.1", s.seed).unwrap()
        );
        assert_eq!(r.faults[1].interval(), (2.0, 3.5));
        // The fault grammar's own check, naming the key.
        let e = set(&s, &["fault[0].mass=100"]).unwrap_err();
        assert_eq!(e.key, "fault[0].mass", "{e}");
        assert!(
            e.message.contains("(given by --set fault[0].mass=100)"),
            "{e}"
        );
        let e = set(&s, &["fault[0].at=9"]).unwrap_err();
        assert_eq!(e.key, "fault[0]", "{e}");
        assert!(
            e.message.contains("after the end of the run")
                && e.message.ends_with("(given by --set fault[0].at=9)"),
            "{e}"
        );
    }

    #[test]
    fn override_errors_name_the_key() {
        let plain = built_in(1);
        let faulty = with_faults();
        let cases: [(&Scenario, &str, &str, &str, &str); 11] = [
            (
                &plain,
                "controller.ansmc.etaa=10",
                "--set",
                "controller.ansmc.etaa",
                "no such key; accepted in [controller.ansmc]: d, eta, friction_epsilon, \
                 friction_feedforward, gravity_feedforward, lambda",
            ),
            (
                &plain,
                "bogus=1",
                "--set",
                "bogus",
                "accepted at the top level: controller, description, dt_s, duration_s, fault,",
            ),
            (
                &faulty,
                "fault[0].masss=1",
                "--set",
                "fault[0].masss",
                "accepted in fault[0]: at, com, inertia, kind, mass",
            ),
            (
                &faulty,
                "fault[2].mass=1",
                "--set",
                "fault[2].mass",
                "index 2 is out of range: fault has 2 entries (accepted fault[0] to fault[1])",
            ),
            (
                &plain,
                "fault[0].mass=1",
                "--set",
                "fault[0].mass",
                "out of range: the scenario has no fault entries",
            ),
            (
                &plain,
                "controller.smc.k[6]=1",
                "--set",
                "controller.smc.k[6]",
                "out of range",
            ),
            (
                &plain,
                "dt_s[0]=1",
                "--set",
                "dt_s[0]",
                "dt_s is a number, not an array",
            ),
            (
                &plain,
                "dt_s.x=1",
                "--set",
                "dt_s.x",
                "dt_s is a number, not a table",
            ),
            (
                &plain,
                "dt_s=\"x\"",
                "scenarios/joint-uncertain.toml",
                "dt_s",
                "invalid type: string \"x\", expected f64 (given by --set dt_s=\"x\")",
            ),
            (
                &plain,
                "controller.kind=pid",
                "scenarios/joint-uncertain.toml",
                "controller.kind",
                "unknown variant `pid`",
            ),
            (
                &plain,
                "plant.disturbance=3",
                "scenarios/joint-uncertain.toml",
                "plant.disturbance",
                "wanted string or table (given by --set plant.disturbance=3)",
            ),
        ];
        let mut failures = Vec::new();
        for (s, text, file, key, needle) in cases {
            match set(s, &[text]) {
                Ok(_) => failures.push(format!("{text}: accepted")),
                Err(e) => {
                    if e.key != key
                        || e.file != Path::new(file)
                        || !e.message.contains(needle)
                        || e.message.contains("(line ")
                    {
                        failures.push(format!(
                            "{text}: expected {file}, {key}, {needle:?}; got {e}"
                        ));
                    }
                }
            }
        }
        assert!(failures.is_empty(), "{}", failures.join("\n"));
    }

    #[test]
    fn out_of_range_values_give_the_loaders_error() {
        let s = built_in(1);
        for (text, key, needle) in [
            (
                "dt_s=-0.001",
                "dt_s",
                "-0.001 is out of range: accepted > 0 and <= 0.01 s",
            ),
            (
                "plant.delta_m=-5",
                "plant.delta_m",
                "accepted -0.9 < delta_m <= 10",
            ),
            (
                "controller.ansmc.eta=0",
                "controller.ansmc.eta",
                "accepted a finite number > 0",
            ),
            (
                "realtime.priority_plant=0",
                "realtime.priority_plant",
                "accepted 1..=99",
            ),
            ("duration_s=0", "duration_s", "accepted > 0 s"),
        ] {
            let e = set(&s, &[text]).unwrap_err();
            assert_eq!(e.key, key, "{e}");
            assert_eq!(e.file, s.path, "{e}");
            assert!(e.message.contains(needle), "{e}");
            assert!(
                e.message.contains(&format!("(given by --set {text})")),
                "{e}"
            );
        }
    }

    #[test]
    fn set_syntax() {
        for (text, key, value) in [
            (
                "plant.delta_m=0.1",
                "plant.delta_m",
                toml::Value::Float(0.1),
            ),
            ("seed = 7", "seed", toml::Value::Integer(7)),
            (
                "realtime.pin=false",
                "realtime.pin",
                toml::Value::Boolean(false),
            ),
            (
                "controller.kind=smc",
                "controller.kind",
                toml::Value::String("smc".into()),
            ),
            (
                "description=\"x=y\"",
                "description",
                toml::Value::String("x=y".into()),
            ),
            (
                "description=x=y",
                "description",
                toml::Value::String("x=y".into()),
            ),
            (
                "description=",
                "description",
                toml::Value::String(String::new()),
            ),
            (
                "fault[0].value=nan",
                "fault[0].value",
                toml::Value::Float(f64::NAN),
            ),
            (
                "controller.smc.k=[1,2,3,4,5,6]",
                "controller.smc.k",
                toml::Value::Array((1..=6).map(toml::Value::Integer).collect()),
            ),
        ] {
            let (k, v) = parse_set(text, "--set").unwrap();
            assert_eq!(k, key);
            // NaN != NaN: compare the TOML text.
            assert_eq!(v.to_string(), value.to_string(), "{text}");
        }
        for (text, key) in [
            ("controller.ansmc.eta", "controller.ansmc.eta"),
            ("=10", "=10"),
            (" =10", " =10"),
            ("controller..eta=10", "controller..eta"),
            ("controller.ansmc.=10", "controller.ansmc."),
            ("fault[x].mass=1", "fault[x].mass"),
            ("fault[0.mass=1", "fault[0.mass"),
            ("fault[].mass=1", "fault[].mass"),
            ("fault[0]x.mass=1", "fault[0]x.mass"),
            (
                "fault[99999999999999999999999].mass=1",
                "fault[99999999999999999999999].mass",
            ),
            ("plant delta_m=1", "plant delta_m"),
            ("plant.délta=1", "plant.délta"),
        ] {
            let e = parse_set(text, "--set").unwrap_err();
            assert_eq!(e.file, Path::new("--set"), "{e}");
            assert_eq!(e.key, key, "{e}");
            assert!(
                e.message
                    .contains("KEY=VALUE, e.g. controller.ansmc.eta=10"),
                "{e}"
            );
        }
    }

    #[test]
    fn odd_overrides_do_not_panic() {
        let plain = built_in(2);
        let faulty = with_faults();
        let values = [
            "1",
            "-1",
            "1e400",
            "nan",
            "-inf",
            "\"\"",
            "[]",
            "[1, \"a\"]",
            "{}",
            "{a = 1}",
            "[[1]]",
            "1979-05-27",
            "true",
            "x",
            "[{kind = \"payload\", mass = 1}]",
        ];
        let keys = [
            "name",
            "seed",
            "duration_s",
            "dt_s",
            "reference",
            "reference.kind",
            "plant",
            "plant.initial_q",
            "model",
            "model.ke",
            "controller.ansmc.d[0]",
            "realtime",
            "realtime.core_plant",
            "fault",
            "fault[0]",
            "fault[0].kind",
            "fault[1].at",
        ];
        // Deep nesting: refused or taken as a string, never a crash.
        for deep in [
            "[".repeat(100_000),
            format!("{}{}", "[".repeat(200), "]".repeat(200)),
        ] {
            let parsed = parse_set(&format!("seed={deep}"), "--set");
            if let Ok(sets) = parsed {
                let _ = plain.with_overrides(&[sets], "--set");
            }
        }
        for s in [&plain, &faulty] {
            for k in keys {
                for v in values {
                    if let Ok(sets) = parse_set(&format!("{k}={v}"), "--set") {
                        let _ = s.with_overrides(&[sets], "--set");
                    }
                }
            }
        }
    }

    #[test]
    fn handoff_modes_parse_and_timed_poll_checks_its_layout() {
        let s = Scenario::from_toml(
            "duration_s = 1.0\n[reference]\nkind = \"joint-elliptic\"\n",
            Path::new("h.toml"),
        )
        .unwrap();
        assert_eq!(s.realtime.handoff, Handoff::EventSemaphore);
        assert_eq!(s.realtime.cores(Handoff::Event), [1, 1, 1]);
        assert_eq!(s.realtime.cores(Handoff::EventSemaphore), [1, 1, 1]);
        assert_eq!(s.realtime.cores(Handoff::TimedPoll), [1, 0, 1]);
        for h in Handoff::ALL {
            assert_eq!(Handoff::from_name(h.name()), Some(h));
            let t = set(&s, &[&format!("realtime.handoff=\"{}\"", h.name())]).unwrap();
            assert_eq!(t.realtime.handoff, h);
        }
        let e = set(&s, &["realtime.handoff=\"poll\""]).unwrap_err();
        assert!(e.message.contains("timed-poll"), "{e}");
        assert!(e.message.contains("event-semaphore"), "{e}");
        // The default layout passes; a poll window of a period, a shared plant and controller
        // core, or a poller above the supervisor on its core do not.
        let tp = set(&s, &["realtime.handoff=\"timed-poll\""]).unwrap();
        tp.validate_poll().unwrap();
        for (text, key, needle) in [
            (
                "realtime.poll_window_us=1000",
                "realtime.poll_window_us",
                "less than one period",
            ),
            (
                "realtime.poll_lead_us=0",
                "realtime.poll_lead_us",
                "accepted 1..1000",
            ),
            (
                "realtime.poll_offset_us=1000",
                "realtime.poll_offset_us",
                "accepted 0..1000",
            ),
            (
                "realtime.core_supervisor=0",
                "realtime.core_plant",
                "different cores",
            ),
            (
                "realtime.priority_controller=90",
                "realtime.priority_controller",
                "below",
            ),
        ] {
            let e = set(&tp, &[text]).unwrap_err();
            assert_eq!(e.key, key, "{e}");
            assert!(e.message.contains(needle), "{e}");
            // The same values are fine for the event mode.
            set(&s, &["realtime.handoff=\"event\"", text]).unwrap();
        }
    }
}
