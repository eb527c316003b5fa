//! The full three-process stack in real time (`loop`), next to the bare timer of the same run,
//! and the throughput of the in-process runner and the lock-step stack (`sim`).

use crate::timer::{self, TimerOptions, TimerReport};
use puma_record::outcome::Outcome;
use puma_runtime::keep_awake::{KeepAwakeReport, Spinners};
use puma_runtime::rt::{RtOverrides, RtPlan};
use puma_scenario::{ControllerChoice, Handoff, KeepAwake, Scenario};
use puma_stack::accounting::{Percentiles, PollSummary, TimingSummary};
use puma_stack::processes::{self as stack, ProcessMode, StackConfig, StopFlag};
use puma_stack::{inprocess, scenarios};
use serde::Serialize;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Options shared by `loop` and `sim`.
#[derive(Debug, Clone)]
pub struct StackOptions {
    /// Scenario (file or built-in name).
    pub scenario: String,
    /// Length, s of simulated time.
    pub seconds: f64,
    /// RT knobs on/off (None: the scenario's).
    pub rt: Option<bool>,
    /// The supervisor's early wake (None: the scenario's).
    pub wake_lead_us: Option<u64>,
    /// Tick rate, Hz (None: the scenario's `dt_s`); the plant's step follows.
    pub rate_hz: Option<f64>,
    /// Hand-off mode (None: the scenario's `realtime.handoff`).
    pub handoff: Option<Handoff>,
    /// Keep-awake (None: the scenario's `realtime.keep_awake`).
    pub keep_awake: Option<KeepAwake>,
}

/// The stack's part of `loop`.
#[derive(Debug, Clone, Serialize)]
pub struct StackReport {
    /// Overshoot of the supervisor's timer sleep before each release (before any spin): the
    /// quantity the bare timer's `wake_latency_us` measures.
    pub wake_latency_us: Percentiles,
    /// Timer sleeps that overshot by more than 100 µs.
    pub over_100us: u64,
    /// Timer sleeps that overshot by more than 1 ms.
    pub over_1ms: u64,
    /// Actual minus scheduled release, after the bounded spin.
    pub release_error_us: Percentiles,
    /// The loop hop by hop: release -> plant, plant step, state -> controller, controller step,
    /// voltage -> plant.
    pub hops_us: puma_stack::accounting::HopsSummary,
    /// Released ticks without a sample of each hop (an end never came).
    pub hops_lost: puma_record::timing::HopsLost,
    /// Release -> state published.
    pub state_latency_us: Percentiles,
    /// Release -> voltage received at the plant.
    pub loop_latency_us: Percentiles,
    /// Deadline misses.
    pub deadline_misses: u64,
    /// Skipped ticks.
    pub skipped_ticks: u64,
    /// Ticks scheduled.
    pub ticks: u64,
    /// How the run ended.
    pub outcome: String,
    /// The supervisor's early wake, µs.
    pub wake_lead_us: u64,
    /// CPU time spent polling, µs per tick, per process (`timed-poll`).
    pub poll_us_per_tick: PollSummary,
    /// Everything the supervisor measured.
    pub timing: TimingSummary,
}

/// `loop` in the JSON.
#[derive(Debug, Clone, Serialize)]
pub struct LoopReport {
    /// Tick rate, Hz.
    pub rate_hz: f64,
    /// How the processes hand samples over (`event`, `timed-poll`).
    pub handoff: &'static str,
    /// The bare timer, same run.
    pub timer: TimerReport,
    /// The stack.
    pub stack: StackReport,
    /// The loop's floor, p50, µs: the measured compute of plant and controller (p50) plus three
    /// hand-offs of the mode's path (p50 one way, measured at the loop's cadence in this run).
    pub floor_us: f64,
    /// How the floor was made up.
    pub floor: Floor,
    /// Loop latency p50 / floor.
    pub loop_to_floor: f64,
    /// Stack wake p99 / bare timer wake p99, both timer-sleep overshoots of the same run.
    pub wake_p99_ratio: f64,
    /// Whether the stack kept its control cores out of halt (and the bare timer its core: a
    /// spinner on the timer's core while it ran, when the stack had one).
    pub keep_awake: KeepAwakeReport,
}

