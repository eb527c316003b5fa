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

use crate::law::{sliding_surface, ControlLaw, ControlOutput};
use nalgebra::{Cholesky, SMatrix, SVector};
use puma_model::dynamics::mass_matrix;
use puma_model::integrator::JointState;
use puma_model::trajectory::ReferenceSample;
use puma_model::{Puma560, Vec6, N_JOINTS};
use puma_runtime::messages::ControllerKind;
use puma_runtime::scenario::AnsmcGains;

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
        }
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
        let u_eq = self.weights * e_t + self.bias;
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
