//! Adaptive neuro-sliding-mode control (eq. 5-14, the Yildiz–Šabanović–Abidi scheme), with the
//! choices docs/paper.md explains:
//! - `sigma = ed + alpha e` per joint (eq. 5 with relative degree 2), `e = q_d - q`;
//! - `GB = M_hat^-1 K`, a full 6x6 from the nominal model;
//! - `u = W e_t + w0 + (GB)^-1 D sigma` (eq. 10-11), `e_t = [e1, ed1, ..., e6, ed6]`;
//! - `sigma_dot` from the backward difference of sigma over the simulated time between the two
//!   states it compares, `(seq - seq_prev) Ts` (model-free; one `Ts` on consecutive ticks);
//! - forward-Euler weight update `W += Ts eta g e_t^T`, `w0 += Ts eta g` with
//!   `g = (GB)^T (sigma_dot + D sigma)` (eq. 13-14), weights starting at zero; its `Ts` is one
//!   tick whatever the gap (see [`Ansmc`]'s `compute`).
//!
//! On each tick the weights are updated with the newest `sigma_dot + D sigma` first, and the
//! command is then computed with the updated weights.
//!
//! Beyond the paper (issue 18, off by default): `[controller.ansmc] friction_feedforward` and
//! `gravity_feedforward` add the nominal model's drivetrain velocity torque (Coulomb and viscous
//! friction, back-EMF damping) and gravity torque, in volts, to `u_eq`
//! ([`model_feedforward`]; docs/paper.md, "Beyond the paper"). With both `none` (the default)
//! the law is the paper's, computed by exactly the same floating-point operations as before the
//! keys existed.

use crate::law::{sliding_surface, ControlLaw, ControlOutput};
use nalgebra::{Cholesky, SMatrix, SVector};
use puma_messages::ControllerKind;
use puma_model::dynamics::{gravity_torque, mass_matrix};
use puma_model::integrator::JointState;
use puma_model::model::Actuators;
use puma_model::trajectory::ReferenceSample;
use puma_model::{Puma560, Vec6, N_JOINTS};
use puma_scenario::AnsmcGains;
pub use puma_scenario::{FrictionFeedforward, GravityFeedforward};

/// Number of ADALINE inputs: `e_t = [e1, ed1, ..., e6, ed6]`.
pub const N_INPUTS: usize = 2 * N_JOINTS;

/// The ADALINE input vector.
pub type ErrorVector = SVector<f64, N_INPUTS>;
/// The ADALINE weights, one row per joint (eq. 11).
pub type Weights = SMatrix<f64, N_JOINTS, N_INPUTS>;

/// The ANSMC controller state.
#[derive(Debug, Clone, PartialEq)]
pub struct Ansmc {
    model: Puma560,
    lambda: Vec6,
    d: Vec6,
    eta: Vec6,
    dt: f64,
    weights: Weights,
    bias: Vec6,
    /// The `seq` and `sigma` of the newest state learnt from.
    sigma_prev: Option<(u64, Vec6)>,
    /// Beyond the paper: the friction feed-forward (`None`: the paper's law).
    friction: FrictionFeedforward,
    /// Width of the smooth Coulomb sign, rad/s.
    friction_epsilon: Vec6,
    /// Beyond the paper: the gravity feed-forward (`None`: the paper's law).
    gravity: GravityFeedforward,
}

impl Ansmc {
    /// A controller on the nominal `model` with `gains`, called every `dt` seconds.
    pub fn new(model: Puma560, gains: &AnsmcGains, dt: f64) -> Self {
        Ansmc {
            model,
            lambda: gains.lambda.vector(),
            d: gains.d.vector(),
            eta: gains.eta.vector(),
            dt,
            weights: Weights::zeros(),
            bias: Vec6::zeros(),
            sigma_prev: None,
            friction: gains.friction_feedforward,
            friction_epsilon: gains.friction_epsilon.vector(),
            gravity: gains.gravity_feedforward,
        }
    }

    /// The friction feed-forward this controller adds to `u_eq` (`None`: the paper's law).
    pub fn friction_feedforward(&self) -> FrictionFeedforward {
        self.friction
    }

    /// The gravity feed-forward this controller adds to `u_eq` (`None`: the paper's law).
    pub fn gravity_feedforward(&self) -> GravityFeedforward {
        self.gravity
    }

    /// The ADALINE weights `W` (6 x 12).
    pub fn weights(&self) -> &Weights {
        &self.weights
    }

