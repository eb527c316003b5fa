//! Per-call time of the model's hot functions: the median over batches of many calls.

use puma_model::dynamics::{forward_dynamics, inverse_dynamics, mass_matrix};
use puma_model::integrator::{JointState, NoDisturbance, PlantDynamics};
use puma_model::kinematics::{fkine, jacobian};
use puma_model::{Puma560, Vec6};
use std::collections::BTreeMap;
use std::hint::black_box;
use std::time::Instant;

/// Median ns per call of `f` over `batches` batches of `calls` calls.
pub fn ns_per_call<R>(batches: usize, calls: usize, mut f: impl FnMut() -> R) -> f64 {
    let mut means: Vec<f64> = (0..batches)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..calls {
                black_box(f());
            }
            t.elapsed().as_nanos() as f64 / calls as f64
        })
        .collect();
    means.sort_by(|a, b| a.total_cmp(b));
    means[means.len() / 2]
}

/// `ns_per_call` keyed by function name.
pub fn run(progress: &dyn Fn(f64)) -> BTreeMap<&'static str, f64> {
    let full = Puma560::toolbox();
    let plant = PlantDynamics::nominal(Puma560::plant());
    let q = Vec6::new(0.3, 0.6, -0.9, 0.4, 0.7, -0.2);
    let qd = Vec6::new(0.5, -0.4, 0.8, -1.0, 0.6, 0.3);
    let qdd = Vec6::new(1.0, -2.0, 0.5, 3.0, -1.5, 2.0);
    let tau = inverse_dynamics(&full, &q, &qd, &qdd);
    let v = Vec6::new(3.0, -2.0, 1.0, 0.5, -0.5, 0.2);
    let s = JointState { q, qd };
    let (b, n) = (31, 20_000);
    let mut out = BTreeMap::new();
    out.insert(
        "fkine",
        ns_per_call(b, n, || fkine(black_box(&full), black_box(&q))),
    );
    progress(1.0 / 6.0);
    out.insert(
        "jacobian",
        ns_per_call(b, n, || jacobian(black_box(&full), black_box(&q))),
    );
    progress(2.0 / 6.0);
    out.insert(
        "mass_matrix",
        ns_per_call(b, n, || mass_matrix(black_box(&full), black_box(&q))),
    );
    progress(3.0 / 6.0);
    out.insert(
        "inverse_dynamics",
        ns_per_call(b, n, || {
            inverse_dynamics(
                black_box(&full),
                black_box(&q),
                black_box(&qd),
                black_box(&qdd),
            )
        }),
    );
    progress(4.0 / 6.0);
    out.insert(
        "forward_dynamics",
        ns_per_call(b, n, || {
            forward_dynamics(
                black_box(&full),
                black_box(&q),
                black_box(&qd),
                black_box(&tau),
            )
        }),
    );
    progress(5.0 / 6.0);
    out.insert(
        "rk4_step",
        ns_per_call(b, n / 4, || {
            plant.rk4_step(black_box(&s), black_box(&v), &NoDisturbance, 0.0, 1e-3)
        }),
    );
    progress(1.0);
    out
}
