//! # puma-campaign
//!
//! Campaigns of runs: a campaign file names a base scenario, grid axes and random draws over
//! any scenario key (and drawn fault values); every run is determined by the file and its
//! index ([`campaign`]). [`sweep`] runs them in-process on a pool of threads and writes
//! `results.csv` (read back bit for bit), `sweep.json`, the figures and a summary; it also
//! merges the shards of a campaign split over machines (`sweep-merge`).
//!
//! No IPC: the runs are in-process (`puma-stack` without its `processes` feature).

pub mod campaign;
pub mod sweep;
