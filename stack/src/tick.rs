//! The tick of both runners: reference sample `k` -> the [`Tick`] message that carries it. The
//! in-process runner and the process stack build every tick here, so both see the same bits.

use puma_messages::sim_time_ns;
use puma_messages::{Tick, TickMode};
use puma_model::trajectory::{Reference, TrajectoryError};
use puma_model::Puma560;
use puma_scenario::Scenario;

/// The tick `k` of a scenario: the reference at `k * dt`, mode `Hello` for the first tick.
pub fn make_tick(
    scenario: &Scenario,
    model: &Puma560,
    reference: &Reference,
    k: u64,
) -> Result<Tick, TrajectoryError> {
    let r = reference.sample(model, k as f64 * scenario.dt_s)?;
    let mode = if k == 0 {
        TickMode::Hello
    } else {
        TickMode::Run
    };
    Ok(Tick::new(k, mode, sim_time_ns(k, scenario.dt_s), &r))
}
