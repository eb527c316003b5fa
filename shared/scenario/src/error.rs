//! The two errors of scenario input: [`ScenarioError`] (a scenario file, or an override of one,
//! that cannot be used) and [`BadInput`] (any other bad input from the command line).

use std::path::PathBuf;

/// Bad input from the command line or a file that is not a scenario file (a flag, an address,
/// an output folder): the supervisor exits with status 2, as for a [`ScenarioError`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// A scenario file could not be used. Names the file, the key and what is accepted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("scenario {}: {key}: {message}", file.display())]
pub struct ScenarioError {
    /// The file.
    pub file: PathBuf,
    /// The key (dotted path), or `-` for the file as a whole.
    pub key: String,
    /// What is wrong and what is accepted.
    pub message: String,
}
