//! The `puma-controller` process: purely reactive. Woken by the plant when state `k` is out, it
//! drains ticks and states, and answers state `k` with voltage `k` (nothing for an older state).

use crate::node::{ControllerNode, Decision};
use puma_runtime::child::{parent_pid, set_process_name, ChildArgs, Watchdog};
use puma_runtime::clock::monotonic_ns;
use puma_runtime::messages::{State, Tick, TickMode, TICK_FLAG_LOCKSTEP};
use puma_runtime::rt;
use puma_runtime::scenario::{ControllerChoice, Scenario};
use puma_runtime::topology::{
    drain, quiet_iceoryx_logs, retry, Role, Topology, TopologyError, Wake, MAX_BUFFER, RT_BUFFER,
};
use std::time::Duration;

/// Why the controller process stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ControllerProcessError {
    /// The scenario file could not be used.
    #[error(transparent)]
    Scenario(#[from] puma_runtime::scenario::ScenarioError),
    /// The services could not be opened.
    #[error(transparent)]
    Topology(#[from] TopologyError),
    /// Bad command line.
    #[error("--controller: {0:?} is not a control law; accepted: ansmc, smc")]
    UnknownController(String),
    /// iceoryx2 failed while running.
    #[error("iceoryx2 while running: {0}")]
    Ipc(String),
}

fn ipc<E: core::fmt::Debug>(e: E) -> ControllerProcessError {
    ControllerProcessError::Ipc(format!("{e:?}"))
}

/// Parse `--controller`.
pub fn parse_choice(
    name: Option<&str>,
) -> Result<Option<ControllerChoice>, ControllerProcessError> {
    match name {
        None => Ok(None),
        Some("ansmc") => Ok(Some(ControllerChoice::Ansmc)),
        Some("smc") => Ok(Some(ControllerChoice::Smc)),
        Some(other) => Err(ControllerProcessError::UnknownController(other.to_string())),
    }
}

/// Run the controller process until a shutdown tick. Returns the process exit status.
pub fn run(args: &ChildArgs) -> Result<i32, ControllerProcessError> {
    set_process_name(Role::Controller.name());
    quiet_iceoryx_logs();
    if args.parent_pid.is_some_and(|p| p != parent_pid()) {
        return Ok(3);
    }
    let choice = parse_choice(args.controller.as_deref())?;
    let scenario = Scenario::load(&args.scenario)?;
    let topo = Topology::new(&args.run_id);
    let timeout = Duration::from_millis(args.connect_timeout_ms);
    let node = topo.node(Role::Controller)?;
    let tick_svc = retry(timeout, || topo.tick(&node))?;
    let state_svc = retry(timeout, || topo.state(&node))?;
    let voltage_svc = retry(timeout, || topo.voltage(&node))?;
    let fault_svc = retry(timeout, || topo.controller_fault(&node))?;
    let controller_wake = retry(timeout, || topo.wake(&node, Wake::Controller))?;
    let plant_wake = retry(timeout, || topo.wake(&node, Wake::Plant))?;
    let supervisor_wake = retry(timeout, || topo.wake(&node, Wake::Supervisor))?;
    let ticks = Topology::subscriber(&tick_svc, RT_BUFFER)?;
    let states = Topology::subscriber(&state_svc, RT_BUFFER)?;
    let faults = Topology::subscriber(&fault_svc, MAX_BUFFER)?;
    let voltages = Topology::publisher(&voltage_svc)?;
    let listener = controller_wake.listener_builder().create().map_err(ipc)?;
    let wake_plant = plant_wake.notifier_builder().create().map_err(ipc)?;
    let wake_supervisor = supervisor_wake.notifier_builder().create().map_err(ipc)?;

    let (mut granted, _pm_qos, warnings) = rt::apply(&args.rt(), Role::Controller.name());
    warnings.iter().for_each(|w| eprintln!("warning: {w}"));
    if args.mlockall {
        let (ok, w) = rt::lock_memory(Role::Controller.name());
        granted.mlockall = Some(ok);
        w.iter().for_each(|w| eprintln!("warning: {w}"));
    }
    let rt_bits = granted.to_bits();

    let mut node_state = ControllerNode::from_scenario(&scenario, choice);
    let watchdog = Watchdog::spawn(
        Role::Controller.name(),
        args.parent_pid,
        Duration::from_millis(args.watchdog_ms),
    );
    let mut tick: Option<Tick> = None;
    let mut last_fault_seq = 0u64;
    let mut state: Option<(State, u64)> = None;
    loop {
        if listener.blocking_wait(|_| {}).is_err() {
            continue;
        }
        // A receive error (a dead publisher cleaned up) just ends that drain.
        drain(&faults, |f| {
            if f.seq > last_fault_seq {
                last_fault_seq = f.seq;
                if !node_state.add_fault(&f) {
                    eprintln!(
                        "puma-controller: fault command {} ignored (invalid or too many)",
                        f.seq
                    );
                }
            }
        });
        drain(&ticks, |t| {
            if tick.is_none_or(|old| t.seq >= old.seq) {
                tick = Some(t);
            }
        });
        let now = monotonic_ns();
        drain(&states, |s| {
            if state.is_none_or(|(old, _)| s.seq >= old.seq) {
                state = Some((s, now));
            }
        });
        let Some(t) = tick else { continue };
        watchdog.feed(now);
        match t.mode() {
            Some(TickMode::Shutdown) => return Ok(0),
            Some(TickMode::SafeStop) => continue,
            _ => {}
        }
        let Some((s, received)) = state else { continue };
        let decision = node_state.on_state(&t, &s, received, monotonic_ns);
        if let (Decision::Command(_), Some(ms)) = (&decision, node_state.stall_ms(t.seq)) {
            // A controller-stall fault: not answering for a while.
            std::thread::sleep(Duration::from_secs_f64(ms * 1e-3));
        }
        if let Decision::Command(mut v) | Decision::Repeat(mut v) | Decision::Dropped(mut v) =
            decision
        {
            v.rt_granted = rt_bits;
            v.faults_applied = node_state.faults_received();
            v.t_sent_ns = monotonic_ns();
            // A failed send or wake-up (the plant died) is the supervisor's to handle.
            let _ = voltages.send_copy(v).is_ok() & wake_plant.notify().is_ok();
            if t.flags & TICK_FLAG_LOCKSTEP != 0 {
                let _ = wake_supervisor.notify();
            }
        }
    }
}
