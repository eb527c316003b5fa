//! Classical sliding-mode control (eq. 30) on the nominal model:
//! `u = K^-1 (h_hat + M_hat (qdd_d + Lambda ed)) + K' sign(sigma)`, `sigma = ed + Lambda e`,
//! `e = q_d - q`. With this sign convention for `e` the switching term is `+K' sign(sigma)`
//! (docs/paper.md: the printed minus sign goes with `e = q - q_d`).

use crate::law::{sliding_surface, ControlLaw, ControlOutput};
use puma_messages::ControllerKind;
use puma_model::dynamics::dynamics_terms;
use puma_model::integrator::JointState;
use puma_model::trajectory::ReferenceSample;
use puma_model::{Puma560, Vec6};
use puma_scenario::SmcGains;

/// The classical SMC.
#[derive(Debug, Clone, PartialEq)]
pub struct Smc {
    model: Puma560,
    lambda: Vec6,
    k_switch: Vec6,
}

impl Smc {
    /// A controller on the nominal `model` with `gains`.
    pub fn new(model: Puma560, gains: &SmcGains) -> Self {
        Smc {
            model,
            lambda: gains.lambda.vector(),
            k_switch: gains.k.vector(),
        }
    }
}

/// `sign(x)` with `sign(0) = 0`.
#[inline]
fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

impl ControlLaw for Smc {
    /// Memoryless: `seq` is not used.
    fn compute(
        &mut self,
        _seq: u64,
        state: &JointState,
        reference: &ReferenceSample,
    ) -> ControlOutput {
        let (_e, ed, sigma) = sliding_surface(state, reference, &self.lambda);
        let terms = dynamics_terms(&self.model, &state.q, &state.qd);
        let u_eq = (terms.bias + terms.mass * (reference.qdd + self.lambda.component_mul(&ed)))
            .component_div(self.model.input_gain());
        let corrective = Vec6::from_fn(|i, _| self.k_switch[i] * sign(sigma[i]));
        ControlOutput {
            voltage: u_eq + corrective,
            sigma,
            u_eq,
            corrective,
            weight_norm: 0.0,
        }
    }

    fn reset(&mut self) {}

    fn kind(&self) -> ControllerKind {
        ControllerKind::Smc
    }
}
