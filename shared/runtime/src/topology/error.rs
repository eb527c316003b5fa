//! [`TopologyError`]: why the topology could not be set up, with the likely cause and fix of
//! an iceoryx2 error.

use super::PREFIX;

/// Why the topology could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum TopologyError {
    /// A name is not valid for iceoryx2.
    #[error("invalid iceoryx2 name {0:?}")]
    Name(String),
    /// The user's iceoryx2 root cannot be used.
    #[error(transparent)]
    Root(#[from] crate::ipc_root::RootError),
    /// iceoryx2 refused.
    #[error("iceoryx2: {what}: {detail}{}", hint_text(.what, .detail))]
    Iceoryx {
        /// The operation (names the node or service).
        what: String,
        /// The error.
        detail: String,
    },
}

impl TopologyError {
    /// `map_err` adapter for an iceoryx2 error of operation `what`. `what` becomes a `String`
    /// only on error, so `.map_err(TopologyError::iceoryx("receive"))` costs nothing on a hot path.
    pub fn iceoryx<E: core::fmt::Debug, W: Into<String>>(what: W) -> impl FnOnce(E) -> Self {
        move |e| TopologyError::Iceoryx {
            what: what.into(),
            detail: format!("{e:?}"),
        }
    }

    /// What probably caused an iceoryx2 error and how to fix it (`None` for other errors).
    pub fn hint(&self) -> Option<String> {
        match self {
            TopologyError::Iceoryx { what, detail } => hint(what, detail),
            _ => None,
        }
    }
}

fn hint_text(what: &str, detail: &str) -> String {
    hint(what, detail)
        .map(|h| format!(" ({h})"))
        .unwrap_or_default()
}

/// The likely cause and fix of iceoryx2 error `detail` (its `Debug` text) in operation `what`.
fn hint(what: &str, detail: &str) -> Option<String> {
    let root = crate::ipc_root::root_candidate();
    let root = root.display();
    let uid = crate::ipc_root::uid();
    let shm = format!("/dev/shm/{}{uid}_*", String::from_utf8_lossy(PREFIX));
    let has = |k: &str| detail.contains(k);
    let h = if has("ExceedsMax") || has("DoesNotSupportRequestedAmountOf") {
        "the service admits only the processes of its run, and they are all there: a second \
         plant or controller was started for this run, or a stray process tried to join it"
            .to_string()
    } else if has("InsufficientPermissions") {
        format!(
            "a file of it is not yours: the iceoryx2 root {root} and {shm} must belong to you \
             (uid {uid}); another user's files are never opened, so check PUMA_IPC_ROOT"
        )
    } else if has("Incompatible") || has("VersionMismatch") || has("InvalidTypeDefinition") {
        "the processes come from different builds of puma-rt: rebuild the workspace \
         (cargo build --release) and start every process from the same target directory"
            .to_string()
    } else if has("DoesNotExist") {
        "nothing created it: the supervisor of this run id is not running (or has ended); \
         check the run id it printed"
            .to_string()
    } else if has("IsMarkedForDestruction") || has("HangsInCreation") || has("Corrupted") {
        format!(
            "a killed run left it half made or half removed; the next run's start-up cleanup \
             removes it, so run again (or, with no run of yours going, remove {root} and {shm})"
        )
    } else if has("InternalError") || has("InternalFailure") || has("UnableToCreate") {
        format!(
            "check that the iceoryx2 root {root} is yours and writable and that /dev/shm has \
             room (df -h /dev/shm); with no run of yours going, removing {root} and {shm} \
             starts afresh"
        )
    } else {
        return None;
    };
    let _ = what;
    Some(h)
}

pub(super) fn ice<E: core::fmt::Debug, W: Into<String>>(
    what: W,
) -> impl FnOnce(E) -> TopologyError {
    TopologyError::iceoryx(what)
}
