//! The three-process stack: the supervisor creates the run's services, starts plant and
//! controller, waits until every port is connected, runs the ticks (`realtime`: on a 1 ms
//! CLOCK_MONOTONIC clock; `lockstep`: as fast as every process finishes each tick), and stops
//! and reaps the children.
//!
//! One tick `k` (the protocol; see also `puma_messages`):
//! 1. the supervisor sleeps to release `k` (absolute deadline), drains `state` and `voltage` to
//!    account for tick `k - 1`, polls its children, publishes `Tick k` and wakes the plant;
//! 2. the plant drains `voltage` and `tick`, applies `Voltage k-1` if it had received it before
//!    release `k`, on its own clock (else holds the last one: a deadline miss; the controller's
//!    send stamp is never trusted), integrates one RK4 step, publishes
//!    `State k` (with `applied_voltage_seq`) and wakes the controller;
//! 3. the controller answers `State k` with `Voltage k` and wakes the plant (which stamps the
//!    receipt: the loop latency); in lock-step also the supervisor.
//!
//! Misses are counted from `seq` and timestamps, never from drain order. A release more than a
//! period late skips to the next future release (no catch-up burst). A dead child is seen at
//! the next release, confirmed by iceoryx2's dead-node scan, and ends the run in a safe stop.

mod checks;
mod dead_nodes;
mod handshake;
mod launch;
mod ports;
mod shutdown;
mod tick_loop;
mod ticks;

pub use crate::stop::StopFlag;

use crate::accounting::{Accountant, Event};
use crate::children::bin_dir;
use dead_nodes::DeadNodeWatch;
use handshake::Handshake;
use puma_messages::{ControllerKind, Role, RtGranted, TickMode};
use puma_record::log::LogSink;
use puma_record::outcome::{Outcome, Pids, RtByProcess};
use puma_record::record::TickSink;
use puma_record::schedule::Schedule;
use puma_runtime::keep_awake::{self, IdleFacts, KeepAwakeReport, Spinners};
use puma_runtime::rt::{self, RtPlan, ThreadSched};
use puma_runtime::topology::{quiet_iceoryx_logs, scan_dead_nodes, Topology, TopologyError};
use puma_scenario::{ControllerChoice, Handoff, Scenario};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tick_loop::Loop;
use ticks::Ticks;

/// The children's watchdog in lock-step, ms (realtime: 1000).
const LOCKSTEP_WATCHDOG_MS: u64 = 30_000;

/// How the processes are clocked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProcessMode {
    /// A 1 ms (dt) wall-clock tick kept by the supervisor.
    Realtime,
    /// No clock: tick k+1 is released as soon as voltage k is in.
    Lockstep,
}

impl ProcessMode {
    /// The name used in files.
    pub fn name(self) -> &'static str {
        match self {
            ProcessMode::Realtime => "realtime",
            ProcessMode::Lockstep => "lockstep",
        }
    }
}

/// Everything a process run needs besides the scenario.
#[derive(Debug, Clone)]
pub struct StackConfig {
    /// Clocked or lock-step.
    pub mode: ProcessMode,
    /// The control law.
    pub controller: ControllerChoice,
    /// RT knobs.
    pub rt: RtPlan,
    /// The scenario file the children read (same text as the supervisor's).
    pub scenario_file: PathBuf,
    /// Do not start this process: print its command and wait for it (debugging one process).
    pub attach: Option<Role>,
    /// How long to wait for every port to connect.
    pub connect_timeout: Duration,
    /// Print start-up details.
    pub verbose: bool,
    /// The supervisor wakes this long before each release and spins to it.
    pub wake_lead_us: u64,
    /// The folder of the `puma-plant` and `puma-controller` binaries (default:
    /// [`crate::children::bin_dir`], beside this executable).
    pub bin_dir: Option<PathBuf>,
    /// The run id (service names); `None`: a fresh one.
    pub run_id: Option<String>,
    /// Where the loop stores the tick it is at (for a progress indicator on another thread).
    pub progress: Option<Arc<std::sync::atomic::AtomicU64>>,
    /// Run this command as the controller process instead of the built-in one
    /// (`--controller-cmd`; e.g. a Python controller with the `puma_rt` package). It joins the
    /// run through the environment of [`puma_runtime::child::external_env`]; `controller` is
    /// then ignored.
    pub external: Option<String>,
    /// The controller runs on another host (`--controller-remote ENDPOINT`, a Zenoh locator):
    /// the controller child started here is the bridge that listens on it
    /// (`puma-controller --remote ENDPOINT` with the run), and the controller there connects.
    pub remote: Option<String>,
    /// With `remote`: the controller there is one of the user's own (`puma-supervisor run
    /// --controller external`, e.g. a Python controller's `run()` with `--remote ENDPOINT`),
    /// not a built-in law; the bridge lets only such a controller join.
    pub remote_external: bool,
}

