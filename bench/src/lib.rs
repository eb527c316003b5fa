//! # puma-bench
//!
//! Latency, jitter and throughput of the puma-rt stack, each next to a baseline measured in the
//! same run on the same machine: a bare absolute-deadline timer loop ([`timer`]), IPC transports
//! ([`ipc`]), the full three-process stack ([`stackbench`]), the model's functions
//! ([`dynamics`]), the MCAP recorder's throughput ([`record`]), and the cost of a controller
//! written in Python next to the built-in ones ([`controllersbench`]).

pub mod controllersbench;
pub mod dynamics;
pub mod ipc;
pub mod livebench;
pub mod record;
pub mod stackbench;
pub mod sweepbench;
pub mod timer;
