//! A run's scenario with the command line's overrides and faults, checked before anything is
//! started or written; and `--controller-cmd`, checked.

use crate::cli::{CommonArgs, Mode, RunArgs, RunControllerArg};
use crate::output::BadInput;
use anyhow::Result;
use puma_record::schedule::Schedule;
use puma_scenario::faults::FaultSpec;
use puma_scenario::Scenario;
use puma_stack::scenarios;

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

pub(crate) fn prepare(arg: Option<&str>, common: &CommonArgs) -> Result<Prepared> {
    let mut scenario = scenarios::resolve(arg)?;
    if !common.set.is_empty() {
        let sets = common
            .set
            .iter()
            .map(|s| puma_scenario::parse_set(s, "--set"))
            .collect::<Result<Vec<_>, _>>()?;
        scenario = scenario.with_overrides(&sets, "--set")?;
        puma_controller::stability::check(&scenario)?;
    }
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

/// `--controller-cmd`, checked: a command, in a process mode, with no fault the built-in
/// controller would have to apply; says so when another hand-off was configured.
pub(crate) fn external_controller(args: &RunArgs, prepared: &Prepared) -> Result<Option<String>> {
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
    no_built_in_faults(prepared, "--controller-cmd")?;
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

/// No fault of `prepared` acts inside the built-in controller, which `flag` replaces.
fn no_built_in_faults(prepared: &Prepared, flag: &str) -> Result<()> {
    let inside = prepared.schedule.faults.iter().find(|f| {
        matches!(
            f.spec,
            FaultSpec::ControllerStall { .. }
                | FaultSpec::VoltageDelay { .. }
                | FaultSpec::VoltageDrop { .. }
                | FaultSpec::VoltageCorrupt { .. }
        )
    });
    match inside {
        Some(f) => Err(BadInput(format!(
            "{}: {} acts inside the built-in controller, which {flag} replaces; \
             accepted with an external controller: the plant's faults, disturbances, \
             controller-kill and the link faults",
            f.origin,
            f.spec.kind()
        ))
        .into()),
        None => Ok(()),
    }
}

/// `--controller external`, checked (it needs `--controller-remote`, and no fault inside the
/// built-in controller); returns what names that controller in the summary and the recording
/// (`controller_command`): `--remote ENDPOINT`, the option it was started with.
pub(crate) fn remote_external(args: &RunArgs, prepared: &Prepared) -> Result<Option<String>> {
    if args.controller != Some(RunControllerArg::External) {
        return Ok(None);
    }
    let Some(ep) = &args.controller_remote else {
        return Err(BadInput(
            "--controller external: accepted with --controller-remote ENDPOINT (a controller \
             of your own on another host, e.g. a Python controller's run() with --remote \
             ENDPOINT); on this host, --controller-cmd COMMAND starts one"
                .into(),
        )
        .into());
    };
    no_built_in_faults(prepared, "--controller external")?;
    Ok(Some(format!("--remote {ep}")))
}

/// `--controller-remote`, checked: a process mode, and no `--controller-cmd` beside it; the
/// link faults only with it.
pub(crate) fn remote_controller(args: &RunArgs, prepared: &Prepared) -> Result<()> {
    if args.controller_remote.is_none() {
        let link = prepared.schedule.faults.iter().find(|f| {
            matches!(
                f.spec,
                FaultSpec::LinkDelay { .. } | FaultSpec::LinkDrop { .. }
            )
        });
        if let Some(f) = link {
            return Err(BadInput(format!(
                "{}: {} acts on the link to a remote controller; accepted with \
                 --controller-remote ENDPOINT",
                f.origin,
                f.spec.kind()
            ))
            .into());
        }
        return Ok(());
    }
    if args.controller_cmd.is_some() {
        return Err(BadInput(
            "--controller-remote and --controller-cmd: give one; --controller-remote expects \
             `puma-controller --remote ENDPOINT` on another host"
                .into(),
        )
        .into());
    }
    if args.common.mode == Mode::Inprocess {
        return Err(BadInput(
            "--controller-remote needs the controller to be a process; accepted with --mode \
             realtime or --mode lockstep"
                .into(),
        )
        .into());
    }
    Ok(())
}
