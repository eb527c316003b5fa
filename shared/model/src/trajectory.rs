//! Reference trajectories of section 4: the joint-space elliptic point-to-point motion (eq. 31)
//! and the Cartesian "butterfly" (eq. 32) through closed-form inverse kinematics.

use crate::kinematics::{wrist_centre_ik, wrist_kinematics, IkBranch, IkError};
use crate::model::Puma560;
use crate::{Vec3, Vec6};
use core::f64::consts::PI;
use serde::{Deserialize, Serialize};

/// One sample of a reference: desired joint position, velocity and acceleration, and for a
/// Cartesian reference the desired wrist centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceSample {
    /// q_d, rad.
    pub q: Vec6,
    /// qd_d, rad/s.
    pub qd: Vec6,
    /// qdd_d, rad/s^2.
    pub qdd: Vec6,
    /// Desired wrist centre in the base frame, m (Cartesian references only).
    pub cartesian: Option<Vec3>,
}

/// Why a reference could not be evaluated.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// The Cartesian point has no inverse-kinematics solution.
    #[error("at t = {t:.4} s the butterfly point is unreachable: {source}")]
    Unreachable {
        /// Time of the sample, s.
        t: f64,
        /// Why.
        source: IkError,
    },
    /// The Jacobian of the wrist centre is singular there.
    #[error("at t = {t:.4} s the arm is at a wrist-centre singularity")]
    Singular {
        /// Time of the sample, s.
        t: f64,
    },
}

/// The elliptic point-to-point motion of eq. 31 (Biagiotti & Melchiorri), per joint:
/// `q(t) = (qf - q0)/2 (1 - cos(phi) / sqrt(1 - alpha sin^2(phi))) + q0`,
/// `phi = pi (t - t0) / T`, held at `q0` before `t0` and at `qf` after `t0 + T`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointElliptic {
    /// Start position, rad.
    pub q0: [f64; 6],
    /// Final position, rad.
    pub qf: [f64; 6],
    /// Shape parameter, `0 < alpha < 1`.
    pub alpha: f64,
    /// Start of the motion, s.
    pub t0_s: f64,
    /// Duration of the motion `T`, s.
    pub period_s: f64,
}

impl Default for JointElliptic {
    /// The values of docs/paper.md.
    fn default() -> Self {
        JointElliptic {
            q0: [0.0; 6],
            qf: [1.0, 0.6, -0.8, 1.0, 0.8, 1.0],
            alpha: 0.5,
            t0_s: 0.5,
            period_s: 4.0,
        }
    }
}

impl JointElliptic {
    /// Evaluate q_d, qd_d, qdd_d at `t` (analytic derivatives).
    pub fn sample(&self, t: f64) -> ReferenceSample {
        let q0 = Vec6::from(self.q0);
        let delta_half = (Vec6::from(self.qf) - q0) * 0.5;
        let tau = (t - self.t0_s) / self.period_s;
        if tau <= 0.0 {
            return ReferenceSample {
                q: q0,
                qd: Vec6::zeros(),
                qdd: Vec6::zeros(),
                cartesian: None,
            };
        }
        if tau >= 1.0 {
            return ReferenceSample {
                q: Vec6::from(self.qf),
                qd: Vec6::zeros(),
                qdd: Vec6::zeros(),
                cartesian: None,
            };
        }
        let a = self.alpha;
        let w = PI / self.period_s;
        let (s, c) = (PI * tau).sin_cos();
        let d = 1.0 - a * s * s;
        let sqrt_d = d.sqrt();
        let pos = 1.0 - c / sqrt_d;
        let vel = (1.0 - a) * s / (d * sqrt_d) * w;
        let acc = (1.0 - a) * c * (1.0 + 2.0 * a * s * s) / (d * d * sqrt_d) * w * w;
        ReferenceSample {
            q: q0 + delta_half * pos,
            qd: delta_half * vel,
            qdd: delta_half * acc,
            cartesian: None,
        }
    }
}

