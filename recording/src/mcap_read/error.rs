//! Why a recording could not be read ([`ReadError`]).

use std::path::PathBuf;

/// Why a recording could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not an MCAP file, or broken before its first message.
    #[error("{}: not a readable MCAP file: {detail}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// Why.
        detail: String,
    },
    /// An MCAP file, but not one of a puma-rt run.
    #[error("{}: {detail}", path.display())]
    NotARun {
        /// The file.
        path: PathBuf,
        /// What is missing.
        detail: String,
    },
}
