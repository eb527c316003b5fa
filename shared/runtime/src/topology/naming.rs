//! The names of a run's iceoryx2 resources: the project's file-name prefix and service
//! namespace, and the per-user prefix of its shared-memory files.

use super::TopologyError;
use iceoryx2::prelude::*;

/// The file-name prefix of every iceoryx2 resource of the project.
pub const PREFIX: &[u8] = b"puma_";

/// The service namespace of the project's runs: services are `puma/<run>/<name>`.
pub const NAMESPACE: &str = "puma";

pub(super) fn file_name(prefix: &[u8]) -> Result<FileName, TopologyError> {
    FileName::new(prefix)
        .map_err(|_| TopologyError::Name(String::from_utf8_lossy(prefix).into_owned()))
}

/// `prefix` followed by the user id and `_` (`puma_0_` for root): the names of a user's
/// shared-memory files never meet another user's.
pub(super) fn user_prefix(prefix: &FileName) -> Result<FileName, TopologyError> {
    let mut p = prefix.as_bytes().to_vec();
    p.extend_from_slice(format!("{}_", crate::ipc_root::uid()).as_bytes());
    file_name(&p)
}

/// The file-name prefix of the project's iceoryx2 resources for this user, as text
/// (`puma_0_` for root): what an external process (`puma_rt` in Python) sets as its prefix.
pub fn user_prefix_text() -> Result<String, TopologyError> {
    Ok(String::from_utf8_lossy(user_prefix(&file_name(PREFIX)?)?.as_bytes()).into_owned())
}
