//! The robot model the physics runs on: DH chain, link inertias and the actuator side, with every
//! derived constant precomputed so the hot functions only do arithmetic.

use crate::params::{LinkParams, MotorParams, GRAVITY, N_JOINTS, PUMA560_LINKS, PUMA560_MOTORS};
use crate::{Mat3, Vec3, Vec6};

/// Derived, per-link constants of the DH chain (link frame `{i}`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    /// DH `d`, m.
    pub d: f64,
    /// DH `a`, m.
    pub a: f64,
    /// cos(alpha).
    pub cos_alpha: f64,
    /// sin(alpha).
    pub sin_alpha: f64,
    /// Joint angle offset, rad.
    pub offset: f64,
    /// Joint limits `[lo, hi]`, rad.
    pub qlim: [f64; 2],
    /// Origin of `{i}` relative to `{i-1}`, in `{i}` coordinates: `(a, d sin alpha, d cos alpha)`.
    pub p_star: Vec3,
    /// Mass, kg.
    pub m: f64,
    /// Centre of mass in `{i}`, m.
    pub r: Vec3,
    /// Inertia about the centre of mass, `{i}` axes, kg m^2.
    pub inertia_com: Mat3,
    /// First moment of mass `m r`, kg m.
    pub first_moment: Vec3,
    /// Inertia about the origin of `{i}`, `{i}` axes: `I_com + m (|r|^2 E - r r^T)`, kg m^2.
    pub inertia_origin: Mat3,
}

impl Link {
    /// Precompute the constants of one link.
    pub fn new(p: &LinkParams) -> Self {
        let (sin_alpha, cos_alpha) = p.alpha.sin_cos();
        // Exact zeros for the usual +-pi/2 twists, so the structure of the chain stays exact.
        let cos_alpha = if cos_alpha.abs() < 1e-15 {
            0.0
        } else {
            cos_alpha
        };
        let sin_alpha = if sin_alpha.abs() < 1e-15 {
            0.0
        } else {
            sin_alpha
        };
        let r = Vec3::from(p.r);
        let inertia_com = Mat3::from_fn(|i, j| p.inertia[i][j]);
        let inertia_origin =
            inertia_com + (Mat3::identity() * r.norm_squared() - r * r.transpose()) * p.m;
        Link {
            d: p.d,
            a: p.a,
            cos_alpha,
            sin_alpha,
            offset: p.offset,
            qlim: p.qlim,
            p_star: Vec3::new(p.a, p.d * sin_alpha, p.d * cos_alpha),
            m: p.m,
            r,
            inertia_com,
            first_moment: r * p.m,
            inertia_origin,
        }
    }
}

/// The actuator side of each joint, on the link side, as the toolbox applies it plus the DC motor
/// of eq. 16-18.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuators {
    /// Reflected rotor inertia `G^2 Jm`, kg m^2 (added to the diagonal of M).
    pub armature: Vec6,
    /// Reflected viscous friction `G^2 B`, N m s/rad.
    pub viscous: Vec6,
    /// Reflected Coulomb friction for a positive joint velocity, `|G| Tc+`, N m (> 0).
    pub coulomb_pos: Vec6,
    /// Reflected Coulomb friction for a negative joint velocity, `|G| Tc-`, N m (< 0).
    pub coulomb_neg: Vec6,
    /// Back-EMF damping `G^2 Km Ke / Ra`, N m s/rad (eq. 18).
    pub back_emf: Vec6,
    /// Input gain `K = |G| Km / Ra`, N m/V (eq. 18), diagonal.
    pub gain: Vec6,
}

impl Actuators {
    /// The complete drivetrain of `links` driven by `motors`.
    pub fn new(links: &[LinkParams; N_JOINTS], motors: &MotorParams) -> Self {
        let f = |op: &dyn Fn(usize) -> f64| Vec6::from_fn(|i, _| op(i));
        Actuators {
            armature: f(&|i| links[i].g * links[i].g * links[i].jm),
            viscous: f(&|i| links[i].g * links[i].g * links[i].b),
            coulomb_pos: f(&|i| links[i].g.abs() * links[i].tc[0]),
            coulomb_neg: f(&|i| links[i].g.abs() * links[i].tc[1]),
            back_emf: f(&|i| links[i].g * links[i].g * motors.km[i] * motors.ke[i] / motors.ra[i]),
            gain: f(&|i| links[i].g.abs() * motors.km[i] / motors.ra[i]),
        }
    }

