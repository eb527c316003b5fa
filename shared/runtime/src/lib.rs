//! # puma-runtime
//!
//! What every process of a puma-rt run shares around the physics of [`puma_model`]: the
//! fixed-size messages ([`messages`]), the one place that names every iceoryx2 service
//! ([`topology`]), the scenario file and the fault grammar ([`scenario`], [`faults`]), the
//! real-time knobs ([`rt`]), the clock ([`clock`]), the command line and watchdog of the child
//! processes ([`child`]), the reactive node loop plant and controller both run ([`node`]), the
//! latency statistics ([`stats`]) and what a run says about its machine ([`system`]).
//!
//! ## Layers
//! `puma-model` depends on no puma crate and on no IPC or OS crate; this crate depends only on
//! `puma-model` among the puma crates. The 1 ms path ([`node::run`]) never allocates, logs
//! synchronously or touches a file once its ports are open (`tests/no_alloc.rs` of plant and
//! controller count the allocations of their node callbacks).

pub mod alloc_counter;
pub mod child;
pub mod clock;
pub mod faults;
pub mod ipc_root;
pub mod messages;
pub mod node;
pub mod rt;
pub mod scenario;
pub mod semaphore_service;
pub mod stats;
pub mod system;
pub mod topology;

/// The git revision this build came from (`-dirty` with uncommitted changes).
pub const GIT_REVISION: &str = env!("PUMA_GIT_REVISION");

pub use puma_model::{Mat3, Mat4, Mat6, Puma560, Vec3, Vec6, N_JOINTS};
