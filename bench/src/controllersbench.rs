//! `puma-bench controllers`: what a controller costs on the realtime tick, the built-in Rust
//! laws next to a controller written in Python, in the same invocation.
//!
//! Three controllers, each a realtime run of the three processes (no recording) with the same
//! scenario and knobs, alternated over `rounds` (so a slow phase of the host hits all alike):
//!
//! - `rust-ansmc`: the built-in ANSMC (`--controller ansmc`);
//! - `rust-pd`: the built-in PD (`--controller pd`);
//! - `python-pd`: `python/examples/pd.py` through the `puma_rt` package (`--controller-cmd`),
//!   the same law as `rust-pd` in Python floats.
//!
//! Every run uses the `event` hand-off (the one an external controller speaks). Per controller:
//! the median over the rounds of each run's controller compute (the law's own time, measured
//! inside the controller process), loop latency (release -> voltage at the plant), and the
//! controller's hop (state received -> voltage published); misses and ticks summed.

use crate::livebench::temp_scenario;
use crate::rounds::middle;
use puma_runtime::rt::{RtOverrides, RtPlan};
use puma_scenario::{ControllerChoice, Handoff, Scenario};
use puma_stack::accounting::{Percentiles, TimingSummary};
use puma_stack::processes::{self as stack, ProcessMode, StackConfig, StopFlag};
use serde::Serialize;
use std::path::Path;
use std::time::Duration;

/// What to run.
#[derive(Debug, Clone)]
pub struct ControllersOptions {
    /// Scenario (file or built-in name).
    pub scenario: String,
    /// Length of each run, s.
    pub seconds: f64,
    /// Rounds (each runs the three controllers).
    pub rounds: usize,
    /// RT knobs on/off (None: the scenario's).
    pub rt: Option<bool>,
    /// The command of the Python controller.
    pub python_cmd: String,
}

/// One run.
#[derive(Debug, Clone, Serialize)]
pub struct ControllerRun {
    /// `rust-ansmc`, `rust-pd` or `python-pd`.
    pub controller: &'static str,
    /// Round.
    pub round: usize,
    /// The control law's time per tick, measured in the controller process, µs.
    pub controller_compute_us: Percentiles,
    /// State received at the controller -> voltage published, µs.
    pub controller_step_us: Percentiles,
    /// Release -> voltage at the plant, µs.
    pub loop_latency_us: Percentiles,
    /// Deadline misses.
    pub deadline_misses: u64,
    /// Ticks scheduled.
    pub ticks: u64,
    /// How the run ended.
    pub outcome: String,
}

/// One controller over the rounds (medians of each run's percentiles).
#[derive(Debug, Clone, Serialize)]
pub struct ControllerCost {
    /// Its name.
    pub controller: &'static str,
    /// Controller compute p50, µs.
    pub compute_p50_us: f64,
    /// Controller compute p99, µs.
    pub compute_p99_us: f64,
    /// Controller step (state in -> voltage out) p50, µs.
    pub step_p50_us: f64,
    /// Loop latency p50, µs.
    pub loop_p50_us: f64,
    /// Loop latency p99, µs.
    pub loop_p99_us: f64,
    /// Deadline misses, all rounds.
    pub deadline_misses: u64,
    /// Ticks, all rounds.
    pub ticks: u64,
}

/// `controllers` in the JSON.
#[derive(Debug, Clone, Serialize)]
pub struct ControllersReport {
    /// Scenario.
    pub scenario: String,
    /// Length of each run, s.
    pub seconds: f64,
    /// Rounds.
    pub rounds: usize,
    /// The Python controller's command.
    pub python_cmd: String,
    /// Per controller.
    pub controllers: Vec<ControllerCost>,
    /// `python-pd` loop p50 / `rust-pd` loop p50.
    pub loop_p50_ratio_python_vs_rust_pd: f64,
    /// `python-pd` loop p50 / `rust-ansmc` loop p50.
    pub loop_p50_ratio_python_vs_rust_ansmc: f64,
    /// Every run.
    pub runs: Vec<ControllerRun>,
}

const NAMES: [&str; 3] = ["rust-ansmc", "rust-pd", "python-pd"];

