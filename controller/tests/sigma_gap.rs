//! The ANSMC's `sigma_dot` is measured over the simulated time between the two states it
//! compares: a controller stall (ticks the controller never saw) does not kick the weights, and
//! consecutive ticks give exactly the numbers of the plain one-`dt` backward difference.
//!
//! The stall is a real open-loop excursion: with the voltage held for 16 ms, `|sigma|` grows
//! about 5x on `joint-uncertain`, so the first update after it is legitimately larger than an
//! ordinary tick's (about 13x, nearly all of it the `D sigma` term, D = 200). The kick the old
//! formula added on top is the `sigma_dot` part: the whole gap's change over one dt, 16 times
//! the mean rate. The test therefore compares the update with the real gap against the update
//! the error alone calls for (`sigma_dot -> 0`), and the old formula against both.

use nalgebra::Cholesky;
use puma_controller::ansmc::{error_vector, Ansmc, Weights};
use puma_controller::law::sliding_surface;
use puma_controller::{ControlLaw, ControlOutput, Controller, ControllerNode, Decision};
use puma_messages::{State, Tick, TickMode, Voltage};
use puma_model::dynamics::mass_matrix;
use puma_model::integrator::JointState;
use puma_model::trajectory::{Reference, ReferenceSample};
use puma_model::{Puma560, Vec6};
use puma_plant::Plant;
use puma_runtime::clock::sim_time_ns;
use puma_scenario::{ControllerChoice, Scenario};
use std::path::Path;

/// Ticks the plant runs on with the held voltage while the controller sees nothing.
const STALLED_TICKS: u64 = 15;
/// Ticks of ordinary per-tick weight changes the gap is compared with.
const WINDOW: usize = 200;

fn scenario() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/joint-uncertain.toml");
    Scenario::load(&path).unwrap()
}

/// Tick `k` as the runners build it, carrying the reference at `at * dt` (normally `at == k`).
fn tick_at(sc: &Scenario, model: &Puma560, reference: &Reference, k: u64, at: u64) -> Tick {
    let r = reference.sample(model, at as f64 * sc.dt_s).unwrap();
    let mode = if k == 0 {
        TickMode::Hello
    } else {
        TickMode::Run
    };
    Tick::new(k, mode, sim_time_ns(at, sc.dt_s), &r)
}

fn ansmc(node: &ControllerNode) -> &Ansmc {
    match node.law() {
        Controller::Ansmc(a) => a,
        Controller::Smc(_) | Controller::Pd(_) => panic!("not the ANSMC"),
    }
}

/// Frobenius norm of the change of `[W w0]` from `before` to `after`.
fn weight_change(before: &Ansmc, after: &Ansmc) -> f64 {
    ((after.weights() - before.weights()).norm_squared()
        + (after.biases() - before.biases()).norm_squared())
    .sqrt()
}

fn command(node: &mut ControllerNode, tick: &Tick, state: &State) -> Voltage {
    match node.on_state(tick, state, 0, || 0) {
        Decision::Command(v) => v,
        other => panic!("tick {}: expected a command, got {other:?}", tick.seq),
    }
}

fn median(mut x: Vec<f64>) -> f64 {
    x.sort_by(f64::total_cmp);
    x[x.len() / 2]
}

/// The law after a clone of `node` handles tick `t` and state `s` renumbered `seq`: the same
/// state and reference, only the gap the law sees differs.
fn learn_as(node: &ControllerNode, t: &Tick, s: &State, seq: u64) -> (Ansmc, Voltage) {
    let mut n = node.clone();
    let tick = Tick { seq, ..*t };
    let v = command(&mut n, &tick, &State { seq, ..*s });
    (ansmc(&n).clone(), v)
}

