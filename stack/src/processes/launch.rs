//! Starting plant and controller for a run: their command line (or, for an external
//! controller, its environment), each from its own binary beside the supervisor's, or by hand
//! (`--attach`).

use super::{ProcessMode, StackConfig, StackError, LOCKSTEP_WATCHDOG_MS};
use crate::children::{child_binary, manual_command, manual_external_command, ChildProcess};
use puma_messages::Role;
use puma_record::outcome::Pids;
use puma_record::schedule::Schedule;
use puma_runtime::child::ChildArgs;
use puma_runtime::rt::RtRequest;
use puma_scenario::Handoff;
use std::path::Path;

/// What one child of the run is started with.
fn child_args(
    cfg: &StackConfig,
    run_id: &str,
    role: Role,
    req: &RtRequest,
    schedule: &Schedule,
    handoff: Handoff,
) -> ChildArgs {
    ChildArgs {
        run_id: run_id.to_string(),
        scenario: cfg.scenario_file.clone(),
        // `external` for the bridge of a remote controller of the user's own.
        controller: (role == Role::Controller && cfg.external.is_none())
            .then(|| cfg.controller_kind().name().to_string()),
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
        remote: cfg.remote.clone().filter(|_| role == Role::Controller),
    }
}

/// The external command that runs as `role`, if any (`--controller-cmd`: the controller).
pub(super) fn external(cfg: &StackConfig, role: Role) -> Option<&str> {
    cfg.external.as_deref().filter(|_| role == Role::Controller)
}

/// Start plant and controller (children first: they must not inherit the supervisor's RT
/// policy), from the binaries in `bins`, or tell how to start one by hand (`--attach`).
pub(super) fn spawn_children(
    cfg: &StackConfig,
    run_id: &str,
    handoff: Handoff,
    schedule: &Schedule,
    bins: &Path,
) -> Result<(Vec<ChildProcess>, Pids), StackError> {
    let mut children: Vec<ChildProcess> = Vec::new();
    let mut pids = Pids {
        supervisor: std::process::id(),
        ..Pids::default()
    };
    for (role, req) in [
        (Role::Plant, &cfg.rt.plant),
        (Role::Controller, &cfg.rt.controller),
    ] {
        let args = child_args(cfg, run_id, role, req, schedule, handoff);
        let env = match external(cfg, role) {
            Some(_) => puma_runtime::child::external_env(&args, role)?,
            None => Vec::new(),
        };
        if cfg.attach == Some(role) {
            let command = match external(cfg, role) {
                Some(c) => manual_external_command(c, &env),
                None => manual_command(&bins.join(role.name()), &args),
            };
            eprintln!(
                "waiting for {} to be started by hand (run id {run_id}):\n  {command}",
                role.name(),
            );
            continue;
        }
        let child = match external(cfg, role) {
            Some(c) => ChildProcess::spawn_external(role, c, &env),
            None => child_binary(role, bins).and_then(|exe| ChildProcess::spawn(role, &exe, &args)),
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
    Ok((children, pids))
}

/// Why a child of another build is refused: which binary, both build ids, and the fix.
pub(super) fn other_build(role: Role, build: u64, cfg: &StackConfig, bins: &Path) -> String {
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
