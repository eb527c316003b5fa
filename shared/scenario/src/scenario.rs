//! The validated scenario ([`Scenario`]) and what a run derives from it (ticks, models,
//! reference, initial state); the file's top level (`ScenarioFile`), which the loader reads
//! (`load.rs`) and the effective configuration ([`Scenario::effective_toml`]) writes back.

use crate::controller::ControllerSpec;
use crate::faults::FaultSpec;
use crate::plant::{ModelSpec, PlantSpec};
use crate::realtime::RealtimeSpec;
use crate::reference::ReferenceSpec;
use puma_model::integrator::{JointState, PlantDynamics};
use puma_model::model::Puma560;
use puma_model::trajectory::Reference;
use puma_model::Vec6;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// A scenario file as written: the top-level keys and one table per section.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ScenarioFile {
    #[serde(default)]
    pub(crate) name: Option<String>,
    #[serde(default)]
    pub(crate) description: Option<String>,
    pub(crate) duration_s: f64,
    #[serde(default = "default_dt")]
    pub(crate) dt_s: f64,
    #[serde(default)]
    pub(crate) seed: u64,
    pub(crate) reference: ReferenceSpec,
    #[serde(default)]
    pub(crate) plant: PlantSpec,
    #[serde(default)]
    pub(crate) model: ModelSpec,
    #[serde(default)]
    pub(crate) controller: ControllerSpec,
    #[serde(default)]
    pub(crate) realtime: RealtimeSpec,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub(crate) fault: Vec<BTreeMap<String, toml::Value>>,
}

fn default_dt() -> f64 {
    1e-3
}

/// A validated scenario.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scenario {
    /// Name (the file stem unless the file gives one).
    pub name: String,
    /// Free text.
    pub description: String,
    /// The file it came from.
    pub path: PathBuf,
    /// The file's text, verbatim.
    #[serde(skip)]
    pub source: String,
    /// Length of the run, s of simulated time.
    pub duration_s: f64,
    /// Step, s.
    pub dt_s: f64,
    /// Seed of every random choice of the run.
    pub seed: u64,
    /// Reference trajectory.
    pub reference: ReferenceSpec,
    /// Plant options.
    pub plant: PlantSpec,
    /// Motor constants.
    pub model: ModelSpec,
    /// Controller and gains.
    pub controller: ControllerSpec,
    /// Real-time settings of the process stack.
    pub realtime: RealtimeSpec,
    /// Faults of the `[[fault]]` tables.
    #[serde(skip)]
    pub faults: Vec<FaultSpec>,
    /// The `[[fault]]` tables as written.
    #[serde(skip)]
    pub(crate) fault_tables: Vec<BTreeMap<String, toml::Value>>,
}

impl Scenario {
    /// Number of ticks of the run: `round(duration / dt)`.
    pub fn ticks(&self) -> u64 {
        (self.duration_s / self.dt_s).round().max(1.0) as u64
    }

    /// The model the controller knows (nominal, with the scenario's motor constants).
    pub fn nominal_model(&self) -> Puma560 {
        Puma560::plant_with_motors(&self.model.motors())
    }

    /// The plant's dynamics: the nominal model with the scenario's parameter error and limit.
    pub fn plant_dynamics(&self) -> PlantDynamics {
        PlantDynamics {
            model: self.nominal_model(),
            delta_m: self.plant.delta_m,
            delta_h: self.plant.delta_h,
            v_max: self.plant.v_max,
        }
    }

    /// The reference trajectory.
    pub fn reference(&self) -> Reference {
        self.reference.reference()
    }

    /// The initial state of the plant: at rest on `plant.initial_q`, or on the reference at t = 0.
    pub fn initial_state(&self) -> JointState {
        let q = match self.plant.initial_q {
            Some(q) => Vec6::from(q),
            None => self
                .reference()
                .sample(&self.nominal_model(), 0.0)
                .map(|r| r.q)
                .unwrap_or_else(|_| Vec6::zeros()),
        };
        JointState::at_rest(q)
    }

    /// The effective configuration as TOML (defaults filled in).
    pub fn effective_toml(&self) -> String {
        self.try_effective_toml().unwrap_or_default()
    }

    pub(crate) fn try_effective_toml(&self) -> Result<String, toml::ser::Error> {
        let file = ScenarioFile {
            name: Some(self.name.clone()),
            description: Some(self.description.clone()),
            duration_s: self.duration_s,
            dt_s: self.dt_s,
            seed: self.seed,
            reference: self.reference,
            plant: self.plant,
            model: self.model,
            controller: self.controller,
            realtime: self.realtime,
            fault: self.fault_tables.clone(),
        };
        toml::to_string(&file)
    }
}

#[cfg(test)]
mod tests {
    use crate::test_support::{assert_same, built_in, set, with_faults, BUILT_IN};
    use crate::Scenario;

    fn gain_bits(s: &Scenario) -> Vec<u64> {
        let c = &s.controller;
        [
            c.ansmc.lambda,
            c.ansmc.d,
            c.ansmc.eta,
            c.smc.lambda,
            c.smc.k,
        ]
        .iter()
        .flat_map(|g| g.0.map(f64::to_bits))
        .collect()
    }

    #[test]
    fn effective_toml_round_trips_bit_identical() {
        let mut all: Vec<Scenario> = (0..BUILT_IN.len()).map(built_in).collect();
        all.push(with_faults());
        for i in [1, 2] {
            all.push(
                built_in(i)
                    .with_duration(f64::INFINITY, "--duration")
                    .unwrap(),
            );
        }
        for s in &all {
            let text = s.effective_toml();
            let again = Scenario::from_toml(&text, &s.path).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(again.effective_toml(), text);
            assert_same(s, &again);
            assert_eq!(again.duration_s.to_bits(), s.duration_s.to_bits());
            assert_eq!(again.dt_s.to_bits(), s.dt_s.to_bits());
            assert_eq!(again.seed, s.seed);
            assert_eq!(again.plant.delta_m.to_bits(), s.plant.delta_m.to_bits());
            assert_eq!(again.plant.delta_h.to_bits(), s.plant.delta_h.to_bits());
            assert_eq!(gain_bits(&again), gain_bits(s));
            assert_eq!(again.faults, s.faults);
            // No override: the same scenario, source verbatim.
            assert_eq!(s.with_overrides(&[], "--set").unwrap(), *s);
            // A value set to itself: the same scenario; the source is the overridden text.
            let same = set(s, &["seed=1"]).unwrap();
            assert_same(s, &same);
            assert_eq!(same.name, s.name);
            assert_eq!(same.path, s.path);
            assert_same(&Scenario::from_toml(&same.source, &s.path).unwrap(), &same);
        }
        assert!(all[5].effective_toml().contains("duration_s = inf"));
        assert_eq!(all[4].faults.len(), 2);
    }
}
