//! Reference trajectories and the closed-form wrist kinematics (foundation issue, point 4).

use puma_model::disturbance::unit_uniform;
use puma_model::kinematics::{
    wrist_centre, wrist_centre_ik, wrist_kinematics, IkBranch, IkError, Sign,
};
use puma_model::trajectory::{Butterfly, JointElliptic, Reference, TrajectoryError};
use puma_model::{Puma560, Vec3, Vec6};

fn branches() -> [IkBranch; 4] {
    [
        IkBranch {
            reach: Sign::Plus,
            elbow: Sign::Plus,
        },
        IkBranch {
            reach: Sign::Plus,
            elbow: Sign::Minus,
        },
        IkBranch {
            reach: Sign::Minus,
            elbow: Sign::Plus,
        },
        IkBranch {
            reach: Sign::Minus,
            elbow: Sign::Minus,
        },
    ]
}

fn lift(q: Vec3) -> Vec6 {
    Vec6::new(q.x, q.y, q.z, 0.0, 0.0, 0.0)
}

/// Seeded uniform samples from the model's own generator (see `physics.rs`).
struct Sampler(u64);

impl Sampler {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * unit_uniform(&mut self.0)
    }
}

/// IK then FK returns the point to 1e-10 m on every branch, for points the arm can reach.
#[test]
fn ik_then_fk_round_trip() {
    let model = Puma560::plant();
    let mut rng = Sampler(0x5eed_0003);
    for _ in 0..2000 {
        let (q1, q2, q3) = (
            rng.uniform(-2.7, 2.7),
            rng.uniform(-0.7, 3.8),
            rng.uniform(-3.8, 0.7),
        );
        let p = wrist_centre(&model, &Vec6::new(q1, q2, q3, 0.0, 0.0, 0.0));
        for branch in branches() {
            let q = wrist_centre_ik(&model, &p, branch).unwrap();
            let back = wrist_centre(&model, &lift(q));
            assert!(
                (back - p).norm() <= 1e-10,
                "{branch:?} at {p:?}: {:e}",
                (back - p).norm()
            );
        }
        // The closed-form position agrees with the DH chain.
        let wk = wrist_kinematics(&model, &Vec3::new(q1, q2, q3), &Vec3::zeros());
        assert!((wk.position - p).norm() <= 1e-14, "at {p:?}");
    }
}

/// Random points inside the workspace (not only images of joint samples) round-trip too.
#[test]
fn ik_round_trip_on_random_points() {
    let model = Puma560::plant();
    let mut rng = Sampler(0x5eed_0004);
    for _ in 0..2000 {
        let p = Vec3::new(
            rng.uniform(-0.85, 0.85),
            rng.uniform(-0.85, 0.85),
            rng.uniform(0.3, 1.5),
        );
        match wrist_centre_ik(&model, &p, IkBranch::default()) {
            Ok(q) => {
                for branch in branches() {
                    let q = wrist_centre_ik(&model, &p, branch).unwrap();
                    assert!(
                        (wrist_centre(&model, &lift(q)) - p).norm() <= 1e-10,
                        "at {p:?}"
                    );
                }
                assert!(q.iter().all(|v| v.is_finite()), "at {p:?}");
            }
            // Unreachable points give an error, never NaN.
            Err(IkError::OutOfReach { .. }) | Err(IkError::InsideShoulderOffset { .. }) => {}
            Err(e) => panic!("at {p:?}: unexpected error {e}"),
        }
    }
}

#[test]
fn unreachable_points_are_errors_not_nan() {
    let model = Puma560::plant();
    let far = wrist_centre_ik(&model, &Vec3::new(0.5, 0.5, 3.0), IkBranch::default());
    assert!(matches!(far, Err(IkError::OutOfReach { .. })), "{far:?}");
    let axis = wrist_centre_ik(&model, &Vec3::new(0.05, 0.0, 1.0), IkBranch::default());
    assert!(
        matches!(axis, Err(IkError::InsideShoulderOffset { .. })),
        "{axis:?}"
    );
    let nan = wrist_centre_ik(&model, &Vec3::new(f64::NAN, 0.0, 1.0), IkBranch::default());
    assert!(matches!(nan, Err(IkError::NotFinite { .. })), "{nan:?}");
    // A butterfly moved out of reach fails with the time and the reason.
    let b = Butterfly {
        centre_x_m: 1.5,
        ..Butterfly::default()
    };
    let err = b.sample(&model, 0.0).unwrap_err();
    assert!(matches!(err, TrajectoryError::Unreachable { .. }));
    assert!(err.to_string().contains("out of the arm's reach"), "{err}");
}

#[test]
fn butterfly_starts_on_the_branch_of_the_notes() {
    let model = Puma560::plant();
    let s = Butterfly::default().sample(&model, 0.0).unwrap();
    let expected = [0.871, 0.006, 0.143];
    for (i, e) in expected.iter().enumerate() {
        assert!((s.q[i] - e).abs() < 5e-4, "q{} = {}", i + 1, s.q[i]);
    }
    assert_eq!(&s.q.as_slice()[3..], &[0.0, 0.0, 0.0]);
    // z = 0.4326 m above the shoulder, i.e. 1.1044 m in the base frame.
    assert!((s.cartesian.unwrap().z - 1.1044).abs() < 1e-4);
}

