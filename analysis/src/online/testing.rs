//! Helpers of the tests of the on-line forms: a run's identification and a record of ticks.

use puma_messages::{ControllerKind, State, Tick, TickMode};
use puma_model::kinematics::wrist_centre;
use puma_model::trajectory::ReferenceSample;
use puma_model::{Puma560, Vec3, Vec6};
use puma_record::record::{RunMeta, RunRecord, TickRecord};

pub(super) fn meta(cartesian: bool) -> RunMeta {
    RunMeta {
        scenario: "test".into(),
        controller: ControllerKind::Smc,
        mode: "inprocess".into(),
        dt_s: 1e-3,
        seed: 7,
        cartesian,
    }
}

/// A record of `n` ticks numbered by `seqs`, chattering and saturating; Cartesian ticks
/// only from tick 3 on (so the Cartesian metrics start late).
pub(super) fn record(cartesian: bool, seqs: &[u64]) -> RunRecord {
    let model = Puma560::plant();
    let mut r = RunRecord::with_capacity(meta(cartesian), seqs.len());
    for (k, &seq) in seqs.iter().enumerate() {
        let t = seq as f64 * 1e-3;
        let q_d: [f64; 6] = std::array::from_fn(|j| 0.3 * (t * (j + 1) as f64).sin());
        let q: [f64; 6] =
            std::array::from_fn(|j| q_d[j] - 1e-4 * (j as f64 + 1.0) * (37.0 * t + j as f64).cos());
        let cart = (cartesian && k >= 3)
            .then(|| wrist_centre(&model, &Vec6::from(q_d)) + Vec3::new(1e-5 * t, 0.0, -2e-5));
        let reference = ReferenceSample {
            q: Vec6::from(q_d),
            qd: Vec6::zeros(),
            qdd: Vec6::zeros(),
            cartesian: cart,
        };
        let mut s = State::zeroed(seq);
        s.q = q;
        // Zero at rest, then a square wave on joint 0 (saturated at +-10), smooth elsewhere.
        s.v_applied = if k == 0 {
            [0.0; 6]
        } else {
            std::array::from_fn(|j| match j {
                0 => 10.0 * if k % 2 == 0 { 1.0 } else { -1.0 },
                5 => 0.0,
                _ => (t * j as f64).cos(),
            })
        };
        s.saturated_mask = if k == 0 { 0 } else { 1 };
        r.ticks.push(TickRecord {
            tick: Tick::new(seq, TickMode::Run, seq * 1_000_000, &reference),
            state: s,
            voltage: None,
            withheld: false,
        });
    }
    r
}
