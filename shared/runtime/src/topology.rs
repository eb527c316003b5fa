//! The one place that defines the IPC topology of a run: the iceoryx2 configuration, node names
//! and every service with its properties, so creator and openers always agree.
//!
//! | service | payload | publisher -> subscribers |
//! |---|---|---|
//! | `puma/<run>/tick` | [`Tick`] | supervisor -> plant, controller |
//! | `puma/<run>/state` | [`State`] | plant -> controller, supervisor |
//! | `puma/<run>/voltage` | [`Voltage`] | controller -> plant, supervisor |
//! | `puma/<run>/disturbance` | [`DisturbanceCommand`] | supervisor -> plant |
//! | `puma/<run>/plant-fault` | [`PlantFault`] | supervisor -> plant |
//! | `puma/<run>/controller-fault` | [`ControllerFault`] | supervisor -> controller |
//! | `puma/<run>/plant/wake` (event) | | supervisor, controller -> plant |
//! | `puma/<run>/controller/wake` (event) | | plant, supervisor -> controller |
//! | `puma/<run>/supervisor/wake` (event) | | controller, plant -> supervisor |
//!
//! (The recorder is fed by the supervisor's loop, not by services of its own.) Every service
//! admits exactly the publishers, subscribers, notifiers, listeners and nodes of this table
//! ([`ServiceLimits`]), so no other process, of this user or another, can publish a tick or a
//! voltage into a running stack: a second one is refused by iceoryx2.
//!
//! One project prefix (`puma_` and the uid) for every run of a user, in that user's own
//! iceoryx2 root ([`crate::ipc_root`]), so start-up cleanup sees the nodes of the user's killed
//! runs; the per-run id goes into the service and node names, so two runs never see each other.
//!
//! Other users of the same plumbing (the IPC benchmark of `puma-bench`) build their topology
//! with [`Topology::builder`]: their own file-name prefix and service namespace, and services of
//! their own payloads and properties ([`Topology::pubsub_service`], [`Topology::event_service`]),
//! made by the same code as the services of the roles.

pub use crate::semaphore_service::IpcSemaphore;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::notifier::NotifierNotifyError;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use puma_messages::{ControllerFault, DisturbanceCommand, PlantFault, State, Tick, Voltage};
use puma_scenario::Handoff;
use std::time::Duration;

/// The iceoryx2 service variant (inter-process).
pub type Ipc = ipc::Service;

/// The file-name prefix of every iceoryx2 resource of the project.
pub const PREFIX: &[u8] = b"puma_";

/// Largest subscriber buffer a service allows (the logger's).
pub const MAX_BUFFER: usize = 1024;
/// Buffer of the real-time subscribers.
pub const RT_BUFFER: usize = 8;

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

fn ice<E: core::fmt::Debug, W: Into<String>>(what: W) -> impl FnOnce(E) -> TopologyError {
    TopologyError::iceoryx(what)
}

