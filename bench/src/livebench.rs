//! `puma-bench live`: the loop latency of the realtime stack with a live viewer connected vs
//! without, in the same invocation.
//!
//! Three conditions, run one after the other and alternated over `rounds` (so a slow phase of
//! the host hits all of them alike), each a realtime run of the three processes recording a
//! real `run.mcap` through the supervisor's writer thread (a temporary file, deleted):
//!
//! - `no-live`: no `--live` (nothing of the server exists);
//! - `live-idle`: `--live` serving, no client connected;
//! - `live-client`: `--live` with a client of the protocol (`puma_recording::live::client`)
//!   subscribed to every topic, every tick (the heaviest stream a viewer can ask for).
//!
//! Per condition: the median over the rounds (the mean under three) of each run's loop-latency p50, p99 and p99.9, and the largest max of all
//! (release -> voltage at the plant, as `summary.json` reports it), deadline misses, and for the
//! client the messages it received and the server's counts (sent, dropped).

use crate::rounds::{largest, middle};
use puma_recording::live::client::Received;
use puma_recording::live::{self, LiveServer, LiveSummary};
use puma_recording::mcap_log::{LogInfo, Logger};
use puma_runtime::placement;
use puma_runtime::rt::{RtOverrides, RtPlan};
use puma_scenario::{ControllerChoice, Scenario};
use puma_stack::accounting::{Percentiles, TimingSummary};
use puma_stack::processes::{self as stack, ProcessMode, StackConfig, StopFlag};
use puma_stack::scenarios;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// What to run.
#[derive(Debug, Clone)]
pub struct LiveBenchOptions {
    /// Scenario (file or built-in name).
    pub scenario: String,
    /// Length of each run, s.
    pub seconds: f64,
    /// Rounds (each runs the three conditions).
    pub rounds: usize,
    /// RT knobs on/off (None: the scenario's).
    pub rt: Option<bool>,
}

/// One run.
#[derive(Debug, Clone, Serialize)]
pub struct LiveRun {
    /// `no-live`, `live-idle` or `live-client`.
    pub condition: &'static str,
    /// Round.
    pub round: usize,
    /// Release -> voltage at the plant, µs.
    pub loop_latency_us: Percentiles,
    /// Deadline misses.
    pub deadline_misses: u64,
    /// Ticks scheduled.
    pub ticks: u64,
    /// Messages the client received (`live-client`).
    pub client_messages: Option<u64>,
    /// The server's counts (`live-*`).
    pub live: Option<LiveSummary>,
}

/// One condition over the rounds.
#[derive(Debug, Clone, Serialize)]
pub struct LiveCondition {
    /// Its name.
    pub condition: &'static str,
    /// Median over the rounds of each run's p50, µs.
    pub p50_us: f64,
    /// ... p99.
    pub p99_us: f64,
    /// ... p99.9.
    pub p999_us: f64,
    /// ... max.
    pub max_us: f64,
    /// Deadline misses, all rounds.
    pub deadline_misses: u64,
    /// Ticks, all rounds.
    pub ticks: u64,
}

/// `live` in the JSON.
#[derive(Debug, Clone, Serialize)]
pub struct LiveBenchReport {
    /// Scenario.
    pub scenario: String,
    /// Length of each run, s.
    pub seconds: f64,
    /// Rounds.
    pub rounds: usize,
    /// Per condition.
    pub conditions: Vec<LiveCondition>,
    /// `live-client` p50 / `no-live` p50.
    pub p50_ratio_client_vs_no_live: f64,
    /// `live-client` p99 / `no-live` p99.
    pub p99_ratio_client_vs_no_live: f64,
    /// `live-client` p50 / `live-idle` p50.
    pub p50_ratio_client_vs_idle: f64,
    /// Every run.
    pub runs: Vec<LiveRun>,
}

fn prepare(opts: &LiveBenchOptions) -> anyhow::Result<(Scenario, PathBuf, PathBuf)> {
    temp_scenario(&opts.scenario, opts.seconds, "live")
}

