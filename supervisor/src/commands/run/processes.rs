//! A process run: the recorder's thread, the stack of three processes (`puma_stack`), the
//! summary written while it goes, and the timing of the run.

use super::metadata::rt_plan;
use super::progress::Progress;
use super::summary::{outcome_text, RunningSummary};
use super::{Prepared, Ran, RunFiles};
use crate::cli::{AttachArg, CommonArgs, Mode, Switch};
use anyhow::{Context, Result};
use puma_analysis::tally::{RunTally, SnapshotSlot};
use puma_messages::{ControllerKind, Role};
use puma_record::log::{Level, LogRecord, INCOMPLETE_LINE};
use puma_record::record::RunMeta;
use puma_recording::live::LiveTap;
use puma_recording::mcap_log::{LogSender, Logger, Recorded};
use puma_scenario::{ControllerChoice, Scenario};
use puma_stack::accounting::TimingSummary;
use puma_stack::processes::{self, ProcessMode, StackConfig, StackRun, StopFlag};
use std::sync::Arc;
use std::time::Duration;

/// The stack's configuration of a process run from the command line.
fn stack_config(
    scenario: &Scenario,
    controller: ControllerChoice,
    common: &CommonArgs,
    files: &RunFiles,
    external: Option<&str>,
) -> StackConfig {
    StackConfig {
        mode: if common.mode == Mode::Realtime {
            ProcessMode::Realtime
        } else {
            ProcessMode::Lockstep
        },
        controller,
        rt: rt_plan(scenario, common, external.is_some()),
        scenario_file: std::fs::canonicalize(&files.scenario_file)
            .unwrap_or(files.scenario_file.clone()),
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
            .or_else(|| (common.rt.rt == Some(Switch::Off)).then_some(0))
            .unwrap_or(scenario.realtime.wake_lead_us),
        bin_dir: None,
        run_id: Some(files.run_id.clone()),
        progress: None,
        // A remote controller of the user's own is no command to start here: the bridge
        // starts in its place (and `external` only names it in the summary and recording).
        external: external
            .filter(|_| common.controller_remote.is_none())
            .map(str::to_string),
        remote: common.controller_remote.clone(),
        remote_external: common.controller_remote.is_some() && external.is_some(),
    }
}

/// Run `prepared` as three processes with `controller` (or `external`), recording into
/// `files` (and `tap`).
pub(crate) fn run(
    prepared: &Prepared,
    controller: ControllerChoice,
    common: &CommonArgs,
    files: &RunFiles,
    tap: Option<LiveTap>,
    stop: &StopFlag,
    external: Option<&str>,
) -> Result<Ran> {
    let (scenario, schedule) = (&prepared.scenario, &prepared.schedule);
    // The writer thread first: it must not inherit the supervisor's RT policy.
    let logger = Logger::spawn_live(
        &files.mcap_path,
        files.info.clone(),
        common.mode == Mode::Lockstep,
        tap,
    )
    .with_context(|| format!("creating {}", files.mcap_path.display()))?;
    let log = logger.sender();
    let mut cfg = stack_config(scenario, controller, common, files, external);
    let expected_s = match cfg.mode {
        ProcessMode::Realtime => scenario.duration_s,
        ProcessMode::Lockstep => scenario.ticks() as f64 / 25_000.0,
    };
    let progress = Progress::start(expected_s, scenario.ticks());
    cfg.progress = progress.as_ref().map(|p| p.tick.clone());
    let kind = match external {
        Some(_) => ControllerKind::External,
        None => controller.kind(),
    };
    let meta = RunMeta::of(scenario, kind, common.mode.name());
    let snapshot = Arc::new(SnapshotSlot::default());
    let running = RunningSummary::start(
        files.summary_file.clone(),
        meta.clone(),
        snapshot.clone(),
        scenario.path.display().to_string(),
        files.mcap_path.display().to_string(),
        log.clone(),
    );
    let mut tally = RunTally::new(meta, scenario.nominal_model(), schedule);
    // Every deadline decision goes to the faults' reports too.
    tally.faults.count_misses();
    tally.snapshot_slot = Some(snapshot);
    let sink = Recorded::new(tally, log.clone());
    let run = processes::run(scenario, &cfg, stop, &log, schedule, sink);
    running.stop();
    let progress_sched = progress.as_ref().and_then(|p| p.sched());
    drop(progress);
    let run = run.context("process run")?;
    let mut timing = TimingSummary::of(
        &run.accountant,
        run.ticks_scheduled,
        run.loop_wall_s,
        &run.rt,
    );
    let threads = &mut timing.rt.threads;
    threads.insert("loop".into(), run.loop_sched.clone());
    if let Some(s) = logger.thread_sched() {
        threads.insert("recorder".into(), s);
    }
    if let Some(s) = progress_sched {
        threads.insert("progress".into(), s);
    }
    if let Some(s) = run.dead_node_sched.clone() {
        threads.insert("dead-node-scan".into(), s);
    }
    threads.extend(run.keep_awake_sched.iter().cloned());
    timing.rt.keep_awake = Some(run.keep_awake.clone());
    let warnings = end_of_recording(scenario, &run, &timing, &log)?;
    let events = processes::describe_events(run.accountant.events(), scenario.dt_s, 200);
    // Every sender dropped (the loop's and the sink's): the writer thread ends.
    drop(log);
    let tally = run.accountant.sink.into_inner();
    // A recording that failed is no error: it is reported (`recording`), the run is whole.
    let stats = logger
        .finish()
        .with_context(|| format!("finishing {}", files.mcap_path.display()))?;
    Ok(Ran {
        events,
        tally,
        outcome: run.outcome,
        timing: Some(timing),
        processes: Some(run.pids),
        run_id: Some(run.run_id),
        stats,
        warnings,
    })
}

/// The last records of a process run: its result, what the recording lacks (loud, never
/// silent: on the terminal and in `/log`), the stop line. Returns the run's warnings.
fn end_of_recording(
    scenario: &Scenario,
    run: &StackRun<Recorded<RunTally>>,
    timing: &TimingSummary,
    log: &LogSender,
) -> Result<Vec<String>> {
    let mut warnings = Vec::new();
    for w in &run.warnings {
        eprintln!("warning: {w}");
        warnings.push(w.clone());
    }
    let mut end = std::collections::BTreeMap::new();
    end.insert("outcome".to_string(), serde_json::to_string(&run.outcome)?);
    end.insert("timing".to_string(), serde_json::to_string(timing)?);
    end.insert("processes".to_string(), serde_json::to_string(&run.pids)?);
    log.send(LogRecord::Metadata("run_result".into(), end));
    if let Some((first, last)) = log.dropped_span() {
        let text = format!(
            "{INCOMPLETE_LINE}: {} record(s) dropped because the writer fell behind, between ticks {first} and {last} (t = {:.3} s to {:.3} s)",
            log.dropped(),
            first as f64 * scenario.dt_s,
            last as f64 * scenario.dt_s
        );
        eprintln!("warning: {text}");
        log.send_blocking(LogRecord::Message {
            tick: last,
            level: Level::Warning,
            text: text.clone(),
            flush: true,
        });
        warnings.push(text);
    }
    let last = run.accountant.sink.inner.last.map_or(0, |t| t.tick.seq);
    log.send(LogRecord::Message {
        tick: last,
        level: Level::Info,
        text: format!("run stop: {}", outcome_text(&run.outcome)),
        flush: false,
    });
    Ok(warnings)
}
