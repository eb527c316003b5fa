//! The echo's side of the iceoryx2 transports: open the entry's services, then echo every
//! message, spinning (busy-poll) or on the event (event, event-semaphore, timed-poll).

use super::{listener, notifier, publisher, subscriber, topology, BenchService};
use super::{PING, PING_WAKE, PONG, PONG_WAKE};
use crate::ipc::echo_args::EchoArgs;
use crate::ipc::error::{ice, IpcError};
use crate::ipc::options::Wait;
use crate::ipc::protocol::{Msg, CONNECT_TIMEOUT, SPIN_CHECK_EVERY, STOP_SEQ};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use puma_messages::State;
use puma_runtime::clock::{monotonic_ns, sleep_until_ns};
use puma_runtime::rt::{self, RtRequest};
use puma_runtime::topology::{retry, Access, TopologyError};
use std::time::Duration;

/// What one drain of the echo's subscriber did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Drained {
    /// Nothing was there.
    Nothing,
    /// Echoed every sample; the send stamp of the last one (0: a hello).
    Echoed { last_sent_ns: u64 },
    /// The stop message came.
    Stop,
}

/// The echo's message ports: it receives on `ping` and replies on `pong`, each reply stamped
/// with its receive time and the echo's RT bits.
struct Replier<'a, S: BenchService> {
    rx: &'a Subscriber<S, State, ()>,
    tx: &'a Publisher<S, State, ()>,
    /// The echo's [`RtGranted::to_bits`](puma_runtime::rt::RtGranted::to_bits).
    bits: u32,
    out: State,
}

impl<S: BenchService> Replier<'_, S> {
    /// Echo every sample, calling `after` once each reply is sent.
    #[inline]
    fn echo_all(&mut self, after: &dyn Fn()) -> Result<Drained, IpcError> {
        let mut echoed = Drained::Nothing;
        while let Some(s) = self.rx.receive().map_err(ice("receive"))? {
            let t1 = monotonic_ns();
            let mut m = Msg::from_state(&s);
            drop(s);
            if m.seq == STOP_SEQ {
                return Ok(Drained::Stop);
            }
            m.t_echo_ns = t1;
            m.rt_bits = self.bits;
            m.write_state(&mut self.out);
            self.tx.send_copy(self.out).map_err(ice("send"))?;
            after();
            echoed = Drained::Echoed {
                last_sent_ns: m.t_sent_ns,
            };
        }
        Ok(echoed)
    }

    #[inline]
    fn has_samples(&self) -> Result<bool, IpcError> {
        self.rx.has_samples().map_err(ice("has_samples"))
    }
}

/// How the echo of an event transport waits (timed-poll's lead, window and period, ns).
struct PollPlan {
    wait: Wait,
    lead_ns: u64,
    window_ns: u64,
    period_ns: Option<u64>,
    yield_spin: bool,
}

impl PollPlan {
    fn of(a: &EchoArgs, wait: Wait) -> Self {
        PollPlan {
            wait,
            lead_ns: a.poll_lead_us * 1_000,
            window_ns: a.poll_window_us * 1_000,
            period_ns: a.period_us.map(|p| p * 1_000),
            yield_spin: a.yield_spin,
        }
    }

    /// timed-poll: when the next message is due. At the cadence the initiator sleeps to one
    /// period after its last send stamp and sends then; back to back it sends at once.
    /// Unknown before the first stamped message: the event wait alone.
    #[inline]
    fn due(&self, last_sent: Option<u64>) -> Option<u64> {
        match (self.wait, self.period_ns) {
            (Wait::TimedPoll, Some(p)) => last_sent.map(|t: u64| t + p),
            (Wait::TimedPoll, None) => Some(monotonic_ns()),
            _ => None,
        }
    }

    /// timed-poll: sleep to `due` less the lead, then poll for at most the window; whether a
    /// message is there.
    #[inline]
    fn poll<S: BenchService>(
        &self,
        replier: &Replier<'_, S>,
        listener: &Listener<S>,
        due: u64,
    ) -> Result<bool, IpcError> {
        let start = due.saturating_sub(self.lead_ns);
        if monotonic_ns() < start && !replier.has_samples()? {
            // As in the stack: the notifications of messages taken by polling are stale;
            // drop them before sleeping, off the path of any message.
            let _ = listener.try_wait(|_| {});
            sleep_until_ns(start);
        }
        let until = monotonic_ns() + self.window_ns;
        loop {
            if replier.has_samples()? {
                return Ok(true);
            }
            if monotonic_ns() >= until {
                return Ok(false);
            }
            if self.yield_spin {
                std::thread::yield_now();
            } else {
                core::hint::spin_loop();
            }
        }
    }
}

