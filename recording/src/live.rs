//! `run --live [ADDR]`: every topic of the recording served live over the Foxglove WebSocket
//! protocol (`foxglove.websocket.v1`), with the same schema names and encodings as `run.mcap`
//! (JSON, `jsonschema`), and the `run` metadata as the server's session info.
//!
//! Where it sits: at the edge, never on the 1 ms path. The recorder ([`crate::mcap_log::McapSink`],
//! on the writer thread in process runs, tick by tick in-process) already encodes every message;
//! with `--live` it also hands each encoded message to a [`LiveTap`], which copies it into a
//! bounded queue (never waits: a full queue drops and counts) towards the server's fan-out
//! thread. The fan-out thread puts it, framed, into each subscribed client's own bounded queue;
//! each client has a thread of its own that writes to its socket. A client whose queue is full
//! (it fell [`CLIENT_QUEUE`] messages behind) is disconnected at once, with a `/log` line in the
//! recording; every message not sent (the feed's drops, the laggard's) is counted and reported
//! ([`LiveSummary`]: `live` in `summary.json`, the terminal, `/log`). Without `--live` none of it
//! exists: no thread, no socket, no copy.
//!
//! In lock-step and in-process runs (many times faster than real time) the stream is decimated
//! to at most `--live-rate-hz` ticks per second of wall-clock time (default
//! [`DEFAULT_DECIMATED_RATE_HZ`]), taken among the ticks that carry `/tf` (every
//! [`TF_DECIMATION`]-th), so the 3D panel moves with every tick it gets; `/log` is never
//! decimated. A realtime run serves every tick (unless `--live-rate-hz` asks otherwise). The
//! recording always has every tick.
//!
//! The protocol is the small subset a data source needs (server info, advertise, subscribe,
//! unsubscribe, binary message data), on `tungstenite`; README "Watching a run live" says why
//! not the `foxglove` SDK's server (it drops a slow client's messages without telling, and
//! cannot disconnect one).

use crate::mcap_log::{SCHEMAS, TF_DECIMATION, TOPIC_SCHEMAS};
use puma_record::log::Level;
use puma_scenario::BadInput;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::ErrorKind;
use std::net::{SocketAddr, TcpListener, TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TryRecvError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message, WebSocket};

/// `--live` without an address.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";
/// `--live-rate-hz` of lock-step and in-process runs unless given.
pub const DEFAULT_DECIMATED_RATE_HZ: f64 = 60.0;
/// The WebSocket subprotocol (Foxglove's).
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// Messages a client may be behind before it is disconnected (about a second of the whole
/// realtime stream: 7.1 messages per tick at 1 kHz when every topic is subscribed).
pub const CLIENT_QUEUE: usize = 8192;
/// Messages between the recorder and the fan-out thread.
pub const FEED_QUEUE: usize = 16384;
/// `messageData` opcode of the protocol.
const OP_MESSAGE_DATA: u8 = 0x01;
const N_CHANNELS: usize = TOPIC_SCHEMAS.len();

/// Which ticks go live.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decimation {
    /// Every message of every tick.
    EveryTick,
    /// At most this many ticks per second of wall-clock time.
    AtMost(f64),
}

impl Decimation {
    /// As the run says it.
    pub fn describe(&self, mode: &str) -> String {
        match self {
            Decimation::EveryTick => "every tick".into(),
            Decimation::AtMost(hz) => format!(
                "decimated to at most {hz} ticks/s of wall-clock time: the {mode} run goes faster than real time; every {TF_DECIMATION}th tick is a candidate, run.mcap has every tick"
            ),
        }
    }
}

/// `--live` and `--live-rate-hz`, checked.
#[derive(Debug, Clone)]
pub struct LiveOptions {
    /// Where to listen.
    pub addr: SocketAddr,
    /// The text of `--live` (for messages).
    pub addr_text: String,
    /// Which ticks go live.
    pub decimation: Decimation,
    /// The run's mode name.
    pub mode: &'static str,
}

