//! The plant section (`[plant]`: parameter error, amplifier limit, disturbance, initial
//! position) and the model section (`[model]`: motor constants shared by plant and controller).

use puma_model::params::{MotorParams, PUMA560_MOTORS, V_MAX};
use puma_model::N_JOINTS;
use serde::{Deserialize, Serialize};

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