fn one(
    scenario: &Scenario,
    file: &Path,
    opts: &ControllersOptions,
    controller: &'static str,
    round: usize,
    stop: &StopFlag,
) -> anyhow::Result<ControllerRun> {
    let mut overrides = opts.rt.map(RtOverrides::all).unwrap_or_default();
    overrides.handoff = Some(Handoff::Event);
    let (choice, external) = match controller {
        "rust-ansmc" => (ControllerChoice::Ansmc, None),
        "rust-pd" => (ControllerChoice::Pd, None),
        _ => (ControllerChoice::Pd, Some(opts.python_cmd.clone())),
    };
    let cfg = StackConfig {
        mode: ProcessMode::Realtime,
        controller: choice,
        rt: RtPlan::from_scenario(scenario, &overrides),
        scenario_file: file.to_path_buf(),
        attach: None,
        connect_timeout: Duration::from_secs(20),
        verbose: false,
        wake_lead_us: if opts.rt == Some(false) {
            0
        } else {
            scenario.realtime.wake_lead_us
        },
        bin_dir: None,
        run_id: None,
        progress: None,
        external,
        remote: None,
        remote_external: false,
    };
    // On its own thread, so the supervisor's RT knobs do not stay on the caller's.
    let run = std::thread::scope(|s| {
        s.spawn(|| {
            stack::run(
                scenario,
                &cfg,
                stop,
                &puma_recording::mcap_log::LogSender::disabled(),
                &puma_record::schedule::Schedule::build(scenario, &[]),
                crate::run_tally(
                    scenario,
                    &cfg,
                    &puma_record::schedule::Schedule::build(scenario, &[]),
                ),
            )
        })
        .join()
        .expect("the stack thread")
    })?;
    let t = TimingSummary::of(
        &run.accountant,
        run.ticks_scheduled,
        run.loop_wall_s,
        &run.rt,
    );
    Ok(ControllerRun {
        controller,
        round,
        controller_compute_us: t.controller_compute_us,
        controller_step_us: t.hops_us.controller_step,
        loop_latency_us: t.loop_latency_us,
        deadline_misses: t.deadline_misses,
        ticks: run.ticks_scheduled,
        outcome: match &run.outcome {
            puma_record::outcome::Outcome::Completed => "completed".into(),
            o => format!("{o:?}"),
        },
    })
}

/// Run the three controllers `rounds` times, alternating their order.
pub fn run(
    opts: &ControllersOptions,
    progress: &(dyn Fn(f64) + Sync),
) -> anyhow::Result<ControllersReport> {
    let (scenario, file, dir) = temp_scenario(&opts.scenario, opts.seconds, "controllers")?;
    let stop = StopFlag::install()?;
    let mut runs = Vec::new();
    let total = (opts.rounds * NAMES.len()).max(1);
    for round in 0..opts.rounds {
        let mut order = NAMES;
        if round % 2 == 1 {
            order.reverse();
        }
        for c in order {
            progress(runs.len() as f64 / total as f64);
            runs.push(one(&scenario, &file, opts, c, round, &stop)?);
        }
    }
    progress(1.0);
    let _ = std::fs::remove_dir_all(&dir);
    let controllers: Vec<ControllerCost> = NAMES
        .iter()
        .map(|&c| {
            let rs: Vec<&ControllerRun> = runs.iter().filter(|r| r.controller == c).collect();
            let m = |f: &dyn Fn(&ControllerRun) -> f64| middle(rs.iter().map(|r| f(r)).collect());
            ControllerCost {
                controller: c,
                compute_p50_us: m(&|r| r.controller_compute_us.p50),
                compute_p99_us: m(&|r| r.controller_compute_us.p99),
                step_p50_us: m(&|r| r.controller_step_us.p50),
                loop_p50_us: m(&|r| r.loop_latency_us.p50),
                loop_p99_us: m(&|r| r.loop_latency_us.p99),
                deadline_misses: rs.iter().map(|r| r.deadline_misses).sum(),
                ticks: rs.iter().map(|r| r.ticks).sum(),
            }
        })
        .collect();
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { 0.0 };
    Ok(ControllersReport {
        scenario: scenario.name.clone(),
        seconds: opts.seconds,
        rounds: opts.rounds,
        python_cmd: opts.python_cmd.clone(),
        loop_p50_ratio_python_vs_rust_pd: ratio(
            controllers[2].loop_p50_us,
            controllers[1].loop_p50_us,
        ),
        loop_p50_ratio_python_vs_rust_ansmc: ratio(
            controllers[2].loop_p50_us,
            controllers[0].loop_p50_us,
        ),
        controllers,
        runs,
    })
}

/// The printed table.
pub fn table(r: &ControllersReport) -> String {
    use std::fmt::Write;
    let mut s = format!(
        "controllers on the realtime tick (event hand-off), {}, {} s per run: {}\n",
        r.scenario,
        r.seconds,
        crate::rounds::middle_words(r.rounds, "round")
    );
    let _ = writeln!(
        s,
        "{:<11} {:>13} {:>13} {:>12} {:>11} {:>11} {:>7} {:>7}",
        "controller",
        "compute p50",
        "compute p99",
        "step p50",
        "loop p50",
        "loop p99",
        "misses",
        "ticks"
    );
    for c in &r.controllers {
        let _ = writeln!(
            s,
            "{:<11} {:>10.2} us {:>10.2} us {:>9.1} us {:>8.1} us {:>8.1} us {:>7} {:>7}",
            c.controller,
            c.compute_p50_us,
            c.compute_p99_us,
            c.step_p50_us,
            c.loop_p50_us,
            c.loop_p99_us,
            c.deadline_misses,
            c.ticks
        );
    }
    let _ = writeln!(
        s,
        "python-pd vs rust-pd: loop p50 {:.2}x; vs rust-ansmc: {:.2}x ({})",
        r.loop_p50_ratio_python_vs_rust_pd, r.loop_p50_ratio_python_vs_rust_ansmc, r.python_cmd
    );
    for run in r.runs.iter().filter(|x| x.outcome != "completed") {
        let _ = writeln!(
            s,
            "  {} round {}: {}",
            run.controller, run.round, run.outcome
        );
    }
    s
}
