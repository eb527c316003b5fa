//! Every physics, kinematics and trajectory function is allocation-free.

// The record layer's counting allocator, compiled into this test from its one source: the model
// crate takes no dependency on the other puma crates, not even for its tests.
#[path = "../../record/src/alloc_counter.rs"]
mod alloc_counter;
use alloc_counter::{count_allocations, CountingAllocator};
use puma_model::dynamics::*;
use puma_model::integrator::{JointState, PlantDynamics};
use puma_model::kinematics::*;
use puma_model::trajectory::{Butterfly, JointElliptic, Reference};
use puma_model::{Puma560, Vec3, Vec6};
use std::hint::black_box;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

#[test]
fn model_functions_do_not_allocate() {
    let model = Puma560::plant();
    let plant = PlantDynamics {
        delta_m: 0.1,
        delta_h: 0.1,
        ..PlantDynamics::nominal(model)
    };
    let q = Vec6::new(0.3, 0.6, -0.9, 0.4, 0.7, -0.2);
    let qd = Vec6::new(0.5, -0.4, 0.8, -1.0, 0.6, 0.3);
    let qdd = Vec6::new(1.0, -2.0, 0.5, 3.0, -1.5, 2.0);
    let joint = Reference::JointElliptic(JointElliptic::default());
    let butterfly = Reference::Butterfly(Butterfly::default());
    // Sanity: the counter works.
    let (_, n) = count_allocations(|| black_box(vec![1u8; 16]));
    assert_eq!(n, 1);
    let (_, n) = count_allocations(|| {
        for k in 0..100 {
            let t = k as f64 * 0.01;
            black_box(fkine(&model, &q));
            black_box(link_frames(&model, &q));
            black_box(jacobian(&model, &q));
            black_box(wrist_centre(&model, &q));
            black_box(mass_matrix(&model, &q));
            black_box(inverse_dynamics(&model, &q, &qd, &qdd));
            black_box(gravity_torque(&model, &q));
            black_box(coriolis_qd(&model, &q, &qd));
            black_box(bias_torque(&model, &q, &qd));
            black_box(dynamics_terms(&model, &q, &qd));
            black_box(forward_dynamics(&model, &q, &qd, &qdd).unwrap());
            let s = JointState { q, qd };
            let d = |t: f64| Vec6::repeat(t.sin());
            black_box(plant.rk4_step(&s, &Vec6::repeat(3.0), &d, t, 1e-3).unwrap());
            black_box(plant.saturate(&Vec6::repeat(50.0)));
            black_box(
                wrist_centre_ik(&model, &Vec3::new(0.36, 0.2, 1.1044), IkBranch::default())
                    .unwrap(),
            );
            black_box(wrist_kinematics(
                &model,
                &Vec3::new(0.8, 0.0, 0.1),
                &Vec3::new(0.1, 0.2, 0.3),
            ));
            black_box(joint.sample(&model, t).unwrap());
            black_box(butterfly.sample(&model, t).unwrap());
        }
    });
    assert_eq!(n, 0, "the model functions allocated {n} times");
}
