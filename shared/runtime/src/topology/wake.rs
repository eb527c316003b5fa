//! The wake-up events of a run: who each wakes, the trigger they are made on (iceoryx2's socket
//! or a POSIX semaphore) and their listeners and notifiers of either trigger.

use super::config::config_with_prefix;
use super::error::ice;
use super::nodes::create_node_in;
use super::{EventService, EventSpec, Ipc, IpcSemaphore, Role, Topology, TopologyError};
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::{Notifier, NotifierNotifyError};
use iceoryx2::prelude::*;
use puma_scenario::Handoff;
use std::time::Duration;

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
}
