//! # puma-scenario
//!
//! Scenario files (TOML): the reference, duration and step, plant options, controller and gains
//! of one run. Every process of a run reads the same file. Also the fault grammar of
//! `--inject` and `[[fault]]` ([`faults`]) and the built-in scenarios ([`builtin`]).
//!
//! No IPC: anything that only reads a scenario links this crate, `puma-model` and
//! `puma-messages`.
//!
//! Unknown keys, wrong types and out-of-range values are errors that name the file and the key
//! ([`ScenarioError`]); nothing falls back silently to a default.
//!
//! ## Layout
//!
//! One module per section of the file, then the way from text to a checked [`Scenario`]:
//!
//! - `reference`: `[reference]` ([`ReferenceSpec`]);
//! - `plant`: `[plant]` ([`PlantSpec`], [`DisturbanceChoice`]) and `[model]` ([`ModelSpec`]);
//! - `controller`: `[controller]` ([`ControllerSpec`], [`ControllerChoice`]) and its gains
//!   ([`JointGains`], [`AnsmcGains`], [`SmcGains`], [`PdGains`]);
//! - `realtime`: `[realtime]` ([`RealtimeSpec`], [`Handoff`], [`KeepAwake`]);
//! - [`faults`]: the `[[fault]]` tables and `--inject`;
//! - `scenario`: [`Scenario`] and what a run derives from it, the effective configuration;
//! - `load`: [`Scenario::load`], [`Scenario::from_toml`];
//! - `validate`: the accepted ranges ([`Scenario::validate`]);
//! - `overrides`: `--duration` and `--set` ([`parse_set`], [`Scenario::with_overrides`]);
//! - `error`: [`ScenarioError`], [`BadInput`];
//! - [`builtin`]: the built-in scenarios.

pub mod builtin;
pub mod faults;

mod controller;
mod error;
mod load;
mod overrides;
mod plant;
mod realtime;
mod reference;
mod scenario;
mod validate;

#[cfg(test)]
mod test_support;

pub use controller::{
    AnsmcGains, ControllerChoice, ControllerSpec, FrictionFeedforward, GravityFeedforward,
    JointGains, PdGains, SmcGains, FRICTION_EPSILON,
};
pub use error::{BadInput, ScenarioError};
pub use overrides::parse_set;
pub use plant::{DisturbanceChoice, ModelSpec, PlantSpec};
pub use realtime::{Handoff, KeepAwake, RealtimeSpec};
pub use reference::ReferenceSpec;
pub use scenario::Scenario;
pub use validate::{MAX_DT_S, MAX_DURATION_S, MIN_DT_S, MOTOR_RANGE};