fn file_name(prefix: &[u8]) -> Result<FileName, TopologyError> {
    FileName::new(prefix)
        .map_err(|_| TopologyError::Name(String::from_utf8_lossy(prefix).into_owned()))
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

/// `prefix` followed by the user id and `_` (`puma_0_` for root): the names of a user's
/// shared-memory files never meet another user's.
fn user_prefix(prefix: &FileName) -> Result<FileName, TopologyError> {
    let mut p = prefix.as_bytes().to_vec();
    p.extend_from_slice(format!("{}_", crate::ipc_root::uid()).as_bytes());
    file_name(&p)
}

/// The file-name prefix of the project's iceoryx2 resources for this user, as text
/// (`puma_0_` for root): what an external process (`puma_rt` in Python) sets as its prefix.
pub fn user_prefix_text() -> Result<String, TopologyError> {
    Ok(String::from_utf8_lossy(user_prefix(&file_name(PREFIX)?)?.as_bytes()).into_owned())
}

fn config_of(prefix: &FileName) -> Result<Config, TopologyError> {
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

pub use puma_messages::Role;

/// The service namespace of the project's runs: services are `puma/<run>/<name>`.
pub const NAMESPACE: &str = "puma";

/// The services of one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topology {
    prefix: FileName,
    namespace: String,
    run_id: String,
    /// Open the role services, never create them ([`Topology::joining`]).
    join_only: bool,
}

/// Builds a [`Topology`] with another prefix or namespace than the project's (iceoryx2 style:
/// `Topology::builder().prefix(b"pumabench_").namespace("pumabench/ipc").run_id(id).create()`).
#[derive(Debug, Clone)]
pub struct TopologyBuilder {
    prefix: Vec<u8>,
    namespace: String,
    run_id: Option<String>,
}

impl TopologyBuilder {
    /// The iceoryx2 file-name prefix of every resource (default [`PREFIX`]). A prefix of its own
    /// keeps a topology's nodes out of the project's dead-node scans and vice versa.
    pub fn prefix(mut self, prefix: &[u8]) -> Self {
        self.prefix = prefix.to_vec();
        self
    }

    /// The first part of every service name, `<namespace>/<run>/<name>` (default [`NAMESPACE`]).
    pub fn namespace(mut self, namespace: &str) -> Self {
        self.namespace = namespace.to_string();
        self
    }

    /// The run id (default: [`Topology::fresh_run_id`]).
    pub fn run_id(mut self, run_id: &str) -> Self {
        self.run_id = Some(run_id.to_string());
        self
    }

    /// The topology, once the prefix is a valid file name and the names valid service names.
    pub fn create(self) -> Result<Topology, TopologyError> {
        let topo = Topology {
            prefix: file_name(&self.prefix)?,
            namespace: self.namespace,
            run_id: self.run_id.unwrap_or_else(Topology::fresh_run_id),
            join_only: false,
        };
        topo.service_name("x")?;
        Ok(topo)
    }
}

/// Publish-subscribe service of payload `T`.
pub type PubSub<T> = publish_subscribe::PortFactory<Ipc, T, ()>;
/// Event service.
pub type EventService = event::PortFactory<Ipc>;
/// A publisher of `T`.
pub type Pub<T> = Publisher<Ipc, T, ()>;
/// A subscriber of `T`.
pub type Sub<T> = Subscriber<Ipc, T, ()>;

/// How [`Topology::pubsub_service`] and [`Topology::event_service`] come by a service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Create it; fails if it exists.
    Create,
    /// Open it; fails if it does not exist or lacks the properties asked for.
    Open,
    /// Open it, or create it if it does not exist (the services of the roles).
    OpenOrCreate,
}

/// The properties of a publish-subscribe service: what its creator sets and what an opener
/// requires of an existing one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PubSubSpec {
    /// Publishers at most.
    pub max_publishers: usize,
    /// Subscribers at most.
    pub max_subscribers: usize,
    /// Nodes that may open the service at most.
    pub max_nodes: usize,
    /// Samples a late subscriber receives.
    pub history_size: usize,
    /// Largest subscriber buffer.
    pub subscriber_max_buffer_size: usize,
    /// Samples a subscriber may hold at once.
    pub subscriber_max_borrowed_samples: usize,
    /// A full subscriber buffer drops its oldest sample instead of blocking the publisher.
    pub safe_overflow: bool,
}

impl PubSubSpec {
    /// The properties every service of a run's roles shares; the counts are each service's own
    /// ([`ServiceLimits`]).
    pub const ROLE: PubSubSpec = PubSubSpec {
        max_publishers: 1,
        max_subscribers: 2,
        max_nodes: 3,
        history_size: 1,
        subscriber_max_buffer_size: MAX_BUFFER,
        subscriber_max_borrowed_samples: 2,
        safe_overflow: true,
    };

    /// [`PubSubSpec::ROLE`] admitting exactly the ports and nodes of `limits`.
    pub const fn role(limits: ServiceLimits) -> PubSubSpec {
        PubSubSpec {
            max_publishers: limits.writers,
            max_subscribers: limits.readers,
            max_nodes: limits.nodes,
            ..PubSubSpec::ROLE
        }
    }
}

/// Who may use a service of a run: publishers (notifiers), subscribers (listeners) and the nodes
/// that open it — exactly the processes of the table in the module documentation, no more.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceLimits {
    /// Publishers, or notifiers of an event.
    pub writers: usize,
    /// Subscribers, or listeners of an event.
    pub readers: usize,
    /// Nodes that open the service (each process of the run has one).
    pub nodes: usize,
}

impl ServiceLimits {
    const fn of(writers: usize, readers: usize, nodes: usize) -> Self {
        ServiceLimits {
            writers,
            readers,
            nodes,
        }
    }

