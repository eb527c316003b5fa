//! Two-process IPC latency: iceoryx2 (busy-poll and event wake-up, the project's design) against
//! a Unix stream socket and a pair of pipes, all with the payload size of the state sample
//! (`size_of::<State>()`, 320 bytes; iceoryx2 carries [`State`] itself, sockets and pipes raw
//! bytes), measured in the same run so the baselines share the machine's state.
//!
//! # Protocol
//! The benchmark process (the *initiator*) re-executes itself as the *echo* process
//! ([`ECHO_ARG`], dispatched by [`maybe_run_echo`]). Per message `i` the initiator stamps
//! `t0 = CLOCK_MONOTONIC` into the payload and sends it; the echo stamps `t1` on receipt, writes
//! it into the payload and sends it back at once; the initiator stamps `t2` on receipt.
//! One way = `t1 - t0` (both processes read the same CLOCK_MONOTONIC), round trip = `t2 - t0`.
//! Both go into hdrhistograms (ns) and are reported in microseconds; the first `warmup`
//! messages are discarded.
//!
//! # Placements
//! `same-core`: both processes on core 1. `cross-core`: the initiator on core 0, the echo on
//! core 1. If a core is missing (or outside the affinity mask) both processes run unpinned and
//! the table says so.
//!
//! # Real-time knobs and spinning
//! With [`IpcOptions::rt`] both processes run SCHED_FIFO 80 and hold `/dev/cpu_dma_latency` at 0
//! (PM QoS), except for `iceoryx2-busy-poll`: its receivers spin, and a SCHED_FIFO spinner
//! starves every other task of its core (up to RT throttling), so both busy-poll processes stay
//! SCHED_OTHER (pinning and PM QoS still apply). Every spin is bounded: the echo gives up after
//! an idle timeout and the initiator after a stall timeout (or when the echo dies). Same-core
//! busy-poll calls `sched_yield` on every empty poll: two spinners on one core can only make
//! progress by yielding, so that figure measures a context switch, not a cache-line hand-off.
//! The initiator's thread gets its scheduling policy, affinity and PM QoS back after each entry.
//!
//! # Isolation and cleanup
//! iceoryx2 resources use the prefix `pumabench_` (never the project's `puma_`) and a fresh
//! service name per entry (pid, counter, time). Ports, services and nodes are dropped at the end
//! of each entry; dead nodes of killed earlier benchmark runs are cleaned up by iceoryx2 at start.
//! Socket and pipe ends are inherited across `exec` (close-on-exec cleared in the child only)
//! and their numbers passed on the command line. The echo gets `PR_SET_PDEATHSIG = SIGKILL`; a
//! watchdog thread in the initiator kills it if the run stalls, and wakes the initiator.

use hdrhistogram::Histogram;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event as event_factory, publish_subscribe as ps_factory};
use puma_runtime::clock::monotonic_ns;
use puma_runtime::messages::State;
use puma_runtime::rt::{self, PmQosGuard, RtGranted, RtRequest};
use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::os::unix::net::UnixStream;
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

/// The hidden argument that marks the echo process (index 1 of its argument list).
pub const ECHO_ARG: &str = "__ipc-echo";

/// Bytes per message: the size of the state sample.
const PAYLOAD_BYTES: usize = core::mem::size_of::<State>();
// The raw-byte layout of [`Msg`] needs 28 bytes.
const _: () = assert!(PAYLOAD_BYTES >= 28);
/// iceoryx2 file-name prefix of the benchmark (distinct from the project's `puma_`).
const PREFIX: &[u8] = b"pumabench_";
/// Core of the initiator in `cross-core`.
const CROSS_INITIATOR_CORE: usize = 0;
/// Core of the echo (both placements) and of the initiator in `same-core`.
const ECHO_CORE: usize = 1;
/// SCHED_FIFO priority with `rt`.
const FIFO_PRIORITY: i32 = 80;
/// Start-up messages carry this bit in `seq`.
const HELLO_BIT: u64 = 1 << 63;
/// `seq` of the message that ends the echo.
const STOP_SEQ: u64 = u64::MAX;
/// Subscriber buffer (and the service's maximum).
const SUB_BUFFER: usize = 8;
/// How long the start-up handshake may take.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);
/// No message completed for this long: the run is aborted and the echo killed.
const STALL_TIMEOUT: Duration = Duration::from_secs(15);
/// A spinning initiator gives up waiting for one reply after this long.
const SPIN_TIMEOUT: Duration = Duration::from_secs(20);
/// A spinning echo that sees nothing for this long gives up.
const ECHO_IDLE_TIMEOUT: Duration = Duration::from_secs(25);
/// How long the echo may take to exit after the stop message.
const EXIT_TIMEOUT: Duration = Duration::from_secs(5);
/// Spinning receivers check their timeout every this many empty polls (a power of two).
const SPIN_CHECK_EVERY: u32 = 256;
/// Histogram range, ns (1 ns .. 100 s, 3 significant digits).
const HIST_MAX_NS: u64 = 100_000_000_000;

/// An IPC transport under test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Transport {
    /// iceoryx2 publish-subscribe; the receiver spins on `Subscriber::receive` (bounded).
    Iceoryx2BusyPoll,
    /// iceoryx2 publish-subscribe plus an event service; the receiver blocks in
    /// `Listener::blocking_wait`, then drains the subscriber (the project's design).
    Iceoryx2Event,
    /// A Unix domain stream socket pair, blocking reads.
    UnixSocket,
    /// Two pipes, one per direction, blocking reads.
    Pipe,
}

impl Transport {
    const ALL: [Transport; 4] = [
        Transport::Iceoryx2BusyPoll,
        Transport::Iceoryx2Event,
        Transport::UnixSocket,
        Transport::Pipe,
    ];

    fn name(self) -> &'static str {
        match self {
            Transport::Iceoryx2BusyPoll => "iceoryx2-busy-poll",
            Transport::Iceoryx2Event => "iceoryx2-event",
            Transport::UnixSocket => "unix-socket",
            Transport::Pipe => "pipe",
        }
    }

    fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == s)
    }

    fn is_iceoryx2(self) -> bool {
        matches!(self, Transport::Iceoryx2BusyPoll | Transport::Iceoryx2Event)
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
    fn cores(self) -> (usize, usize) {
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

/// Latency percentiles in microseconds (the same type every report of the project uses).
pub use puma_supervisor::accounting::Percentiles;

/// The result of one transport in one placement.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct IpcEntry {
    /// The transport.
    pub transport: Transport,
    /// The core placement.
    pub placement: Placement,
    /// Send stamp in the initiator to receipt in the echo, µs.
    pub one_way_us: Percentiles,
    /// Send stamp to receipt of the echo's reply in the initiator, µs.
    pub round_trip_us: Percentiles,
}

/// What [`run`] measures.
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
}

