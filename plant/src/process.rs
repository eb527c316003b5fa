//! The `puma-plant` process: purely reactive. It blocks on its iceoryx2 wake-up event, drains
//! voltages (stamping their receipt) and ticks, and answers tick `k` with state `k`.
//! Simulated time is `seq * dt`; no wall-clock interval ever reaches the physics.

use crate::plant::Plant;
use puma_runtime::child::{parent_pid, set_process_name, ChildArgs, Watchdog};
use puma_runtime::clock::monotonic_ns;
use puma_runtime::messages::{Tick, TickMode};
use puma_runtime::rt;
use puma_runtime::scenario::Scenario;
use puma_runtime::topology::{
    drain, quiet_iceoryx_logs, retry, Role, Topology, TopologyError, Wake, MAX_BUFFER, RT_BUFFER,
};
use std::time::Duration;

/// Why the plant process stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum PlantProcessError {
    /// The scenario file could not be used.
    #[error(transparent)]
    Scenario(#[from] puma_runtime::scenario::ScenarioError),
    /// The services could not be opened.
    #[error(transparent)]
    Topology(#[from] TopologyError),
    /// iceoryx2 failed while running.
    #[error("iceoryx2 while running: {0}")]
    Ipc(String),
}

fn ipc<E: core::fmt::Debug>(e: E) -> PlantProcessError {
    PlantProcessError::Ipc(format!("{e:?}"))
}

/// Run the plant process until a shutdown tick. Returns the process exit status.
pub fn run(args: &ChildArgs) -> Result<i32, PlantProcessError> {
    set_process_name(Role::Plant.name());
    quiet_iceoryx_logs();
    if args.parent_pid.is_some_and(|p| p != parent_pid()) {
        // The supervisor died between fork and exec.
        return Ok(3);
    }
    let scenario = Scenario::load(&args.scenario)?;
    let topo = Topology::new(&args.run_id);
    let timeout = Duration::from_millis(args.connect_timeout_ms);
    let node = topo.node(Role::Plant)?;
    let tick_svc = retry(timeout, || topo.tick(&node))?;
    let state_svc = retry(timeout, || topo.state(&node))?;
    let voltage_svc = retry(timeout, || topo.voltage(&node))?;
    let disturbance_svc = retry(timeout, || topo.disturbance(&node))?;
    let plant_fault_svc = retry(timeout, || topo.plant_fault(&node))?;
    let plant_wake = retry(timeout, || topo.wake(&node, Wake::Plant))?;
    let controller_wake = retry(timeout, || topo.wake(&node, Wake::Controller))?;
    let supervisor_wake = retry(timeout, || topo.wake(&node, Wake::Supervisor))?;
    let ticks = Topology::subscriber(&tick_svc, RT_BUFFER)?;
    let voltages = Topology::subscriber(&voltage_svc, RT_BUFFER)?;
    let disturbances = Topology::subscriber(&disturbance_svc, MAX_BUFFER)?;
    let plant_faults = Topology::subscriber(&plant_fault_svc, MAX_BUFFER)?;
    let states = Topology::publisher(&state_svc)?;
    let listener = plant_wake.listener_builder().create().map_err(ipc)?;
    let wake_controller = controller_wake.notifier_builder().create().map_err(ipc)?;
    let wake_supervisor = supervisor_wake.notifier_builder().create().map_err(ipc)?;

    let (mut granted, _pm_qos, warnings) = rt::apply(&args.rt(), Role::Plant.name());
    if args.mlockall {
        let (ok, w) = rt::lock_memory(Role::Plant.name());
        granted.mlockall = Some(ok);
        warnings
            .iter()
            .chain(w.iter())
            .for_each(|w| eprintln!("warning: {w}"));
    } else {
        warnings.iter().for_each(|w| eprintln!("warning: {w}"));
    }

    let mut plant = Plant::from_scenario(&scenario);
    plant.set_rt_granted(granted.to_bits());
    let watchdog = Watchdog::spawn(
        Role::Plant.name(),
        args.parent_pid,
        Duration::from_millis(args.watchdog_ms),
    );
    let mut newest_tick: Option<Tick> = None;
    let mut last_disturbance_seq = 0u64;
    let mut last_fault_seq = 0u64;
    let mut send_warned = false;
    loop {
        // Woken by the supervisor (a tick) or the controller (a voltage).
        if listener.blocking_wait(|_| {}).is_err() {
            continue;
        }
        let now = monotonic_ns();
        drain(&voltages, |v| {
            plant.receive_voltage(&v, now);
        });
        // Commands are numbered 1, 2, ... across both services; each is applied once.
        drain(&disturbances, |cmd| {
            if cmd.seq > last_disturbance_seq {
                last_disturbance_seq = cmd.seq;
                if let Err(e) = plant.command_disturbance(&cmd) {
                    eprintln!("puma-plant: disturbance command {} ignored: {e}", cmd.seq);
                }
            }
        });
        drain(&plant_faults, |f| {
            if f.seq > last_fault_seq {
                last_fault_seq = f.seq;
                if let Err(e) = plant.command_fault(&f) {
                    eprintln!("puma-plant: plant fault {} ignored: {e}", f.seq);
                }
            }
        });
        let mut fresh = None;
        drain(&ticks, |t| {
            // Keep the newest; an older or repeated seq is only answered again for the hello.
            if fresh.is_none_or(|f: Tick| t.seq >= f.seq) {
                fresh = Some(t);
            }
        });
        let Some(tick) = fresh else { continue };
        if newest_tick.is_some_and(|n| tick.seq < n.seq) {
            continue;
        }
        newest_tick = Some(tick);
        watchdog.feed(now);
        let mode = tick.mode();
        let had_fault = plant.fault().is_some();
        let mut state = plant.on_tick(&tick, now, monotonic_ns);
        if let (false, Some(e)) = (had_fault, plant.fault()) {
            eprintln!("puma-plant: {e}");
        }
        state.t_sent_ns = monotonic_ns();
        // A send or wake-up that fails (a peer died mid-run) is not the plant's reason to stop:
        // it keeps answering the supervisor, which runs the safe stop.
        let sent = states.send_copy(state).is_ok() & wake_controller.notify().is_ok();
        if !sent && !send_warned {
            send_warned = true;
            eprintln!(
                "puma-plant: publishing state {} or waking the controller failed; going on",
                state.seq
            );
        }
        if mode == Some(TickMode::Shutdown) {
            let _ = wake_supervisor.notify();
        }
        if mode == Some(TickMode::Shutdown) {
            return Ok(0);
        }
    }
}
