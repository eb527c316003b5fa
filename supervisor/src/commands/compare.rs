//! `puma-supervisor compare`: the ANSMC and the SMC (and an ANSMC variant) on one scenario,
//! side by side, as the paper compares them.

use super::run::{execute, prepare, Prepared, RunOutput, EXIT_RECORDING_INCOMPLETE};
use crate::cli::CompareArgs;
use crate::output::{ensure_writable, run_dir, write_atomic, BadInput};
use anyhow::{Context, Result};
use puma_analysis::metrics::{comparison_table, per_joint_table, RunSummary};
use puma_analysis::plots;
use puma_scenario::{ControllerChoice, Scenario};
use puma_stack::processes::StopFlag;
use serde::Serialize;
use std::ops::ControlFlow;
use std::path::Path;
use std::process::ExitCode;

/// `compare.json`: both summaries and the ratios SMC / ANSMC; with an ANSMC variant, its
/// summary and what it changed.
#[derive(Debug, Clone, Serialize)]
struct CompareFile<'a> {
    scenario: &'a str,
    ansmc: &'a RunSummary,
    smc: &'a RunSummary,
    ratios_smc_over_ansmc: Ratios,
    /// The ANSMC variant's run (`--variant`, or a scenario beyond the paper's law).
    #[serde(skip_serializing_if = "Option::is_none")]
    ansmc_variant: Option<&'a RunSummary>,
    /// What the variant is.
    #[serde(skip_serializing_if = "Option::is_none")]
    variant: Option<VariantFile<'a>>,
}

#[derive(Debug, Clone, Serialize)]
struct Ratios {
    worst_rms_error: f64,
    total_variation: f64,
    energy: f64,
    peak_abs_v: f64,
}

impl Ratios {
    /// `b / a` of the worst-joint RMS, the total variation, the energy and the peak |V|.
    fn of(a: &RunSummary, b: &RunSummary) -> Self {
        let peak = |s: &RunSummary| s.control.peak_abs_v.iter().fold(0.0f64, |m, x| m.max(*x));
        Ratios {
            worst_rms_error: b.worst_rms() / a.worst_rms(),
            total_variation: b.control.total_variation_sum() / a.control.total_variation_sum(),
            energy: b.control.energy_sum() / a.control.energy_sum(),
            peak_abs_v: peak(b) / peak(a),
        }
    }
}

/// The variant of `compare.json`.
#[derive(Debug, Clone, Serialize)]
struct VariantFile<'a> {
    /// The `--variant` overrides, as given (empty: the scenario's own `[controller.ansmc]`).
    set: &'a [String],
    /// The variant's effective `[controller.ansmc]`.
    controller_ansmc: &'a puma_scenario::AnsmcGains,
    /// SMC / variant.
    ratios_smc_over_variant: Ratios,
}

/// `--variant` of `compare`: `controller.ansmc.KEY=VALUE` overrides, parsed.
fn variant_sets(texts: &[String]) -> Result<Vec<(String, toml::Value)>> {
    texts
        .iter()
        .map(|t| {
            let (key, value) = puma_scenario::parse_set(t, "--variant")?;
            if !key.starts_with("controller.ansmc.") {
                return Err(BadInput(format!(
                    "--variant {t:?}: {key} is not a key of the ANSMC; accepted: \
                     controller.ansmc.KEY=VALUE, e.g. controller.ansmc.friction_feedforward=desired \
                     (--mode, --duration and --inject change all the runs of a comparison)"
                ))
                .into());
            }
            Ok((key, value))
        })
        .collect()
}

/// The paper's ANSMC of `scenario`: every key beyond the paper's law set back to `none`.
fn paper_law(scenario: &Scenario) -> Result<Scenario> {
    if scenario.controller.ansmc.is_paper_law() {
        return Ok(scenario.clone());
    }
    let none = puma_scenario::AnsmcGains::BEYOND_PAPER_KEYS.map(|k| {
        (
            format!("controller.ansmc.{k}"),
            toml::Value::String("none".into()),
        )
    });
    Ok(scenario.with_overrides(&none, "compare (the paper's ANSMC)")?)
}

