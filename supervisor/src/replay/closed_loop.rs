//! The closed-loop re-simulation ([`super::stream_resim`]): what it compares (`resim.json`),
//! what it imposed of the recorded timing, and the `run` metadata of the re-run's recording.

use super::{RerunOf, Source};
use puma_model::{Puma560, N_JOINTS};
use puma_scenario::{ControllerChoice, Scenario};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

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

/// The `run` metadata of a re-run's recording: the recorded run's (`recorded`, of the file
/// `path`), with what changed: the configuration `scenario`, the law `controller`, the ticks
/// 0 to `last_tick`.
pub(super) fn rerun_metadata(
    recorded: &BTreeMap<String, String>,
    path: &Path,
    scenario: &Scenario,
    controller: ControllerChoice,
    last_tick: u64,
    ignore_timing: bool,
) -> BTreeMap<String, String> {
    let mut m = recorded.clone();
    let mut put = |k: &str, v: String| {
        m.insert(k.to_string(), v);
    };
    put(
        "mode",
        if ignore_timing { "resim-free" } else { "resim" }.into(),
    );
    put("resim_of", path.display().to_string());
    put("effective_config", scenario.effective_toml());
    put("scenario_toml", scenario.source.clone());
    put("controller", controller.kind().name().to_string());
    put("seed", scenario.seed.to_string());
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
    put("ticks_scheduled", (last_tick + 1).to_string());
    m.remove("run_id");
    m.remove("rt_requested");
    m
}

/// The plant model of the recorded run's scenario (for the figures).
pub fn plant_model(src: &Source) -> Puma560 {
    src.scenario.plant_dynamics().model
}
