//! `puma-supervisor sweep` and `sweep-merge`: a campaign's in-process runs on a rayon pool,
//! one row each in `results.csv`, their counts in `sweep.json`, and the figures (README,
//! "Campaigns").
//!
//! A run is the in-process runner (`inprocess::run_each`, the code the processes run) with the
//! metrics computed tick by tick in fixed memory ([`OnlineSummary`]), nothing recorded unless
//! asked. Rows go to a sink in index order as they finish (a bounded reorder window,
//! [`REORDER_PER_JOB`] rows per thread) and are printed so that they read back bit for bit
//! (`{:?}` of an `f64` is its shortest exact form), so `--jobs`, `--shard` and merging never
//! change a byte. Nothing keeps every row: `results.csv` is written row by row ([`CsvWriter`])
//! and `sweep.json`, the summary and the figures come from on-line [`Aggregates`] (plus, for an
//! axis of more than 8 values, one streaming pass over `results.csv`), so a sweep's memory is
//! flat in its number of runs.
//!
//! Its files, by concern: `row` (a row of `results.csv`: [`Row`], [`Status`], [`Metrics`]),
//! `run` (running the rows: [`run_one`], [`sweep`], a [`Shard`] of them), `results_csv`
//! (writing and reading `results.csv`, row by row), `aggregate` (the [`Aggregates`]),
//! `sweep_json` ([`SweepFile`] and its [`Counts`]), `summary` (the printed summary) and
//! `figures` (the figures, of a bounded [`FigureSample`] of the rows). The merge of shards
//! (`puma-supervisor sweep-merge`) streams them back with [`RowReader`] and writes a
//! [`SweepFile`] whose `merged_shards` names them.
//!
//! [`OnlineSummary`]: puma_analysis::online::OnlineSummary

mod aggregate;
mod figures;
#[cfg(test)]
mod reference;
mod results_csv;
mod row;
mod run;
mod summary;
mod sweep_json;
#[cfg(test)]
mod tests;

pub use aggregate::{counts, Aggregates, FAILURES_KEPT};
pub use figures::{figures, FigureSample, FIGURE_FAILED_ROWS, FIGURE_OK_ROWS};
pub use results_csv::{csv, header, header_line, read_csv, row_line, CsvWriter, RowReader};
pub use row::{Metrics, Row, Status};
pub use run::{run_one, sweep, sweep_rows, Shard, Sink, Swept, REORDER_PER_JOB};
pub use summary::summary_text;
pub use sweep_json::{runs_per_s, span, tracks, Counts, ShardRun, SweepFile};
