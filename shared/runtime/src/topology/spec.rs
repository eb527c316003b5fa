//! The properties of the services (what a creator sets and an opener requires) and the
//! limits of who may use each service of a run.

/// Largest subscriber buffer a service allows (the logger's).
pub const MAX_BUFFER: usize = 1024;

/// Buffer of the real-time subscribers.
pub const RT_BUFFER: usize = 8;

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
