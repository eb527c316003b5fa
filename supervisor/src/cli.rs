//! The command line of `puma-supervisor` (clap).

use clap::{Parser, Subcommand, ValueEnum};
use puma_scenario::ControllerChoice;
use std::path::PathBuf;

/// puma-rt supervisor: runs the PUMA 560 under the ANSMC or the classical SMC.
#[derive(Debug, Parser)]
#[command(name = "puma-supervisor", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a scenario (a file, or a built-in name; default joint-uncertain) and write
    /// summary.json and the plots into the run folder.
    Run(RunArgs),
    /// Run ANSMC and SMC on the same scenario and print them side by side with the ratios.
    Compare(CompareArgs),
    /// List every fault kind and key of `--inject` and `[[fault]]`, with an example each.
    Faults,
    /// Topics, schemas, message counts, duration and metadata of a recording (`run.mcap`).
    Info {
        /// The MCAP file.
        file: PathBuf,
    },
    /// Make a valid recording of a truncated one (a killed run): every complete chunk is kept.
    Recover {
        /// The truncated MCAP file.
        input: PathBuf,
        /// The new file (must not exist).
        output: PathBuf,
    },
    /// Rebuild the plots and the summary numbers of a run from its recording alone.
    Review {
        /// The MCAP file.
        file: PathBuf,
        /// Output folder (default: `review/` next to the file).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Replay a recording's ticks and plant states into a fresh controller (open loop) and
    /// compare its commands with the recorded ones, tick by tick; writes replay.json and a
    /// figure.
    Replay(ReplayArgs),
    /// Re-simulate plant and controller from a recording (lock-step, the recorded timing
    /// pattern imposed) and compare the joint states with the recorded ones; writes resim.json
    /// and the re-run's run.mcap.
    Resim(ResimArgs),
    /// Run a campaign (Monte Carlo draws and grid axes over scenario keys) in process on all
    /// cores: results.csv (a row per run), sweep.json, figures and a printed summary.
    Sweep(SweepArgs),
    /// Merge the output folders of `sweep --shard` runs into the files one `sweep` writes.
    #[command(name = "sweep-merge")]
    SweepMerge(SweepMergeArgs),
}

/// How plant and controller run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Mode {
    /// Three processes on the supervisor's 1 ms wall-clock tick.
    Realtime,
    /// Three processes, as fast as possible, every process finishing each tick.
    Lockstep,
    /// One process, tick by tick, as fast as possible.
    Inprocess,
}

impl Mode {
    /// The name used in files.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Realtime => "realtime",
            Mode::Lockstep => "lockstep",
            Mode::Inprocess => "inprocess",
        }
    }
}

/// On or off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Switch {
    /// On.
    On,
    /// Off.
    Off,
}

impl Switch {
    /// As a bool.
    pub fn on(self) -> bool {
        self == Switch::On
    }
}

/// A process that can be started by hand instead.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AttachArg {
    /// The plant.
    Plant,
    /// The controller.
    Controller,
}

/// The real-time knobs on the command line (default: the scenario's `[realtime]` section).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct RtArgs {
    /// Every real-time knob on or off at once (the individual flags below win over it).
    #[arg(long, value_enum)]
    pub rt: Option<Switch>,
    /// SCHED_FIFO priorities.
    #[arg(long, value_enum)]
    pub sched_fifo: Option<Switch>,
    /// Core pinning (the scenario's realtime.core_*: all three on core 1 with event hand-offs;
    /// the plant on core 0 with timed-poll).
    #[arg(long, value_enum)]
    pub pin: Option<Switch>,
    /// mlockall in every process.
    #[arg(long, value_enum)]
    pub mlockall: Option<Switch>,
    /// Timer slack 1 ns.
    #[arg(long, value_enum)]
    pub timer_slack: Option<Switch>,
    /// Hold /dev/cpu_dma_latency at 0 while the run lasts.
    #[arg(long, value_enum)]
    pub pm_qos: Option<Switch>,
    /// Wake this many microseconds before each release and spin to it (0: plain sleep;
    /// default: the scenario's realtime.wake_lead_us; `--rt off` makes it 0).
    #[arg(long)]
    pub wake_lead_us: Option<u64>,
    /// How plant and controller wait for their inputs in a realtime run (default: the
    /// scenario's realtime.handoff): event, event-semaphore or timed-poll.
    #[arg(long, value_parser = puma_runtime::child::parse_handoff, value_name = "MODE")]
    pub handoff: Option<puma_scenario::Handoff>,
    /// Keep each control core out of halt with a SCHED_IDLE spinner while a realtime run is on
    /// (default: the scenario's realtime.keep_awake, `auto`; `--rt off` makes it off): auto, on
    /// or off.
    #[arg(long, value_parser = parse_keep_awake, value_name = "WHEN")]
    pub keep_awake: Option<puma_scenario::KeepAwake>,
}

