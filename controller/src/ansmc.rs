//! Adaptive neuro-sliding-mode control (eq. 5-14, the Yildiz–Šabanović–Abidi scheme), with the
//! choices of NOTES.md:
//! - `sigma = ed + alpha e` per joint (eq. 5 with relative degree 2), `e = q_d - q`;
//! - `GB = M_hat^-1 K`, a full 6x6 from the nominal model;
//! - `u = W e_t + w0 + (GB)^-1 D sigma` (eq. 10-11), `e_t = [e1, ed1, ..., e6, ed6]`;
//! - `sigma_dot` from the backward difference of sigma (model-free);
//! - forward-Euler weight update `W += Ts eta g e_t^T`, `w0 += Ts eta g` with
//!   `g = (GB)^T (sigma_dot + D sigma)` (eq. 13-14), weights starting at zero.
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
    sigma_prev: Option<Vec6>,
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

/// `e_t = [e1, ed1, ..., e6, ed6]` (eq. 2).
#[inline]
pub fn error_vector(e: &Vec6, ed: &Vec6) -> ErrorVector {
    ErrorVector::from_fn(|i, _| if i % 2 == 0 { e[i / 2] } else { ed[i / 2] })
}

impl ControlLaw for Ansmc {
    fn compute(&mut self, state: &JointState, reference: &ReferenceSample) -> ControlOutput {
        let (e, ed, sigma) = sliding_surface(state, reference, &self.lambda);
        let e_t = error_vector(&e, &ed);
        let sigma_dot = match self.sigma_prev {
            Some(prev) => (sigma - prev) / self.dt,
            None => Vec6::zeros(),
        };
        self.sigma_prev = Some(sigma);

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

        // Weight update (eq. 13-14): g = (GB)^T (sigma_dot + D sigma), GB^T = K M_hat^-1.
        let g = k.component_mul(&chol.solve(&(sigma_dot + d_sigma)));
        let step = (self.eta * self.dt).component_mul(&g);
        self.weights += step * e_t.transpose();
        self.bias += step;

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
