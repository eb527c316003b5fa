//! # puma-record
//!
//! What a run keeps, whichever way it ran (in-process, lock-step or realtime processes) and
//! whichever tool reads it back (the summary, `review`, the plots, replay):
//!
//! - [`record`]: the samples of each tick ([`record::TickRecord`]) and the identification of
//!   a run ([`record::RunMeta`]);
//! - [`outcome`]: how a run ended and who ran it;
//! - [`coverage`]: what a recording holds of its run's ticks;
//! - [`schedule`]: the fault schedule of a run (what the processes are told to do, and when);
//! - [`log`]: the `/log` lines and metadata the stack hands on, and the sink that takes them;
//! - [`timing`]: the one timing rule of a tick ([`timing::tick_timing`]), its aggregate and
//!   its `/timing` row;
//! - [`stats`]: latency histograms and percentiles;
//! - [`alloc_counter`]: a counting allocator for the no-allocation tests.
//!
//! No IPC and no file format: the stack (`puma-stack`) fills these, the recording
//! (`puma-recording`) writes and reads them, the analysis (`puma-analysis`) computes from them.

pub mod alloc_counter;
pub mod coverage;
pub mod log;
pub mod outcome;
pub mod record;
pub mod schedule;
pub mod stats;
pub mod timing;
