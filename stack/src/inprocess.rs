//! The in-process runner: reference -> controller -> plant, tick by tick, with exactly the code
//! the separate processes run (`Plant::on_tick`, `ControllerNode::on_state`), deterministic.

use crate::tick::make_tick;
use puma_controller::{ControllerNode, Decision};
use puma_model::trajectory::TrajectoryError;
use puma_plant::{Plant, PlantError};
use puma_record::record::{RunMeta, RunRecord, TickRecord};
use puma_record::schedule::Schedule;
use puma_scenario::{ControllerChoice, Scenario};

/// Why an in-process run stopped early.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InprocessError {
    /// The reference could not be evaluated.
    #[error("reference: {0}")]
    Reference(#[from] TrajectoryError),
    /// The plant failed.
    #[error("plant: {0}")]
    Plant(#[from] PlantError),
    /// A fault could not be scheduled.
    #[error("fault: {0}")]
    Fault(String),
}

/// Run a scenario in one process with `controller` and the scenario's own faults; returns every
/// tick's samples.
pub fn run(scenario: &Scenario, controller: ControllerChoice) -> Result<RunRecord, InprocessError> {
    run_with(scenario, controller, &Schedule::build(scenario, &[]))
}

/// Run a scenario in one process with a fault schedule. The plant and the controller get the
/// schedule's commands before the first tick, as the processes do during the start-up
/// handshake. (Killing or stalling a controller needs processes: a kill cannot be scheduled
/// here, a stall has no effect.)
pub fn run_with(
    scenario: &Scenario,
    controller: ControllerChoice,
    schedule: &Schedule,
) -> Result<RunRecord, InprocessError> {
    let ticks = scenario.ticks();
    let meta = RunMeta::of(scenario, controller.kind(), "inprocess");
    let mut record = RunRecord::with_capacity(meta, (ticks as usize).min(1 << 22));
    run_each(scenario, controller, schedule, &mut |r: &TickRecord| {
        record.ticks.push(*r);
        Ok::<_, std::convert::Infallible>(true)
    })
    .map_err(|e| match e {
        EachError::Run(e) => e,
        EachError::Sink(never) => match never {},
    })?;
    Ok(record)
}

/// The plant and the controller of a scenario, with a fault schedule's commands given before
/// the first tick, as the processes get them during the start-up handshake.
pub fn start(
    scenario: &Scenario,
    controller: ControllerChoice,
    schedule: &Schedule,
) -> Result<(Plant, ControllerNode), InprocessError> {
    let mut plant = Plant::from_scenario(scenario);
    let mut node = ControllerNode::from_scenario(scenario, Some(controller));
    for c in &schedule.disturbances {
        plant
            .command_disturbance(c)
            .map_err(|e| InprocessError::Fault(e.to_string()))?;
    }
    for f in &schedule.plant_faults {
        plant.command_fault(f)?;
    }
    for f in &schedule.controller_faults {
        if !node.add_fault(f) {
            return Err(InprocessError::Fault(format!(
                "controller fault {} rejected",
                f.seq
            )));
        }
    }
    Ok((plant, node))
}

/// Why [`run_each`] stopped early.
#[derive(Debug)]
pub enum EachError<E> {
    /// The run failed.
    Run(InprocessError),
    /// The sink failed.
    Sink(E),
}

/// Run a scenario in one process with a fault schedule, handing each tick's samples to `sink`
/// as soon as they are complete (memory does not grow with the run). The sink returns `false`
/// to stop the run there (e.g. on a signal). Returns the ticks run.
pub fn run_each<E>(
    scenario: &Scenario,
    controller: ControllerChoice,
    schedule: &Schedule,
    sink: &mut dyn FnMut(&TickRecord) -> Result<bool, E>,
) -> Result<u64, EachError<E>> {
    let model = scenario.nominal_model();
    let reference = scenario.reference();
    let (mut plant, mut node) = start(scenario, controller, schedule).map_err(EachError::Run)?;
    let ticks = scenario.ticks();
    let mut k = 0;
    while k < ticks {
        let tick =
            make_tick(scenario, &model, &reference, k).map_err(|e| EachError::Run(e.into()))?;
        let state = plant.on_tick(&tick, 0, || 0);
        if let Some(e) = plant.fault() {
            return Err(EachError::Run(e.into()));
        }
        let decision = node.on_state(&tick, &state, 0, || 0);
        let voltage = decision.voltage().copied();
        if let Some(v) = &voltage {
            plant.receive_voltage(v, 0);
        }
        k += 1;
        let go_on = sink(&TickRecord {
            tick,
            state,
            voltage,
            withheld: matches!(decision, Decision::Dropped(_)),
        })
        .map_err(EachError::Sink)?;
        if !go_on {
            break;
        }
    }
    Ok(k)
}
