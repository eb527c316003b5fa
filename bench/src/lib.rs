//! # puma-bench
//!
//! Latency, jitter and throughput of the puma-rt stack, each next to a baseline measured in the
//! same run on the same machine: a bare absolute-deadline timer loop ([`timer`]), IPC transports
//! ([`ipc`]), the full three-process stack ([`stackbench`]), the model's functions
//! ([`dynamics`]) and the MCAP recorder's throughput ([`record`]).

pub mod dynamics;
pub mod ipc;
pub mod livebench;
pub mod record;
pub mod stackbench;
pub mod sweepbench;
pub mod timer;
