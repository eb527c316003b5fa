//! # puma-stack
//!
//! Running a run. Both runners build every tick with [`tick::make_tick`] and call the same
//! `Plant::on_tick`, `ControllerNode::on_state` and `Plant::receive_voltage`:
//!
//! - [`inprocess`]: reference -> controller -> plant in one process, deterministic, no IPC;
//! - [`processes`] (feature `processes`): the three-process stack over iceoryx2 — the
//!   supervisor's side of it: start-up, the realtime and lock-step loops, safe stop, shutdown —
//!   with [`accounting`] (deadline misses, latencies, `timing`) and [`children`] (starting,
//!   watching, reaping the plant and controller binaries).
//!
//! It hands what a run produces to sinks ([`puma_record::log::LogSink`] and the tick sink of
//! the accountant) and knows no file format and no plotting: `puma-recording` and
//! `puma-analysis` implement the sinks, the supervisor wires them.

#[cfg(feature = "processes")]
pub mod accounting;
#[cfg(feature = "processes")]
pub mod children;
pub mod inprocess;
#[cfg(feature = "processes")]
pub mod processes;
pub mod scenarios;
pub mod stop;
pub mod tick;

/// Unit tests count allocations (the per-tick paths must not allocate).
#[cfg(test)]
#[global_allocator]
static ALLOCATOR: puma_record::alloc_counter::CountingAllocator =
    puma_record::alloc_counter::CountingAllocator;
