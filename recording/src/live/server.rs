//! The live server ([`LiveServer`]): it listens from `bind`, starts its threads (the fan-out
//! and the accept thread) from `start` (on the run's side cores), and ends them and counts from
//! `finish`.

use super::connection::accept;
use super::fanout::fanout;
use super::options::{Decimation, LiveOptions};
use super::protocol;
use super::shared::{Feed, Shared};
use super::summary::LiveSummary;
use super::tap::LiveTap;
use super::{DEFAULT_ADDR, FEED_QUEUE};
use puma_record::log::Level;
use puma_runtime::placement::{self, SchedCell};
use puma_scenario::BadInput;
use std::collections::BTreeMap;
use std::net::{SocketAddr, TcpListener};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The server: listening from [`LiveServer::bind`] (so a port in use is bad input before
/// anything starts), serving from [`LiveServer::start`].
pub struct LiveServer {
    listener: Option<TcpListener>,
    local: SocketAddr,
    opts: LiveOptions,
    shared: Option<Arc<Shared>>,
    fanout: Option<JoinHandle<()>>,
    accept: Option<JoinHandle<()>>,
    sched: Arc<SchedCell>,
}

impl LiveServer {
    /// Listen on the options' address.
    pub fn bind(opts: &LiveOptions) -> Result<Self, BadInput> {
        let listener = TcpListener::bind(opts.addr).map_err(|e| {
            BadInput(format!(
                "--live {}: cannot listen on {} ({e}); accepted a free HOST:PORT of this machine (default {DEFAULT_ADDR}; port 0: any free port)",
                opts.addr_text, opts.addr
            ))
        })?;
        let local = listener
            .local_addr()
            .map_err(|e| BadInput(format!("--live {}: {e}", opts.addr_text)))?;
        Ok(LiveServer {
            listener: Some(listener),
            local,
            opts: opts.clone(),
            shared: None,
            fanout: None,
            accept: None,
            sched: Arc::default(),
        })
    }

    /// How the server's fan-out thread runs (once started): `timing.rt.threads.live`.
    pub fn thread_sched(&self) -> Option<puma_runtime::rt::ThreadSched> {
        self.sched.get()
    }

    /// The address it listens on (the real port when asked for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// `ws://HOST:PORT`.
    pub fn url(&self) -> String {
        format!("ws://{}", self.local)
    }

    /// Which ticks go live.
    pub fn decimation(&self) -> Decimation {
        self.opts.decimation
    }

    /// The line printed when the run starts.
    pub fn announce(&self) -> String {
        format!(
            "live: Foxglove WebSocket server on {} ({}); in Foxglove: Open connection -> Foxglove WebSocket -> {}",
            self.url(),
            self.opts.decimation.describe(self.opts.mode),
            self.url()
        )
    }

    /// Start serving: `metadata` (the recording's `run` metadata) becomes the session info,
    /// `session` its id; the server's threads run on `cpus` (the run's side cores,
    /// [`puma_runtime::placement::side_cores`]) if given. Returns the tap the recorder feeds. (Once; later calls return a tap that feeds
    /// nothing.)
    pub fn start(
        &mut self,
        metadata: &BTreeMap<String, String>,
        session: &str,
        cpus: Option<&[usize]>,
    ) -> LiveTap {
        let (tx, rx) = sync_channel::<Feed>(FEED_QUEUE);
        let Some(listener) = self.listener.take() else {
            return LiveTap::detached(self.opts.decimation);
        };
        let rate = self.opts.decimation.describe(self.opts.mode);
        let server_info =
            protocol::server_info(metadata, &self.url(), &rate, self.opts.mode, session);
        let shared = Arc::new(Shared::new(server_info, protocol::advertise()));
        // Printed already (`announce`).
        shared.log_only(
            Level::Info,
            format!("live: Foxglove WebSocket server on {} ({rate})", self.url()),
        );
        self.spawn_threads(listener, rx, &shared, cpus.map(<[usize]>::to_vec));
        self.shared = Some(shared.clone());
        LiveTap::new(Some(tx), Some(shared), self.opts.decimation)
    }

    /// The fan-out thread and the accept thread (which starts a thread per client), on `cpus`
    /// if given.
    fn spawn_threads(
        &mut self,
        listener: TcpListener,
        rx: Receiver<Feed>,
        shared: &Arc<Shared>,
        cpus: Option<Vec<usize>>,
    ) {
        let sh = shared.clone();
        let (fan_cpus, sched) = (cpus.clone(), self.sched.clone());
        self.fanout = std::thread::Builder::new()
            .name("live-fanout".into())
            .spawn(move || {
                if let Some(c) = &fan_cpus {
                    placement::set_cpus(c);
                }
                sched.record();
                fanout(rx, &sh)
            })
            .ok();
        let sh = shared.clone();
        let _ = listener.set_nonblocking(true);
        self.accept = std::thread::Builder::new()
            .name("live-accept".into())
            .spawn(move || {
                // The client threads it starts inherit the placement.
                if let Some(c) = &cpus {
                    placement::set_cpus(c);
                }
                accept(listener, &sh)
            })
            .ok();
    }

    /// End serving (after the recorder dropped its tap): the clients get what is queued for
    /// them (at most about 2 s more), then a close; returns the counts.
    pub fn finish(mut self) -> LiveSummary {
        let Some(shared) = self.shared.take() else {
            return self.summary_of(None);
        };
        // The fan-out ends when the tap is gone; give it a bound anyway.
        let deadline = Instant::now() + Duration::from_secs(5);
        if let Some(f) = self.fanout.take() {
            while !f.is_finished() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(10));
            }
            shared.stopping.store(true, Ordering::Relaxed);
            let _ = f.join();
        }
        shared.stopping.store(true, Ordering::Relaxed);
        if let Some(a) = self.accept.take() {
            let _ = a.join();
        }
        let threads = shared
            .threads
            .lock()
            .map(|mut t| std::mem::take(&mut *t))
            .unwrap_or_default();
        for t in threads {
            let _ = t.join();
        }
        self.summary_of(Some(&shared))
    }

    fn summary_of(&self, shared: Option<&Shared>) -> LiveSummary {
        let get = |f: fn(&Shared) -> &AtomicU64| shared.map_or(0, |s| f(s).load(Ordering::Relaxed));
        let dropped_feed = get(|s| &s.dropped_feed);
        let dropped_clients = get(|s| &s.dropped_clients);
        LiveSummary {
            url: self.url(),
            rate: self.opts.decimation.describe(self.opts.mode),
            rate_hz: match self.opts.decimation {
                Decimation::EveryTick => None,
                Decimation::AtMost(hz) => Some(hz),
            },
            clients: get(|s| &s.connected),
            clients_dropped_behind: get(|s| &s.kicked),
            messages_sent: get(|s| &s.sent),
            messages_dropped: dropped_feed + dropped_clients,
            dropped_feed,
            dropped_clients,
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        if let Some(s) = &self.shared {
            s.stopping.store(true, Ordering::Relaxed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::live::options;

    #[test]
    fn a_port_in_use_is_bad_input() {
        let o = options(Some("127.0.0.1:0"), None, "realtime")
            .unwrap()
            .unwrap();
        let first = LiveServer::bind(&o).unwrap();
        let again = LiveOptions {
            addr: first.local_addr(),
            ..o
        };
        let e = LiveServer::bind(&again).err().expect("the port is taken");
        assert!(e.0.contains("cannot listen"), "{}", e.0);
    }
}