    /// `tick`: the supervisor publishes; plant and controller read.
    pub const TICK: Self = Self::of(1, 2, 3);
    /// `state`: the plant publishes; controller and supervisor read.
    pub const STATE: Self = Self::of(1, 2, 3);
    /// `voltage`: the controller publishes; plant and supervisor read.
    pub const VOLTAGE: Self = Self::of(1, 2, 3);
    /// `disturbance`: supervisor to plant.
    pub const DISTURBANCE: Self = Self::of(1, 1, 2);
    /// `plant-fault`: supervisor to plant.
    pub const PLANT_FAULT: Self = Self::of(1, 1, 2);
    /// `controller-fault`: supervisor to controller.
    pub const CONTROLLER_FAULT: Self = Self::of(1, 1, 2);
    /// A wake-up: the two other processes notify, its owner listens; all three open it.
    pub const WAKE: Self = Self::of(2, 1, 3);
}

/// The properties of an event service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EventSpec {
    /// Notifiers at most.
    pub max_notifiers: usize,
    /// Listeners at most.
    pub max_listeners: usize,
    /// Nodes that may open the service at most.
    pub max_nodes: usize,
    /// Largest event id; `None`: iceoryx2's default.
    pub event_id_max_value: Option<usize>,
}

impl EventSpec {
    /// The wake-up events of a run's roles ([`ServiceLimits::WAKE`]).
    pub const WAKE: EventSpec = EventSpec {
        // Only the default event id is used; a small id range keeps every wake-up from
        // scanning 256 counters (measured: ~2 us less per wake on this VM).
        event_id_max_value: Some(1),
        max_notifiers: ServiceLimits::WAKE.writers,
        max_listeners: ServiceLimits::WAKE.readers,
        max_nodes: ServiceLimits::WAKE.nodes,
    };
}

/// Who an event service wakes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// The plant.
    Plant,
    /// The controller.
    Controller,
    /// The supervisor.
    Supervisor,
}

impl Wake {
    /// The service name's suffix: `<run>/plant/wake`, ...
    pub fn suffix(self) -> &'static str {
        match self {
            Wake::Plant => "plant/wake",
            Wake::Controller => "controller/wake",
            Wake::Supervisor => "supervisor/wake",
        }
    }
}

/// The file-name prefix of the wake-up events of a run in [`Handoff::EventSemaphore`] (and the
/// uid): services of the semaphore service type must never meet the project's others.
pub const SEMAPHORE_PREFIX: &[u8] = b"pumasem_";

/// What a process's wake-up events are made on ([`Topology::trigger`]).
pub enum Trigger {
    /// iceoryx2's default trigger (a Unix datagram socket), on the process's own node.
    Socket,
    /// A POSIX semaphore in shared memory, on a node of [`IpcSemaphore`] (kept as long as the
    /// process's ports).
    Semaphore(Node<IpcSemaphore>),
}

/// The listener of a wake-up event, of either trigger.
pub enum WakeListener {
    /// Socket trigger.
    Socket(Listener<Ipc>),
    /// Semaphore trigger.
    Semaphore(Listener<IpcSemaphore>),
}

impl WakeListener {
    /// Wait up to `timeout` for a notification; how many came (0: the timeout). (Not for the
    /// semaphore trigger at SCHED_FIFO: see [`WakeListener::wait`].)
    #[inline]
    pub fn timed_wait(&self, timeout: Duration) -> Result<usize, ListenerWaitError> {
        let mut n = 0;
        match self {
            WakeListener::Socket(l) => l.timed_wait(|_| n += 1, timeout)?,
            WakeListener::Semaphore(l) => l.timed_wait(|_| n += 1, timeout)?,
        };
        Ok(n)
    }

    /// Wait for a notification, with `timeout` where the trigger has a real timed wait (the
    /// socket: its receive timeout); how many came. The semaphore trigger blocks in `sem_wait`
    /// (a futex) without a timeout: its timed wait in iceoryx2 0.10 is an adaptive loop of
    /// 10 000 `sched_yield`s and then sleeps, which at SCHED_FIFO keeps every lower-priority
    /// process of its core from running (measured: a realtime run stopped at tick 22). A run
    /// with that trigger is realtime only, and there every process is notified every tick, so
    /// a lost notification costs one tick, not the run.
    #[inline]
    pub fn wait(&self, timeout: Duration) -> Result<usize, ListenerWaitError> {
        match self {
            WakeListener::Socket(_) => self.timed_wait(timeout),
            WakeListener::Semaphore(l) => {
                let mut n = 0;
                l.blocking_wait(|_| n += 1)?;
                Ok(n)
            }
        }
    }

