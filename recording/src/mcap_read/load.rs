//! `load_run`: the whole run record rebuilt from the file in memory ([`LoadedRun`], for tests
//! and for rewriting a small recording), collected from one streaming pass
//! ([`super::stream_run`]); and what the metadata records of a recording say of its run
//! ([`RunMetadata`]).

use super::messages::controller_kind;
use super::pass::{stream_run, RunStart, RunVisitor};
use super::ReadError;
use mcap::records::Metadata;
use puma_messages::Voltage;
use puma_record::coverage::Coverage;
use puma_record::record::{RunMeta, RunRecord, TickRecord};
use puma_record::timing::TimingRow;
use std::collections::BTreeMap;
use std::path::Path;

/// A run rebuilt from its recording, all of it in memory.
#[derive(Debug, Clone)]
pub struct LoadedRun {
    /// Every tick's samples.
    pub record: RunRecord,
    /// The `run` metadata.
    pub metadata: BTreeMap<String, String>,
    /// Every `/timing` row, with its tick, in tick order (process runs): the ticks of `record`
    /// and the released ticks whose state never came.
    pub timing: Vec<(u64, TimingRow)>,
    /// `/log` lines.
    pub log: Vec<(u64, u8, String)>,
    /// The file had no summary (a killed writer); the record stops at the last closed chunk.
    pub truncated: bool,
    /// What the recording covers of the run's ticks.
    pub coverage: Coverage,
    /// The run's own (deadline misses, skipped ticks), from its `run_result` metadata (process
    /// runs that finished their file).
    pub run_counts: Option<(u64, u64)>,
    /// Every `/voltage` sample, in the order the supervisor received them (empty in recordings
    /// made before `replay_format` 1).
    pub voltages: Vec<Voltage>,
}

/// Collects a pass into a [`LoadedRun`].
#[derive(Default)]
struct Collect {
    record: Option<RunRecord>,
    timing: Vec<(u64, TimingRow)>,
    voltages: Vec<Voltage>,
}

impl RunVisitor for Collect {
    fn start(&mut self, run: &RunStart) {
        self.record = Some(RunRecord::with_capacity(run.meta.clone(), 0));
    }
    fn tick(&mut self, t: &TickRecord) {
        if let Some(r) = self.record.as_mut() {
            r.ticks.push(*t);
        }
    }
    fn voltage(&mut self, v: &Voltage) {
        self.voltages.push(*v);
    }
    fn timing(&mut self, k: u64, r: &TimingRow) {
        self.timing.push((k, *r));
    }
}

/// Rebuild the run record of a recording from the file alone, all of it in memory (the
/// commands stream the file instead: [`super::stream_run`]).
pub fn load_run(path: &Path) -> Result<LoadedRun, ReadError> {
    let mut c = Collect::default();
    let run = stream_run(path, &mut c)?;
    let record = c
        .record
        .unwrap_or_else(|| RunRecord::with_capacity(run.start.meta.clone(), 0));
    Ok(LoadedRun {
        record,
        metadata: run.start.metadata,
        timing: c.timing,
        log: run.log,
        truncated: run.truncated,
        coverage: run.coverage,
        run_counts: run.run_counts,
        voltages: c.voltages,
    })
}

/// What the metadata records of a recording say of its run.
pub(super) struct RunMetadata {
    /// The `run` metadata.
    pub(super) metadata: BTreeMap<String, String>,
    /// The record's identification, from it.
    pub(super) meta: RunMeta,
    /// The step, ns.
    pub(super) dt_ns: u64,
    /// The run completed (its `run_result` says so).
    pub(super) completed: bool,
    /// The run's own (deadline misses, skipped ticks), from its `run_result`.
    pub(super) run_counts: Option<(u64, u64)>,
    /// Records the writer dropped (`log_dropped` of the `log` metadata).
    pub(super) log_dropped: u64,
}

impl RunMetadata {
    /// From the metadata records of the file; without a `run` record (or one that lacks a key)
    /// the file is not a run's.
    pub(super) fn read(path: &Path, all_metadata: &[Metadata]) -> Result<Self, ReadError> {
        // A completed run had every scheduled tick (released or skipped): its last ticks
        // missing from the recording are a gap too.
        let result = |key: &str| {
            all_metadata
                .iter()
                .find(|m| m.name == "run_result")
                .and_then(|m| m.metadata.get(key))
                .and_then(|o| serde_json::from_str::<serde_json::Value>(o).ok())
        };
        let completed = result("outcome").is_some_and(|o| o["status"] == "completed");
        let run_counts = result("timing")
            .and_then(|t| Some((t["deadline_misses"].as_u64()?, t["skipped_ticks"].as_u64()?)));
        let log_dropped = all_metadata
            .iter()
            .find(|m| m.name == "log")
            .and_then(|m| m.metadata.get("log_dropped"))
            .and_then(|n| n.parse::<u64>().ok())
            .unwrap_or(0);
        let metadata = all_metadata
            .iter()
            .find(|m| m.name == "run")
            .map(|m| m.metadata.clone())
            .ok_or_else(|| ReadError::NotARun {
                path: path.to_path_buf(),
                detail: "no `run` metadata record: not a puma-rt recording".into(),
            })?;
        let meta = run_meta(path, &metadata)?;
        Ok(RunMetadata {
            dt_ns: (meta.dt_s * 1e9).round() as u64,
            metadata,
            meta,
            completed,
            run_counts,
            log_dropped,
        })
    }
}

/// The record's identification from the `run` metadata.
fn run_meta(path: &Path, metadata: &BTreeMap<String, String>) -> Result<RunMeta, ReadError> {
    let get = |k: &str| {
        metadata.get(k).cloned().ok_or_else(|| ReadError::NotARun {
            path: path.to_path_buf(),
            detail: format!("the `run` metadata has no `{k}`"),
        })
    };
    let dt_s: f64 = get("dt_s")?.parse().map_err(|_| ReadError::NotARun {
        path: path.to_path_buf(),
        detail: "bad dt_s in the `run` metadata".into(),
    })?;
    let controller = controller_kind(&get("controller")?);
    Ok(RunMeta {
        scenario: get("scenario")?,
        controller,
        mode: get("mode")?,
        dt_s,
        seed: get("seed")?.parse().unwrap_or(0),
        cartesian: get("cartesian")? == "true",
    })
}
