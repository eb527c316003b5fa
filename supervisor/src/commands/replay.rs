//! `puma-supervisor replay` and `resim`: a recording re-run open loop (its recorded voltages
//! into the plant) or closed loop (a controller on the re-simulated plant), compared bit for
//! bit.

use super::run::recording_line;
use crate::output::{ensure_writable, write_atomic, BadInput};
use anyhow::{Context, Result};
use puma_analysis::plots;
use puma_recording::mcap_log::{self, LogInfo};
use std::path::Path;
use std::process::ExitCode;

/// A replay or re-simulation problem: the file or an override is bad input (exit status 2),
/// a re-run that cannot go on is an error (1).
fn replay_error(e: crate::replay::ReplayError) -> anyhow::Error {
    use crate::replay::ReplayError;
    match e {
        ReplayError::Run { .. } => anyhow::Error::new(e),
        ReplayError::Scenario(s) => anyhow::Error::new(s),
        other => anyhow::Error::new(BadInput(other.to_string())),
    }
}

/// The `--set` texts, parsed.
fn parse_sets(sets: &[String]) -> Result<Vec<(String, toml::Value)>> {
    sets.iter()
        .map(|s| puma_scenario::parse_set(s, "--set").map_err(anyhow::Error::new))
        .collect()
}

/// Load a recording for `resim`, print its notes, check the (overridden) law's stability
/// limit and make the output folder.
fn replay_source(
    file: &Path,
    controller: Option<crate::cli::ControllerArg>,
    sets: &[String],
    out: Option<&Path>,
    default_dir: &str,
) -> Result<(crate::replay::Source, std::path::PathBuf)> {
    let overrides = parse_sets(sets)?;
    let src =
        crate::replay::load(file, controller.map(Into::into), &overrides).map_err(replay_error)?;
    let dir = announce(&src, file, out, default_dir)?;
    Ok((src, dir))
}

/// Print the notes of a recording read for a re-run, check the (overridden) law's stability
/// limit, make the output folder (`out`, else `default_dir` beside the file) and say what the
/// recording holds.
fn announce(
    src: &crate::replay::Source,
    file: &Path,
    out: Option<&Path>,
    default_dir: &str,
) -> Result<std::path::PathBuf> {
    for n in &src.notes {
        eprintln!("note: {n}");
    }
    for w in puma_controller::stability::check(&src.scenario)? {
        eprintln!("warning: {w}");
    }
    let dir = match out {
        Some(d) => d.to_path_buf(),
        None => file.parent().unwrap_or(Path::new(".")).join(default_dir),
    };
    ensure_writable(
        &dir,
        if out.is_some() {
            "--out"
        } else {
            "the default output folder"
        },
    )?;
    let r = &src.run.record.meta;
    println!(
        "{}: {} · {} · {} · {} ticks recorded (t = 0 to {:.3} s)",
        file.display(),
        r.scenario,
        r.controller.name().to_uppercase(),
        r.mode,
        src.ticks_recorded,
        src.last_tick as f64 * src.scenario.dt_s
    );
    Ok(dir)
}

/// Whether the user changed what re-runs (then a difference is the answer, not a failure).
fn changes_something(src: &crate::replay::Source, sets: &[String]) -> bool {
    !sets.is_empty() || src.controller != src.recorded_controller
}

fn joint_text(v: &[f64; 6], scale: f64, digits: usize) -> String {
    v.iter()
        .map(|x| format!("{:.*}", digits, x * scale))
        .collect::<Vec<_>>()
        .join(" ")
}

