//! The iceoryx2 transports (busy-poll, event, event-semaphore, timed-poll): the runtime's
//! topology with the benchmark's prefix and namespace, the ports, the watchdog's waker, and how
//! an entry is set up. The initiator's side is in [`link`], the echo's in [`echo`].

mod echo;
mod link;

pub(in crate::ipc) use echo::echo_iceoryx2;

use super::child::{Control, Echo, WakeFn};
use super::echo_args::EchoArgs;
use super::error::IpcError;
use super::options::{IpcOptions, Wait};
use super::runner::drive;
use iceoryx2::config::Config;
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use link::IoxLink;
use puma_messages::State;
use puma_record::stats::LatencyHistogram;
use puma_runtime::rt::{RtGranted, RtRequest};
use puma_runtime::semaphore_service::IpcSemaphore;
use puma_runtime::topology::{
    scan_dead_nodes_with, Access, EventSpec, Ipc, PubSubSpec, Topology, TopologyError,
};
use std::sync::Arc;

/// iceoryx2 file-name prefix of the benchmark (distinct from the project's `puma_`).
pub(super) const PREFIX: &[u8] = b"pumabench_";
/// iceoryx2 file-name prefix of the benchmark's [`IpcSemaphore`] services.
pub(super) const SEM_PREFIX: &[u8] = b"pumabenchsem_";
/// Service namespace: `pumabench/ipc/<entry id>/<service>`.
const NAMESPACE: &str = "pumabench/ipc";
/// The services of an entry.
const PING: &str = "ping";
const PONG: &str = "pong";
const PING_WAKE: &str = "ping-wake";
const PONG_WAKE: &str = "pong-wake";
/// Subscriber buffer (and the service's maximum).
const SUB_BUFFER: usize = 8;
/// `ping` and `pong`: one publisher and one subscriber each; nodes: initiator, echo, watchdog.
const PUBSUB: PubSubSpec = PubSubSpec {
    max_publishers: 1,
    max_subscribers: 1,
    max_nodes: 3,
    history_size: 0,
    subscriber_max_buffer_size: SUB_BUFFER,
    subscriber_max_borrowed_samples: 2,
    safe_overflow: true,
};
/// `ping-wake` and `pong-wake`: iceoryx2's default event ids (not the roles' [`EventSpec::WAKE`]).
const EVENTS: EventSpec = EventSpec {
    max_notifiers: 2,
    max_listeners: 1,
    max_nodes: 3,
    event_id_max_value: None,
};

/// A publish-subscribe service of [`State`] of service type `S`.
type PubSubOf<S> = publish_subscribe::PortFactory<S, State, ()>;
/// An event service of service type `S`.
type EventOf<S> = event::PortFactory<S>;
/// `ping-wake` and `pong-wake`.
type EventPair<S> = (EventOf<S>, EventOf<S>);

/// An iceoryx2 service type the benchmark measures, with the file-name prefix of its resources
/// and how its nodes and services are made: [`Ipc`] (the project's, events on a Unix datagram
/// socket) through the runtime's [`Topology`], as the stack's own services;
/// [`IpcSemaphore`] (events on a POSIX semaphore) with the same properties by the same builder
/// calls, typed on it (the runtime's topology is typed on [`Ipc`]).
pub(super) trait BenchService: iceoryx2::service::Service + 'static {
    /// The file-name prefix of every resource of this service type.
    const PREFIX: &'static [u8];

    /// Node `"<who>/<run id>"`.
    fn node(topo: &Topology, who: &str) -> Result<Node<Self>, TopologyError>;

    /// `create` in the initiator, `open` in the echo and the watchdog.
    fn pubsub(
        topo: &Topology,
        node: &Node<Self>,
        name: &str,
        access: Access,
    ) -> Result<PubSubOf<Self>, TopologyError>;

    /// An event service with [`EVENTS`].
    fn event(
        topo: &Topology,
        node: &Node<Self>,
        name: &str,
        access: Access,
    ) -> Result<EventOf<Self>, TopologyError>;

    /// iceoryx2's dead-node scan over the prefix of `cfg`, removing the stale resources.
    fn scan_dead_nodes(cfg: &Config);
}

impl BenchService for Ipc {
    const PREFIX: &'static [u8] = PREFIX;

    fn node(topo: &Topology, who: &str) -> Result<Node<Self>, TopologyError> {
        topo.named_node(who)
    }

    fn pubsub(
        topo: &Topology,
        node: &Node<Self>,
        name: &str,
        access: Access,
    ) -> Result<PubSubOf<Self>, TopologyError> {
        topo.pubsub_service(node, name, &PUBSUB, access)
    }

    fn event(
        topo: &Topology,
        node: &Node<Self>,
        name: &str,
        access: Access,
    ) -> Result<EventOf<Self>, TopologyError> {
        topo.event_service(node, name, &EVENTS, access)
    }

    fn scan_dead_nodes(cfg: &Config) {
        scan_dead_nodes_with(cfg);
    }
}

impl BenchService for IpcSemaphore {
    const PREFIX: &'static [u8] = SEM_PREFIX;

    fn node(topo: &Topology, who: &str) -> Result<Node<Self>, TopologyError> {
        topo.named_node_of(who)
    }