/// Scenario `name` (file or built-in) cut to `seconds`, written to a fresh temporary folder
/// `puma-bench-<tag>-<pid>/scenario.toml` for the children: (scenario, file, folder).
pub fn temp_scenario(
    name: &str,
    seconds: f64,
    tag: &str,
) -> anyhow::Result<(Scenario, PathBuf, PathBuf)> {
    let scenario = scenarios::resolve(Some(name))?.with_duration(seconds, "--seconds")?;
    let dir = std::env::temp_dir().join(format!("puma-bench-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let file = dir.join("scenario.toml");
    std::fs::write(&file, &scenario.source)?;
    Ok((scenario, file, dir))
}

/// The stack of one run: realtime, ANSMC, the scenario's RT plan with `opts`'s overrides.
fn stack_config(scenario: &Scenario, file: &Path, opts: &LiveBenchOptions) -> StackConfig {
    let overrides = opts.rt.map(RtOverrides::all).unwrap_or_default();
    StackConfig {
        mode: ProcessMode::Realtime,
        controller: ControllerChoice::Ansmc,
        rt: RtPlan::from_scenario(scenario, &overrides),
        scenario_file: file.to_path_buf(),
        attach: None,
        connect_timeout: Duration::from_secs(20),
        verbose: false,
        wake_lead_us: if opts.rt == Some(false) {
            0
        } else {
            scenario.realtime.wake_lead_us
        },
        bin_dir: None,
        run_id: None,
        progress: None,
        external: None,
        remote: None,
        remote_external: false,
    }
}

/// The recording's metadata, and the writer's [`LogInfo`] with it.
fn log_info(scenario: &Scenario) -> (BTreeMap<String, String>, LogInfo) {
    let mut metadata = BTreeMap::new();
    metadata.insert("scenario".to_string(), scenario.name.clone());
    metadata.insert("controller".to_string(), "ansmc".to_string());
    metadata.insert("mode".to_string(), "realtime".to_string());
    let info = LogInfo {
        metadata: metadata.clone(),
        dt_s: scenario.dt_s,
        controller: ControllerChoice::Ansmc.kind(),
        wall_offset_ns: puma_recording::mcap_log::wall_offset_ns(),
    };
    (metadata, info)
}

/// The live server of `condition`, bound to a free local port (none for `no-live`).
fn live_server(condition: &str) -> anyhow::Result<Option<LiveServer>> {
    if condition == "no-live" {
        return Ok(None);
    }
    let o = live::options(Some("127.0.0.1:0"), None, "realtime")
        .map_err(|e| anyhow::anyhow!(e.0))?
        .expect("--live given");
    Ok(Some(
        LiveServer::bind(&o).map_err(|e| anyhow::anyhow!(e.0))?,
    ))
}

/// The client of `live-client`: subscribed to every topic of `server`, on a thread of its own
/// until `stop` (none for the other conditions).
fn spawn_client(
    condition: &str,
    server: Option<&LiveServer>,
    stop: &Arc<AtomicBool>,
) -> Option<JoinHandle<anyhow::Result<Received>>> {
    if condition == "live-client" {
        let url = server.expect("a server").url();
        let stop = stop.clone();
        Some(std::thread::spawn(move || {
            live::client::drain(&url, &[], Duration::from_secs(10), &stop)
        }))
    } else {
        None
    }
}

/// The messages the client received (none without a client).
fn join_client(
    client: Option<JoinHandle<anyhow::Result<Received>>>,
) -> anyhow::Result<Option<u64>> {
    Ok(match client {
        Some(c) => Some(
            c.join()
                .map_err(|_| anyhow::anyhow!("the client thread panicked"))??
                .messages,
        ),
        None => None,
    })
}

/// One realtime run of `condition` in `round`, recording into `dir`.
fn one(
    scenario: &Scenario,
    file: &std::path::Path,
    dir: &std::path::Path,
    opts: &LiveBenchOptions,
    condition: &'static str,
    round: usize,
    stop: &StopFlag,
) -> anyhow::Result<LiveRun> {
    let cfg = stack_config(scenario, file, opts);
    let mcap = dir.join(format!("{condition}-{round}.mcap"));
    let (metadata, info) = log_info(scenario);
    let mut server = live_server(condition)?;
    // The side threads off the loop's cores, as the supervisor places them.
    let side = placement::side_cores(&cfg.rt, &placement::available_cores());
    let _placed = placement::SidePlacement::enter(side.as_deref());
    let tap = server.as_mut().map(|s| {
        s.start(
            &metadata,
            &format!("bench-{condition}-{round}"),
            side.as_deref(),
        )
    });
    let stop_client = Arc::new(AtomicBool::new(false));
    let client = spawn_client(condition, server.as_ref(), &stop_client);
    // The writer thread first: it must not inherit the supervisor's RT policy.
    let logger = Logger::spawn_live(&mcap, info, false, tap)?;
    let log = logger.sender();
    let schedule = puma_record::schedule::Schedule::build(scenario, &[]);
    // On its own thread, so the supervisor's RT knobs do not stay on the caller's.
    let run = std::thread::scope(|s| {
        s.spawn(|| {
            stack::run(
                scenario,
                &cfg,
                stop,
                &log,
                &schedule,
                crate::run_tally(scenario, &cfg, &schedule),
            )
        })
        .join()
        .expect("the stack thread")
    })?;
    drop(log);
    logger.finish()?;
    let live = server.map(|s| s.finish());
    stop_client.store(true, Ordering::Relaxed);
    let client_messages = join_client(client)?;
    let _ = std::fs::remove_file(&mcap);
    let timing = TimingSummary::of(
        &run.accountant,
        run.ticks_scheduled,
        run.loop_wall_s,
        &run.rt,
    );
    Ok(LiveRun {
        condition,
        round,
        loop_latency_us: timing.loop_latency_us,
        deadline_misses: timing.deadline_misses,
        ticks: run.ticks_scheduled,
        client_messages,
        live,
    })
}

/// Run the three conditions `rounds` times, alternating their order.
pub fn run(
    opts: &LiveBenchOptions,
    progress: &(dyn Fn(f64) + Sync),
) -> anyhow::Result<LiveBenchReport> {
    let (scenario, file, dir) = prepare(opts)?;
    let stop = StopFlag::install()?;
    let names: [&'static str; 3] = ["no-live", "live-idle", "live-client"];
    let mut runs = Vec::new();
    let total = (opts.rounds * names.len()).max(1);
    for round in 0..opts.rounds {
        let mut order = names;
        if round % 2 == 1 {
            order.reverse();
        }
        for c in order {
            progress(runs.len() as f64 / total as f64);
            runs.push(one(&scenario, &file, &dir, opts, c, round, &stop)?);
        }
    }
    progress(1.0);
    let _ = std::fs::remove_dir_all(&dir);
    let conditions: Vec<LiveCondition> = names
        .iter()
        .map(|&c| {
            let rs: Vec<&LiveRun> = runs.iter().filter(|r| r.condition == c).collect();
            let m = |f: fn(&Percentiles) -> f64| {
                middle(rs.iter().map(|r| f(&r.loop_latency_us)).collect())
            };
            LiveCondition {
                condition: c,
                p50_us: m(|p| p.p50),
                p99_us: m(|p| p.p99),
                p999_us: m(|p| p.p999),
                max_us: largest(rs.iter().map(|r| r.loop_latency_us.max)),
                deadline_misses: rs.iter().map(|r| r.deadline_misses).sum(),
                ticks: rs.iter().map(|r| r.ticks).sum(),
            }
        })
        .collect();
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { 0.0 };
    Ok(LiveBenchReport {
        scenario: scenario.name.clone(),
        seconds: opts.seconds,
        rounds: opts.rounds,
        p50_ratio_client_vs_no_live: ratio(conditions[2].p50_us, conditions[0].p50_us),
        p99_ratio_client_vs_no_live: ratio(conditions[2].p99_us, conditions[0].p99_us),
        p50_ratio_client_vs_idle: ratio(conditions[2].p50_us, conditions[1].p50_us),
        conditions,
        runs,
    })
}

/// The printed table.
pub fn table(r: &LiveBenchReport) -> String {
    use std::fmt::Write;
    let mut s = format!(
        "loop latency (release -> voltage at the plant), realtime {}, {} s per run: {} (max: the largest of all)\n",
        r.scenario,
        r.seconds,
        crate::rounds::middle_words(r.rounds, "round")
    );
    let _ = writeln!(
        s,
        "{:<12} {:>9} {:>9} {:>9} {:>9} {:>8} {:>8}",
        "condition", "p50 us", "p99 us", "p99.9 us", "max us", "misses", "ticks"
    );
    for c in &r.conditions {
        let _ = writeln!(
            s,
            "{:<12} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>8} {:>8}",
            c.condition, c.p50_us, c.p99_us, c.p999_us, c.max_us, c.deadline_misses, c.ticks
        );
    }
    let _ = writeln!(
        s,
        "with a client vs without --live: p50 {:.2}x, p99 {:.2}x (vs --live without a client: p50 {:.2}x)",
        r.p50_ratio_client_vs_no_live, r.p99_ratio_client_vs_no_live, r.p50_ratio_client_vs_idle
    );
    for run in r.runs.iter().filter(|x| x.condition == "live-client") {
        if let (Some(m), Some(l)) = (run.client_messages, &run.live) {
            let _ = writeln!(
                s,
                "  round {}: the client received {} message(s); server: {} sent, {} dropped",
                run.round, m, l.messages_sent, l.messages_dropped
            );
        }
    }
    s
}