/// `puma-supervisor replay`.
pub fn replay(a: &crate::cli::ReplayArgs) -> Result<ExitCode> {
    let overrides = parse_sets(&a.set)?;
    let (src, r) = crate::replay::stream_replay(
        &a.file,
        a.controller.map(Into::into),
        &overrides,
        &a.set,
        !a.no_plots,
    )
    .map_err(replay_error)?;
    let dir = announce(&src, &a.file, a.out.as_deref(), "replay")?;
    let f = &r.file;
    println!(
        "replayed the {} states the recorded {} ran its law on into a fresh {}{}",
        f.ticks,
        f.source.recorded_controller.to_uppercase(),
        f.source.controller.to_uppercase(),
        if a.set.is_empty() {
            String::new()
        } else {
            format!(" with {}", a.set.join(", "))
        }
    );
    match f.first_divergent_tick {
        None if f.identical => println!("identical: {} of {} ticks", f.ticks, f.ticks),
        None => println!("nothing to compare: the recorded controller answered no state"),
        Some(k) => println!(
            "not identical: first divergent tick {k} (t = {:.3} s); {} of {} ticks identical; max |dV| per joint: {} V",
            k as f64 * src.scenario.dt_s,
            f.ticks_identical,
            f.ticks,
            joint_text(&f.max_abs_dv_v, 1.0, 4)
        ),
    }
    let json = dir.join("replay.json");
    write_atomic(&json, &serde_json::to_vec_pretty(f)?)
        .with_context(|| format!("writing {}", json.display()))?;
    let mut wrote = vec![json.display().to_string()];
    if let Some(series) = r.series.as_ref().filter(|s| !a.no_plots && !s.is_empty()) {
        let title = format!(
            "replay · {} · recorded {} vs replayed {}",
            src.run.record.meta.scenario,
            f.source.recorded_controller.to_uppercase(),
            f.source.controller.to_uppercase()
        );
        match plots::plot_comparison_paired(
            &title,
            "V (V)",
            ("recorded", "replayed"),
            || series.read(),
            true,
            &dir,
            "replay_voltages.png",
        ) {
            Ok(p) => wrote.push(p.display().to_string()),
            Err(e) => eprintln!("warning: {e}; the replay goes on without it"),
        }
    }
    println!("wrote {}", wrote.join(", "));
    Ok(if f.identical || changes_something(&src, &a.set) {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// `puma-supervisor resim`.
pub fn resim(a: &crate::cli::ResimArgs) -> Result<ExitCode> {
    let default_dir = if a.ignore_timing {
        "resim-ignore-timing"
    } else {
        "resim"
    };
    let (src, dir) = replay_source(&a.file, a.controller, &a.set, a.out.as_deref(), default_dir)?;
    let r = crate::replay::resim(&src, a.ignore_timing, &a.set).map_err(replay_error)?;
    let mut f = r.file.clone();
    print_resim(&src, &f, a.ignore_timing);
    // The re-run's own recording: replayable and re-simulatable in its turn.
    let mcap = dir.join("run.mcap");
    if write_resim_mcap(&src, &r, a.ignore_timing, &mcap)? {
        f.resim_mcap = Some(mcap.display().to_string());
    }
    let json = dir.join("resim.json");
    write_atomic(&json, &serde_json::to_vec_pretty(&f)?)
        .with_context(|| format!("writing {}", json.display()))?;
    let mut wrote = vec![json.display().to_string(), mcap.display().to_string()];
    if !a.no_plots && r.record.ticks.len() > 1 {
        match resim_figure(&src, &r, a.ignore_timing, &dir) {
            Ok(p) => wrote.push(p.display().to_string()),
            Err(e) => eprintln!("warning: {e}; the re-simulation goes on without it"),
        }
    }
    println!("wrote {}", wrote.join(", "));
    Ok(
        if f.identical || a.ignore_timing || changes_something(&src, &a.set) {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        },
    )
}

/// Print what a re-simulation did and found: the timing it imposed, whether the states are
/// identical, the tracking of both runs.
fn print_resim(src: &crate::replay::Source, f: &crate::replay::ResimFile, ignore_timing: bool) {
    let i = &f.imposed;
    if ignore_timing {
        println!(
            "re-simulated ticks 0 to {} in lock-step without the recorded timing (every voltage on time)",
            f.source.last_tick
        );
    } else {
        println!(
            "re-simulated the {} recorded states in lock-step with the recorded timing imposed: {} held voltage(s), {} tick(s) skipped or merged, {} state(s) without a law run, {} withheld command(s)",
            f.ticks, i.held_voltages, i.ticks_not_answered, i.states_without_law, i.withheld
        );
    }
    match f.first_divergent_tick {
        None if f.identical => println!("identical: {} of {} ticks", f.ticks, f.ticks),
        None => println!("nothing to compare"),
        Some(k) => println!(
            "not identical: first divergent tick {k} (t = {:.3} s); max |dq| per joint: {} mrad",
            k as f64 * src.scenario.dt_s,
            joint_text(&f.max_abs_dq_rad, 1e3, 4)
        ),
    }
    let worst = |t: &puma_analysis::metrics::Tracking| {
        (
            t.rms_rad.iter().fold(0.0f64, |m, x| m.max(*x)) * 1e3,
            t.max_rad.iter().fold(0.0f64, |m, x| m.max(*x)) * 1e3,
        )
    };
    let (rr, rm) = worst(&f.tracking.recorded);
    let (sr, sm) = worst(&f.tracking.resim);
    println!(
        "tracking, worst joint: recorded RMS {rr:.4} mrad, max {rm:.4} mrad; re-run RMS {sr:.4} mrad, max {sm:.4} mrad"
    );
}

/// Write the re-run's recording `mcap`; `false` (with a warning) if it is incomplete.
fn write_resim_mcap(
    src: &crate::replay::Source,
    r: &crate::replay::Resimulated,
    ignore_timing: bool,
    mcap: &Path,
) -> Result<bool> {
    let info = LogInfo {
        metadata: crate::replay::resim_metadata(src, ignore_timing),
        dt_s: src.scenario.dt_s,
        controller: src.controller.kind(),
        wall_offset_ns: mcap_log::wall_offset_ns(),
    };
    let lines = r.log_lines(&src.schedule);
    let mut writer = mcap_log::RecordWriter::create(mcap, &info, &r.record.meta, &lines)
        .with_context(|| format!("creating {}", mcap.display()))?;
    for t in &r.record.ticks {
        writer.push(t);
    }
    let stats = writer.finish("run stop: re-simulated", std::collections::BTreeMap::new());
    if let Some(line) = recording_line(&stats.status(), &mcap.display().to_string()) {
        eprintln!("warning: {line}");
        return Ok(false);
    }
    Ok(true)
}

/// `resim_errors.png`: the tracking error of the recorded run and of its re-run, over the
/// recorded ticks.
fn resim_figure(
    src: &crate::replay::Source,
    r: &crate::replay::Resimulated,
    ignore_timing: bool,
    dir: &Path,
) -> Result<std::path::PathBuf, plots::PlotError> {
    let keep: std::collections::BTreeSet<u64> = src.ticks().map(|t| t.tick.seq).collect();
    // The tracking error e = q_d - q, mrad: what the timing cost.
    let e = |t: &puma_record::record::TickRecord| -> [f64; 6] {
        core::array::from_fn(|j| (t.tick.q_d[j] - t.state.q[j]) * 1e3)
    };
    let rec: Vec<(f64, [f64; 6])> = src
        .ticks()
        .map(|t| (src.run.record.time_of(t), e(t)))
        .collect();
    let sim: Vec<(f64, [f64; 6])> = r
        .record
        .ticks
        .iter()
        .filter(|t| keep.contains(&t.tick.seq))
        .map(|t| (t.tick.seq as f64 * src.scenario.dt_s, e(t)))
        .collect();
    let title = format!(
        "resim · {} · tracking error e = q_d − q, recorded vs re-run{}",
        src.run.record.meta.scenario,
        if ignore_timing {
            " without the recorded timing"
        } else {
            ""
        }
    );
    plots::plot_comparison(
        &title,
        "e (mrad)",
        plots::JointSeries {
            label: "recorded",
            points: &rec,
        },
        plots::JointSeries {
            label: "re-run",
            points: &sim,
        },
        true,
        dir,
        "resim_errors.png",
    )
}