/// Why a measurement failed.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// The options cannot be run.
    #[error("invalid IPC benchmark options: {0}")]
    Options(String),
    /// iceoryx2 refused an operation.
    #[error("iceoryx2: {what}: {detail}")]
    Iceoryx {
        /// The operation.
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// A system call failed.
    #[error("{what}: {source}")]
    Io {
        /// The operation.
        what: String,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// The peer did not answer in time.
    #[error("timed out: {0}")]
    Timeout(String),
    /// The echo process failed, exited early or had to be killed.
    #[error("the echo process failed: {0}")]
    Echo(String),
    /// A message that does not fit the protocol.
    #[error("protocol violation: {0}")]
    Protocol(String),
    /// The echo process's command line is invalid.
    #[error("invalid echo arguments: {0}")]
    Args(String),
}

fn ice<E: core::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> IpcError {
    let what = what.into();
    move |e| IpcError::Iceoryx {
        what,
        detail: format!("{e:?}"),
    }
}

fn io_err(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> IpcError {
    let what = what.into();
    move |source| IpcError::Io { what, source }
}

/// The real-time knobs granted to both processes of one entry (see [`last_rt_granted`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RtReport {
    /// The transport.
    pub transport: Transport,
    /// The placement.
    pub placement: Placement,
    /// Whether both processes were pinned as the placement asks (false: cores missing, both
    /// ran unpinned).
    pub pinned: bool,
    /// Whether the spinning receivers yielded on every empty poll (busy-poll, same core).
    pub yielding: bool,
    /// The initiator's knobs; `None` where nothing was asked.
    pub initiator: RtGranted,
    /// The echo's knobs, as it reported them in its replies.
    pub echo: RtGranted,
}

static LAST_REPORTS: Mutex<Vec<RtReport>> = Mutex::new(Vec::new());
static RUN_COUNTER: AtomicU64 = AtomicU64::new(0);

/// The real-time knobs granted in each entry of the last [`run`] (empty before the first).
pub fn last_rt_granted() -> Vec<RtReport> {
    LAST_REPORTS.lock().map(|v| v.clone()).unwrap_or_default()
}

// ---------------------------------------------------------------------------------------------
// Messages

/// The part of a message the protocol uses; the rest of the 320 bytes is padding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct Msg {
    seq: u64,
    /// Initiator's send stamp, CLOCK_MONOTONIC ns.
    t_sent_ns: u64,
    /// Echo's receive stamp, CLOCK_MONOTONIC ns.
    t_echo_ns: u64,
    /// The echo's [`RtGranted::to_bits`].
    rt_bits: u32,
}

/// A state sample of zeros.
fn blank_state() -> State {
    // SAFETY: `State` is a `#[repr(C)]` `ZeroCopySend` sample made of integers and floats only
    // (self-contained, no pointers, no enums), for which all-zero bytes are a valid value.
    unsafe { core::mem::MaybeUninit::<State>::zeroed().assume_init() }
}

impl Msg {
    /// In a [`State`]: `seq`, `t_sent_ns`, `t_tick_received_ns` (echo stamp), `rt_granted`.
    fn write_state(&self, s: &mut State) {
        s.seq = self.seq;
        s.t_sent_ns = self.t_sent_ns;
        s.t_tick_received_ns = self.t_echo_ns;
        s.rt_granted = self.rt_bits;
    }

    fn from_state(s: &State) -> Self {
        Msg {
            seq: s.seq,
            t_sent_ns: s.t_sent_ns,
            t_echo_ns: s.t_tick_received_ns,
            rt_bits: s.rt_granted,
        }
    }

    /// As raw bytes (sockets, pipes): native-endian `seq`, `t_sent_ns`, `t_echo_ns`, `rt_bits`
    /// at offsets 0, 8, 16, 24; the rest untouched.
    fn write_bytes(&self, b: &mut [u8; PAYLOAD_BYTES]) {
        b[0..8].copy_from_slice(&self.seq.to_ne_bytes());
        b[8..16].copy_from_slice(&self.t_sent_ns.to_ne_bytes());
        b[16..24].copy_from_slice(&self.t_echo_ns.to_ne_bytes());
        b[24..28].copy_from_slice(&self.rt_bits.to_ne_bytes());
    }

    fn from_bytes(b: &[u8; PAYLOAD_BYTES]) -> Self {
        let u64_at = |i: usize| u64::from_ne_bytes(b[i..i + 8].try_into().expect("8 bytes"));
        Msg {
            seq: u64_at(0),
            t_sent_ns: u64_at(8),
            t_echo_ns: u64_at(16),
            rt_bits: u32::from_ne_bytes(b[24..28].try_into().expect("4 bytes")),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Statistics

fn new_histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, HIST_MAX_NS, 3).expect("valid histogram bounds")
}

/// Percentiles of a histogram of nanoseconds, in microseconds.
fn percentiles_us(h: &Histogram<u64>) -> Percentiles {
    if h.is_empty() {
        return Percentiles::default();
    }
    let us = |ns: u64| ns as f64 / 1000.0;
    Percentiles {
        p50: us(h.value_at_quantile(0.5)),
        p90: us(h.value_at_quantile(0.9)),
        p99: us(h.value_at_quantile(0.99)),
        p999: us(h.value_at_quantile(0.999)),
        max: us(h.max()),
        count: h.len(),
    }
}

// ---------------------------------------------------------------------------------------------
// The echo's command line

/// Everything the echo process needs, passed as `ECHO_ARG --key value ...`.
#[derive(Debug, Clone, PartialEq, Eq)]
struct EchoArgs {
    transport: Transport,
    /// Pin to this core.
    core: Option<usize>,
    /// SCHED_FIFO priority.
    fifo: Option<i32>,
    /// Hold /dev/cpu_dma_latency at 0.
    pm_qos: bool,
    /// sched_yield on every empty poll (busy-poll).
    yield_spin: bool,
    /// iceoryx2 service base name.
    name: Option<String>,
    /// Inherited (read, write) descriptors (socket: the same one twice).
    fds: Option<(RawFd, RawFd)>,
    /// Exit at once if this is no longer the parent.
    parent_pid: Option<u32>,
    /// A spinning echo gives up after this long without a message, ms.
    idle_timeout_ms: u64,
}

impl EchoArgs {
    fn to_args(&self) -> Vec<String> {
        let mut a = vec![
            ECHO_ARG.to_string(),
            "--transport".into(),
            self.transport.name().into(),
            "--core".into(),
            self.core.map_or("none".into(), |c| c.to_string()),
            "--fifo".into(),
            self.fifo.map_or("none".into(), |p| p.to_string()),
            "--pm-qos".into(),
            u8::from(self.pm_qos).to_string(),
            "--yield".into(),
            u8::from(self.yield_spin).to_string(),
            "--idle-timeout-ms".into(),
            self.idle_timeout_ms.to_string(),
        ];
        if let Some(n) = &self.name {
            a.extend(["--name".into(), n.clone()]);
        }
        if let Some((r, w)) = self.fds {
            a.extend(["--fds".into(), format!("{r},{w}")]);
        }
        if let Some(p) = self.parent_pid {
            a.extend(["--parent-pid".into(), p.to_string()]);
        }
        a
    }

