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
//!
//! Other users of the same plumbing (the IPC benchmark of `puma-bench`) build their topology
//! with [`Topology::builder`]: their own file-name prefix and service namespace, and services of
//! their own payloads and properties ([`Topology::pubsub_service`], [`Topology::event_service`]),
//! made by the same code as the services of the roles.

use crate::messages::{ControllerFault, DisturbanceCommand, PlantFault, State, Tick, Voltage};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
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

impl TopologyError {
    /// `map_err` adapter for an iceoryx2 error of operation `what`. `what` becomes a `String`
    /// only on error, so `.map_err(TopologyError::iceoryx("receive"))` costs nothing on a hot path.
    pub fn iceoryx<E: core::fmt::Debug, W: Into<String>>(what: W) -> impl FnOnce(E) -> Self {
        move |e| TopologyError::Iceoryx {
            what: what.into(),
            detail: format!("{e:?}"),
        }
    }
}

fn ice<E: core::fmt::Debug, W: Into<String>>(what: W) -> impl FnOnce(E) -> TopologyError {
    TopologyError::iceoryx(what)
}

fn file_name(prefix: &[u8]) -> Result<FileName, TopologyError> {
    FileName::new(prefix)
        .map_err(|_| TopologyError::Name(String::from_utf8_lossy(prefix).into_owned()))
}

fn config_of(prefix: &FileName) -> Config {
    let mut cfg = Config::global_config().clone();
    cfg.global.prefix = *prefix;
    cfg
}

/// The project's iceoryx2 configuration (prefix [`PREFIX`]).
pub fn config() -> Config {
    config_with_prefix(PREFIX).expect("valid prefix")
}

/// iceoryx2's global configuration with file-name prefix `prefix` (e.g. `b"pumabench_"`).
pub fn config_with_prefix(prefix: &[u8]) -> Result<Config, TopologyError> {
    Ok(config_of(&file_name(prefix)?))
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

/// The service namespace of the project's runs: services are `puma/<run>/<name>`.
pub const NAMESPACE: &str = "puma";

/// The services of one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topology {
    prefix: FileName,
    namespace: String,
    run_id: String,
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
    /// The services of a run's roles (`tick`, `state`, ...).
    pub const ROLE: PubSubSpec = PubSubSpec {
        max_publishers: 2,
        max_subscribers: 4,
        max_nodes: 8,
        history_size: 1,
        subscriber_max_buffer_size: MAX_BUFFER,
        subscriber_max_borrowed_samples: 2,
        safe_overflow: true,
    };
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
    /// The wake-up events of a run's roles.
    pub const WAKE: EventSpec = EventSpec {
        // Only the default event id is used; a small id range keeps every wake-up from
        // scanning 256 counters (measured: ~2 us less per wake on this VM).
        event_id_max_value: Some(1),
        max_notifiers: 8,
        max_listeners: 2,
        max_nodes: 8,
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

impl Topology {
    /// The topology of run `run_id` (letters, digits, `-`), with the project's prefix and
    /// namespace.
    pub fn new(run_id: &str) -> Self {
        Topology {
            prefix: file_name(PREFIX).expect("valid prefix"),
            namespace: NAMESPACE.to_string(),
            run_id: run_id.to_string(),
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

    /// The iceoryx2 configuration of this topology (its prefix).
    pub fn config(&self) -> Config {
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

    fn create_node(&self, name: String) -> Result<Node<Ipc>, TopologyError> {
        let node_name = NodeName::new(&name).map_err(|_| TopologyError::Name(name.clone()))?;
        NodeBuilder::new()
            .name(&node_name)
            .config(&self.config())
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(ice(format!("creating node {name}")))
    }

    fn service_name(&self, suffix: &str) -> Result<ServiceName, TopologyError> {
        let s = format!("{}/{}/{suffix}", self.namespace, self.run_id);
        ServiceName::new(&s).map_err(|_| TopologyError::Name(s))
    }

    fn pubsub<T: core::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        node: &Node<Ipc>,
        suffix: &str,
    ) -> Result<PubSub<T>, TopologyError> {
        self.pubsub_service(node, suffix, &PubSubSpec::ROLE, Access::OpenOrCreate)
    }

    /// The publish-subscribe service `<namespace>/<run>/<suffix>` of payload `T` with the
    /// properties `spec` (the role services: [`PubSubSpec::ROLE`], [`Access::OpenOrCreate`]).
    pub fn pubsub_service<T: core::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        node: &Node<Ipc>,
        suffix: &str,
        spec: &PubSubSpec,
        access: Access,
    ) -> Result<PubSub<T>, TopologyError> {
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
    pub fn event_service(
        &self,
        node: &Node<Ipc>,
        suffix: &str,
        spec: &EventSpec,
        access: Access,
    ) -> Result<EventService, TopologyError> {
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
        self.event_service(node, suffix, &EventSpec::WAKE, Access::OpenOrCreate)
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
    scan_dead_nodes_with(&config())
}

/// [`scan_dead_nodes`] over the prefix of `cfg` (e.g. [`Topology::config`] of a topology with
/// a prefix of its own).
pub fn scan_dead_nodes_with(cfg: &Config) -> Vec<DeadNode> {
    use iceoryx2::node::NodeView;
    let mut dead = Vec::new();
    let _ = Node::<Ipc>::list(cfg, |state| {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builder_defaults_are_the_project_topology() {
        quiet_iceoryx_logs();
        let b = Topology::builder().run_id("1-a").create().unwrap();
        assert_eq!(b, Topology::new("1-a"));
        assert_eq!(b.config().global.prefix, config().global.prefix);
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
            t.config().global.prefix,
            config_with_prefix(b"pumabench_").unwrap().global.prefix
        );
        assert_ne!(t.config().global.prefix, config().global.prefix);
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
        let _ = scan_dead_nodes_with(&t.config());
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
            .pubsub_service::<u64>(&node, "data", &spec, Access::Open)
            .is_err());
        let created = t
            .pubsub_service::<u64>(&node, "data", &spec, Access::Create)
            .unwrap();
        let wake = t
            .event_service(&node, "wake", &events, Access::Create)
            .unwrap();
        assert!(t
            .pubsub_service::<u64>(&node, "data", &spec, Access::Create)
            .is_err());
        let other = t.named_node("pumatest-opener").unwrap();
        let opened = t
            .pubsub_service::<u64>(&other, "data", &spec, Access::Open)
            .unwrap();
        let too_many = PubSubSpec {
            max_publishers: 2,
            ..spec
        };
        assert!(t
            .pubsub_service::<u64>(&other, "data", &too_many, Access::Open)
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