    /// Take the notifications that are there, without waiting; how many.
    #[inline]
    pub fn try_wait(&self) -> Result<usize, ListenerWaitError> {
        let mut n = 0;
        match self {
            WakeListener::Socket(l) => l.try_wait(|_| n += 1)?,
            WakeListener::Semaphore(l) => l.try_wait(|_| n += 1)?,
        };
        Ok(n)
    }
}

/// A notifier of a wake-up event, of either trigger.
pub enum WakeNotifier {
    /// Socket trigger.
    Socket(Notifier<Ipc>),
    /// Semaphore trigger.
    Semaphore(Notifier<IpcSemaphore>),
}

impl WakeNotifier {
    /// Wake the listener; how many listeners were notified.
    #[inline]
    pub fn notify(&self) -> Result<usize, NotifierNotifyError> {
        match self {
            WakeNotifier::Socket(n) => n.notify(),
            WakeNotifier::Semaphore(n) => n.notify(),
        }
    }
}

impl Topology {
    /// The topology of run `run_id` (letters, digits, `-`), with the project's prefix and
    /// namespace.
    pub fn new(run_id: &str) -> Self {
        Topology {
            prefix: file_name(PREFIX).expect("valid prefix"),
            namespace: NAMESPACE.to_string(),
            run_id: run_id.to_string(),
            join_only: false,
        }
    }

    /// This topology for a process that joins a run (plant, controller): it opens the role
    /// services the supervisor created and never creates one, so a process started for a run
    /// that does not exist (a wrong run id, another user's root) fails instead of waiting in a
    /// run of its own.
    pub fn joining(mut self) -> Self {
        self.join_only = true;
        self
    }

    fn role_access(&self) -> Access {
        if self.join_only {
            Access::Open
        } else {
            Access::OpenOrCreate
        }
    }

    /// A topology with another prefix or namespace (see [`TopologyBuilder`]).
    pub fn builder() -> TopologyBuilder {
        TopologyBuilder {
            prefix: PREFIX.to_vec(),
            namespace: NAMESPACE.to_string(),
            run_id: None,
        }
    }

    /// The iceoryx2 configuration of this topology (its prefix and the uid, the user's root).
    pub fn config(&self) -> Result<Config, TopologyError> {
        config_of(&self.prefix)
    }

    /// A fresh run id: pid and time.
    pub fn fresh_run_id() -> String {
        format!(
            "{}-{:x}",
            std::process::id(),
            crate::clock::monotonic_ns() ^ (std::process::id() as u64).rotate_left(40)
        )
    }

    /// The run id.
    pub fn run_id(&self) -> &str {
        &self.run_id
    }

    /// What every service name of this run starts with, `<namespace>/<run id>` (the services
    /// are `<this>/tick`, `<this>/plant/wake`, ...).
    pub fn service_prefix(&self) -> String {
        format!("{}/{}", self.namespace, self.run_id)
    }