/// `puma-supervisor compare`.
pub fn compare(args: &CompareArgs) -> Result<ExitCode> {
    let stop = StopFlag::install().context("installing the signal handlers")?;
    let prepared = prepare(Some(&args.scenario), &args.common)?;
    let scenario = &prepared.scenario;
    let variant = variant_run(&prepared, &args.variant)?;
    let paper = Prepared {
        scenario: paper_law(scenario)?,
        schedule: prepared.schedule.clone(),
        warnings: prepared.warnings.clone(),
    };
    let dir = run_dir(args.common.out.as_deref(), &scenario.name, "compare")?;
    let results = match run_all(&paper, variant.as_ref(), args, &dir, &stop, scenario.dt_s)? {
        ControlFlow::Continue(results) => results,
        ControlFlow::Break(code) => return Ok(code),
    };
    // A run whose recording or summary is incomplete makes the comparison's status 3 too.
    let mut incomplete = results
        .iter()
        .any(|o| !(o.file.recording.complete && o.summary_written));
    let a = &results[0];
    let b = &results[results.len() - 1];
    let v = variant.as_ref().map(|p| (&results[1], p));
    let file = CompareFile {
        scenario: &scenario.name,
        ansmc: &a.summary,
        smc: &b.summary,
        ratios_smc_over_ansmc: Ratios::of(&a.summary, &b.summary),
        ansmc_variant: v.map(|(o, _)| &o.summary),
        variant: v.map(|(o, p)| VariantFile {
            set: &args.variant,
            controller_ansmc: &p.scenario.controller.ansmc,
            ratios_smc_over_variant: Ratios::of(&o.summary, &b.summary),
        }),
    };
    if !write_compare_json(&dir, &file)? {
        incomplete = true;
    }
    if !args.common.no_plots {
        for e in plots::compare_figures(&a.tally.envelope, &b.tally.envelope, &dir).failed {
            eprintln!("warning: {e}; the comparison goes on without it");
        }
    }
    print_tables(a, b, v);
    println!(
        "wrote {} (ansmc/, {}smc/, compare.json, compare-*.png)",
        dir.display(),
        if v.is_some() { "ansmc-variant/, " } else { "" }
    );
    Ok(if incomplete {
        ExitCode::from(EXIT_RECORDING_INCOMPLETE)
    } else {
        ExitCode::SUCCESS
    })
}

/// The variant of a comparison: the scenario with the `--variant` overrides `texts`, or the
/// scenario itself when it goes beyond the paper's law (the ANSMC and SMC columns then run the
/// paper's law); `None` for neither. The stability warnings of the overridden law are printed.
fn variant_run(prepared: &Prepared, texts: &[String]) -> Result<Option<Prepared>> {
    let scenario = &prepared.scenario;
    let sets = variant_sets(texts)?;
    if sets.is_empty() && scenario.controller.ansmc.is_paper_law() {
        return Ok(None);
    }
    let s = scenario.with_overrides(&sets, "--variant")?;
    let mut warnings = prepared.warnings.clone();
    if !sets.is_empty() {
        for w in puma_controller::stability::check(&s)? {
            eprintln!("warning: variant: {w}");
            warnings.push(w);
        }
    }
    Ok(Some(Prepared {
        scenario: s,
        schedule: prepared.schedule.clone(),
        warnings,
    }))
}

