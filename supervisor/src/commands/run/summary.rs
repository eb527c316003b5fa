//! `summary.json`: the run's numbers, written while it goes (`status: "running"`) and at its
//! end; how the run ended and its exit status.

use super::{Prepared, Ran, RunFiles};
use crate::cli::CommonArgs;
use crate::output::ReservedJson;
use anyhow::Result;
use puma_analysis::metrics::RunSummary;
use puma_analysis::plots;
use puma_analysis::tally::RunTally;
use puma_record::outcome::{Outcome, Pids, PlantAtStop};
use puma_record::record::RunMeta;
use puma_recording::live::LiveSummary;
use puma_recording::mcap_log;
use puma_stack::accounting::TimingSummary;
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
    /// `--controller-remote`: the link to the controller on another host (absent otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub link: Option<LinkSummary>,
}

/// `summary.json`'s `link`: how the controller on another host was reached, and the link's
/// round trip (state sent down the link -> its voltage back, on the plant host's clock: the
/// controller hop of the timing, `timing.hops_us.controller_step`).
#[derive(Debug, Clone, Serialize)]
pub struct LinkSummary {
    /// `zenoh`.
    pub kind: String,
    /// The endpoint the supervisor's side listened on.
    pub endpoint: String,
    /// The round trip, µs; `null` in lock-step, which has no clock (as the timing's counts of
    /// 0 say there).
    pub rtt_us: Option<RttUs>,
}

/// [`LinkSummary::rtt_us`].
#[derive(Debug, Clone, Copy, Serialize)]
pub struct RttUs {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// Round trips measured (every tick that got its voltage back over the link).
    pub count: u64,
}

impl LinkSummary {
    /// The link of a run with `--controller-remote endpoint`, from its timing.
    pub fn of(endpoint: &str, timing: Option<&TimingSummary>) -> Self {
        let p = timing
            .map(|t| t.hops_us.controller_step)
            .unwrap_or_default();
        LinkSummary {
            kind: "zenoh".into(),
            endpoint: endpoint.to_string(),
            rtt_us: (p.count > 0).then_some(RttUs {
                p50: p.p50,
                p99: p.p99,
                max: p.max,
                count: p.count,
            }),
        }
    }
}

/// How often a run rewrites its `summary.json` while it goes.
pub const SUMMARY_EVERY: Duration = Duration::from_secs(5);

/// The summary of a run still going: its numbers so far, `status: "running"`.
pub(crate) fn running_file(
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
        link: None,
    }
}

