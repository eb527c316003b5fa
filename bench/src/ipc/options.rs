//! What `puma-bench ipc` measures: the transports under test (and how their receivers wait),
//! the core placements, and [`IpcOptions`].

/// Core of the initiator in `cross-core`.
pub(super) const CROSS_INITIATOR_CORE: usize = 0;
/// Core of the echo (both placements) and of the initiator in `same-core`.
pub(super) const ECHO_CORE: usize = 1;
/// SCHED_FIFO priority with `rt`.
pub(super) const FIFO_PRIORITY: i32 = 80;

/// An IPC transport under test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Transport {
    /// iceoryx2 publish-subscribe; the receiver spins on `Subscriber::receive` (bounded).
    Iceoryx2BusyPoll,
    /// iceoryx2 publish-subscribe plus an event service; the receiver blocks in
    /// `Listener::blocking_wait`, then drains the subscriber (the project's design).
    Iceoryx2Event,
    /// [`Transport::Iceoryx2Event`] on the [`IpcSemaphore`] service type: the event's trigger is
    /// a POSIX semaphore in shared memory instead of a Unix datagram socket.
    ///
    /// [`IpcSemaphore`]: puma_runtime::semaphore_service::IpcSemaphore
    Iceoryx2EventSemaphore,
    /// The stack's `timed-poll` hand-off: sleep to `due - lead`, poll `has_samples` for at most
    /// `window`, then the event wait (see the module documentation for the due times).
    Iceoryx2TimedPoll,
    /// A Unix domain stream socket pair, blocking reads.
    UnixSocket,
    /// Two pipes, one per direction, blocking reads.
    Pipe,
}

/// How an iceoryx2 receiver learns that its message is there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Wait {
    /// Spin on the subscriber.
    Spin,
    /// Block on the listener, then drain.
    Event,
    /// Sleep to the due time less the lead, poll for at most the window, then [`Wait::Event`].
    TimedPoll,
}

impl Transport {
    /// Every transport, in the order of the report.
    pub const ALL: [Transport; 6] = [
        Transport::Iceoryx2BusyPoll,
        Transport::Iceoryx2Event,
        Transport::Iceoryx2EventSemaphore,
        Transport::Iceoryx2TimedPoll,
        Transport::UnixSocket,
        Transport::Pipe,
    ];

    pub(super) fn name(self) -> &'static str {
        match self {
            Transport::Iceoryx2BusyPoll => "iceoryx2-busy-poll",
            Transport::Iceoryx2Event => "iceoryx2-event",
            Transport::Iceoryx2EventSemaphore => "iceoryx2-event-semaphore",
            Transport::Iceoryx2TimedPoll => "iceoryx2-timed-poll",
            Transport::UnixSocket => "unix-socket",
            Transport::Pipe => "pipe",
        }
    }

    pub(super) fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == s)
    }

    /// clap's value parser.
    pub(super) fn parse(s: &str) -> Result<Self, String> {
        Self::from_name(s).ok_or_else(|| {
            let names: Vec<_> = Self::ALL.iter().map(|t| t.name()).collect();
            format!("unknown transport {s:?} (one of {})", names.join(", "))
        })
    }

    /// How the receivers wait (`None`: not iceoryx2).
    pub(super) fn wait(self) -> Option<Wait> {
        match self {
            Transport::Iceoryx2BusyPoll => Some(Wait::Spin),
            Transport::Iceoryx2Event | Transport::Iceoryx2EventSemaphore => Some(Wait::Event),
            Transport::Iceoryx2TimedPoll => Some(Wait::TimedPoll),
            Transport::UnixSocket | Transport::Pipe => None,
        }
    }

    pub(super) fn is_iceoryx2(self) -> bool {
        self.wait().is_some()
    }

    /// The receivers poll (busy-poll, timed-poll): same-core they yield on every empty poll.
    pub(super) fn polls(self) -> bool {
        matches!(self.wait(), Some(Wait::Spin | Wait::TimedPoll))
    }

    /// The receivers spin for as long as they wait, so they stay SCHED_OTHER even with `rt`:
    /// busy-poll, and timed-poll back to back (`period_us` `None`), where every message is due
    /// at once and the poll window covers the whole wait.
    pub(super) fn spins_unbounded(self, period_us: Option<u64>) -> bool {
        match self.wait() {
            Some(Wait::Spin) => true,
            Some(Wait::TimedPoll) => period_us.is_none(),
            _ => false,
        }
    }
}

