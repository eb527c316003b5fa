//! [`IpcError`], and the error constructors of the measured paths.

use puma_runtime::topology::TopologyError;

/// Why a measurement failed.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// The options cannot be run.
    #[error("invalid IPC benchmark options: {0}")]
    Options(String),
    /// iceoryx2 refused an operation (or a name).
    #[error(transparent)]
    Topology(#[from] TopologyError),
    /// A system call failed.
    #[error("{what}: {source}")]
    Io {
        /// The operation.
        what: String,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// The peer did not answer in time.
    #[error("timed out: {0}")]
    Timeout(String),
    /// The echo process failed, exited early or had to be killed.
    #[error("the echo process failed: {0}")]
    Echo(String),
    /// A message that does not fit the protocol.
    #[error("protocol violation: {0}")]
    Protocol(String),
    /// The echo process's command line is invalid.
    #[error("invalid echo arguments: {0}")]
    Args(String),
}

// Both build their message only on error: they sit on the measured paths.
pub(super) fn ice<E: core::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> IpcError {
    move |e| TopologyError::iceoryx(what)(e).into()
}

pub(super) fn io_err(what: &'static str) -> impl FnOnce(std::io::Error) -> IpcError {
    move |source| IpcError::Io {
        what: what.into(),
        source,
    }
}
