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

/// A run that tracked: ok, and worst-joint RMS within the criterion.
pub fn tracks(r: &Row, tracking_rms_rad: f64) -> bool {
    r.status == Status::Ok && r.summary.is_some_and(|m| m.worst_rms() <= tracking_rms_rad)
}

/// Runs per second: `runs` over `wall_s` seconds (the one rule of `sweep.json`'s `runs_per_s`,
/// of a sweep and of a merge).
pub fn runs_per_s(runs: u64, wall_s: f64) -> f64 {
    runs as f64 / wall_s.max(1e-9)
}

/// `sweep.json`.
///
/// Its keys are a contract: new ones are added, none is renamed. Those added after the first
/// version (`build_id`, `git_revision`, `base_scenario_fingerprint`, `started_unix_s`,
/// `ended_unix_s`, `shards`, `unchecked`) are `None` or empty when read from an older file.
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
    /// Wall time, s: from the first run's start to the last run's end (merged: from the
    /// earliest shard's `started_unix_s` to the latest shard's `ended_unix_s`).
    pub wall_s: f64,
    /// Runs per second of wall time: `counts.all.runs / wall_s` (merged: all the rows over the
    /// merged span, whatever ran in parallel or one after the other).
    pub runs_per_s: f64,
    /// Threads.
    pub jobs: usize,
    /// The GNU build id of the executable that ran the rows (as `summary.json`'s; `unknown`:
    /// none): rows of one build id are bit-identical, of another need not be.
    #[serde(default)]
    pub build_id: Option<String>,
    /// The git revision of that build (`-dirty` with uncommitted changes).
    #[serde(default)]
    pub git_revision: Option<String>,
    /// A hash of the campaign's resolved base scenario (its effective TOML): the campaign's
    /// text names the base, this pins what it was.
    #[serde(default)]
    pub base_scenario_fingerprint: Option<String>,
    /// When the first run started, s since the Unix epoch (the machine's clock).
    #[serde(default)]
    pub started_unix_s: Option<f64>,
    /// When the last run ended, s since the Unix epoch.
    #[serde(default)]
    pub ended_unix_s: Option<f64>,
    /// Merged (`sweep-merge`): each shard's own figures, by shard index; empty otherwise.
    #[serde(default)]
    pub shards: Vec<ShardRun>,
    /// Merged: what the merge could not check, one sentence each (shards whose `sweep.json`
    /// was written before `build_id`, `base_scenario_fingerprint` or the start and end were
    /// recorded, or by an executable without a build id); empty: everything was checked.
    #[serde(default)]
    pub unchecked: Vec<String>,
}

/// One shard of a merge, as its own `sweep.json` gave it (`None`: a `sweep.json` written before
/// the key was recorded).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ShardRun {
    /// Its folder, as given to `sweep-merge`.
    pub dir: String,
    /// Which shard.
    pub shard: Shard,
    /// Its rows.
    pub rows: u64,
    /// Its wall time, s.
    pub wall_s: f64,
    /// Its runs per second.
    pub runs_per_s: f64,
    /// Its threads.
    pub jobs: usize,
    /// When its first run started, s since the Unix epoch.
    #[serde(default)]
    pub started_unix_s: Option<f64>,
    /// When its last run ended, s since the Unix epoch.
    #[serde(default)]
    pub ended_unix_s: Option<f64>,
    /// The build id that ran it.
    #[serde(default)]
    pub build_id: Option<String>,
    /// The fingerprint of its resolved base scenario.
    #[serde(default)]
    pub base_scenario_fingerprint: Option<String>,
}

/// The span of some shards: the earliest start and the latest end (s since the Unix epoch);
/// `None` for none, or if one of them did not record its start or end.
pub fn span(shards: &[ShardRun]) -> Option<(f64, f64)> {
    let mut it = shards.iter().map(|s| s.started_unix_s.zip(s.ended_unix_s));
    let first = it.next()??;
    it.try_fold(first, |(a, z), s| {
        let (b, y) = s?;
        Some((a.min(b), z.max(y)))
    })
}
