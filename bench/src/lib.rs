//! # puma-bench
//!
//! Latency, jitter and throughput of the puma-rt stack, each next to a baseline measured in the
//! same run on the same machine: a bare absolute-deadline timer loop ([`timer`]), IPC transports
//! ([`ipc`]), the full three-process stack ([`stackbench`]), the model's functions
//! ([`dynamics`]), the MCAP recorder's throughput ([`record`]), the writer and the readers of a recording at
//! any length ([`reviewbench`]), and the cost of a controller
//! written in Python next to the built-in ones ([`controllersbench`]), and the loop across two
//! hosts over Zenoh next to a raw UDP echo ([`remote`]).

pub mod controllersbench;
pub mod dynamics;
pub mod ipc;
pub mod livebench;
pub mod record;
pub mod remote;
pub mod reviewbench;
pub mod rounds;
pub mod stackbench;
pub mod sweepbench;
pub mod timer;

/// The tick sink a process run of `scenario` feeds in `puma-supervisor run` (the on-line tally,
/// with every deadline decision counted into the faults' reports), so a benchmark's loop does
/// the work a run's does.
pub fn run_tally(
    scenario: &puma_scenario::Scenario,
    cfg: &puma_stack::processes::StackConfig,
    schedule: &puma_record::schedule::Schedule,
) -> puma_analysis::tally::RunTally {
    let meta = puma_record::record::RunMeta::of(scenario, cfg.controller_kind(), cfg.mode.name());
    let mut t = puma_analysis::tally::RunTally::new(meta, scenario.nominal_model(), schedule);
    t.faults.count_misses();
    t
}
