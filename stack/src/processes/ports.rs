//! The supervisor's ports of a process run: the tick it publishes, the states and voltages it
//! drains into the accountant, the wake-up events, and the fault commands it sends at start-up.

use super::{ipc, StackError};
use crate::accounting::{Accountant, Missed};
use puma_messages::{ControllerFault, DisturbanceCommand, PlantFault, Role, State, Tick, Voltage};
use puma_record::log::{LogRecord, LogSink};
use puma_record::record::TickSink;
use puma_runtime::clock::monotonic_ns;
use puma_runtime::node::IpcNode;
use puma_runtime::topology::{
    drain, Pub, Sub, Topology, TopologyError, Trigger, Wake, WakeListener, WakeNotifier, MAX_BUFFER,
};
use puma_scenario::Handoff;

/// The supervisor's ports.
pub(super) struct Ports {
    pub(super) ticks: Pub<Tick>,
    pub(super) states: Sub<State>,
    pub(super) voltages: Sub<Voltage>,
    pub(super) wake_plant: WakeNotifier,
    pub(super) wake_controller: WakeNotifier,
    pub(super) listener: WakeListener,
    /// The fault schedule's publishers.
    pub(super) commands: Commands,
    /// What the wake-up events are made on (after the ports: they drop first).
    _trigger: Trigger,
    /// The supervisor's node (last: it drops after every port and service).
    _node: IpcNode,
}

impl Ports {
    #[inline]
    pub(super) fn drain(
        &self,
        acc: &mut Accountant<impl TickSink>,
        latest: &mut Option<State>,
        log: &dyn LogSink,
    ) -> Result<(), StackError> {
        // A receive error means a dead publisher whose resources were cleaned up: the liveness
        // checks report it and the run goes on to its safe stop.
        // Voltages first: a state completes the ticks before it, with their voltages in.
        drain(&self.voltages, |v| {
            acc.voltage(&v);
            log.send(LogRecord::Voltage(v));
        });
        drain(&self.states, |s| {
            acc.state(&s);
            for m in acc.take_misses() {
                log_misses(log, &m);
            }
            if latest.is_none_or(|l| s.seq >= l.seq) {
                *latest = Some(s);
            }
        });
        Ok(())
    }

    /// Publish a tick (stamped with its send time) and wake the plant; returns what was sent.
    #[inline]
    pub(super) fn publish(&self, tick: &Tick, wake_controller: bool) -> Result<Tick, StackError> {
        let mut t = *tick;
        t.t_sent_ns = monotonic_ns();
        self.ticks.send_copy(t).map_err(ipc)?;
        self.wake_plant.notify().map_err(ipc)?;
        if wake_controller {
            self.wake_controller.notify().map_err(ipc)?;
        }
        Ok(t)
    }
}

/// The plant's deadline decisions, one `/log` line per missed voltage.
pub(super) fn log_misses(log: &dyn LogSink, m: &Missed) {
    for seq in m.first..m.first + m.count {
        let run = m.run.saturating_sub((m.first + m.count - 1 - seq) as u32);
        log.send(LogRecord::Miss { seq, run });
    }
}

/// The publishers of the fault schedule's commands (sent once, at start-up).
pub(super) struct Commands {
    pub(super) disturbance: Pub<DisturbanceCommand>,
    pub(super) plant_fault: Pub<PlantFault>,
    pub(super) controller_fault: Pub<ControllerFault>,
}

/// Create every service of the run (`topo`) and the supervisor's ports on them, the wake-up
/// events made for `handoff`.
pub(super) fn open(topo: &Topology, handoff: Handoff) -> Result<Ports, TopologyError> {
    let node = topo.node(Role::Supervisor)?;
    let tick_svc = topo.tick(&node)?;
    let state_svc = topo.state(&node)?;
    let voltage_svc = topo.voltage(&node)?;
    let commands = Commands {
        disturbance: Topology::publisher(&topo.disturbance(&node)?)?,
        plant_fault: Topology::publisher(&topo.plant_fault(&node)?)?,
        controller_fault: Topology::publisher(&topo.controller_fault(&node)?)?,
    };
    let trigger = topo.trigger(Role::Supervisor, handoff)?;
    let ports = Ports {
        ticks: Topology::publisher(&tick_svc)?,
        states: Topology::subscriber(&state_svc, MAX_BUFFER)?,
        voltages: Topology::subscriber(&voltage_svc, MAX_BUFFER)?,
        wake_plant: topo.wake_notifier(&node, &trigger, Wake::Plant)?,
        wake_controller: topo.wake_notifier(&node, &trigger, Wake::Controller)?,
        listener: topo.wake_listener(&node, &trigger, Wake::Supervisor)?,
        commands,
        _trigger: trigger,
        _node: node,
    };
    Ok(ports)
}