/// Central difference of a function of time.
fn diff<F: Fn(f64) -> Vec6>(f: F, t: f64, h: f64) -> Vec6 {
    (f(t + h) - f(t - h)) / (2.0 * h)
}

#[test]
fn elliptic_derivatives_match_finite_differences() {
    let e = JointElliptic::default();
    let h = 1e-5;
    let mut t = 0.52;
    while t < 4.48 {
        let s = e.sample(t);
        let dq = diff(|t| e.sample(t).q, t, h);
        let dqd = diff(|t| e.sample(t).qd, t, h);
        assert!(
            (dq - s.qd).amax() <= 1e-8,
            "t = {t}: qd {:e}",
            (dq - s.qd).amax()
        );
        assert!(
            (dqd - s.qdd).amax() <= 1e-7,
            "t = {t}: qdd {:e}",
            (dqd - s.qdd).amax()
        );
        t += 0.0371;
    }
    // Holds before and after, reaches both end points.
    assert_eq!(e.sample(0.0).q, Vec6::from(e.q0));
    assert_eq!(e.sample(4.5).q, Vec6::from(e.qf));
    assert_eq!(e.sample(8.0).qd, Vec6::zeros());
    let mid = e.sample(e.t0_s + e.period_s / 2.0).q;
    let half = (Vec6::from(e.qf) + Vec6::from(e.q0)) / 2.0;
    assert!((mid - half).amax() < 1e-12);
}

#[test]
fn butterfly_derivatives_match_finite_differences() {
    let model = Puma560::plant();
    let b = Butterfly::default();
    let r = Reference::Butterfly(b);
    let h = 1e-5;
    let mut t = 0.01;
    while t < 4.0 * std::f64::consts::PI {
        // Cartesian path.
        let (_, v, a) = b.point(&model, t);
        let p = |t: f64| lift(b.point(&model, t).0);
        let pv = |t: f64| lift(b.point(&model, t).1);
        assert!((diff(p, t, h).fixed_rows::<3>(0) - v).amax() <= 1e-9);
        assert!((diff(pv, t, h).fixed_rows::<3>(0) - a).amax() <= 1e-8);
        // Joint reference.
        let s = r.sample(&model, t).unwrap();
        let dq = diff(|t| r.sample(&model, t).unwrap().q, t, h);
        let dqd = diff(|t| r.sample(&model, t).unwrap().qd, t, h);
        assert!(
            (dq - s.qd).amax() <= 1e-8,
            "t = {t}: qd {:e}",
            (dq - s.qd).amax()
        );
        assert!(
            (dqd - s.qdd).amax() <= 1e-6,
            "t = {t}: qdd {:e}",
            (dqd - s.qdd).amax()
        );
        // The wrist centre of q_d is the butterfly point.
        let wc = wrist_centre(&model, &s.q);
        assert!((wc - s.cartesian.unwrap()).norm() <= 1e-10);
        t += 0.0917;
    }
}

#[test]
fn wrist_jacobian_and_its_derivative_match_finite_differences() {
    let model = Puma560::plant();
    let h = 1e-6;
    for (q, qd) in [
        (Vec3::new(0.3, 0.2, 0.4), Vec3::new(0.7, -0.5, 1.1)),
        (Vec3::new(-1.2, 1.4, -2.0), Vec3::new(-0.3, 0.9, 0.2)),
        (Vec3::new(2.0, -0.5, 0.5), Vec3::new(1.5, 1.0, -1.0)),
    ] {
        let wk = wrist_kinematics(&model, &q, &qd);
        for j in 0..3 {
            let mut dq = Vec3::zeros();
            dq[j] = h;
            let fd = (wrist_kinematics(&model, &(q + dq), &qd).position
                - wrist_kinematics(&model, &(q - dq), &qd).position)
                / (2.0 * h);
            assert!((fd - wk.jacobian.column(j)).amax() <= 1e-8);
        }
        // J_dot qd = d/dt (J(q(t)) qd) along q(t) = q + qd t.
        let jq = |t: f64| wrist_kinematics(&model, &(q + qd * t), &qd).jacobian * qd;
        let fd = (jq(h) - jq(-h)) / (2.0 * h);
        assert!(
            (fd - wk.jdot_qd).amax() <= 1e-7,
            "{:e}",
            (fd - wk.jdot_qd).amax()
        );
        // The closed-form Jacobian is the first three columns of the geometric one (v rows).
        let j6 = puma_model::kinematics::jacobian(&model, &lift(q));
        assert!((j6.fixed_view::<3, 3>(0, 0) - wk.jacobian).amax() <= 1e-12);
    }
}

#[test]
fn the_urdf_chain_multiplies_to_the_dh_forward_kinematics() {
    let model = Puma560::plant();
    for q in [
        Vec6::new(0.3, 0.6, -0.9, 0.4, 0.7, -0.2),
        Vec6::new(-2.0, 3.0, 0.5, -1.5, 1.2, 4.0),
        Vec6::zeros(),
    ] {
        let chain = puma_model::kinematics::urdf_chain(&model, &q);
        let mut t = puma_model::kinematics::Frame::identity();
        for f in &chain {
            t = t.compose(f);
        }
        let fk = puma_model::kinematics::fkine(&model, &q);
        assert!((t.to_homogeneous() - fk).amax() < 1e-14);
    }
}
