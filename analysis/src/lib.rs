//! # puma-analysis
//!
//! What a run's ticks say, computed the same way whether they come from a live run (pushed
//! one by one, in constant memory) or from a record read back from a file:
//!
//! - [`metrics`]: the tracking, control and chattering figures of `summary.json`, with
//!   [`online`] the only implementation (a whole record is pushed through it too) and
//!   [`chatter`] the high-pass chattering meter;
//! - [`tally`]: what a run keeps of its ticks ([`tally::RunTally`], the stack's tick sink);
//! - [`faults`]: each fault's measured effect;
//! - [`plots`]: the figures of a run, a comparison and a campaign (each family in its module
//!   of `figures`, drawn with the small kit of `draw`);
//! - [`review`]: the review of a recording (its timing back from `/timing`, what `review`
//!   prints, `report.md`).
//!
//! No IPC: this crate depends on `puma-model`, `puma-messages`, `puma-scenario` and
//! `puma-record` among the puma crates.

pub mod chatter;
mod draw;
pub mod faults;
mod figures;
pub mod metrics;
pub mod online;
pub mod plots;
pub mod review;
pub mod tally;

/// Unit tests count allocations (the per-tick paths must not allocate).
#[cfg(test)]
#[global_allocator]
static ALLOCATOR: puma_record::alloc_counter::CountingAllocator =
    puma_record::alloc_counter::CountingAllocator;
