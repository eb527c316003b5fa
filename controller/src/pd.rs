//! A proportional-derivative law on the joint errors, `v = kp (q_d - q) + kd (qd_d - qd)`
//! (element by element, in that order): not the paper's, but the built-in twin of
//! `python/examples/pd.py`. The two run the same operations on the same `f64`s, so in lock-step
//! they give the same run bit for bit, which shows that an external controller sees the same
//! data on the same ticks. It reports no sliding surface or parts (zeros), as the Python one.

use crate::law::{ControlLaw, ControlOutput};
use puma_messages::ControllerKind;
use puma_model::integrator::JointState;
use puma_model::trajectory::ReferenceSample;
use puma_model::Vec6;
use puma_scenario::PdGains;

/// The PD law.
#[derive(Debug, Clone, PartialEq)]
pub struct Pd {
    kp: Vec6,
    kd: Vec6,
}

impl Pd {
    /// A PD law with `gains`.
    pub fn new(gains: &PdGains) -> Self {
        Pd {
            kp: gains.kp.vector(),
            kd: gains.kd.vector(),
        }
    }
}

impl ControlLaw for Pd {
    /// Memoryless: `seq` is not used.
    fn compute(
        &mut self,
        _seq: u64,
        state: &JointState,
        reference: &ReferenceSample,
    ) -> ControlOutput {
        let e = reference.q - state.q;
        let ed = reference.qd - state.qd;
        ControlOutput {
            voltage: self.kp.component_mul(&e) + self.kd.component_mul(&ed),
            sigma: Vec6::zeros(),
            u_eq: Vec6::zeros(),
            corrective: Vec6::zeros(),
            weight_norm: 0.0,
        }
    }

    fn reset(&mut self) {}

    fn kind(&self) -> ControllerKind {
        ControllerKind::Pd
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pd_is_kp_e_plus_kd_ed_per_joint() {
        let gains = PdGains::default();
        let mut pd = Pd::new(&gains);
        let state = JointState {
            q: Vec6::from([0.1, -0.2, 0.3, 0.0, 0.5, -0.6]),
            qd: Vec6::from([1.0, 0.0, -1.0, 0.25, 0.0, 2.0]),
        };
        let reference = ReferenceSample {
            q: Vec6::from([0.0, 0.0, 0.5, 0.1, 0.5, 0.0]),
            qd: Vec6::zeros(),
            qdd: Vec6::zeros(),
            cartesian: None,
        };
        let out = pd.compute(0, &state, &reference);
        for i in 0..6 {
            let want = gains.kp.0[i] * (reference.q[i] - state.q[i])
                + gains.kd.0[i] * (reference.qd[i] - state.qd[i]);
            assert_eq!(out.voltage[i].to_bits(), want.to_bits(), "joint {i}");
        }
        assert_eq!(out.sigma, Vec6::zeros());
        assert_eq!(pd.kind(), ControllerKind::Pd);
    }
}