    /// Parse the arguments after [`ECHO_ARG`].
    fn parse(args: &[String]) -> Result<Self, IpcError> {
        fn num<T: std::str::FromStr>(key: &str, v: &str) -> Result<T, IpcError> {
            v.parse()
                .map_err(|_| IpcError::Args(format!("{key}: not a number: {v:?}")))
        }
        fn opt_num<T: std::str::FromStr>(key: &str, v: &str) -> Result<Option<T>, IpcError> {
            if v == "none" {
                Ok(None)
            } else {
                num(key, v).map(Some)
            }
        }
        fn flag(key: &str, v: &str) -> Result<bool, IpcError> {
            match v {
                "0" => Ok(false),
                "1" => Ok(true),
                _ => Err(IpcError::Args(format!("{key}: expected 0 or 1, got {v:?}"))),
            }
        }
        let mut transport = None;
        let mut out = EchoArgs {
            transport: Transport::Pipe,
            core: None,
            fifo: None,
            pm_qos: false,
            yield_spin: false,
            name: None,
            fds: None,
            parent_pid: None,
            idle_timeout_ms: ECHO_IDLE_TIMEOUT.as_millis() as u64,
        };
        let mut it = args.iter();
        while let Some(key) = it.next() {
            let v = it
                .next()
                .ok_or_else(|| IpcError::Args(format!("{key}: missing value")))?;
            match key.as_str() {
                "--transport" => {
                    transport = Some(
                        Transport::from_name(v)
                            .ok_or_else(|| IpcError::Args(format!("unknown transport {v:?}")))?,
                    )
                }
                "--core" => out.core = opt_num(key, v)?,
                "--fifo" => out.fifo = opt_num(key, v)?,
                "--pm-qos" => out.pm_qos = flag(key, v)?,
                "--yield" => out.yield_spin = flag(key, v)?,
                "--idle-timeout-ms" => out.idle_timeout_ms = num(key, v)?,
                "--name" => out.name = Some(v.clone()),
                "--fds" => {
                    let (r, w) = v
                        .split_once(',')
                        .ok_or_else(|| IpcError::Args(format!("--fds: expected R,W, got {v:?}")))?;
                    out.fds = Some((num(key, r)?, num(key, w)?));
                }
                "--parent-pid" => out.parent_pid = Some(num(key, v)?),
                _ => return Err(IpcError::Args(format!("unknown argument {key:?}"))),
            }
        }
        out.transport = transport.ok_or_else(|| IpcError::Args("--transport missing".into()))?;
        if out.transport.is_iceoryx2() && out.name.is_none() {
            return Err(IpcError::Args("--name missing".into()));
        }
        if !out.transport.is_iceoryx2() && out.fds.is_none() {
            return Err(IpcError::Args("--fds missing".into()));
        }
        Ok(out)
    }
}

// ---------------------------------------------------------------------------------------------
// iceoryx2 plumbing

type Ipc = ipc::Service;
type PubSubService = ps_factory::PortFactory<Ipc, State, ()>;
type EventService = event_factory::PortFactory<Ipc>;

fn bench_config() -> Result<Config, IpcError> {
    let mut cfg = Config::global_config().clone();
    cfg.global.prefix = FileName::new(PREFIX).map_err(ice("config prefix"))?;
    Ok(cfg)
}

fn make_node(cfg: &Config, name: &str) -> Result<Node<Ipc>, IpcError> {
    let node_name = NodeName::new(name).map_err(ice(format!("node name {name}")))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(ice(format!("creating node {name}")))
}

fn service_name(s: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(s).map_err(ice(format!("service name {s}")))
}

/// The services of one entry; `create` in the initiator, `open` in the echo.
fn pubsub(node: &Node<Ipc>, name: &str, create: bool) -> Result<PubSubService, IpcError> {
    let sn = service_name(name)?;
    let b = node.service_builder(&sn).publish_subscribe::<State>();
    if create {
        b.max_publishers(1)
            .max_subscribers(1)
            .max_nodes(3)
            .history_size(0)
            .subscriber_max_buffer_size(SUB_BUFFER)
            .subscriber_max_borrowed_samples(2)
            .enable_safe_overflow(true)
            .create()
            .map_err(ice(format!("creating service {name}")))
    } else {
        b.open().map_err(ice(format!("opening service {name}")))
    }
}

fn event(node: &Node<Ipc>, name: &str, create: bool) -> Result<EventService, IpcError> {
    let sn = service_name(name)?;
    let b = node.service_builder(&sn).event();
    if create {
        b.max_notifiers(2)
            .max_listeners(1)
            .max_nodes(3)
            .create()
            .map_err(ice(format!("creating service {name}")))
    } else {
        b.open().map_err(ice(format!("opening service {name}")))
    }
}

/// Retry `f` with back-off until it succeeds or `timeout` passes.
fn retry<T>(timeout: Duration, mut f: impl FnMut() -> Result<T, IpcError>) -> Result<T, IpcError> {
    let start = Instant::now();
    let mut wait = Duration::from_millis(1);
    loop {
        match f() {
            Ok(v) => return Ok(v),
            Err(e) if start.elapsed() >= timeout => return Err(e),
            Err(_) => {
                std::thread::sleep(wait);
                wait = (wait * 2).min(Duration::from_millis(50));
            }
        }
    }
}

struct ServiceNames {
    ping: String,
    pong: String,
    ping_wake: String,
    pong_wake: String,
}

impl ServiceNames {
    fn new(base: &str) -> Self {
        ServiceNames {
            ping: format!("{base}/ping"),
            pong: format!("{base}/pong"),
            ping_wake: format!("{base}/ping-wake"),
            pong_wake: format!("{base}/pong-wake"),
        }
    }
}

/// iceoryx2's own cleanup of dead nodes (and their services) under the benchmark prefix.
fn cleanup_dead_nodes(cfg: &Config) {
    let _ = Node::<Ipc>::list(cfg, |state| {
        if let NodeState::Dead(view) = state {
            let _ = view.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    });
}

// ---------------------------------------------------------------------------------------------
// Shared between the initiator's main thread and its watchdog

#[derive(Default)]
struct Control {
    /// Set by the watchdog: stop waiting, the echo is gone or the run stalled.
    abort: AtomicBool,
    /// Set by the main thread before it stops the echo (its exit is expected from now on).
    finishing: AtomicBool,
    /// Set with `finishing` on error paths: kill the echo at once.
    kill_now: AtomicBool,
    /// Round trips completed.
    progress: AtomicU64,
    /// Why the watchdog aborted.
    reason: Mutex<Option<String>>,
}

impl Control {
    fn aborted(&self) -> Option<IpcError> {
        self.abort.load(Ordering::Relaxed).then(|| {
            IpcError::Echo(
                self.reason
                    .lock()
                    .ok()
                    .and_then(|r| r.clone())
                    .unwrap_or_else(|| "aborted".into()),
            )
        })
    }
}

struct WatchdogOutcome {
    status: Option<ExitStatus>,
    /// Why the watchdog aborted the run (None: it did not).
    reason: Option<String>,
    /// The watchdog killed the echo (the status is then its doing).
    killed: bool,
}

/// Owns the echo process: detects its early exit and stalls, kills and reaps it.
struct Watchdog {
    ctl: Arc<Control>,
    handle: Option<std::thread::JoinHandle<WatchdogOutcome>>,
}

impl Watchdog {
    /// Start watching `child`. With `wake`, the watchdog opens that event service and notifies
    /// it when it aborts, so an initiator blocked in `Listener::blocking_wait` wakes up.
    fn start(
        child: Child,
        ctl: Arc<Control>,
        wake: Option<(Config, String, String)>,
    ) -> Result<Self, IpcError> {
        let (ready_tx, ready_rx) = mpsc::channel::<Result<(), IpcError>>();
        let c = ctl.clone();
        let handle = std::thread::Builder::new()
            .name("ipc-watchdog".into())
            .spawn(move || watchdog_thread(child, c, wake, ready_tx))
            .map_err(io_err("spawning the watchdog thread"))?;
        let mut wd = Watchdog {
            ctl,
            handle: Some(handle),
        };
        match ready_rx.recv_timeout(CONNECT_TIMEOUT) {
            Ok(Ok(())) => Ok(wd),
            Ok(Err(e)) => {
                wd.stop_now();
                Err(e)
            }
            Err(_) => {
                wd.stop_now();
                Err(IpcError::Timeout("the watchdog did not start".into()))
            }
        }
    }

    fn join(&mut self) -> WatchdogOutcome {
        self.handle
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or(WatchdogOutcome {
                status: None,
                reason: Some("watchdog thread panicked".into()),
                killed: false,
            })
    }

    /// The echo is expected to exit now: wait for it (killed after [`EXIT_TIMEOUT`]).
    fn finish(mut self) -> WatchdogOutcome {
        self.ctl.finishing.store(true, Ordering::SeqCst);
        self.join()
    }

    /// Kill the echo at once and reap it.
    fn stop_now(&mut self) -> WatchdogOutcome {
        self.ctl.kill_now.store(true, Ordering::SeqCst);
        self.ctl.finishing.store(true, Ordering::SeqCst);
        self.join()
    }
}

impl Drop for Watchdog {
    fn drop(&mut self) {
        if self.handle.is_some() {
            self.stop_now();
        }
    }
}

fn watchdog_thread(
    mut child: Child,
    ctl: Arc<Control>,
    wake: Option<(Config, String, String)>,
    ready: mpsc::Sender<Result<(), IpcError>>,
) -> WatchdogOutcome {
    // Never compete with the measured threads at their priority.
    rt::reset_to_normal_scheduling();
    let exited = |status: ExitStatus, reason: Option<String>| WatchdogOutcome {
        status: Some(status),
        reason,
        killed: false,
    };
    let kill = |child: &mut Child, reason: Option<String>| {
        let _ = child.kill();
        WatchdogOutcome {
            status: child.wait().ok(),
            reason,
            killed: true,
        }
    };
    // Tuple order: the notifier drops before its service and node.
    let waker: Option<(Notifier<Ipc>, EventService, Node<Ipc>)> = match wake {
        None => None,
        Some((cfg, node_name, svc)) => {
            let r = make_node(&cfg, &node_name).and_then(|node| {
                let s = event(&node, &svc, false)?;
                let n = s
                    .notifier_builder()
                    .create()
                    .map_err(ice("creating the watchdog's notifier"))?;
                Ok((n, s, node))
            });
            match r {
                Ok(w) => Some(w),
                Err(e) => {
                    let _ = ready.send(Err(e));
                    return kill(&mut child, None);
                }
            }
        }
    };
    let _ = ready.send(Ok(()));
    let abort = |reason: String| {
        if let Ok(mut r) = ctl.reason.lock() {
            *r = Some(reason.clone());
        }
        ctl.abort.store(true, Ordering::SeqCst);
        if let Some((n, _, _)) = &waker {
            let _ = n.notify();
        }
        Some(reason)
    };
    let mut last_progress = 0;
    let mut last_change = Instant::now();
    while !ctl.finishing.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(10));
        match child.try_wait() {
            Ok(Some(status)) if ctl.finishing.load(Ordering::SeqCst) => {
                return exited(status, None);
            }
            Ok(Some(status)) => {
                return exited(status, abort(format!("exited early ({status})")));
            }
            Ok(None) => {}
            Err(e) => {
                let reason = abort(format!("cannot watch it: {e}"));
                return kill(&mut child, reason);
            }
        }
        let p = ctl.progress.load(Ordering::Relaxed);
        if p != last_progress {
            last_progress = p;
            last_change = Instant::now();
        } else if last_change.elapsed() > STALL_TIMEOUT {
            // Kill first: a blocked socket/pipe read then sees EOF.
            let reason = format!(
                "no round trip completed for {} s after {p}; killed it",
                STALL_TIMEOUT.as_secs()
            );
            let mut out = kill(&mut child, None);
            out.reason = abort(reason);
            return out;
        }
    }
    let deadline = Instant::now() + EXIT_TIMEOUT;
    loop {
        match child.try_wait() {
            Ok(Some(status)) => return exited(status, None),
            Ok(None) if !ctl.kill_now.load(Ordering::SeqCst) && Instant::now() < deadline => {
                std::thread::sleep(Duration::from_millis(1));
            }
            _ => {
                let reason = (!ctl.kill_now.load(Ordering::SeqCst)).then(|| {
                    format!(
                        "did not exit within {} s of the stop message; killed it",
                        EXIT_TIMEOUT.as_secs()
                    )
                });
                return kill(&mut child, reason);
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The initiator's thread state, restored after each entry

struct ThreadSched {
    policy: libc::c_int,
    param: libc::sched_param,
    cpus: Option<libc::cpu_set_t>,
}

impl ThreadSched {
    fn save() -> Self {
        // SAFETY: pid 0 is the calling thread; the out-pointers are valid.
        unsafe {
            let policy = libc::sched_getscheduler(0);
            let mut param: libc::sched_param = core::mem::zeroed();
            libc::sched_getparam(0, &mut param);
            let mut cpus: libc::cpu_set_t = core::mem::zeroed();
            let ok =
                libc::sched_getaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &mut cpus) == 0;
            ThreadSched {
                policy: policy.max(0),
                param,
                cpus: ok.then_some(cpus),
            }
        }
    }

    fn restore(&self) {
        // SAFETY: valid pointers; pid 0 is the calling thread.
        unsafe {
            libc::sched_setscheduler(0, self.policy, &self.param);
            if let Some(cpus) = &self.cpus {
                libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), cpus);
            }
        }
    }
}

/// The initiator's RT knobs of one entry; restores the thread's previous state on drop.
struct RtScope {
    saved: ThreadSched,
    _pm_qos: Option<PmQosGuard>,
}

impl Drop for RtScope {
    fn drop(&mut self) {
        self.saved.restore();
    }
}

// ---------------------------------------------------------------------------------------------
// The initiator's side of each transport

trait Link {
    /// Start-up: repeat hellos until the echo answers; returns its reply.
    fn hello(&mut self, ctl: &Control) -> Result<Msg, IpcError>;
    /// Send one message.
    fn send(&mut self, m: &Msg) -> Result<(), IpcError>;
    /// Wait for the reply to `seq` (older replies are skipped).
    fn recv(&mut self, seq: u64, ctl: &Control) -> Result<Msg, IpcError>;
    /// Tell the echo to exit.
    fn stop(&mut self) -> Result<(), IpcError>;
}

/// Initiator ports; fields drop in order: ports, services, node.
struct IoxLink {
    tx: Publisher<Ipc, State, ()>,
    rx: Subscriber<Ipc, State, ()>,
    /// (ping-wake notifier, pong-wake listener) for the event transport.
    wake: Option<(Notifier<Ipc>, Listener<Ipc>)>,
    _services: (
        PubSubService,
        PubSubService,
        Option<(EventService, EventService)>,
    ),
    _node: Node<Ipc>,
    yield_spin: bool,
    out: State,
}

impl IoxLink {
    fn create(
        cfg: &Config,
        id: &str,
        names: &ServiceNames,
        with_events: bool,
        yield_spin: bool,
    ) -> Result<Self, IpcError> {
        let node = make_node(cfg, &format!("pumabench-ipc-initiator/{id}"))?;
        let ping = pubsub(&node, &names.ping, true)?;
        let pong = pubsub(&node, &names.pong, true)?;
        let events = if with_events {
            Some((
                event(&node, &names.ping_wake, true)?,
                event(&node, &names.pong_wake, true)?,
            ))
        } else {
            None
        };
        let tx = ping
            .publisher_builder()
            .create()
            .map_err(ice("creating the ping publisher"))?;
        let rx = pong
            .subscriber_builder()
            .buffer_size(SUB_BUFFER)
            .create()
            .map_err(ice("creating the pong subscriber"))?;
        let wake = match &events {
            Some((ping_wake, pong_wake)) => Some((
                ping_wake
                    .notifier_builder()
                    .create()
                    .map_err(ice("creating the ping-wake notifier"))?,
                pong_wake
                    .listener_builder()
                    .create()
                    .map_err(ice("creating the pong-wake listener"))?,
            )),
            None => None,
        };
        Ok(IoxLink {
            tx,
            rx,
            wake,
            _services: (ping, pong, events),
            _node: node,
            yield_spin,
            out: blank_state(),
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
}

impl Link for IoxLink {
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
        match &self.wake {
            Some((_, listener)) => loop {
                listener
                    .blocking_wait(|_| {})
                    .map_err(ice("listener blocking_wait"))?;
                while let Some(s) = self.rx.receive().map_err(ice("receive"))? {
                    let m = Msg::from_state(&s);
                    if m.seq == seq {
                        return Ok(m);
                    }
                }
                if let Some(e) = ctl.aborted() {
                    return Err(e);
                }
            },
            None => {
                let start = monotonic_ns();
                let mut spins: u32 = 0;
                loop {
                    while let Some(s) = self.rx.receive().map_err(ice("receive"))? {
                        let m = Msg::from_state(&s);
                        if m.seq == seq {
                            return Ok(m);
                        }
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
    }

    fn stop(&mut self) -> Result<(), IpcError> {
        self.send(&Msg {
            seq: STOP_SEQ,
            ..Msg::default()
        })
    }
}

/// Socket or pipes: blocking reads and writes of whole 320-byte messages.
struct StreamLink {
    r: File,
    w: Option<File>,
    buf: [u8; PAYLOAD_BYTES],
}

impl StreamLink {
    fn read_msg(&mut self) -> Result<Msg, IpcError> {
        self.r
            .read_exact(&mut self.buf)
            .map_err(io_err("reading a reply (the echo closed its end?)"))?;
        Ok(Msg::from_bytes(&self.buf))
    }
}

impl Link for StreamLink {
    fn hello(&mut self, _ctl: &Control) -> Result<Msg, IpcError> {
        // A stream loses nothing: one hello, one reply (the watchdog kills a hung echo, and a
        // dead one closes its end).
        self.send(&Msg {
            seq: HELLO_BIT,
            ..Msg::default()
        })?;
        let m = self.read_msg()?;
        if m.seq != HELLO_BIT {
            return Err(IpcError::Protocol(format!(
                "expected the hello reply, got seq {:#x}",
                m.seq
            )));
        }
        Ok(m)
    }

    #[inline]
    fn send(&mut self, m: &Msg) -> Result<(), IpcError> {
        m.write_bytes(&mut self.buf);
        let w = self
            .w
            .as_mut()
            .ok_or_else(|| IpcError::Protocol("send after stop".into()))?;
        w.write_all(&self.buf)
            .map_err(io_err("writing a message (the echo closed its end?)"))
    }

    #[inline]
    fn recv(&mut self, seq: u64, _ctl: &Control) -> Result<Msg, IpcError> {
        let m = self.read_msg()?;
        if m.seq != seq {
            return Err(IpcError::Protocol(format!(
                "expected the reply to {seq}, got {}",
                m.seq
            )));
        }
        Ok(m)
    }

    fn stop(&mut self) -> Result<(), IpcError> {
        self.send(&Msg {
            seq: STOP_SEQ,
            ..Msg::default()
        })?;
        // Closing our write end also ends the echo (EOF).
        self.w = None;
        Ok(())
    }
}

fn new_pipe() -> Result<(OwnedFd, OwnedFd), IpcError> {
    let mut fds = [0 as libc::c_int; 2];
    // SAFETY: `fds` has room for the two descriptors pipe2 writes.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(IpcError::Io {
            what: "pipe2".into(),
            source: std::io::Error::last_os_error(),
        });
    }
    // SAFETY: pipe2 just returned these descriptors; nothing else owns them.
    Ok(unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) })
}

// ---------------------------------------------------------------------------------------------
// One entry

fn fresh_id() -> String {
    let n = RUN_COUNTER.fetch_add(1, Ordering::Relaxed);
    format!(
        "{}-{n}-{:x}",
        std::process::id(),
        monotonic_ns() & 0xffff_ffff
    )
}

fn spawn_echo(args: &EchoArgs, inherit: &[RawFd]) -> Result<Child, IpcError> {
    let exe = std::env::current_exe().map_err(io_err("locating the benchmark binary"))?;
    let mut cmd = Command::new(exe);
    cmd.args(args.to_args())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit());
    let fds: Vec<RawFd> = inherit.to_vec();
    // SAFETY: runs in the forked child before exec; only async-signal-safe calls (fcntl, prctl)
    // on descriptors and flags of the child itself, no allocation.
    unsafe {
        cmd.pre_exec(move || {
            for &fd in &fds {
                if libc::fcntl(fd, libc::F_SETFD, 0) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
            }
            // The echo dies with the initiator's thread.
            libc::prctl(
                libc::PR_SET_PDEATHSIG,
                libc::SIGKILL as libc::c_ulong,
                0,
                0,
                0,
            );
            Ok(())
        });
    }
    cmd.spawn().map_err(io_err("spawning the echo process"))
}

fn run_one(
    cfg: &Config,
    transport: Transport,
    placement: Placement,
    opts: &IpcOptions,
) -> Result<(IpcEntry, RtReport), IpcError> {
    let id = fresh_id();
    let (init_core, echo_core) = placement.cores();
    let available = core_affinity::get_core_ids().unwrap_or_default();
    let pinned = [init_core, echo_core]
        .iter()
        .all(|c| available.iter().any(|a| a.id == *c));
    let busy = transport == Transport::Iceoryx2BusyPoll;
    let yield_spin = busy && (placement == Placement::SameCore || !pinned);
    let fifo = (opts.rt && !busy).then_some(FIFO_PRIORITY);
    let base = format!("pumabench/ipc/{id}");
    let names = ServiceNames::new(&base);
    let mut echo_args = EchoArgs {
        transport,
        core: pinned.then_some(echo_core),
        fifo,
        pm_qos: opts.rt,
        yield_spin,
        name: None,
        fds: None,
        parent_pid: Some(std::process::id()),
        idle_timeout_ms: ECHO_IDLE_TIMEOUT.as_millis() as u64,
    };

    let ctl = Arc::new(Control::default());
    let initiator_req = RtRequest {
        fifo_priority: fifo,
        core: pinned.then_some(init_core),
        mlockall: false,
        timer_slack: false,
        pm_qos: opts.rt,
    };
    // Each arm keeps our ends and closes the child's once it has them.
    let (initiator, echo_bits, one_way, round_trip) = match transport {
        Transport::Iceoryx2BusyPoll | Transport::Iceoryx2Event => {
            let with_events = transport == Transport::Iceoryx2Event;
            let link = IoxLink::create(cfg, &id, &names, with_events, yield_spin)?;
            echo_args.name = Some(base.clone());
            let child = spawn_echo(&echo_args, &[])?;
            let wake = with_events.then(|| {
                (
                    cfg.clone(),
                    format!("pumabench-ipc-watchdog/{id}"),
                    names.pong_wake.clone(),
                )
            });
            let wd = Watchdog::start(child, ctl.clone(), wake)?;
            drive(link, wd, &ctl, opts, &initiator_req)?
        }
        Transport::UnixSocket => {
            let (ours, theirs) = UnixStream::pair().map_err(io_err("socketpair"))?;
            let fd = theirs.as_raw_fd();
            echo_args.fds = Some((fd, fd));
            let child = spawn_echo(&echo_args, &[fd])?;
            drop(theirs);
            let wd = Watchdog::start(child, ctl.clone(), None)?;
            let w = ours.try_clone().map_err(io_err("dup"))?;
            let link = StreamLink {
                r: File::from(OwnedFd::from(ours)),
                w: Some(File::from(OwnedFd::from(w))),
                buf: [0; PAYLOAD_BYTES],
            };
            drive(link, wd, &ctl, opts, &initiator_req)?
        }
        Transport::Pipe => {
            let (ping_r, ping_w) = new_pipe()?;
            let (pong_r, pong_w) = new_pipe()?;
            let fds = (ping_r.as_raw_fd(), pong_w.as_raw_fd());
            echo_args.fds = Some(fds);
            let child = spawn_echo(&echo_args, &[fds.0, fds.1])?;
            drop((ping_r, pong_w));
            let wd = Watchdog::start(child, ctl.clone(), None)?;
            let link = StreamLink {
                r: File::from(pong_r),
                w: Some(File::from(ping_w)),
                buf: [0; PAYLOAD_BYTES],
            };
            drive(link, wd, &ctl, opts, &initiator_req)?
        }
    };
    Ok((
        IpcEntry {
            transport,
            placement,
            one_way_us: percentiles_us(&one_way),
            round_trip_us: percentiles_us(&round_trip),
        },
        RtReport {
            transport,
            placement,
            pinned,
            yielding: yield_spin,
            initiator,
            echo: RtGranted::from_bits(echo_bits),
        },
    ))
}

/// The initiator's part of one entry once the echo runs: its RT knobs (the child and the
/// watchdog exist already, so they do not inherit them), the measurement, the stop, the echo's
/// exit. Returns the initiator's knobs, the echo's RT bits and the histograms.
fn drive<L: Link>(
    mut link: L,
    watchdog: Watchdog,
    ctl: &Control,
    opts: &IpcOptions,
    req: &RtRequest,
) -> Result<(RtGranted, u32, Histogram<u64>, Histogram<u64>), IpcError> {
    let saved = ThreadSched::save();
    let (initiator, pm_qos, _warnings) = rt::apply(req, "ipc initiator");
    let scope = RtScope {
        saved,
        _pm_qos: pm_qos,
    };
    let result = measure(&mut link, opts, ctl);
    drop(scope);
    let (echo_bits, one_way, round_trip) = match result {
        Ok(v) => v,
        Err(e) => {
            let mut wd = watchdog;
            let outcome = wd.stop_now();
            drop(link);
            return Err(match (outcome.reason, outcome.status) {
                (_, _) if matches!(e, IpcError::Echo(_)) => e,
                (Some(reason), _) => IpcError::Echo(format!("{reason}; then: {e}")),
                (None, Some(status)) if !outcome.killed && !status.success() => {
                    IpcError::Echo(format!("exited ({status}); then: {e}"))
                }
                (None, _) => e,
            });
        }
    };
    let stopped = link.stop();
    let outcome = watchdog.finish();
    drop(link);
    stopped?;
    if let Some(reason) = outcome.reason {
        return Err(IpcError::Echo(reason));
    }
    match outcome.status {
        Some(s) if s.success() => Ok((initiator, echo_bits, one_way, round_trip)),
        Some(s) => Err(IpcError::Echo(format!("exited with {s}"))),
        None => Err(IpcError::Echo("exit status unknown".into())),
    }
}

/// Handshake, warm-up and the measured round trips. Returns the echo's RT bits and the one-way
/// and round-trip histograms (ns).
fn measure<L: Link>(
    link: &mut L,
    opts: &IpcOptions,
    ctl: &Control,
) -> Result<(u32, Histogram<u64>, Histogram<u64>), IpcError> {
    let hello = link.hello(ctl)?;
    let mut one_way = new_histogram();
    let mut round_trip = new_histogram();
    let warmup = opts.warmup as u64;
    let total = warmup + opts.iterations as u64;
    for seq in 0..total {
        let t0 = monotonic_ns();
        link.send(&Msg {
            seq,
            t_sent_ns: t0,
            ..Msg::default()
        })?;
        let reply = link.recv(seq, ctl)?;
        let t2 = monotonic_ns();
        if reply.t_sent_ns != t0 {
            return Err(IpcError::Protocol(format!(
                "reply to {seq} carries another send stamp"
            )));
        }
        if seq >= warmup {
            one_way.saturating_record(reply.t_echo_ns.saturating_sub(t0));
            round_trip.saturating_record(t2.saturating_sub(t0));
        }
        ctl.progress.store(seq + 1, Ordering::Relaxed);
    }
    Ok((hello.rt_bits, one_way, round_trip))
}

/// Runs every transport x placement; returns one entry each. `on_progress(done, total)` is
/// called after each entry.
///
/// Each entry spawns a fresh echo process (`std::env::current_exe()` with [`ECHO_ARG`]), so the
/// binary's `main` must call [`maybe_run_echo`] first. The knobs granted are available from
/// [`last_rt_granted`] afterwards (and noted by [`table`]). Sets iceoryx2's log level to `Fatal`
/// unless `IOX2_LOG_LEVEL` says otherwise, like the project's binaries.
pub fn run(
    opts: &IpcOptions,
    on_progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<IpcEntry>, IpcError> {
    if opts.iterations == 0 {
        return Err(IpcError::Options("iterations must be at least 1".into()));
    }
    if (opts.warmup as u64).saturating_add(opts.iterations as u64) >= HELLO_BIT {
        return Err(IpcError::Options("too many iterations".into()));
    }
    set_log_level_from_env_or(LogLevel::Fatal);
    let cfg = bench_config()?;
    cleanup_dead_nodes(&cfg);
    let total = opts.transports.len() * opts.placements.len();
    let mut entries = Vec::with_capacity(total);
    let mut reports = Vec::with_capacity(total);
    for &t in &opts.transports {
        for &p in &opts.placements {
            let (entry, report) = run_one(&cfg, t, p, opts)?;
            entries.push(entry);
            reports.push(report);
            if let Ok(mut last) = LAST_REPORTS.lock() {
                *last = reports.clone();
            }
            on_progress(entries.len(), total);
        }
    }
    Ok(entries)
}

// ---------------------------------------------------------------------------------------------
// The echo process

/// If `args` (`std::env::args().collect()`) carry [`ECHO_ARG`] at index 1, run the echo side
/// and return `Some(exit code)` (0 on success; the error goes to stderr); otherwise `None`.
pub fn maybe_run_echo(args: &[String]) -> Option<i32> {
    if args.get(1).map(String::as_str) != Some(ECHO_ARG) {
        return None;
    }
    let code = match EchoArgs::parse(&args[2..]).and_then(|a| run_echo(&a)) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("puma-bench {ECHO_ARG}: {e}");
            match e {
                IpcError::Args(_) => 2,
                IpcError::Timeout(_) => 3,
                _ => 1,
            }
        }
    };
    Some(code)
}

