//! The paper's four test cases, run in-process with the default gains (controllers issue,
//! point 7). Results only: no wall-time assertion.

use puma_analysis::metrics::RunSummary;
use puma_scenario::{ControllerChoice, Scenario};
use puma_stack::inprocess;
use puma_stack::scenarios::BUILTIN;
use std::path::Path;

fn scenario(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(format!("{name}.toml"));
    Scenario::load(&path).unwrap()
}

fn run(s: &Scenario, c: ControllerChoice) -> RunSummary {
    let record = inprocess::run(s, c).unwrap();
    assert_eq!(record.ticks.len() as u64, s.ticks());
    RunSummary::of(&record, &s.nominal_model())
}

#[test]
fn ansmc_meets_the_paper_targets_and_beats_smc_on_all_four_cases() {
    for (name, _) in BUILTIN {
        let s = scenario(name);
        let a = run(&s, ControllerChoice::Ansmc);
        let b = run(&s, ControllerChoice::Smc);
        let ctx = format!("{name}\n{}{}", a.table(), b.table());
        assert!(a.worst_rms() <= 3e-4, "worst-joint RMS: {ctx}");
        assert!(a.worst_max() <= 1e-3, "worst-joint max: {ctx}");
        if s.reference().is_cartesian() {
            assert!(
                a.tracking.cartesian_rms_mm.unwrap() <= 0.1,
                "Cartesian RMS: {ctx}"
            );
        } else {
            assert_eq!(a.tracking.cartesian_rms_mm, None);
        }
        assert!(
            a.control.peak_abs_v.iter().all(|v| *v <= 30.0),
            "peak |V|: {ctx}"
        );
        assert!(
            a.control.saturated_fraction.iter().all(|f| *f == 0.0),
            "saturation: {ctx}"
        );
        assert!(
            a.control.total_variation_sum() <= 300.0,
            "total variation: {ctx}"
        );
        assert!(
            a.control.hf_rms_v.iter().all(|v| *v <= 0.3),
            "HF RMS: {ctx}"
        );
        assert!(
            b.control.total_variation_sum() >= 100.0 * a.control.total_variation_sum(),
            "SMC chattering: {ctx}"
        );
        assert!(
            b.control.energy_sum() > a.control.energy_sum(),
            "SMC energy: {ctx}"
        );
    }
}

#[test]
fn in_process_runs_are_bit_for_bit_deterministic() {
    let s = scenario("butterfly-uncertain")
        .with_duration(2.0, "test")
        .unwrap();
    for c in [ControllerChoice::Ansmc, ControllerChoice::Smc] {
        let a = inprocess::run(&s, c).unwrap();
        let b = inprocess::run(&s, c).unwrap();
        assert!(a == b, "two runs of the same scenario differ");
    }
}

#[test]
fn a_learning_rate_far_beyond_the_limit_is_rejected_naming_the_limit() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/joint-uncertain.toml"),
    )
    .unwrap()
    .replace("eta = 20.0", "eta = 200.0");
    // A valid file, but not a runnable ANSMC: the controller crate's limit rejects it.
    let s = Scenario::from_toml(&text, Path::new("fast.toml")).unwrap();
    let e = puma_controller::stability::check(&s).unwrap_err();
    let msg = e.to_string();
    assert_eq!(e.key, "controller.ansmc.eta");
    assert!(
        msg.contains("fast.toml") && msg.contains("stability limit Ts*eta*h^2 < 2"),
        "{msg}"
    );
    assert!(msg.contains("accepted eta < 39.3"), "{msg}");
}

#[test]
fn a_learning_rate_above_the_practical_limit_is_accepted_with_a_warning_and_diverges() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/joint-uncertain.toml"),
    )
    .unwrap()
    .replace("eta = 20.0", "eta = 36.0");
    let s = Scenario::from_toml(&text, Path::new("edge.toml")).unwrap();
    let warnings = puma_controller::stability::check(&s).unwrap();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("joint 3") && warnings[0].contains("diverge"),
        "{warnings:?}"
    );
    let diverged = run(&s, ControllerChoice::Ansmc);
    let stable = run(&scenario("joint-uncertain"), ControllerChoice::Ansmc);
    // Visibly: the error grows by orders of magnitude and the voltage chatters at the limit.
    assert!(
        diverged.worst_rms() > 30.0 * stable.worst_rms(),
        "{}",
        diverged.table()
    );
    assert!(
        diverged
            .control
            .saturated_fraction
            .iter()
            .any(|f| *f > 0.01),
        "{}",
        diverged.table()
    );
    assert!(diverged.control.total_variation_sum() > 100.0 * stable.control.total_variation_sum());
}
