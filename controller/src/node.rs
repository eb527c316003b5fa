//! The controller's message handling, shared by the in-process runner and the
//! `puma-controller` process: tick `k` and state `k` in, voltage `k` out.

use crate::ansmc::Ansmc;
use crate::dispatch::Controller;
use crate::law::ControlLaw;
use crate::pd::Pd;
use crate::smc::Smc;
use puma_messages::{
    ControllerFault, ControllerFaultKind, ControllerKind, State, Tick, TickMode, Voltage,
    VOLTAGE_FLAG_WITHHELD,
};
use puma_model::disturbance::unit_uniform;
use puma_model::integrator::JointState;
use puma_model::Vec6;
use puma_scenario::{ControllerChoice, Scenario};

/// What the controller did with a (tick, state) pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// A new command for this tick.
    Command(Voltage),
    /// The command of this tick was already computed (e.g. a repeated start-up tick): the same
    /// command again, without touching the controller state.
    Repeat(Voltage),
    /// The state is older than the tick: send nothing rather than a stale command.
    StaleState,
    /// The tick asks for no command (safe stop, shutdown, unknown mode) or is older than the
    /// last one handled.
    NoCommand,
    /// The state is not finite: send nothing.
    InvalidState,
    /// A `voltage-drop` fault swallowed this tick's command: the marker to send instead (no
    /// voltage; the plant ignores it, the lock-step supervisor learns the tick is done).
    Dropped(Voltage),
}

impl Decision {
    /// The voltage to send, if any.
    pub fn voltage(&self) -> Option<&Voltage> {
        match self {
            Decision::Command(v) | Decision::Repeat(v) => Some(v),
            _ => None,
        }
    }

    /// The sample to publish, if any (a voltage, or the marker of a withheld one).
    pub fn sample(&self) -> Option<&Voltage> {
        match self {
            Decision::Command(v) | Decision::Repeat(v) | Decision::Dropped(v) => Some(v),
            _ => None,
        }
    }
}

/// Commands remembered for the `voltage-delay` fault, ticks.
pub const DELAY_HISTORY: usize = 1024;
/// Controller faults that can be scheduled at once.
pub const MAX_CONTROLLER_FAULTS: usize = 16;

/// The control law with the per-tick protocol around it.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerNode {
    law: Controller,
    last: Option<Voltage>,
    /// The newest tick whose law ran.
    handled: Option<u64>,
    /// Controller-fault commands received.
    received_faults: u32,
    faults: [Option<ControllerFault>; MAX_CONTROLLER_FAULTS],
    /// The commands computed, by `seq % DELAY_HISTORY` (allocated once, at start-up).
    history: Box<[Option<Voltage>]>,
}

impl ControllerNode {
    /// A node running `law`.
    pub fn new(law: Controller) -> Self {
        ControllerNode {
            law,
            last: None,
            handled: None,
            received_faults: 0,
            faults: [None; MAX_CONTROLLER_FAULTS],
            history: vec![None; DELAY_HISTORY].into_boxed_slice(),
        }
    }

    /// Schedule a stack fault on the controller's output path. Returns false if it is invalid
    /// or too many are scheduled.
    pub fn add_fault(&mut self, f: &ControllerFault) -> bool {
        self.received_faults += 1;
        let valid = ControllerFaultKind::from_wire(f.kind).is_some()
            && (f.kind != ControllerFaultKind::Delay as u32
                || (f.value >= 1.0 && f.value < DELAY_HISTORY as f64));
        match self.faults.iter_mut().find(|s| s.is_none()) {
            Some(slot) if valid => {
                *slot = Some(*f);
                true
            }
            _ => false,
        }
    }

    /// Controller-fault commands received so far (valid or not).
    pub fn faults_received(&self) -> u32 {
        self.received_faults
    }

    /// How long to stall (not answer) when tick `seq` comes, ms.
    pub fn stall_ms(&self, seq: u64) -> Option<f64> {
        self.faults.iter().flatten().find_map(|f| {
            (f.kind == ControllerFaultKind::Stall as u32 && f.start_tick == seq).then_some(f.value)
        })
    }

