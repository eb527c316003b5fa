//! The publish-subscribe and event services of a run, made by one code for the roles and for
//! other users of the plumbing, and their ports.

use super::error::ice;
use super::{EventSpec, Ipc, PubSubSpec, ServiceLimits, Topology, TopologyError};
#[cfg(doc)]
use super::{MAX_BUFFER, RT_BUFFER};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use puma_messages::{ControllerFault, DisturbanceCommand, PlantFault, State, Tick, Voltage};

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

impl Topology {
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