fn run_echo(a: &EchoArgs) -> Result<(), IpcError> {
    // SAFETY: no pointers.
    unsafe {
        libc::prctl(
            libc::PR_SET_PDEATHSIG,
            libc::SIGKILL as libc::c_ulong,
            0,
            0,
            0,
        )
    };
    if let Some(ppid) = a.parent_pid {
        // SAFETY: no arguments.
        if unsafe { libc::getppid() } as u32 != ppid {
            return Err(IpcError::Echo("the initiator is gone".into()));
        }
    }
    let req = RtRequest {
        fifo_priority: a.fifo,
        core: a.core,
        mlockall: false,
        timer_slack: false,
        pm_qos: a.pm_qos,
    };
    let idle = Duration::from_millis(a.idle_timeout_ms);
    match a.transport {
        Transport::Iceoryx2BusyPoll | Transport::Iceoryx2Event => {
            set_log_level_from_env_or(LogLevel::Fatal);
            let base = a.name.as_deref().unwrap_or_default();
            echo_iceoryx2(a.transport, base, &req, a.yield_spin, idle)
        }
        Transport::UnixSocket | Transport::Pipe => {
            let (rfd, wfd) = a.fds.expect("checked by parse");
            for fd in [rfd, wfd] {
                // SAFETY: F_GETFD only queries the descriptor.
                if fd < 0 || unsafe { libc::fcntl(fd, libc::F_GETFD) } < 0 {
                    return Err(IpcError::Args(format!("descriptor {fd} is not open")));
                }
            }
            // SAFETY: the initiator passed these descriptors to us across exec; nothing else in
            // this process owns them.
            let r = unsafe { OwnedFd::from_raw_fd(rfd) };
            let w = if wfd == rfd {
                r.try_clone().map_err(io_err("dup"))?
            } else {
                // SAFETY: as above.
                unsafe { OwnedFd::from_raw_fd(wfd) }
            };
            echo_stream(File::from(r), File::from(w), &req)
        }
    }
}

