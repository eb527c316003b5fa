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
//!
//! Its files, by concern: `naming` (the prefixes and namespace), `error` ([`TopologyError`]),
//! `config` (the iceoryx2 configuration), `run` ([`Topology`] and its builder), `nodes` (a
//! process's node), `spec` (the properties and limits of the services), `services` (the services
//! and their ports), `wake` (the wake-up events), `ports` ([`retry`], [`drain`]) and
//! `dead_nodes` (the dead-node scan).
//!
//! [`Tick`]: puma_messages::Tick
//! [`State`]: puma_messages::State
//! [`Voltage`]: puma_messages::Voltage
//! [`DisturbanceCommand`]: puma_messages::DisturbanceCommand
//! [`PlantFault`]: puma_messages::PlantFault
//! [`ControllerFault`]: puma_messages::ControllerFault

mod config;
mod dead_nodes;
mod error;
mod naming;
mod nodes;
mod ports;
mod run;
mod services;
mod spec;
#[cfg(test)]
mod tests;
mod wake;

pub use crate::semaphore_service::IpcSemaphore;
pub use config::{config, config_with_prefix, quiet_iceoryx_logs};
pub use dead_nodes::{scan_dead_nodes, scan_dead_nodes_of, scan_dead_nodes_with, DeadNode};
pub use error::TopologyError;
pub use naming::{user_prefix_text, NAMESPACE, PREFIX};
pub use ports::{drain, retry};
pub use puma_messages::Role;
pub use run::{Topology, TopologyBuilder};
pub use services::{Access, EventService, Pub, PubSub, Sub};
pub use spec::{EventSpec, PubSubSpec, ServiceLimits, MAX_BUFFER, RT_BUFFER};
pub use wake::{Trigger, Wake, WakeListener, WakeNotifier, SEMAPHORE_PREFIX};

use iceoryx2::prelude::ipc;

/// The iceoryx2 service variant (inter-process).
pub type Ipc = ipc::Service;