impl StackConfig {
    /// The controller that runs: [`ControllerKind::External`] with an external command, or an
    /// external controller on another host.
    pub fn controller_kind(&self) -> ControllerKind {
        if self.external.is_some() || (self.remote.is_some() && self.remote_external) {
            return ControllerKind::External;
        }
        self.controller.kind()
    }
}

/// The result of a process run.
pub struct StackRun<S> {
    /// Counters, histograms and the sink of the run's complete ticks (`accountant.sink`).
    pub accountant: Accountant<S>,
    /// How it ended.
    pub outcome: Outcome,
    /// Pids.
    pub pids: Pids,
    /// RT knobs granted.
    pub rt: RtByProcess,
    /// Ticks the scenario asked for.
    pub ticks_scheduled: u64,
    /// Wall time of the tick loop, s.
    pub loop_wall_s: f64,
    /// The run id (service names).
    pub run_id: String,
    /// Warnings raised (RT knobs refused, ...).
    pub warnings: Vec<String>,
    /// How the loop thread ran.
    pub loop_sched: ThreadSched,
    /// How the dead-node scan's thread ran (`None` if it never started).
    pub dead_node_sched: Option<ThreadSched>,
    /// Whether, where and why the control cores were kept out of halt.
    pub keep_awake: KeepAwakeReport,
    /// How each keep-awake thread ran (`keep-awake-<core>`).
    pub keep_awake_sched: Vec<(String, ThreadSched)>,
}

