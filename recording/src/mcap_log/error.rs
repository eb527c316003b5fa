//! What can go wrong writing a recording, and how a recording that stopped reports it.

use serde::Serialize;
use std::path::{Path, PathBuf};

/// Why the log could not be written.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be created or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("{}: {source}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// Why.
        source: mcap::McapError,
    },
    /// A message could not be encoded.
    #[error("encoding a message: {0}")]
    Json(#[from] serde_json::Error),
    /// An earlier write failed: the recording stopped there.
    #[error("{}: the recording stopped at an earlier write error", path.display())]
    Stopped {
        /// The file.
        path: PathBuf,
    },
}

impl LogError {
    /// What went wrong, in the words of the operating system when it was an I/O error (e.g.
    /// "No space left on device (os error 28)").
    pub fn cause(&self) -> String {
        let io = match self {
            LogError::Io { source, .. } => Some(source),
            LogError::Mcap {
                source: mcap::McapError::Io(source),
                ..
            } => Some(source),
            _ => None,
        };
        match io {
            Some(e) => e.to_string(),
            None => self.to_string(),
        }
    }
}

/// How the recording stopped when a write failed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecorderFailure {
    /// Why (the operating system's words for an I/O error).
    pub error: String,
    /// The highest tick of a message in the file (0 if none).
    pub stopped_at_tick: u64,
    /// Its simulated time, s.
    pub stopped_at_s: f64,
    /// Records handed to the recorder after that point that are not in the file: the samples
    /// (tick, state, voltage) and log lines of the chunk that failed, those still waiting to be
    /// joined, and every record sent or queued afterwards.
    pub records_lost: u64,
}

impl RecorderFailure {
    pub(crate) fn new(e: &LogError, durable: &Durable, records_lost: u64) -> Self {
        let (tick, ns) = durable.last.unwrap_or((0, 0));
        RecorderFailure {
            error: e.cause(),
            stopped_at_tick: tick,
            stopped_at_s: ns as f64 * 1e-9,
            records_lost,
        }
    }

    /// The warning printed when it happens.
    pub(crate) fn announce(&self, path: &Path) {
        eprintln!("{}", self.warning(path));
    }

    /// The text of that warning, for the recording `path`.
    pub fn warning(&self, path: &Path) -> String {
        format!(
            "warning: cannot write {} at t = {:.3} s: {}; the recorder stops there, control goes on",
            path.display(),
            self.stopped_at_s,
            self.error
        )
    }
}

/// `recording` in `summary.json`: whether the recording holds the whole run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordingStatus {
    /// Every record reached a finished file: no write failed and nothing was dropped
    /// (`log_dropped` is 0).
    pub complete: bool,
    /// Where the recording stopped after a write failed: the simulated time (s) of the last
    /// message in the file (`null` if no write failed).
    pub stopped_at_s: Option<f64>,
    /// Its tick.
    pub stopped_at_tick: Option<u64>,
    /// The write error.
    pub error: Option<String>,
    /// Records not written after `stopped_at` (0 if no write failed; drops of a writer that
    /// fell behind are `log_dropped`).
    pub records_lost: u64,
}

impl RecordingStatus {
    /// The status of a recording that failed (or not) and lost `log_dropped` records on the way.
    pub fn of(failure: Option<&RecorderFailure>, log_dropped: u64) -> Self {
        RecordingStatus {
            complete: failure.is_none() && log_dropped == 0,
            stopped_at_s: failure.map(|f| f.stopped_at_s),
            stopped_at_tick: failure.map(|f| f.stopped_at_tick),
            error: failure.map(|f| f.error.clone()),
            records_lost: failure.map_or(0, |f| f.records_lost),
        }
    }
}

/// What of a recording is safely in its file: everything up to the last chunk closed and
/// handed to the kernel.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Durable {
    /// The highest tick and simulated time (ns) of a message in it.
    pub last: Option<(u64, u64)>,
    /// Messages in it.
    pub messages: u64,
}
