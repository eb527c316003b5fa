//! The subcommands of `puma-supervisor`.

use crate::accounting::TimingSummary;
use crate::cli::{AttachArg, CommonArgs, CompareArgs, Mode, RunArgs};
use crate::metrics::{comparison_table, RunSummary};
use crate::output::{ensure_writable, run_dir, write_atomic};
use crate::record::RunRecord;
use crate::stack::{self, Outcome, Pids, ProcessMode, RtPlan, StackConfig, StopFlag};
use crate::{inprocess, plots, scenarios};
use anyhow::{Context, Result};
use puma_shared::scenario::{ControllerChoice, Scenario};
use puma_shared::topology::Role;
use serde::Serialize;
use std::path::Path;
use std::process::ExitCode;
use std::time::Duration;

/// `summary.json`: the run's numbers. Keys are a contract: later versions add, never rename.
#[derive(Debug, Clone, Serialize)]
pub struct SummaryFile {
    /// The metrics of the run.
    #[serde(flatten)]
    pub run: RunSummary,
    /// Scenario file the run used.
    pub scenario_file: String,
    /// `completed`, `safe-stop` or `interrupted`.
    pub status: String,
    /// Why the run stopped early (one line), if it did.
    pub stop_reason: Option<String>,
    /// Whether the plant's brakes were engaged at the end (a safe stop).
    pub brakes_engaged: bool,
    /// Timing of a process run (`null` in-process).
    pub timing: Option<TimingSummary>,
    /// Pids of a process run (`null` in-process).
    pub processes: Option<Pids>,
    /// The run id of a process run (names its iceoryx2 services).
    pub run_id: Option<String>,
    /// Warnings (refused RT knobs, gains near a limit, ...).
    pub warnings: Vec<String>,
    /// Log events (deadline misses, skips, ...), first 200.
    pub events: Vec<String>,
}

/// The result of one run.
pub struct RunOutput {
    /// Every tick's samples.
    pub record: RunRecord,
    /// Its metrics.
    pub summary: RunSummary,
    /// How it ended.
    pub outcome: Outcome,
    /// What went into summary.json.
    pub file: SummaryFile,
}

impl RunOutput {
    /// The exit status for this outcome: 0 completed, 1 safe stop, 128 + signal interrupted.
    pub fn exit_code(&self) -> ExitCode {
        match &self.outcome {
            Outcome::Completed => ExitCode::SUCCESS,
            Outcome::SafeStop { .. } => ExitCode::from(1),
            Outcome::Interrupted { signal, .. } => ExitCode::from((128 + signal).min(255) as u8),
        }
    }

    /// The one-line reason of an early stop.
    pub fn stop_line(&self, dt_s: f64) -> Option<String> {
        match &self.outcome {
            Outcome::Completed => None,
            Outcome::SafeStop { tick, reason } => Some(format!(
                "safe stop at tick {tick} (t = {:.3} s): {reason}; V = 0, brakes engaged",
                *tick as f64 * dt_s
            )),
            Outcome::Interrupted { tick, signal } => Some(format!(
                "interrupted by signal {signal} at tick {tick} (t = {:.3} s); plant, controller and supervisor stopped in order",
                *tick as f64 * dt_s
            )),
        }
    }
}

fn load_scenario(arg: Option<&str>, common: &CommonArgs) -> Result<(Scenario, Vec<String>)> {
    let mut scenario = scenarios::resolve(arg)?;
    if let Some(d) = common.duration {
        scenario = scenario.with_duration(d, "--duration")?;
    }
    let warnings = scenario.warnings();
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    Ok((scenario, warnings))
}

/// Run one scenario with one controller in the mode asked for and write its folder.
pub fn execute(
    scenario: &Scenario,
    controller: ControllerChoice,
    common: &CommonArgs,
    dir: &Path,
    stop: &StopFlag,
    mut warnings: Vec<String>,
) -> Result<RunOutput> {
    // The scenario's text goes into the run folder first: the children read this copy.
    let scenario_file = dir.join("scenario.toml");
    write_atomic(&scenario_file, scenario.source.as_bytes())
        .with_context(|| format!("writing {}", scenario_file.display()))?;
    let (record, outcome, timing, processes, run_id, events) = match common.mode {
        Mode::Inprocess => {
            let record = inprocess::run(scenario, controller).context("in-process run")?;
            (record, Outcome::Completed, None, None, None, Vec::new())
        }
        Mode::Realtime | Mode::Lockstep => {
            let cfg = StackConfig {
                mode: if common.mode == Mode::Realtime {
                    ProcessMode::Realtime
                } else {
                    ProcessMode::Lockstep
                },
                controller,
                rt: RtPlan::from_scenario(scenario, &common.rt.overrides()),
                scenario_file: std::fs::canonicalize(&scenario_file)
                    .unwrap_or(scenario_file.clone()),
                attach: common.attach.map(|a| match a {
                    AttachArg::Plant => Role::Plant,
                    AttachArg::Controller => Role::Controller,
                }),
                connect_timeout: Duration::from_secs_f64(
                    common
                        .connect_timeout
                        .unwrap_or(if common.attach.is_some() { 300.0 } else { 10.0 })
                        .max(0.1),
                ),
                verbose: common.verbose,
                wake_lead_us: common
                    .rt
                    .wake_lead_us
                    .or_else(|| (common.rt.rt == Some(crate::cli::Switch::Off)).then_some(0))
                    .unwrap_or(scenario.realtime.wake_lead_us),
                child_exe: None,
            };
            let run = stack::run(scenario, &cfg, stop).context("process run")?;
            for w in &run.warnings {
                eprintln!("warning: {w}");
            }
            warnings.extend(run.warnings.iter().cloned());
            let timing = TimingSummary::of(&run);
            let events = stack::describe_events(run.accountant.events(), scenario.dt_s, 200);
            (
                run.record,
                run.outcome,
                Some(timing),
                Some(run.pids),
                Some(run.run_id),
                events,
            )
        }
    };
    let summary = RunSummary {
        mode: common.mode.name().to_string(),
        ..RunSummary::of(&record, &scenario.nominal_model())
    };
    let (status, stop_reason) = match &outcome {
        Outcome::Completed => ("completed", None),
        Outcome::SafeStop { reason, .. } => ("safe-stop", Some(reason.clone())),
        Outcome::Interrupted { signal, .. } => ("interrupted", Some(format!("signal {signal}"))),
    };
    let file = SummaryFile {
        run: summary.clone(),
        scenario_file: scenario.path.display().to_string(),
        status: status.to_string(),
        stop_reason,
        brakes_engaged: record
            .ticks
            .last()
            .is_some_and(|t| t.state.flags & puma_shared::messages::STATE_FLAG_BRAKED != 0),
        timing,
        processes,
        run_id,
        warnings,
        events,
    };
    let json = serde_json::to_vec_pretty(&file)?;
    write_atomic(&dir.join("summary.json"), &json)
        .with_context(|| format!("writing {}", dir.join("summary.json").display()))?;
    if !common.no_plots && record.ticks.len() > 1 {
        plots::plot_run(&record, dir).context("writing the plots")?;
    }
    Ok(RunOutput {
        record,
        summary,
        outcome,
        file,
    })
}