    /// The ADALINE biases `w0`.
    pub fn biases(&self) -> &Vec6 {
        &self.bias
    }

    /// Frobenius norm of `[W w0]`.
    pub fn weight_norm(&self) -> f64 {
        (self.weights.norm_squared() + self.bias.norm_squared()).sqrt()
    }
}

/// `sigma_dot` as the backward difference of sigma between two states `steps` ticks of `dt`
/// apart: `(sigma - prev) / (steps dt)`. On consecutive ticks (`steps == 1`) this is exactly
/// `(sigma - prev) / dt`, the same floating-point operations as before the gap was taken into
/// account.
#[inline]
pub fn sigma_rate(sigma: &Vec6, prev: &Vec6, steps: u64, dt: f64) -> Vec6 {
    if steps == 1 {
        (sigma - prev) / dt
    } else {
        (sigma - prev) / (steps as f64 * dt)
    }
}

/// The smooth sign `tanh(v_i / epsilon_i)`, per joint.
#[inline]
pub fn smooth_sign(v: &Vec6, epsilon: &Vec6) -> Vec6 {
    Vec6::from_fn(|i, _| (v[i] / epsilon[i]).tanh())
}

/// The nominal Coulomb torque of eq. 19-20 for a sign `s_i` in `[-1, 1]` (`sign v_i`, or its
/// smooth version): `s_i |G_i| Tc+_i` for `s_i > 0`, `-s_i |G_i| Tc-_i` for `s_i < 0`
/// (`Tc-_i < 0`), 0 for `s_i = 0`, N m. With the exact sign it is `Actuators::friction`'s
/// Coulomb term.
#[inline]
pub fn coulomb_torque(actuators: &Actuators, s: &Vec6) -> Vec6 {
    Vec6::from_fn(|i, _| {
        if s[i] > 0.0 {
            s[i] * actuators.coulomb_pos[i]
        } else if s[i] < 0.0 {
            -s[i] * actuators.coulomb_neg[i]
        } else {
            0.0
        }
    })
}

/// The nominal drivetrain velocity torque of eq. 18-20 with the Coulomb sign smoothed:
/// `f_eps(v) = (G^2 B + G^2 Km Ke / Ra) v + |G| Tc(tanh(v / epsilon))` ([`coulomb_torque`]),
/// N m. As `epsilon -> 0` it tends to `Actuators::velocity_torque` (the exact sign).
#[inline]
pub fn smooth_velocity_torque(actuators: &Actuators, v: &Vec6, epsilon: &Vec6) -> Vec6 {
    (actuators.viscous + actuators.back_emf).component_mul(v)
        + coulomb_torque(actuators, &smooth_sign(v, epsilon))
}

/// The feed-forward torque beyond the paper (issue 18; docs/paper.md, "Beyond the paper"),
/// N m: the nominal drivetrain velocity torque `f(v) = (G^2 B + G^2 Km Ke / Ra) v + |G| Tc(.)`
/// (eq. 18-20: viscous friction, back-EMF damping, Coulomb friction) as `friction` says
/// - `none`: 0 (the paper's law);
/// - `model`: `f(qd)` at the measured velocity, Coulomb by `sign qd` (`Actuators::velocity_torque`);
/// - `smooth`: `f_eps(qd)`, the Coulomb sign smoothed to `tanh(qd / epsilon)`;
/// - `desired`: `f_eps(qd_d)` at the desired velocity: no measured-velocity switching;
///
/// plus, with `gravity = desired`, the nominal gravity torque `g_hat(q_d)` at the desired
/// position.
#[inline]
pub fn feedforward_torque(
    friction: FrictionFeedforward,
    gravity: GravityFeedforward,
    model: &Puma560,
    state: &JointState,
    reference: &ReferenceSample,
    epsilon: &Vec6,
) -> Vec6 {
    let a = &model.actuators;
    let f = match friction {
        FrictionFeedforward::None => Vec6::zeros(),
        FrictionFeedforward::Model => a.velocity_torque(&state.qd),
        FrictionFeedforward::Smooth => smooth_velocity_torque(a, &state.qd, epsilon),
        FrictionFeedforward::Desired => smooth_velocity_torque(a, &reference.qd, epsilon),
    };
    match gravity {
        GravityFeedforward::None => f,
        GravityFeedforward::Desired => f + gravity_torque(model, &reference.q),
    }
}

