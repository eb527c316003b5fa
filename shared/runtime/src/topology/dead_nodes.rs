//! The dead-node scan: iceoryx2's cleanup of the nodes of killed runs, over the project's
//! prefixes, and what it leaves of a node it could not clean completely.

#[cfg(doc)]
use super::Topology;
use super::{config, config_with_prefix, Ipc, IpcSemaphore, SEMAPHORE_PREFIX};
use iceoryx2::prelude::*;

/// A dead node found by [`scan_dead_nodes`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeadNode {
    /// Its name (`"<role>/<run id>"`), if readable.
    pub name: Option<String>,
}

/// iceoryx2's dead-node scan over the project prefix: report every dead node and remove its
/// stale resources (iceoryx2's own cleanup; nothing is deleted by hand).
pub fn scan_dead_nodes() -> Vec<DeadNode> {
    // Without a usable root there is nothing of the user's to scan; creating the node reports
    // the root's problem.
    let mut dead = config()
        .map(|c| scan_dead_nodes_with(&c))
        .unwrap_or_default();
    // The nodes of the semaphore trigger (`event-semaphore` runs), under their own prefix.
    if let Ok(c) = config_with_prefix(SEMAPHORE_PREFIX) {
        dead.extend(scan_dead_nodes_of::<IpcSemaphore>(&c));
    }
    dead
}

/// [`scan_dead_nodes`] over the prefix of `cfg` (e.g. [`Topology::config`] of a topology with
/// a prefix of its own).
pub fn scan_dead_nodes_with(cfg: &Config) -> Vec<DeadNode> {
    scan_dead_nodes_of::<Ipc>(cfg)
}

/// [`scan_dead_nodes_with`] for the nodes of service type `S`.
pub fn scan_dead_nodes_of<S: iceoryx2::service::Service>(cfg: &Config) -> Vec<DeadNode> {
    use iceoryx2::node::NodeView;
    let mut dead = Vec::new();
    let _ = Node::<S>::list(cfg, |state| {
        if let NodeState::Dead(view) = state {
            let name = view.details().as_ref().map(|d| d.name().to_string());
            let id = view.id().value();
            match view.try_remove_stale_resources() {
                Err(iceoryx2::node::NodeCleanupFailure::AnotherInstanceIsCleaningUpTheNode) => {}
                _ => remove_dead_node_files(cfg, id),
            }
            dead.push(DeadNode { name });
        }
        CallbackProgression::Continue
    });
    dead
}

/// What iceoryx2's cleanup leaves of a dead node it could not clean completely (a process
/// killed while it opened its first services leaves a node whose details are gone, which
/// iceoryx2 then reports as dead forever): its directory and monitor files. Only for a node
/// iceoryx2 reported dead, i.e. whose process no longer holds its monitor lock.
fn remove_dead_node_files(cfg: &Config, id: u128) {
    let dir = std::path::PathBuf::from(cfg.global.node_dir().to_string());
    let id = id.to_string();
    let _ = std::fs::remove_dir_all(dir.join(&id));
    let monitor = format!(
        "{}{id}{}",
        String::from_utf8_lossy(cfg.global.prefix.as_bytes()),
        String::from_utf8_lossy(cfg.global.node.monitor_suffix.as_bytes())
    );
    for suffix in ["", "_context", "_owner_lock"] {
        let _ = std::fs::remove_file(dir.join(format!("{monitor}{suffix}")));
    }
}
