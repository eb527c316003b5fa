//! The plant integrator: classic fixed-step RK4 of `M(q) qdd + h(q, qd) + d(t) = K V`.
//!
//! The voltage is held over the step (zero-order hold) and saturated at `|V_i| <= v_max` before
//! it reaches the motors; the disturbance torque `d(t)` is evaluated at the stage times. For the
//! uncertain cases of section 4 the plant scales `M` and `h` by `(1 + delta_m)` and
//! `(1 + delta_h)` while the controller keeps the nominal model.

use crate::dynamics::{dynamics_terms, solve_spd, DynamicsError};
use crate::model::Puma560;
use crate::params::{N_JOINTS, V_MAX};
use crate::Vec6;

/// Position and velocity of the six joints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointState {
    /// Joint positions, rad.
    pub q: Vec6,
    /// Joint velocities, rad/s.
    pub qd: Vec6,
}

impl JointState {
    /// At rest at `q`.
    pub fn at_rest(q: Vec6) -> Self {
        JointState {
            q,
            qd: Vec6::zeros(),
        }
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.q.iter().chain(self.qd.iter()).all(|x| x.is_finite())
    }
}

/// A disturbance torque `d(t)` on the joints, N m, evaluated at any time (s of simulated time).
pub trait Disturbance {
    /// `d(t)`.
    fn torque(&self, t: f64) -> Vec6;
}

/// No disturbance.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoDisturbance;

impl Disturbance for NoDisturbance {
    #[inline]
    fn torque(&self, _t: f64) -> Vec6 {
        Vec6::zeros()
    }
}

impl<F: Fn(f64) -> Vec6> Disturbance for F {
    #[inline]
    fn torque(&self, t: f64) -> Vec6 {
        self(t)
    }
}

/// The plant's dynamics: the true model, its parameter error and the amplifier limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantDynamics {
    /// The model the plant integrates (the nominal `M_hat`, `h_hat` before scaling).
    pub model: Puma560,
    /// Relative error of the mass matrix: the plant uses `M = (1 + delta_m) M_hat`.
    pub delta_m: f64,
    /// Relative error of `h`: the plant uses `h = (1 + delta_h) h_hat`.
    pub delta_h: f64,
    /// Voltage limit, V (`|V_i| <= v_max`).
    pub v_max: f64,
}

impl PlantDynamics {
    /// The nominal plant (no parameter error) with the paper's 40 V limit.
    pub fn nominal(model: Puma560) -> Self {
        PlantDynamics {
            model,
            delta_m: 0.0,
            delta_h: 0.0,
            v_max: V_MAX,
        }
    }

    /// Saturate a commanded voltage at `|V_i| <= v_max`; returns the applied voltage and which
    /// joints were clipped.
    #[inline]
    pub fn saturate(&self, v: &Vec6) -> (Vec6, [bool; N_JOINTS]) {
        let mut clipped = [false; N_JOINTS];
        let applied = Vec6::from_fn(|i, _| {
            clipped[i] = v[i].abs() > self.v_max;
            v[i].clamp(-self.v_max, self.v_max)
        });
        (applied, clipped)
    }

    /// Joint acceleration for a motor torque `tau_motor = K V` and a disturbance `d`:
    /// `qdd = ((1 + dM) M)^-1 (tau_motor - (1 + dh) h - d)` (eq. 17 with section 4's errors).
    #[inline]
    pub fn acceleration(
        &self,
        state: &JointState,
        tau_motor: &Vec6,
        disturbance: &Vec6,
    ) -> Result<Vec6, DynamicsError> {
        let terms = dynamics_terms(&self.model, &state.q, &state.qd);
        let rhs = tau_motor - terms.bias * (1.0 + self.delta_h) - disturbance;
        Ok(solve_spd(&terms.mass, &rhs)? / (1.0 + self.delta_m))
    }

    /// One classic RK4 step of length `dt` from time `t` with the *applied* (already saturated)
    /// voltage held over the step.
    pub fn rk4_step<D: Disturbance + ?Sized>(
        &self,
        state: &JointState,
        v_applied: &Vec6,
        disturbance: &D,
        t: f64,
        dt: f64,
    ) -> Result<JointState, DynamicsError> {
        let tau = self.model.actuators.gain.component_mul(v_applied);
        self.rk4_step_torque(state, &tau, disturbance, t, dt)
    }

    /// One RK4 step with the motor torque `tau` (N m, joint side) held over the step.
    pub fn rk4_step_torque<D: Disturbance + ?Sized>(
        &self,
        state: &JointState,
        tau: &Vec6,
        disturbance: &D,
        t: f64,
        dt: f64,
    ) -> Result<JointState, DynamicsError> {
        let half = 0.5 * dt;
        let f = |s: &JointState, time: f64| -> Result<(Vec6, Vec6), DynamicsError> {
            Ok((s.qd, self.acceleration(s, tau, &disturbance.torque(time))?))
        };
        let (k1q, k1v) = f(state, t)?;
        let s2 = JointState {
            q: state.q + k1q * half,
            qd: state.qd + k1v * half,
        };
        let (k2q, k2v) = f(&s2, t + half)?;
        let s3 = JointState {
            q: state.q + k2q * half,
            qd: state.qd + k2v * half,
        };
        let (k3q, k3v) = f(&s3, t + half)?;
        let s4 = JointState {
            q: state.q + k3q * dt,
            qd: state.qd + k3v * dt,
        };
        let (k4q, k4v) = f(&s4, t + dt)?;
        let sixth = dt / 6.0;
        Ok(JointState {
            q: state.q + (k1q + (k2q + k3q) * 2.0 + k4q) * sixth,
            qd: state.qd + (k1v + (k2v + k3v) * 2.0 + k4v) * sixth,
        })
    }
}
