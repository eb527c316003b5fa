//! The initiator's side of the iceoryx2 transports ([`IoxLink`]).

use super::{listener, notifier, publisher, subscriber, BenchService, EventPair, PubSubOf};
use super::{PING, PING_WAKE, PONG, PONG_WAKE};
use crate::ipc::child::Control;
use crate::ipc::error::{ice, IpcError};
use crate::ipc::link::Link;
use crate::ipc::options::Wait;
use crate::ipc::protocol::{
    Msg, CONNECT_TIMEOUT, HELLO_BIT, SPIN_CHECK_EVERY, SPIN_TIMEOUT, STOP_SEQ,
};
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use puma_messages::State;
use puma_runtime::clock::monotonic_ns;
use puma_runtime::topology::{Access, Topology};
use std::time::{Duration, Instant};

/// Initiator ports; fields drop in order: ports, services, node.
pub(super) struct IoxLink<S: BenchService> {
    tx: Publisher<S, State, ()>,
    rx: Subscriber<S, State, ()>,
    /// (ping-wake notifier, pong-wake listener) for the event and timed-poll transports.
    wake: Option<(Notifier<S>, Listener<S>)>,
    /// `ping`, `pong`; `ping-wake`, `pong-wake` with events.
    _services: (PubSubOf<S>, PubSubOf<S>, Option<EventPair<S>>),
    _node: Node<S>,
    wait: Wait,
    yield_spin: bool,
    /// timed-poll: the longest the initiator polls for a reply before the event wait, ns.
    window_ns: u64,
    out: State,
}

impl<S: BenchService> IoxLink<S> {
    pub(super) fn create(
        topo: &Topology,
        wait: Wait,
        yield_spin: bool,
        window_ns: u64,
    ) -> Result<Self, IpcError> {
        let node = S::node(topo, "pumabench-ipc-initiator")?;
        let ping = S::pubsub(topo, &node, PING, Access::Create)?;
        let pong = S::pubsub(topo, &node, PONG, Access::Create)?;
        let events = if wait != Wait::Spin {
            Some((
                S::event(topo, &node, PING_WAKE, Access::Create)?,
                S::event(topo, &node, PONG_WAKE, Access::Create)?,
            ))
        } else {
            None
        };
        let tx = publisher(&ping)?;
        let rx = subscriber(&pong)?;
        let wake = match &events {
            Some((ping_wake, pong_wake)) => Some((notifier(ping_wake)?, listener(pong_wake)?)),
            None => None,
        };
        Ok(IoxLink {
            tx,
            rx,
            wake,
            _services: (ping, pong, events),
            _node: node,
            wait,
            yield_spin,
            window_ns,
            out: State::zeroed(0),
        })
    }

    /// Drain the subscriber; the last reply that satisfies `want`.
    fn drain(&self, want: impl Fn(&Msg) -> bool) -> Result<Option<Msg>, IpcError> {
        let mut found = None;
        while let Some(s) = self.rx.receive().map_err(ice("receive"))? {
            let m = Msg::from_state(&s);
            if want(&m) {
                found = Some(m);
            }
        }
        Ok(found)
    }

    /// Receive until the reply to `seq` or the subscriber is empty.
    #[inline]
    fn take_reply(&self, seq: u64) -> Result<Option<Msg>, IpcError> {
        while let Some(s) = self.rx.receive().map_err(ice("receive"))? {
            let m = Msg::from_state(&s);
            if m.seq == seq {
                return Ok(Some(m));
            }
        }
        Ok(None)
    }

    /// The event wait for the reply to `seq`: block on the listener, drain, until it is in.
    #[inline]
    fn event_wait(&self, listener: &Listener<S>, seq: u64, ctl: &Control) -> Result<Msg, IpcError> {
        loop {
            listener
                .blocking_wait(|_| {})
                .map_err(ice("listener blocking_wait"))?;
            if let Some(m) = self.take_reply(seq)? {
                return Ok(m);
            }
            if let Some(e) = ctl.aborted() {
                return Err(e);
            }
        }
    }

    /// timed-poll's wait for the reply to `seq`, which is due at once: poll for at most the
    /// window (no sleep, so no stale notification is dropped either, as in the stack), then the
    /// event wait.
    #[inline]
    fn timed_poll(&self, listener: &Listener<S>, seq: u64, ctl: &Control) -> Result<Msg, IpcError> {
        let until = monotonic_ns() + self.window_ns;
        loop {
            if self.rx.has_samples().map_err(ice("has_samples"))? {
                if let Some(m) = self.take_reply(seq)? {
                    return Ok(m);
                }
            }
            if monotonic_ns() >= until {
                break;
            }
            if self.yield_spin {
                std::thread::yield_now();
            } else {
                core::hint::spin_loop();
            }
        }
        self.event_wait(listener, seq, ctl)
    }

    /// busy-poll's wait for the reply to `seq`: spin on the subscriber until it is in, the
    /// watchdog aborts or [`SPIN_TIMEOUT`] passes.
    #[inline]
    fn spin(&self, seq: u64, ctl: &Control) -> Result<Msg, IpcError> {
        let start = monotonic_ns();
        let mut spins: u32 = 0;
        loop {
            if let Some(m) = self.take_reply(seq)? {
                return Ok(m);
            }
            if self.yield_spin {
                std::thread::yield_now();
            }
            spins = spins.wrapping_add(1);
            if spins & (SPIN_CHECK_EVERY - 1) == 0 {
                if let Some(e) = ctl.aborted() {
                    return Err(e);
                }
                // A backstop: the watchdog aborts first.
                if monotonic_ns().saturating_sub(start) > SPIN_TIMEOUT.as_nanos() as u64 {
                    return Err(IpcError::Timeout(format!("no reply to message {seq}")));
                }
            }
        }
    }
}

impl<S: BenchService> Link for IoxLink<S> {
    fn hello(&mut self, ctl: &Control) -> Result<Msg, IpcError> {
        let start = Instant::now();
        for k in 0.. {
            if let Some(e) = ctl.aborted() {
                return Err(e);
            }
            self.send(&Msg {
                seq: HELLO_BIT | k,
                ..Msg::default()
            })?;
            std::thread::sleep(Duration::from_millis(1));
            if let Some((_, l)) = &self.wake {
                l.try_wait(|_| {}).map_err(ice("listener try_wait"))?;
            }
            if let Some(m) = self.drain(|m| m.seq & HELLO_BIT != 0)? {
                return Ok(m);
            }
            if start.elapsed() > CONNECT_TIMEOUT {
                break;
            }
        }
        Err(IpcError::Timeout(format!(
            "the echo did not answer within {} s",
            CONNECT_TIMEOUT.as_secs()
        )))
    }

    #[inline]
    fn send(&mut self, m: &Msg) -> Result<(), IpcError> {
        m.write_state(&mut self.out);
        self.tx.send_copy(self.out).map_err(ice("send"))?;
        if let Some((n, _)) = &self.wake {
            n.notify().map_err(ice("notify"))?;
        }
        Ok(())
    }

    #[inline]
    fn recv(&mut self, seq: u64, ctl: &Control) -> Result<Msg, IpcError> {
        match (&self.wake, self.wait) {
            (Some((_, listener)), Wait::Event) => self.event_wait(listener, seq, ctl),
            (Some((_, listener)), Wait::TimedPoll) => self.timed_poll(listener, seq, ctl),
            _ => self.spin(seq, ctl),
        }
    }

    fn stop(&mut self) -> Result<(), IpcError> {
        self.send(&Msg {
            seq: STOP_SEQ,
            ..Msg::default()
        })
    }
}
