//! The reference section (`[reference]`): the trajectory of the run, `joint-elliptic` or
//! `butterfly`, every field defaulting to docs/paper.md's value.

use puma_model::kinematics::{IkBranch, Sign};
use puma_model::trajectory::{Butterfly, JointElliptic, Reference};
use puma_model::N_JOINTS;
use serde::{Deserialize, Deserializer, Serialize};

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
