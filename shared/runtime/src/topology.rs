//! The one place that defines the IPC topology of a run: the iceoryx2 configuration, node names
//! and every service with its properties, so creator and openers always agree.
//!
//! | service | payload | publisher -> subscribers |
//! |---|---|---|
//! | `puma/<run>/tick` | [`Tick`] | supervisor -> plant, controller, logger |
//! | `puma/<run>/state` | [`State`] | plant -> controller, supervisor, logger |
//! | `puma/<run>/voltage` | [`Voltage`] | controller -> plant, supervisor, logger |
//! | `puma/<run>/disturbance` | [`DisturbanceCommand`] | supervisor -> plant, logger |
//! | `puma/<run>/plant-fault` | [`PlantFault`] | supervisor -> plant |
//! | `puma/<run>/controller-fault` | [`ControllerFault`] | supervisor -> controller |
//! | `puma/<run>/plant/wake` (event) | | supervisor, controller -> plant |
//! | `puma/<run>/controller/wake` (event) | | plant, supervisor -> controller |
//! | `puma/<run>/supervisor/wake` (event) | | controller, plant -> supervisor |
//!
//! One project prefix (`puma_`) for every run, so start-up cleanup sees nodes of killed runs;
//! the per-run id goes into the service and node names, so two runs never see each other.

use crate::messages::{ControllerFault, DisturbanceCommand, PlantFault, State, Tick, Voltage};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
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
    /// iceoryx2 refused.
    #[error("iceoryx2: {what}: {detail}")]
    Iceoryx {
        /// The operation.
        what: String,
        /// The error.
        detail: String,
    },
}

fn ice<E: core::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> TopologyError {
    let what = what.into();
    move |e| TopologyError::Iceoryx {
        what,
        detail: format!("{e:?}"),
    }
}

/// The project's iceoryx2 configuration.
pub fn config() -> Config {
    let mut cfg = Config::global_config().clone();
    cfg.global.prefix = FileName::new(PREFIX).expect("valid prefix");
    cfg
}

/// Quiet iceoryx2's own logger (its errors reach us as `Result`s).
pub fn quiet_iceoryx_logs() {
    set_log_level_from_env_or(LogLevel::Fatal);
}

/// The roles of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// `puma-supervisor`.
    Supervisor,
    /// `puma-plant`.
    Plant,
    /// `puma-controller`.
    Controller,
    /// The supervisor's MCAP writer thread.
    Logger,
}

impl Role {
    /// Process (or thread) name.
    pub fn name(self) -> &'static str {
        match self {
            Role::Supervisor => "puma-supervisor",
            Role::Plant => "puma-plant",
            Role::Controller => "puma-controller",
            Role::Logger => "puma-logger",
        }
    }

    /// Parse a node name `"<role>/<run id>"`.
    pub fn parse_node_name(name: &str) -> Option<(Role, &str)> {
        let (role, run) = name.split_once('/')?;
        let role = [
            Role::Supervisor,
            Role::Plant,
            Role::Controller,
            Role::Logger,
        ]
        .into_iter()
        .find(|r| r.name() == role)?;
        Some((role, run))
    }
}

/// The services of one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topology {
    run_id: String,
}

/// Publish-subscribe service of payload `T`.
pub type PubSub<T> = publish_subscribe::PortFactory<Ipc, T, ()>;
/// Event service.
pub type EventService = event::PortFactory<Ipc>;
/// A publisher of `T`.
pub type Pub<T> = Publisher<Ipc, T, ()>;
/// A subscriber of `T`.
pub type Sub<T> = Subscriber<Ipc, T, ()>;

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

impl Topology {
    /// The topology of run `run_id` (letters, digits, `-`).
    pub fn new(run_id: &str) -> Self {
        Topology {
            run_id: run_id.to_string(),
        }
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

    /// The node name of `role` in this run.
    pub fn node_name(&self, role: Role) -> String {
        format!("{}/{}", role.name(), self.run_id)
    }

    /// Create the node of `role` (signal handling is the binary's own).
    pub fn node(&self, role: Role) -> Result<Node<Ipc>, TopologyError> {
        let name = self.node_name(role);
        let node_name = NodeName::new(&name).map_err(|_| TopologyError::Name(name.clone()))?;
        NodeBuilder::new()
            .name(&node_name)
            .config(&config())
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(ice(format!("creating node {name}")))
    }

    fn service_name(&self, suffix: &str) -> Result<ServiceName, TopologyError> {
        let s = format!("puma/{}/{suffix}", self.run_id);
        ServiceName::new(&s).map_err(|_| TopologyError::Name(s))
    }

    fn pubsub<T: core::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        node: &Node<Ipc>,
        suffix: &str,
    ) -> Result<PubSub<T>, TopologyError> {
        let name = self.service_name(suffix)?;
        node.service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(2)
            .max_subscribers(4)
            .max_nodes(8)
            .history_size(1)
            .subscriber_max_buffer_size(MAX_BUFFER)
            .subscriber_max_borrowed_samples(2)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(ice(format!("service {name}")))
    }

    /// `tick`.
    pub fn tick(&self, node: &Node<Ipc>) -> Result<PubSub<Tick>, TopologyError> {
        self.pubsub(node, "tick")
    }

    /// `state`.
    pub fn state(&self, node: &Node<Ipc>) -> Result<PubSub<State>, TopologyError> {
        self.pubsub(node, "state")
    }

    /// `voltage`.
    pub fn voltage(&self, node: &Node<Ipc>) -> Result<PubSub<Voltage>, TopologyError> {
        self.pubsub(node, "voltage")
    }

    /// `disturbance`.
    pub fn disturbance(
        &self,
        node: &Node<Ipc>,
    ) -> Result<PubSub<DisturbanceCommand>, TopologyError> {
        self.pubsub(node, "disturbance")
    }

    /// `plant-fault`.
    pub fn plant_fault(&self, node: &Node<Ipc>) -> Result<PubSub<PlantFault>, TopologyError> {
        self.pubsub(node, "plant-fault")
    }

    /// `controller-fault`.
    pub fn controller_fault(
        &self,
        node: &Node<Ipc>,
    ) -> Result<PubSub<ControllerFault>, TopologyError> {
        self.pubsub(node, "controller-fault")
    }

    /// The wake-up event of `who`.
    pub fn wake(&self, node: &Node<Ipc>, who: Wake) -> Result<EventService, TopologyError> {
        let suffix = match who {
            Wake::Plant => "plant/wake",
            Wake::Controller => "controller/wake",
            Wake::Supervisor => "supervisor/wake",
        };
        let name = self.service_name(suffix)?;
        node.service_builder(&name)
            .event()
            // Only the default event id is used; a small id range keeps every wake-up from
            // scanning 256 counters (measured: ~2 us less per wake on this VM).
            .event_id_max_value(1)
            .max_notifiers(8)
            .max_listeners(2)
            .max_nodes(8)
            .open_or_create()
            .map_err(ice(format!("service {name}")))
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
}

/// Retry `f` with a growing back-off until it succeeds or `timeout` passes (children opening
/// the services the supervisor creates).
pub fn retry<T>(
    timeout: Duration,
    mut f: impl FnMut() -> Result<T, TopologyError>,
) -> Result<T, TopologyError> {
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
    use iceoryx2::node::NodeView;
    let mut dead = Vec::new();
    let _ = Node::<Ipc>::list(&config(), |state| {
        if let NodeState::Dead(view) = state {
            let name = view.details().as_ref().map(|d| d.name().to_string());
            let _ = view.try_remove_stale_resources();
            dead.push(DeadNode { name });
        }
        CallbackProgression::Continue
    });
    dead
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
