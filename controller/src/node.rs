//! The controller's message handling, shared by the in-process runner and the
//! `puma-controller` process: tick `k` and state `k` in, voltage `k` out.

use crate::ansmc::Ansmc;
use crate::law::{ControlLaw, Controller};
use crate::smc::Smc;
use puma_shared::integrator::JointState;
use puma_shared::messages::{ControllerKind, State, Tick, TickMode, Voltage};
use puma_shared::scenario::{ControllerChoice, Scenario};
use puma_shared::Vec6;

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
}

impl Decision {
    /// The voltage to send, if any.
    pub fn voltage(&self) -> Option<&Voltage> {
        match self {
            Decision::Command(v) | Decision::Repeat(v) => Some(v),
            _ => None,
        }
    }
}

/// The control law with the per-tick protocol around it.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerNode {
    law: Controller,
    last: Option<Voltage>,
}

impl ControllerNode {
    /// A node running `law`.
    pub fn new(law: Controller) -> Self {
        ControllerNode { law, last: None }
    }

    /// The law a scenario configures (`choice` overrides the scenario's default).
    pub fn from_scenario(scenario: &Scenario, choice: Option<ControllerChoice>) -> Self {
        let model = scenario.nominal_model();
        let law = match choice.unwrap_or(scenario.controller.kind) {
            ControllerChoice::Ansmc => {
                Controller::Ansmc(Ansmc::new(model, &scenario.controller.ansmc, scenario.dt_s))
            }
            ControllerChoice::Smc => Controller::Smc(Smc::new(model, &scenario.controller.smc)),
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
        if let Some(last) = &self.last {
            if tick.seq == last.seq {
                return Decision::Repeat(*last);
            }
            if tick.seq < last.seq {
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
        let out = self.law.compute(&js, &tick.reference());
        let end = now_ns();
        let mut v = Voltage::zeroed(tick.seq, self.law.kind());
        v.t_state_received_ns = t_state_received_ns;
        v.compute_ns = end.saturating_sub(start);
        v.v = out.voltage.into();
        v.sigma = out.sigma.into();
        v.u_eq = out.u_eq.into();
        v.corrective = out.corrective.into();
        v.weight_norm = out.weight_norm;
        self.last = Some(v);
        Decision::Command(v)
    }
}