/// The echo of an iceoryx2 entry on service type `S` (its services are the initiator's, opened
/// as they appear), until the stop message.
pub(in crate::ipc) fn echo_iceoryx2<S: BenchService>(
    a: &EchoArgs,
    req: &RtRequest,
    idle: Duration,
) -> Result<(), IpcError> {
    let id = a.run_id.as_deref().expect("checked by from_argv");
    let wait = a.transport.wait().expect("an iceoryx2 transport");
    let topo = topology::<S>(id)?;
    let node = S::node(&topo, "pumabench-ipc-echo")?;
    let ping = retry(CONNECT_TIMEOUT, || {
        S::pubsub(&topo, &node, PING, Access::Open)
    })?;
    let pong = retry(CONNECT_TIMEOUT, || {
        S::pubsub(&topo, &node, PONG, Access::Open)
    })?;
    let rx = subscriber(&ping)?;
    let tx = publisher(&pong)?;
    let (granted, _pm_qos, _warnings) = rt::apply(req, "ipc echo");
    let mut replier = Replier {
        rx: &rx,
        tx: &tx,
        bits: granted.to_bits(),
        out: State::zeroed(0),
    };
    if wait == Wait::Spin {
        return echo_spinning(&mut replier, a.yield_spin, idle);
    }
    let ping_wake = retry(CONNECT_TIMEOUT, || {
        S::event(&topo, &node, PING_WAKE, Access::Open)
    })?;
    let pong_wake = retry(CONNECT_TIMEOUT, || {
        S::event(&topo, &node, PONG_WAKE, Access::Open)
    })?;
    let listener = listener(&ping_wake)?;
    let notifier = notifier(&pong_wake)?;
    echo_on_events(&mut replier, &listener, &notifier, &PollPlan::of(a, wait))
}

/// busy-poll: spin on the subscriber and echo what comes, until the stop message (or nothing
/// came for `idle`).
fn echo_spinning<S: BenchService>(
    replier: &mut Replier<'_, S>,
    yield_spin: bool,
    idle: Duration,
) -> Result<(), IpcError> {
    let idle_ns = idle.as_nanos() as u64;
    let mut last = monotonic_ns();
    let mut spins: u32 = 0;
    loop {
        match replier.echo_all(&|| {})? {
            Drained::Stop => return Ok(()),
            Drained::Echoed { .. } => {
                spins = 0;
                last = monotonic_ns();
            }
            Drained::Nothing => {
                if yield_spin {
                    std::thread::yield_now();
                }
                spins = spins.wrapping_add(1);
                if spins & (SPIN_CHECK_EVERY - 1) == 0
                    && monotonic_ns().saturating_sub(last) > idle_ns
                {
                    return Err(IpcError::Timeout(format!(
                        "no message for {} ms",
                        idle.as_millis()
                    )));
                }
            }
        }
    }
}

/// event, event-semaphore and timed-poll: wait for each message (timed-poll: poll first where
/// it is due), echo it and notify the initiator of each reply, until the stop message.
fn echo_on_events<S: BenchService>(
    replier: &mut Replier<'_, S>,
    listener: &Listener<S>,
    notifier: &Notifier<S>,
    plan: &PollPlan,
) -> Result<(), IpcError> {
    let notify_failed = std::cell::Cell::new(None);
    // timed-poll: the send stamp of the last measured message.
    let mut last_sent = None;
    loop {
        let mut ready = match plan.due(last_sent) {
            Some(due) => plan.poll(replier, listener, due)?,
            None => false,
        };
        while !ready {
            // Blocks without bound: a dead initiator kills us (PDEATHSIG), a stalled one
            // through its watchdog. timed-poll waits until a message is there (a stale
            // notification must not start another poll window), as the stack does.
            listener
                .blocking_wait(|_| {})
                .map_err(ice("listener blocking_wait"))?;
            ready = plan.wait != Wait::TimedPoll || replier.has_samples()?;
        }
        let r = replier.echo_all(&|| {
            if let Err(e) = notifier.notify() {
                notify_failed.set(Some(format!("{e:?}")));
            }
        })?;
        if let Some(detail) = notify_failed.take() {
            return Err(TopologyError::Iceoryx {
                what: "notify".into(),
                detail,
            }
            .into());
        }
        match r {
            Drained::Stop => return Ok(()),
            Drained::Echoed { last_sent_ns } if last_sent_ns != 0 => last_sent = Some(last_sent_ns),
            _ => {}
        }
    }
}
