//! Simulate the PUMA 560 with nothing but `puma-model`: a PD law in joint space brings the arm
//! from rest towards a pose in two seconds of simulated time (RK4 at 1 ms, 40 V amplifiers; a
//! PD law leaves the steady-state error gravity causes).
//!
//! `cargo run -p puma-model --example simulate`

use puma_model::integrator::{JointState, NoDisturbance, PlantDynamics};
use puma_model::{Puma560, Vec6};

fn main() {
    let plant = PlantDynamics::nominal(Puma560::plant());
    let target = Vec6::new(0.5, -0.3, 0.4, 0.2, -0.2, 0.3);
    let (kp, kd, dt) = (200.0, 20.0, 1e-3);
    let mut x = JointState::at_rest(Vec6::zeros());
    for k in 0..2000 {
        let v = (target - x.q) * kp - x.qd * kd;
        let (v, _) = plant.saturate(&v);
        x = plant
            .rk4_step(&x, &v, &NoDisturbance, k as f64 * dt, dt)
            .expect("finite");
    }
    println!("after 2 s: q = {:.4?} rad", x.q.as_slice());
    println!("error      = {:.2e} rad", (target - x.q).norm());
}