/// The feed-forward voltage added to the ADALINE's `u_eq` (eq. 11) beyond the paper: the
/// torque of [`feedforward_torque`] through the input gain, `K^-1 (f + g_hat)`, V.
#[inline]
pub fn model_feedforward(
    friction: FrictionFeedforward,
    gravity: GravityFeedforward,
    model: &Puma560,
    state: &JointState,
    reference: &ReferenceSample,
    epsilon: &Vec6,
) -> Vec6 {
    feedforward_torque(friction, gravity, model, state, reference, epsilon)
        .component_div(model.input_gain())
}

/// `e_t = [e1, ed1, ..., e6, ed6]` (eq. 2).
#[inline]
pub fn error_vector(e: &Vec6, ed: &Vec6) -> ErrorVector {
    ErrorVector::from_fn(|i, _| if i % 2 == 0 { e[i / 2] } else { ed[i / 2] })
}

impl ControlLaw for Ansmc {
    /// One ANSMC step on state `seq`.
    ///
    /// `sigma_dot` is the change of sigma since the previous state learnt from, divided by the
    /// simulated time between the two, `(seq - seq_prev) Ts`: after skipped ticks (a host stall)
    /// or a missed state it is the mean rate over the gap rather than the whole gap's change
    /// taken as one tick's, which kicked the weights after every stall.
    ///
    /// The `Ts` of the weight update (eq. 13-14) stays one tick, gap or not. It is not the
    /// `dt` of `sigma_dot` but the forward-Euler step of the adaptation law, and `eta Ts` is the
    /// learning rate of one update: the stability limit (`crate::stability`,
    /// `Ts eta h^2 (1 + Ts D) < 2`) bounds that per-update gain, and one update is made per
    /// state seen. Scaling it by the gap `n` would multiply the gain by `n` (on
    /// `joint-uncertain`, eta = 20 against a one-tick limit of 32.8, a gap of two ticks is
    /// already past it), and would stretch one sample over ticks the controller never saw. So
    /// the weights learn nothing during a gap (as the command, they are held) and take one
    /// ordinary step on the first state after it.
    ///
    /// A `seq` not greater than the previous one (a repeated or older state) updates nothing:
    /// neither the weights nor the previous sigma; the command is that of the current weights.
    fn compute(
        &mut self,
        seq: u64,
        state: &JointState,
        reference: &ReferenceSample,
    ) -> ControlOutput {
        let (e, ed, sigma) = sliding_surface(state, reference, &self.lambda);
        let e_t = error_vector(&e, &ed);
        // None: an old state, nothing to learn from.
        let sigma_dot = match self.sigma_prev {
            Some((prev_seq, prev)) if seq > prev_seq => {
                Some(sigma_rate(&sigma, &prev, seq - prev_seq, self.dt))
            }
            Some(_) => None,
            None => Some(Vec6::zeros()),
        };
        if sigma_dot.is_some() {
            self.sigma_prev = Some((seq, sigma));
        }

        let m_hat = mass_matrix(&self.model, &state.q);
        let Some(chol) = Cholesky::new(m_hat) else {
            // Only a non-finite state gets here: send nothing that could move the arm.
            return ControlOutput {
                voltage: Vec6::zeros(),
                sigma,
                u_eq: Vec6::zeros(),
                corrective: Vec6::zeros(),
                weight_norm: self.weight_norm(),
            };
        };
        let k = self.model.input_gain();
        let d_sigma = self.d.component_mul(&sigma);

        // Weight update (eq. 13-14): g = (GB)^T (sigma_dot + D sigma), GB^T = K M_hat^-1; one
        // tick's Ts, whatever the gap sigma_dot was measured over (see above).
        if let Some(sigma_dot) = sigma_dot {
            let g = k.component_mul(&chol.solve(&(sigma_dot + d_sigma)));
            let step = (self.eta * self.dt).component_mul(&g);
            self.weights += step * e_t.transpose();
            self.bias += step;
        }

        // Control (eq. 10-11): u = W e_t + w0 + (GB)^-1 D sigma, (GB)^-1 = K^-1 M_hat.
        let mut u_eq = self.weights * e_t + self.bias;
        if self.friction != FrictionFeedforward::None || self.gravity != GravityFeedforward::None {
            // Beyond the paper (issue 18): the model's feed-forward, part of u_eq. Skipped
            // altogether by the paper's law, whose numbers stay bit for bit.
            u_eq += model_feedforward(
                self.friction,
                self.gravity,
                &self.model,
                state,
                reference,
                &self.friction_epsilon,
            );
        }
        let corrective = (m_hat * d_sigma).component_div(k);
        ControlOutput {
            voltage: u_eq + corrective,
            sigma,
            u_eq,
            corrective,
            weight_norm: self.weight_norm(),
        }
    }

