//! The closed-loop re-simulation ([`resim`]): what it compares (`resim.json`), what it
//! imposed of the recorded timing, and the recording of the re-run.

use super::lockstep::Lockstep;
use super::{ReplayError, RerunOf, Source};
use puma_model::{Puma560, N_JOINTS};
use puma_record::record::{RunRecord, TickRecord};
use puma_record::schedule::Schedule;
use serde::Serialize;
use std::collections::BTreeMap;

/// The recorded timing pattern a re-simulation imposes.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Imposed {
    /// States whose step held the last voltage (a deadline miss, a rejected voltage, or none
    /// yet): the recorded plant applied no new one.
    pub held_voltages: u64,
    /// Ticks up to the last one that have no state (skipped by the supervisor, or merged into
    /// the next step by the plant): integrated over.
    pub ticks_not_answered: u64,
    /// Answered states the recorded law never ran on (the controller was busy or stalled).
    pub states_without_law: u64,
    /// Commands a fault withheld.
    pub withheld: u64,
}

/// Tracking of the recorded run and of its re-run, over the same ticks.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TrackingPair {
    /// As recorded.
    pub recorded: puma_analysis::metrics::Tracking,
    /// As re-simulated.
    pub resim: puma_analysis::metrics::Tracking,
}

/// `resim.json`.
#[derive(Debug, Clone, Serialize)]
pub struct ResimFile {
    /// Every re-simulated joint state (q and qd) equals the recorded one, bit for bit.
    pub identical: bool,
    /// Recorded states compared.
    pub ticks: u64,
    /// The first tick whose state differs (null: none).
    pub first_divergent_tick: Option<u64>,
    /// Largest |re-simulated - recorded| position per joint, rad.
    pub max_abs_dq_rad: [f64; N_JOINTS],
    /// Largest |re-simulated - recorded| velocity per joint, rad/s.
    pub max_abs_dqd_rad_s: [f64; N_JOINTS],
    /// The recorded timing pattern was dropped (`--ignore-timing`).
    pub ignore_timing: bool,
    /// The timing pattern imposed (zeros with `--ignore-timing`).
    pub imposed: Imposed,
    /// Tracking error of both, over the compared ticks.
    pub tracking: TrackingPair,
    /// The recording of the re-run (null: not written).
    pub resim_mcap: Option<String>,
    /// What was re-run, from which recording, by which build.
    #[serde(flatten)]
    pub source: RerunOf,
}

/// What [`resim`] found: the comparison and the re-run's record.
pub struct Resimulated {
    /// The comparison (`resim_mcap` still empty).
    pub file: ResimFile,
    /// The re-run, tick by tick (the same ticks as the recording with the pattern imposed,
    /// every tick without).
    pub record: RunRecord,
    /// The ticks the recorded plant never answered, imposed: (first tick, count).
    pub not_answered: Vec<(u64, u64)>,
}

impl Resimulated {
    /// The `/log` lines of the re-run's recording: the fault lines of `schedule`, and one per
    /// run of ticks the recorded plant never answered (so that reading the file back tells
    /// them from a loss).
    pub fn log_lines(&self, schedule: &Schedule) -> Vec<(u64, puma_record::log::LogRecord)> {
        use puma_record::log::{Level, LogRecord};
        let mut lines = schedule.log.clone();
        for &(first, count) in &self.not_answered {
            lines.push((
                first,
                LogRecord::Message {
                    tick: first,
                    level: Level::Info,
                    text: format!(
                        "{}{count} tick(s) from tick {first}",
                        puma_recording::mcap_read::NOT_ANSWERED_LINE
                    ),
                    flush: false,
                },
            ));
        }
        lines.sort_by_key(|(t, _)| *t);
        lines
    }
}

/// Re-simulate plant and controller from the recorded configuration, in lock-step, with the
/// recorded timing pattern imposed (or not), and compare the joint states.
pub fn resim(
    src: &Source,
    ignore_timing: bool,
    overrides: &[String],
) -> Result<Resimulated, ReplayError> {
    let mut run = Lockstep::start(src, ignore_timing)?;
    for k in run.ticks_to_run() {
        if !run.step(k)? {
            break;
        }
    }
    Ok(run.finish(overrides))
}

/// The ticks of `r` that the recording has (tracking compared over the same ticks).
pub(super) fn only(r: &RunRecord, keep: &BTreeMap<u64, &TickRecord>) -> RunRecord {
    RunRecord {
        meta: r.meta.clone(),
        ticks: r
            .ticks
            .iter()
            .filter(|t| keep.contains_key(&t.tick.seq))
            .copied()
            .collect(),
    }
}

/// The `run` metadata of a re-run's recording: the recorded run's, with what changed.
pub fn resim_metadata(src: &Source, ignore_timing: bool) -> BTreeMap<String, String> {
    let mut m = src.run.metadata.clone();
    let mut put = |k: &str, v: String| {
        m.insert(k.to_string(), v);
    };
    put(
        "mode",
        if ignore_timing { "resim-free" } else { "resim" }.into(),
    );
    put("resim_of", src.path.display().to_string());
    put("effective_config", src.scenario.effective_toml());
    put("scenario_toml", src.scenario.source.clone());
    put("controller", src.controller.kind().name().to_string());
    put("seed", src.scenario.seed.to_string());
    put(
        "build_id",
        puma_runtime::system::build_id().unwrap_or_else(|| "unknown".into()),
    );
    put("git_revision", puma_messages::GIT_REVISION.to_string());
    put(
        "replay_format",
        puma_recording::mcap_log::REPLAY_FORMAT.to_string(),
    );
    put("started_utc", crate::output::utc_stamp());
    put("ticks_scheduled", (src.last_tick + 1).to_string());
    m.remove("run_id");
    m.remove("rt_requested");
    m
}

/// The plant model of the recorded run's scenario (for the figures).
pub fn plant_model(src: &Source) -> Puma560 {
    src.scenario.plant_dynamics().model
}