/// The butterfly of eq. 32 in the x-y plane at a constant height, tracked by the wrist centre
/// with `q4..q6 = 0`:
/// `x = scale cos(s) rho(s) + centre_x`, `y = scale sin(s) rho(s) + centre_y`,
/// `rho(s) = e^cos(s) - 2 cos(4 s) - sin^5(s / 12)`, `s = rate * t`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Butterfly {
    /// Size of the curve, m (0.02 in eq. 32).
    pub scale_m: f64,
    /// Centre x in the base frame, m (0.35).
    pub centre_x_m: f64,
    /// Centre y in the base frame, m (0.2).
    pub centre_y_m: f64,
    /// Height above the shoulder (the pedestal `d1`), m (0.4326, i.e. 1.1044 m in the base
    /// frame).
    pub z_above_shoulder_m: f64,
    /// Curve parameter per second, rad/s (1 in eq. 32).
    pub rate_rad_per_s: f64,
    /// Inverse-kinematics branch (docs/paper.md: through q1..q3 = (0.871, 0.006, 0.143) at t = 0).
    #[serde(default)]
    pub branch: IkBranch,
}

impl Default for Butterfly {
    fn default() -> Self {
        Butterfly {
            scale_m: 0.02,
            centre_x_m: 0.35,
            centre_y_m: 0.2,
            z_above_shoulder_m: 0.4326,
            rate_rad_per_s: 1.0,
            branch: IkBranch::default(),
        }
    }
}

impl Butterfly {
    /// The desired wrist-centre position, velocity and acceleration at `t` (analytic).
    pub fn point(&self, model: &Puma560, t: f64) -> (Vec3, Vec3, Vec3) {
        let w = self.rate_rad_per_s;
        let s = w * t;
        let (ss, cs) = s.sin_cos();
        let u = s / 12.0;
        let (su, cu) = u.sin_cos();
        let e = cs.exp();
        let (s4, c4) = (4.0 * s).sin_cos();
        let su2 = su * su;
        let su4 = su2 * su2;
        let rho = e - 2.0 * c4 - su4 * su;
        let rho_1 = -ss * e + 8.0 * s4 - 5.0 * su4 * cu / 12.0;
        let rho_2 =
            e * (ss * ss - cs) + 32.0 * c4 - 5.0 / 144.0 * (4.0 * su2 * su * cu * cu - su4 * su);
        let k = self.scale_m;
        let z = model.links[0].d + self.z_above_shoulder_m;
        let pos = Vec3::new(
            k * cs * rho + self.centre_x_m,
            k * ss * rho + self.centre_y_m,
            z,
        );
        let vel = Vec3::new(
            k * (-ss * rho + cs * rho_1),
            k * (cs * rho + ss * rho_1),
            0.0,
        ) * w;
        let acc = Vec3::new(
            k * (-cs * rho - 2.0 * ss * rho_1 + cs * rho_2),
            k * (-ss * rho + 2.0 * cs * rho_1 + ss * rho_2),
            0.0,
        ) * (w * w);
        (pos, vel, acc)
    }

    /// q_d from inverse kinematics, qd_d = J^-1 x_dot, qdd_d = J^-1 (x_ddot - J_dot qd_d).
    pub fn sample(&self, model: &Puma560, t: f64) -> Result<ReferenceSample, TrajectoryError> {
        let (p, v, a) = self.point(model, t);
        let q123 = wrist_centre_ik(model, &p, self.branch)
            .map_err(|source| TrajectoryError::Unreachable { t, source })?;
        let jac = wrist_kinematics(model, &q123, &Vec3::zeros()).jacobian;
        let lu = jac.lu();
        let qd123 = lu.solve(&v).ok_or(TrajectoryError::Singular { t })?;
        let jdot_qd = wrist_kinematics(model, &q123, &qd123).jdot_qd;
        let qdd123 = lu
            .solve(&(a - jdot_qd))
            .ok_or(TrajectoryError::Singular { t })?;
        let lift = |x: Vec3| Vec6::new(x.x, x.y, x.z, 0.0, 0.0, 0.0);
        Ok(ReferenceSample {
            q: lift(q123),
            qd: lift(qd123),
            qdd: lift(qdd123),
            cartesian: Some(p),
        })
    }
}

/// A reference trajectory of either kind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reference {
    /// Joint-space elliptic motion (eq. 31).
    JointElliptic(JointElliptic),
    /// Cartesian butterfly (eq. 32).
    Butterfly(Butterfly),
}

impl Reference {
    /// Evaluate the reference at `t` (s of simulated time).
    pub fn sample(&self, model: &Puma560, t: f64) -> Result<ReferenceSample, TrajectoryError> {
        match self {
            Reference::JointElliptic(j) => Ok(j.sample(t)),
            Reference::Butterfly(b) => b.sample(model, t),
        }
    }

    /// Whether the reference is given in Cartesian space.
    pub fn is_cartesian(&self) -> bool {
        matches!(self, Reference::Butterfly(_))
    }
}