    fn reset(&mut self) {
        self.weights = Weights::zeros();
        self.bias = Vec6::zeros();
        self.sigma_prev = None;
    }

    fn kind(&self) -> ControllerKind {
        ControllerKind::Ansmc
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ff(friction: FrictionFeedforward, gravity: GravityFeedforward, qd: f64, qd_d: f64) -> Vec6 {
        let model = Puma560::plant();
        let state = JointState {
            q: Vec6::repeat(0.2),
            qd: Vec6::repeat(qd),
        };
        let reference = ReferenceSample {
            q: Vec6::repeat(0.3),
            qd: Vec6::repeat(qd_d),
            qdd: Vec6::zeros(),
            cartesian: None,
        };
        model_feedforward(
            friction,
            gravity,
            &model,
            &state,
            &reference,
            &Vec6::repeat(0.003),
        )
    }

    #[test]
    fn the_paper_law_adds_nothing() {
        assert_eq!(
            ff(
                FrictionFeedforward::None,
                GravityFeedforward::None,
                0.5,
                -0.5
            ),
            Vec6::zeros()
        );
    }

    #[test]
    fn model_is_the_nominal_velocity_torque_in_volts() {
        let model = Puma560::plant();
        let a = &model.actuators;
        for v in [-0.5, -1e-6, 0.0, 1e-6, 0.5] {
            let want = a
                .velocity_torque(&Vec6::repeat(v))
                .component_div(model.input_gain());
            assert_eq!(
                ff(FrictionFeedforward::Model, GravityFeedforward::None, v, 0.1),
                want,
                "qd = {v}"
            );
        }
        // The exact sign in coulomb_torque is Actuators::friction's Coulomb term.
        for v in [-0.5, 0.0, 0.5] {
            let s = Vec6::repeat(if v > 0.0 {
                1.0
            } else if v < 0.0 {
                -1.0
            } else {
                0.0
            });
            let coulomb = a.friction(&Vec6::repeat(v)) - a.viscous * v;
            assert!((coulomb_torque(a, &s) - coulomb).norm() < 1e-12, "qd = {v}");
        }
    }

    #[test]
    fn smooth_tends_to_model_and_is_continuous_at_rest() {
        let (m, s) = (FrictionFeedforward::Model, FrictionFeedforward::Smooth);
        let g = GravityFeedforward::None;
        // Far from rest (|qd| >> epsilon) tanh is 1 to double precision.
        assert!((ff(s, g, 0.5, 0.0) - ff(m, g, 0.5, 0.0)).norm() < 1e-9);
        assert!((ff(s, g, -0.5, 0.0) - ff(m, g, -0.5, 0.0)).norm() < 1e-9);
        // At rest: 0, and no step across it (the exact sign steps by |G| (Tc+ - Tc-) / K).
        assert_eq!(ff(s, g, 0.0, 0.0), Vec6::zeros());
        assert!(ff(s, g, 1e-9, 0.0).norm() < 1e-4);
        assert!(ff(m, g, 1e-9, 0.0).norm() > 0.1);
        assert_eq!(
            smooth_sign(&Vec6::repeat(0.003), &Vec6::repeat(0.003))[0],
            1f64.tanh()
        );
    }

    #[test]
    fn desired_uses_the_reference_only_and_gravity_the_desired_position() {
        let (d, g0, gd) = (
            FrictionFeedforward::Desired,
            GravityFeedforward::None,
            GravityFeedforward::Desired,
        );
        // Whatever the measured velocity: a function of the reference alone.
        assert_eq!(ff(d, g0, -3.0, 0.2), ff(d, g0, 3.0, 0.2));
        assert_eq!(
            ff(d, g0, 0.7, 0.2),
            ff(FrictionFeedforward::Smooth, g0, 0.2, 0.0)
        );
        let model = Puma560::plant();
        let g = gravity_torque(&model, &Vec6::repeat(0.3)).component_div(model.input_gain());
        assert_eq!(ff(FrictionFeedforward::None, gd, 0.1, 0.2), g);
        assert!((ff(d, gd, 0.1, 0.2) - ff(d, g0, 0.1, 0.2) - g).norm() < 1e-12);
    }
}
