//! `puma-supervisor replay` and `resim`: a recording re-run open loop (its recorded voltages
//! into the plant) or closed loop (a controller on the re-simulated plant), compared bit for
//! bit.

use super::run::recording_line;
use crate::output::{ensure_writable, write_atomic, BadInput};
use anyhow::{Context, Result};
use puma_analysis::plots;
use puma_recording::mcap_log::{LogError, RecordWriter};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// A replay or re-simulation problem: the file or an override is bad input (exit status 2),
/// a re-run that cannot go on is an error (1).
fn replay_error(e: crate::replay::ReplayError) -> anyhow::Error {
    use crate::replay::ReplayError;
    match e {
        ReplayError::Run { .. } => anyhow::Error::new(e),
        ReplayError::Scenario(s) => anyhow::Error::new(s),
        ReplayError::Prepare(e) => e,
        other => anyhow::Error::new(BadInput(other.to_string())),
    }
}

/// The `--set` texts, parsed.
fn parse_sets(sets: &[String]) -> Result<Vec<(String, toml::Value)>> {
    sets.iter()
        .map(|s| puma_scenario::parse_set(s, "--set").map_err(anyhow::Error::new))
        .collect()
}

/// The output folder (`out`, else `default_dir` beside the file), and how errors name it.
fn output_dir(file: &Path, out: Option<&Path>, default_dir: &str) -> (PathBuf, &'static str) {
    match out {
        Some(d) => (d.to_path_buf(), "--out"),
        None => (
            file.parent().unwrap_or(Path::new(".")).join(default_dir),
            "the default output folder",
        ),
    }
}

/// Print the notes of a recording read for a re-run, check the (overridden) law's stability
/// limit, make the output folder (`out`, else `default_dir` beside the file) and say what the
/// recording holds.
fn announce(
    src: &crate::replay::Source,
    file: &Path,
    out: Option<&Path>,
    default_dir: &str,
) -> Result<PathBuf> {
    print_notes(src)?;
    let (dir, origin) = output_dir(file, out, default_dir);
    ensure_writable(&dir, origin)?;
    print_header(src, file);
    Ok(dir)
}

/// Print the notes of a recording read for a re-run and the warnings of the (overridden)
/// law's stability limit; an error beyond it.
fn print_notes(src: &crate::replay::Source) -> Result<()> {
    for n in &src.notes {
        eprintln!("note: {n}");
    }
    for w in puma_controller::stability::check(&src.scenario)? {
        eprintln!("warning: {w}");
    }
    Ok(())
}

/// Say what a recording read for a re-run holds.
fn print_header(src: &crate::replay::Source, file: &Path) {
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

/// The folders of `dir` that do not exist yet, the deepest first (those making it creates).
fn missing_folders(dir: &Path) -> Vec<PathBuf> {
    dir.ancestors()
        .take_while(|d| !d.as_os_str().is_empty() && !d.exists())
        .map(Path::to_path_buf)
        .collect()
}

/// `puma-supervisor resim`: the recording re-simulated as it is read, the re-run's recording
/// written as it goes; everything printed and written as when the recording was read first.
pub fn resim(a: &crate::cli::ResimArgs) -> Result<ExitCode> {
    let default_dir = if a.ignore_timing {
        "resim-ignore-timing"
    } else {
        "resim"
    };
    let overrides = parse_sets(&a.set)?;
    let (dir, origin) = output_dir(&a.file, a.out.as_deref(), default_dir);
    let missing = missing_folders(&dir);
    let mcap = dir.join("run.mcap");
    let prepare = |setup: &crate::replay::Setup| -> Result<()> {
        puma_controller::stability::check(&setup.scenario)?;
        ensure_writable(&dir, origin)?;
        Ok(())
    };
    let options = crate::replay::ResimOptions {
        controller: a.controller.map(Into::into),
        overrides: &overrides,
        sets: &a.set,
        ignore_timing: a.ignore_timing,
        plots: !a.no_plots,
        mcap: &mcap,
        prepare: &prepare,
    };
    let (src, r) = match crate::replay::stream_resim(&a.file, &options) {
        Ok(done) => done,
        Err(e) => {
            // The recording cannot be re-run: nothing made for it stays.
            for d in &missing {
                let _ = std::fs::remove_dir(d);
            }
            return Err(replay_error(e));
        }
    };
    print_notes(&src)?;
    let r = match r {
        // The output folder could not be made: said before what the recording holds.
        Err(crate::replay::ReplayError::Prepare(e)) => return Err(e),
        r => r,
    };
    print_header(&src, &a.file);
    let r = r.map_err(replay_error)?;
    let mut f = r.file.clone();
    print_resim(&src, &f, a.ignore_timing);
    // The re-run's own recording: replayable and re-simulatable in its turn.
    if finish_resim_mcap(r.writer, &mcap)? {
        f.resim_mcap = Some(mcap.display().to_string());
    }
    let json = dir.join("resim.json");
    write_atomic(&json, &serde_json::to_vec_pretty(&f)?)
        .with_context(|| format!("writing {}", json.display()))?;
    let mut wrote = vec![json.display().to_string(), mcap.display().to_string()];
    if let Some(fig) = r.figure.filter(|_| !a.no_plots && r.ticks_run > 1) {
        let drawn = fig
            .map_err(|e| format!("the series of the figure: {e}"))
            .and_then(|fig| {
                resim_figure(&src, &fig, a.ignore_timing, &dir).map_err(|e| e.to_string())
            });
        match drawn {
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

/// Finish the re-run's recording `mcap` (every tick written); `false` (with a warning) if it
/// is incomplete.
fn finish_resim_mcap(writer: Result<RecordWriter<'static>, LogError>, mcap: &Path) -> Result<bool> {
    let mut writer = writer.with_context(|| format!("creating {}", mcap.display()))?;
    // A write that failed as the re-run went is said here, as when the file was written after.
    if let Some(w) = writer.failure_warning() {
        eprintln!("{w}");
    }
    writer.announce_failures(true);
    let stats = writer.finish("run stop: re-simulated", std::collections::BTreeMap::new());
    if let Some(line) = recording_line(&stats.status(), &mcap.display().to_string()) {
        eprintln!("warning: {line}");
        return Ok(false);
    }
    Ok(true)
}

/// `resim_errors.png`: the tracking error of the recorded run and of its re-run, over the
/// recorded ticks (spilled to disk as the re-run went).
fn resim_figure(
    src: &crate::replay::Source,
    fig: &crate::replay::Figure,
    ignore_timing: bool,
    dir: &Path,
) -> Result<PathBuf, plots::PlotError> {
    let title = format!(
        "resim · {} · tracking error e = q_d − q, recorded vs re-run{}",
        src.run.record.meta.scenario,
        if ignore_timing {
            " without the recorded timing"
        } else {
            ""
        }
    );
    plots::plot_comparison_streams(
        &title,
        "e (mrad)",
        ("recorded", "re-run"),
        || fig.recorded.read(),
        || fig.resim.read(),
        true,
        dir,
        "resim_errors.png",
    )
}
