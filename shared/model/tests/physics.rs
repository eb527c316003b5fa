//! Physics checks of the model and the RK4 integrator (foundation issue, point 5).

use puma_model::disturbance::unit_uniform;
use puma_model::dynamics::{gravity_torque, kinetic_energy, mass_matrix};
use puma_model::integrator::{JointState, NoDisturbance, PlantDynamics};
use puma_model::{Puma560, Vec6};

/// Without friction, motors and gravity an unforced arm keeps its kinetic energy: 10 s of RK4 at
/// 1 ms from several initial velocities, drift within 1e-6 relative.
#[test]
fn unforced_arm_conserves_energy() {
    let model = Puma560::rigid().without_gravity();
    let plant = PlantDynamics::nominal(model);
    let starts = [
        (
            Vec6::new(0.1, 0.7, -1.2, 0.3, 0.9, -0.4),
            Vec6::new(0.5, -0.3, 0.4, 0.8, -0.6, 1.0),
        ),
        (
            Vec6::new(-0.8, 1.6, -2.4, 1.0, -0.5, 2.0),
            Vec6::new(-0.2, 0.6, -0.5, 0.3, 0.4, -0.7),
        ),
        (Vec6::zeros(), Vec6::new(1.0, 1.0, 1.0, 1.0, 1.0, 1.0)),
    ];
    for (q0, qd0) in starts {
        let mut s = JointState { q: q0, qd: qd0 };
        let e0 = kinetic_energy(&model, &s.q, &s.qd);
        let mut worst = 0.0f64;
        for k in 0..10_000 {
            s = plant
                .rk4_step_torque(&s, &Vec6::zeros(), &NoDisturbance, k as f64 * 1e-3, 1e-3)
                .unwrap();
            let e = kinetic_energy(&model, &s.q, &s.qd);
            worst = worst.max(((e - e0) / e0).abs());
        }
        assert!(
            worst <= 1e-6,
            "energy drift {worst:e} from q0 = {q0:?}, qd0 = {qd0:?}"
        );
        // The arm really moved: the test is not trivially satisfied by a frozen state.
        assert!((s.q - q0).norm() > 0.5);
    }
}

/// With gravity on, feeding the gravity torque holds the arm at rest, in every variant.
#[test]
fn gravity_torque_holds_the_arm() {
    for model in [Puma560::rigid(), Puma560::toolbox(), Puma560::plant()] {
        let plant = PlantDynamics::nominal(model);
        for q0 in [
            Vec6::new(0.0, 0.3, -0.5, 0.2, 0.4, 0.1),
            Vec6::new(1.2, 2.1, -2.0, -1.0, 1.1, 3.0),
            Vec6::from(puma_model::params::configurations::QN),
        ] {
            let g = gravity_torque(&model, &q0);
            assert!(g.norm() > 1.0, "gravity must load the arm here");
            let mut s = JointState::at_rest(q0);
            for k in 0..2000 {
                s = plant
                    .rk4_step_torque(&s, &g, &NoDisturbance, k as f64 * 1e-3, 1e-3)
                    .unwrap();
            }
            assert!(
                (s.q - q0).norm() <= 1e-12,
                "{:?} drifted by {:e}",
                model.variant,
                (s.q - q0).norm()
            );
            assert!(s.qd.norm() <= 1e-12);
            // And without it the arm falls.
            let mut f = JointState::at_rest(q0);
            for k in 0..100 {
                f = plant
                    .rk4_step_torque(&f, &Vec6::zeros(), &NoDisturbance, k as f64 * 1e-3, 1e-3)
                    .unwrap();
            }
            assert!((f.q - q0).norm() > 1e-4);
        }
    }
}

/// Seeded uniform samples from the model's own generator: property checks over random states
/// without a test crate that would bring OS dependencies into the model's dependency tree.
struct Sampler(u64);

impl Sampler {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * unit_uniform(&mut self.0)
    }

    fn joint_vector(&mut self, lo: [f64; 6], hi: [f64; 6]) -> Vec6 {
        Vec6::from_fn(|i, _| self.uniform(lo[i], hi[i]))
    }

    fn any_q(&mut self) -> Vec6 {
        let (lo, hi) = Puma560::plant().joint_limits();
        self.joint_vector(lo.into(), hi.into())
    }
}

/// M(q) is symmetric positive definite on random states, in every variant.
#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    let mut rng = Sampler(0x5eed_0001);
    for _ in 0..500 {
        let q = rng.any_q();
        for model in [Puma560::rigid(), Puma560::toolbox(), Puma560::plant()] {
            let m = mass_matrix(&model, &q);
            let asym = (m - m.transpose()).abs().max();
            assert!(
                asym <= 1e-12 * m.abs().max(),
                "q = {q:?}: asymmetry {asym:e}"
            );
            let eig = m.symmetric_eigenvalues();
            assert!(eig.min() > 0.0, "q = {q:?}: eigenvalues {eig:?}");
            assert!(nalgebra::Cholesky::new(m).is_some(), "q = {q:?}");
        }
    }
}

/// The kinetic energy is positive for any non-zero velocity.
#[test]
fn kinetic_energy_is_positive() {
    let mut rng = Sampler(0x5eed_0002);
    for _ in 0..500 {
        let q = rng.any_q();
        let qd = rng.joint_vector([-2.0; 6], [2.0; 6]);
        if qd.norm() > 1e-3 {
            assert!(
                kinetic_energy(&Puma560::rigid(), &q, &qd) > 0.0,
                "q = {q:?}, qd = {qd:?}"
            );
        }
    }
}
