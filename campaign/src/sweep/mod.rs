//! `puma-supervisor sweep` and `sweep-merge`: a campaign's in-process runs on a rayon pool,
//! one row each in `results.csv`, their counts in `sweep.json`, and the figures (README,
//! "Campaigns").
//!
//! A run is the in-process runner (`inprocess::run_each`, the code the processes run) with the
//! metrics computed tick by tick in fixed memory ([`OnlineSummary`]), nothing recorded unless
//! asked. Rows are sorted by index and printed so that they read back bit for bit (`{:?}` of an
//! `f64` is its shortest exact form), so `--jobs`, `--shard` and merging never change a byte.
//!
//! Its files, by concern: `row` (a row of `results.csv`: [`Row`], [`Status`], [`Metrics`]),
//! `run` (running the rows: [`run_one`], [`sweep`], a [`Shard`] of them), `results_csv`
//! (writing and reading `results.csv`), `sweep_json` ([`SweepFile`] and its [`Counts`]),
//! `summary` (the printed summary) and `figures` (the figures). The merge of shards
//! (`puma-supervisor sweep-merge`) reads them back with [`read_csv`] and writes a
//! [`SweepFile`] whose `merged_shards` names them.
//!
//! [`OnlineSummary`]: puma_analysis::online::OnlineSummary

mod figures;
mod results_csv;
mod row;
mod run;
mod summary;
mod sweep_json;
#[cfg(test)]
mod tests;

pub use figures::figures;
pub use results_csv::{csv, header, read_csv};
pub use row::{Metrics, Row, Status};
pub use run::{run_one, sweep, sweep_rows, Shard, Swept};
pub use summary::summary_text;
pub use sweep_json::{counts, tracks, Counts, SweepFile};
