//! `puma-supervisor review`: a run rebuilt from its recording alone: its metrics, timing,
//! figures and a report (`puma_analysis::review`).

use super::input_error;
use crate::output::{ensure_writable, write_atomic};
use anyhow::Result;
use puma_analysis::metrics::RunSummary;
use puma_analysis::online::{OnlineSummary, PlotEnvelope};
use puma_analysis::plots;
use puma_analysis::review::{self, Recording, ReviewTiming, TimingRows};
use puma_record::coverage::TickSpan;
use puma_record::record::TickRecord;
use puma_record::timing::TimingRow;
use puma_recording::mcap_read::{RunStart, RunVisitor, StreamedRun};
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
fn recording<'a>(file: &'a Path, run: &'a StreamedRun) -> Recording<'a> {
    Recording {
        file,
        metadata: &run.start.metadata,
        truncated: run.truncated,
        coverage: &run.coverage,
        log: &run.log,
        run_counts: run.run_counts,
        ticks: run.ticks as usize,
    }
}

/// The review's figures built tick by tick as the file is read, by the accumulators the run
/// itself keeps (its summary and its figures' envelopes): one implementation of each rule.
#[derive(Default)]
struct Figures {
    summary: Option<OnlineSummary>,
    envelope: Option<PlotEnvelope>,
    timing: TimingRows,
}

impl RunVisitor for Figures {
    fn start(&mut self, run: &RunStart) {
        let motors = model_motors(&run.metadata);
        self.summary = Some(OnlineSummary::new(
            run.meta.clone(),
            puma_model::Puma560::plant_with_motors(&motors),
        ));
        self.envelope = Some(PlotEnvelope::new(
            run.meta.clone(),
            puma_model::Puma560::plant(),
        ));
    }
    fn tick(&mut self, t: &TickRecord) {
        if let (Some(s), Some(e)) = (self.summary.as_mut(), self.envelope.as_mut()) {
            s.push(t);
            e.push(t);
        }
    }
    fn timing(&mut self, k: u64, r: &TimingRow) {
        self.timing.push(k, r);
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

/// `puma-supervisor review`: the recording read in one pass, its figures built as it goes.
pub fn review(file: &Path, out: Option<&Path>) -> Result<ExitCode> {
    let mut fig = Figures::default();
    let run = puma_recording::mcap_read::stream_run(file, &mut fig).map_err(input_error)?;
    let dir = review_dir(file, out)?;
    let summary = fig
        .summary
        .as_ref()
        .map(OnlineSummary::summary)
        .ok_or_else(|| anyhow::anyhow!("{}: the review never started", file.display()))?;
    let timing = fig.timing.figures(&run.coverage);
    // A file that cannot be written (a full disk) is named and skipped; the review goes on and
    // its exit status is then 1.
    let mut failed = Vec::new();
    if let Some(env) = fig.envelope.as_ref().filter(|_| run.ticks > 1) {
        for e in plots::envelope_figures(env, &dir).failed {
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
