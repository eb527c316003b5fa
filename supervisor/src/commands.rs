//! The subcommands of `puma-supervisor`.

use crate::cli::{AttachArg, CommonArgs, CompareArgs, Mode, RunArgs};
use crate::output::{ensure_writable, run_dir, write_atomic, BadInput, ReservedJson};
use anyhow::{Context, Result};
use puma_analysis::metrics::{comparison_table, per_joint_table, RunSummary};
use puma_analysis::plots;
use puma_analysis::tally::RunTally;
use puma_messages::ControllerKind;
use puma_messages::Role;
use puma_record::log::LogRecord;
use puma_record::outcome::{Outcome, Pids};
use puma_record::record::RunMeta;
use puma_record::schedule::Schedule;
use puma_recording::mcap_log::{self, LogInfo, Logger};
use puma_runtime::rt::RtPlan;
use puma_scenario::faults::FaultSpec;
use puma_scenario::{ControllerChoice, Scenario};
use puma_stack::accounting::TimingSummary;
use puma_stack::processes::{self, ProcessMode, StackConfig, StopFlag};
use puma_stack::{inprocess, scenarios};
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
    /// `completed`, `safe-stop`, `interrupted`, or `stopped` (a `--duration forever` run ended
    /// by SIGINT/SIGTERM, its normal end).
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
    /// The recording of every channel (next to this file).
    pub mcap: String,
    /// Records that never reached the recording (its writer fell behind), counted, never silent.
    pub log_dropped: u64,
    /// Messages in the recording.
    pub mcap_messages: u64,
    /// Every fault of the run with its parameters, ticks and measured effect.
    pub faults: Vec<puma_analysis::faults::FaultReport>,
    /// Voltage samples the plant rejected as non-finite (it held the last one).
    pub voltages_rejected: u64,
    /// Voltage samples the plant ignored as stale or out of order.
    pub voltages_stale: u64,
    /// Whether `run.mcap` holds the whole run: `complete` (no write failed, nothing dropped),
    /// and after a failed write (a full disk) where it stopped (`stopped_at_s`,
    /// `stopped_at_tick`: the last message in the file), the error and the records not written
    /// after it (`records_lost`). The run itself goes on to its end: the other keys cover it
    /// all.
    pub recording: mcap_log::RecordingStatus,
    /// While the run goes (`status: "running"`, rewritten at least every 10 s): its counters so
    /// far. Absent from the final file.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub running: Option<puma_record::record::RunCounters>,
    /// `--live`: the live stream's URL and rate, clients, messages sent and dropped (absent
    /// without `--live`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub live: Option<puma_recording::live::LiveSummary>,
    /// `--controller-cmd`: the command that ran as the controller (`controller` is then
    /// `external`; absent otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub controller_command: Option<String>,
}

/// How often a run rewrites its `summary.json` while it goes.
pub const SUMMARY_EVERY: Duration = Duration::from_secs(5);

/// The summary of a run still going: its numbers so far, `status: "running"`.
fn running_file(
    meta: &RunMeta,
    snap: &puma_analysis::tally::Snapshot,
    scenario_file: &str,
    mcap: &str,
    log_dropped: u64,
    failure: Option<&mcap_log::RecorderFailure>,
) -> SummaryFile {
    let run =
        puma_analysis::online::OnlineSummary::from_parts(meta.clone(), snap.tracking, snap.control)
            .summary();
    SummaryFile {
        run,
        scenario_file: scenario_file.to_string(),
        status: "running".into(),
        stop_reason: None,
        brakes_engaged: false,
        timing: None,
        processes: None,
        run_id: None,
        warnings: Vec::new(),
        events: Vec::new(),
        mcap: mcap.to_string(),
        log_dropped,
        mcap_messages: 0,
        faults: Vec::new(),
        voltages_rejected: 0,
        voltages_stale: 0,
        recording: mcap_log::RecordingStatus::of(failure, log_dropped),
        running: Some(snap.counters),
        live: None,
        controller_command: None,
    }
}