    /// The node name of `role` in this run.
    pub fn node_name(&self, role: Role) -> String {
        format!("{}/{}", role.name(), self.run_id)
    }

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
fn create_node_in<S: iceoryx2::service::Service>(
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

impl Topology {
    fn service_name(&self, suffix: &str) -> Result<ServiceName, TopologyError> {
        let s = format!("{}/{}/{suffix}", self.namespace, self.run_id);
        ServiceName::new(&s).map_err(|_| TopologyError::Name(s))
    }

    fn pubsub<T: core::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        node: &Node<Ipc>,
        suffix: &str,
        limits: ServiceLimits,
    ) -> Result<PubSub<T>, TopologyError> {
        self.pubsub_service(node, suffix, &PubSubSpec::role(limits), self.role_access())
    }

    /// The publish-subscribe service `<namespace>/<run>/<suffix>` of payload `T` with the
    /// properties `spec` (the role services: [`PubSubSpec::role`], [`Access::OpenOrCreate`]).
    pub fn pubsub_service<
        T: core::fmt::Debug + ZeroCopySend + 'static,
        S: iceoryx2::service::Service,
    >(
        &self,
        node: &Node<S>,
        suffix: &str,
        spec: &PubSubSpec,
        access: Access,
    ) -> Result<publish_subscribe::PortFactory<S, T, ()>, TopologyError> {
        let name = self.service_name(suffix)?;
        let b = node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(spec.max_publishers)
            .max_subscribers(spec.max_subscribers)
            .max_nodes(spec.max_nodes)
            .history_size(spec.history_size)
            .subscriber_max_buffer_size(spec.subscriber_max_buffer_size)
            .subscriber_max_borrowed_samples(spec.subscriber_max_borrowed_samples)
            .enable_safe_overflow(spec.safe_overflow);
        let what = access.what(&name);
        match access {
            Access::Create => b.create().map_err(ice(what)),
            Access::Open => b.open().map_err(ice(what)),
            Access::OpenOrCreate => b.open_or_create().map_err(ice(what)),
        }
    }

    /// The event service `<namespace>/<run>/<suffix>` with the properties `spec` (the wake-ups
    /// of the roles: [`EventSpec::WAKE`], [`Access::OpenOrCreate`]).
    pub fn event_service<S: iceoryx2::service::Service>(
        &self,
        node: &Node<S>,
        suffix: &str,
        spec: &EventSpec,
        access: Access,
    ) -> Result<event::PortFactory<S>, TopologyError> {
        let name = self.service_name(suffix)?;
        let mut b = node
            .service_builder(&name)
            .event()
            .max_notifiers(spec.max_notifiers)
            .max_listeners(spec.max_listeners)
            .max_nodes(spec.max_nodes);
        if let Some(v) = spec.event_id_max_value {
            b = b.event_id_max_value(v);
        }
        let what = access.what(&name);
        match access {
            Access::Create => b.create().map_err(ice(what)),
            Access::Open => b.open().map_err(ice(what)),
            Access::OpenOrCreate => b.open_or_create().map_err(ice(what)),
        }
    }

    /// `tick`.
    pub fn tick(&self, node: &Node<Ipc>) -> Result<PubSub<Tick>, TopologyError> {
        self.pubsub(node, "tick", ServiceLimits::TICK)
    }

    /// `state`.
    pub fn state(&self, node: &Node<Ipc>) -> Result<PubSub<State>, TopologyError> {
        self.pubsub(node, "state", ServiceLimits::STATE)
    }

    /// `voltage`.
    pub fn voltage(&self, node: &Node<Ipc>) -> Result<PubSub<Voltage>, TopologyError> {
        self.pubsub(node, "voltage", ServiceLimits::VOLTAGE)
    }

    /// `disturbance`.
    pub fn disturbance(
        &self,
        node: &Node<Ipc>,
    ) -> Result<PubSub<DisturbanceCommand>, TopologyError> {
        self.pubsub(node, "disturbance", ServiceLimits::DISTURBANCE)
    }

    /// `plant-fault`.
    pub fn plant_fault(&self, node: &Node<Ipc>) -> Result<PubSub<PlantFault>, TopologyError> {
        self.pubsub(node, "plant-fault", ServiceLimits::PLANT_FAULT)
    }

    /// `controller-fault`.
    pub fn controller_fault(
        &self,
        node: &Node<Ipc>,
    ) -> Result<PubSub<ControllerFault>, TopologyError> {
        self.pubsub(node, "controller-fault", ServiceLimits::CONTROLLER_FAULT)
    }

    /// The wake-up event of `who`.
    pub fn wake(&self, node: &Node<Ipc>, who: Wake) -> Result<EventService, TopologyError> {
        self.event_service(node, who.suffix(), &EventSpec::WAKE, self.role_access())
    }

    /// The wake-up events' trigger for `role` in hand-off `handoff`: iceoryx2's socket trigger
    /// (on the process's node), or for [`Handoff::EventSemaphore`] a node of the semaphore
    /// service type ([`IpcSemaphore`]) under its own prefix ([`SEMAPHORE_PREFIX`]; the same
    /// node name), on which every wake-up event of the run is made.
    pub fn trigger(&self, role: Role, handoff: Handoff) -> Result<Trigger, TopologyError> {
        if !handoff.semaphore() {
            return Ok(Trigger::Socket);
        }
        let cfg = config_with_prefix(SEMAPHORE_PREFIX)?;
        Ok(Trigger::Semaphore(create_node_in(
            self.node_name(role),
            &cfg,
        )?))
    }

    /// The listener of `who`'s wake-up event, with `trigger` (the socket trigger on `node`).
    pub fn wake_listener(
        &self,
        node: &Node<Ipc>,
        trigger: &Trigger,
        who: Wake,
    ) -> Result<WakeListener, TopologyError> {
        let what = "creating the wake-up listener";
        Ok(match trigger {
            Trigger::Socket => WakeListener::Socket(
                self.wake(node, who)?
                    .listener_builder()
                    .create()
                    .map_err(ice(what))?,
            ),
            Trigger::Semaphore(n) => WakeListener::Semaphore(
                self.event_service(n, who.suffix(), &EventSpec::WAKE, self.role_access())?
                    .listener_builder()
                    .create()
                    .map_err(ice(what))?,
            ),
        })
    }

    /// A notifier of `who`'s wake-up event, with `trigger` (the socket trigger on `node`).
    pub fn wake_notifier(
        &self,
        node: &Node<Ipc>,
        trigger: &Trigger,
        who: Wake,
    ) -> Result<WakeNotifier, TopologyError> {
        let what = "creating a wake-up notifier";
        Ok(match trigger {
            Trigger::Socket => WakeNotifier::Socket(
                self.wake(node, who)?
                    .notifier_builder()
                    .create()
                    .map_err(ice(what))?,
            ),
            Trigger::Semaphore(n) => WakeNotifier::Semaphore(
                self.event_service(n, who.suffix(), &EventSpec::WAKE, self.role_access())?
                    .notifier_builder()
                    .create()
                    .map_err(ice(what))?,
            ),
        })
    }

    /// A subscriber with `buffer` slots (RT readers: [`RT_BUFFER`]; the logger: [`MAX_BUFFER`]).
    pub fn subscriber<T: core::fmt::Debug + ZeroCopySend + 'static>(
        service: &PubSub<T>,
        buffer: usize,
    ) -> Result<Sub<T>, TopologyError> {
        service
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(ice("creating a subscriber"))
    }

