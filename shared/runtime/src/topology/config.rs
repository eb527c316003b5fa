//! The iceoryx2 configuration of the project's runs: the user's own root and prefix, no dead-node
//! cleanup as a side effect, and iceoryx2's global configuration made the project's.

use super::naming::{file_name, user_prefix};
use super::{TopologyError, PREFIX};
use iceoryx2::prelude::*;

pub(super) fn config_of(prefix: &FileName) -> Result<Config, TopologyError> {
    let root = crate::ipc_root::user_root()?;
    let text = root.to_string_lossy();
    let path = iceoryx2::prelude::Path::new(text.as_bytes()).map_err(|_| {
        TopologyError::Root(crate::ipc_root::RootError {
            path: root.to_path_buf(),
            problem: "is not a path iceoryx2 accepts".into(),
            fix: format!(
                "set {} to a short absolute path of plain characters",
                crate::ipc_root::ROOT_ENV
            ),
        })
    })?;
    let mut cfg = Config::default();
    cfg.global.set_root_path(&path);
    // Dead nodes are cleaned by the supervisor alone, at its start and when a peer dies
    // ([`scan_dead_nodes`]), never as a side effect of creating, opening or dropping: a
    // process killed in the middle of iceoryx2's cleanup of another node leaves that node
    // "being cleaned" for good, and with the whole group killed at once (plant and controller
    // seeing the supervisor die first) that happened (measured).
    cfg.global.node.cleanup_dead_nodes_on_creation = false;
    cfg.global.node.cleanup_dead_nodes_on_destruction = false;
    cfg.global.service.cleanup_dead_nodes_on_open = false;
    let mut project = cfg.clone();
    project.global.prefix = user_prefix(&file_name(PREFIX)?)?;
    install_global(root, &project);
    cfg.global.prefix = user_prefix(prefix)?;
    Ok(cfg)
}

/// Make `cfg` (the project's, in the user's root) iceoryx2's global configuration too: where
/// iceoryx2 cannot tell which configuration a resource belongs to (the cleanup of a dead node
/// whose details are gone), it falls back to the global one, and that must look in the user's
/// root with the user's prefix, not in `/tmp/iceoryx2/` with `iox2_`. iceoryx2 takes a global
/// configuration only from a file: `iceoryx2.toml` in the root.
fn install_global(root: &std::path::Path, cfg: &Config) {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let Ok(text) = toml::to_string(cfg) else {
            return;
        };
        let file = root.join(format!("iceoryx2-{}.toml", std::process::id()));
        if std::fs::write(&file, text).is_ok() {
            if let Ok(path) = FilePath::new(file.to_string_lossy().as_bytes()) {
                let _ = Config::setup_global_config_from_file(&path);
            }
            let _ = std::fs::remove_file(&file);
        }
    });
}

/// The project's iceoryx2 configuration: prefix [`PREFIX`] and the uid, in the user's own
/// root ([`crate::ipc_root::user_root`]).
pub fn config() -> Result<Config, TopologyError> {
    config_with_prefix(PREFIX)
}

/// iceoryx2's configuration with file-name prefix `prefix` (e.g. `b"pumabench_"`) and the uid,
/// in the user's own root.
pub fn config_with_prefix(prefix: &[u8]) -> Result<Config, TopologyError> {
    config_of(&file_name(prefix)?)
}

/// Quiet iceoryx2's own logger (its errors reach us as `Result`s).
pub fn quiet_iceoryx_logs() {
    set_log_level_from_env_or(LogLevel::Fatal);
}
