//! # puma-model
//!
//! The physics of puma-rt, and nothing else: the PUMA 560 of Corke's Robotics Toolbox with its
//! DC motors ([`params`], [`model`]), forward kinematics and the geometric Jacobian
//! ([`kinematics`]), rigid-body dynamics `M(q) q̈ + h(q, q̇) = K V` ([`dynamics`]), the RK4 plant
//! integrator with parameter error and disturbance torques ([`integrator`]), the reference
//! trajectories of the paper ([`trajectory`]) and the disturbance profiles ([`disturbance`]).
//!
//! ## Implementation
//! Every function is pure and allocation-free, on fixed-size nalgebra types (`tests/no_alloc.rs`
//! counts the allocations of each one); the crate has no IPC, no OS calls and reads no file, so it
//! can be used on its own:
//!
//! ```
//! use puma_model::integrator::{JointState, NoDisturbance, PlantDynamics};
//! use puma_model::{Puma560, Vec6};
//!
//! let plant = PlantDynamics { delta_m: 0.2, ..PlantDynamics::nominal(Puma560::plant()) };
//! let mut x = JointState::at_rest(Vec6::zeros());
//! for k in 0..1000 {
//!     let (v, _) = plant.saturate(&Vec6::repeat(2.0));
//!     x = plant.rk4_step(&x, &v, &NoDisturbance, k as f64 * 1e-3, 1e-3).unwrap();
//! }
//! assert!(x.is_finite());
//! ```
//!
//! ## Performance
//! Forward dynamics about 0.7 µs, one RK4 step about 3 µs on the project's 2-vCPU VMs
//! (`cargo bench -p puma-bench --bench dynamics`).

pub mod disturbance;
pub mod dynamics;
pub mod integrator;
pub mod kinematics;
pub mod model;
pub mod params;
pub mod trajectory;

/// A 3-vector.
pub type Vec3 = nalgebra::SVector<f64, 3>;
/// A joint-space 6-vector.
pub type Vec6 = nalgebra::SVector<f64, 6>;
/// A 3x3 matrix.
pub type Mat3 = nalgebra::SMatrix<f64, 3, 3>;
/// A 4x4 homogeneous transform.
pub type Mat4 = nalgebra::SMatrix<f64, 4, 4>;
/// A 6x6 joint-space matrix.
pub type Mat6 = nalgebra::SMatrix<f64, 6, 6>;

pub use model::Puma560;
pub use params::N_JOINTS;