fn echo_stream(mut r: File, mut w: File, req: &RtRequest) -> Result<(), IpcError> {
    let (granted, _pm_qos, _warnings) = rt::apply(req, "ipc echo");
    let bits = granted.to_bits();
    let mut buf = [0u8; PAYLOAD_BYTES];
    loop {
        match r.read_exact(&mut buf) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(()),
            Err(e) => return Err(io_err("reading a message")(e)),
        }
        let t1 = monotonic_ns();
        let mut m = Msg::from_bytes(&buf);
        if m.seq == STOP_SEQ {
            return Ok(());
        }
        m.t_echo_ns = t1;
        m.rt_bits = bits;
        m.write_bytes(&mut buf);
        w.write_all(&buf).map_err(io_err("writing a reply"))?;
    }
}

fn echo_iceoryx2(
    transport: Transport,
    base: &str,
    req: &RtRequest,
    yield_spin: bool,
    idle: Duration,
) -> Result<(), IpcError> {
    let cfg = bench_config()?;
    let names = ServiceNames::new(base);
    let id = base.rsplit('/').next().unwrap_or(base);
    let node = make_node(&cfg, &format!("pumabench-ipc-echo/{id}"))?;
    let ping = retry(CONNECT_TIMEOUT, || pubsub(&node, &names.ping, false))?;
    let pong = retry(CONNECT_TIMEOUT, || pubsub(&node, &names.pong, false))?;
    let rx = ping
        .subscriber_builder()
        .buffer_size(SUB_BUFFER)
        .create()
        .map_err(ice("creating the ping subscriber"))?;
    let tx = pong
        .publisher_builder()
        .create()
        .map_err(ice("creating the pong publisher"))?;
    let (granted, _pm_qos, _warnings) = rt::apply(req, "ipc echo");
    let bits = granted.to_bits();
    let mut out = blank_state();
    // Echo every sample; Ok(true) on the stop message.
    let mut echo_all = |after: &dyn Fn()| -> Result<Option<bool>, IpcError> {
        let mut any = false;
        while let Some(s) = rx.receive().map_err(ice("receive"))? {
            let t1 = monotonic_ns();
            let mut m = Msg::from_state(&s);
            drop(s);
            if m.seq == STOP_SEQ {
                return Ok(Some(true));
            }
            m.t_echo_ns = t1;
            m.rt_bits = bits;
            m.write_state(&mut out);
            tx.send_copy(out).map_err(ice("send"))?;
            after();
            any = true;
        }
        Ok(any.then_some(false))
    };
    if transport == Transport::Iceoryx2Event {
        let ping_wake = retry(CONNECT_TIMEOUT, || event(&node, &names.ping_wake, false))?;
        let pong_wake = retry(CONNECT_TIMEOUT, || event(&node, &names.pong_wake, false))?;
        let listener = ping_wake
            .listener_builder()
            .create()
            .map_err(ice("creating the ping-wake listener"))?;
        let notifier = pong_wake
            .notifier_builder()
            .create()
            .map_err(ice("creating the pong-wake notifier"))?;
        let notify_failed = std::cell::Cell::new(None);
        loop {
            // Blocks without bound: a dead initiator kills us (PDEATHSIG), a stalled one
            // through its watchdog.
            listener
                .blocking_wait(|_| {})
                .map_err(ice("listener blocking_wait"))?;
            let r = echo_all(&|| {
                if let Err(e) = notifier.notify() {
                    notify_failed.set(Some(format!("{e:?}")));
                }
            })?;
            if let Some(e) = notify_failed.take() {
                return Err(IpcError::Iceoryx {
                    what: "notify".into(),
                    detail: e,
                });
            }
            if r == Some(true) {
                return Ok(());
            }
        }
    } else {
        let idle_ns = idle.as_nanos() as u64;
        let mut last = monotonic_ns();
        let mut spins: u32 = 0;
        loop {
            match echo_all(&|| {})? {
                Some(true) => return Ok(()),
                Some(false) => {
                    spins = 0;
                    last = monotonic_ns();
                }
                None => {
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
}

// ---------------------------------------------------------------------------------------------
// Report

fn fmt_us(v: f64) -> String {
    if v < 10.0 {
        format!("{v:.2}")
    } else if v < 1000.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.0}")
    }
}

fn knobs(g: &RtGranted) -> String {
    let k = [
        ("fifo", g.sched_fifo),
        ("pin", g.affinity),
        ("pm-qos", g.pm_qos),
        ("mlock", g.mlockall),
        ("slack", g.timer_slack),
    ];
    let parts: Vec<String> = k
        .iter()
        .filter_map(|(name, v)| {
            v.map(|ok| {
                if ok {
                    name.to_string()
                } else {
                    format!("{name}:refused")
                }
            })
        })
        .collect();
    if parts.is_empty() {
        "none".into()
    } else {
        parts.join(",")
    }
}

/// A readable table of the entries (µs), with notes on the method and, for entries of the last
/// [`run`], the real-time knobs each process was granted.
pub fn table(entries: &[IpcEntry]) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "IPC latency between two processes, {PAYLOAD_BYTES}-byte payload (µs)"
    );
    let _ = writeln!(
        s,
        "{:<19} {:<11} {:<10} {:>8} {:>8} {:>8} {:>8} {:>9} {:>8}",
        "transport", "placement", "path", "p50", "p90", "p99", "p99.9", "max", "count"
    );
    for e in entries {
        for (path, p) in [("one-way", &e.one_way_us), ("round-trip", &e.round_trip_us)] {
            let _ = writeln!(
                s,
                "{:<19} {:<11} {:<10} {:>8} {:>8} {:>8} {:>8} {:>9} {:>8}",
                e.transport,
                e.placement,
                path,
                fmt_us(p.p50),
                fmt_us(p.p90),
                fmt_us(p.p99),
                fmt_us(p.p999),
                fmt_us(p.max),
                p.count
            );
        }
    }
    let _ = writeln!(s, "notes:");
    let _ = writeln!(
        s,
        "- one-way = echo's receive stamp - initiator's send stamp (one CLOCK_MONOTONIC); round-trip = initiator's receipt of the echo - send stamp"
    );
    let _ = writeln!(
        s,
        "- same-core: both processes on core {ECHO_CORE}; cross-core: initiator on core {CROSS_INITIATOR_CORE}, echo on core {ECHO_CORE}"
    );
    let _ = writeln!(
        s,
        "- iceoryx2-busy-poll: the receivers spin on Subscriber::receive (bounded by timeouts) and stay SCHED_OTHER even with rt (a SCHED_FIFO spinner starves its core); same-core busy-poll yields (sched_yield) on every empty poll, so it measures a context switch"
    );
    let _ = writeln!(
        s,
        "- iceoryx2-event: Listener::blocking_wait, then drain the subscriber (event service with iceoryx2's defaults, event_id_max_value 255); unix-socket / pipe: blocking read of whole messages"
    );
    let reports = last_rt_granted();
    let mut knob_lines = Vec::new();
    for e in entries {
        if let Some(r) = reports
            .iter()
            .find(|r| r.transport == e.transport && r.placement == e.placement)
        {
            let mut line = format!(
                "  {:<19} {:<11} initiator: {}; echo: {}",
                r.transport,
                r.placement,
                knobs(&r.initiator),
                knobs(&r.echo)
            );
            if !r.pinned {
                line.push_str(" (UNPINNED: a core of this placement is missing)");
            }
            if r.yielding {
                line.push_str(" (yielding spin)");
            }
            knob_lines.push(line);
        }
    }
    if !knob_lines.is_empty() {
        let _ = writeln!(s, "- knobs granted (last run):");
        for l in knob_lines {
            let _ = writeln!(s, "{l}");
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_convert_ns_to_us() {
        let mut h = new_histogram();
        for v in 1..=1000u64 {
            h.record(v * 1000).unwrap();
        }
        let p = percentiles_us(&h);
        assert_eq!(p.count, 1000);
        // 3 significant digits: within 0.1 %.
        let close = |a: f64, b: f64| (a - b).abs() <= b * 1e-3 + 1e-9;
        assert!(close(p.p50, 500.0), "{p:?}");
        assert!(close(p.p90, 900.0), "{p:?}");
        assert!(close(p.p99, 990.0), "{p:?}");
        assert!(close(p.p999, 999.0), "{p:?}");
        assert!(close(p.max, 1000.0), "{p:?}");
    }

    #[test]
    fn empty_histogram_gives_zeros() {
        assert_eq!(percentiles_us(&new_histogram()), Percentiles::default());
    }

    #[test]
    fn saturating_record_keeps_huge_values() {
        let mut h = new_histogram();
        h.saturating_record(u64::MAX);
        assert_eq!(h.len(), 1);
        assert!(percentiles_us(&h).max >= HIST_MAX_NS as f64 / 1000.0 * 0.999);
    }

    #[test]
    fn messages_round_trip_through_bytes_and_state() {
        let m = Msg {
            seq: 42,
            t_sent_ns: 123_456_789,
            t_echo_ns: 123_457_000,
            rt_bits: 0x1f1f,
        };
        let mut b = [0u8; PAYLOAD_BYTES];
        m.write_bytes(&mut b);
        assert_eq!(Msg::from_bytes(&b), m);
        let mut s = blank_state();
        m.write_state(&mut s);
        assert_eq!(Msg::from_state(&s), m);
    }

    #[test]
    fn echo_args_round_trip() {
        let a = EchoArgs {
            transport: Transport::Iceoryx2Event,
            core: Some(1),
            fifo: Some(80),
            pm_qos: true,
            yield_spin: false,
            name: Some("pumabench/ipc/1-2-3".into()),
            fds: None,
            parent_pid: Some(77),
            idle_timeout_ms: 1234,
        };
        let args = a.to_args();
        assert_eq!(args[0], ECHO_ARG);
        assert_eq!(EchoArgs::parse(&args[1..]).unwrap(), a);
        let b = EchoArgs {
            transport: Transport::Pipe,
            core: None,
            fifo: None,
            pm_qos: false,
            yield_spin: true,
            name: None,
            fds: Some((5, 8)),
            parent_pid: None,
            idle_timeout_ms: 10,
        };
        assert_eq!(EchoArgs::parse(&b.to_args()[1..]).unwrap(), b);
    }

    #[test]
    fn echo_args_reject_garbage() {
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        assert!(EchoArgs::parse(&s(&["--transport", "carrier-pigeon"])).is_err());
        assert!(EchoArgs::parse(&s(&["--transport", "pipe"])).is_err()); // no --fds
        assert!(EchoArgs::parse(&s(&["--transport", "iceoryx2-event"])).is_err()); // no --name
        assert!(EchoArgs::parse(&s(&["--transport", "pipe", "--fds", "3"])).is_err());
        assert!(EchoArgs::parse(&s(&["--transport"])).is_err());
        assert!(maybe_run_echo(&s(&["puma-bench", "ipc"])).is_none());
    }

    #[test]
    fn names_serialize_kebab_case() {
        for t in Transport::ALL {
            assert_eq!(Transport::from_name(&t.to_string()), Some(t));
        }
        assert_eq!(Placement::SameCore.to_string(), "same-core");
        assert_eq!(Placement::CrossCore.cores(), (0, 1));
    }

    #[test]
    fn table_lists_every_entry_twice() {
        let e = IpcEntry {
            transport: Transport::UnixSocket,
            placement: Placement::CrossCore,
            one_way_us: Percentiles {
                p50: 1.5,
                count: 3,
                ..Percentiles::default()
            },
            round_trip_us: Percentiles::default(),
        };
        let t = table(&[e]);
        assert_eq!(t.matches("unix-socket").count(), 3, "{t}"); // 2 rows + the notes line
        assert!(t.contains("1.50"));
    }
}