    /// Apply the faults active at tick `k` to its freshly computed command.
    fn faulted(&self, mut v: Voltage) -> Option<Voltage> {
        let k = v.seq;
        for f in self.faults.iter().flatten() {
            let active = f.start_tick <= k && k < f.end_tick;
            match ControllerFaultKind::from_wire(f.kind) {
                Some(ControllerFaultKind::Corrupt) if f.start_tick == k => {
                    v.v = [f.value; puma_model::N_JOINTS]
                }
                Some(ControllerFaultKind::Drop) if active => {
                    let mut s = f.seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15);
                    if unit_uniform(&mut s) < f.value {
                        return None;
                    }
                }
                Some(ControllerFaultKind::Delay) if active => {
                    let n = f.value as u64;
                    let from = k.saturating_sub(n);
                    if let Some(old) =
                        self.history[(from as usize) % DELAY_HISTORY].filter(|o| o.seq == from)
                    {
                        // The command of tick k - n, applied as tick k's: a transport delay.
                        let mut d = old;
                        d.seq = k;
                        d.t_state_received_ns = v.t_state_received_ns;
                        d.compute_ns = v.compute_ns;
                        v = d;
                    }
                }
                _ => {}
            }
        }
        Some(v)
    }

    /// The law a scenario configures (`choice` overrides the scenario's default).
    pub fn from_scenario(scenario: &Scenario, choice: Option<ControllerChoice>) -> Self {
        let model = scenario.nominal_model();
        let law = match choice.unwrap_or(scenario.controller.kind) {
            ControllerChoice::Ansmc => {
                Controller::Ansmc(Ansmc::new(model, &scenario.controller.ansmc, scenario.dt_s))
            }
            ControllerChoice::Smc => Controller::Smc(Smc::new(model, &scenario.controller.smc)),
            ControllerChoice::Pd => Controller::Pd(Pd::new(&scenario.controller.pd)),
        };
        Self::new(law)
    }

    /// Which law runs.
    pub fn kind(&self) -> ControllerKind {
        self.law.kind()
    }

    /// The law (e.g. to inspect the ANSMC weights).
    pub fn law(&self) -> &Controller {
        &self.law
    }

    /// Handle tick `k` with the newest state: compute voltage `k` if the state is state `k`.
    /// `now_ns` stamps the sample (CLOCK_MONOTONIC ns; pass `|| 0` where time is not measured).
    pub fn on_state(
        &mut self,
        tick: &Tick,
        state: &State,
        t_state_received_ns: u64,
        now_ns: impl Fn() -> u64,
    ) -> Decision {
        match tick.mode() {
            Some(TickMode::Run) | Some(TickMode::Hello) => {}
            _ => return Decision::NoCommand,
        }
        // Each tick's law runs once: a tick handled already gets the same answer again.
        if let Some(h) = self.handled {
            if tick.seq == h {
                return match self.last {
                    Some(last) if last.seq == h && last.flags & VOLTAGE_FLAG_WITHHELD != 0 => {
                        Decision::Dropped(last)
                    }
                    Some(last) if last.seq == h => Decision::Repeat(last),
                    _ => Decision::NoCommand,
                };
            }
            if tick.seq < h {
                return Decision::NoCommand;
            }
        }
        if state.seq != tick.seq {
            return Decision::StaleState;
        }
        let js = JointState {
            q: Vec6::from(state.q),
            qd: Vec6::from(state.qd),
        };
        if !js.is_finite() {
            return Decision::InvalidState;
        }
        let start = now_ns();
        // `state.seq == tick.seq > handled` here: the law sees each state once, in increasing seq,
        // and measures sigma_dot over the real gap since the last state it ran on.
        let out = self.law.compute(state.seq, &js, &tick.reference());
        let end = now_ns();
        let mut v = Voltage::zeroed(tick.seq, self.law.kind());
        v.t_state_received_ns = t_state_received_ns;
        v.compute_ns = end.saturating_sub(start);
        v.v = out.voltage.into();
        v.sigma = out.sigma.into();
        v.u_eq = out.u_eq.into();
        v.corrective = out.corrective.into();
        v.weight_norm = out.weight_norm;
        self.handled = Some(v.seq);
        self.history[(v.seq as usize) % DELAY_HISTORY] = Some(v);
        match self.faulted(v) {
            Some(sent) => {
                self.last = Some(sent);
                Decision::Command(sent)
            }
            None => {
                let mut marker = Voltage::zeroed(v.seq, v.controller_kind());
                marker.flags = VOLTAGE_FLAG_WITHHELD;
                marker.t_state_received_ns = v.t_state_received_ns;
                self.last = Some(marker);
                Decision::Dropped(marker)
            }
        }
    }
}
