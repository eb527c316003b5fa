//! The `puma-controller` process: the runtime's reactive node loop around [`ControllerNode`].
//! Woken by the plant when state `k` is out, it drains fault commands, ticks and states, and
//! answers state `k` with voltage `k` (nothing for an older state).

use crate::node::{ControllerNode, Decision};
use puma_messages::{ControllerFault, State, Tick, TickMode, Voltage, TICK_FLAG_LOCKSTEP};
use puma_runtime::child::ChildArgs;
use puma_runtime::node::{
    self, has_samples, Due, IpcNode, NodeError, OpenError, ReactiveNode, Reply,
};
use puma_runtime::topology::{
    drain, retry, Pub, Role, Sub, Topology, TopologyError, Wake, MAX_BUFFER, RT_BUFFER,
};
use puma_scenario::ControllerChoice;
use std::time::Duration;

/// `--controller` named no control law.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("--controller: {name:?} is not a control law; accepted: {names}", name = .0, names = ControllerChoice::NAMES)]
pub struct UnknownController(pub String);

impl From<UnknownController> for OpenError {
    fn from(e: UnknownController) -> Self {
        OpenError::Config(e.to_string())
    }
}

/// Parse `--controller`.
pub fn parse_choice(name: Option<&str>) -> Result<Option<ControllerChoice>, UnknownController> {
    match name {
        None => Ok(None),
        Some(n) => ControllerChoice::from_name(n)
            .map(Some)
            .ok_or_else(|| UnknownController(n.to_string())),
    }
}

/// What the controller drains.
pub struct ControllerInputs {
    pub(crate) ticks: Sub<Tick>,
    pub(crate) states: Sub<State>,
    pub(crate) faults: Sub<ControllerFault>,
}

/// The controller with the bookkeeping of its inputs.
pub struct ControllerProcess {
    node: ControllerNode,
    rt_bits: u32,
    tick: Option<Tick>,
    state: Option<(State, u64)>,
    last_fault_seq: u64,
    /// The period, ns.
    period_ns: u64,
    /// `timed-poll`: how long after its release a state comes: `realtime.poll_offset_us` if not
    /// 0, else learnt (the smallest of the previous block of [`OFFSET_BLOCK`] ticks; 0 until then), ns.
    state_offset_ns: u64,
    /// The offset is configured, not learnt.
    offset_fixed: bool,
    /// The smallest offset of the current block, ns.
    block_min_ns: u64,
    /// States in the current block.
    block_len: u32,
}

/// Ticks over which the state's arrival offset is learnt anew.
const OFFSET_BLOCK: u32 = 256;

impl ReactiveNode for ControllerProcess {
    const ROLE: Role = Role::Controller;
    const PEER: Wake = Wake::Plant;
    type Output = Voltage;
    type Inputs = ControllerInputs;

    fn open_inputs(
        topo: &Topology,
        node: &IpcNode,
        timeout: Duration,
    ) -> Result<ControllerInputs, TopologyError> {
        Ok(ControllerInputs {
            ticks: Topology::subscriber(&retry(timeout, || topo.tick(node))?, RT_BUFFER)?,
            states: Topology::subscriber(&retry(timeout, || topo.state(node))?, RT_BUFFER)?,
            faults: Topology::subscriber(
                &retry(timeout, || topo.controller_fault(node))?,
                MAX_BUFFER,
            )?,
        })
    }

    fn open_output(
        topo: &Topology,
        node: &IpcNode,
        timeout: Duration,
    ) -> Result<Pub<Voltage>, TopologyError> {
        Topology::publisher(&retry(timeout, || topo.voltage(node))?)
    }

