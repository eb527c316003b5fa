//! `puma-supervisor review`: a run rebuilt from its recording alone: its metrics, timing,
//! figures and a report (`puma_analysis::review`).

use super::input_error;
use crate::output::{ensure_writable, write_atomic};
use anyhow::Result;
use puma_analysis::metrics::RunSummary;
use puma_analysis::plots;
use puma_analysis::review::{self, Recording, ReviewTiming};
use puma_record::coverage::TickSpan;
use puma_recording::mcap_read::LoadedRun;
use puma_scenario::Scenario;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// `review.json`: the numbers rebuilt from the recording.
#[derive(Debug, Clone, Serialize)]
pub struct ReviewFile {
    /// Tracking and control metrics (the keys of summary.json).
    #[serde(flatten)]
    pub run: RunSummary,
    /// The recording.
    pub mcap: String,
    /// Whether the recording was truncated.
    pub truncated: bool,
    /// Timing percentiles from `/timing` (process runs).
    pub timing: Option<ReviewTiming>,
    /// Runs of ticks missing from the recording that the supervisor did not skip (records lost
    /// on the way to the writer): `{first_tick, ticks, t_s}`. Not counted as deadline misses
    /// or skipped ticks.
    pub recording_gaps: Vec<TickSpan>,
}

/// What the review reports of `run`, read from `file`.
fn recording<'a>(file: &'a Path, run: &'a LoadedRun) -> Recording<'a> {
    Recording {
        file,
        metadata: &run.metadata,
        truncated: run.truncated,
        coverage: &run.coverage,
        log: &run.log,
        run_counts: run.run_counts,
        ticks: run.record.ticks.len(),
    }
}

/// The review's folder: `--out`, else `review/` beside the recording; checked writable.
fn review_dir(file: &Path, out: Option<&Path>) -> Result<PathBuf> {
    let dir = match out {
        Some(d) => d.to_path_buf(),
        None => file.parent().unwrap_or(Path::new(".")).join("review"),
    };
    let origin = if out.is_some() {
        "--out"
    } else {
        "the default review folder"
    };
    ensure_writable(&dir, origin)?;
    Ok(dir)
}

/// Write `files` into `dir`; returns the ones that could not be written (named on stderr; the
/// review goes on without them).
fn write_files(dir: &Path, files: [(&str, Vec<u8>); 2]) -> Vec<String> {
    let mut failed = Vec::new();
    for (name, bytes) in files {
        let path = dir.join(name);
        if let Err(e) = write_atomic(&path, &bytes) {
            eprintln!(
                "warning: cannot write {}: {e}; the review goes on without it",
                path.display()
            );
            failed.push(path.display().to_string());
        }
    }
    failed
}

/// `puma-supervisor review`.
pub fn review(file: &Path, out: Option<&Path>) -> Result<ExitCode> {
    let run = puma_recording::mcap_read::load_run(file).map_err(input_error)?;
    let dir = review_dir(file, out)?;
    let summary = RunSummary::of(
        &run.record,
        &puma_model::Puma560::plant_with_motors(&model_motors(&run.metadata)),
    );
    let timing = ReviewTiming::of(&run.timing, &run.coverage);
    // A file that cannot be written (a full disk) is named and skipped; the review goes on and
    // its exit status is then 1.
    let mut failed = Vec::new();
    if run.record.ticks.len() > 1 {
        let env = puma_analysis::online::PlotEnvelope::of_record(
            &run.record,
            puma_model::Puma560::plant(),
        );
        for e in plots::envelope_figures(&env, &dir).failed {
            eprintln!("warning: {e}; the review goes on without it");
            failed.push(e.to_string());
        }
    }
    let rec = recording(file, &run);
    let file_json = ReviewFile {
        run: summary.clone(),
        mcap: file.display().to_string(),
        truncated: run.truncated,
        timing: timing.clone(),
        recording_gaps: run.coverage.gaps.clone(),
    };
    failed.extend(write_files(
        &dir,
        [
            ("review.json", serde_json::to_vec_pretty(&file_json)?),
            (
                "report.md",
                review::report(&rec, &summary, timing.as_ref()).into_bytes(),
            ),
        ],
    ));
    print!("{}", summary.table());
    print!("{}", review::printed(&rec, timing.as_ref()));
    if failed.is_empty() {
        println!("wrote {} (report.md, review.json, plots)", dir.display());
        Ok(ExitCode::SUCCESS)
    } else {
        eprintln!(
            "error: {} file(s) of the review could not be written into {}",
            failed.len(),
            dir.display()
        );
        Ok(ExitCode::from(1))
    }
}

/// The motor constants a recording's effective configuration names (the wrist-centre error
/// only needs the kinematics, which they do not change; kept for completeness).
fn model_motors(
    meta: &std::collections::BTreeMap<String, String>,
) -> puma_model::params::MotorParams {
    meta.get("effective_config")
        .and_then(|t| Scenario::from_toml(t, Path::new("recording")).ok())
        .map(|s| s.model.motors())
        .unwrap_or(puma_model::params::PUMA560_MOTORS)
}