/// The live options of a `run` (`None`: no `--live`). Bad values are [`BadInput`] (exit 2),
/// naming the flag and what it accepts.
pub fn options(
    live: Option<&str>,
    rate_hz: Option<f64>,
    mode: &'static str,
) -> Result<Option<LiveOptions>, BadInput> {
    let Some(text) = live else {
        if rate_hz.is_some() {
            return Err(BadInput(
                "--live-rate-hz needs --live [ADDR]; accepted: --live --live-rate-hz HZ".into(),
            ));
        }
        return Ok(None);
    };
    let addr = parse_addr(text)?;
    if let Some(hz) = rate_hz {
        if !(hz.is_finite() && hz > 0.0) {
            return Err(BadInput(format!(
                "--live-rate-hz {hz}: accepted a number of ticks per second > 0 (default {DEFAULT_DECIMATED_RATE_HZ} in lock-step and in-process, every tick in realtime)"
            )));
        }
    }
    let decimation = match (mode, rate_hz) {
        (_, Some(hz)) => Decimation::AtMost(hz),
        ("realtime", None) => Decimation::EveryTick,
        (_, None) => Decimation::AtMost(DEFAULT_DECIMATED_RATE_HZ),
    };
    Ok(Some(LiveOptions {
        addr,
        addr_text: text.to_string(),
        decimation,
        mode,
    }))
}

fn parse_addr(text: &str) -> Result<SocketAddr, BadInput> {
    let bad = |why: &str| {
        BadInput(format!(
            "--live {text:?}: {why}; accepted HOST:PORT with a port 0..=65535 (e.g. {DEFAULT_ADDR}, the default; port 0: any free port); a scenario goes before --live, or write --live={DEFAULT_ADDR}"
        ))
    };
    if let Ok(a) = text.parse::<SocketAddr>() {
        return Ok(a);
    }
    let Some((host, port)) = text.rsplit_once(':') else {
        return Err(bad("no port"));
    };
    if host.is_empty() || port.parse::<u16>().is_err() {
        return Err(bad("not a host and port"));
    }
    match text.to_socket_addrs() {
        Ok(mut a) => a.next().ok_or_else(|| bad("the host has no address")),
        Err(e) => Err(bad(&format!("cannot resolve the host ({e})"))),
    }
}

/// `live` in `summary.json` (present only with `--live`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LiveSummary {
    /// The server's URL (`ws://HOST:PORT`).
    pub url: String,
    /// Which ticks went live (`every tick`, or the decimation).
    pub rate: String,
    /// `--live-rate-hz` in force (`null`: every tick).
    pub rate_hz: Option<f64>,
    /// Clients that connected (completed the WebSocket handshake).
    pub clients: u64,
    /// Of those, the ones disconnected because they fell [`CLIENT_QUEUE`] messages behind.
    pub clients_dropped_behind: u64,
    /// Messages handed to the clients' WebSocket connections (all clients; what a connection
    /// cut off at the end had buffered but not delivered is not known).
    pub messages_sent: u64,
    /// Messages of a subscribed topic that never reached a client: `dropped_feed` plus
    /// `dropped_clients`.
    pub messages_dropped: u64,
    /// Dropped between the recorder and the fan-out (its queue was full), all clients.
    pub dropped_feed: u64,
    /// Dropped at the clients (a full queue, and what a disconnected laggard still had queued).
    pub dropped_clients: u64,
}

impl LiveSummary {
    /// The line printed at the end.
    pub fn line(&self) -> String {
        format!(
            "live: served {} ({}): {} client(s), {} message(s) sent, {} dropped ({} client(s) disconnected for falling behind)",
            self.url,
            self.rate,
            self.clients,
            self.messages_sent,
            self.messages_dropped,
            self.clients_dropped_behind
        )
    }
}

/// What the server's threads share.
struct Shared {
    stopping: AtomicBool,
    /// Topics some client subscribes to (bit i: `TOPIC_SCHEMAS[i]`): the tap copies only those.
    subscribed: AtomicU32,
    clients: Mutex<Vec<Arc<Client>>>,
    connected: AtomicU64,
    kicked: AtomicU64,
    sent: AtomicU64,
    dropped_feed: AtomicU64,
    dropped_clients: AtomicU64,
    /// `/log` lines for the recording (drained by the tap on the recorder's side).
    notes: Mutex<Vec<(Level, String)>>,
    server_info: String,
    advertise: String,
    threads: Mutex<Vec<JoinHandle<()>>>,
}

impl Shared {
    /// A `/log` line for the recording, also printed (stderr).
    fn note(&self, level: Level, text: String) {
        if level >= Level::Warning {
            eprintln!("warning: {text}");
        } else {
            eprintln!("{text}");
        }
        self.log_only(level, text);
    }

