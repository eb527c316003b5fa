//! The controller's per-tick path allocates nothing after start-up, for both laws.

use puma_controller::{ControllerNode, Decision};
use puma_messages::{State, Tick, TickMode};
use puma_record::alloc_counter::{count_allocations, CountingAllocator};
use puma_scenario::{parse_set, ControllerChoice, Scenario};
use std::path::Path;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

fn state(seq: u64, q: [f64; 6]) -> State {
    State {
        applied_voltage_seq: seq.wrapping_sub(1),
        q,
        qd: [0.1; 6],
        ..State::zeroed(seq)
    }
}

#[test]
fn controller_state_handling_does_not_allocate() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/butterfly-nominal.toml");
    let paper = Scenario::load(&path).unwrap();
    let model = paper.nominal_model();
    let reference = paper.reference();
    // The ANSMC beyond the paper (issue 18): every feed-forward.
    let variant = |friction: &str| {
        let sets = [
            format!("controller.ansmc.friction_feedforward={friction}"),
            "controller.ansmc.gravity_feedforward=desired".to_string(),
        ]
        .map(|t| parse_set(&t, "--set").unwrap());
        paper.with_overrides(&sets, "--set").unwrap()
    };
    let runs = [
        (paper.clone(), ControllerChoice::Ansmc),
        (paper.clone(), ControllerChoice::Smc),
        (paper.clone(), ControllerChoice::Pd),
        (variant("model"), ControllerChoice::Ansmc),
        (variant("smooth"), ControllerChoice::Ansmc),
        (variant("desired"), ControllerChoice::Ansmc),
    ];
    for (scenario, choice) in &runs {
        let choice = *choice;
        let mut node = ControllerNode::from_scenario(scenario, Some(choice));
        let ticks: Vec<Tick> = (0..200u64)
            .map(|k| {
                let r = reference.sample(&model, k as f64 * 1e-3).unwrap();
                Tick::new(
                    k,
                    if k == 0 {
                        TickMode::Hello
                    } else {
                        TickMode::Run
                    },
                    k,
                    &r,
                )
            })
            .collect();
        let (_, n) = count_allocations(|| {
            let mut commands = 0;
            for t in &ticks {
                let s = state(t.seq, t.q_d);
                if let Decision::Command(_) = node.on_state(t, &s, 0, || 0) {
                    commands += 1;
                }
                // A repeated tick and an old state: no new command, no allocation.
                assert!(matches!(node.on_state(t, &s, 0, || 0), Decision::Repeat(_)));
                assert!(node
                    .on_state(t, &state(t.seq.saturating_sub(1), t.q_d), 0, || 0)
                    .voltage()
                    .is_some());
            }
            assert_eq!(commands, ticks.len());
        });
        let ff = scenario.controller.ansmc.friction_feedforward.name();
        assert_eq!(
            n, 0,
            "{choice:?} (friction feed-forward {ff}) allocated {n} times"
        );
    }
}

#[test]
fn an_old_state_gets_no_command() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/joint-nominal.toml");
    let scenario = Scenario::load(&path).unwrap();
    let mut node = ControllerNode::from_scenario(&scenario, None);
    let r = scenario
        .reference()
        .sample(&scenario.nominal_model(), 0.0)
        .unwrap();
    let t5 = Tick::new(5, TickMode::Run, 0, &r);
    assert_eq!(
        node.on_state(&t5, &state(4, r.q.into()), 0, || 0),
        Decision::StaleState
    );
    let mut bad = state(5, r.q.into());
    bad.q[1] = f64::NAN;
    assert_eq!(node.on_state(&t5, &bad, 0, || 0), Decision::InvalidState);
    let stop = Tick::new(6, TickMode::SafeStop, 0, &r);
    assert_eq!(
        node.on_state(&stop, &state(6, r.q.into()), 0, || 0),
        Decision::NoCommand
    );
}
