//! The three-process stack: the supervisor creates the run's services, starts plant and
//! controller, waits until every port is connected, runs the ticks (`realtime`: on a 1 ms
//! CLOCK_MONOTONIC clock; `lockstep`: as fast as every process finishes each tick), and stops
//! and reaps the children.
//!
//! One tick `k` (the protocol; see also `shared::messages`):
//! 1. the supervisor sleeps to release `k` (absolute deadline), drains `state` and `voltage` to
//!    account for tick `k - 1`, polls its children, publishes `Tick k` and wakes the plant;
//! 2. the plant drains `voltage` and `tick`, applies `Voltage k-1` if it was sent before release
//!    `k` (else holds the last one: a deadline miss), integrates one RK4 step, publishes
//!    `State k` (with `applied_voltage_seq`) and wakes the controller;
//! 3. the controller answers `State k` with `Voltage k` and wakes the plant (which stamps the
//!    receipt: the loop latency); in lock-step also the supervisor.
//!
//! Misses are counted from `seq` and timestamps, never from drain order. A release more than a
//! period late skips to the next future release (no catch-up burst). A dead child is seen at
//! the next release, confirmed by iceoryx2's dead-node scan, and ends the run in a safe stop.

use crate::accounting::{Accountant, Event, Missed};
use crate::children::{
    bin_dir, child_binary, describe, manual_command, manual_external_command, ChildProcess,
};
pub use crate::stop::StopFlag;
use crate::tick::make_tick;
use puma_messages::{
    ControllerKind, State, Tick, TickMode, STATE_FLAG_BRAKED, STATE_FLAG_FAULT, TICK_FLAG_LOCKSTEP,
};
use puma_record::log::{Level, LogRecord, LogSink};
use puma_record::outcome::{Outcome, Pids, PlantAtStop, RtByProcess};
use puma_record::record::TickSink;
use puma_record::schedule::Schedule;
use puma_record::timing::Woke;
use puma_runtime::child::ChildArgs;
use puma_runtime::clock::{monotonic_ns, sleep_until_ns};
use puma_runtime::rt::{self, RtGranted, RtPlan, RtRequest, ThreadSched};
use puma_runtime::topology::{
    drain, quiet_iceoryx_logs, scan_dead_nodes, Pub, Role, Sub, Topology, TopologyError, Trigger,
    Wake, WakeListener, WakeNotifier, MAX_BUFFER,
};
use puma_scenario::faults::FaultSpec;
use puma_scenario::{ControllerChoice, Scenario};
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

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
}

