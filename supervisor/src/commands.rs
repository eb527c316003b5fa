//! The subcommands of `puma-supervisor`.

use crate::cli::{CommonArgs, CompareArgs, RunArgs};
use crate::metrics::{comparison_table, RunSummary};
use crate::output::{run_dir, write_atomic, BadInput};
use crate::record::RunRecord;
use crate::{inprocess, plots, scenarios};
use anyhow::{Context, Result};
use puma_shared::scenario::{ControllerChoice, Scenario};
use serde::Serialize;
use std::path::Path;

/// `summary.json`: the run's numbers. Keys are a contract: later versions add, never rename.
#[derive(Debug, Clone, Serialize)]
pub struct SummaryFile {
    /// The metrics of the run.
    #[serde(flatten)]
    pub run: RunSummary,
    /// Scenario file the run used.
    pub scenario_file: String,
}

fn load_scenario(arg: Option<&str>, common: &CommonArgs) -> Result<Scenario> {
    let mut scenario = scenarios::resolve(arg)?;
    if let Some(d) = common.duration {
        scenario = scenario.with_duration(d, "--duration")?;
    }
    for w in scenario.warnings() {
        eprintln!("warning: {w}");
    }
    Ok(scenario)
}

/// Run one scenario with one controller and write its folder; returns the record and summary.
fn run_one(
    scenario: &Scenario,
    controller: ControllerChoice,
    common: &CommonArgs,
    dir: &Path,
) -> Result<(RunRecord, RunSummary)> {
    let record = inprocess::run(scenario, controller).context("in-process run")?;
    let summary = RunSummary::of(&record, &scenario.nominal_model());
    let file = SummaryFile {
        run: summary.clone(),
        scenario_file: scenario.path.display().to_string(),
    };
    let json = serde_json::to_vec_pretty(&file)?;
    write_atomic(&dir.join("summary.json"), &json)
        .with_context(|| format!("writing {}", dir.join("summary.json").display()))?;
    write_atomic(&dir.join("scenario.toml"), scenario.source.as_bytes())
        .with_context(|| format!("writing {}", dir.join("scenario.toml").display()))?;
    if !common.no_plots {
        plots::plot_run(&record, dir).context("writing the plots")?;
    }
    Ok((record, summary))
}

/// `puma-supervisor run`.
pub fn run(args: &RunArgs) -> Result<()> {
    let scenario = load_scenario(args.scenario.as_deref(), &args.common)?;
    let controller = args
        .controller
        .map(ControllerChoice::from)
        .unwrap_or(scenario.controller.kind);
    let dir = run_dir(
        args.common.out.as_deref(),
        &scenario.name,
        controller.kind().name(),
    )?;
    let (_, summary) = run_one(&scenario, controller, &args.common, &dir)?;
    print!("{}", summary.table());
    println!("wrote {}", dir.join("summary.json").display());
    Ok(())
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
pub fn compare(args: &CompareArgs) -> Result<()> {
    let scenario = load_scenario(Some(&args.scenario), &args.common)?;
    let dir = run_dir(args.common.out.as_deref(), &scenario.name, "compare")?;
    let mut results = Vec::new();
    for c in [ControllerChoice::Ansmc, ControllerChoice::Smc] {
        let sub = dir.join(c.kind().name());
        crate::output::ensure_writable(&sub, "--out").map_err(|e| BadInput(e.0))?;
        results.push(run_one(&scenario, c, &args.common, &sub)?);
    }
    let (a, b) = (&results[0], &results[1]);
    let peak = |s: &RunSummary| s.control.peak_abs_v.iter().fold(0.0f64, |m, x| m.max(*x));
    let file = CompareFile {
        scenario: &scenario.name,
        ansmc: &a.1,
        smc: &b.1,
        ratios_smc_over_ansmc: Ratios {
            worst_rms_error: b.1.worst_rms() / a.1.worst_rms(),
            total_variation: b.1.control.total_variation_sum() / a.1.control.total_variation_sum(),
            energy: b.1.control.energy_sum() / a.1.control.energy_sum(),
            peak_abs_v: peak(&b.1) / peak(&a.1),
        },
    };
    write_atomic(
        &dir.join("compare.json"),
        &serde_json::to_vec_pretty(&file)?,
    )?;
    if !args.common.no_plots {
        plots::plot_compare(&a.0, &b.0, &dir).context("writing the comparison plots")?;
    }
    print!("{}", comparison_table(&a.1, &b.1));
    println!(
        "wrote {} (ansmc/, smc/, compare.json, compare-*.png)",
        dir.display()
    );
    Ok(())
}
