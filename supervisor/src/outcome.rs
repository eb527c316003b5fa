//! How a run ended and who ran it: the outcome types of every mode (in-process, lock-step,
//! realtime), shared by the runners, the accountant, the recorder and the reports.

use puma_runtime::rt::RtGranted;
use serde::Serialize;

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "status", rename_all = "kebab-case")]
pub enum Outcome {
    /// Every tick ran.
    Completed,
    /// The run went to safe stop: V = 0 and brakes engaged.
    SafeStop {
        /// The tick at which it stopped.
        tick: u64,
        /// Why, in one line.
        reason: String,
    },
    /// SIGINT, SIGTERM or SIGHUP stopped the run in order.
    Interrupted {
        /// The tick at which it stopped.
        tick: u64,
        /// The signal number.
        signal: i32,
    },
}

/// Pids of the run's processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
pub struct Pids {
    /// The supervisor.
    pub supervisor: u32,
    /// The plant (0 if started by hand).
    pub plant: u32,
    /// The controller (0 if started by hand).
    pub controller: u32,
}

/// What the system granted each process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
pub struct RtByProcess {
    /// The supervisor.
    pub supervisor: RtGranted,
    /// The plant.
    pub plant: RtGranted,
    /// The controller.
    pub controller: RtGranted,
}