impl StackConfig {
    /// The controller that runs: [`ControllerKind::External`] with an external command.
    pub fn controller_kind(&self) -> ControllerKind {
        match self.external {
            Some(_) => ControllerKind::External,
            None => self.controller.kind(),
        }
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

/// The supervisor's ports.
struct Ports {
    ticks: Pub<Tick>,
    states: Sub<State>,
    voltages: Sub<puma_messages::Voltage>,
    wake_plant: WakeNotifier,
    wake_controller: WakeNotifier,
    listener: WakeListener,
    /// What the wake-up events are made on (after the ports: they drop first).
    _trigger: Trigger,
}

impl Ports {
    #[inline]
    fn drain(
        &self,
        acc: &mut Accountant<impl TickSink>,
        latest: &mut Option<State>,
        log: &dyn LogSink,
    ) -> Result<(), StackError> {
        // A receive error means a dead publisher whose resources were cleaned up: the liveness
        // checks report it and the run goes on to its safe stop.
        // Voltages first: a state completes the ticks before it, with their voltages in.
        drain(&self.voltages, |v| {
            acc.voltage(&v);
            log.send(LogRecord::Voltage(v));
        });
        drain(&self.states, |s| {
            if let Some(m) = acc.state(&s) {
                log_misses(log, &m);
            }
            if latest.is_none_or(|l| s.seq >= l.seq) {
                *latest = Some(s);
            }
        });
        Ok(())
    }

    /// Publish a tick (stamped with its send time) and wake the plant; returns what was sent.
    #[inline]
    fn publish(&self, tick: &Tick, wake_controller: bool) -> Result<Tick, StackError> {
        let mut t = *tick;
        t.t_sent_ns = monotonic_ns();
        self.ticks.send_copy(t).map_err(ipc)?;
        self.wake_plant.notify().map_err(ipc)?;
        if wake_controller {
            self.wake_controller.notify().map_err(ipc)?;
        }
        Ok(t)
    }
}

/// The plant's deadline decisions, one `/log` line per missed voltage.
fn log_misses(log: &dyn LogSink, m: &Missed) {
    for seq in m.first..m.first + m.count {
        let run = m.run.saturating_sub((m.first + m.count - 1 - seq) as u32);
        log.send(LogRecord::Miss { seq, run });
    }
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

fn run_here<S: TickSink>(
    scenario: &Scenario,
    cfg: &StackConfig,
    stop: &StopFlag,
    log: &dyn LogSink,
    schedule: &Schedule,
    sink: S,
) -> Result<StackRun<S>, StackError> {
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
    let topo = Topology::new(&run_id);
    let node = topo.node(Role::Supervisor)?;
    let tick_svc = topo.tick(&node)?;
    let state_svc = topo.state(&node)?;
    let voltage_svc = topo.voltage(&node)?;
    let disturbance_svc = topo.disturbance(&node)?;
    let plant_fault_svc = topo.plant_fault(&node)?;
    let controller_fault_svc = topo.controller_fault(&node)?;
    let disturbance_pub = Topology::publisher(&disturbance_svc)?;
    let plant_fault_pub = Topology::publisher(&plant_fault_svc)?;
    let controller_fault_pub = Topology::publisher(&controller_fault_svc)?;
    // Lock-step has no clock: nothing is due, the event wait. An external controller waits on
    // the events of iceoryx2's default `ipc` service (what its bindings speak), so the run
    // does too (the command line says so before it starts).
    let handoff = if cfg.mode == ProcessMode::Lockstep || cfg.external.is_some() {
        puma_scenario::Handoff::Event
    } else {
        cfg.rt.handoff
    };
    let trigger = topo.trigger(Role::Supervisor, handoff)?;
    let ports = Ports {
        ticks: Topology::publisher(&tick_svc)?,
        states: Topology::subscriber(&state_svc, MAX_BUFFER)?,
        voltages: Topology::subscriber(&voltage_svc, MAX_BUFFER)?,
        wake_plant: topo.wake_notifier(&node, &trigger, Wake::Plant)?,
        wake_controller: topo.wake_notifier(&node, &trigger, Wake::Controller)?,
        listener: topo.wake_listener(&node, &trigger, Wake::Supervisor)?,
        _trigger: trigger,
    };

    // Children first (they must not inherit the supervisor's RT policy), then its own knobs.
    let bins = match &cfg.bin_dir {
        Some(p) => p.clone(),
        None => bin_dir().map_err(|source| StackError::Spawn {
            role: "the folder of the child binaries",
            source,
        })?,
    };
    let external = |role: Role| cfg.external.as_deref().filter(|_| role == Role::Controller);
    let child_args = |role: Role, req: &RtRequest| ChildArgs {
        run_id: run_id.clone(),
        scenario: cfg.scenario_file.clone(),
        controller: (role == Role::Controller && cfg.external.is_none())
            .then(|| cfg.controller.kind().name().to_string()),
        fifo_priority: req.fifo_priority,
        core: req.core,
        mlockall: req.mlockall,
        timer_slack: req.timer_slack,
        pm_qos: req.pm_qos,
        // A stall fault (of either child) must not look like a hung supervisor to the other
        // child: a stalled plant wakes nobody, so the controller sees no tick either.
        // In lock-step the loop waits for the recorder (a lossless recording), and a write can
        // stall for a second or more when the kernel throttles dirty pages (seen in CI): no
        // deadline there, so the watchdog only catches a supervisor that really hangs (a dead
        // one is caught at once by the parent check).
        watchdog_ms: 2 * schedule.longest_stall_ms().ceil() as u64
            + if cfg.mode == ProcessMode::Lockstep {
                LOCKSTEP_WATCHDOG_MS
            } else {
                1000
            },
        parent_pid: Some(std::process::id()),
        connect_timeout_ms: cfg.connect_timeout.as_millis() as u64,
        handoff,
    };
    let mut children: Vec<ChildProcess> = Vec::new();
    let mut pids = Pids {
        supervisor: std::process::id(),
        ..Pids::default()
    };
    for (role, req) in [
        (Role::Plant, &cfg.rt.plant),
        (Role::Controller, &cfg.rt.controller),
    ] {
        let args = child_args(role, req);
        let env = match external(role) {
            Some(_) => puma_runtime::child::external_env(&args, role)?,
            None => Vec::new(),
        };
        if cfg.attach == Some(role) {
            let command = match external(role) {
                Some(c) => manual_external_command(c, &env),
                None => manual_command(&bins.join(role.name()), &args),
            };
            eprintln!(
                "waiting for {} to be started by hand (run id {run_id}):\n  {command}",
                role.name(),
            );
            continue;
        }
        let child = match external(role) {
            Some(c) => ChildProcess::spawn_external(role, c, &env),
            None => {
                child_binary(role, &bins).and_then(|exe| ChildProcess::spawn(role, &exe, &args))
            }
        }
        .map_err(|source| StackError::Spawn {
            role: role.name(),
            source,
        })?;
        match role {
            Role::Plant => pids.plant = child.pid(),
            _ => pids.controller = child.pid(),
        }
        children.push(child);
    }
    // Born before the knobs: an ordinary thread.
    let dead_nodes = DeadNodeWatch::start(&run_id)
        .map_err(|e| StackError::Startup(format!("starting the dead-node watcher: {e}")))?;
    let (granted, _pm_qos, w) = rt::apply(&cfg.rt.supervisor, Role::Supervisor.name());
    warnings.extend(w);
    let loop_sched = ThreadSched::current();
    let mut rt_by = RtByProcess {
        supervisor: granted,
        ..Default::default()
    };

    // Start-up handshake: repeat the hello tick 0 until State 0 and Voltage 0 are back.
    let model = scenario.nominal_model();
    let reference = scenario.reference();
    let ticks_scheduled = scenario.ticks();
    let period_ns = match cfg.mode {
        ProcessMode::Realtime => puma_runtime::clock::dt_ns(scenario.dt_s),
        ProcessMode::Lockstep => 0,
    };
    let mut acc = Accountant::with_period(ticks_scheduled, period_ns, sink);
    acc.handoff = Some(handoff);
    let lockstep_flag = if cfg.mode == ProcessMode::Lockstep {
        TICK_FLAG_LOCKSTEP
    } else {
        0
    };
    let make = |k: u64, mode: TickMode| -> Result<Tick, StackError> {
        let mut t = make_tick(scenario, &model, &reference, k.min(ticks_scheduled - 1))?;
        t.seq = k;
        t.sim_time_ns = puma_runtime::clock::sim_time_ns(k, scenario.dt_s);
        t.mode = mode as u32;
        t.flags |= lockstep_flag;
        Ok(t)
    };
    let hello = make(0, TickMode::Hello)?;
    let mut latest: Option<State> = None;
    let start = Instant::now();
    let connect_timeout = cfg.connect_timeout;
    // Once the plant answers, the fault schedule goes out (disturbances and plant faults over
    // their own services, stack faults to the controller); the plant acknowledges the count.
    let mut commands_sent = false;
    let acked =
        |l: &Option<State>| l.is_some_and(|s| s.commands_applied >= schedule.plant_commands());
    loop {
        ports.publish(&hello, true)?;
        std::thread::sleep(Duration::from_millis(10));
        ports.drain(&mut acc, &mut latest, log)?;
        // Both children are connected once state 0 and voltage 0 are back.
        if !commands_sent && acc.has_state(0) && acc.has_voltage(0, 0) {
            // One build: a plant or a built-in controller of another build is refused here.
            let ours = puma_messages::build_id();
            let plant_build = latest.map_or(ours, |s| s.build_id);
            let controller_build = acc.voltage_of(0).map_or(ours, |v| v.build_id);
            for (role, build) in [
                (Role::Plant, plant_build),
                (Role::Controller, controller_build),
            ] {
                if build != ours && external(role).is_none() {
                    return Err(StackError::Startup(other_build(role, build, cfg, &bins)));
                }
            }
            for c in &schedule.disturbances {
                let mut c = *c;
                c.t_sent_ns = monotonic_ns();
                disturbance_pub.send_copy(c).map_err(ipc)?;
            }
            for f in &schedule.plant_faults {
                plant_fault_pub.send_copy(*f).map_err(ipc)?;
            }
            for f in &schedule.controller_faults {
                controller_fault_pub.send_copy(*f).map_err(ipc)?;
            }
            commands_sent = true;
            continue;
        }
        let controller_acked = acc
            .voltage_of(0)
            .is_some_and(|v| v.faults_applied as usize >= schedule.controller_faults.len());
        if commands_sent && acked(&latest) && controller_acked {
            break;
        }
        for c in children.iter_mut() {
            if let Some(s) = c.poll() {
                return Err(StackError::Startup(format!(
                    "{} (pid {}) {} before it connected{}",
                    c.label(),
                    c.pid(),
                    describe(&s),
                    c.stderr_note()
                )));
            }
        }
        if let Some(sig) = stop.signal() {
            return Err(StackError::Startup(format!("interrupted by signal {sig}")));
        }
        if start.elapsed() > connect_timeout {
            let controller = match &cfg.external {
                Some(c) => format!("the controller `{c}`"),
                None => "the controller".to_string(),
            };
            let missing = match (acc.has_state(0), acc.has_voltage(0, 0), acked(&latest)) {
                (false, _, _) => "the plant never answered the hello tick".to_string(),
                (true, false, _) => format!("{controller} never answered the first state"),
                (true, true, false) => "the plant never acknowledged the fault schedule".into(),
                _ => format!("{controller} never acknowledged the fault schedule"),
            };
            return Err(StackError::Startup(format!(
                "{missing} within {:.1} s",
                connect_timeout.as_secs_f64()
            )));
        }
    }
    acc.released(&hello, 0, true, None);
    acc.handshake_done();
    if cfg.rt.supervisor.mlockall {
        let (ok, w) = rt::lock_memory(Role::Supervisor.name());
        rt_by.supervisor.mlockall = Some(ok);
        warnings.extend(w);
    }
    if let Some(s) = latest {
        rt_by.plant = RtGranted::from_bits(s.rt_granted);
    }
    if let Some(v) = acc.voltage_of(0) {
        rt_by.controller = RtGranted::from_bits(v.rt_granted);
    }
    log.send(LogRecord::Granted(
        serde_json::to_string(&crate::accounting::RtSummary::of(&rt_by)).unwrap_or_default(),
    ));
    for w in &warnings {
        log.send(LogRecord::Message {
            tick: 0,
            level: Level::Warning,
            text: w.clone(),
            flush: false,
        });
    }
    log.send(LogRecord::Message {
        tick: 0,
        level: Level::Info,
        text: format!(
            "run start: {} with {} ({}), run id {run_id}, supervisor pid {}, plant pid {}, controller pid {}",
            scenario.name,
            match &cfg.external {
                Some(c) => format!("the external controller `{c}`"),
                None => cfg.controller.kind().name().to_string(),
            },
            cfg.mode.name(),
            pids.supervisor,
            pids.plant,
            pids.controller
        ),
        flush: false,
    });

    // The supervisor's own kills, said in `/log` with the pid (built here, off the loop).
    let mut fault_log: Vec<(u64, LogRecord)> = schedule.log.clone();
    for kill in &schedule.kills {
        let pid = match kill.role {
            Role::Plant => pids.plant,
            _ => pids.controller,
        };
        fault_log.push((
            kill.tick,
            LogRecord::Message {
                tick: kill.tick,
                level: Level::Warning,
                text: format!(
                    "fault {}: the supervisor kills {} (pid {pid}) with SIGKILL",
                    kill.fault + 1,
                    kill.role.name()
                ),
                flush: true,
            },
        ));
    }
    // Stable: a fault's start line stays before its kill line.
    fault_log.sort_by_key(|(t, _)| *t);
    let mut ctx = Loop {
        scenario,
        ports: &ports,
        acc,
        latest,
        children: &mut children,
        stop,
        run_id: &run_id,
        max_misses: scenario.realtime.max_consecutive_misses,
        make: &make,
        scanned_at_run: 0,
        wake_lead_ns: cfg.wake_lead_us * 1000,
        log,
        fault_log: fault_log.into(),
        schedule,
        killed: 0,
        // A stalled plant confirms its brakes when it wakes: wait for it that long.
        brake_wait: Duration::from_millis(100)
            + Duration::from_secs_f64(schedule.longest_plant_stall_ms() * 1e-3),
        progress: cfg.progress.as_deref(),
        final_release_ns: 0,
        dead_nodes: &dead_nodes,
    };
    let loop_start = Instant::now();
    let stopped = match cfg.mode {
        ProcessMode::Realtime => ctx.realtime()?,
        ProcessMode::Lockstep => ctx.lockstep()?,
    };
    let loop_wall_s = loop_start.elapsed().as_secs_f64();
    let mut stopped = stopped;
    ctx.shutdown(&mut stopped)?;
    let outcome = stopped.unwrap_or(Outcome::Completed);
    let Loop { acc, latest, .. } = ctx;
    // The children's knobs travel in their samples.
    if let Some(s) = latest {
        rt_by.plant = RtGranted::from_bits(s.rt_granted);
    }
    if let Some(bits) = acc.controller_rt_bits {
        rt_by.controller = RtGranted::from_bits(bits);
    }
    let accountant = acc;
    if cfg.verbose {
        let hops = accountant.timing.hops.percentiles();
        for (name, p) in hops.named() {
            if p.count > 0 {
                eprintln!("{name:<32} p50 {:8.1} us  p99 {:8.1} us", p.p50, p.p99);
            }
        }
    }
    Ok(StackRun {
        accountant,
        outcome,
        pids,
        rt: rt_by,
        ticks_scheduled,
        loop_wall_s,
        run_id,
        warnings,
        loop_sched,
    })
}

/// Why a child of another build is refused: which binary, both build ids, and the fix.
fn other_build(role: Role, build: u64, cfg: &StackConfig, bins: &std::path::Path) -> String {
    let which = if cfg.attach == Some(role) {
        format!("the {} started by hand", role.name())
    } else {
        format!("{}", bins.join(role.name()).display())
    };
    format!(
        "{which} is of another build (build id {build:016x}; this supervisor's is {:016x}): build every binary of the workspace together (`cargo build --release --workspace`) and run them from one folder",
        puma_messages::build_id()
    )
}

/// Bit of [`DeadNodeWatch::found`]: the run's plant node is dead.
const DEAD_PLANT: u32 = 1;
/// Bit of [`DeadNodeWatch::found`]: the run's controller node is dead.
const DEAD_CONTROLLER: u32 = 2;

/// iceoryx2's dead-node scan on a thread of its own (an ordinary thread, born before the loop
/// takes its real-time knobs): the loop asks for a scan during a miss streak and reads the
/// result from an atomic, so the scan's allocations and file-system walk stay off the loop.
/// The children's watchdog in lock-step, ms (realtime: 1000).
const LOCKSTEP_WATCHDOG_MS: u64 = 30_000;

struct DeadNodeWatch {
    request: Arc<std::sync::atomic::AtomicBool>,
    found: Arc<std::sync::atomic::AtomicU32>,
    stop: Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl DeadNodeWatch {
    fn start(run_id: &str) -> std::io::Result<Self> {
        use std::sync::atomic::{AtomicBool, AtomicU32};
        let request = Arc::new(AtomicBool::new(false));
        let found = Arc::new(AtomicU32::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let (rq, fd, st, run) = (
            request.clone(),
            found.clone(),
            stop.clone(),
            run_id.to_string(),
        );
        let thread = std::thread::Builder::new()
            .name("dead-node-scan".into())
            .spawn(move || {
                while !st.load(Ordering::Relaxed) {
                    std::thread::park_timeout(Duration::from_millis(50));
                    if !rq.swap(false, Ordering::AcqRel) {
                        continue;
                    }
                    let mut bits = 0;
                    for d in scan_dead_nodes() {
                        match d.name.as_deref().and_then(Role::parse_node_name) {
                            Some((Role::Plant, r)) if r == run => bits |= DEAD_PLANT,
                            Some((Role::Controller, r)) if r == run => bits |= DEAD_CONTROLLER,
                            _ => {}
                        }
                    }
                    fd.fetch_or(bits, Ordering::AcqRel);
                }
            })?;
        Ok(DeadNodeWatch {
            request,
            found,
            stop,
            thread: Some(thread),
        })
    }

    /// Ask for a scan (never blocks, never allocates).
    #[inline]
    fn request(&self) {
        self.request.store(true, Ordering::Release);
        if let Some(t) = &self.thread {
            t.thread().unpark();
        }
    }

    /// Dead nodes of this run seen so far ([`DEAD_PLANT`], [`DEAD_CONTROLLER`]).
    #[inline]
    fn found(&self) -> u32 {
        self.found.load(Ordering::Acquire)
    }
}

impl Drop for DeadNodeWatch {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

/// The state of the tick loop.
struct Loop<'a, S, F: Fn(u64, TickMode) -> Result<Tick, StackError>> {
    scenario: &'a Scenario,
    ports: &'a Ports,
    acc: Accountant<S>,
    latest: Option<State>,
    children: &'a mut Vec<ChildProcess>,
    stop: &'a StopFlag,
    run_id: &'a str,
    max_misses: u32,
    make: &'a F,
    /// Miss run length at the last dead-node scan.
    scanned_at_run: u32,
    /// Early wake before each release, spun off (realtime).
    wake_lead_ns: u64,
    /// The recorder.
    log: &'a dyn LogSink,
    /// Fault log lines still to send, in tick order.
    fault_log: std::collections::VecDeque<(u64, LogRecord)>,
    /// The fault schedule (the kills to carry out, in order; the faults to name at a stop).
    schedule: &'a Schedule,
    /// The tick the loop is at, for a progress indicator.
    progress: Option<&'a std::sync::atomic::AtomicU64>,
    /// Kills done.
    killed: usize,
    /// How long a safe stop waits for the plant to confirm its brakes.
    brake_wait: Duration,
    /// Release time of the shutdown tick after a full realtime run (0: none).
    final_release_ns: u64,
    /// The dead-node scans of a miss streak.
    dead_nodes: &'a DeadNodeWatch,
}

impl<S: TickSink, F: Fn(u64, TickMode) -> Result<Tick, StackError>> Loop<'_, S, F> {
    /// A child that ended, or a node of this run iceoryx2 reports dead: which, and the reason
    /// to stop.
    fn dead_peer(&mut self, scan: bool) -> Option<(Role, String)> {
        let dt = self.scenario.dt_s;
        for c in self.children.iter_mut() {
            if let Some(status) = c.poll() {
                // Confirm with iceoryx2 and clean its resources.
                let dead = scan_dead_nodes();
                let confirmed = dead.iter().any(|d| {
                    d.name
                        .as_deref()
                        .and_then(Role::parse_node_name)
                        .is_some_and(|(r, run)| r == c.role() && run == self.run_id)
                });
                // Killed on purpose (a fault of the schedule): say so.
                let by_us = self.schedule.kills[..self.killed]
                    .iter()
                    .find(|k| k.role == c.role())
                    .map(|k| {
                        format!(
                            " (fault {}: {} at t = {:.3} s)",
                            k.fault + 1,
                            self.schedule.faults[k.fault].spec.kind(),
                            k.tick as f64 * dt
                        )
                    })
                    .unwrap_or_default();
                let what = match c.role() {
                    Role::Plant => "the plant process",
                    _ => "the controller process",
                };
                return Some((
                    c.role(),
                    format!(
                        "{what} {} (pid {}) {}{by_us}{}{}",
                        c.label(),
                        c.pid(),
                        describe(&status),
                        if confirmed {
                            "; iceoryx2 reports its node dead"
                        } else {
                            ""
                        },
                        c.stderr_note()
                    ),
                ));
            }
        }
        if scan {
            // The scan itself runs (and allocates) on the watcher's thread, not here.
            self.dead_nodes.request();
        }
        match self.dead_nodes.found() {
            0 => None,
            bits => {
                let role = if bits & DEAD_PLANT != 0 {
                    Role::Plant
                } else {
                    Role::Controller
                };
                Some((
                    role,
                    format!(
                        "{} stopped answering; iceoryx2 reports its node dead",
                        role.name()
                    ),
                ))
            }
        }
    }

    /// The schedule's actions due at tick `k`: `/log` lines of faults starting or ending, and
    /// killing the controller or the plant. (The log lines were built before the loop; they are
    /// moved, not copied.)
    #[inline]
    fn scheduled(&mut self, k: u64) {
        if let Some(p) = self.progress {
            p.store(k, Ordering::Relaxed);
        }
        while self.fault_log.front().is_some_and(|(t, _)| *t <= k) {
            if let Some((_, r)) = self.fault_log.pop_front() {
                self.log.send(r);
            }
        }
        let kills = &self.schedule.kills;
        while self.killed < kills.len() && kills[self.killed].tick <= k {
            let role = kills[self.killed].role;
            self.killed += 1;
            for c in self.children.iter_mut().filter(|c| c.role() == role) {
                // SIGKILL, without reaping: the next release must notice it like any death.
                c.signal_kill();
            }
        }
    }

    /// Checks at each release: signals, dead peers, misses, plant faults.
    fn check(&mut self, k: u64, misses: u32) -> Option<Outcome> {
        if let Some(signal) = self.stop.signal() {
            return Some(Outcome::Interrupted { tick: k, signal });
        }
        let scan = misses >= 3 && misses >= self.scanned_at_run + 3;
        if scan {
            self.scanned_at_run = misses;
        }
        if misses > 0 || scan {
            if let Some((role, reason)) = self.dead_peer(scan) {
                return Some(Outcome::SafeStop {
                    tick: k,
                    reason,
                    plant: if role == Role::Plant {
                        PlantAtStop::Dead
                    } else {
                        PlantAtStop::Unconfirmed
                    },
                });
            }
        }
        if misses >= self.max_misses {
            return Some(Outcome::SafeStop {
                tick: k,
                reason: self.misses_reason(k, misses),
                plant: PlantAtStop::Unconfirmed,
            });
        }
        if let Some(s) = &self.latest {
            if s.flags & STATE_FLAG_FAULT != 0 {
                return Some(Outcome::SafeStop {
                    tick: k,
                    reason: format!(
                        "the plant's integration failed at tick {} (non-finite state)",
                        s.seq
                    ),
                    plant: PlantAtStop::Unconfirmed,
                });
            }
        }
        None
    }

    /// Why `misses` consecutive misses at tick `k` stop the run: who did not answer, and the
    /// stall fault acting then, if any (once, at the stop: it may allocate).
    fn misses_reason(&self, k: u64, misses: u32) -> String {
        let dt = self.scenario.dt_s;
        // The tick whose state is due by now: the one released last.
        let due = self.acc.last_released().unwrap_or(0);
        let who = match self.acc.last_state_seq() {
            Some(s) if s >= due => "no voltage reached the plant in time".to_string(),
            Some(s) => format!(
                "the plant has answered no tick since tick {s} (t = {:.3} s)",
                s as f64 * dt
            ),
            None => "the plant has answered no tick".to_string(),
        };
        let stall = self
            .schedule
            .faults
            .iter()
            .enumerate()
            .find(|(_, f)| {
                let (start, end) = f.spec.interval();
                let stall = matches!(
                    f.spec,
                    FaultSpec::PlantStall { .. } | FaultSpec::ControllerStall { .. }
                );
                // Its misses come after it, up to the limit's worth of ticks.
                let t = k as f64 * dt;
                stall && start <= t && t < end + (self.max_misses as f64 + 2.0) * dt
            })
            .map(|(i, f)| format!(" (fault {}: {})", i + 1, f.spec.describe()))
            .unwrap_or_default();
        format!(
            "{misses} consecutive deadline misses (limit realtime.max_consecutive_misses = {}): {who}{stall}",
            self.max_misses
        )
    }

    /// The run's counters to the sink (for the summary written while the run goes).
    #[inline]
    fn progress(&mut self) {
        let counters = self.acc.counters();
        self.acc.sink.progress(&counters);
    }

    fn realtime(&mut self) -> Result<Option<Outcome>, StackError> {
        let period = puma_runtime::clock::dt_ns(self.scenario.dt_s);
        let n = self.acc_ticks();
        let t0 = monotonic_ns() + period;
        let release = |k: u64| t0 + (k - 1) * period;
        let lead = self.wake_lead_ns;
        let mut prev = 0u64;
        let mut k = 1u64;
        while k < n {
            let r = release(k);
            let asked = r.saturating_sub(lead);
            sleep_until_ns(asked);
            let slept = monotonic_ns();
            // The timer's own overshoot (what `puma-bench timer` measures for a bare timer).
            self.acc.woke(slept.saturating_sub(asked));
            self.progress();
            let late = slept >= r + period;
            if !late {
                // The release's bookkeeping runs in the lead, before the spin, so none of it
                // delays the tick: the samples so far, the plant's decisions plus the states
                // overdue, and the schedule's actions due at this tick.
                self.ports
                    .drain(&mut self.acc, &mut self.latest, self.log)?;
                let misses = self.acc.miss_streak(prev);
                if let Some(o) = self.check(k, misses) {
                    return Ok(Some(o));
                }
                self.scheduled(k);
            }
            // The reference of tick k, in the lead too: after the previous release the loop
            // only sleeps, so plant and controller have the control core to themselves.
            let mut tick = (self.make)(k, TickMode::Run)?;
            let mut woke = monotonic_ns();
            while woke < r {
                core::hint::spin_loop();
                woke = monotonic_ns();
            }
            // What the bounded spin leaves: actual minus scheduled release.
            self.acc.release_error.record_ns(woke.saturating_sub(r));
            if late || woke >= r + period {
                // More than a period late: no catch-up burst, go to the first future release.
                let next = ((woke - t0) / period + 2).min(n);
                self.acc.skip(k, next - k);
                self.log.send(LogRecord::Skipped {
                    first: k,
                    count: next - k,
                });
                k = next;
                continue;
            }
            tick.t_release_ns = r;
            let sent = self.ports.publish(&tick, false)?;
            let wake = Woke {
                overshoot_ns: slept.saturating_sub(asked),
                released_ns: woke,
            };
            self.acc.released(&sent, r, true, Some(wake));
            prev = k;
            k += 1;
        }
        // The last voltage gets its full period too: the shutdown tick carries this release,
        // so the plant applies the same deadline rule to it.
        self.final_release_ns = release(n);
        sleep_until_ns(release(n));
        self.ports
            .drain(&mut self.acc, &mut self.latest, self.log)?;
        Ok(None)
    }

    fn lockstep(&mut self) -> Result<Option<Outcome>, StackError> {
        let n = self.acc_ticks();
        let watchdog = Duration::from_millis(100);
        for k in 1..n {
            // Every tick, not only when the chain falls silent: a lock-step run that never
            // waits twice must stop on SIGINT/SIGTERM too.
            if let Some(signal) = self.stop.signal() {
                return Ok(Some(Outcome::Interrupted { tick: k, signal }));
            }
            self.scheduled(k);
            let tick = (self.make)(k, TickMode::Run)?;
            let sent = self.ports.publish(&tick, false)?;
            self.acc.released(&sent, 0, true, None);
            self.progress();
            let mut silent = 0u32;
            loop {
                let woke = self.ports.listener.timed_wait(watchdog).map_err(ipc)?;
                self.ports
                    .drain(&mut self.acc, &mut self.latest, self.log)?;
                if self.acc.has_answer(k) && self.acc.has_state(k) {
                    break;
                }
                if woke == 0 {
                    silent += 1;
                    // A lock-step chain that fell silent is woken again: seen stuck (about 1 in
                    // 2 runs of 600 s with plant and controller at SCHED_OTHER on one core)
                    // although the tick was out; a spare wake-up only makes a process drain
                    // its inputs, so the run stays bit for bit the same.
                    let _ = self.ports.wake_plant.notify();
                    let _ = self.ports.wake_controller.notify();
                    if let Some(o) = self.check(k, silent) {
                        return Ok(Some(o));
                    }
                }
                if let Some(signal) = self.stop.signal() {
                    return Ok(Some(Outcome::Interrupted { tick: k, signal }));
                }
            }
        }
        Ok(None)
    }

    fn acc_ticks(&self) -> u64 {
        self.scenario.ticks()
    }

    /// End the run: a safe stop first if asked, then the shutdown tick; wait for the final state
    /// (the accounting of the last voltage) and the children.
    ///
    /// A safe stop asks the plant for V = 0 and its brakes and says in its `/log` line what the
    /// plant confirmed: a dead plant applies nothing and brakes nothing, and a living one
    /// counts as braked only once a state of its own says so (`STATE_FLAG_BRAKED`), the
    /// outcome's `plant` too.
    fn shutdown(&mut self, outcome: &mut Option<Outcome>) -> Result<(), StackError> {
        let n = self.acc_ticks();
        // After every tick released so far (whether or not its state came back).
        let next = self
            .acc
            .last_released()
            .max(self.latest.map(|s| s.seq))
            .map_or(1, |s| s + 1);
        let braked = |l: &Option<State>| l.is_some_and(|s| s.flags & STATE_FLAG_BRAKED != 0);
        let plant_dead = matches!(
            outcome,
            Some(Outcome::SafeStop {
                plant: PlantAtStop::Dead,
                ..
            })
        );
        match outcome {
            Some(Outcome::SafeStop { .. }) => {
                // The controller stops commanding; a living plant sets V = 0 and brakes.
                let t = (self.make)(next, TickMode::SafeStop)?;
                let sent = self.ports.publish(&t, true)?;
                self.acc.released(&sent, 0, false, None);
                // Wait (briefly; a stalled plant: until it wakes) for the plant to confirm.
                let until = Instant::now() + self.brake_wait;
                while !plant_dead && Instant::now() < until {
                    std::thread::sleep(Duration::from_millis(1));
                    self.ports
                        .drain(&mut self.acc, &mut self.latest, self.log)?;
                    if braked(&self.latest) {
                        break;
                    }
                }
            }
            Some(Outcome::Interrupted { tick, signal }) => self.log.send(LogRecord::Message {
                tick: *tick,
                level: Level::Warning,
                text: format!(
                    "interrupted by signal {signal}: stopping plant and controller in order"
                ),
                flush: true,
            }),
            _ => {}
        }
        let final_seq = match outcome {
            None => n,
            Some(Outcome::SafeStop { .. }) => next + 1,
            Some(_) => next,
        };
        let mut t = (self.make)(final_seq, TickMode::Shutdown)?;
        if outcome.is_none() {
            t.t_release_ns = self.final_release_ns;
        }
        let sent = self.ports.publish(&t, true)?;
        // The final state accounts for the last voltage; the shutdown tick itself is not one
        // of the run's ticks.
        self.acc.released(&sent, 0, false, None);
        // A dead plant sends no final state.
        let until = Instant::now() + Duration::from_millis(if plant_dead { 0 } else { 500 });
        while Instant::now() < until {
            self.ports
                .drain(&mut self.acc, &mut self.latest, self.log)?;
            if self.acc.last_state_seq() == Some(final_seq) {
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        if let Some(Outcome::SafeStop {
            tick,
            reason,
            plant,
        }) = outcome
        {
            // Gone without answering the shutdown tick (a plant that answered it exits in order).
            let plant_exited = self.acc.last_state_seq() != Some(final_seq)
                && self
                    .children
                    .iter_mut()
                    .any(|c| c.role() == Role::Plant && c.poll().is_some());
            *plant = if braked(&self.latest) {
                // Its own state says so (possibly the final one, after a stall).
                PlantAtStop::Braked
            } else if plant_dead || plant_exited {
                PlantAtStop::Dead
            } else {
                PlantAtStop::Unconfirmed
            };
            self.log.send(LogRecord::Message {
                tick: *tick,
                level: Level::Error,
                text: format!("safe stop: {reason}; {}", plant.consequence()),
                flush: true,
            });
        }
        for c in self.children.iter_mut() {
            let status = c.finish(Duration::from_millis(500));
            self.log.send(LogRecord::Message {
                tick: final_seq,
                level: Level::Info,
                text: format!(
                    "{} (pid {}) {}{}",
                    c.label(),
                    c.pid(),
                    describe(&status),
                    c.stderr_note()
                ),
                flush: false,
            });
        }
        self.ports
            .drain(&mut self.acc, &mut self.latest, self.log)?;
        // The ticks no state ever decided (a dead or stalled plant), said in `/log` as any miss.
        if let Some(m) = self.acc.finish(monotonic_ns()) {
            log_misses(self.log, &m);
        }
        Ok(())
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