    /// A publisher.
    pub fn publisher<T: core::fmt::Debug + ZeroCopySend + 'static>(
        service: &PubSub<T>,
    ) -> Result<Pub<T>, TopologyError> {
        service
            .publisher_builder()
            .create()
            .map_err(ice("creating a publisher"))
    }

    /// A notifier of an event service.
    pub fn notifier(service: &EventService) -> Result<Notifier<Ipc>, TopologyError> {
        service
            .notifier_builder()
            .create()
            .map_err(ice("creating a notifier"))
    }

    /// A listener of an event service.
    pub fn listener(service: &EventService) -> Result<Listener<Ipc>, TopologyError> {
        service
            .listener_builder()
            .create()
            .map_err(ice("creating a listener"))
    }
}

impl Access {
    fn what(self, name: &ServiceName) -> String {
        match self {
            Access::Create => format!("creating service {name}"),
            Access::Open => format!("opening service {name}"),
            Access::OpenOrCreate => format!("service {name}"),
        }
    }
}

/// Retry `f` with a growing back-off (1 ms doubling up to 50 ms) until it succeeds or `timeout`
/// passes; then its last error (children opening the services the supervisor creates).
pub fn retry<T, E>(timeout: Duration, mut f: impl FnMut() -> Result<T, E>) -> Result<T, E> {
    let start = std::time::Instant::now();
    let mut wait = Duration::from_millis(1);
    loop {
        match f() {
            Ok(v) => return Ok(v),
            Err(e) if start.elapsed() >= timeout => return Err(e),
            Err(_) => {
                std::thread::sleep(wait);
                wait = (wait * 2).min(Duration::from_millis(50));
            }
        }
    }
}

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

