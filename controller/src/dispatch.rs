//! Which control law a controller runs: either law behind [`ControlLaw`], dispatched
//! statically.

use crate::ansmc::Ansmc;
use crate::law::{ControlLaw, ControlOutput};
use crate::pd::Pd;
use crate::smc::Smc;
use puma_messages::ControllerKind;
use puma_model::integrator::JointState;
use puma_model::trajectory::ReferenceSample;

/// Either control law, dispatched statically. (One exists per process: its size does not
/// matter, and no box keeps it a plain value.)
#[derive(Debug, Clone, PartialEq)]
#[allow(clippy::large_enum_variant)]
pub enum Controller {
    /// Adaptive neuro-sliding-mode control.
    Ansmc(Ansmc),
    /// Classical sliding-mode control.
    Smc(Smc),
    /// The PD law (the built-in twin of the Python example).
    Pd(Pd),
}

impl ControlLaw for Controller {
    #[inline]
    fn compute(
        &mut self,
        seq: u64,
        state: &JointState,
        reference: &ReferenceSample,
    ) -> ControlOutput {
        match self {
            Controller::Ansmc(c) => c.compute(seq, state, reference),
            Controller::Smc(c) => c.compute(seq, state, reference),
            Controller::Pd(c) => c.compute(seq, state, reference),
        }
    }

    fn reset(&mut self) {
        match self {
            Controller::Ansmc(c) => c.reset(),
            Controller::Smc(c) => c.reset(),
            Controller::Pd(c) => c.reset(),
        }
    }

    fn kind(&self) -> ControllerKind {
        match self {
            Controller::Ansmc(c) => c.kind(),
            Controller::Smc(c) => c.kind(),
            Controller::Pd(c) => c.kind(),
        }
    }
}
