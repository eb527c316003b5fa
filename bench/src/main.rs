//! `puma-bench`: latency, jitter and throughput of the stack next to baselines measured in the
//! same run. Each subcommand prints a table, or with `--json` one JSON object.

use anyhow::Result;
use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use puma_bench::stackbench::{self, StackOptions};
use puma_bench::{dynamics, record, timer};
use puma_runtime::rt::RtRequest;
use serde::Serialize;
use std::io::IsTerminal;
use std::process::ExitCode;

/// puma-rt benchmarks: every number next to a baseline of the same run.
#[derive(Debug, Parser)]
#[command(name = "puma-bench", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
    /// Print one JSON object instead of a table.
    #[arg(long, global = true)]
    json: bool,
    /// Real-time knobs (SCHED_FIFO, pinning, mlockall, timer slack, PM QoS) on or off.
    #[arg(long, value_enum, global = true, default_value_t = Rt::On)]
    rt: Rt,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Rt {
    On,
    Off,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// A bare 1 ms absolute-deadline loop (the cyclictest equivalent).
    Timer {
        /// Length, s.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
    },
    /// The three-process stack in real time, with the bare timer in the same invocation.
    Loop {
        /// Length of each part, s.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Scenario (file or built-in name).
        #[arg(long, default_value = "joint-uncertain")]
        scenario: String,
        /// The supervisor's early wake before each release, µs (default: the scenario's).
        #[arg(long)]
        wake_lead_us: Option<u64>,
        /// Tick rate, Hz, 1 to 4000 (default: the scenario's dt_s, 1000 Hz): the stack and the
        /// bare timer run at this period, the plant's step follows.
        #[arg(long)]
        rate_hz: Option<f64>,
        /// Hand-off mode: event, event-semaphore or timed-poll (default: the scenario's
        /// realtime.handoff).
        #[arg(long, value_parser = puma_runtime::child::parse_handoff)]
        handoff: Option<puma_scenario::Handoff>,
    },
    /// In-process and lock-step throughput on a scenario.
    Sim {
        /// Simulated length, s.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Scenario (file or built-in name).
        #[arg(long, default_value = "joint-uncertain")]
        scenario: String,
    },
    /// Per-call time of the model's functions (median over batches).
    Dynamics,
    /// One-way and round-trip latency between two processes: iceoryx2 busy-poll, iceoryx2 with
    /// event wake-ups (socket or POSIX-semaphore trigger), the stack's timed-poll, a Unix domain
    /// socket and a pipe, same-core and cross-core.
    Ipc {
        /// Round trips per transport and placement.
        #[arg(long, default_value_t = 20_000)]
        iterations: usize,
        /// Round trips discarded first.
        #[arg(long, default_value_t = 2_000)]
        warmup: usize,
        /// Also measure every path at the loop's cadence: one round trip per this many µs, the
        /// receiver idle in between (0: back to back only).
        #[arg(long, default_value_t = 1_000)]
        cadence_us: u64,
        /// Round trips per transport and placement at the cadence.
        #[arg(long, default_value_t = 2_000)]
        cadence_iterations: usize,
    },
    /// Throughput of the MCAP recorder: real records of an in-process run, with the per-tick
    /// records of a real-time run (Tick, Woke, State, Voltage), pushed as fast as possible
    /// through the supervisor's writer thread into a temporary file (lossless: the sender waits
    /// for queue space). The file is deleted afterwards.
    Record {
        /// Simulated length, s (1000 ticks per second at 1 kHz).
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Scenario (file or built-in name).
        #[arg(long, default_value = "joint-uncertain")]
        scenario: String,
        /// Run the writer as in a lock-step run (its `/timing` rows carry no clock fields).
        #[arg(long)]
        lockstep: bool,
    },
    /// Campaign throughput: runs/s of `puma-supervisor sweep` on one thread and on every core
    /// over the same rows, alternating, medians, and their ratio.
    Sweep {
        /// The campaign.
        #[arg(long, default_value = "campaigns/robustness.toml")]
        campaign: std::path::PathBuf,
        /// Rows run per measurement (the campaign's first).
        #[arg(long, default_value_t = 200)]
        runs: u64,
        /// Repeats of each measurement.
        #[arg(long, default_value_t = 3)]
        repeats: usize,
    },
    /// Loop latency of the realtime stack with a live Foxglove-protocol client connected vs
    /// without (`--live` off, on without a client, on with a client of every topic), alternated
    /// over rounds in one invocation.
    Live {
        /// Length of each run, s.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Rounds (each runs the three conditions).
        #[arg(long, default_value_t = 2)]
        rounds: usize,
        /// Scenario (file or built-in name).
        #[arg(long, default_value = "joint-uncertain")]
        scenario: String,
    },
    /// What a controller costs on the realtime tick: the built-in ANSMC and PD (Rust) and the
    /// same PD in Python (`--controller-cmd`, the `puma_rt` package), alternated over rounds
    /// in one invocation: compute, the controller's step, loop latency, misses.
    Controllers {
        /// Length of each run, s.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Rounds (each runs the three controllers).
        #[arg(long, default_value_t = 2)]
        rounds: usize,
        /// Scenario (file or built-in name).
        #[arg(long, default_value = "joint-uncertain")]
        scenario: String,
        /// The Python controller (run from the repository root; `python/` is put on
        /// PYTHONPATH, so the package need not be installed).
        #[arg(long, default_value = "python3 python/examples/pd.py")]
        python_cmd: String,
    },
    /// Everything above in one invocation (dynamics, sim, record, ipc, loop with its timer), as
    /// one table: the README's Performance table.
    All {
        /// Length of each part of `loop`, s.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Round trips per IPC transport and placement.
        #[arg(long, default_value_t = 20_000)]
        iterations: usize,
    },
}

