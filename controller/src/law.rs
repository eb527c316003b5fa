//! The one small interface every control law implements: state + reference in, voltage out,
//! and the sliding surface the sliding-mode laws share. (Which law runs: [`crate::dispatch`].)

use puma_messages::ControllerKind;
use puma_model::integrator::JointState;
use puma_model::trajectory::ReferenceSample;
use puma_model::Vec6;

/// What a control law computed on one tick, with its internals for logging.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Commanded voltage, V.
    pub voltage: Vec6,
    /// Sliding surface `sigma = ed + Lambda e`, rad/s.
    pub sigma: Vec6,
    /// Equivalent-control part of the command, V.
    pub u_eq: Vec6,
    /// Corrective part of the command, V.
    pub corrective: Vec6,
    /// Frobenius norm of the adaptive weights (0 for laws without any).
    pub weight_norm: f64,
}

/// A control law: state + reference in, voltage out. Allocation-free.
pub trait ControlLaw {
    /// Compute the command of one tick from the measured state `seq` (the state at simulated
    /// time `seq * dt`) and the reference at the same time. Called at most once per state, in
    /// increasing `seq`; `seq` may jump by more than one (ticks skipped after a host stall, a
    /// state missed), and a law with memory (the ANSMC's `sigma_dot`) uses the real gap. A `seq`
    /// not greater than the previous one changes nothing in the law: it gets the command of the
    /// current law state (the ANSMC without learning).
    fn compute(
        &mut self,
        seq: u64,
        state: &JointState,
        reference: &ReferenceSample,
    ) -> ControlOutput;
    /// Forget everything learnt (weights, the previous sigma and its `seq`).
    fn reset(&mut self);
    /// Which law this is.
    fn kind(&self) -> ControllerKind;
}

/// Tracking error `e = q_d - q`, its rate `ed = qd_d - qd` and the sliding surface
/// `sigma = ed + Lambda e` (eq. 5 for relative degree 2; eq. 30).
#[inline]
pub fn sliding_surface(
    state: &JointState,
    reference: &ReferenceSample,
    lambda: &Vec6,
) -> (Vec6, Vec6, Vec6) {
    let e = reference.q - state.q;
    let ed = reference.qd - state.qd;
    let sigma = ed + lambda.component_mul(&e);
    (e, ed, sigma)
}