/// The thread that rewrites `summary.json` during a process run (an ordinary thread, off the
/// loop: it asks the loop for a [`puma_analysis::tally::Snapshot`] and writes the file itself).
pub(crate) struct RunningSummary {
    done: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl RunningSummary {
    pub(crate) fn start(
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

    pub(crate) fn stop(mut self) {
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
pub(crate) fn recording_line(r: &mcap_log::RecordingStatus, mcap: &str) -> Option<String> {
    let error = r.error.as_ref()?;
    Some(format!(
        "recording stopped at t = {:.3} s (tick {}): {error}; {} records after it were not written; the MCAP up to there is readable (puma-supervisor recover {mcap} OUT.mcap)",
        r.stopped_at_s.unwrap_or(0.0),
        r.stopped_at_tick.unwrap_or(0),
        r.records_lost
    ))
}

/// How a run ended, in the words of its last `/log` line.
pub(crate) fn outcome_text(o: &Outcome) -> String {
    match o {
        Outcome::Completed => "completed".into(),
        Outcome::SafeStop { reason, .. } => format!("safe stop ({reason})"),
        Outcome::Interrupted { signal, .. } => format!("interrupted by signal {signal}"),
    }
}

/// The warnings of the end of a run: a recording that stopped, a live stream that lost
/// messages, figures that could not be written (before the summary, so that they are in it).
fn end_warnings(
    common: &CommonArgs,
    dir: &Path,
    files: &RunFiles,
    ran: &Ran,
    live: Option<&LiveSummary>,
) -> Vec<String> {
    let mut warnings = Vec::new();
    let recording = ran.stats.status();
    if let Some(line) = recording_line(&recording, &files.mcap_path.display().to_string()) {
        warnings.push(line);
    }
    if let Some(l) = live.filter(|l| l.messages_dropped > 0) {
        let text = format!(
            "live stream incomplete: {} message(s) of subscribed topics never reached a client ({} client(s) disconnected for falling behind); run.mcap has every message",
            l.messages_dropped, l.clients_dropped_behind
        );
        eprintln!("warning: {text}");
        warnings.push(text);
    }
    if !common.no_plots && ran.tally.ticks > 1 {
        for e in plots::envelope_figures(&ran.tally.envelope, dir).failed {
            let text = format!("{e}; the run goes on without it");
            eprintln!("warning: {text}");
            warnings.push(text);
        }
    }
    warnings
}

/// `status` and `stop_reason` of `summary.json`.
fn status_of(outcome: &Outcome, forever: bool) -> (&'static str, Option<String>) {
    match outcome {
        Outcome::Completed => ("completed", None),
        // A run without an end ends by a signal: its normal stop.
        Outcome::Interrupted { signal, .. } if forever => {
            ("stopped", Some(format!("signal {signal}")))
        }
        Outcome::SafeStop { reason, .. } => ("safe-stop", Some(reason.clone())),
        Outcome::Interrupted { signal, .. } => ("interrupted", Some(format!("signal {signal}"))),
    }
}

/// The end of a run: the figures, `summary.json`, what the run prints and exits with.
pub(crate) fn finish(
    prepared: &Prepared,
    common: &CommonArgs,
    dir: &Path,
    files: &RunFiles,
    ran: Ran,
    live: Option<LiveSummary>,
    external: Option<&str>,
) -> Result<RunOutput> {
    let scenario = &prepared.scenario;
    let mut warnings = prepared.warnings.clone();
    warnings.extend(ran.warnings.iter().cloned());
    warnings.extend(end_warnings(common, dir, files, &ran, live.as_ref()));
    let tally = ran.tally;
    let summary = RunSummary {
        mode: common.mode.name().to_string(),
        ..tally.summary()
    };
    let forever = scenario.duration_s.is_infinite();
    let (status, stop_reason) = status_of(&ran.outcome, forever);
    let last = tally.last;
    let link = common
        .controller_remote
        .as_deref()
        .map(|ep| LinkSummary::of(ep, ran.timing.as_ref()));
    let file = SummaryFile {
        run: summary.clone(),
        scenario_file: scenario.path.display().to_string(),
        status: status.to_string(),
        stop_reason,
        // Only the plant's own confirmation counts (a dead plant engages nothing).
        brakes_engaged: match &ran.outcome {
            Outcome::SafeStop { plant, .. } => *plant == PlantAtStop::Braked,
            _ => last.is_some_and(|t| t.state.flags & puma_messages::STATE_FLAG_BRAKED != 0),
        },
        timing: ran.timing,
        processes: ran.processes,
        run_id: ran.run_id,
        warnings,
        events: ran.events,
        mcap: files.mcap_path.display().to_string(),
        log_dropped: ran.stats.log_dropped,
        mcap_messages: ran.stats.messages,
        faults: tally.fault_reports(ran.outcome == Outcome::Completed),
        voltages_rejected: last.map_or(0, |t| t.state.rejected_voltages),
        voltages_stale: last.map_or(0, |t| t.state.stale_voltages),
        recording: ran.stats.status(),
        running: None,
        live,
        controller_command: external.map(str::to_string),
        link,
    };
    let json = serde_json::to_vec_pretty(&file)?;
    let summary_written = write_or_print(&files.summary_file, &json);
    Ok(RunOutput {
        forever,
        tally,
        summary,
        outcome: ran.outcome,
        file,
        summary_written,
    })
}