/// The JSON envelope: the command, what it ran on, and its results.
#[derive(Serialize)]
struct Envelope<T: Serialize> {
    command: &'static str,
    machine: puma_runtime::system::Machine,
    git: &'static str,
    rt: &'static str,
    #[serde(flatten)]
    result: T,
}

fn progress_bar(expected_s: f64) -> Option<ProgressBar> {
    (std::io::stdout().is_terminal() && expected_s > 2.0).then(|| {
        let pb = ProgressBar::new(1000);
        pb.set_style(
            ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} {percent}% {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        pb
    })
}

fn emit<T: Serialize>(
    json: bool,
    command: &'static str,
    rt: Rt,
    result: T,
    table: impl FnOnce(&T) -> String,
) -> Result<()> {
    if json {
        let env = Envelope {
            command,
            machine: puma_runtime::system::machine(),
            git: puma_messages::GIT_REVISION,
            rt: if rt == Rt::On { "on" } else { "off" },
            result,
        };
        println!("{}", serde_json::to_string_pretty(&env)?);
    } else {
        print!("{}", table(&result));
    }
    Ok(())
}

fn timer_rt(rt: Rt) -> RtRequest {
    let on = rt == Rt::On;
    RtRequest {
        fifo_priority: on.then_some(80),
        core: on.then_some(1),
        mlockall: on,
        timer_slack: on,
        pm_qos: on,
    }
}

fn pct_row(name: &str, p: &puma_stack::accounting::Percentiles) -> String {
    format!(
        "{name:<28}{:>9.1}{:>9.1}{:>9.1}{:>9.1}{:>10.1}{:>9}\n",
        p.p50, p.p90, p.p99, p.p999, p.max, p.count
    )
}

fn pct_header() -> String {
    format!(
        "{:<28}{:>9}{:>9}{:>9}{:>9}{:>10}{:>9}\n",
        "latency (us)", "p50", "p90", "p99", "p99.9", "max", "count"
    )
}

/// The README's Performance table (markdown).
#[allow(clippy::too_many_arguments)]
fn performance_table(
    dynamics: &std::collections::BTreeMap<&'static str, f64>,
    sim: &stackbench::SimReport,
    rec: &record::RecordReport,
    ipc: &[puma_bench::ipc::IpcEntry],
    lp: &stackbench::LoopReport,
    loops: &[stackbench::LoopReport],
    machine: &puma_runtime::system::Machine,
    seconds: f64,
) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "machine: {} ({} cores, kernel {}, cpuidle {}), git {}\n",
        machine.cpu_model,
        machine.cores,
        machine.kernel,
        machine.cpuidle_driver,
        puma_messages::GIT_REVISION
    );
    let _ = writeln!(
        s,
        "| measurement | p50 | p99 | p99.9 | max | baseline in the same run | ratio |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    let t = &lp.timer.wake_latency_us;
    let row = |s: &mut String,
               name: &str,
               p: &puma_stack::accounting::Percentiles,
               base: &str,
               ratio: &str| {
        let _ = writeln!(
            s,
            "| {name} | {:.1} us | {:.1} us | {:.1} us | {:.1} us | {base} | {ratio} |",
            p.p50, p.p99, p.p999, p.max
        );
    };
    row(
        &mut s,
        &format!(
            "bare 1 ms timer: wake, sleep overshoot ({seconds} s; {} over 100 us, {} over 1 ms)",
            lp.timer.over_100us, lp.timer.over_1ms
        ),
        t,
        "-",
        "-",
    );
    let st = &lp.stack;
    row(
        &mut s,
        &format!(
            "stack: wake, sleep overshoot ({} over 100 us, {} over 1 ms)",
            st.over_100us, st.over_1ms
        ),
        &st.wake_latency_us,
        &format!("timer p99 {:.1} us", t.p99),
        &format!("{:.2}x", lp.wake_p99_ratio),
    );
    row(
        &mut s,
        &format!(
            "stack: release error (wakes {} us early, spins)",
            st.wake_lead_us
        ),
        &st.release_error_us,
        "",
        "",
    );
    row(
        &mut s,
        "stack: release -> state published",
        &st.state_latency_us,
        "",
        "",
    );
    row(
        &mut s,
        "stack: loop latency (release -> voltage at plant)",
        &st.loop_latency_us,
        &format!("timer p50 {:.1} us", t.p50),
        &format!("{:.1}x", st.loop_latency_us.p50 / t.p50.max(1e-9)),
    );
    let _ = writeln!(
        s,
        "| stack: deadline misses / skipped / ticks | {} / {} / {} | | | | timer over 1 ms: {} | |",
        st.deadline_misses, st.skipped_ticks, st.ticks, lp.timer.over_1ms
    );
    for e in ipc {
        let _ = writeln!(
            s,
            "| ipc {} {} {}: one way | {:.2} us | {:.2} us | {:.1} us | {:.1} us | round trip p50 {:.2} us | |",
            e.transport, e.placement, e.period_us.map_or("back to back".to_string(), |p| format!("1 per {p} us")), e.one_way_us.p50, e.one_way_us.p99, e.one_way_us.p999, e.one_way_us.max, e.round_trip_us.p50
        );
    }
    for (k, v) in &sim.runs {
        let _ = writeln!(
            s,
            "| {k}: {} ticks of {} | {:.0} ticks/s | | | | {:.1}x real time | |",
            sim.ticks, sim.scenario, v.ticks_per_s, v.x_real_time
        );
    }
    let _ = writeln!(
        s,
        "| recorder: MCAP writer throughput ({} records, {} ticks of {}, lossless) | {:.0} records/s | | | | {:.1}x real time at 1 kHz ({:.0} ticks/s) | |",
        rec.records, rec.ticks, rec.scenario, rec.records_per_s, rec.x_real_time_1khz, rec.ticks_per_s
    );
    for (k, v) in dynamics {
        let _ = writeln!(s, "| {k} (per call, median) | {v:.0} ns | | | | | |");
    }
    let _ = writeln!(
        s,
        "\nThe loop at each rate and hand-off mode ({seconds} s each, the bare timer of the same invocation beside it):\n"
    );
    let _ = writeln!(
        s,
        "| rate | hand-off | loop p50 | loop p99 | floor p50 | loop / floor | misses | bare-timer wake-ups later than a period | polling us/tick (plant, controller) | hops p50: release->plant, plant step, state->controller, controller step, voltage->plant (us) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    for l in loops {
        let h = &l.stack.hops_us;
        let _ = writeln!(
            s,
            "| {:.0} Hz | {} | {:.1} us | {:.1} us | {:.1} us | {:.2} | {} | {} | {:.1}, {:.1} | {:.1}, {:.1}, {:.1}, {:.1}, {:.1} |",
            l.rate_hz,
            l.handoff,
            l.stack.loop_latency_us.p50,
            l.stack.loop_latency_us.p99,
            l.floor_us,
            l.loop_to_floor,
            l.stack.deadline_misses,
            l.timer.over_period,
            l.stack.poll_us_per_tick.plant,
            l.stack.poll_us_per_tick.controller,
            h.release_to_plant.p50,
            h.plant_step.p50,
            h.state_to_controller.p50,
            h.controller_step.p50,
            h.voltage_to_plant.p50
        );
    }
    s
}

