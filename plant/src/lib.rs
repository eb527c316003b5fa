//! # puma-plant
//!
//! The simulated PUMA 560 ([`plant::Plant`]): RK4 integration of the toolbox model with DC motors,
//! parameter error, disturbance torques and brakes, behind the per-tick protocol that the
//! in-process runner and the `puma-plant` process ([`process`]) share.

pub mod plant;
#[cfg(feature = "process")]
pub mod process;

pub use plant::{Plant, PlantError, VoltageVerdict};