/// Drain a subscriber to empty, calling `f` with each sample (copied). A receive error (e.g. the
/// publisher's process died and its resources were cleaned up) ends the drain and is reported
/// as `false`, never as a failure of the receiving process: a dead peer is the liveness checks'
/// business, not a reason to stop.
#[inline]
pub fn drain<T: core::fmt::Debug + Copy + ZeroCopySend + 'static>(
    sub: &Sub<T>,
    mut f: impl FnMut(T),
) -> bool {
    loop {
        match sub.receive() {
            Ok(Some(s)) => f(*s),
            Ok(None) => return true,
            Err(_) => return false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builder_defaults_are_the_project_topology() {
        quiet_iceoryx_logs();
        let b = Topology::builder().run_id("1-a").create().unwrap();
        assert_eq!(b, Topology::new("1-a"));
        assert_eq!(
            b.config().unwrap().global.prefix,
            config().unwrap().global.prefix
        );
        assert_eq!(b.service_name("tick").unwrap().as_str(), "puma/1-a/tick");
        assert_eq!(b.node_name(Role::Plant), "puma-plant/1-a");
        assert!(!Topology::builder().create().unwrap().run_id().is_empty());
    }

    #[test]
    fn builder_sets_prefix_and_namespace() {
        quiet_iceoryx_logs();
        let t = Topology::builder()
            .prefix(b"pumabench_")
            .namespace("pumabench/ipc")
            .run_id("7")
            .create()
            .unwrap();
        assert_eq!(t.run_id(), "7");
        assert_eq!(
            t.config().unwrap().global.prefix,
            config_with_prefix(b"pumabench_").unwrap().global.prefix
        );
        assert_ne!(
            t.config().unwrap().global.prefix,
            config().unwrap().global.prefix
        );
        assert_eq!(
            t.service_name("ping").unwrap().as_str(),
            "pumabench/ipc/7/ping"
        );
        assert!(Topology::builder().prefix(b"a/b").create().is_err());
        assert!(config_with_prefix(b"").is_err());
    }

    #[test]
    fn retry_returns_the_last_error_of_any_type() {
        let mut n = 0;
        let r: Result<(), &str> = retry(Duration::from_millis(5), || {
            n += 1;
            Err("no")
        });
        assert_eq!(r, Err("no"));
        assert!(n >= 2);
        let mut k = 0;
        let r = retry(Duration::from_secs(1), || {
            k += 1;
            if k < 3 {
                Err(std::fmt::Error)
            } else {
                Ok(k)
            }
        });
        assert_eq!(r, Ok(3));
    }

    #[test]
    fn services_of_a_private_prefix_are_created_and_opened() {
        quiet_iceoryx_logs();
        let t = Topology::builder()
            .prefix(b"pumatest_")
            .namespace("pumatest/topology")
            .run_id(&Topology::fresh_run_id())
            .create()
            .unwrap();
        let _ = scan_dead_nodes_with(&t.config().unwrap());
        let node = t.named_node("pumatest-creator").unwrap();
        let spec = PubSubSpec {
            max_publishers: 1,
            max_subscribers: 1,
            max_nodes: 2,
            history_size: 0,
            subscriber_max_buffer_size: 4,
            subscriber_max_borrowed_samples: 1,
            safe_overflow: true,
        };
        let events = EventSpec {
            max_notifiers: 1,
            max_listeners: 1,
            max_nodes: 2,
            event_id_max_value: None,
        };
        assert!(t
            .pubsub_service::<u64, Ipc>(&node, "data", &spec, Access::Open)
            .is_err());
        let created = t
            .pubsub_service::<u64, Ipc>(&node, "data", &spec, Access::Create)
            .unwrap();
        let wake = t
            .event_service(&node, "wake", &events, Access::Create)
            .unwrap();
        assert!(t
            .pubsub_service::<u64, Ipc>(&node, "data", &spec, Access::Create)
            .is_err());
        let other = t.named_node("pumatest-opener").unwrap();
        let opened = t
            .pubsub_service::<u64, Ipc>(&other, "data", &spec, Access::Open)
            .unwrap();
        let too_many = PubSubSpec {
            max_publishers: 2,
            ..spec
        };
        assert!(t
            .pubsub_service::<u64, Ipc>(&other, "data", &too_many, Access::Open)
            .is_err());
        let woken = t
            .event_service(&other, "wake", &events, Access::Open)
            .unwrap();

        let publisher = Topology::publisher(&created).unwrap();
        let subscriber = Topology::subscriber(&opened, 4).unwrap();
        let notifier = Topology::notifier(&wake).unwrap();
        let listener = Topology::listener(&woken).unwrap();
        publisher.send_copy(42u64).unwrap();
        notifier.notify().unwrap();
        let mut got = 0;
        listener
            .timed_wait(|_| got += 1, Duration::from_secs(1))
            .unwrap();
        assert_eq!(got, 1);
        let mut samples = Vec::new();
        assert!(drain(&subscriber, |v| samples.push(v)));
        assert_eq!(samples, [42]);
    }
}