#[test]
fn a_controller_stall_does_not_kick_the_weights() {
    let sc = scenario();
    let model = sc.nominal_model();
    let reference = sc.reference();
    let mut plant = Plant::from_scenario(&sc);
    let mut node = ControllerNode::from_scenario(&sc, Some(ControllerChoice::Ansmc));
    // Stalls while accelerating, mid-move, and while decelerating.
    let stalls = [1000u64, 2000, 3000, 4000];
    let last = *stalls.iter().max().unwrap();
    let mut changes = Vec::new();
    let mut checked = 0;
    for k in 0..=last {
        let t = tick_at(&sc, &model, &reference, k, k);
        let s = plant.on_tick(&t, 0, || 0);
        assert!(plant.fault().is_none());
        let before = ansmc(&node).clone();
        let v = command(&mut node, &t, &s);
        plant.receive_voltage(&v, 0);
        if k > 0 {
            changes.push(weight_change(&before, ansmc(&node)));
        }
        if !stalls.contains(&k) {
            continue;
        }
        // The stall: the plant runs on with voltage k held for 15 ticks while the controller
        // sees nothing, then the controller gets tick and state k + 16.
        let mut p = plant.clone();
        for j in k + 1..=k + STALLED_TICKS {
            p.on_tick(&tick_at(&sc, &model, &reference, j, j), 0, || 0);
        }
        let after = k + STALLED_TICKS + 1;
        let t_gap = tick_at(&sc, &model, &reference, after, after);
        let s_gap = p.on_tick(&t_gap, 0, || 0);
        assert_eq!(s_gap.seq, after);
        let ordinary = median(changes[changes.len() - WINDOW..].to_vec());
        // With the real gap: sigma_dot is the mean rate over the 16 ticks.
        let (aware, v_gap) = learn_as(&node, &t_gap, &s_gap, after);
        let gap = weight_change(ansmc(&node), &aware);
        // The gap-unaware (old) formula: the same state and reference passed as the state one
        // tick after the last, so sigma_dot divides the 16 ticks' change by one dt.
        let one_dt = weight_change(ansmc(&node), &learn_as(&node, &t_gap, &s_gap, k + 1).0);
        // What the tracking error alone asks for: sigma_dot -> 0 (the limit of a very long
        // gap), leaving the D sigma term of the update.
        let error_only = weight_change(
            ansmc(&node),
            &learn_as(&node, &t_gap, &s_gap, k + 1_000_000_000).0,
        );
        let sigma_growth = Vec6::from(v_gap.sigma).norm() / Vec6::from(v.sigma).norm();
        println!(
            "stall after tick {k}: |sigma| grew {sigma_growth:.1}x over the gap; weight change, \
             median ordinary tick {ordinary:.3e}; first tick after the gap: real gap {gap:.3e} \
             ({:.1}x ordinary, {:.2}x the D sigma term alone {error_only:.3e}), one dt \
             {one_dt:.3e} ({:.1}x ordinary, {:.1}x the real-gap change)",
            gap / ordinary,
            gap / error_only,
            one_dt / ordinary,
            one_dt / gap,
        );
        // The old formula's kick: far above an ordinary tick's change, and a multiple of what
        // the error grown during the stall calls for.
        assert!(one_dt > 10.0 * ordinary, "stall after tick {k}");
        assert!(one_dt > 3.0 * gap, "stall after tick {k}");
        // With the real gap, sigma_dot adds little to the D sigma term: the step is the one the
        // (genuinely larger) tracking error calls for, no kick on top.
        assert!(gap < 1.5 * error_only, "stall after tick {k}");
        checked += 1;
    }
    assert_eq!(checked, stalls.len());
}

/// The law before the gap was taken into account: `sigma_dot = (sigma - sigma_prev) / dt`.
struct PlainDtAnsmc {
    model: Puma560,
    lambda: Vec6,
    d: Vec6,
    eta: Vec6,
    dt: f64,
    weights: Weights,
    bias: Vec6,
    sigma_prev: Option<Vec6>,
}

impl PlainDtAnsmc {
    fn compute(&mut self, state: &JointState, reference: &ReferenceSample) -> ControlOutput {
        let (e, ed, sigma) = sliding_surface(state, reference, &self.lambda);
        let e_t = error_vector(&e, &ed);
        let sigma_dot = match self.sigma_prev {
            Some(prev) => (sigma - prev) / self.dt,
            None => Vec6::zeros(),
        };
        self.sigma_prev = Some(sigma);
        let m_hat = mass_matrix(&self.model, &state.q);
        let chol = Cholesky::new(m_hat).unwrap();
        let k = self.model.input_gain();
        let d_sigma = self.d.component_mul(&sigma);
        let g = k.component_mul(&chol.solve(&(sigma_dot + d_sigma)));
        let step = (self.eta * self.dt).component_mul(&g);
        self.weights += step * e_t.transpose();
        self.bias += step;
        let u_eq = self.weights * e_t + self.bias;
        let corrective = (m_hat * d_sigma).component_div(k);
        ControlOutput {
            voltage: u_eq + corrective,
            sigma,
            u_eq,
            corrective,
            weight_norm: (self.weights.norm_squared() + self.bias.norm_squared()).sqrt(),
        }
    }
}

fn bits(v: &Vec6) -> [u64; 6] {
    core::array::from_fn(|i| v[i].to_bits())
}

