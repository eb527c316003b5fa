//! `sweep.json`: what was swept ([`SweepFile`]) and the counts of its runs by status
//! ([`Counts`]).

use super::{Row, Shard, Status};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Counts of the runs by status, all and per controller.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Counts {
    /// Runs.
    pub runs: u64,
    /// Runs per status (`ok`, `diverged`, `saturated`, `unstable-gain`).
    pub status: BTreeMap<String, u64>,
    /// Runs that tracked: `ok` and worst-joint RMS <= the campaign's `tracking_rms_rad`.
    pub tracked: u64,
}

/// Counts over `rows`, all and per controller.
pub fn counts(rows: &[Row], tracking_rms_rad: f64) -> BTreeMap<String, Counts> {
    let mut m: BTreeMap<String, Counts> = BTreeMap::new();
    for r in rows {
        for key in ["all", r.controller.as_str()] {
            let c = m.entry(key.to_string()).or_insert_with(|| Counts {
                status: Status::ALL
                    .iter()
                    .map(|s| (s.name().to_string(), 0))
                    .collect(),
                ..Counts::default()
            });
            c.runs += 1;
            *c.status.entry(r.status.name().into()).or_default() += 1;
            if tracks(r, tracking_rms_rad) {
                c.tracked += 1;
            }
        }
    }
    m
}

/// A run that tracked: ok, and worst-joint RMS within the criterion.
pub fn tracks(r: &Row, tracking_rms_rad: f64) -> bool {
    r.status == Status::Ok && r.summary.is_some_and(|m| m.worst_rms() <= tracking_rms_rad)
}

/// `sweep.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SweepFile {
    /// The campaign file.
    pub campaign: String,
    /// Its fingerprint (shards of one campaign share it).
    pub campaign_fingerprint: String,
    /// Its text.
    pub campaign_text: String,
    /// Runs in the campaign.
    pub campaign_runs: u64,
    /// The shard these rows are (null: all).
    pub shard: Option<Shard>,
    /// The shards merged into these rows (`sweep-merge`).
    #[serde(default)]
    pub merged_shards: Vec<Shard>,
    /// The varied keys (the CSV's columns).
    pub columns: Vec<String>,
    /// The tracking criterion of `counts.*.tracked`, rad.
    pub tracking_rms_rad: f64,
    /// Counts, all (`all`) and per controller.
    pub counts: BTreeMap<String, Counts>,
    /// Wall time, s (merged: the longest shard's).
    pub wall_s: f64,
    /// Runs per second of wall time.
    pub runs_per_s: f64,
    /// Threads.
    pub jobs: usize,
}