/// The thread that rewrites `summary.json` during a process run (an ordinary thread, off the
/// loop: it asks the loop for a [`puma_analysis::tally::Snapshot`] and writes the file itself).
struct RunningSummary {
    done: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl RunningSummary {
    fn start(
        file: ReservedJson,
        meta: RunMeta,
        slot: std::sync::Arc<puma_analysis::tally::SnapshotSlot>,
        scenario_file: String,
        mcap: String,
        log: mcap_log::LogSender,
    ) -> Self {
        use std::sync::atomic::{AtomicBool, Ordering};
        let done = std::sync::Arc::new(AtomicBool::new(false));
        let d = done.clone();
        let thread = std::thread::Builder::new()
            .name("summary".into())
            .spawn(move || {
                let mut next = std::time::Instant::now() + SUMMARY_EVERY;
                while !d.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(50));
                    if std::time::Instant::now() < next {
                        continue;
                    }
                    slot.request();
                    next = std::time::Instant::now() + SUMMARY_EVERY;
                    // The loop answers within a tick or two.
                    let asked = std::time::Instant::now();
                    let snap = loop {
                        if let Some(s) = slot.take() {
                            break Some(s);
                        }
                        if d.load(Ordering::Relaxed) || asked.elapsed() > Duration::from_secs(2) {
                            break None;
                        }
                        std::thread::sleep(Duration::from_millis(5));
                    };
                    if let Some(snap) = snap {
                        let failure = log.failure();
                        let f = running_file(
                            &meta,
                            &snap,
                            &scenario_file,
                            &mcap,
                            log.dropped(),
                            failure.as_ref(),
                        );
                        if let Ok(json) = serde_json::to_vec_pretty(&f) {
                            if d.load(Ordering::Relaxed) {
                                break;
                            }
                            // Atomic while there is room, else in the reserved space; a version
                            // that cannot be written is skipped (the next one may be).
                            let _ = file.write_running(&json);
                        }
                    }
                }
            })
            .ok();
        RunningSummary { done, thread }
    }

    fn stop(mut self) {
        self.done.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The result of one run.
pub struct RunOutput {
    /// What the run kept of its ticks (fixed size).
    pub tally: RunTally,
    /// Its metrics.
    pub summary: RunSummary,
    /// How it ended.
    pub outcome: Outcome,
    /// What went into summary.json.
    pub file: SummaryFile,
    /// A run without an end (`--duration forever`): a signal is its normal stop.
    pub forever: bool,
    /// Whether `summary.json` could be written (if not, its text went to stderr).
    pub summary_written: bool,
}

/// Exit status of a run that completed but whose recording (or `summary.json`) is incomplete.
pub const EXIT_RECORDING_INCOMPLETE: u8 = 3;

impl RunOutput {
    /// The exit status for this outcome:
    /// - 0: completed (or a `--duration forever` run ended by its signal), with a complete
    ///   recording and `summary.json` written;
    /// - 3 ([`EXIT_RECORDING_INCOMPLETE`]): the same, but `run.mcap` does not hold the whole run
    ///   (a write failed, e.g. a full disk, or records were dropped: `recording.complete` is
    ///   false in `summary.json`), or `summary.json` itself could not be written (its text is
    ///   then on stderr); the numbers of the run are whole;
    /// - 1: safe stop (whatever the recording);
    /// - 128 + n: interrupted by signal n.
    ///
    /// (2 is bad input, before a run starts; `main` returns it.)
    pub fn exit_code(&self) -> ExitCode {
        let normal_end = match &self.outcome {
            Outcome::Completed => true,
            Outcome::Interrupted { .. } => self.forever,
            Outcome::SafeStop { .. } => false,
        };
        if normal_end && !(self.file.recording.complete && self.summary_written) {
            return ExitCode::from(EXIT_RECORDING_INCOMPLETE);
        }
        match &self.outcome {
            Outcome::Completed => ExitCode::SUCCESS,
            Outcome::Interrupted { .. } if self.forever => ExitCode::SUCCESS,
            Outcome::SafeStop { .. } => ExitCode::from(1),
            Outcome::Interrupted { signal, .. } => ExitCode::from((128 + signal).min(255) as u8),
        }
    }

    /// The loud line of a recording that stopped at a failed write, if it did.
    pub fn recording_line(&self) -> Option<String> {
        recording_line(&self.file.recording, &self.file.mcap)
    }

    /// The one-line reason of an early stop. A safe stop says what the plant confirmed: V = 0
    /// and brakes only if it did, nothing applied at all if it was dead.
    pub fn stop_line(&self, dt_s: f64) -> Option<String> {
        match &self.outcome {
            Outcome::Completed => None,
            Outcome::SafeStop {
                tick,
                reason,
                plant,
            } => Some(format!(
                "safe stop at tick {tick} (t = {:.3} s): {reason}; {}",
                *tick as f64 * dt_s,
                plant.consequence()
            )),
            Outcome::Interrupted { tick, signal } => Some(format!(
                "interrupted by signal {signal} at tick {tick} (t = {:.3} s); plant, controller and supervisor stopped in order",
                *tick as f64 * dt_s
            )),
        }
    }
}

/// A scenario with the command line's overrides and faults, checked before anything is
/// started or written.
pub struct Prepared {
    /// The scenario.
    pub scenario: Scenario,
    /// Its fault schedule (scenario plus `--inject`).
    pub schedule: Schedule,
    /// Warnings so far.
    pub warnings: Vec<String>,
}

fn prepare(arg: Option<&str>, common: &CommonArgs) -> Result<Prepared> {
    let mut scenario = scenarios::resolve(arg)?;
    if let Some(d) = common.duration {
        scenario = scenario.with_duration(d, "--duration")?;
    }
    let mut injected = Vec::new();
    for text in &common.inject {
        let f = puma_scenario::faults::parse_inject(text, scenario.seed)
            .map_err(|e| BadInput(format!("--inject {text:?}: {e}")))?;
        scenario
            .validate_fault_time(&f, "--inject")
            .map_err(|e| BadInput(format!("--inject {text:?}: {}", e.message)))?;
        injected.push(f);
    }
    let schedule = Schedule::build(&scenario, &injected);
    if common.mode == Mode::Realtime && common.rt.handoff == Some(puma_scenario::Handoff::TimedPoll)
    {
        scenario
            .validate_poll()
            .map_err(|e| BadInput(format!("--handoff timed-poll: {e}")))?;
    }
    if common.mode == Mode::Inprocess {
        if let Some(f) = schedule.needs_processes() {
            return Err(BadInput(format!(
                "{}: {} needs {} to be a process; accepted with --mode realtime or --mode lockstep",
                f.origin,
                f.spec.kind(),
                f.needs_process().unwrap_or("the controller")
            ))
            .into());
        }
    }
    let warnings = puma_controller::stability::check(&scenario)?;
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    Ok(Prepared {
        scenario,
        schedule,
        warnings,
    })
}

/// Run one scenario with one controller in the mode asked for and write its folder.
pub fn execute(
    prepared: &Prepared,
    controller: ControllerChoice,
    common: &CommonArgs,
    dir: &Path,
    stop: &StopFlag,
) -> Result<RunOutput> {
    execute_with(prepared, controller, common, dir, stop, None, None)
}

/// [`execute`], serving the recording live on `live` (`--live`; listening already, so a
/// port in use was bad input before anything started).
pub fn execute_with(
    prepared: &Prepared,
    controller: ControllerChoice,
    common: &CommonArgs,
    dir: &Path,
    stop: &StopFlag,
    mut live: Option<puma_recording::live::LiveServer>,
    external: Option<&str>,
) -> Result<RunOutput> {
    let scenario = &prepared.scenario;
    let kind = match external {
        Some(_) => ControllerKind::External,
        None => controller.kind(),
    };
    let schedule = &prepared.schedule;
    let mut warnings = prepared.warnings.clone();
    // The scenario's text goes into the run folder first: the children read this copy.
    let scenario_file = dir.join("scenario.toml");
    write_atomic(&scenario_file, scenario.source.as_bytes())
        .with_context(|| format!("writing {}", scenario_file.display()))?;
    // The space of summary.json, set aside before the recording can fill the disk.
    let summary_file = ReservedJson::reserve(&dir.join("summary.json"));
    let _release = crate::output::ReleaseOnDrop(&summary_file);
    let mcap_path = dir.join("run.mcap");
    let run_id = puma_runtime::topology::Topology::fresh_run_id();
    if common.mode != Mode::Inprocess {
        // The name of every service of the run (a process started by hand needs it).
        eprintln!(
            "run id {run_id} (iceoryx2 root {})",
            puma_runtime::ipc_root::root_candidate().display()
        );
    }
    let info = log_info(scenario, kind, external, common, &run_id);
    // The live server's threads start here: before any RT policy is raised (they inherit it),
    // off the control path, fed by the recorder.
    let mut tap = live.as_mut().map(|l| {
        let core = puma_recording::live::off_control_core(scenario);
        l.start(&info.metadata, &run_id, core)
    });
    let mut logger = None;
    let mut stats_inprocess = None;
    let snapshot = std::sync::Arc::new(puma_analysis::tally::SnapshotSlot::default());
    let (tally, outcome, timing, processes, run_id, events) = match common.mode {
        Mode::Inprocess => {
            // No deadline: never in the way of a realtime run on the same machine.
            let _ = puma_runtime::rt::pin_off_control_cores(scenario);
            let meta = RunMeta::of(scenario, controller.kind(), "inprocess");
            let mut tally = RunTally::new(meta.clone(), scenario.nominal_model(), schedule);
            // The recording is written as the run goes: nothing is dropped, nothing piles up.
            let mut writer =
                mcap_log::RecordWriter::create(&mcap_path, &info, &meta, &schedule.log)
                    .with_context(|| format!("creating {}", mcap_path.display()))?;
            if let Some(t) = tap.take() {
                writer.set_live(t);
            }
            let mut interrupted = None;
            let mut next_summary = std::time::Instant::now() + SUMMARY_EVERY;
            let (scenario_path, mcap_text) = (
                scenario.path.display().to_string(),
                mcap_path.display().to_string(),
            );
            inprocess::run_each(scenario, controller, schedule, &mut |r| -> Result<
                bool,
                std::convert::Infallible,
            > {
                tally.push(r);
                // A write that fails stops the recording, not the run.
                writer.push(r);
                if r.tick.seq % 1024 == 0 && std::time::Instant::now() >= next_summary {
                    next_summary = std::time::Instant::now() + SUMMARY_EVERY;
                    let f = running_file(
                        &meta,
                        &tally.snapshot(),
                        &scenario_path,
                        &mcap_text,
                        0,
                        writer.failure(),
                    );
                    if let Ok(json) = serde_json::to_vec_pretty(&f) {
                        let _ = summary_file.write_running(&json);
                    }
                }
                if let Some(signal) = stop.signal() {
                    interrupted = Some(Outcome::Interrupted {
                        tick: r.tick.seq,
                        signal,
                    });
                    return Ok(false);
                }
                Ok(true)
            })
            .map_err(|e| match e {
                inprocess::EachError::Run(e) => anyhow::Error::new(e).context("in-process run"),
                inprocess::EachError::Sink(never) => match never {},
            })?;
            let outcome = interrupted.unwrap_or(Outcome::Completed);
            let mut end = std::collections::BTreeMap::new();
            end.insert("outcome".to_string(), serde_json::to_string(&outcome)?);
            stats_inprocess =
                Some(writer.finish(&format!("run stop: {}", outcome_text(&outcome)), end));
            (tally, outcome, None, None, None, Vec::new())
        }
        Mode::Realtime | Mode::Lockstep => {
            // The writer thread first: it must not inherit the supervisor's RT policy.
            let l = Logger::spawn_live(
                &mcap_path,
                info.clone(),
                common.mode == Mode::Lockstep,
                tap.take(),
            )
            .with_context(|| format!("creating {}", mcap_path.display()))?;
            let log = l.sender();
            logger = Some(l);
            let cfg = StackConfig {
                mode: if common.mode == Mode::Realtime {
                    ProcessMode::Realtime
                } else {
                    ProcessMode::Lockstep
                },
                controller,
                rt: rt_plan(scenario, common, external.is_some()),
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
                bin_dir: None,
                run_id: Some(run_id.clone()),
                progress: None,
                external: external.map(str::to_string),
            };
            let mut cfg = cfg;
            let expected_s = match cfg.mode {
                ProcessMode::Realtime => scenario.duration_s,
                ProcessMode::Lockstep => scenario.ticks() as f64 / 25_000.0,
            };
            let progress = Progress::start(expected_s, scenario.ticks());
            cfg.progress = progress.as_ref().map(|p| p.tick.clone());
            let meta = RunMeta::of(scenario, kind, common.mode.name());
            let running = RunningSummary::start(
                summary_file.clone(),
                meta.clone(),
                snapshot.clone(),
                scenario.path.display().to_string(),
                mcap_path.display().to_string(),
                log.clone(),
            );
            let mut tally = RunTally::new(meta.clone(), scenario.nominal_model(), schedule);
            // Every deadline decision goes to the faults' reports too.
            tally.faults.count_misses();
            tally.snapshot_slot = Some(snapshot.clone());
            let sink = mcap_log::Recorded::new(tally, log.clone());
            let run = processes::run(scenario, &cfg, stop, &log, schedule, sink);
            running.stop();
            let progress_sched = progress.as_ref().and_then(|p| p.sched());
            drop(progress);
            let run = run.context("process run")?;
            for w in &run.warnings {
                eprintln!("warning: {w}");
            }
            warnings.extend(run.warnings.iter().cloned());
            let mut timing = TimingSummary::of(
                &run.accountant,
                run.ticks_scheduled,
                run.loop_wall_s,
                &run.rt,
            );
            let threads = &mut timing.rt.threads;
            threads.insert("loop".into(), run.loop_sched.clone());
            if let Some(s) = logger.as_ref().and_then(|l| l.thread_sched()) {
                threads.insert("recorder".into(), s);
            }
            if let Some(s) = progress_sched {
                threads.insert("progress".into(), s);
            }
            let events = processes::describe_events(run.accountant.events(), scenario.dt_s, 200);
            let mut end = std::collections::BTreeMap::new();
            end.insert("outcome".to_string(), serde_json::to_string(&run.outcome)?);
            end.insert("timing".to_string(), serde_json::to_string(&timing)?);
            end.insert("processes".to_string(), serde_json::to_string(&run.pids)?);
            log.send(LogRecord::Metadata("run_result".into(), end));
            if let Some((first, last)) = log.dropped_span() {
                // Loud, never silent: what the recording lacks, on the terminal and in /log.
                let text = format!(
                    "recording incomplete: {} record(s) dropped because the writer fell behind, between ticks {first} and {last} (t = {:.3} s to {:.3} s)",
                    log.dropped(),
                    first as f64 * scenario.dt_s,
                    last as f64 * scenario.dt_s
                );
                eprintln!("warning: {text}");
                log.send_blocking(LogRecord::Message {
                    tick: last,
                    level: puma_record::log::Level::Warning,
                    text: text.clone(),
                    flush: true,
                });
                warnings.push(text);
            }
            let last = run
                .accountant
                .sink
                .inner
                .last
                .map(|t| t.tick.seq)
                .unwrap_or(0);
            log.send(LogRecord::Message {
                tick: last,
                level: puma_record::log::Level::Info,
                text: format!("run stop: {}", outcome_text(&run.outcome)),
                flush: false,
            });
            drop(log);
            (
                run.accountant.sink.inner,
                run.outcome,
                Some(timing),
                Some(run.pids),
                Some(run.run_id),
                events,
            )
        }
    };
    // A recording that failed is no error: it is reported (`recording`), the run is whole.
    let stats = match logger.take() {
        Some(l) => l
            .finish()
            .with_context(|| format!("finishing {}", mcap_path.display()))?,
        None => stats_inprocess.unwrap_or_default(),
    };
    let recording = stats.status();
    if let Some(line) = recording_line(&recording, &mcap_path.display().to_string()) {
        warnings.push(line);
    }
    // The recorder is done, so is the stream: the final counts.
    drop(tap);
    let live = live.map(|l| l.finish());
    if let Some(l) = &live {
        if l.messages_dropped > 0 {
            let text = format!(
                "live stream incomplete: {} message(s) of subscribed topics never reached a client ({} client(s) disconnected for falling behind); run.mcap has every message",
                l.messages_dropped, l.clients_dropped_behind
            );
            eprintln!("warning: {text}");
            warnings.push(text);
        }
    }
    // The figures before the summary, so that one that cannot be written is in its warnings.
    if !common.no_plots && tally.ticks > 1 {
        for e in plots::envelope_figures(&tally.envelope, dir).failed {
            let text = format!("{e}; the run goes on without it");
            eprintln!("warning: {text}");
            warnings.push(text);
        }
    }
    let summary = RunSummary {
        mode: common.mode.name().to_string(),
        ..tally.summary()
    };
    let faults = tally.fault_reports(outcome == Outcome::Completed);
    let forever = scenario.duration_s.is_infinite();
    let (status, stop_reason) = match &outcome {
        Outcome::Completed => ("completed", None),
        // A run without an end ends by a signal: its normal stop.
        Outcome::Interrupted { signal, .. } if forever => {
            ("stopped", Some(format!("signal {signal}")))
        }
        Outcome::SafeStop { reason, .. } => ("safe-stop", Some(reason.clone())),
        Outcome::Interrupted { signal, .. } => ("interrupted", Some(format!("signal {signal}"))),
    };
    let file = SummaryFile {
        run: summary.clone(),
        scenario_file: scenario.path.display().to_string(),
        status: status.to_string(),
        stop_reason,
        // Only the plant's own confirmation counts (a dead plant engages nothing).
        brakes_engaged: match &outcome {
            Outcome::SafeStop { plant, .. } => *plant == puma_record::outcome::PlantAtStop::Braked,
            _ => tally
                .last
                .is_some_and(|t| t.state.flags & puma_messages::STATE_FLAG_BRAKED != 0),
        },
        timing,
        processes,
        run_id,
        warnings,
        events,
        mcap: mcap_path.display().to_string(),
        log_dropped: stats.log_dropped,
        mcap_messages: stats.messages,
        faults,
        voltages_rejected: tally.last.map(|t| t.state.rejected_voltages).unwrap_or(0),
        voltages_stale: tally.last.map(|t| t.state.stale_voltages).unwrap_or(0),
        recording,
        running: None,
        live,
        controller_command: external.map(str::to_string),
    };
    let json = serde_json::to_vec_pretty(&file)?;
    let summary_written = write_or_print(&summary_file, &json);
    Ok(RunOutput {
        forever,
        tally,
        summary,
        outcome,
        file,
        summary_written,
    })
}

/// Write the final `summary.json` (atomically, or into its reserved space when the disk is
/// full); if even that fails, its whole text goes to stderr after a line saying why. Returns
/// whether the file was written.
fn write_or_print(file: &ReservedJson, json: &[u8]) -> bool {
    match file.write_final(json) {
        Ok(()) => true,
        Err(e) => {
            eprintln!(
                "error: {} cannot be written ({e}); its content follows on stderr:",
                file.path().display()
            );
            eprintln!("{}", String::from_utf8_lossy(json));
            false
        }
    }
}

/// The loud line of a recording that stopped at a failed write (`None` if none failed).
fn recording_line(r: &mcap_log::RecordingStatus, mcap: &str) -> Option<String> {
    let error = r.error.as_ref()?;
    Some(format!(
        "recording stopped at t = {:.3} s (tick {}): {error}; {} records after it were not written; the MCAP up to there is readable (puma-supervisor recover {mcap} OUT.mcap)",
        r.stopped_at_s.unwrap_or(0.0),
        r.stopped_at_tick.unwrap_or(0),
        r.records_lost
    ))
}

fn outcome_text(o: &Outcome) -> String {
    match o {
        Outcome::Completed => "completed".into(),
        Outcome::SafeStop { reason, .. } => format!("safe stop ({reason})"),
        Outcome::Interrupted { signal, .. } => format!("interrupted by signal {signal}"),
    }
}

/// The `run` metadata of the recording.
fn log_info(
    scenario: &Scenario,
    controller: ControllerKind,
    external: Option<&str>,
    common: &CommonArgs,
    run_id: &str,
) -> LogInfo {
    let machine = puma_runtime::system::machine();
    let mut m = std::collections::BTreeMap::new();
    let mut put = |k: &str, v: String| {
        m.insert(k.to_string(), v);
    };
    put("scenario", scenario.name.clone());
    put("scenario_file", scenario.path.display().to_string());
    put("scenario_toml", scenario.source.clone());
    put("effective_config", scenario.effective_toml());
    put("controller", controller.name().to_string());
    if let Some(c) = external {
        put("controller_command", c.to_string());
    }
    put("mode", common.mode.name().to_string());
    put("dt_s", format!("{}", scenario.dt_s));
    put("seed", scenario.seed.to_string());
    put("ticks_scheduled", scenario.ticks().to_string());
    put("cartesian", scenario.reference().is_cartesian().to_string());
    put("run_id", run_id.to_string());
    put("git_revision", puma_messages::GIT_REVISION.to_string());
    // What `replay` and `resim` need besides the effective configuration.
    put(
        "build_id",
        puma_runtime::system::build_id().unwrap_or_else(|| "unknown".into()),
    );
    put("replay_format", mcap_log::REPLAY_FORMAT.to_string());
    put(
        "inject",
        serde_json::to_string(&common.inject).unwrap_or_else(|_| "[]".into()),
    );
    put(
        "crate_versions",
        format!(
            "{{\"puma-rt\":\"{}\",\"iceoryx2\":\"0.10.0\",\"mcap\":\"0.26.0\",\"nalgebra\":\"0.35\"}}",
            env!("CARGO_PKG_VERSION")
        ),
    );
    put("host", machine.host.clone());
    put("kernel", machine.kernel.clone());
    put("cpu", machine.cpu_model.clone());
    put("cpuidle_driver", machine.cpuidle_driver.clone());
    put("started_utc", crate::output::utc_stamp());
    if common.mode != Mode::Inprocess {
        let plan = rt_plan(scenario, common, external.is_some());
        put("handoff", plan.handoff.name().to_string());
        put(
            "rt_requested",
            format!(
                "{{\"supervisor\":{},\"plant\":{},\"controller\":{}}}",
                serde_json::to_string(&plan.supervisor).unwrap_or_default(),
                serde_json::to_string(&plan.plant).unwrap_or_default(),
                serde_json::to_string(&plan.controller).unwrap_or_default()
            ),
        );
    }
    LogInfo {
        metadata: m,
        dt_s: scenario.dt_s,
        controller,
        wall_offset_ns: mcap_log::wall_offset_ns(),
    }
}

/// The RT knobs of a process run: the scenario's in realtime; in lock-step (no deadline) no
/// SCHED_FIFO and off the control core unless the command line asks ([`RtPlan::without_deadline`]).
/// With an external controller the hand-off is `event`, the one its iceoryx2 bindings speak.
fn rt_plan(scenario: &Scenario, common: &CommonArgs, external: bool) -> RtPlan {
    let mut o = common.rt.overrides();
    if external {
        o.handoff = Some(puma_scenario::Handoff::Event);
    }
    if common.mode == Mode::Lockstep {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        RtPlan::without_deadline(scenario, &o, cores)
    } else {
        RtPlan::from_scenario(scenario, &o)
    }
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
    if let Some(line) = out.recording_line() {
        println!("{line}");
    }
}

/// `puma-supervisor run`.
pub fn run(args: &RunArgs) -> Result<ExitCode> {
    let stop = StopFlag::install().context("installing the signal handlers")?;
    let prepared = prepare(args.scenario.as_deref(), &args.common)?;
    let scenario = &prepared.scenario;
    let controller = args
        .controller
        .map(ControllerChoice::from)
        .unwrap_or(scenario.controller.kind);
    let external = external_controller(args, &prepared)?;
    // --live: checked and listening before anything is written (a port in use is bad input).
    let live = puma_recording::live::options(
        args.live.as_deref(),
        args.live_rate_hz,
        args.common.mode.name(),
    )?
    .map(|o| puma_recording::live::LiveServer::bind(&o))
    .transpose()?;
    if let Some(l) = &live {
        eprintln!("{}", l.announce());
    }
    let kind = match external {
        Some(_) => ControllerKind::External,
        None => controller.kind(),
    };
    let dir = run_dir(args.common.out.as_deref(), &scenario.name, kind.name())?;
    let out = execute_with(
        &prepared,
        controller,
        &args.common,
        &dir,
        &stop,
        live,
        external.as_deref(),
    )?;
    print_run(&out, scenario.dt_s);
    if let Some(l) = &out.file.live {
        println!("{}", l.line());
    }
    if out.summary_written {
        println!("wrote {}", dir.join("summary.json").display());
    }
    if let Some(line) = out.stop_line(scenario.dt_s) {
        eprintln!("{line}");
    }
    if let Some(line) = out.recording_line() {
        eprintln!("{line}");
    }
    Ok(out.exit_code())
}

/// `--controller-cmd`, checked: a command, in a process mode, with no fault the built-in
/// controller would have to apply; says so when another hand-off was configured.
fn external_controller(args: &RunArgs, prepared: &Prepared) -> Result<Option<String>> {
    let Some(cmd) = &args.controller_cmd else {
        return Ok(None);
    };
    let cmd = cmd.trim();
    if cmd.is_empty() {
        return Err(BadInput(
            "--controller-cmd: empty; accepted: a shell command that starts a controller, \
             e.g. \"python3 python/examples/pd.py\""
                .into(),
        )
        .into());
    }
    if args.controller.is_some() {
        return Err(BadInput(
            "--controller and --controller-cmd: give one; --controller-cmd runs that command \
             as the controller instead of a built-in law"
                .into(),
        )
        .into());
    }
    if args.common.mode == Mode::Inprocess {
        return Err(BadInput(
            "--controller-cmd needs the controller to be a process; accepted with --mode \
             realtime or --mode lockstep"
                .into(),
        )
        .into());
    }
    if let Some(f) = prepared.schedule.faults.iter().find(|f| {
        matches!(
            f.spec,
            FaultSpec::ControllerStall { .. }
                | FaultSpec::VoltageDelay { .. }
                | FaultSpec::VoltageDrop { .. }
                | FaultSpec::VoltageCorrupt { .. }
        )
    }) {
        return Err(BadInput(format!(
            "{}: {} acts inside the built-in controller, which --controller-cmd replaces; \
             accepted with an external controller: the plant's faults, disturbances and \
             controller-kill",
            f.origin,
            f.spec.kind()
        ))
        .into());
    }
    let s = &prepared.scenario;
    let configured = args.common.rt.handoff.unwrap_or(s.realtime.handoff);
    if args.common.mode == Mode::Realtime && configured != puma_scenario::Handoff::Event {
        eprintln!(
            "note: an external controller speaks iceoryx2's default events (its bindings' ipc \
             service): this run uses the hand-off event instead of {}",
            configured.name()
        );
    }
    Ok(Some(cmd.to_string()))
}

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
    // The variant: the scenario with the --variant overrides, or the scenario itself when it
    // goes beyond the paper's law; the ANSMC and SMC columns then run the paper's law.
    let sets = variant_sets(&args.variant)?;
    let variant = if !sets.is_empty() || !scenario.controller.ansmc.is_paper_law() {
        let s = scenario.with_overrides(&sets, "--variant")?;
        let mut warnings = prepared.warnings.clone();
        if !sets.is_empty() {
            for w in puma_controller::stability::check(&s)? {
                eprintln!("warning: variant: {w}");
                warnings.push(w);
            }
        }
        Some(Prepared {
            scenario: s,
            schedule: prepared.schedule.clone(),
            warnings,
        })
    } else {
        None
    };
    let paper = Prepared {
        scenario: paper_law(scenario)?,
        schedule: prepared.schedule.clone(),
        warnings: prepared.warnings.clone(),
    };
    let dir = run_dir(args.common.out.as_deref(), &scenario.name, "compare")?;
    let mut plan = vec![(&paper, ControllerChoice::Ansmc, "ansmc")];
    if let Some(v) = &variant {
        plan.push((v, ControllerChoice::Ansmc, "ansmc-variant"));
    }
    plan.push((&paper, ControllerChoice::Smc, "smc"));
    let mut results = Vec::new();
    for (p, c, name) in plan {
        let sub = dir.join(name);
        ensure_writable(&sub, "--out")?;
        let out = execute(p, c, &args.common, &sub, &stop)?;
        if let Some(line) = out.recording_line() {
            eprintln!("{name}: {line}");
        }
        if let Some(line) = out.stop_line(scenario.dt_s) {
            eprintln!("{name}: {line}");
            return Ok(out.exit_code());
        }
        results.push(out);
    }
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
    let compare_json = serde_json::to_vec_pretty(&file)?;
    let compare_path = dir.join("compare.json");
    if let Err(e) = write_atomic(&compare_path, &compare_json) {
        eprintln!(
            "error: {} cannot be written ({e}); its content follows on stderr:",
            compare_path.display()
        );
        eprintln!("{}", String::from_utf8_lossy(&compare_json));
        incomplete = true;
    }
    if !args.common.no_plots {
        for e in plots::compare_figures(&a.tally.envelope, &b.tally.envelope, &dir).failed {
            eprintln!("warning: {e}; the comparison goes on without it");
        }
    }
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

/// `puma-supervisor info`.
pub fn info(file: &Path) -> Result<ExitCode> {
    let i = puma_recording::mcap_read::info(file).map_err(input_error)?;
    print!("{}", i.text(file));
    Ok(ExitCode::SUCCESS)
}

/// Read errors of a file the user named are bad input (exit status 2).
fn input_error(e: puma_recording::mcap_read::ReadError) -> anyhow::Error {
    anyhow::Error::new(crate::output::BadInput(e.to_string()))
}

/// `puma-supervisor recover`.
pub fn recover(input: &Path, output: &Path) -> Result<ExitCode> {
    if output.exists() {
        return Err(crate::output::BadInput(format!(
            "recover: the output {} already exists; accepted: a path that does not exist yet",
            output.display()
        ))
        .into());
    }
    let r = puma_recording::mcap_read::recover(input, output).map_err(input_error)?;
    println!(
        "{}: {} messages and {} metadata records copied into {}{}",
        input.display(),
        r.messages,
        r.metadata,
        output.display(),
        if r.input_was_complete {
            " (the input was already a complete file)"
        } else {
            " (the input was truncated: everything up to its last complete chunk is kept)"
        }
    );
    Ok(ExitCode::SUCCESS)
}

/// `review.json`: the numbers rebuilt from the recording.
#[derive(Debug, Clone, Serialize)]
pub struct ReviewFile {
    /// Tracking and control metrics (the keys of summary.json).
    #[serde(flatten)]
    pub run: RunSummary,
    /// The recording.
    pub mcap: String,
    /// Whether the recording was truncated.
    pub truncated: bool,
    /// Timing percentiles from `/timing` (process runs).
    pub timing: Option<ReviewTiming>,
    /// Runs of ticks missing from the recording that the supervisor did not skip (records lost
    /// on the way to the writer): `{first_tick, ticks, t_s}`. Not counted as deadline misses
    /// or skipped ticks.
    pub recording_gaps: Vec<puma_recording::mcap_read::TickSpan>,
}

/// The timing figures of `/timing`: every row back into its tick's verdict, aggregated by the
/// same [`TimingTally`](puma_record::timing::TimingTally) as the run's own `summary.json`, so a
/// complete recording reviews to the same figures, value for value.
#[derive(Debug, Clone, Serialize)]
pub struct ReviewTiming {
    /// Overshoot of the supervisor's timer sleep, over the released ticks (`summary.json`
    /// counts the skipped releases' wake-ups too).
    pub wake_latency_us: puma_stack::accounting::Percentiles,
    /// Actual minus scheduled release, over the released ticks.
    pub release_error_us: puma_stack::accounting::Percentiles,
    /// State latency.
    pub state_latency_us: puma_stack::accounting::Percentiles,
    /// Loop latency.
    pub loop_latency_us: puma_stack::accounting::Percentiles,
    /// The loop hop by hop.
    pub hops_us: puma_record::timing::HopsSummary,
    /// Plant compute.
    pub plant_compute_us: puma_stack::accounting::Percentiles,
    /// Controller compute.
    pub controller_compute_us: puma_stack::accounting::Percentiles,
    /// Deadline misses the recording decides (none inferred from a gap).
    pub deadline_misses: u64,
    /// Ticks the supervisor skipped (not the ticks missing from the recording).
    pub skipped_ticks: u64,
    /// Released ticks the plant never answered (no state: missing from the recording, not a
    /// gap of it; their voltages missed).
    pub unanswered_ticks: u64,
    /// `/timing` rows whose deadline the recording cannot decide (the state after them may be
    /// in a gap; older recordings only).
    pub undecided_ticks: u64,
    /// Released ticks whose voltage never reached the plant.
    pub voltages_lost: u64,
    /// Released ticks whose state never came.
    pub states_lost: u64,
}

fn review_timing(run: &puma_recording::mcap_read::LoadedRun) -> Option<ReviewTiming> {
    if run.timing.is_empty() {
        return None;
    }
    let mut t = puma_record::timing::TimingTally::new();
    for (k, r) in &run.timing {
        t.push(&r.timing(*k));
    }
    Some(ReviewTiming {
        wake_latency_us: t.wake.percentiles(),
        release_error_us: t.release_error.percentiles(),
        state_latency_us: t.state.percentiles(),
        loop_latency_us: t.loop_latency.percentiles(),
        hops_us: t.hops.percentiles(),
        plant_compute_us: t.plant_compute.percentiles(),
        controller_compute_us: t.controller_compute.percentiles(),
        deadline_misses: run.coverage.deadline_misses,
        skipped_ticks: run.skipped_ticks(),
        unanswered_ticks: run.unanswered_ticks(),
        undecided_ticks: run
            .timing
            .iter()
            .filter(|(_, r)| r.miss_undecided == Some(true))
            .count() as u64,
        voltages_lost: t.voltages_lost,
        states_lost: t.states_lost,
    })
}

/// What `review` prints of the timing: the figures `summary.json` has, in its words.
fn review_timing_lines(t: &ReviewTiming) -> String {
    let p = |x: &puma_stack::accounting::Percentiles| {
        format!("p50 {:.1} us, p99 {:.1} us", x.p50, x.p99)
    };
    let h = &t.hops_us;
    format!(
        "timing from /timing: loop latency {}; state latency {}; {} deadline misses, {} skipped ticks; {} voltages and {} states never came\nloop hop by hop, p50 us: release -> plant {:.1}, plant step {:.1}, state -> controller {:.1}, controller step {:.1}, voltage -> plant {:.1}\n",
        p(&t.loop_latency_us),
        p(&t.state_latency_us),
        t.deadline_misses,
        t.skipped_ticks,
        t.voltages_lost,
        t.states_lost,
        h.release_to_plant.p50,
        h.plant_step.p50,
        h.state_to_controller.p50,
        h.controller_step.p50,
        h.voltage_to_plant.p50
    )
}

/// `puma-supervisor review`.
pub fn review(file: &Path, out: Option<&Path>) -> Result<ExitCode> {
    let run = puma_recording::mcap_read::load_run(file).map_err(input_error)?;
    let dir = match out {
        Some(d) => d.to_path_buf(),
        None => file.parent().unwrap_or(Path::new(".")).join("review"),
    };
    ensure_writable(
        &dir,
        if out.is_some() {
            "--out"
        } else {
            "the default review folder"
        },
    )?;
    let summary = RunSummary::of(
        &run.record,
        &puma_model::Puma560::plant_with_motors(&model_motors(&run.metadata)),
    );
    let timing = review_timing(&run);
    // A file that cannot be written (a full disk) is named and skipped; the review goes on and
    // its exit status is then 1.
    let mut failed = Vec::new();
    if run.record.ticks.len() > 1 {
        let env = puma_analysis::online::PlotEnvelope::of_record(
            &run.record,
            puma_model::Puma560::plant(),
        );
        for e in plots::envelope_figures(&env, &dir).failed {
            eprintln!("warning: {e}; the review goes on without it");
            failed.push(e.to_string());
        }
    }
    let file_json = ReviewFile {
        run: summary.clone(),
        mcap: file.display().to_string(),
        truncated: run.truncated,
        timing: timing.clone(),
        recording_gaps: run.coverage.gaps.clone(),
    };
    let report = review_report(file, &run, &summary, timing.as_ref());
    for (name, bytes) in [
        ("review.json", serde_json::to_vec_pretty(&file_json)?),
        ("report.md", report.into_bytes()),
    ] {
        let path = dir.join(name);
        if let Err(e) = write_atomic(&path, &bytes) {
            eprintln!(
                "warning: cannot write {}: {e}; the review goes on without it",
                path.display()
            );
            failed.push(path.display().to_string());
        }
    }
    print!("{}", summary.table());
    if let Some(t) = &timing {
        print!("{}", review_timing_lines(t));
    }
    for line in run.incomplete_lines() {
        println!("{line}");
    }
    for g in &run.coverage.gaps {
        println!("{}", gap_text(g));
    }
    if run.unanswered_ticks() > 0 {
        println!(
            "{} released tick(s) the plant never answered (no state, so not in the recording; not a gap of it)",
            run.unanswered_ticks()
        );
    }
    if !run.coverage.gaps.is_empty() {
        println!(
            "the recording lacks {} tick(s) in {} gap(s) (their records never reached the file): not counted as deadline misses or skipped ticks{}",
            run.gap_ticks(),
            run.coverage.gaps.len(),
            timing
                .as_ref()
                .filter(|t| t.undecided_ticks > 0)
                .map(|t| format!(
                    "; the deadline of {} tick(s) right before them is undecided",
                    t.undecided_ticks
                ))
                .unwrap_or_default()
        );
    }
    if let Some(note) = run_counts_note(&run, timing.as_ref()) {
        println!("{note}");
    }
    if run.truncated {
        println!("note: the recording is truncated (a killed run); the review covers its {} complete ticks", run.record.ticks.len());
    }
    if failed.is_empty() {
        println!("wrote {} (report.md, review.json, plots)", dir.display());
        Ok(ExitCode::SUCCESS)
    } else {
        eprintln!(
            "error: {} file(s) of the review could not be written into {}",
            failed.len(),
            dir.display()
        );
        Ok(ExitCode::from(1))
    }
}

/// When the run's own counts (its `run_result`) differ from what the recording shows: the
/// rest happened in the gaps (a skip or a miss whose records were lost).
fn run_counts_note(
    run: &puma_recording::mcap_read::LoadedRun,
    t: Option<&ReviewTiming>,
) -> Option<String> {
    let ((misses, skipped), t) = (run.run_counts?, t?);
    ((misses, skipped) != (t.deadline_misses, t.skipped_ticks)).then(|| {
        format!(
            "note: the run itself counted {misses} deadline misses and {skipped} skipped ticks (its run_result); the recording shows {} and {}{}",
            t.deadline_misses,
            t.skipped_ticks,
            if run.coverage.gaps.is_empty() {
                String::new()
            } else {
                "; the others fall in its gaps".into()
            }
        )
    })
}

/// "recording gap: N ticks from tick A (t = … s)".
fn gap_text(g: &puma_recording::mcap_read::TickSpan) -> String {
    format!(
        "recording gap: {} tick{} from tick {} (t = {:.3} s)",
        g.ticks,
        if g.ticks == 1 { "" } else { "s" },
        g.first_tick,
        g.t_s
    )
}

/// The motor constants a recording's effective configuration names (the wrist-centre error
/// only needs the kinematics, which they do not change; kept for completeness).
fn model_motors(
    meta: &std::collections::BTreeMap<String, String>,
) -> puma_model::params::MotorParams {
    meta.get("effective_config")
        .and_then(|t| Scenario::from_toml(t, Path::new("recording")).ok())
        .map(|s| s.model.motors())
        .unwrap_or(puma_model::params::PUMA560_MOTORS)
}

fn review_report(
    file: &Path,
    run: &puma_recording::mcap_read::LoadedRun,
    s: &RunSummary,
    t: Option<&ReviewTiming>,
) -> String {
    use std::fmt::Write as _;
    let m = &run.metadata;
    let g = |k: &str| m.get(k).map(String::as_str).unwrap_or("?");
    let mut r = String::new();
    let _ = writeln!(r, "# Review of `{}`\n", file.display());
    let _ = writeln!(
        r,
        "Rebuilt from the recording alone{}.\n",
        if run.truncated {
            " (truncated: a killed run; up to its last complete chunk)"
        } else {
            ""
        }
    );
    let _ = writeln!(r, "| | |\n|---|---|");
    for (k, label) in [
        ("scenario", "scenario"),
        ("controller", "controller"),
        ("mode", "mode"),
        ("dt_s", "step (s)"),
        ("seed", "seed"),
        ("git_revision", "git revision"),
        ("host", "host"),
        ("kernel", "kernel"),
        ("started_utc", "started (UTC)"),
        ("run_id", "run id"),
    ] {
        let _ = writeln!(r, "| {label} | `{}` |", g(k));
    }
    let _ = writeln!(r, "| ticks | {} ({:.3} s) |\n", s.ticks, s.duration_s);
    let _ = writeln!(r, "## Tracking and control\n\n```\n{}```\n", s.table());
    if let Some(t) = t {
        let _ = writeln!(r, "## Timing (from `/timing`)\n\n| latency (us) | p50 | p90 | p99 | p99.9 | max | count |\n|---|---|---|---|---|---|---|");
        let hops = t.hops_us.named();
        for (n, p) in [
            ("wake", &t.wake_latency_us),
            ("release error", &t.release_error_us),
            ("state", &t.state_latency_us),
            ("loop", &t.loop_latency_us),
        ]
        .into_iter()
        .chain(hops)
        .chain([
            ("plant compute", &t.plant_compute_us),
            ("controller compute", &t.controller_compute_us),
        ]) {
            let _ = writeln!(
                r,
                "| {n} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {} |",
                p.p50, p.p90, p.p99, p.p999, p.max, p.count
            );
        }
        let _ = writeln!(
            r,
            "\nDeadline misses: {}; skipped ticks: {}{}.\n",
            t.deadline_misses,
            t.skipped_ticks,
            if t.undecided_ticks > 0 {
                format!(
                    "; undecided (the state after them is missing from the recording): {}",
                    t.undecided_ticks
                )
            } else {
                String::new()
            }
        );
    }
    if let Some(note) = run_counts_note(run, t) {
        let _ = writeln!(r, "{}.\n", note.trim_start_matches("note: "));
    }
    let _ = writeln!(r, "## Recording gaps\n");
    let incomplete: Vec<&str> = run.incomplete_lines().collect();
    if run.coverage.gaps.is_empty() && incomplete.is_empty() {
        let _ = writeln!(
            r,
            "None: every tick up to the last one is in the recording or was skipped by the supervisor.\n"
        );
    } else {
        for line in &incomplete {
            let _ = writeln!(r, "- `/log`: {line}");
        }
        for g in &run.coverage.gaps {
            let _ = writeln!(r, "- {}", gap_text(g));
        }
        let _ = writeln!(
            r,
            "\n{} tick(s) missing from the recording in {} gap(s) (their records never reached the file: lost on the way to the writer, or cut out); not counted as deadline misses or skipped ticks, and left out of every number above.\n",
            run.gap_ticks(),
            run.coverage.gaps.len()
        );
    }
    if run.unanswered_ticks() > 0 {
        let _ = writeln!(
            r,
            "Not gaps: {} released tick(s) the plant never answered (no state ever existed; their voltages missed): {}.\n",
            run.unanswered_ticks(),
            run.coverage
                .unanswered
                .iter()
                .map(|u| format!("{} from tick {}", u.ticks, u.first_tick))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let _ = writeln!(r, "## Log\n");
    for (tick, level, text) in run.log.iter().take(60) {
        let lvl = match level {
            2 => "INFO",
            3 => "WARNING",
            4 => "ERROR",
            5 => "FATAL",
            _ => "DEBUG",
        };
        let _ = writeln!(r, "- tick {tick}: **{lvl}** {text}");
    }
    if run.log.len() > 60 {
        let _ = writeln!(r, "- ... {} more lines in `/log`", run.log.len() - 60);
    }
    let _ = writeln!(r, "\n## Plots\n");
    let mut plots = vec!["joints", "errors", "voltages"];
    if s.tracking.cartesian_rms_mm.is_some() {
        plots.extend(["butterfly", "cartesian_error"]);
    }
    for p in plots {
        let _ = writeln!(r, "![{p}]({p}.png)\n");
    }
    r
}

/// A progress bar on stderr for runs longer than two seconds when stdout is a terminal; fed
/// from the tick loop through an atomic (the loop never touches the terminal).
struct Progress {
    tick: std::sync::Arc<std::sync::atomic::AtomicU64>,
    done: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    sched: std::sync::Arc<std::sync::Mutex<Option<puma_runtime::rt::ThreadSched>>>,
}

impl Progress {
    fn start(expected_s: f64, ticks: u64) -> Option<Self> {
        use std::io::IsTerminal;
        use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
        if !(std::io::stdout().is_terminal() && expected_s > 2.0 && expected_s.is_finite()) {
            return None;
        }
        let tick = std::sync::Arc::new(AtomicU64::new(0));
        let done = std::sync::Arc::new(AtomicBool::new(false));
        let (t, d) = (tick.clone(), done.clone());
        let sched = std::sync::Arc::new(std::sync::Mutex::new(None));
        let sc = sched.clone();
        let thread = std::thread::Builder::new()
            .name("progress".into())
            .spawn(move || {
                if let Ok(mut g) = sc.lock() {
                    *g = Some(puma_runtime::rt::ThreadSched::current());
                }
                let pb = indicatif::ProgressBar::new(ticks);
                pb.set_style(
                    indicatif::ProgressStyle::with_template(
                        "{spinner} [{elapsed_precise}] {bar:40} tick {pos}/{len} ({eta} left)",
                    )
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
                );
                while !d.load(Ordering::Relaxed) {
                    pb.set_position(t.load(Ordering::Relaxed));
                    std::thread::sleep(Duration::from_millis(100));
                }
                pb.finish_and_clear();
            })
            .ok()?;
        Some(Progress {
            tick,
            done,
            thread: Some(thread),
            sched,
        })
    }

    fn sched(&self) -> Option<puma_runtime::rt::ThreadSched> {
        self.sched.lock().ok().and_then(|g| g.clone())
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.done.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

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

/// Load a recording for `replay`/`resim`, print its notes, check the (overridden) law's
/// stability limit and make the output folder.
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
        src.run.record.ticks.len(),
        src.last_tick as f64 * src.scenario.dt_s
    );
    Ok((src, dir))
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
    let (src, dir) = replay_source(&a.file, a.controller, &a.set, a.out.as_deref(), "replay")?;
    let r = crate::replay::replay(&src, &a.set).map_err(replay_error)?;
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
    if !a.no_plots && !r.series.is_empty() {
        let rec: Vec<(f64, [f64; 6])> = r.series.iter().map(|s| (s.0, s.1)).collect();
        let rep: Vec<(f64, [f64; 6])> = r.series.iter().map(|s| (s.0, s.2)).collect();
        let title = format!(
            "replay · {} · recorded {} vs replayed {}",
            src.run.record.meta.scenario,
            f.source.recorded_controller.to_uppercase(),
            f.source.controller.to_uppercase()
        );
        match plots::plot_comparison(
            &title,
            "V (V)",
            plots::JointSeries {
                label: "recorded",
                points: &rec,
            },
            plots::JointSeries {
                label: "replayed",
                points: &rep,
            },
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
    let i = &f.imposed;
    if a.ignore_timing {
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
    // The re-run's own recording: replayable and re-simulatable in its turn.
    let mcap = dir.join("run.mcap");
    let info = LogInfo {
        metadata: crate::replay::resim_metadata(&src, a.ignore_timing),
        dt_s: src.scenario.dt_s,
        controller: src.controller.kind(),
        wall_offset_ns: mcap_log::wall_offset_ns(),
    };
    let lines = r.log_lines(&src.schedule);
    let mut writer = mcap_log::RecordWriter::create(&mcap, &info, &r.record.meta, &lines)
        .with_context(|| format!("creating {}", mcap.display()))?;
    for t in &r.record.ticks {
        writer.push(t);
    }
    let stats = writer.finish("run stop: re-simulated", std::collections::BTreeMap::new());
    if let Some(line) = recording_line(&stats.status(), &mcap.display().to_string()) {
        eprintln!("warning: {line}");
    } else {
        f.resim_mcap = Some(mcap.display().to_string());
    }
    let json = dir.join("resim.json");
    write_atomic(&json, &serde_json::to_vec_pretty(&f)?)
        .with_context(|| format!("writing {}", json.display()))?;
    let mut wrote = vec![json.display().to_string(), mcap.display().to_string()];
    if !a.no_plots && r.record.ticks.len() > 1 {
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
            if a.ignore_timing {
                " without the recorded timing"
            } else {
                ""
            }
        );
        match plots::plot_comparison(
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
            &dir,
            "resim_errors.png",
        ) {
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

/// A progress line on stderr: in place on a terminal, every tenth otherwise.
fn sweep_progress(quiet: bool) -> impl Fn(u64, u64) + Sync {
    use std::io::IsTerminal;
    let tty = std::io::stderr().is_terminal();
    let start = std::time::Instant::now();
    let last = std::sync::Mutex::new((std::time::Instant::now(), 0u64));
    move |done: u64, total: u64| {
        if quiet {
            return;
        }
        let Ok(mut l) = last.lock() else { return };
        let tenth = (total / 10).max(1);
        let due = if tty {
            l.0.elapsed() >= Duration::from_millis(250) || done == total
        } else {
            done / tenth > l.1 / tenth || done == total
        };
        if !due {
            return;
        }
        *l = (std::time::Instant::now(), done);
        let el = start.elapsed().as_secs_f64();
        let rate = done as f64 / el.max(1e-9);
        let eta = (total - done) as f64 / rate.max(1e-9);
        let line = format!(
            "sweep: {done}/{total} runs ({:.0}%), {rate:.1} runs/s, ETA {eta:.0} s",
            100.0 * done as f64 / total.max(1) as f64
        );
        if tty {
            eprint!("\r{line}   ");
            if done == total {
                eprintln!();
            }
        } else {
            eprintln!("{line}");
        }
    }
}

/// Write `results.csv`, `sweep.json` and the figures of a sweep (or a merge) into `dir`, and
/// print the summary.
fn write_sweep(
    dir: &Path,
    file: &puma_campaign::sweep::SweepFile,
    rows: &[puma_campaign::sweep::Row],
    no_plots: bool,
) -> Result<Vec<String>> {
    let csv = dir.join("results.csv");
    write_atomic(
        &csv,
        puma_campaign::sweep::csv(&file.columns, rows).as_bytes(),
    )
    .with_context(|| format!("writing {}", csv.display()))?;
    let json = dir.join("sweep.json");
    write_atomic(&json, &serde_json::to_vec_pretty(file)?)
        .with_context(|| format!("writing {}", json.display()))?;
    let mut wrote = vec![csv.display().to_string(), json.display().to_string()];
    if !no_plots && !rows.is_empty() {
        let stem = Path::new(&file.campaign)
            .file_stem()
            .map_or("campaign".into(), |s| s.to_string_lossy().into_owned());
        let (files, failed) =
            puma_campaign::sweep::figures(&stem, &file.columns, rows, file.tracking_rms_rad, dir);
        for e in failed {
            eprintln!("warning: {e}; the sweep goes on without it");
        }
        wrote.extend(files.iter().map(|p| p.display().to_string()));
    }
    print!(
        "{}",
        puma_campaign::sweep::summary_text(&file.columns, rows, file.tracking_rms_rad)
    );
    Ok(wrote)
}

/// `puma-supervisor sweep`.
pub fn sweep(a: &crate::cli::SweepArgs) -> Result<ExitCode> {
    use puma_campaign::campaign::Campaign;
    use puma_campaign::sweep::{Shard, SweepFile};
    let c = Campaign::load(&a.campaign).map_err(|e| BadInput(e.to_string()))?;
    if let Some(i) = a.print_scenario {
        if i >= c.runs() {
            return Err(BadInput(format!(
                "--print-scenario {i}: the campaign has runs 0 to {}",
                c.runs() - 1
            ))
            .into());
        }
        let spec = c.run_spec(i);
        // The run's controller as the scenario's own: `run` of this file is the row.
        let s = c.scenario(&spec)?.with_overrides(
            &[(
                "controller.kind".into(),
                toml::Value::String(spec.controller.kind().name().into()),
            )],
            "--print-scenario",
        )?;
        let text = s.effective_toml();
        println!(
            "# run {i} of {}: puma-supervisor run THIS_FILE --mode inprocess gives its row\n{text}",
            a.campaign.display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let shard = a
        .shard
        .as_deref()
        .map(Shard::parse)
        .transpose()
        .map_err(BadInput)?;
    let jobs = match a.jobs {
        Some(0) => return Err(BadInput("--jobs 0: accepted an integer >= 1".into()).into()),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let stem = a
        .campaign
        .file_stem()
        .map_or("campaign".into(), |s| s.to_string_lossy().into_owned());
    let dir = match &a.out {
        Some(d) => {
            ensure_writable(d, "--out")?;
            d.clone()
        }
        None => {
            let d = Path::new("sweeps").join(format!("{}-{stem}", crate::output::utc_stamp()));
            ensure_writable(&d, "the default output folder")?;
            d
        }
    };
    let n = match shard {
        Some(s) => (c.runs() + s.n - 1 - s.i) / s.n,
        None => c.runs(),
    };
    if !a.quiet {
        eprintln!(
            "sweep {}: {} runs{} ({} grid point(s) x {} sample(s) x {} controller(s)) on {jobs} thread(s)",
            a.campaign.display(),
            n,
            shard.map_or(String::new(), |s| format!(" of {} (shard {}/{})", c.runs(), s.i, s.n)),
            c.points(),
            c.samples,
            c.controllers.len()
        );
    }
    let progress = sweep_progress(a.quiet);
    let swept =
        puma_campaign::sweep::sweep(&c, jobs, shard, &progress).map_err(anyhow::Error::msg)?;
    let columns: Vec<String> = c.columns.iter().map(|k| k.name.clone()).collect();
    let file = SweepFile {
        campaign: a.campaign.display().to_string(),
        campaign_fingerprint: c.fingerprint(),
        campaign_text: c.text.clone(),
        campaign_runs: c.runs(),
        shard,
        merged_shards: Vec::new(),
        columns,
        tracking_rms_rad: c.tracking_rms_rad,
        counts: puma_campaign::sweep::counts(&swept.rows, c.tracking_rms_rad),
        wall_s: swept.wall_s,
        runs_per_s: swept.rows.len() as f64 / swept.wall_s.max(1e-9),
        jobs: swept.jobs,
    };
    let mut wrote = write_sweep(&dir, &file, &swept.rows, a.no_plots)?;
    if a.record_failures {
        wrote.extend(record_failures(&c, &swept.rows, &dir)?);
    }
    println!(
        "{} runs in {:.1} s ({:.1} runs/s on {} thread(s))",
        swept.rows.len(),
        swept.wall_s,
        file.runs_per_s,
        jobs
    );
    println!("wrote {}", wrote.join(", "));
    Ok(ExitCode::SUCCESS)
}

/// Re-run the rows that diverged or saturated with a recording (deterministic: the same run).
fn record_failures(
    c: &puma_campaign::campaign::Campaign,
    rows: &[puma_campaign::sweep::Row],
    dir: &Path,
) -> Result<Vec<String>> {
    use puma_campaign::sweep::Status;
    const MAX: usize = 100;
    let failed: Vec<&puma_campaign::sweep::Row> = rows
        .iter()
        .filter(|r| matches!(r.status, Status::Diverged | Status::Saturated))
        .collect();
    if failed.len() > MAX {
        eprintln!(
            "warning: {} runs diverged or saturated; recording the first {MAX} (by index)",
            failed.len()
        );
    }
    let mut wrote = Vec::new();
    for r in failed.iter().take(MAX) {
        let spec = c.run_spec(r.index);
        let scenario = c.scenario(&spec)?;
        let d = dir
            .join("failures")
            .join(format!("{}-{}", r.index, r.controller));
        ensure_writable(&d, "the failures folder")?;
        write_atomic(
            &d.join("scenario.toml"),
            scenario.effective_toml().as_bytes(),
        )?;
        let schedule = Schedule::build(&scenario, &[]);
        let common = CommonArgs {
            mode: Mode::Inprocess,
            out: Some(d.clone()),
            duration: None,
            no_plots: true,
            inject: Vec::new(),
            rt: Default::default(),
            attach: None,
            connect_timeout: None,
            verbose: false,
        };
        let info = log_info(&scenario, spec.controller.kind(), None, &common, "sweep");
        let meta = RunMeta::of(&scenario, spec.controller.kind(), "inprocess");
        let path = d.join("run.mcap");
        let mut w = mcap_log::RecordWriter::create(&path, &info, &meta, &schedule.log)
            .with_context(|| format!("creating {}", path.display()))?;
        let _ = inprocess::run_each(&scenario, spec.controller, &schedule, &mut |rec| {
            w.push(rec);
            Ok::<bool, std::convert::Infallible>(true)
        });
        w.finish(
            &format!("run stop: {} (sweep row {})", r.status.name(), r.index),
            std::collections::BTreeMap::new(),
        );
        wrote.push(path.display().to_string());
    }
    Ok(wrote)
}

/// `puma-supervisor sweep-merge`.
pub fn sweep_merge(a: &crate::cli::SweepMergeArgs) -> Result<ExitCode> {
    use puma_campaign::sweep::{read_csv, Shard, SweepFile};
    let mut first: Option<SweepFile> = None;
    let mut rows = Vec::new();
    let mut shards: Vec<Shard> = Vec::new();
    let mut wall: f64 = 0.0;
    for d in &a.dirs {
        let jf = d.join("sweep.json");
        let text = std::fs::read_to_string(&jf)
            .map_err(|e| BadInput(format!("{}: {e} (not a sweep output folder)", jf.display())))?;
        let f: SweepFile = serde_json::from_str(&text).map_err(|e| {
            BadInput(format!(
                "{}: not a sweep.json of puma-supervisor sweep: {e}",
                jf.display()
            ))
        })?;
        let Some(shard) = f.shard else {
            return Err(BadInput(format!(
                "{}: not a shard (sweep without --shard); accepted: folders of `sweep --shard I/N`",
                d.display()
            ))
            .into());
        };
        if let Some(f0) = &first {
            if f0.campaign_fingerprint != f.campaign_fingerprint {
                return Err(BadInput(format!(
                    "{}: a shard of another campaign ({}) than {} ({})",
                    d.display(),
                    f.campaign,
                    a.dirs[0].display(),
                    f0.campaign
                ))
                .into());
            }
            if shard.n != f0.shard.map_or(0, |s| s.n) {
                return Err(BadInput(format!(
                    "{}: shard {}/{}, but {} is of {} shards",
                    d.display(),
                    shard.i,
                    shard.n,
                    a.dirs[0].display(),
                    f0.shard.map_or(0, |s| s.n)
                ))
                .into());
            }
        }
        if shards.contains(&shard) {
            return Err(BadInput(format!(
                "{}: shard {}/{} is given twice",
                d.display(),
                shard.i,
                shard.n
            ))
            .into());
        }
        shards.push(shard);
        let cf = d.join("results.csv");
        let ct =
            std::fs::read_to_string(&cf).map_err(|e| BadInput(format!("{}: {e}", cf.display())))?;
        let (_, r) = read_csv(&ct, &cf).map_err(BadInput)?;
        if let Some(bad) = r.iter().find(|r| r.index % shard.n != shard.i) {
            return Err(BadInput(format!(
                "{}: row {} is not of shard {}/{}",
                cf.display(),
                bad.index,
                shard.i,
                shard.n
            ))
            .into());
        }
        rows.extend(r);
        wall = wall.max(f.wall_s);
        first.get_or_insert(f);
    }
    let Some(f0) = first else {
        return Err(BadInput("sweep-merge: no folder given".into()).into());
    };
    let n = f0.shard.map_or(1, |s| s.n);
    let missing: Vec<String> = (0..n)
        .filter(|i| !shards.iter().any(|s| s.i == *i))
        .map(|i| format!("{i}/{n}"))
        .collect();
    if !missing.is_empty() {
        return Err(BadInput(format!(
            "sweep-merge: shard(s) {} missing: the merge would not be the whole campaign",
            missing.join(", ")
        ))
        .into());
    }
    rows.sort_by_key(|r| r.index);
    if rows.len() as u64 != f0.campaign_runs {
        return Err(BadInput(format!(
            "sweep-merge: {} rows, the campaign has {} runs",
            rows.len(),
            f0.campaign_runs
        ))
        .into());
    }
    ensure_writable(&a.out, "--out")?;
    shards.sort_by_key(|s| s.i);
    let file = SweepFile {
        shard: None,
        merged_shards: shards,
        counts: puma_campaign::sweep::counts(&rows, f0.tracking_rms_rad),
        wall_s: wall,
        runs_per_s: rows.len() as f64 / wall.max(1e-9),
        ..f0
    };
    let wrote = write_sweep(&a.out, &file, &rows, a.no_plots)?;
    println!("merged {} shards: {} runs", n, rows.len());
    println!("wrote {}", wrote.join(", "));
    Ok(ExitCode::SUCCESS)
}