/// Run the comparison's runs into `dir`, each into its own folder: the paper's ANSMC, the
/// variant (if any), the SMC. A run that was stopped ends the comparison with its exit status.
fn run_all(
    paper: &Prepared,
    variant: Option<&Prepared>,
    args: &CompareArgs,
    dir: &Path,
    stop: &StopFlag,
    dt_s: f64,
) -> Result<ControlFlow<ExitCode, Vec<RunOutput>>> {
    let mut plan = vec![(paper, ControllerChoice::Ansmc, "ansmc")];
    if let Some(v) = variant {
        plan.push((v, ControllerChoice::Ansmc, "ansmc-variant"));
    }
    plan.push((paper, ControllerChoice::Smc, "smc"));
    let mut results = Vec::new();
    for (p, c, name) in plan {
        let sub = dir.join(name);
        ensure_writable(&sub, "--out")?;
        let out = execute(p, c, &args.common, &sub, stop)?;
        if let Some(line) = out.recording_line() {
            eprintln!("{name}: {line}");
        }
        if let Some(line) = out.stop_line(dt_s) {
            eprintln!("{name}: {line}");
            return Ok(ControlFlow::Break(out.exit_code()));
        }
        results.push(out);
    }
    Ok(ControlFlow::Continue(results))
}

/// Write `compare.json` into `dir`; `false` if it could not be (its content then goes to
/// stderr).
fn write_compare_json(dir: &Path, file: &CompareFile) -> Result<bool> {
    let compare_json = serde_json::to_vec_pretty(file)?;
    let compare_path = dir.join("compare.json");
    if let Err(e) = write_atomic(&compare_path, &compare_json) {
        eprintln!(
            "error: {} cannot be written ({e}); its content follows on stderr:",
            compare_path.display()
        );
        eprintln!("{}", String::from_utf8_lossy(&compare_json));
        return Ok(false);
    }
    Ok(true)
}

/// Print the comparison: ANSMC against SMC, the per-joint table (with the variant `v`, if
/// any), and each run's timing.
fn print_tables(a: &RunOutput, b: &RunOutput, v: Option<(&RunOutput, &Prepared)>) {
    print!("{}", comparison_table(&a.summary, &b.summary));
    let mut columns = vec![("ANSMC", &a.summary)];
    if let Some((o, p)) = v {
        println!("variant: ANSMC with {}", variant_label(&p.scenario));
        columns.push(("variant", &o.summary));
    }
    columns.push(("SMC", &b.summary));
    print!("{}", per_joint_table(&columns));
    let mut names = vec![(a, "ANSMC")];
    if let Some((o, _)) = v {
        names.push((o, "ANSMC variant"));
    }
    names.push((b, "SMC"));
    for (o, name) in names {
        if let Some(t) = &o.file.timing {
            println!("{name}:");
            print!("{}", t.table(&o.summary.mode));
        }
    }
}

/// What an ANSMC variant is, in the words of its scenario keys: its `[controller.ansmc]` keys
/// beyond the paper (with `friction_epsilon` where a smooth sign uses it), and any gain that
/// differs from the paper's defaults.
fn variant_label(s: &Scenario) -> String {
    use puma_scenario::{AnsmcGains, FrictionFeedforward};
    let a = &s.controller.ansmc;
    let d = AnsmcGains::default();
    let mut parts = vec![format!(
        "friction_feedforward = {}",
        a.friction_feedforward.name()
    )];
    if matches!(
        a.friction_feedforward,
        FrictionFeedforward::Smooth | FrictionFeedforward::Desired
    ) {
        parts.push(format!(
            "friction_epsilon = {}",
            gains_text(&a.friction_epsilon)
        ));
    }
    parts.push(format!(
        "gravity_feedforward = {}",
        a.gravity_feedforward.name()
    ));
    for (name, x, y) in [
        ("lambda", a.lambda, d.lambda),
        ("d", a.d, d.d),
        ("eta", a.eta, d.eta),
    ] {
        if x != y {
            parts.push(format!("{name} = {}", gains_text(&x)));
        }
    }
    parts.join(", ")
}

/// A per-joint gain as a scenario file writes it: one number, or an array of six.
fn gains_text(g: &puma_scenario::JointGains) -> String {
    let v = g.0;
    if v.iter().all(|x| *x == v[0]) {
        format!("{}", v[0])
    } else {
        format!("{v:?}")
    }
}
