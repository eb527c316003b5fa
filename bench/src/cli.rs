//! The command line of `puma-bench` (clap): the global flags and one variant per subcommand.
//! Part of the binary, not of the `puma_bench` library.

use clap::{Parser, Subcommand, ValueEnum};

/// puma-rt benchmarks: every number next to a baseline of the same run.
#[derive(Debug, Parser)]
#[command(name = "puma-bench", version, about)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Cmd,
    /// Print one JSON object instead of a table.
    #[arg(long, global = true)]
    pub(crate) json: bool,
    /// Real-time knobs (SCHED_FIFO, pinning, mlockall, timer slack, PM QoS) on or off.
    #[arg(long, value_enum, global = true, default_value_t = Rt::On)]
    pub(crate) rt: Rt,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Rt {
    On,
    Off,
}

/// The keep-awake settings of the IPC rows at the cadence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum AwakeRows {
    /// Keep-awake off only.
    Off,
    /// Keep-awake on only.
    On,
    /// Off, then on, alternated per transport and placement.
    Both,
}

impl AwakeRows {
    /// The settings in the order measured.
    pub(crate) fn settings(self) -> Vec<bool> {
        match self {
            AwakeRows::Off => vec![false],
            AwakeRows::On => vec![true],
            AwakeRows::Both => vec![false, true],
        }
    }
}

#[derive(Debug, Subcommand)]
pub(crate) enum Cmd {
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
        /// The rows at the cadence with the echo's core kept out of halt (a SCHED_IDLE pause
        /// loop, as `realtime.keep_awake`): off, on, or both alternated. Back to back the
        /// receiver never halts, so those rows are measured off only.
        #[arg(long, value_enum, default_value_t = AwakeRows::Both)]
        keep_awake: AwakeRows,
    },
    /// Throughput of the MCAP recorder: real records of an in-process run, with the per-tick
    /// records of a real-time run (Tick, Woke, State, Voltage), pushed as fast as possible
    /// through the supervisor's writer thread into a temporary file (lossless: the sender waits
    /// for queue space). The file is deleted afterwards. Each of `--durations` (1 min, 10 min,
    /// 1 h) is measured in a process of its own: ticks/s, MB/s and peak RSS of each.
    Record {
        /// Simulated length, s (1000 ticks per second at 1 kHz): this one length only, measured
        /// in this process (default: each of `--durations`).
        #[arg(long)]
        seconds: Option<f64>,
        /// Scenario (file or built-in name).
        #[arg(long, default_value = "joint-uncertain")]
        scenario: String,
        /// Run the writer as in a lock-step run (its `/timing` rows carry no clock fields).
        #[arg(long)]
        lockstep: bool,
        /// Lengths of the recordings, simulated seconds, each measured in a child process (its
        /// peak RSS its own); the report's own fields are the first one's. The hour of
        /// joint-uncertain is about 3 GB of temporary file, deleted afterwards.
        #[arg(long, value_delimiter = ',', default_values_t = [60.0, 600.0, 3600.0])]
        durations: Vec<f64>,
        /// Where the temporary recordings are written (default: the system's temporary folder).
        #[arg(long)]
        dir: Option<std::path::PathBuf>,
    },
    /// Campaign throughput: runs/s of `puma-supervisor sweep` on one thread and on every core
    /// over the same rows, alternating, medians, and their ratio.
    /// Offline review at any length: lock-step recordings of each `--durations` (made by
    /// `puma-supervisor run`, deleted afterwards), then `info`, `review`, `replay` and `resim` of
    /// each as child processes: wall time, ticks/s, MB/s and peak RSS of each (and of the run
    /// that wrote the file).
    Review {
        /// Lengths of the recordings, simulated seconds (1 min, 10 min, 1 h by default; the
        /// hour of joint-nominal is about 1.4 GB of disk).
        #[arg(long, value_delimiter = ',', default_values_t = [60.0, 600.0, 3600.0])]
        durations: Vec<f64>,
        /// The scenario recorded.
        #[arg(long, default_value = "joint-nominal")]
        scenario: String,
        /// Where the recordings are made.
        #[arg(long, default_value = ".")]
        dir: std::path::PathBuf,
        /// The readers measured.
        #[arg(long, value_delimiter = ',', default_values_t = ["info".to_string(), "review".to_string(), "replay".to_string(), "resim".to_string()])]
        commands: Vec<String>,
    },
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
        /// Runs of the large campaign of the memory measurement: the peak RSS of
        /// `puma-supervisor sweep` over a campaign of a very short scenario, against one of
        /// `--memory-small-runs` (0: no memory measurement).
        #[arg(long, default_value_t = 100_000)]
        memory_runs: u64,
        /// Runs of the small campaign of the memory measurement.
        #[arg(long, default_value_t = 1_000)]
        memory_small_runs: u64,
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
    /// The loop across two hosts on one machine (root: two network namespaces joined by a veth
    /// pair): the bare round trip of a raw UDP echo (the floor) and of the Zenoh link at the
    /// 1 kHz cadence, then the stack's loop on one host and over the link (the controller in
    /// the other namespace, in a mount namespace of its own): release -> voltage at the plant,
    /// misses, the link's share.
    Remote {
        /// Length of each part, s (60 for the README's goal).
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Scenario of the loops (file or built-in name).
        #[arg(long, default_value = "joint-uncertain")]
        scenario: String,
        /// Loop rates, Hz, comma-separated: each is measured in full (round trips and loops
        /// at its period; the loops with `--set dt_s=1/RATE`).
        #[arg(long, value_delimiter = ',', default_value = "1000,500", value_parser = clap::value_parser!(u32).range(1..=10_000))]
        rates: Vec<u32>,
    },
    /// (internal, `remote`) The echo side of a bare round trip.
    #[command(hide = true)]
    RemoteEcho {
        /// Answer UDP datagrams on ADDR:PORT.
        #[arg(long)]
        udp: Option<String>,
        /// Connect to the Zenoh endpoint and answer each State frame.
        #[arg(long)]
        zenoh: Option<String>,
    },
    /// (internal, `remote`) The measuring side of a bare round trip: one JSON object.
    #[command(hide = true)]
    RemoteProbe {
        /// Send to the UDP echo at ADDR:PORT.
        #[arg(long)]
        udp: Option<String>,
        /// Listen on the Zenoh endpoint for the echo.
        #[arg(long)]
        zenoh: Option<String>,
        /// Length, s.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// One round trip per this many µs.
        #[arg(long, default_value_t = 1000)]
        cadence_us: u64,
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