/// Why a process run could not be carried out at all.
#[derive(Debug, thiserror::Error)]
pub enum StackError {
    /// The services could not be created.
    #[error(transparent)]
    Topology(#[from] TopologyError),
    /// A child could not be started.
    #[error("starting {role}: {source}")]
    Spawn {
        /// Which.
        role: &'static str,
        /// Why.
        source: std::io::Error,
    },
    /// The handshake did not complete.
    #[error("start-up: {0}")]
    Startup(String),
    /// The reference could not be evaluated.
    #[error("reference: {0}")]
    Reference(#[from] puma_model::trajectory::TrajectoryError),
    /// iceoryx2 failed while running.
    #[error("iceoryx2 while running: {0}")]
    Ipc(String),
}

fn ipc<E: core::fmt::Debug>(e: E) -> StackError {
    StackError::Ipc(format!("{e:?}"))
}

/// Run `scenario` as three processes.
///
/// The supervisor's side runs on a thread of its own ("puma-loop"), which takes the run's
/// scheduling policy, priority, pinning and timer slack and ends with the run: nothing of one
/// run's real-time context reaches the caller, its other threads or the next run.
pub fn run<S: TickSink + Send>(
    scenario: &Scenario,
    cfg: &StackConfig,
    stop: &StopFlag,
    log: &dyn LogSink,
    schedule: &Schedule,
    sink: S,
) -> Result<StackRun<S>, StackError> {
    std::thread::scope(|s| {
        std::thread::Builder::new()
            .name("puma-loop".into())
            .spawn_scoped(s, || run_here(scenario, cfg, stop, log, schedule, sink))
            .map_err(|e| StackError::Startup(format!("starting the loop thread: {e}")))?
            .join()
            .unwrap_or_else(|_| Err(StackError::Startup("the loop thread panicked".into())))
    })
}

/// How plant and controller wait for their inputs in this run: lock-step has no clock (nothing
/// is due: the event wait); an external controller waits on the events of iceoryx2's default
/// `ipc` service (what its bindings speak), so the run does too.
fn effective_handoff(cfg: &StackConfig) -> Handoff {
    if cfg.mode == ProcessMode::Lockstep || cfg.external.is_some() {
        Handoff::Event
    } else {
        cfg.rt.handoff
    }
}

/// A run started: its services and children, the supervisor's knobs applied.
struct Launched {
    run_id: String,
    handoff: Handoff,
    ports: ports::Ports,
    bins: PathBuf,
    children: Vec<crate::children::ChildProcess>,
    pids: Pids,
    dead_nodes: DeadNodeWatch,
    loop_sched: ThreadSched,
    rt_by: RtByProcess,
    warnings: Vec<String>,
}

/// Create the run's services, start plant and controller (children first: they must not
/// inherit the supervisor's RT policy), then take the supervisor's own knobs.
fn launch(cfg: &StackConfig, schedule: &Schedule) -> Result<Launched, StackError> {
    quiet_iceoryx_logs();
    let mut warnings = Vec::new();
    // Resources left by an earlier run that was killed: iceoryx2's own dead-node cleanup.
    let cleaned = scan_dead_nodes();
    if cfg.verbose && !cleaned.is_empty() {
        eprintln!(
            "cleaned up {} dead iceoryx2 node(s) of earlier runs",
            cleaned.len()
        );
    }
    let run_id = cfg.run_id.clone().unwrap_or_else(Topology::fresh_run_id);
    let handoff = effective_handoff(cfg);
    let ports = ports::open(&Topology::new(&run_id), handoff)?;
    let bins = match &cfg.bin_dir {
        Some(p) => p.clone(),
        None => bin_dir().map_err(|source| StackError::Spawn {
            role: "the folder of the child binaries",
            source,
        })?,
    };
    let (children, pids) = launch::spawn_children(cfg, &run_id, handoff, schedule, &bins)?;
    // Born before the knobs: an ordinary thread.
    let dead_nodes = DeadNodeWatch::start(&run_id)
        .map_err(|e| StackError::Startup(format!("starting the dead-node watcher: {e}")))?;
    let (granted, _pm_qos, w) = rt::apply(&cfg.rt.supervisor, Role::Supervisor.name());
    warnings.extend(w);
    Ok(Launched {
        run_id,
        handoff,
        ports,
        bins,
        children,
        pids,
        dead_nodes,
        loop_sched: ThreadSched::current(),
        rt_by: RtByProcess {
            supervisor: granted,
            ..Default::default()
        },
        warnings,
    })
}

fn run_here<S: TickSink>(
    scenario: &Scenario,
    cfg: &StackConfig,
    stop: &StopFlag,
    log: &dyn LogSink,
    schedule: &Schedule,
    sink: S,
) -> Result<StackRun<S>, StackError> {
    let Launched {
        run_id,
        handoff,
        ports,
        bins,
        mut children,
        pids,
        dead_nodes,
        loop_sched,
        mut rt_by,
        mut warnings,
    } = launch(cfg, schedule)?;
    let ticks = Ticks::new(scenario, cfg.mode);
    let period_ns = match cfg.mode {
        ProcessMode::Realtime => puma_messages::dt_ns(scenario.dt_s),
        ProcessMode::Lockstep => 0,
    };
    let mut acc = Accountant::with_period(ticks.scheduled, period_ns, sink);
    acc.handoff = Some(handoff);
    // Start-up handshake: repeat the hello tick 0 until State 0 and Voltage 0 are back.
    let hello = ticks.make(0, TickMode::Hello)?;
    let handshake = Handshake {
        ports: &ports,
        cfg,
        schedule,
        stop,
        log,
        bins: &bins,
    };
    let latest = handshake.run(&hello, &mut acc, &mut children)?;
    acc.released(&hello, 0, true, None);
    acc.handshake_done();
    handshake::started(
        scenario,
        cfg,
        log,
        &acc,
        &latest,
        &run_id,
        &pids,
        &mut rt_by,
        &mut warnings,
    );
    let mut ctx = Loop {
        scenario,
        ports: &ports,
        acc,
        latest,
        children: &mut children,
        stop,
        run_id: &run_id,
        max_misses: scenario.realtime.max_consecutive_misses,
        ticks: &ticks,
        scanned_at_run: 0,
        wake_lead_ns: cfg.wake_lead_us * 1000,
        log,
        fault_log: handshake::fault_log(schedule, &pids).into(),
        schedule,
        killed: 0,
        stalled: 0,
        // A stalled plant confirms its brakes when it wakes: wait for it that long.
        brake_wait: Duration::from_millis(100)
            + Duration::from_secs_f64(schedule.longest_plant_stall_ms() * 1e-3),
        progress: cfg.progress.as_deref(),
        final_release_ns: 0,
        dead_nodes: &dead_nodes,
    };
    let ran = run_ticks(&mut ctx, cfg, &mut warnings);
    let (mut stopped, loop_wall_s, keep_awake, keep_awake_sched) = ran?;
    ctx.shutdown(&mut stopped)?;
    let Loop { acc, latest, .. } = ctx;
    children_knobs(&acc, latest.as_ref(), &mut rt_by);
    if cfg.verbose {
        print_hops(&acc);
    }
    Ok(StackRun {
        accountant: acc,
        outcome: stopped.unwrap_or(Outcome::Completed),
        pids,
        rt: rt_by,
        ticks_scheduled: ticks.scheduled,
        loop_wall_s,
        run_id,
        warnings,
        loop_sched,
        dead_node_sched: dead_nodes.sched(),
        keep_awake,
        keep_awake_sched,
    })
}

/// What the tick loop gives back: how it stopped, its wall time (s), the keep-awake report
/// and how its threads ran.
type Ticked = (
    Option<Outcome>,
    f64,
    KeepAwakeReport,
    Vec<(String, ThreadSched)>,
);

/// The ticks of the run, from the first release to the last, with the control cores kept out
/// of halt meanwhile (every process is placed by now).
fn run_ticks<S: TickSink>(
    ctx: &mut Loop<'_, S>,
    cfg: &StackConfig,
    warnings: &mut Vec<String>,
) -> Result<Ticked, StackError> {
    let (keep_awake, spinners) = keep_awake(cfg, warnings);
    let loop_start = Instant::now();
    let stopped = match cfg.mode {
        ProcessMode::Realtime => ctx.realtime(),
        ProcessMode::Lockstep => ctx.lockstep(),
    };
    let loop_wall_s = loop_start.elapsed().as_secs_f64();
    let sched = spinners.scheds();
    spinners.stop();
    Ok((stopped?, loop_wall_s, keep_awake, sched))
}

/// The keep-awake threads of a realtime run (none in lock-step: no deadline), and the report
/// of where they run; a core whose spinner could not start is named in `warnings`.
fn keep_awake(cfg: &StackConfig, warnings: &mut Vec<String>) -> (KeepAwakeReport, Spinners) {
    if cfg.mode != ProcessMode::Realtime {
        let report = KeepAwakeReport {
            on: false,
            cpus: Vec::new(),
            why: "lock-step: no deadline".into(),
        };
        return (report, Spinners::default());
    }
    let mut report = keep_awake::decide(&cfg.rt, &IdleFacts::probe());
    let (spinners, w) = Spinners::start(&report.cpus);
    warnings.extend(w);
    report.cpus = spinners.cpus();
    report.on = !report.cpus.is_empty();
    (report, spinners)
}

/// What the children were granted, from their newest samples.
fn children_knobs<S>(
    acc: &Accountant<S>,
    latest: Option<&puma_messages::State>,
    rt: &mut RtByProcess,
) {
    if let Some(s) = latest {
        rt.plant = RtGranted::from_bits(s.rt_granted);
    }
    if let Some(bits) = acc.controller_rt_bits {
        rt.controller = RtGranted::from_bits(bits);
    }
}

/// `--verbose`: the loop hop by hop.
fn print_hops<S>(acc: &Accountant<S>) {
    for (name, p) in acc.timing.hops.percentiles().named() {
        if p.count > 0 {
            eprintln!("{name:<32} p50 {:8.1} us  p99 {:8.1} us", p.p50, p.p99);
        }
    }
}

/// Text for the events of a run (printed after it, never from the loop).
pub fn describe_events(events: &[Event], dt_s: f64, limit: usize) -> Vec<String> {
    events
        .iter()
        .take(limit)
        .map(|e| match e {
            Event::DeadlineMiss { seq, run } => format!(
                "deadline miss: voltage {seq} (t = {:.3} s) not at the plant before the next release ({run} in a row)",
                *seq as f64 * dt_s
            ),
            Event::Skipped { first, count } => format!(
                "release late by more than a period: {count} tick(s) skipped from {first} (t = {:.3} s)",
                *first as f64 * dt_s
            ),
            Event::StateMissing { seq } => format!("state {seq} not received before the next release"),
        })
        .collect()
}