fn prepare(opts: &StackOptions) -> anyhow::Result<(Scenario, PathBuf)> {
    let mut scenario =
        scenarios::resolve(Some(&opts.scenario))?.with_duration(opts.seconds, "--seconds")?;
    if let Some(hz) = opts.rate_hz {
        if !(hz.is_finite() && (1.0..=4000.0).contains(&hz)) {
            anyhow::bail!("--rate-hz {hz}: accepted 1 to 4000 (the period is 1 / rate)");
        }
        let dt = toml::Value::Float(1.0 / hz);
        scenario = scenario.with_overrides(&[("dt_s".into(), dt)], "--rate-hz")?;
    }
    let dir = std::env::temp_dir().join(format!("puma-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let file = dir.join("scenario.toml");
    std::fs::write(&file, &scenario.source)?;
    Ok((scenario, file))
}

fn config(
    scenario: &Scenario,
    file: PathBuf,
    mode: ProcessMode,
    opts: &StackOptions,
) -> anyhow::Result<StackConfig> {
    let mut overrides = opts.rt.map(RtOverrides::all).unwrap_or_default();
    overrides.handoff = opts.handoff;
    overrides.keep_awake = opts.keep_awake.or(overrides.keep_awake);
    let lead = opts.wake_lead_us.unwrap_or(if opts.rt == Some(false) {
        0
    } else {
        scenario.realtime.wake_lead_us
    });
    Ok(StackConfig {
        mode,
        controller: ControllerChoice::Ansmc,
        rt: RtPlan::from_scenario(scenario, &overrides),
        scenario_file: file,
        attach: None,
        connect_timeout: Duration::from_secs(20),
        verbose: false,
        wake_lead_us: lead,
        bin_dir: None,
        run_id: None,
        progress: None,
        external: None,
        remote: None,
        remote_external: false,
    })
}

fn outcome_name(o: &Outcome) -> String {
    match o {
        Outcome::Completed => "completed".into(),
        Outcome::SafeStop { reason, .. } => format!("safe stop: {reason}"),
        Outcome::Interrupted { signal, .. } => format!("interrupted by signal {signal}"),
    }
}

/// The bare timer, then the stack, for `seconds` each.
pub fn run_loop(
    opts: &StackOptions,
    progress: &(dyn Fn(f64) + Sync),
) -> anyhow::Result<LoopReport> {
    let (scenario, file) = prepare(opts)?;
    let cfg = config(&scenario, file, ProcessMode::Realtime, opts)?;
    if cfg.rt.handoff == Handoff::TimedPoll {
        scenario.validate_poll()?;
    }
    let timer = bare_timer(&cfg, &scenario, opts.seconds, progress);
    let stop = StopFlag::install()?;
    let done = std::sync::atomic::AtomicBool::new(false);
    let start = Instant::now();
    let run = std::thread::scope(|s| {
        s.spawn(|| {
            while !done.load(std::sync::atomic::Ordering::Relaxed) {
                progress(0.5 + 0.5 * (start.elapsed().as_secs_f64() / opts.seconds).min(1.0));
                std::thread::sleep(Duration::from_millis(200));
            }
        });
        // On its own thread, so the supervisor's RT knobs do not stay on the caller's.
        let r = s
            .spawn(|| {
                stack::run(
                    &scenario,
                    &cfg,
                    &stop,
                    &puma_recording::mcap_log::LogSender::disabled(),
                    &puma_record::schedule::Schedule::build(&scenario, &[]),
                    crate::run_tally(
                        &scenario,
                        &cfg,
                        &puma_record::schedule::Schedule::build(&scenario, &[]),
                    ),
                )
            })
            .join()
            .expect("the stack thread");
        done.store(true, std::sync::atomic::Ordering::Relaxed);
        r
    })?;
    let timing = TimingSummary::of(
        &run.accountant,
        run.ticks_scheduled,
        run.loop_wall_s,
        &run.rt,
    );
    let stack = StackReport {
        wake_latency_us: timing.wake_latency_us,
        over_100us: timing.wake_over_100us,
        over_1ms: timing.wake_over_1ms,
        release_error_us: timing.release_error_us,
        hops_us: timing.hops_us.clone(),
        hops_lost: timing.hops_lost,
        state_latency_us: timing.state_latency_us,
        loop_latency_us: timing.loop_latency_us,
        deadline_misses: timing.deadline_misses,
        skipped_ticks: timing.skipped_ticks,
        ticks: run.ticks_scheduled,
        outcome: outcome_name(&run.outcome),
        wake_lead_us: cfg.wake_lead_us,
        poll_us_per_tick: timing.poll_us_per_tick,
        timing,
    };
    let floor = measure_floor(&cfg, &scenario, &stack, run.keep_awake.on)?;
    let ratio = if timer.wake_latency_us.p99 > 0.0 {
        stack.wake_latency_us.p99 / timer.wake_latency_us.p99
    } else {
        0.0
    };
    let floor_us =
        floor.plant_compute_us + floor.controller_compute_us + 3.0 * floor.handoff_one_way_us.p50;
    Ok(LoopReport {
        rate_hz: 1.0 / scenario.dt_s,
        handoff: cfg.rt.handoff.name(),
        timer,
        loop_to_floor: if floor_us > 0.0 {
            stack.loop_latency_us.p50 / floor_us
        } else {
            0.0
        },
        stack,
        floor_us,
        floor,
        wake_p99_ratio: ratio,
        keep_awake: run.keep_awake,
    })
}

/// The loop in each of `handoffs` with keep-awake off and on, alternated (off, on, off, on …
/// `rounds` times per mode), every row with its own bare timer: what keeping the control cores
/// out of halt changes, measured in one invocation.
pub fn run_keep_awake_pairs(
    opts: &StackOptions,
    handoffs: &[Handoff],
    rounds: usize,
    progress: &(dyn Fn(f64) + Sync),
) -> anyhow::Result<Vec<LoopReport>> {
    let plan: Vec<(Handoff, KeepAwake)> = handoffs
        .iter()
        .flat_map(|&h| (0..rounds).flat_map(move |_| [(h, KeepAwake::Off), (h, KeepAwake::On)]))
        .collect();
    let n = plan.len() as f64;
    let mut rows = Vec::with_capacity(plan.len());
    for (i, &(h, k)) in plan.iter().enumerate() {
        let row = run_loop(
            &StackOptions {
                handoff: Some(h),
                keep_awake: Some(k),
                ..opts.clone()
            },
            &|f| progress((i as f64 + f) / n),
        )?;
        rows.push(row);
    }
    Ok(rows)
}

/// The bare timer of a loop row: exactly the supervisor's knobs, and its core kept awake as the
/// stack's will be.
fn bare_timer(
    cfg: &StackConfig,
    scenario: &Scenario,
    seconds: f64,
    progress: &(dyn Fn(f64) + Sync),
) -> TimerReport {
    let awake =
        puma_runtime::keep_awake::decide(&cfg.rt, &puma_runtime::keep_awake::IdleFacts::probe());
    let core: Vec<usize> = cfg
        .rt
        .supervisor
        .core
        .filter(|c| awake.cpus.contains(c))
        .into_iter()
        .collect();
    let (spinners, _) = Spinners::start(&core);
    let timer = timer::run(
        &TimerOptions {
            seconds,
            period_ns: (scenario.dt_s * 1e9).round() as u64,
            rt: cfg.rt.supervisor,
        },
        &|f| progress(0.5 * f),
    );
    spinners.stop();
    timer
}

/// The parts of a loop's floor.
#[derive(Debug, Clone, Serialize)]
pub struct Floor {
    /// The plant's step, p50 of the stack run, µs.
    pub plant_compute_us: f64,
    /// The control law, p50 of the stack run, µs.
    pub controller_compute_us: f64,
    /// The hand-off path measured: transport and placement of `puma-bench ipc`.
    pub handoff_path: String,
    /// Its one-way latency at the loop's cadence (one message per period), µs.
    pub handoff_one_way_us: Percentiles,
}

/// Round trips of the floor's hand-off measurement.
const FLOOR_ROUND_TRIPS: usize = 2_000;

/// The hand-off of `cfg`'s mode, measured at the loop's period with `puma-bench ipc`'s code:
/// the event modes wake a process on the same core (their layout), `timed-poll` polls across
/// cores.
fn measure_floor(
    cfg: &StackConfig,
    scenario: &Scenario,
    stack: &StackReport,
    keep_awake: bool,
) -> anyhow::Result<Floor> {
    use crate::ipc::{self, IpcOptions, Placement, Transport};
    let (transport, placement) = match cfg.rt.handoff {
        Handoff::TimedPoll => (Transport::Iceoryx2BusyPoll, Placement::CrossCore),
        Handoff::Event => (Transport::Iceoryx2Event, Placement::SameCore),
        Handoff::EventSemaphore => (Transport::Iceoryx2EventSemaphore, Placement::SameCore),
    };
    let period_us = ((scenario.dt_s * 1e6).round() as u64).max(1);
    let entries = ipc::run(
        &IpcOptions {
            iterations: FLOOR_ROUND_TRIPS,
            warmup: FLOOR_ROUND_TRIPS / 10,
            rt: cfg.rt.supervisor.fifo_priority.is_some(),
            transports: vec![transport],
            placements: vec![placement],
            period_us: Some(period_us),
            // The hop as the run had it: its core kept awake if the run's was.
            keep_awake: vec![keep_awake],
        },
        &mut |_, _| {},
    )?;
    let e = entries
        .into_iter()
        .next()
        .ok_or_else(|| anyhow::anyhow!("the floor's hand-off measurement gave nothing"))?;
    Ok(Floor {
        plant_compute_us: stack.timing.plant_compute_us.p50,
        controller_compute_us: stack.timing.controller_compute_us.p50,
        handoff_path: format!("{} {} 1 per {period_us} us", e.transport, e.placement),
        handoff_one_way_us: e.one_way_us,
    })
}

/// Throughput of one way of running.
#[derive(Debug, Clone, Serialize)]
pub struct Throughput {
    /// Ticks per second of wall time.
    pub ticks_per_s: f64,
    /// Simulated time per wall time.
    pub x_real_time: f64,
    /// Wall time of the run, s.
    pub wall_s: f64,
}

/// `sim` in the JSON.
#[derive(Debug, Clone, Serialize)]
pub struct SimReport {
    /// Scenario.
    pub scenario: String,
    /// Ticks per run.
    pub ticks: u64,
    /// `ticks_per_s` etc. keyed by `inprocess` and `lockstep`.
    pub ticks_per_s: std::collections::BTreeMap<&'static str, f64>,
    /// Details.
    pub runs: std::collections::BTreeMap<&'static str, Throughput>,
    /// The RT knobs the lock-step processes got.
    pub rt: puma_stack::accounting::RtSummary,
}

/// In-process and lock-step throughput on a scenario (the in-process wall time of `repeats`
/// runs: their median from three on, [`crate::rounds::middle`]).
pub fn run_sim(
    opts: &StackOptions,
    repeats: usize,
    progress: &(dyn Fn(f64) + Sync),
) -> anyhow::Result<SimReport> {
    let (scenario, file) = prepare(opts)?;
    let ticks = scenario.ticks();
    let mut walls: Vec<f64> = (0..repeats.max(1))
        .map(|i| {
            let t = Instant::now();
            let r = inprocess::run(&scenario, ControllerChoice::Ansmc);
            progress(0.5 * (i + 1) as f64 / repeats.max(1) as f64);
            r.map(|_| t.elapsed().as_secs_f64())
        })
        .collect::<Result<_, _>>()?;
    let inproc = crate::rounds::middle(std::mem::take(&mut walls));
    let cfg = config(&scenario, file, ProcessMode::Lockstep, opts)?;
    // On its own thread: the supervisor's RT knobs (priority, pinning) stay there, they must not
    // leak into the benchmarks that follow.
    let run = std::thread::scope(|s| {
        s.spawn(|| {
            stack::run(
                &scenario,
                &cfg,
                &StopFlag::default(),
                &puma_recording::mcap_log::LogSender::disabled(),
                &puma_record::schedule::Schedule::build(&scenario, &[]),
                crate::run_tally(
                    &scenario,
                    &cfg,
                    &puma_record::schedule::Schedule::build(&scenario, &[]),
                ),
            )
        })
        .join()
        .expect("the stack thread")
    })?;
    progress(1.0);
    let lock = run.loop_wall_s;
    let sim_s = ticks as f64 * scenario.dt_s;
    let entry = |wall: f64| Throughput {
        ticks_per_s: ticks as f64 / wall,
        x_real_time: sim_s / wall,
        wall_s: wall,
    };
    let mut runs = std::collections::BTreeMap::new();
    runs.insert("inprocess", entry(inproc));
    runs.insert("lockstep", entry(lock));
    Ok(SimReport {
        scenario: scenario.name.clone(),
        ticks,
        ticks_per_s: runs.iter().map(|(k, v)| (*k, v.ticks_per_s)).collect(),
        runs,
        rt: puma_stack::accounting::RtSummary::of(&run.rt),
    })
}
