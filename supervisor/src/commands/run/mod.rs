//! `puma-supervisor run`: one scenario with one controller, in-process or as processes, into a
//! run folder (`scenario.toml`, `run.mcap`, `summary.json`, the figures).

mod inprocess;
mod metadata;
mod prepare;
mod processes;
mod progress;
mod summary;

pub(crate) use metadata::log_info;
pub use prepare::Prepared;
pub(crate) use prepare::{external_controller, prepare};
pub(crate) use summary::recording_line;
pub use summary::{RunOutput, SummaryFile, EXIT_RECORDING_INCOMPLETE, SUMMARY_EVERY};

use crate::cli::{CommonArgs, Mode, RunArgs, RunControllerArg};
use crate::output::{run_dir, write_atomic, ReleaseOnDrop, ReservedJson};
use anyhow::{Context, Result};
use puma_analysis::tally::RunTally;
use puma_messages::ControllerKind;
use puma_record::outcome::{Outcome, Pids};
use puma_recording::live::LiveTap;
use puma_recording::mcap_log::{LogInfo, LogStats};
use puma_runtime::placement;
use puma_scenario::ControllerChoice;
use puma_stack::accounting::TimingSummary;
use puma_stack::processes::StopFlag;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The files of a run folder, made before the run starts.
pub(crate) struct RunFiles {
    /// `scenario.toml`: the scenario's text, which the children read.
    pub scenario_file: PathBuf,
    /// `summary.json`, its space set aside before the recording can fill the disk.
    pub summary_file: ReservedJson,
    /// `run.mcap`.
    pub mcap_path: PathBuf,
    /// The run id (every service name of a process run).
    pub run_id: String,
    /// The `run` metadata of the recording.
    pub info: LogInfo,
}

impl RunFiles {
    fn create(
        prepared: &Prepared,
        kind: ControllerKind,
        external: Option<&str>,
        common: &CommonArgs,
        dir: &Path,
    ) -> Result<Self> {
        let scenario = &prepared.scenario;
        // The scenario's text goes into the run folder first: the children read this copy.
        let scenario_file = dir.join("scenario.toml");
        write_atomic(&scenario_file, scenario.source.as_bytes())
            .with_context(|| format!("writing {}", scenario_file.display()))?;
        let summary_file = ReservedJson::reserve(&dir.join("summary.json"));
        let run_id = puma_runtime::topology::Topology::fresh_run_id();
        if common.mode != Mode::Inprocess {
            // The name of every service of the run (a process started by hand needs it).
            eprintln!(
                "run id {run_id} (iceoryx2 root {})",
                puma_runtime::ipc_root::root_candidate().display()
            );
        }
        let info = metadata::log_info(scenario, kind, external, common, &run_id);
        Ok(RunFiles {
            scenario_file,
            summary_file,
            mcap_path: dir.join("run.mcap"),
            run_id,
            info,
        })
    }
}

/// What a run produced, in either mode, before its summary is written.
pub(crate) struct Ran {
    /// What the run kept of its ticks.
    pub tally: RunTally,
    /// How it ended.
    pub outcome: Outcome,
    /// `timing` of a process run.
    pub timing: Option<TimingSummary>,
    /// Pids of a process run.
    pub processes: Option<Pids>,
    /// Run id of a process run.
    pub run_id: Option<String>,
    /// The run's events, described.
    pub events: Vec<String>,
    /// What the recorder wrote.
    pub stats: LogStats,
    /// Warnings the run raised.
    pub warnings: Vec<String>,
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
/// port in use was bad input before anything started), with `external` as the controller
/// (`--controller-cmd`).
pub fn execute_with(
    prepared: &Prepared,
    controller: ControllerChoice,
    common: &CommonArgs,
    dir: &Path,
    stop: &StopFlag,
    mut live: Option<puma_recording::live::LiveServer>,
    external: Option<&str>,
) -> Result<RunOutput> {
    let kind = match external {
        Some(_) => ControllerKind::External,
        None => controller.kind(),
    };
    let files = RunFiles::create(prepared, kind, external, common, dir)?;
    let _release = ReleaseOnDrop(&files.summary_file);
    // Every thread of the run born from here on (recorder, live server, dead-node scan,
    // progress, running summary; an in-process run itself) keeps off the cores the effective
    // plan gives the loop; the loop's own thread and the children then take their cores.
    let plan = metadata::rt_plan(&prepared.scenario, common, external.is_some());
    let side = if common.mode == Mode::Lockstep {
        placement::deadline_free_cores(&plan)
    } else {
        placement::side_cores(&plan, &placement::available_cores())
    };
    let _placed = placement::SidePlacement::enter(side.as_deref());
    // The live server's threads start here: before any RT policy is raised (they inherit it),
    // off the control path, fed by the recorder.
    let tap: Option<LiveTap> = live
        .as_mut()
        .map(|l| l.start(&files.info.metadata, &files.run_id, side.as_deref()));
    let mut ran = match common.mode {
        Mode::Inprocess => inprocess::run(prepared, controller, &files, tap, stop)?,
        Mode::Realtime | Mode::Lockstep => {
            processes::run(prepared, controller, common, &files, tap, stop, external)?
        }
    };
    let live_sched = live.as_ref().and_then(|l| l.thread_sched());
    if let (Some(t), Some(s)) = (ran.timing.as_mut(), live_sched) {
        t.rt.threads.insert("live".into(), s);
    }
    // The recorder is done, so is the stream: the final counts.
    let live = live.map(|l| l.finish());
    summary::finish(prepared, common, dir, &files, ran, live, external)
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
}

/// `puma-supervisor run`.
pub fn run(args: &RunArgs) -> Result<ExitCode> {
    let stop = StopFlag::install().context("installing the signal handlers")?;
    let mut common = args.common.clone();
    common.controller_remote = args.controller_remote.clone();
    let prepared = prepare(args.scenario.as_deref(), &common)?;
    let scenario = &prepared.scenario;
    let controller = args
        .controller
        .and_then(RunControllerArg::built_in)
        .unwrap_or(scenario.controller.kind);
    prepare::remote_controller(args, &prepared)?;
    let external = match prepare::remote_external(args, &prepared)? {
        Some(remote) => Some(remote),
        None => external_controller(args, &prepared)?,
    };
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
        &common,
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
    // Once, on stderr: the run is whole, its recording is not.
    if let Some(line) = out.recording_line() {
        eprintln!("warning: {line}");
    }
    Ok(out.exit_code())
}