#[test]
fn consecutive_seqs_give_the_plain_dt_numbers_bit_for_bit() {
    let sc = scenario();
    let model = sc.nominal_model();
    let reference = sc.reference();
    let gains = &sc.controller.ansmc;
    let mut law = Ansmc::new(model, gains, sc.dt_s);
    let mut plain = PlainDtAnsmc {
        model,
        lambda: gains.lambda.vector(),
        d: gains.d.vector(),
        eta: gains.eta.vector(),
        dt: sc.dt_s,
        weights: Weights::zeros(),
        bias: Vec6::zeros(),
        sigma_prev: None,
    };
    let mut plant = Plant::from_scenario(&sc);
    // From the start and across the take-off at 0.5 s, where the weights move most.
    for k in 0..700u64 {
        let t = tick_at(&sc, &model, &reference, k, k);
        let s = plant.on_tick(&t, 0, || 0);
        let js = JointState {
            q: Vec6::from(s.q),
            qd: Vec6::from(s.qd),
        };
        let r = t.reference();
        let a = law.compute(k, &js, &r);
        let b = plain.compute(&js, &r);
        assert_eq!(bits(&a.voltage), bits(&b.voltage), "tick {k}");
        assert_eq!(bits(&a.sigma), bits(&b.sigma), "tick {k}");
        assert_eq!(bits(&a.u_eq), bits(&b.u_eq), "tick {k}");
        assert_eq!(bits(&a.corrective), bits(&b.corrective), "tick {k}");
        assert_eq!(a.weight_norm.to_bits(), b.weight_norm.to_bits(), "tick {k}");
        let w: Vec<u64> = law.weights().iter().map(|x| x.to_bits()).collect();
        let wp: Vec<u64> = plain.weights.iter().map(|x| x.to_bits()).collect();
        assert_eq!(w, wp, "tick {k}");
        assert_eq!(bits(law.biases()), bits(&plain.bias), "tick {k}");
        let mut v = Voltage::zeroed(k, law.kind());
        v.v = a.voltage.into();
        plant.receive_voltage(&v, 0);
    }
    assert!(law.weight_norm() > 0.0);
}

#[test]
fn a_repeated_or_older_seq_updates_nothing() {
    let sc = scenario();
    let model = sc.nominal_model();
    let reference = sc.reference();
    let mut plant = Plant::from_scenario(&sc);
    let mut law = Ansmc::new(model, &sc.controller.ansmc, sc.dt_s);
    let mut samples = Vec::new();
    for k in 0..=600u64 {
        let t = tick_at(&sc, &model, &reference, k, k);
        let s = plant.on_tick(&t, 0, || 0);
        let js = JointState {
            q: Vec6::from(s.q),
            qd: Vec6::from(s.qd),
        };
        let out = law.compute(k, &js, &t.reference());
        let mut v = Voltage::zeroed(k, law.kind());
        v.v = out.voltage.into();
        plant.receive_voltage(&v, 0);
        samples.push((js, t.reference()));
    }
    let learnt = law.clone();
    let w600 = learnt.weight_norm();
    // State 600 again, and the older states 590 and 0: nothing changes, and the command is the
    // current weights' (no learning step).
    for old in [600u64, 590, 0] {
        let (js, r) = &samples[old as usize];
        let out = law.compute(old, js, r);
        assert_eq!(law, learnt, "seq {old} changed the law");
        assert_eq!(out.weight_norm, w600);
    }
    // The next state is measured against state 600, not against the older ones passed since.
    let t = tick_at(&sc, &model, &reference, 601, 601);
    let s = plant.on_tick(&t, 0, || 0);
    let js = JointState {
        q: Vec6::from(s.q),
        qd: Vec6::from(s.qd),
    };
    let mut fresh = learnt.clone();
    assert_eq!(
        law.compute(601, &js, &t.reference()),
        fresh.compute(601, &js, &t.reference())
    );
    assert_eq!(law, fresh);

    // The node never hands the law a repeated or older state: a repeated tick gets the same
    // command again, an older one none, and the law is untouched.
    let mut node = ControllerNode::from_scenario(&sc, Some(ControllerChoice::Ansmc));
    let t5 = tick_at(&sc, &model, &reference, 5, 5);
    let s5 = State {
        q: samples[5].0.q.into(),
        qd: samples[5].0.qd.into(),
        ..State::zeroed(5)
    };
    assert!(matches!(
        node.on_state(&t5, &s5, 0, || 0),
        Decision::Command(_)
    ));
    let law5 = node.law().clone();
    assert!(matches!(
        node.on_state(&t5, &s5, 0, || 0),
        Decision::Repeat(_)
    ));
    let t3 = tick_at(&sc, &model, &reference, 3, 3);
    let s3 = State { seq: 3, ..s5 };
    assert_eq!(node.on_state(&t3, &s3, 0, || 0), Decision::NoCommand);
    assert_eq!(node.law(), &law5);
}