impl std::fmt::Display for Transport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

/// Where the two processes run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Placement {
    /// Both processes pinned to core 1.
    SameCore,
    /// The initiator on core 0, the echo on core 1.
    CrossCore,
}

impl Placement {
    fn name(self) -> &'static str {
        match self {
            Placement::SameCore => "same-core",
            Placement::CrossCore => "cross-core",
        }
    }

    /// (initiator core, echo core).
    pub(super) fn cores(self) -> (usize, usize) {
        match self {
            Placement::SameCore => (ECHO_CORE, ECHO_CORE),
            Placement::CrossCore => (CROSS_INITIATOR_CORE, ECHO_CORE),
        }
    }
}

impl std::fmt::Display for Placement {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

/// What [`run`] measures.
///
/// [`run`]: super::run
#[derive(Debug, Clone)]
pub struct IpcOptions {
    /// Measured round trips per entry (after the warm-up).
    pub iterations: usize,
    /// Round trips discarded before measuring, per entry.
    pub warmup: usize,
    /// SCHED_FIFO 80 and PM QoS (`/dev/cpu_dma_latency` = 0) in both processes (busy-poll:
    /// PM QoS only, it stays SCHED_OTHER). Refused knobs are recorded, not fatal.
    pub rt: bool,
    /// Transports to measure, in this order.
    pub transports: Vec<Transport>,
    /// Placements to measure for each transport, in this order.
    pub placements: Vec<Placement>,
    /// One round trip per this many µs (an absolute-time sleep between them, so the receiver
    /// has gone idle when the next message comes, as in the loop); `None`: back to back.
    pub period_us: Option<u64>,
    /// The keep-awake settings each entry is measured in, alternated in this order (`[false]`:
    /// never; `[false, true]`: off, then on, per transport and placement). On, a `SCHED_IDLE`
    /// spinner keeps the echo's core ([`ECHO_CORE`], never core 0) out of halt while the entry
    /// runs, as `realtime.keep_awake` does for the stack's control core.
    pub keep_awake: Vec<bool>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_serialize_kebab_case() {
        for t in Transport::ALL {
            assert_eq!(Transport::from_name(&t.to_string()), Some(t));
            // The JSON name is the table's.
            assert_eq!(
                serde_json::to_value(t).unwrap(),
                serde_json::Value::String(t.name().into())
            );
        }
        let names: Vec<_> = Transport::ALL.iter().map(|t| t.name()).collect();
        assert_eq!(
            names,
            [
                "iceoryx2-busy-poll",
                "iceoryx2-event",
                "iceoryx2-event-semaphore",
                "iceoryx2-timed-poll",
                "unix-socket",
                "pipe"
            ]
        );
        assert!(Transport::parse("iceoryx2-timed-poll").is_ok());
        let e = Transport::parse("iceoryx2-semaphore").unwrap_err();
        assert!(e.contains("iceoryx2-event-semaphore"), "{e}");
        assert_eq!(Placement::SameCore.to_string(), "same-core");
        assert_eq!(Placement::CrossCore.cores(), (0, 1));
    }
    #[test]
    fn waits_and_knobs_follow_the_transport() {
        use Transport::*;
        assert_eq!(Iceoryx2BusyPoll.wait(), Some(Wait::Spin));
        assert_eq!(Iceoryx2Event.wait(), Some(Wait::Event));
        assert_eq!(Iceoryx2EventSemaphore.wait(), Some(Wait::Event));
        assert_eq!(Iceoryx2TimedPoll.wait(), Some(Wait::TimedPoll));
        assert_eq!(UnixSocket.wait(), None);
        assert!(Transport::ALL[..4].iter().all(|t| t.is_iceoryx2()));
        assert!(!Pipe.is_iceoryx2());
        // Who polls (and yields same-core), and who must stay SCHED_OTHER.
        let polls: Vec<_> = Transport::ALL.into_iter().filter(|t| t.polls()).collect();
        assert_eq!(polls, [Iceoryx2BusyPoll, Iceoryx2TimedPoll]);
        assert!(Iceoryx2BusyPoll.spins_unbounded(None));
        assert!(Iceoryx2BusyPoll.spins_unbounded(Some(1000)));
        assert!(Iceoryx2TimedPoll.spins_unbounded(None));
        assert!(!Iceoryx2TimedPoll.spins_unbounded(Some(1000)));
        assert!(!Iceoryx2EventSemaphore.spins_unbounded(None));
    }
}
