//! Criterion benchmarks of the model's hot functions (foundation issue, point 7).
//!
//! `cargo bench -p puma-bench --bench dynamics`

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use puma_model::dynamics::{forward_dynamics, inverse_dynamics, mass_matrix};
use puma_model::integrator::{JointState, NoDisturbance, PlantDynamics};
use puma_model::kinematics::{fkine, jacobian};
use puma_model::{Puma560, Vec6};

fn state() -> (Vec6, Vec6, Vec6) {
    (
        Vec6::new(0.3, 0.6, -0.9, 0.4, 0.7, -0.2),
        Vec6::new(0.5, -0.4, 0.8, -1.0, 0.6, 0.3),
        Vec6::new(1.0, -2.0, 0.5, 3.0, -1.5, 2.0),
    )
}

fn bench_model(c: &mut Criterion) {
    let full = Puma560::toolbox();
    let plant = Puma560::plant();
    let (q, qd, qdd) = state();
    let tau = inverse_dynamics(&full, &q, &qd, &qdd);
    c.bench_function("trig", |b| {
        b.iter(|| puma_model::kinematics::JointTrig::new(black_box(&full), black_box(&q)))
    });
    c.bench_function("fkine", |b| {
        b.iter(|| fkine(black_box(&full), black_box(&q)))
    });
    c.bench_function("jacobian", |b| {
        b.iter(|| jacobian(black_box(&full), black_box(&q)))
    });
    c.bench_function("mass_matrix", |b| {
        b.iter(|| mass_matrix(black_box(&full), black_box(&q)))
    });
    c.bench_function("inverse_dynamics", |b| {
        b.iter(|| {
            inverse_dynamics(
                black_box(&full),
                black_box(&q),
                black_box(&qd),
                black_box(&qdd),
            )
        })
    });
    c.bench_function("forward_dynamics", |b| {
        b.iter(|| {
            forward_dynamics(
                black_box(&full),
                black_box(&q),
                black_box(&qd),
                black_box(&tau),
            )
        })
    });
    let dynamics = PlantDynamics::nominal(plant);
    let s = JointState { q, qd };
    let v = Vec6::new(3.0, -2.0, 1.0, 0.5, -0.5, 0.2);
    c.bench_function("rk4_step", |b| {
        b.iter(|| {
            dynamics.rk4_step(
                black_box(&s),
                black_box(&v),
                &NoDisturbance,
                black_box(0.0),
                1e-3,
            )
        })
    });
}

criterion_group!(benches, bench_model);
criterion_main!(benches);
