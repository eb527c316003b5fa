//! The iceoryx2 nodes of a run's processes: one per process, `"<role>/<run id>"`, its shared
//! node counter made owner-only.

use super::error::ice;
#[cfg(doc)]
use super::IpcSemaphore;
use super::{Ipc, Role, Topology, TopologyError};
use iceoryx2::prelude::*;

impl Topology {
    /// Create the node of `role` (signal handling is the binary's own).
    pub fn node(&self, role: Role) -> Result<Node<Ipc>, TopologyError> {
        self.create_node(self.node_name(role))
    }

    /// Create a node `"<who>/<run id>"` that is none of the [`Role`]s (e.g. a benchmark's).
    pub fn named_node(&self, who: &str) -> Result<Node<Ipc>, TopologyError> {
        self.create_node(format!("{who}/{}", self.run_id))
    }

    /// [`Topology::named_node`] of service type `S` (e.g. [`IpcSemaphore`], in a topology with
    /// a prefix of its own: the two types' nodes and services must never meet).
    pub fn named_node_of<S: iceoryx2::service::Service>(
        &self,
        who: &str,
    ) -> Result<Node<S>, TopologyError> {
        self.create_node(format!("{who}/{}", self.run_id))
    }

    fn create_node<S: iceoryx2::service::Service>(
        &self,
        name: String,
    ) -> Result<Node<S>, TopologyError> {
        create_node_in(name, &self.config()?)
    }
}

/// Create node `name` of service type `S` in `cfg` (signal handling is the binary's own).
pub(super) fn create_node_in<S: iceoryx2::service::Service>(
    name: String,
    cfg: &Config,
) -> Result<Node<S>, TopologyError> {
    let node_name = NodeName::new(&name).map_err(|_| TopologyError::Name(name.clone()))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(ice(format!(
            "creating node {name} (iceoryx2 root {})",
            cfg.global.root_path()
        )))?;
    restrict_global_segment(&cfg.global.prefix);
    Ok(node)
}

/// iceoryx2 makes its node counter (`/dev/shm/<prefix>..._node.<version>.global_mgmt`, 16
/// bytes) readable and writable by everyone, for users sharing a prefix. A prefix here is one
/// user's own, so it is made owner-only like every other file of a run.
fn restrict_global_segment(prefix: &FileName) {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let Ok(dir) = std::fs::read_dir("/dev/shm") else {
        return;
    };
    let prefix = prefix.as_bytes();
    for entry in dir.flatten() {
        let name = entry.file_name();
        let name = name.as_encoded_bytes();
        if !name.starts_with(prefix) || !name.ends_with(b".global_mgmt") {
            continue;
        }
        let Ok(meta) = entry.metadata() else { continue };
        if meta.uid() == crate::ipc_root::uid() && meta.mode() & 0o077 != 0 {
            let _ = std::fs::set_permissions(entry.path(), std::fs::Permissions::from_mode(0o600));
        }
    }
}
