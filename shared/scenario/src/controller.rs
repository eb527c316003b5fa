//! The controller section (`[controller]`): which law runs ([`ControllerChoice`]) and the gains
//! of each (`[controller.ansmc]`, `[controller.smc]`, `[controller.pd]`), with the per-joint
//! gain type [`JointGains`] they share.

use puma_messages::ControllerKind;
use puma_model::{Vec6, N_JOINTS};
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};
use std::fmt;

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

#[cfg(test)]
mod tests {
    use crate::test_support::{parse, MINIMAL};
    use crate::*;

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
}
