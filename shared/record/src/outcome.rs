//! How a run ended and who ran it: the outcome types of every mode (in-process, lock-step,
//! realtime), shared by the runners, the accountant, the recorder and the reports.

use puma_messages::RtGranted;
use serde::Serialize;

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "status", rename_all = "kebab-case")]
pub enum Outcome {
    /// Every tick ran.
    Completed,
    /// The run went to safe stop: the controller is stopped and the plant is asked to set
    /// V = 0 and engage its brakes (`plant` says whether it did).
    SafeStop {
        /// The tick at which it stopped.
        tick: u64,
        /// Why, in one line.
        reason: String,
        /// What the plant did about it.
        plant: PlantAtStop,
    },
    /// SIGINT, SIGTERM or SIGHUP stopped the run in order.
    Interrupted {
        /// The tick at which it stopped.
        tick: u64,
        /// The signal number.
        signal: i32,
    },
}

/// What the plant did at a safe stop: only the plant can set V = 0 and engage its brakes, so
/// only its own confirmation (a state with `STATE_FLAG_BRAKED`) says they are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlantAtStop {
    /// It confirmed V = 0 and its brakes.
    Braked,
    /// It was alive but did not confirm (yet).
    Unconfirmed,
    /// Its process was dead: nothing applies voltages, nothing engages brakes.
    Dead,
}

impl PlantAtStop {
    /// What it means, for the safe-stop line (after the reason).
    pub fn consequence(self) -> &'static str {
        match self {
            PlantAtStop::Braked => "the plant set V = 0 and engaged its brakes",
            PlantAtStop::Unconfirmed => "the plant did not confirm V = 0 and its brakes",
            PlantAtStop::Dead => {
                "nothing applies voltages any more (a real arm would need its hardware brakes); controller stopped"
            }
        }
    }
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