    /// A `/log` line for the recording only.
    fn log_only(&self, level: Level, text: String) {
        if let Ok(mut n) = self.notes.lock() {
            if n.len() < 1024 {
                n.push((level, text));
            }
        }
    }

    fn recompute_subscribed(&self) {
        let mut mask = 0u32;
        if let Ok(cs) = self.clients.lock() {
            for c in cs.iter() {
                mask |= c.mask();
            }
        }
        self.subscribed.store(mask, Ordering::Relaxed);
    }
}

/// One connected client, as the fan-out thread and its own thread see it.
struct Client {
    addr: SocketAddr,
    /// Subscription id per channel.
    subs: Mutex<[Option<u32>; N_CHANNELS]>,
    /// Its queue (`None` once it is disconnected or the server stops).
    tx: Mutex<Option<SyncSender<Vec<u8>>>>,
    /// It fell behind: its thread closes the connection.
    kicked: AtomicBool,
}

impl Client {
    fn mask(&self) -> u32 {
        self.subs.lock().map_or(0, |s| {
            s.iter()
                .enumerate()
                .filter(|(_, x)| x.is_some())
                .fold(0, |m, (i, _)| m | (1 << i))
        })
    }
}

/// One encoded message on its way to the fan-out.
struct Feed {
    channel: u8,
    log_time: u64,
    data: Vec<u8>,
}

