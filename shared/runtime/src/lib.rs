//! # puma-runtime
//!
//! How the processes of a puma-rt run talk and keep time: the one place that names every
//! iceoryx2 service ([`topology`], with the POSIX-semaphore trigger of [`semaphore_service`] and
//! the per-user iceoryx2 root of [`ipc_root`]), the reactive node loop plant and controller both
//! run ([`node`]), the real-time knobs ([`rt`]), where the other threads go ([`placement`])
//! and the threads that keep the control cores out of halt ([`keep_awake`]), the clock
//! ([`clock`]), the command line and watchdog of the child processes ([`child`]) and what a run says about its machine
//! ([`system`]). The samples themselves are [`puma_messages`]; the scenario is
//! [`puma_scenario`].
//!
//! ## Layers
//! This crate depends on `puma-model`, `puma-messages` and `puma-scenario` among the puma
//! crates, never on plotting, MCAP or the tools around a run. The 1 ms path ([`node::run`])
//! never allocates, logs synchronously or touches a file once its ports are open
//! (`tests/no_alloc.rs` of plant and controller count the allocations of their node callbacks).

pub mod child;
pub mod clock;
pub mod ipc_root;
pub mod keep_awake;
pub mod node;
pub mod placement;
pub mod rt;
pub mod semaphore_service;
pub mod system;
pub mod topology;

pub use puma_model::{Mat3, Mat4, Mat6, Puma560, Vec3, Vec6, N_JOINTS};
