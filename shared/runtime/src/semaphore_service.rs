//! An iceoryx2 service type whose events wake through a POSIX semaphore instead of a socket.
//!
//! iceoryx2 fixes the mechanism behind `Notifier::notify` / `Listener::*_wait` at compile time,
//! as the `Event` concept of the service type: [`iceoryx2::service::ipc::Service`] (the
//! project's [`Ipc`](crate::topology::Ipc)) uses `UnixDatagramShmCountingBitSet`, a Unix
//! datagram socket as the trigger plus a counting bitset in shared memory, so every wake-up is a
//! `sendto` in the notifier and a `recvfrom` in the listener. iceoryx2-cal also ships
//! [`SemaphoreShmCountingBitSet`]: the same bitset with an inter-process unnamed POSIX semaphore
//! in the shared segment as the trigger (a futex on Linux, `sem_post` / `sem_wait`), which its
//! maintainers call somewhat faster (iceoryx2 issue #1790). There is no configuration switch:
//! a program that wants it needs a service type of its own, which [`IpcSemaphore`] is.
//!
//! Everything but the event concept is `ipc::Service`'s own (each associated type is a
//! projection of it, so the two stay alike when iceoryx2 changes). Consequences:
//! - Every process that opens a service must use the same service type; an `Ipc` process and an
//!   `IpcSemaphore` process cannot share an event service. Keep the two in different file-name
//!   prefixes (e.g. `Topology::builder().prefix(..)`): their nodes and services must never meet,
//!   nor may one's dead-node cleanup (typed on its service type) remove the other's resources.
//! - The semaphore listener is not file-descriptor based: it cannot be attached to a `WaitSet`
//!   (the project waits on one listener per process with `blocking_wait` / `timed_wait`, so
//!   that is no loss). Its `timed_wait` is `sem_timedwait`, not a socket timeout.
//! - Ports stay single-threaded, as with `ipc::Service`.
//!
//! `puma-bench ipc` measures it beside the socket trigger (`iceoryx2-event-semaphore` against
//! `iceoryx2-event`); the stack can switch to it by typing its topology on this service.

use core::fmt::Debug;
use iceoryx2::prelude::ZeroCopySend;
use iceoryx2::service::{ipc, Service};
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;

/// The `Event` concept of [`IpcSemaphore`]: a counting bitset in shared memory with an unnamed
/// inter-process POSIX semaphore as the trigger.
pub type SemaphoreShmCountingBitSet = iceoryx2_cal::event::SemaphoreShmCountingBitSet;

/// `iceoryx2::service::ipc::Service` with a POSIX semaphore, not a Unix datagram socket, as the
/// trigger of its events ([`SemaphoreShmCountingBitSet`]); see the module documentation for
/// why and what follows from it.
#[derive(Debug, Clone)]
pub struct IpcSemaphore;

type Base = ipc::Service;

impl Service for IpcSemaphore {
    type StaticStorage = <Base as Service>::StaticStorage;
    type ConfigSerializer = <Base as Service>::ConfigSerializer;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        <Base as Service>::PersistentDynamicStorage<T>;
    type Bag = <Base as Service>::Bag;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        <Base as Service>::DynamicStorage<T>;
    type ServiceNameHasher = <Base as Service>::ServiceNameHasher;
    type SharedMemory = <Base as Service>::SharedMemory;
    type ResizableSharedMemory = <Base as Service>::ResizableSharedMemory;
    type Connection = <Base as Service>::Connection;
    /// The one difference to `ipc::Service`.
    type Event = SemaphoreShmCountingBitSet;
    type Monitoring = <Base as Service>::Monitoring;
    type Reactor = <Base as Service>::Reactor;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> =
        <Base as Service>::ArcThreadSafetyPolicy<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
        <Base as Service>::BlackboardMgmt<KeyType>;
    type BlackboardPayload = <Base as Service>::BlackboardPayload;
    type UniqueId = <Base as Service>::UniqueId;
}

impl iceoryx2::service::internal::ServiceInternal<IpcSemaphore> for IpcSemaphore {}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::topology::{config_with_prefix, quiet_iceoryx_logs, Topology};
    use iceoryx2::prelude::*;
    use std::time::Duration;

    #[test]
    fn a_semaphore_event_wakes_and_carries_samples() {
        quiet_iceoryx_logs();
        let cfg = config_with_prefix(b"pumatestsem_").unwrap();
        let id = Topology::fresh_run_id();
        let node = NodeBuilder::new()
            .name(&NodeName::new(&format!("pumatest-sem/{id}")).unwrap())
            .config(&cfg)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<IpcSemaphore>()
            .unwrap();
        let wake = node
            .service_builder(&ServiceName::new(&format!("pumatest/sem/{id}/wake")).unwrap())
            .event()
            .max_notifiers(1)
            .max_listeners(1)
            .max_nodes(1)
            .create()
            .unwrap();
        let data = node
            .service_builder(&ServiceName::new(&format!("pumatest/sem/{id}/data")).unwrap())
            .publish_subscribe::<u64>()
            .max_publishers(1)
            .max_subscribers(1)
            .max_nodes(1)
            .create()
            .unwrap();
        let listener = wake.listener_builder().create().unwrap();
        let notifier = wake.notifier_builder().create().unwrap();
        let publisher = data.publisher_builder().create().unwrap();
        let subscriber = data.subscriber_builder().create().unwrap();

        // Nothing pending: a timed wait returns empty-handed.
        let mut got = 0;
        listener
            .timed_wait(|_| got += 1, Duration::from_millis(5))
            .unwrap();
        assert_eq!(got, 0);

        publisher.send_copy(7u64).unwrap();
        assert_eq!(notifier.notify().unwrap(), 1);
        listener
            .timed_wait(|_| got += 1, Duration::from_secs(1))
            .unwrap();
        assert_eq!(got, 1);
        assert!(subscriber.has_samples().unwrap());
        assert_eq!(*subscriber.receive().unwrap().unwrap(), 7);

        // Notifications coalesce until the listener takes them.
        notifier.notify().unwrap();
        notifier.notify().unwrap();
        listener.blocking_wait(|_| got += 1).unwrap();
        assert_eq!(got, 2);
        listener.try_wait(|_| got += 1).unwrap();
        assert_eq!(got, 2);
    }
}