    fn on_wake(&mut self, inputs: &ControllerInputs, now_ns: fn() -> u64) -> Reply<Voltage> {
        // A receive error (a dead publisher cleaned up) just ends that drain.
        let (node, last) = (&mut self.node, &mut self.last_fault_seq);
        drain(&inputs.faults, |f| {
            if f.seq > *last {
                *last = f.seq;
                if !node.add_fault(&f) {
                    eprintln!(
                        "puma-controller: fault command {} ignored (invalid or too many)",
                        f.seq
                    );
                }
            }
        });
        let tick = &mut self.tick;
        drain(&inputs.ticks, |t| {
            if tick.is_none_or(|old| t.seq >= old.seq) {
                *tick = Some(t);
            }
        });
        let now = now_ns();
        let state = &mut self.state;
        let mut fresh = false;
        drain(&inputs.states, |s| {
            if state.is_none_or(|(old, _)| s.seq >= old.seq) {
                *state = Some((s, now));
                fresh = true;
            }
        });
        if let (true, Some(t), Some((s, _))) = (fresh, self.tick, self.state) {
            if s.seq == t.seq && t.t_release_ns != 0 {
                self.learn_offset(now.saturating_sub(t.t_release_ns));
            }
        }
        let Some(t) = self.tick else {
            return Reply::idle();
        };
        match t.mode() {
            Some(TickMode::Shutdown) => {
                return Reply {
                    stop: true,
                    ..Reply::ticked()
                }
            }
            Some(TickMode::SafeStop) => return Reply::ticked(),
            _ => {}
        }
        let Some((s, received)) = self.state else {
            return Reply::ticked();
        };
        let decision = self.node.on_state(&t, &s, received, now_ns);
        if let (Decision::Command(_), Some(ms)) = (&decision, self.node.stall_ms(t.seq)) {
            // A controller-stall fault: not answering for a while.
            std::thread::sleep(Duration::from_secs_f64(ms * 1e-3));
        }
        match decision {
            Decision::Command(mut v) | Decision::Repeat(mut v) | Decision::Dropped(mut v) => {
                v.rt_granted = self.rt_bits;
                v.faults_applied = self.node.faults_received();
                // A failed send or wake-up (the plant died) is the supervisor's to handle.
                Reply {
                    publish: Some(v),
                    wake_supervisor: t.flags & TICK_FLAG_LOCKSTEP != 0,
                    ..Reply::ticked()
                }
            }
            _ => Reply::ticked(),
        }
    }

    /// The state of the newest tick, or once it is answered the next tick's: its release plus
    /// the learnt offset. (Polling from before the release is harmless: the supervisor, on the
    /// same core, has the higher priority; the supervisor refuses a layout where it would not.)
    fn due(&self) -> Option<Due> {
        let t = self.tick?;
        if t.t_release_ns == 0 || t.mode() != Some(TickMode::Run) {
            return None;
        }
        let answered = self.state.is_some_and(|(s, _)| s.seq >= t.seq);
        let release = if answered {
            t.t_release_ns + self.period_ns
        } else {
            t.t_release_ns
        };
        Some(Due {
            expected_ns: release + self.state_offset_ns,
        })
    }

    fn input_ready(&self, inputs: &ControllerInputs) -> bool {
        has_samples(&inputs.states) || has_samples(&inputs.ticks)
    }
}

impl ControllerProcess {
    fn learn_offset(&mut self, offset_ns: u64) {
        if self.offset_fixed {
            return;
        }
        self.block_min_ns = self.block_min_ns.min(offset_ns);
        self.block_len += 1;
        if self.block_len == OFFSET_BLOCK {
            self.state_offset_ns = self.block_min_ns;
            self.block_min_ns = u64::MAX;
            self.block_len = 0;
        }
    }
}

/// Run the controller process until a shutdown tick. Returns the process exit status.
pub fn run(args: &ChildArgs) -> Result<i32, NodeError> {
    let choice = parse_choice(args.controller.as_deref()).map_err(OpenError::from)?;
    node::run(args, |scenario, granted| {
        Ok(ControllerProcess {
            node: ControllerNode::from_scenario(scenario, choice),
            rt_bits: granted.to_bits(),
            tick: None,
            state: None,
            last_fault_seq: 0,
            period_ns: puma_runtime::clock::dt_ns(scenario.dt_s),
            state_offset_ns: scenario.realtime.poll_offset_us * 1_000,
            offset_fixed: scenario.realtime.poll_offset_us > 0,
            block_min_ns: u64::MAX,
            block_len: 0,
        })
    })
}
