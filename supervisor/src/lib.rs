//! # puma-supervisor
//!
//! The command users run: it generates the reference, owns the tick, runs plant and controller
//! (in-process or as processes), computes the metrics, writes the summary and the plots.

pub mod accounting;
pub mod campaign;
pub mod chatter;
pub mod children;
pub mod cli;
pub mod commands;
pub mod faults;
pub mod inprocess;
pub mod live;
pub mod mcap_log;
pub mod mcap_read;
pub mod metrics;
pub mod online;
pub mod outcome;
pub mod output;
pub mod plots;
pub mod record;
pub mod replay;
pub mod scenarios;
pub mod stack;
pub mod sweep;
pub mod tally;
pub mod tick;

/// Unit tests count allocations (the per-tick paths must not allocate).
#[cfg(test)]
#[global_allocator]
static ALLOCATOR: puma_runtime::alloc_counter::CountingAllocator =
    puma_runtime::alloc_counter::CountingAllocator;