fn parse_keep_awake(s: &str) -> Result<puma_scenario::KeepAwake, String> {
    puma_scenario::KeepAwake::from_name(s).ok_or_else(|| {
        format!(
            "{s:?} is not a keep-awake setting; accepted: {}",
            puma_scenario::KeepAwake::NAMES
        )
    })
}

impl RtArgs {
    /// The overrides these flags make.
    pub fn overrides(&self) -> puma_runtime::rt::RtOverrides {
        let base = self.rt.map(|s| s.on());
        let pick = |x: Option<Switch>| x.map(|s| s.on()).or(base);
        puma_runtime::rt::RtOverrides {
            sched_fifo: pick(self.sched_fifo),
            pin: pick(self.pin),
            mlockall: pick(self.mlockall),
            timer_slack: pick(self.timer_slack),
            pm_qos: pick(self.pm_qos),
            handoff: self.handoff,
            keep_awake: self
                .keep_awake
                .or((base == Some(false)).then_some(puma_scenario::KeepAwake::Off)),
        }
    }
}

/// A control law on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ControllerArg {
    /// Adaptive neuro-sliding-mode control (the paper's).
    Ansmc,
    /// Classical sliding-mode control (eq. 30).
    Smc,
    /// A PD law on the joint errors, `[controller.pd] kp, kd` (the built-in twin of
    /// `python/examples/pd.py`).
    Pd,
}

impl From<ControllerArg> for ControllerChoice {
    fn from(c: ControllerArg) -> Self {
        match c {
            ControllerArg::Ansmc => ControllerChoice::Ansmc,
            ControllerArg::Smc => ControllerChoice::Smc,
            ControllerArg::Pd => ControllerChoice::Pd,
        }
    }
}

/// The control law of `run`: a built-in one, or `external` with `--controller-remote` (a
/// controller of the user's own on the other host).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RunControllerArg {
    /// Adaptive neuro-sliding-mode control (the paper's).
    Ansmc,
    /// Classical sliding-mode control (eq. 30).
    Smc,
    /// A PD law on the joint errors, `[controller.pd] kp, kd` (the built-in twin of
    /// `python/examples/pd.py`).
    Pd,
    /// With `--controller-remote`: a controller of your own joins over the link (a Python
    /// controller's `run()` started with `--remote ENDPOINT`); the summary and the recording
    /// say `controller: external`. On this host, `--controller-cmd` starts one instead.
    External,
}

impl RunControllerArg {
    /// The built-in law it names (`None`: `external`).
    pub fn built_in(self) -> Option<ControllerChoice> {
        match self {
            RunControllerArg::Ansmc => Some(ControllerChoice::Ansmc),
            RunControllerArg::Smc => Some(ControllerChoice::Smc),
            RunControllerArg::Pd => Some(ControllerChoice::Pd),
            RunControllerArg::External => None,
        }
    }
}

/// `--duration`: a positive number of seconds or `forever` (infinity).
pub fn parse_duration(s: &str) -> Result<f64, String> {
    if s == "forever" {
        return Ok(f64::INFINITY);
    }
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!(
            "{s:?} is not a duration; accepted > 0 (seconds), or forever"
        )),
    }
}

/// Options shared by `run` and `compare`.
#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// How plant and controller run.
    #[arg(long, value_enum, default_value_t = Mode::Realtime)]
    pub mode: Mode,
    /// Output folder (default: runs/<UTC time>-<scenario>-<controller>/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override the scenario's duration: seconds of simulated time (any positive number), or
    /// `forever` (run until SIGINT/SIGTERM, which then end the run as a normal stop).
    #[arg(long, value_parser = parse_duration, value_name = "SECONDS|forever")]
    pub duration: Option<f64>,
    /// Skip writing the PNG plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Inject a fault, `KIND:key=value,...` (repeatable); `puma-supervisor faults` lists them.
    #[arg(long, value_name = "KIND:key=value,...")]
    pub inject: Vec<String>,
    /// Set one key of the scenario, as its file would (repeatable), e.g.
    /// `--set realtime.max_consecutive_misses=100` or `--set controller.ansmc.eta=0.02`; the
    /// result is validated like a file.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Real-time knobs.
    #[command(flatten)]
    pub rt: RtArgs,
    /// Do not start this process: print the command that starts it by hand (e.g. under a
    /// debugger) and wait for it to connect.
    #[arg(long, value_enum)]
    pub attach: Option<AttachArg>,
    /// How long to wait for plant and controller to connect, s (default 10, or 300 with
    /// `--attach`).
    #[arg(long)]
    pub connect_timeout: Option<f64>,
    /// Print start-up details.
    #[arg(long, short)]
    pub verbose: bool,
    /// `run --controller-remote` (set from `RunArgs`, not a flag of every subcommand).
    #[arg(skip)]
    pub controller_remote: Option<String>,
}