fn print_run(out: &RunOutput, dt_s: f64) {
    print!("{}", out.summary.table());
    if let Some(t) = &out.file.timing {
        print!("{}", t.table(&out.summary.mode));
    }
    for e in out.file.events.iter().take(10) {
        println!("  {e}");
    }
    if out.file.events.len() > 10 {
        println!(
            "  ... {} more events in summary.json",
            out.file.events.len() - 10
        );
    }
    if let Some(line) = out.stop_line(dt_s) {
        println!("{line}");
    }
}

/// `puma-supervisor run`.
pub fn run(args: &RunArgs) -> Result<ExitCode> {
    let stop = StopFlag::install().context("installing the signal handlers")?;
    let (scenario, warnings) = load_scenario(args.scenario.as_deref(), &args.common)?;
    let controller = args
        .controller
        .map(ControllerChoice::from)
        .unwrap_or(scenario.controller.kind);
    let dir = run_dir(
        args.common.out.as_deref(),
        &scenario.name,
        controller.kind().name(),
    )?;
    let out = execute(&scenario, controller, &args.common, &dir, &stop, warnings)?;
    print_run(&out, scenario.dt_s);
    println!("wrote {}", dir.join("summary.json").display());
    if let Some(line) = out.stop_line(scenario.dt_s) {
        eprintln!("{line}");
    }
    Ok(out.exit_code())
}

/// `compare.json`: both summaries and the ratios SMC / ANSMC.
#[derive(Debug, Clone, Serialize)]
struct CompareFile<'a> {
    scenario: &'a str,
    ansmc: &'a RunSummary,
    smc: &'a RunSummary,
    ratios_smc_over_ansmc: Ratios,
}

#[derive(Debug, Clone, Serialize)]
struct Ratios {
    worst_rms_error: f64,
    total_variation: f64,
    energy: f64,
    peak_abs_v: f64,
}

/// `puma-supervisor compare`.
pub fn compare(args: &CompareArgs) -> Result<ExitCode> {
    let stop = StopFlag::install().context("installing the signal handlers")?;
    let (scenario, warnings) = load_scenario(Some(&args.scenario), &args.common)?;
    let dir = run_dir(args.common.out.as_deref(), &scenario.name, "compare")?;
    let mut results = Vec::new();
    for c in [ControllerChoice::Ansmc, ControllerChoice::Smc] {
        let sub = dir.join(c.kind().name());
        ensure_writable(&sub, "--out")?;
        let out = execute(&scenario, c, &args.common, &sub, &stop, warnings.clone())?;
        if let Some(line) = out.stop_line(scenario.dt_s) {
            eprintln!("{}: {line}", c.kind().name());
            return Ok(out.exit_code());
        }
        results.push(out);
    }
    let (a, b) = (&results[0], &results[1]);
    let peak = |s: &RunSummary| s.control.peak_abs_v.iter().fold(0.0f64, |m, x| m.max(*x));
    let file = CompareFile {
        scenario: &scenario.name,
        ansmc: &a.summary,
        smc: &b.summary,
        ratios_smc_over_ansmc: Ratios {
            worst_rms_error: b.summary.worst_rms() / a.summary.worst_rms(),
            total_variation: b.summary.control.total_variation_sum()
                / a.summary.control.total_variation_sum(),
            energy: b.summary.control.energy_sum() / a.summary.control.energy_sum(),
            peak_abs_v: peak(&b.summary) / peak(&a.summary),
        },
    };
    write_atomic(
        &dir.join("compare.json"),
        &serde_json::to_vec_pretty(&file)?,
    )?;
    if !args.common.no_plots {
        plots::plot_compare(&a.record, &b.record, &dir).context("writing the comparison plots")?;
    }
    print!("{}", comparison_table(&a.summary, &b.summary));
    for (o, name) in [(a, "ANSMC"), (b, "SMC")] {
        if let Some(t) = &o.file.timing {
            println!("{name}:");
            print!("{}", t.table(&o.summary.mode));
        }
    }
    println!(
        "wrote {} (ansmc/, smc/, compare.json, compare-*.png)",
        dir.display()
    );
    Ok(ExitCode::SUCCESS)
}
