//! The `puma-plant` process: the runtime's reactive node loop around [`Plant`]. Woken by the
//! supervisor (a tick) or the controller (a voltage), it drains voltages (stamping their
//! receipt), disturbance and fault commands and ticks, and answers tick `k` with state `k`.
//! Simulated time is `seq * dt`; no wall-clock interval ever reaches the physics. A
//! `plant-stall` fault makes the process (never the physics) sleep before it answers its tick.

use crate::plant::Plant;
use puma_messages::{DisturbanceCommand, PlantFault, State, Tick, TickMode, Voltage, NO_SEQ};
use puma_runtime::child::ChildArgs;
use puma_runtime::node::{self, has_samples, Due, IpcNode, NodeError, ReactiveNode, Reply};
use puma_runtime::topology::{
    drain, retry, Pub, Role, Sub, Topology, TopologyError, Wake, MAX_BUFFER, RT_BUFFER,
};
use std::time::Duration;

/// What the plant drains.
pub struct PlantInputs {
    ticks: Sub<Tick>,
    voltages: Sub<Voltage>,
    disturbances: Sub<DisturbanceCommand>,
    faults: Sub<PlantFault>,
}

/// The plant with the bookkeeping of its inputs.
pub struct PlantNode {
    plant: Plant,
    newest_tick: Option<Tick>,
    last_disturbance_seq: u64,
    last_fault_seq: u64,
    send_warned: bool,
    /// The period, ns (the next release is the newest tick's plus this).
    period_ns: u64,
    /// Newest voltage seq received ([`NO_SEQ`]: none).
    newest_voltage_seq: u64,
    /// When the newest tick was answered (its voltage is due from then on), ns.
    answered_ns: u64,
}

impl ReactiveNode for PlantNode {
    const ROLE: Role = Role::Plant;
    const PEER: Wake = Wake::Controller;
    type Output = State;
    type Inputs = PlantInputs;

    fn open_inputs(
        topo: &Topology,
        node: &IpcNode,
        timeout: Duration,
    ) -> Result<PlantInputs, TopologyError> {
        Ok(PlantInputs {
            ticks: Topology::subscriber(&retry(timeout, || topo.tick(node))?, RT_BUFFER)?,
            voltages: Topology::subscriber(&retry(timeout, || topo.voltage(node))?, RT_BUFFER)?,
            disturbances: Topology::subscriber(
                &retry(timeout, || topo.disturbance(node))?,
                MAX_BUFFER,
            )?,
            faults: Topology::subscriber(&retry(timeout, || topo.plant_fault(node))?, MAX_BUFFER)?,
        })
    }

    fn open_output(
        topo: &Topology,
        node: &IpcNode,
        timeout: Duration,
    ) -> Result<Pub<State>, TopologyError> {
        Topology::publisher(&retry(timeout, || topo.state(node))?)
    }

    fn on_wake(&mut self, inputs: &PlantInputs, now_ns: fn() -> u64) -> Reply<State> {
        let now = now_ns();
        let plant = &mut self.plant;
        let newest = &mut self.newest_voltage_seq;
        drain(&inputs.voltages, |v| {
            if *newest == NO_SEQ || v.seq > *newest {
                *newest = v.seq;
            }
            plant.receive_voltage(&v, now);
        });
        // Commands are numbered 1, 2, ... across both services; each is applied once.
        let last = &mut self.last_disturbance_seq;
        drain(&inputs.disturbances, |cmd| {
            if cmd.seq > *last {
                *last = cmd.seq;
                if let Err(e) = plant.command_disturbance(&cmd) {
                    eprintln!("puma-plant: disturbance command {} ignored: {e}", cmd.seq);
                }
            }
        });
        let last = &mut self.last_fault_seq;
        drain(&inputs.faults, |f| {
            if f.seq > *last {
                *last = f.seq;
                if let Err(e) = plant.command_fault(&f) {
                    eprintln!("puma-plant: plant fault {} ignored: {e}", f.seq);
                }
            }
        });
        let mut fresh = None;
        let mut safe_stop = false;
        drain(&inputs.ticks, |t| {
            safe_stop |= t.mode() == Some(TickMode::SafeStop);
            // Keep the newest; an older or repeated seq is only answered again for the hello.
            if fresh.is_none_or(|f: Tick| t.seq >= f.seq) {
                fresh = Some(t);
            }
        });
        let Some(tick) = fresh else {
            return Reply::idle();
        };
        if self.newest_tick.is_some_and(|n| tick.seq < n.seq) {
            return Reply::idle();
        }
        self.newest_tick = Some(tick);
        if tick.mode() == Some(TickMode::Run) {
            if let Some(ms) = self.plant.take_stall(tick.seq) {
                // A plant-stall fault: not answering for a while (the tick is answered after).
                std::thread::sleep(Duration::from_secs_f64(ms * 1e-3));
            }
        }
        if safe_stop && !self.plant.braked() {
            // A safe stop overtaken by a newer tick (the plant was stalled): V = 0 and brakes
            // first all the same, so the state that answers says so.
            self.plant.engage_brakes();
        }
        let had_fault = self.plant.fault().is_some();
        let state = self.plant.on_tick(&tick, now, now_ns);
        if let (false, Some(e)) = (had_fault, self.plant.fault()) {
            eprintln!("puma-plant: {e}");
        }
        let shutdown = tick.mode() == Some(TickMode::Shutdown);
        self.answered_ns = now_ns();
        Reply {
            publish: Some(state),
            wake_supervisor: shutdown,
            tick_seen: true,
            stop: shutdown,
        }
    }

    /// After answering a tick, its voltage (due at once: the controller is on another core);
    /// once it came, the next tick at the next release. (A voltage whose poll ran out is
    /// waited for on the event, so a late one is received when it comes.)
    fn due(&self) -> Option<Due> {
        let t = self.newest_tick?;
        if t.t_release_ns == 0 {
            return None;
        }
        let voltage_pending = t.mode() == Some(TickMode::Run)
            && (self.newest_voltage_seq == NO_SEQ || self.newest_voltage_seq < t.seq);
        Some(if voltage_pending {
            Due {
                expected_ns: self.answered_ns,
            }
        } else {
            Due {
                expected_ns: t.t_release_ns + self.period_ns,
            }
        })
    }

    fn input_ready(&self, inputs: &PlantInputs) -> bool {
        has_samples(&inputs.ticks) || has_samples(&inputs.voltages)
    }

    fn on_send_failed(&mut self, state: &State) {
        // Not the plant's reason to stop: it keeps answering the supervisor, which runs the
        // safe stop.
        if !self.send_warned {
            self.send_warned = true;
            eprintln!(
                "puma-plant: publishing state {} or waking the controller failed; going on",
                state.seq
            );
        }
    }
}

/// Run the plant process until a shutdown tick. Returns the process exit status.
pub fn run(args: &ChildArgs) -> Result<i32, NodeError> {
    node::run(args, |scenario, granted| {
        let mut plant = Plant::from_scenario(scenario);
        plant.set_rt_granted(granted.to_bits());
        Ok(PlantNode {
            plant,
            newest_tick: None,
            last_disturbance_seq: 0,
            last_fault_seq: 0,
            send_warned: false,
            period_ns: puma_runtime::clock::dt_ns(scenario.dt_s),
            newest_voltage_seq: NO_SEQ,
            answered_ns: 0,
        })
    })
}