/// `run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Scenario file, or a built-in name (joint-nominal, joint-uncertain, butterfly-nominal,
    /// butterfly-uncertain).
    pub scenario: Option<String>,
    /// Control law (default: the scenario's `controller.kind`); `external` with
    /// `--controller-remote`, for a controller of your own on the other host.
    #[arg(long, value_enum)]
    pub controller: Option<RunControllerArg>,
    /// Run this command as the controller process instead of a built-in law, e.g.
    /// "python3 python/examples/pd.py" (a controller written with the Python package
    /// `puma_rt`; it finds the run through PUMA_* environment variables). Run by
    /// `/bin/sh -c 'exec COMMAND'`, so the process is the command's own: one command (wrap a
    /// compound one in `sh -c '...'`). realtime and lockstep only; the summary and the
    /// recording say `controller: external` and the command.
    #[arg(long, value_name = "COMMAND")]
    pub controller_cmd: Option<String>,
    /// The controller runs on another host: listen on ENDPOINT, a Zenoh locator such as
    /// `tcp/10.0.0.1:7447` (an address of this host), for `puma-controller --remote ENDPOINT`
    /// started there, before or after this (it takes the scenario, gains and faults from here).
    /// Plant and supervisor stay here; the plant decides every deadline on this host's clock.
    /// realtime and lockstep only; README, "Across two hosts".
    #[arg(long, value_name = "ENDPOINT", value_parser = |s: &str| puma_runtime::child::parse_endpoint("--controller-remote", s).map_err(|e| e.to_string()))]
    pub controller_remote: Option<String>,
    /// Serve every topic of the recording live over the Foxglove WebSocket protocol on ADDR
    /// (default 127.0.0.1:8765; port 0: any free port); in Foxglove: Open connection ->
    /// Foxglove WebSocket -> ws://ADDR.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = puma_recording::live::DEFAULT_ADDR)]
    pub live: Option<String>,
    /// With --live: at most this many ticks per second of wall-clock time go live (default 60 in
    /// lock-step and in-process, which run faster than real time; every tick in realtime).
    #[arg(long, value_name = "HZ")]
    pub live_rate_hz: Option<f64>,
    /// Shared options.
    #[command(flatten)]
    pub common: CommonArgs,
}

/// `compare`.
#[derive(Debug, Clone, clap::Args)]
pub struct CompareArgs {
    /// Scenario file, or a built-in name.
    pub scenario: String,
    /// Also run an ANSMC variant: this key of `[controller.ansmc]` changed (repeatable), e.g.
    /// `controller.ansmc.friction_feedforward=desired`. Compared with the paper's ANSMC and
    /// the SMC; a scenario that sets a key beyond the paper is its own variant.
    #[arg(long = "variant", value_name = "controller.ansmc.KEY=VALUE")]
    pub variant: Vec<String>,
    /// Shared options.
    #[command(flatten)]
    pub common: CommonArgs,
}

/// `replay`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// The recording (`run.mcap` of a run, in any mode).
    pub file: PathBuf,
    /// Control law to replay (default: the one that ran).
    #[arg(long, value_enum)]
    pub controller: Option<ControllerArg>,
    /// Override a key of the recorded configuration, e.g. `controller.ansmc.eta=10`
    /// (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Output folder (default: `replay/` next to the file).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Skip the figure.
    #[arg(long)]
    pub no_plots: bool,
}

/// `resim`.
#[derive(Debug, Clone, clap::Args)]
pub struct ResimArgs {
    /// The recording (`run.mcap` of a run, in any mode).
    pub file: PathBuf,
    /// Output folder (default: `resim/`, or `resim-ignore-timing/`, next to the file).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Drop the recorded timing pattern (misses, held voltages, skipped and merged ticks):
    /// every voltage on time, to show what the timing cost.
    #[arg(long)]
    pub ignore_timing: bool,
    /// Control law to re-run (default: the one that ran).
    #[arg(long, value_enum)]
    pub controller: Option<ControllerArg>,
    /// Override a key of the recorded configuration, e.g. `controller.ansmc.eta=10`
    /// (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Skip the figures.
    #[arg(long)]
    pub no_plots: bool,
}

/// `sweep`.
#[derive(Debug, Clone, clap::Args)]
pub struct SweepArgs {
    /// The campaign file (e.g. campaigns/robustness.toml).
    pub campaign: PathBuf,
    /// Threads (default: every core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Run only the rows with index % N == I (0 <= I < N), e.g. one task of a job array.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Output folder (default: sweeps/<UTC time>-<campaign>/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Re-run the runs that diverged or saturated with a recording each (failures/<index>-<controller>/).
    #[arg(long)]
    pub record_failures: bool,
    /// Print the effective scenario of run INDEX (a file `run` takes) and exit.
    #[arg(long, value_name = "INDEX")]
    pub print_scenario: Option<u64>,
    /// Skip the figures.
    #[arg(long)]
    pub no_plots: bool,
    /// No progress line.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `sweep-merge`.
#[derive(Debug, Clone, clap::Args)]
pub struct SweepMergeArgs {
    /// The shard folders (each written by `sweep --shard I/N` of one campaign).
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Skip the figures.
    #[arg(long)]
    pub no_plots: bool,
}