    /// Joint friction torque on the link side, `G^2 B qd + |G| Tc(sign qd)`; the Coulomb term is
    /// chosen by the sign of the joint velocity and is 0 at exactly zero velocity (eq. 19-20).
    #[inline]
    pub fn friction(&self, qd: &Vec6) -> Vec6 {
        Vec6::from_fn(|i, _| {
            let v = qd[i];
            let coulomb = if v > 0.0 {
                self.coulomb_pos[i]
            } else if v < 0.0 {
                self.coulomb_neg[i]
            } else {
                0.0
            };
            self.viscous[i] * v + coulomb
        })
    }

    /// Every velocity-dependent actuator torque inside `h`: friction plus back-EMF damping.
    #[inline]
    pub fn velocity_torque(&self, qd: &Vec6) -> Vec6 {
        self.friction(qd) + self.back_emf.component_mul(qd)
    }
}

/// Which parts of the model are active, matching the variants of the reference data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// Rigid body only: no rotor inertia, no friction, no motor electrics (refdata `rigid`).
    Rigid,
    /// The toolbox's complete mechanical model: rigid body + `G^2 Jm` + `G^2 B` + `|G| Tc`, no
    /// motor electrics (refdata `full`).
    Toolbox,
    /// The plant of the paper: `Toolbox` plus the DC motors (back-EMF damping, input gain).
    Plant,
}

/// The PUMA 560 as the physics and the controllers see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Puma560 {
    /// The DH chain with inertial constants.
    pub links: [Link; N_JOINTS],
    /// The actuator side.
    pub actuators: Actuators,
    /// Gravitational acceleration in the base frame, m/s^2.
    pub gravity: Vec3,
    /// The motor constants the actuators were built from.
    pub motors: MotorParams,
    /// Which variant this is.
    pub variant: Variant,
}

impl Default for Puma560 {
    /// The paper's plant: the complete toolbox model driven by the DC motors.
    fn default() -> Self {
        Self::plant()
    }
}

impl Puma560 {
    /// Build a model from raw parameters.
    pub fn from_params(
        links: &[LinkParams; N_JOINTS],
        motors: &MotorParams,
        variant: Variant,
    ) -> Self {
        let mut actuators = Actuators::new(links, motors);
        match variant {
            Variant::Rigid => {
                actuators.armature = Vec6::zeros();
                actuators.viscous = Vec6::zeros();
                actuators.coulomb_pos = Vec6::zeros();
                actuators.coulomb_neg = Vec6::zeros();
                actuators.back_emf = Vec6::zeros();
            }
            Variant::Toolbox => actuators.back_emf = Vec6::zeros(),
            Variant::Plant => {}
        }
        Puma560 {
            links: core::array::from_fn(|i| Link::new(&links[i])),
            actuators,
            gravity: Vec3::from(GRAVITY),
            motors: *motors,
            variant,
        }
    }

    /// The paper's plant (eq. 17-18): toolbox model plus DC motors with the default constants.
    pub fn plant() -> Self {
        Self::from_params(&PUMA560_LINKS, &PUMA560_MOTORS, Variant::Plant)
    }

    /// The plant with other motor constants (Km and Ra are low-confidence, see `params`).
    pub fn plant_with_motors(motors: &MotorParams) -> Self {
        Self::from_params(&PUMA560_LINKS, motors, Variant::Plant)
    }

    /// The refdata `rigid` variant.
    pub fn rigid() -> Self {
        Self::from_params(&PUMA560_LINKS, &PUMA560_MOTORS, Variant::Rigid)
    }

    /// The refdata `full` variant (toolbox mechanics, no motor electrics).
    pub fn toolbox() -> Self {
        Self::from_params(&PUMA560_LINKS, &PUMA560_MOTORS, Variant::Toolbox)
    }

    /// The same model without gravity.
    pub fn without_gravity(mut self) -> Self {
        self.gravity = Vec3::zeros();
        self
    }

    /// The input gain `K` (diagonal, N m/V) of eq. 18.
    #[inline]
    pub fn input_gain(&self) -> &Vec6 {
        &self.actuators.gain
    }

    /// Joint limits as `(lo, hi)` vectors, rad.
    pub fn joint_limits(&self) -> (Vec6, Vec6) {
        (
            Vec6::from_fn(|i, _| self.links[i].qlim[0]),
            Vec6::from_fn(|i, _| self.links[i].qlim[1]),
        )
    }
}