    fn pubsub(
        topo: &Topology,
        node: &Node<Self>,
        name: &str,
        access: Access,
    ) -> Result<PubSubOf<Self>, TopologyError> {
        topo.pubsub_service(node, name, &PUBSUB, access)
    }

    fn event(
        topo: &Topology,
        node: &Node<Self>,
        name: &str,
        access: Access,
    ) -> Result<EventOf<Self>, TopologyError> {
        topo.event_service(node, name, &EVENTS, access)
    }

    fn scan_dead_nodes(cfg: &Config) {
        puma_runtime::topology::scan_dead_nodes_of::<IpcSemaphore>(cfg);
    }
}

/// The services of entry `id` of service type `S`:
/// `pumabench/ipc/<id>/{ping,pong,ping-wake,pong-wake}` under `S`'s prefix.
fn topology<S: BenchService>(id: &str) -> Result<Topology, IpcError> {
    Ok(Topology::builder()
        .prefix(S::PREFIX)
        .namespace(NAMESPACE)
        .run_id(id)
        .create()?)
}

fn publisher<S: iceoryx2::service::Service>(
    service: &PubSubOf<S>,
) -> Result<Publisher<S, State, ()>, TopologyError> {
    service
        .publisher_builder()
        .create()
        .map_err(TopologyError::iceoryx("creating a publisher"))
}

fn subscriber<S: iceoryx2::service::Service>(
    service: &PubSubOf<S>,
) -> Result<Subscriber<S, State, ()>, TopologyError> {
    service
        .subscriber_builder()
        .buffer_size(SUB_BUFFER)
        .create()
        .map_err(TopologyError::iceoryx("creating a subscriber"))
}

fn notifier<S: iceoryx2::service::Service>(
    service: &EventOf<S>,
) -> Result<Notifier<S>, TopologyError> {
    service
        .notifier_builder()
        .create()
        .map_err(TopologyError::iceoryx("creating a notifier"))
}

fn listener<S: iceoryx2::service::Service>(
    service: &EventOf<S>,
) -> Result<Listener<S>, TopologyError> {
    service
        .listener_builder()
        .create()
        .map_err(TopologyError::iceoryx("creating a listener"))
}

/// The watchdog's way to wake an initiator blocked in `Listener::blocking_wait`: the `pong-wake`
/// service, opened by a node of its own before the entry starts; the notifier is made in the
/// watchdog's thread when it fires (an `ipc::Service` port stays in its thread).
pub(super) struct Waker<S: BenchService> {
    // Drops before its node.
    service: EventOf<S>,
    _node: Node<S>,
}

impl<S: BenchService> Waker<S> {
    fn open(topo: &Topology) -> Result<Self, IpcError> {
        let node = S::node(topo, "pumabench-ipc-watchdog")?;
        let service = S::event(topo, &node, PONG_WAKE, Access::Open)?;
        Ok(Waker {
            service,
            _node: node,
        })
    }

    fn wake(&self) {
        if let Ok(n) = notifier(&self.service) {
            let _ = n.notify();
        }
    }
}

/// An iceoryx2 entry on service type `S`: the initiator's ports, the echo (with its watchdog's
/// waker for the event and timed-poll transports), then [`drive`].
pub(super) fn drive_iceoryx2<S: BenchService>(
    id: &str,
    yield_spin: bool,
    echo_args: &mut EchoArgs,
    ctl: &Arc<Control>,
    opts: &IpcOptions,
    req: &RtRequest,
) -> Result<(RtGranted, u32, LatencyHistogram, LatencyHistogram), IpcError> {
    let wait = echo_args
        .transport
        .wait()
        .ok_or_else(|| IpcError::Options("not an iceoryx2 transport".into()))?;
    let topo = topology::<S>(id)?;
    let window_ns = echo_args.poll_window_us * 1_000;
    let link = IoxLink::<S>::create(&topo, wait, yield_spin, window_ns)?;
    echo_args.run_id = Some(id.to_string());
    let waker: Option<WakeFn> = if wait != Wait::Spin {
        let w = Waker::<S>::open(&topo)?;
        Some(Box::new(move || w.wake()))
    } else {
        None
    };
    let echo = Echo::start(echo_args, &[], ctl, waker)?;
    drive(link, echo, ctl, opts, req)
}

#[cfg(test)]
mod tests {
    use super::*;
    use puma_runtime::topology::config_with_prefix;

    #[test]
    fn the_bench_topology_has_its_own_prefix() {
        let t = topology::<Ipc>("9-1-ab").unwrap();
        assert_eq!(t.run_id(), "9-1-ab");
        assert_eq!(
            t.config().unwrap().global.prefix,
            config_with_prefix(b"pumabench_").unwrap().global.prefix
        );
        // The semaphore service type lives under a prefix of its own.
        let u = topology::<IpcSemaphore>("9-1-ab").unwrap();
        assert_eq!(
            u.config().unwrap().global.prefix,
            config_with_prefix(b"pumabenchsem_").unwrap().global.prefix
        );
        assert_ne!(
            u.config().unwrap().global.prefix,
            t.config().unwrap().global.prefix
        );
        assert_eq!(
            format!("{}/{PING}", u.service_prefix()),
            "pumabench/ipc/9-1-ab/ping"
        );
    }
}
