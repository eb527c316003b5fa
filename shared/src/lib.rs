//! # puma-shared
//!
//! The foundation of puma-rt: the PUMA 560 of Corke's Robotics Toolbox with its DC motors
//! ([`params`], [`model`]), forward kinematics and the geometric Jacobian ([`kinematics`]),
//! rigid-body dynamics ([`dynamics`]), the RK4 plant integrator ([`integrator`]), the reference
//! trajectories of the paper ([`trajectory`]) and the fixed-size samples the processes exchange
//! ([`messages`]).
//!
//! Every physics function is pure and allocation-free, on fixed-size nalgebra types.

pub mod alloc_counter;
pub mod child;
pub mod clock;
pub mod disturbance;
pub mod dynamics;
pub mod faults;
pub mod integrator;
pub mod kinematics;
pub mod messages;
pub mod model;
pub mod params;
pub mod rt;
pub mod scenario;
pub mod system;
pub mod topology;
pub mod trajectory;

/// The git revision this build came from (`-dirty` with uncommitted changes).
pub const GIT_REVISION: &str = env!("PUMA_GIT_REVISION");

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