/// Every IPC transport in both placements, back to back.
fn every_ipc_path(iterations: usize, warmup: usize, rt: bool) -> puma_bench::ipc::IpcOptions {
    use puma_bench::ipc::{Placement, Transport};
    puma_bench::ipc::IpcOptions {
        iterations,
        warmup,
        rt,
        transports: Transport::ALL.to_vec(),
        placements: vec![Placement::SameCore, Placement::CrossCore],
        period_us: None,
    }
}

/// The hand-off modes `all` measures.
const ALL_HANDOFFS: [puma_scenario::Handoff; 3] = puma_scenario::Handoff::ALL;

fn run(cli: &Cli) -> Result<()> {
    let machine = puma_runtime::system::machine();
    match &cli.command {
        Cmd::Timer { seconds } => {
            let pb = progress_bar(*seconds);
            let r = timer::run(
                &timer::TimerOptions {
                    seconds: *seconds,
                    period_ns: 1_000_000,
                    rt: timer_rt(cli.rt),
                },
                &|f| {
                    if let Some(pb) = &pb {
                        pb.set_position((f * 1000.0) as u64)
                    }
                },
            );
            if let Some(pb) = pb {
                pb.finish_and_clear();
            }
            emit(cli.json, "timer", cli.rt, r, |r| {
                format!(
                    "bare 1 ms absolute-deadline timer, {} wake-ups ({}; {} cores; cpuidle {})\n{}{}over 100 us: {}, over 1 ms: {}\n",
                    r.wakes, machine.cpu_model, machine.cores, machine.cpuidle_driver,
                    pct_header(), pct_row("wake latency", &r.wake_latency_us), r.over_100us, r.over_1ms
                )
            })
        }
        Cmd::Loop {
            seconds,
            scenario,
            wake_lead_us,
            rate_hz,
            handoff,
        } => {
            let opts = StackOptions {
                scenario: scenario.clone(),
                seconds: *seconds,
                rt: Some(cli.rt == Rt::On),
                wake_lead_us: *wake_lead_us,
                rate_hz: *rate_hz,
                handoff: *handoff,
            };
            let pb = progress_bar(2.0 * seconds);
            let r = stackbench::run_loop(&opts, &|f| {
                if let Some(pb) = &pb {
                    pb.set_position((f * 1000.0) as u64)
                }
            })?;
            if let Some(pb) = pb {
                pb.finish_and_clear();
            }
            emit(cli.json, "loop", cli.rt, r, |r| {
                format!(
                    "{} s bare timer, then {} s of the three-process stack ({}, {} Hz, hand-off {}), same run\n{}{}{}{}{}{}{}\
                     stack: {} ticks, {} deadline misses, {} skipped; {}\n\
                     bare-timer wake-ups later than one period ({:.0} us): {}\n\
                     timer sleeps later than 100 us / 1 ms: bare timer {} / {}, stack {} / {}\n\
                     wake p99 ratio stack / timer (both timer-sleep overshoots): {:.2}; the supervisor wakes {} us early and spins to the release\n",
                    seconds, seconds, scenario, r.rate_hz, r.handoff, pct_header(),
                    pct_row("timer: wake (sleep overshoot)", &r.timer.wake_latency_us),
                    pct_row("stack: wake (sleep overshoot)", &r.stack.wake_latency_us),
                    pct_row("stack: release error", &r.stack.release_error_us),
                    pct_row("stack: state latency", &r.stack.state_latency_us),
                    pct_row("stack: loop latency", &r.stack.loop_latency_us),
                    pct_row("  hop release -> plant", &r.stack.hops_us.release_to_plant)
                        + &pct_row("  hop plant step", &r.stack.hops_us.plant_step)
                        + &pct_row("  hop state -> controller", &r.stack.hops_us.state_to_controller)
                        + &pct_row("  hop controller step", &r.stack.hops_us.controller_step)
                        + &pct_row("  hop voltage -> plant", &r.stack.hops_us.voltage_to_plant)
                        + &format!(
                            "floor (p50): {:.1} us = plant {:.1} + controller {:.1} + 3 x {:.2} ({}); loop p50 / floor {:.2}\npolling, us per tick: plant {:.1}, controller {:.1}\n",
                            r.floor_us, r.floor.plant_compute_us, r.floor.controller_compute_us,
                            r.floor.handoff_one_way_us.p50, r.floor.handoff_path, r.loop_to_floor,
                            r.stack.poll_us_per_tick.plant, r.stack.poll_us_per_tick.controller
                        ),
                    r.stack.ticks, r.stack.deadline_misses, r.stack.skipped_ticks, r.stack.outcome,
                    1e6 / r.rate_hz, r.timer.over_period,
                    r.timer.over_100us, r.timer.over_1ms, r.stack.over_100us, r.stack.over_1ms,
                    r.wake_p99_ratio, r.stack.wake_lead_us
                )
            })
        }
        Cmd::Sim { seconds, scenario } => {
            let opts = StackOptions {
                scenario: scenario.clone(),
                seconds: *seconds,
                rt: Some(cli.rt == Rt::On),
                wake_lead_us: None,
                rate_hz: None,
                handoff: None,
            };
            let pb = progress_bar(1.5);
            let r = stackbench::run_sim(&opts, 5, &|f| {
                if let Some(pb) = &pb {
                    pb.set_position((f * 1000.0) as u64)
                }
            })?;
            if let Some(pb) = pb {
                pb.finish_and_clear();
            }
            emit(cli.json, "sim", cli.rt, r, |r| {
                let mut s = format!(
                    "{} ({} ticks)\n{:<12}{:>14}{:>14}{:>12}\n",
                    r.scenario, r.ticks, "", "ticks/s", "x real time", "wall (s)"
                );
                for (k, v) in &r.runs {
                    s.push_str(&format!(
                        "{k:<12}{:>14.0}{:>14.1}{:>12.4}\n",
                        v.ticks_per_s, v.x_real_time, v.wall_s
                    ));
                }
                s
            })
        }
        Cmd::Record {
            seconds,
            scenario,
            lockstep,
        } => {
            let pb = progress_bar(3.0);
            let r = record::run(
                &record::RecordOptions {
                    scenario: scenario.clone(),
                    seconds: *seconds,
                    lockstep: *lockstep,
                },
                &|f| {
                    if let Some(pb) = &pb {
                        pb.set_position((f * 1000.0) as u64)
                    }
                },
            )?;
            if let Some(pb) = pb {
                pb.finish_and_clear();
            }
            emit(cli.json, "record", cli.rt, r, record::table)
        }
        Cmd::Sweep {
            campaign,
            runs,
            repeats,
        } => {
            let r = puma_bench::sweepbench::run(campaign, *runs, *repeats)
                .map_err(anyhow::Error::msg)?;
            emit(cli.json, "sweep", cli.rt, r, puma_bench::sweepbench::table)
        }
        Cmd::Dynamics => {
            #[derive(Serialize)]
            struct D {
                ns_per_call: std::collections::BTreeMap<&'static str, f64>,
            }
            let pb = progress_bar(3.0);
            let r = D {
                ns_per_call: dynamics::run(&|f| {
                    if let Some(pb) = &pb {
                        pb.set_position((f * 1000.0) as u64)
                    }
                }),
            };
            if let Some(pb) = pb {
                pb.finish_and_clear();
            }
            emit(cli.json, "dynamics", cli.rt, r, |r| {
                let mut s =
                    String::from("function              ns per call (median of 31 batches)\n");
                for (k, v) in &r.ns_per_call {
                    s.push_str(&format!("{k:<22}{v:>10.1}\n"));
                }
                s
            })
        }
        Cmd::Ipc {
            iterations,
            warmup,
            cadence_us,
            cadence_iterations,
        } => {
            use puma_bench::ipc::{self, IpcOptions};
            #[derive(Serialize)]
            struct I {
                payload_bytes: usize,
                iterations: usize,
                entries: Vec<ipc::IpcEntry>,
                rt_granted: Vec<ipc::RtReport>,
            }
            let opts = every_ipc_path(*iterations, *warmup, cli.rt == Rt::On);
            let pb = progress_bar(4.0);
            if let Some(pb) = &pb {
                pb.set_length(8);
            }
            let mut entries = ipc::run(&opts, &mut |done, total| {
                if let Some(pb) = &pb {
                    pb.set_length(total as u64);
                    pb.set_position(done as u64);
                }
            })?;
            if *cadence_us > 0 {
                entries.extend(ipc::run(
                    &IpcOptions {
                        iterations: *cadence_iterations,
                        warmup: cadence_iterations / 10,
                        period_us: Some(*cadence_us),
                        ..opts.clone()
                    },
                    &mut |_, _| {},
                )?);
            }
            if let Some(pb) = pb {
                pb.finish_and_clear();
            }
            emit(
                cli.json,
                "ipc",
                cli.rt,
                I {
                    payload_bytes: std::mem::size_of::<puma_messages::State>(),
                    iterations: *iterations,
                    entries,
                    rt_granted: ipc::last_rt_granted(),
                },
                |r| ipc::table(&r.entries),
            )
        }
        Cmd::All {
            seconds,
            iterations,
        } => {
            use puma_bench::ipc::{self, IpcOptions};
            #[derive(Serialize)]
            struct All {
                dynamics: std::collections::BTreeMap<&'static str, f64>,
                sim: stackbench::SimReport,
                record: record::RecordReport,
                ipc: Vec<ipc::IpcEntry>,
                ipc_rt_granted: Vec<ipc::RtReport>,
                #[serde(rename = "loop")]
                loop_: stackbench::LoopReport,
                /// The loop at every rate in every hand-off mode.
                loops: Vec<stackbench::LoopReport>,
            }
            let pb = progress_bar(2.0 * seconds + 32.0);
            let set = |f: f64| {
                if let Some(pb) = &pb {
                    pb.set_position((f * 1000.0) as u64)
                }
            };
            let dynamics = dynamics::run(&|f| set(0.05 * f));
            let opts = StackOptions {
                scenario: "joint-uncertain".into(),
                seconds: *seconds,
                rt: Some(cli.rt == Rt::On),
                wake_lead_us: None,
                rate_hz: None,
                handoff: None,
            };
            let sim = stackbench::run_sim(
                &StackOptions {
                    seconds: 10.0,
                    ..opts.clone()
                },
                5,
                &|f| set(0.05 + 0.05 * f),
            )?;
            let rec = record::run(
                &record::RecordOptions {
                    scenario: "joint-uncertain".into(),
                    seconds: 60.0,
                    lockstep: false,
                },
                &|f| set(0.1 + 0.02 * f),
            )?;
            let ipc_opts = every_ipc_path(*iterations, iterations / 10, cli.rt == Rt::On);
            let mut entries = ipc::run(&ipc_opts, &mut |d, t| {
                set(0.12 + 0.1 * d as f64 / t.max(1) as f64)
            })?;
            entries.extend(ipc::run(
                &IpcOptions {
                    iterations: 2_000,
                    warmup: 200,
                    period_us: Some(1_000),
                    ..ipc_opts.clone()
                },
                &mut |d, t| set(0.22 + 0.08 * d as f64 / t.max(1) as f64),
            )?);
            // Every rate in every hand-off mode; `loop` is the scenario's own (1 kHz, its mode).
            let mut loops = Vec::new();
            let plan: Vec<(f64, puma_scenario::Handoff)> = [1000.0, 2000.0, 4000.0]
                .into_iter()
                .flat_map(|hz| ALL_HANDOFFS.map(|h| (hz, h)))
                .collect();
            for (i, &(hz, h)) in plan.iter().enumerate() {
                let base = 0.3 + 0.7 * i as f64 / plan.len() as f64;
                let r = stackbench::run_loop(
                    &StackOptions {
                        rate_hz: Some(hz),
                        handoff: Some(h),
                        ..opts.clone()
                    },
                    &|f| set(base + 0.7 * f / plan.len() as f64),
                )?;
                loops.push(r);
            }
            let default = puma_stack::scenarios::resolve(Some(&opts.scenario))?
                .realtime
                .handoff;
            let lp = loops
                .iter()
                .find(|l| l.rate_hz == 1000.0 && l.handoff == default.name())
                .cloned()
                .ok_or_else(|| anyhow::anyhow!("no 1 kHz loop in the scenario's hand-off"))?;
            if let Some(pb) = pb {
                pb.finish_and_clear();
            }
            let all = All {
                dynamics,
                sim,
                record: rec,
                ipc: entries,
                ipc_rt_granted: ipc::last_rt_granted(),
                loop_: lp,
                loops,
            };
            emit(cli.json, "all", cli.rt, all, |a| {
                performance_table(
                    &a.dynamics,
                    &a.sim,
                    &a.record,
                    &a.ipc,
                    &a.loop_,
                    &a.loops,
                    &machine,
                    *seconds,
                )
            })
        }
        Cmd::Live {
            seconds,
            rounds,
            scenario,
        } => {
            let opts = puma_bench::livebench::LiveBenchOptions {
                scenario: scenario.clone(),
                seconds: *seconds,
                rounds: *rounds,
                rt: Some(cli.rt == Rt::On),
            };
            let r = puma_bench::livebench::run(&opts, &|f| eprint!("\r{:3.0} %", f * 100.0))?;
            eprintln!();
            emit(cli.json, "live", cli.rt, r, puma_bench::livebench::table)
        }
        Cmd::Controllers {
            seconds,
            rounds,
            scenario,
            python_cmd,
        } => {
            // The package from the repository when it is not installed.
            let python = std::path::Path::new("python");
            if python.join("puma_rt").is_dir() {
                let abs = std::fs::canonicalize(python)?;
                let path = match std::env::var_os("PYTHONPATH") {
                    Some(p) if !p.is_empty() => {
                        format!("{}:{}", abs.display(), p.to_string_lossy())
                    }
                    _ => abs.display().to_string(),
                };
                // Before any thread of the benchmark exists.
                std::env::set_var("PYTHONPATH", path);
            }
            let opts = puma_bench::controllersbench::ControllersOptions {
                scenario: scenario.clone(),
                seconds: *seconds,
                rounds: *rounds,
                rt: Some(cli.rt == Rt::On),
                python_cmd: python_cmd.clone(),
            };
            let r =
                puma_bench::controllersbench::run(&opts, &|f| eprint!("\r{:3.0} %", f * 100.0))?;
            eprintln!();
            emit(
                cli.json,
                "controllers",
                cli.rt,
                r,
                puma_bench::controllersbench::table,
            )
        }
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    if let Some(code) = puma_bench::ipc::maybe_run_echo(&args) {
        return ExitCode::from(code.clamp(0, 255) as u8);
    }
    let cli = Cli::parse();
    if cfg!(debug_assertions) {
        eprintln!(
            "puma-bench: refusing to run from a debug build: its timings would measure the debug \
             profile, not the code; run `cargo run --release -p puma-bench -- ...`"
        );
        return ExitCode::from(2);
    }
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
