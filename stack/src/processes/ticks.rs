//! The ticks a process run releases: the reference of tick `k` ([`crate::tick::make_tick`]),
//! in the mode asked for, flagged for lock-step.

use super::{ProcessMode, StackError};
use crate::tick::make_tick;
use puma_messages::{Tick, TickMode, TICK_FLAG_LOCKSTEP};
use puma_model::trajectory::Reference;
use puma_model::Puma560;
use puma_scenario::Scenario;

/// Makes the ticks of one run.
pub(super) struct Ticks<'a> {
    scenario: &'a Scenario,
    model: Puma560,
    reference: Reference,
    /// Ticks the scenario asks for.
    pub(super) scheduled: u64,
    flags: u32,
}

impl<'a> Ticks<'a> {
    /// The ticks of `scenario` in `mode`.
    pub(super) fn new(scenario: &'a Scenario, mode: ProcessMode) -> Self {
        Ticks {
            scenario,
            model: scenario.nominal_model(),
            reference: scenario.reference(),
            scheduled: scenario.ticks(),
            flags: if mode == ProcessMode::Lockstep {
                TICK_FLAG_LOCKSTEP
            } else {
                0
            },
        }
    }

    /// Tick `k` in `mode` (past the run's end, the reference of its last tick).
    #[inline]
    pub(super) fn make(&self, k: u64, mode: TickMode) -> Result<Tick, StackError> {
        let s = self.scenario;
        let mut t = make_tick(s, &self.model, &self.reference, k.min(self.scheduled - 1))?;
        t.seq = k;
        t.sim_time_ns = puma_messages::sim_time_ns(k, s.dt_s);
        t.mode = mode as u32;
        t.flags |= self.flags;
        Ok(t)
    }
}