/// The server: listening from [`LiveServer::bind`] (so a port in use is bad input before
/// anything starts), serving from [`LiveServer::start`].
pub struct LiveServer {
    listener: Option<TcpListener>,
    local: SocketAddr,
    opts: LiveOptions,
    shared: Option<Arc<Shared>>,
    fanout: Option<JoinHandle<()>>,
    accept: Option<JoinHandle<()>>,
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
        })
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
    /// `session` its id; the server's threads run on `core` (see [`off_control_core`]) if
    /// given. Returns the tap the recorder feeds. (Once; later calls return a tap that feeds
    /// nothing.)
    pub fn start(
        &mut self,
        metadata: &BTreeMap<String, String>,
        session: &str,
        core: Option<usize>,
    ) -> LiveTap {
        let (tx, rx) = sync_channel::<Feed>(FEED_QUEUE);
        let Some(listener) = self.listener.take() else {
            return LiveTap::detached(self.opts.decimation);
        };
        let mut meta = metadata.clone();
        meta.insert("live_url".into(), self.url());
        meta.insert(
            "live_rate".into(),
            self.opts.decimation.describe(self.opts.mode),
        );
        let name = format!(
            "puma-supervisor {} {} ({})",
            metadata.get("scenario").map_or("", |s| s.as_str()),
            metadata.get("controller").map_or("", |s| s.as_str()),
            self.opts.mode
        );
        let server_info = serde_json::json!({
            "op": "serverInfo",
            "name": name,
            "capabilities": [],
            "metadata": meta,
            "sessionId": session,
        })
        .to_string();
        let schemas: BTreeMap<&str, &str> = SCHEMAS.iter().copied().collect();
        let channels: Vec<_> = TOPIC_SCHEMAS
            .iter()
            .enumerate()
            .map(|(i, (topic, schema))| {
                serde_json::json!({
                    "id": i,
                    "topic": topic,
                    "encoding": "json",
                    "schemaName": schema,
                    "schema": schemas.get(schema).copied().unwrap_or("{}"),
                    "schemaEncoding": "jsonschema",
                })
            })
            .collect();
        let advertise = serde_json::json!({"op": "advertise", "channels": channels}).to_string();
        let shared = Arc::new(Shared {
            stopping: AtomicBool::new(false),
            subscribed: AtomicU32::new(0),
            clients: Mutex::new(Vec::new()),
            connected: AtomicU64::new(0),
            kicked: AtomicU64::new(0),
            sent: AtomicU64::new(0),
            dropped_feed: AtomicU64::new(0),
            dropped_clients: AtomicU64::new(0),
            notes: Mutex::new(Vec::new()),
            server_info,
            advertise,
            threads: Mutex::new(Vec::new()),
        });
        // Printed already (`announce`).
        shared.log_only(
            Level::Info,
            format!(
                "live: Foxglove WebSocket server on {} ({})",
                self.url(),
                self.opts.decimation.describe(self.opts.mode)
            ),
        );
        let sh = shared.clone();
        self.fanout = std::thread::Builder::new()
            .name("live-fanout".into())
            .spawn(move || {
                pin_to(core);
                fanout(rx, &sh)
            })
            .ok();
        let sh = shared.clone();
        let _ = listener.set_nonblocking(true);
        self.accept = std::thread::Builder::new()
            .name("live-accept".into())
            .spawn(move || {
                // The client threads it starts inherit the placement.
                pin_to(core);
                accept(listener, &sh)
            })
            .ok();
        self.shared = Some(shared.clone());
        LiveTap {
            feed: Some(tx),
            shared: Some(shared),
            decimation: self.opts.decimation,
            last_chosen: None,
            chosen: None,
            pending: Vec::new(),
            feed_dropped_noted: 0,
            last_drop_note: None,
        }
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

/// The first core the run's control processes do not use (the one an in-process run and the
/// OS get), for the server's threads: they never compete with the 1 ms loop for its core.
pub fn off_control_core(scenario: &puma_scenario::Scenario) -> Option<usize> {
    // Found by pinning a short-lived thread (the caller's placement stays as it is).
    std::thread::scope(|s| {
        s.spawn(|| puma_runtime::rt::pin_off_control_cores(scenario))
            .join()
            .ok()
            .flatten()
    })
}

/// Pin the calling thread to `core` (nothing if `None` or refused: placement is a preference).
fn pin_to(core: Option<usize>) {
    let Some(core) = core else { return };
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET stays within it for any core
    // below CPU_SETSIZE (checked); sched_setaffinity(0) only changes the calling thread.
    unsafe {
        if core >= libc::CPU_SETSIZE as usize {
            return;
        }
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(core, &mut set);
        let _ = libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

/// The recorder's end of the live stream: it sees every encoded message of the recording
/// ([`LiveTap::offer`]) and copies those that go live into the fan-out's queue, never
/// waiting. Lives on the recorder's thread (the writer thread of a process run).
pub struct LiveTap {
    feed: Option<SyncSender<Feed>>,
    shared: Option<Arc<Shared>>,
    decimation: Decimation,
    last_chosen: Option<Instant>,
    /// The tick whose messages go live (decimated runs).
    chosen: Option<u64>,
    pending: Vec<(Level, String)>,
    feed_dropped_noted: u64,
    last_drop_note: Option<Instant>,
}

impl LiveTap {
    /// A tap that feeds nothing.
    fn detached(decimation: Decimation) -> Self {
        LiveTap {
            feed: None,
            shared: None,
            decimation,
            last_chosen: None,
            chosen: None,
            pending: Vec::new(),
            feed_dropped_noted: 0,
            last_drop_note: None,
        }
    }

    /// The recorder starts writing tick `k`: decide whether its messages go live.
    pub fn begin_tick(&mut self, k: u64) {
        if let Decimation::AtMost(hz) = self.decimation {
            let now = Instant::now();
            let due = self
                .last_chosen
                .is_none_or(|t| now.duration_since(t).as_secs_f64() >= 1.0 / hz);
            if k % TF_DECIMATION == 0 && due {
                self.last_chosen = Some(now);
                self.chosen = Some(k);
            }
        }
    }

    /// One encoded message of the recording (`topic`, tick `seq`, `log_time` ns).
    pub fn offer(&mut self, topic: &str, seq: u64, log_time: u64, data: &[u8]) {
        let (Some(feed), Some(shared)) = (&self.feed, &self.shared) else {
            return;
        };
        let Some(ch) = TOPIC_SCHEMAS.iter().position(|(t, _)| *t == topic) else {
            return;
        };
        if shared.subscribed.load(Ordering::Relaxed) & (1 << ch) == 0 {
            return;
        }
        let live = topic == "/log"
            || match self.decimation {
                Decimation::EveryTick => true,
                Decimation::AtMost(_) => self.chosen == Some(seq),
            };
        if !live {
            return;
        }
        let msg = Feed {
            channel: ch as u8,
            log_time,
            data: data.to_vec(),
        };
        if feed.try_send(msg).is_err() {
            shared.dropped_feed.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// The `/log` lines the server has for the recording (connections, disconnections, drops).
    pub fn take_notes(&mut self) -> Vec<(Level, String)> {
        let mut out = std::mem::take(&mut self.pending);
        if let Some(shared) = &self.shared {
            if let Ok(mut n) = shared.notes.lock() {
                out.append(&mut n);
            }
            let d = shared.dropped_feed.load(Ordering::Relaxed);
            let now = Instant::now();
            if d > self.feed_dropped_noted
                && self
                    .last_drop_note
                    .is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1))
            {
                out.push((
                    Level::Warning,
                    format!(
                        "live: the stream fell behind the recorder: {} message(s) not served so far (its queue of {FEED_QUEUE} was full); the recording has them",
                        d
                    ),
                ));
                self.feed_dropped_noted = d;
                self.last_drop_note = Some(now);
            }
        }
        out
    }

    /// The `/log` line at the end of the recording: the counts so far.
    pub fn end_line(&self) -> Option<String> {
        let s = self.shared.as_ref()?;
        let dropped =
            s.dropped_feed.load(Ordering::Relaxed) + s.dropped_clients.load(Ordering::Relaxed);
        Some(format!(
            "live: {} client(s) so far, {} message(s) sent, {} dropped, {} client(s) disconnected for falling behind (final counts: live in summary.json)",
            s.connected.load(Ordering::Relaxed),
            s.sent.load(Ordering::Relaxed),
            dropped,
            s.kicked.load(Ordering::Relaxed)
        ))
    }
}

/// The fan-out thread: each message to each subscribed client's queue; a full queue
/// disconnects the client.
fn fanout(rx: Receiver<Feed>, shared: &Shared) {
    loop {
        let f = match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(f) => f,
            Err(RecvTimeoutError::Timeout) => {
                if shared.stopping.load(Ordering::Relaxed) {
                    break;
                }
                continue;
            }
            Err(RecvTimeoutError::Disconnected) => break,
        };
        // Held while the message is queued for each client (every send is a try_send).
        let Ok(mut clients) = shared.clients.lock() else {
            break;
        };
        let mut kicked_any = false;
        for c in clients.iter() {
            let Some(sub) = c.subs.lock().ok().and_then(|s| s[f.channel as usize]) else {
                continue;
            };
            let mut frame = Vec::with_capacity(13 + f.data.len());
            frame.push(OP_MESSAGE_DATA);
            frame.extend_from_slice(&sub.to_le_bytes());
            frame.extend_from_slice(&f.log_time.to_le_bytes());
            frame.extend_from_slice(&f.data);
            let Ok(mut tx) = c.tx.lock() else { continue };
            let Some(sender) = tx.as_ref() else { continue };
            match sender.try_send(frame) {
                Ok(()) => {}
                Err(std::sync::mpsc::TrySendError::Full(_)) => {
                    shared.dropped_clients.fetch_add(1, Ordering::Relaxed);
                    c.kicked.store(true, Ordering::Relaxed);
                    *tx = None;
                    kicked_any = true;
                    shared.kicked.fetch_add(1, Ordering::Relaxed);
                    shared.note(
                        Level::Warning,
                        format!(
                            "live: client {} fell {CLIENT_QUEUE} messages behind ({} and later not sent to it): disconnected",
                            c.addr,
                            TOPIC_SCHEMAS[f.channel as usize].0
                        ),
                    );
                }
                Err(std::sync::mpsc::TrySendError::Disconnected(_)) => {
                    *tx = None;
                }
            }
        }
        if kicked_any {
            clients.retain(|c| !c.kicked.load(Ordering::Relaxed));
            drop(clients);
            shared.recompute_subscribed();
        }
    }
    // The end of the stream: every client gets what is queued for it, then a close.
    shared.stopping.store(true, Ordering::Relaxed);
    if let Ok(cs) = shared.clients.lock() {
        for c in cs.iter() {
            if let Ok(mut tx) = c.tx.lock() {
                *tx = None;
            }
        }
    }
}

/// The accept thread: a thread per client.
fn accept(listener: TcpListener, shared: &Arc<Shared>) {
    while !shared.stopping.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, addr)) => {
                let sh = shared.clone();
                if let Ok(t) = std::thread::Builder::new()
                    .name("live-client".into())
                    .spawn(move || serve(stream, addr, &sh))
                {
                    if let Ok(mut ts) = shared.threads.lock() {
                        ts.retain(|t| !t.is_finished());
                        ts.push(t);
                    }
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

fn is_timeout(e: &tungstenite::Error) -> bool {
    matches!(e, tungstenite::Error::Io(io) if matches!(io.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut))
}

/// Why a client's connection ended.
enum End {
    Closed,
    Behind,
    Stopped,
    Error(String),
}

/// One client: handshake, server info and channels, then its queue to its socket and its
/// subscriptions from it.
fn serve(stream: TcpStream, addr: SocketAddr, shared: &Shared) {
    let _ = stream.set_nonblocking(false);
    let _ = stream.set_nodelay(true);
    let _ = stream.set_read_timeout(Some(Duration::from_secs(5)));
    let _ = stream.set_write_timeout(Some(Duration::from_secs(5)));
    let config = WebSocketConfig::default().max_write_buffer_size(4 << 20);
    let callback = |req: &Request, mut resp: Response| -> Result<Response, ErrorResponse> {
        let offered = req
            .headers()
            .get_all("Sec-WebSocket-Protocol")
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(','))
            .any(|p| p.trim() == SUBPROTOCOL);
        if !offered {
            let mut e = ErrorResponse::new(Some(format!(
                "puma-supervisor speaks the Foxglove WebSocket protocol: ask for subprotocol {SUBPROTOCOL}"
            )));
            *e.status_mut() = tungstenite::http::StatusCode::BAD_REQUEST;
            return Err(e);
        }
        resp.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            tungstenite::http::HeaderValue::from_static(SUBPROTOCOL),
        );
        Ok(resp)
    };
    let mut ws = match tungstenite::accept_hdr_with_config(stream, callback, Some(config)) {
        Ok(ws) => ws,
        Err(_) => return,
    };
    if ws
        .send(Message::text(shared.server_info.clone()))
        .and_then(|_| ws.send(Message::text(shared.advertise.clone())))
        .is_err()
    {
        return;
    }
    let (tx, rx) = sync_channel::<Vec<u8>>(CLIENT_QUEUE);
    let client = Arc::new(Client {
        addr,
        subs: Mutex::new([None; N_CHANNELS]),
        tx: Mutex::new(Some(tx)),
        kicked: AtomicBool::new(false),
    });
    let n = match shared.clients.lock() {
        Ok(mut cs) => {
            cs.push(client.clone());
            cs.len()
        }
        Err(_) => return,
    };
    shared.connected.fetch_add(1, Ordering::Relaxed);
    shared.note(
        Level::Info,
        format!("live: client {addr} connected ({n} connected)"),
    );
    let _ = ws
        .get_mut()
        .set_read_timeout(Some(Duration::from_millis(5)));
    let _ = ws
        .get_mut()
        .set_write_timeout(Some(Duration::from_millis(100)));
    let mut sent = 0u64;
    let (end, left) = pump(&mut ws, &rx, &client, shared, &mut sent);
    // Whatever is still queued never reached it.
    let mut lost = left;
    while rx.try_recv().is_ok() {
        lost += 1;
    }
    shared.dropped_clients.fetch_add(lost, Ordering::Relaxed);
    if let Ok(mut cs) = shared.clients.lock() {
        cs.retain(|c| !Arc::ptr_eq(c, &client));
    }
    shared.recompute_subscribed();
    let why = match &end {
        End::Closed => "it closed the connection".to_string(),
        End::Behind => "it fell behind".to_string(),
        End::Stopped => "the run ended".to_string(),
        End::Error(e) => format!("connection error: {e}"),
    };
    if !matches!(end, End::Stopped) {
        shared.note(
            if matches!(end, End::Behind) || lost > 0 {
                Level::Warning
            } else {
                Level::Info
            },
            format!("live: client {addr} disconnected ({why}): {sent} message(s) sent to it, {lost} still queued for it not sent"),
        );
    }
    if !matches!(end, End::Closed | End::Error(_)) {
        let _ = ws
            .get_mut()
            .set_write_timeout(Some(Duration::from_millis(200)));
        let _ = ws.close(None);
        let _ = ws.flush();
    }
}

/// Move frames from the client's queue to its socket and read what it asks, until it leaves,
/// falls behind or the stream ends. Returns why, and frames taken from the queue but not sent.
fn pump(
    ws: &mut WebSocket<TcpStream>,
    rx: &Receiver<Vec<u8>>,
    client: &Client,
    shared: &Shared,
    sent: &mut u64,
) -> (End, u64) {
    let mut held: Option<Message> = None;
    let mut blocked = false;
    let mut drain_deadline: Option<Instant> = None;
    loop {
        if client.kicked.load(Ordering::Relaxed) {
            return (End::Behind, u64::from(held.is_some()));
        }
        if let Some(d) = drain_deadline {
            if Instant::now() > d {
                return (End::Stopped, u64::from(held.is_some()));
            }
        }
        // Out.
        let mut queue_done = false;
        if !blocked {
            loop {
                let m = match held.take() {
                    Some(m) => m,
                    None => match rx.try_recv() {
                        Ok(f) => Message::binary(f),
                        Err(TryRecvError::Empty) => break,
                        Err(TryRecvError::Disconnected) => {
                            queue_done = true;
                            break;
                        }
                    },
                };
                match ws.write(m) {
                    Ok(()) => {
                        *sent += 1;
                        shared.sent.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(tungstenite::Error::WriteBufferFull(m)) => {
                        // The flush below decides whether the socket takes more.
                        held = Some(*m);
                        break;
                    }
                    // Buffered: it goes with the next flush.
                    Err(e) if is_timeout(&e) => {
                        *sent += 1;
                        shared.sent.fetch_add(1, Ordering::Relaxed);
                        break;
                    }
                    Err(e) => return (End::Error(e.to_string()), 0),
                }
            }
        }
        match ws.flush() {
            Ok(()) => blocked = false,
            Err(e) if is_timeout(&e) => blocked = true,
            Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => {
                return (End::Closed, u64::from(held.is_some()))
            }
            Err(e) => return (End::Error(e.to_string()), u64::from(held.is_some())),
        }
        if queue_done && held.is_none() && !blocked {
            return (End::Stopped, 0);
        }
        if queue_done || shared.stopping.load(Ordering::Relaxed) {
            drain_deadline.get_or_insert(Instant::now() + Duration::from_secs(2));
        }
        // In.
        match ws.read() {
            Ok(Message::Text(t)) => {
                on_request(t.as_str(), client);
                shared.recompute_subscribed();
            }
            Ok(Message::Close(_)) => return (End::Closed, u64::from(held.is_some())),
            Ok(_) => {}
            Err(e) if is_timeout(&e) => {}
            Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => {
                return (End::Closed, u64::from(held.is_some()))
            }
            Err(e) => return (End::Error(e.to_string()), u64::from(held.is_some())),
        }
    }
}

/// `subscribe` and `unsubscribe` (the rest of the protocol's client requests is not offered:
/// no capability is advertised).
fn on_request(text: &str, client: &Client) {
    let Ok(v) = serde_json::from_str::<serde_json::Value>(text) else {
        return;
    };
    let Ok(mut subs) = client.subs.lock() else {
        return;
    };
    match v.get("op").and_then(|o| o.as_str()) {
        Some("subscribe") => {
            for s in v
                .get("subscriptions")
                .and_then(|s| s.as_array())
                .into_iter()
                .flatten()
            {
                let id = s.get("id").and_then(|x| x.as_u64());
                let ch = s.get("channelId").and_then(|x| x.as_u64());
                if let (Some(id), Some(ch)) = (id, ch) {
                    if let (Ok(id), true) = (u32::try_from(id), (ch as usize) < N_CHANNELS) {
                        subs[ch as usize] = Some(id);
                    }
                }
            }
        }
        Some("unsubscribe") => {
            for id in v
                .get("subscriptionIds")
                .and_then(|s| s.as_array())
                .into_iter()
                .flatten()
                .filter_map(|x| x.as_u64())
            {
                for s in subs.iter_mut() {
                    if s.is_some_and(|x| u64::from(x) == id) {
                        *s = None;
                    }
                }
            }
        }
        _ => {}
    }
}

/// A minimal client of the protocol (for `puma-bench live` and the tests): connect, subscribe
/// to `topics` (all if empty), count what arrives until `stop` is set or the server closes.
pub mod client {
    use super::SUBPROTOCOL;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::time::Duration;
    use tungstenite::client::IntoClientRequest;
    use tungstenite::Message;

    /// What a client received.
    #[derive(Debug, Clone, Default)]
    pub struct Received {
        /// The advertised topics and schema names.
        pub channels: Vec<(u64, String, String)>,
        /// Binary messages received.
        pub messages: u64,
        /// Their payload bytes.
        pub bytes: u64,
    }

    /// Connect to `url` (retrying for up to `connect_for`), subscribe, drain until `stop`.
    pub fn drain(
        url: &str,
        topics: &[&str],
        connect_for: Duration,
        stop: &AtomicBool,
    ) -> anyhow::Result<Received> {
        let t0 = std::time::Instant::now();
        let (mut ws, _) = loop {
            let mut req = url.into_client_request()?;
            req.headers_mut()
                .insert("Sec-WebSocket-Protocol", SUBPROTOCOL.parse()?);
            match tungstenite::connect(req) {
                Ok(c) => break c,
                Err(e) if t0.elapsed() < connect_for && !stop.load(Ordering::Relaxed) => {
                    let _ = e;
                    std::thread::sleep(Duration::from_millis(50));
                }
                Err(e) => return Err(e.into()),
            }
        };
        let mut got = Received::default();
        let mut subscribed = false;
        if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_mut() {
            let _ = s.set_read_timeout(Some(Duration::from_millis(100)));
        }
        loop {
            if stop.load(Ordering::Relaxed) {
                let _ = ws.close(None);
                break;
            }
            match ws.read() {
                Ok(Message::Text(t)) => {
                    let v: serde_json::Value = serde_json::from_str(t.as_str())?;
                    if v["op"] == "advertise" && !subscribed {
                        let mut subs = Vec::new();
                        for c in v["channels"].as_array().into_iter().flatten() {
                            let id = c["id"].as_u64().unwrap_or(0);
                            let topic = c["topic"].as_str().unwrap_or("").to_string();
                            let schema = c["schemaName"].as_str().unwrap_or("").to_string();
                            if topics.is_empty() || topics.contains(&topic.as_str()) {
                                subs.push(serde_json::json!({"id": id, "channelId": id}));
                            }
                            got.channels.push((id, topic, schema));
                        }
                        let msg = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                        ws.send(Message::text(msg.to_string()))?;
                        subscribed = true;
                    }
                }
                Ok(Message::Binary(b)) => {
                    got.messages += 1;
                    got.bytes += b.len().saturating_sub(13) as u64;
                }
                Ok(Message::Close(_)) => break,
                Ok(_) => {}
                Err(tungstenite::Error::Io(e))
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) => {}
                Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => {
                    break
                }
                Err(e) => return Err(e.into()),
            }
        }
        Ok(got)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_flags_name_the_flag_and_what_is_accepted() {
        for bad in ["nonsense", "127.0.0.1", "127.0.0.1:99999", ":8765"] {
            let e = options(Some(bad), None, "realtime").unwrap_err();
            assert!(
                e.0.contains("--live") && e.0.contains("HOST:PORT"),
                "{}",
                e.0
            );
        }
        for hz in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = options(Some(DEFAULT_ADDR), Some(hz), "lockstep").unwrap_err();
            assert!(
                e.0.contains("--live-rate-hz") && e.0.contains("> 0"),
                "{}",
                e.0
            );
        }
        assert!(options(None, Some(10.0), "lockstep").is_err());
        assert!(options(None, None, "lockstep").unwrap().is_none());
    }

    #[test]
    fn decimation_defaults_by_mode() {
        let d = |m| {
            options(Some(DEFAULT_ADDR), None, m)
                .unwrap()
                .unwrap()
                .decimation
        };
        assert_eq!(d("realtime"), Decimation::EveryTick);
        assert_eq!(d("lockstep"), Decimation::AtMost(60.0));
        assert_eq!(d("inprocess"), Decimation::AtMost(60.0));
        let o = options(Some("localhost:0"), Some(5.0), "realtime")
            .unwrap()
            .unwrap();
        assert_eq!(o.decimation, Decimation::AtMost(5.0));
    }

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

    #[test]
    fn a_subscribe_sets_and_an_unsubscribe_clears() {
        let c = Client {
            addr: "127.0.0.1:1".parse().unwrap(),
            subs: Mutex::new([None; N_CHANNELS]),
            tx: Mutex::new(None),
            kicked: AtomicBool::new(false),
        };
        on_request(
            r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":0},{"id":8,"channelId":99}]}"#,
            &c,
        );
        assert_eq!(c.mask(), 1);
        on_request(r#"{"op":"unsubscribe","subscriptionIds":[7]}"#, &c);
        assert_eq!(c.mask(), 0);
    }
}
