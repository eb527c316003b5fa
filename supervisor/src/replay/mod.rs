//! Reproducing a run from its recording alone (`docs/architecture.md`, "Replay and
//! re-simulation").
//!
//! - [`stream_replay`] (open loop): the recorded ticks and plant states, in order, into a fresh
//!   [`ControllerNode`] (the `on_state` the controller process runs), on exactly the states the
//!   recorded controller ran its law on (`/voltage`), and its commands compared with the
//!   recorded ones, bit for bit.
//! - [`stream_resim`] (closed loop): a fresh [`puma_plant::Plant`] and controller, in lock-step in this process
//!   (the code the processes run), with the recorded timing pattern imposed: the plant answers
//!   the ticks the recorded plant answered (skipped and merged ones are integrated over, as it
//!   did), applies a voltage exactly where the recorded plant applied one and holds the last
//!   one where it held, and the law runs on the states the recorded law ran on. The joint states
//!   are compared with the recorded ones, bit for bit. `ignore_timing` drops the pattern: every
//!   tick, every voltage on time (an in-process run over the same ticks).
//!
//! Both read the file once, front to back, and re-run it as it is read: memory is that of the
//! reader's window and of the physics, whatever the length of the recording (the series of the
//! figures are spilled to disk, the re-run's recording is written as it goes).
//!
//! Everything comes from the file: the effective configuration, the `--inject` faults, the
//! controller, the build that recorded it (`run` metadata), per tick the mode, the state and
//! the plant's decision (`/control`: `tick_mode`, `applied_voltage_seq`), and every sample
//! the controller published (`/voltage`). Only the ticks before the first gap of the recording
//! (records lost on the way) can be reproduced; a truncated file up to its last complete tick.
//!
//! Its files: `source` (what a re-run checks and needs of a recording: [`setup`], [`Source`]),
//! `open_loop` ([`stream_replay`], `replay.json`, in one pass over the file), `spill` (the
//! series of a figure kept on disk, [`Spill`], [`Series`]), `closed_loop` (`resim.json`, the
//! `run` metadata of the re-run's recording), `rerun` ([`stream_resim`]: the pass, the
//! re-run's recording written as it goes) and `lockstep` (the re-simulation, tick by tick).
//!
//! [`ControllerNode`]: puma_controller::ControllerNode

mod closed_loop;
mod lockstep;
mod open_loop;
mod rerun;
mod source;
mod spill;

use closed_loop::rerun_metadata;
pub use closed_loop::{plant_model, Imposed, ResimFile, TrackingPair};
pub use open_loop::{stream_replay, ReplayFile, Replayed};
pub use rerun::{stream_resim, Figure, ResimOptions, Resimulated};
pub use source::{setup, Extent, RerunOf, Setup, Source};
pub use spill::{Series, Spill};

use puma_recording::mcap_read::ReadError;
use puma_scenario::ScenarioError;
use puma_stack::inprocess::InprocessError;
use std::path::PathBuf;

/// Why a recording cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file could not be read as a run's recording.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// A recording without what a re-run needs.
    #[error("{}: {detail}", path.display())]
    NotReplayable {
        /// The file.
        path: PathBuf,
        /// What is missing, and what to do.
        detail: String,
    },
    /// The recorded configuration, or an override of it, is not a valid scenario.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The re-run could not be set up or stopped (a fault command, the reference, the plant).
    #[error("re-running {}: {source}", path.display())]
    Run {
        /// The file.
        path: PathBuf,
        /// Why.
        source: InprocessError,
    },
    /// What must hold before a re-run starts does not (`ResimOptions::prepare`).
    #[error(transparent)]
    Prepare(anyhow::Error),
}
