//! Two-process IPC latency: iceoryx2 (busy-poll, event wake-up with either trigger, and the
//! stack's time-triggered timed-poll) against a Unix stream socket and a pair of pipes, all with
//! the payload size of the state sample (`size_of::<State>()`, named in the table; iceoryx2
//! carries [`State`] itself, sockets and pipes raw bytes), measured in the same run so the
//! baselines share the machine's state.
//!
//! # Protocol
//! The benchmark process (the *initiator*) re-executes itself as the *echo* process
//! ([`ECHO_ARG`], dispatched by [`maybe_run_echo`]). Per message `i` the initiator stamps
//! `t0 = CLOCK_MONOTONIC` into the payload and sends it; the echo stamps `t1` on receipt, writes
//! it into the payload and sends it back at once; the initiator stamps `t2` on receipt.
//! One way = `t1 - t0` (both processes read the same CLOCK_MONOTONIC), round trip = `t2 - t0`.
//! Both go into hdrhistograms (ns) and are reported in microseconds; the first `warmup`
//! messages are discarded. Back to back, the next message goes out as soon as the reply is in;
//! at the loop's cadence ([`IpcOptions::period_us`]) the initiator first sleeps (absolute time)
//! to `t0 + period`, so both receivers have gone idle when the next message comes.
//!
//! # Transports
//! - `iceoryx2-busy-poll`: publish-subscribe; the receivers spin on `Subscriber::receive`.
//! - `iceoryx2-event`: publish-subscribe plus an event service per direction (iceoryx2's
//!   default trigger, a Unix datagram socket): `Listener::blocking_wait`, then drain.
//! - `iceoryx2-event-semaphore`: the same, every service of the entry of the project's
//!   [`IpcSemaphore`] service type, whose events wake through a POSIX semaphore in shared memory
//!   (`SemaphoreShmCountingBitSet`) instead of the socket. Its resources carry a prefix of their
//!   own ([`SEM_PREFIX`]), so the two service types never meet (nor clean up each other's dead
//!   nodes).
//! - `iceoryx2-timed-poll`: the stack's `timed-poll` hand-off (`puma_runtime::node`), on the
//!   default (socket) trigger. A receiver that knows when its next message is due sleeps
//!   (`sleep_until_ns`) to `due - lead`, polls `Subscriber::has_samples` for at most `window`,
//!   then falls back to the event wait; lead and window are the stack's defaults
//!   (`realtime.poll_lead_us` / `poll_window_us`, 50 / 150 µs). The echo learns the due time
//!   from the messages: at the cadence the next message is due one period (passed on its command
//!   line) after the last one's send stamp, which is the instant the initiator sleeps to; before
//!   the first stamped message it only waits for the event. The reply is due at once, so the
//!   initiator polls its window right after sending. Back to back every message is due at once:
//!   the hand-off degenerates to a busy-poll of at most `window`, then the event wait (measured
//!   anyway; at the cadence is where it means something). As in the stack, a receiver drops
//!   stale notifications (`try_wait`) only before it sleeps.
//! - `unix-socket`, `pipe`: blocking reads and writes of whole messages.
//!
//! # Placements
//! `same-core`: both processes on core 1. `cross-core`: the initiator on core 0, the echo on
//! core 1. If a core is missing (or outside the affinity mask) both processes run unpinned and
//! the table says so.
//!
//! # Real-time knobs and spinning
//! With [`IpcOptions::rt`] both processes run SCHED_FIFO 80 and hold `/dev/cpu_dma_latency` at 0
//! (PM QoS), except where a receiver spins without bound: a SCHED_FIFO spinner starves every
//! other task of its core (up to RT throttling), so `iceoryx2-busy-poll`, and
//! `iceoryx2-timed-poll` back to back (its window is then the whole wait), stay SCHED_OTHER
//! (pinning and PM QoS still apply). `iceoryx2-timed-poll` at the cadence runs SCHED_FIFO as the
//! stack does: each spin is bounded by the window, at most 150 µs of a period. Every spin is
//! bounded: the echo gives up after an idle timeout and the initiator after a stall timeout
//! (or when the echo dies). Same-core polling (busy-poll, timed-poll) calls `sched_yield` on
//! every empty poll: two pollers on one core can only make progress by yielding (at SCHED_FIFO
//! the yield hands the core to the other process of the same priority), so that figure
//! measures a context switch, not a cache-line hand-off. The initiator's thread gets its
//! scheduling policy, affinity and PM QoS back after each entry.
//!
//! # Isolation and cleanup
//! iceoryx2 resources come from the runtime's [`Topology`] with the prefix `pumabench_` (never
//! the project's `puma_`; `pumabenchsem_` for the semaphore service type), the namespace
//! `pumabench/ipc` and a fresh run id per entry (pid and time). Ports, services and nodes are
//! dropped at the end of each entry; dead nodes of killed earlier benchmark runs are cleaned up
//! at start by a dead-node scan of each prefix, typed on its service type. Socket and pipe ends
//! are inherited across `exec` (close-on-exec cleared in the child only) and their numbers
//! passed on the command line ([`EchoArgs`], parsed by clap). The echo gets
//! `PR_SET_PDEATHSIG = SIGKILL`; the runtime's [`Watchdog`], in the initiator, aborts the entry
//! when the echo exits early, kills it if the run stalls, and wakes the initiator.

use clap::Parser;
use iceoryx2::config::Config;
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use puma_messages::State;
use puma_record::stats::LatencyHistogram;
use puma_runtime::child::{parent_pid, Expiry, Watchdog};
use puma_runtime::clock::{monotonic_ns, sleep_until_ns};
use puma_runtime::rt::{self, PmQosGuard, RtGranted, RtRequest};
use puma_runtime::semaphore_service::IpcSemaphore;
use puma_runtime::topology::{
    config_with_prefix, quiet_iceoryx_logs, retry, scan_dead_nodes_with, Access, EventSpec, Ipc,
    PubSubSpec, Topology, TopologyError,
};
use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::os::unix::net::UnixStream;
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The hidden argument that marks the echo process (index 1 of its argument list).
pub const ECHO_ARG: &str = "__ipc-echo";

/// Bytes per message: the size of the state sample.
const PAYLOAD_BYTES: usize = core::mem::size_of::<State>();
// The raw-byte layout of [`Msg`] needs 28 bytes.
const _: () = assert!(PAYLOAD_BYTES >= 28);
/// iceoryx2 file-name prefix of the benchmark (distinct from the project's `puma_`).
const PREFIX: &[u8] = b"pumabench_";
/// iceoryx2 file-name prefix of the benchmark's [`IpcSemaphore`] services.
const SEM_PREFIX: &[u8] = b"pumabenchsem_";
/// Service namespace: `pumabench/ipc/<entry id>/<service>`.
const NAMESPACE: &str = "pumabench/ipc";
/// The services of an entry.
const PING: &str = "ping";
const PONG: &str = "pong";
const PING_WAKE: &str = "ping-wake";
const PONG_WAKE: &str = "pong-wake";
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
/// `ping` and `pong`: one publisher and one subscriber each; nodes: initiator, echo, watchdog.
const PUBSUB: PubSubSpec = PubSubSpec {
    max_publishers: 1,
    max_subscribers: 1,
    max_nodes: 3,
    history_size: 0,
    subscriber_max_buffer_size: SUB_BUFFER,
    subscriber_max_borrowed_samples: 2,
    safe_overflow: true,
};
/// `ping-wake` and `pong-wake`: iceoryx2's default event ids (not the roles' [`EventSpec::WAKE`]).
const EVENTS: EventSpec = EventSpec {
    max_notifiers: 2,
    max_listeners: 1,
    max_nodes: 3,
    event_id_max_value: None,
};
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
enum Wait {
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

    fn name(self) -> &'static str {
        match self {
            Transport::Iceoryx2BusyPoll => "iceoryx2-busy-poll",
            Transport::Iceoryx2Event => "iceoryx2-event",
            Transport::Iceoryx2EventSemaphore => "iceoryx2-event-semaphore",
            Transport::Iceoryx2TimedPoll => "iceoryx2-timed-poll",
            Transport::UnixSocket => "unix-socket",
            Transport::Pipe => "pipe",
        }
    }

    fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == s)
    }

    /// clap's value parser.
    fn parse(s: &str) -> Result<Self, String> {
        Self::from_name(s).ok_or_else(|| {
            let names: Vec<_> = Self::ALL.iter().map(|t| t.name()).collect();
            format!("unknown transport {s:?} (one of {})", names.join(", "))
        })
    }

    /// How the receivers wait (`None`: not iceoryx2).
    fn wait(self) -> Option<Wait> {
        match self {
            Transport::Iceoryx2BusyPoll => Some(Wait::Spin),
            Transport::Iceoryx2Event | Transport::Iceoryx2EventSemaphore => Some(Wait::Event),
            Transport::Iceoryx2TimedPoll => Some(Wait::TimedPoll),
            Transport::UnixSocket | Transport::Pipe => None,
        }
    }

    fn is_iceoryx2(self) -> bool {
        self.wait().is_some()
    }

    /// The receivers poll (busy-poll, timed-poll): same-core they yield on every empty poll.
    fn polls(self) -> bool {
        matches!(self.wait(), Some(Wait::Spin | Wait::TimedPoll))
    }

    /// The receivers spin for as long as they wait, so they stay SCHED_OTHER even with `rt`:
    /// busy-poll, and timed-poll back to back (`period_us` `None`), where every message is due
    /// at once and the poll window covers the whole wait.
    fn spins_unbounded(self, period_us: Option<u64>) -> bool {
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
pub use puma_record::stats::Percentiles;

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
    /// One round trip per this many µs, the receivers idle in between (the loop's cadence);
    /// `None`: back to back.
    pub period_us: Option<u64>,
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
    /// One round trip per this many µs (an absolute-time sleep between them, so the receiver
    /// has gone idle when the next message comes, as in the loop); `None`: back to back.
    pub period_us: Option<u64>,
}

/// Why a measurement failed.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// The options cannot be run.
    #[error("invalid IPC benchmark options: {0}")]
    Options(String),
    /// iceoryx2 refused an operation (or a name).
    #[error(transparent)]
    Topology(#[from] TopologyError),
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

// Both build their message only on error: they sit on the measured paths.
fn ice<E: core::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> IpcError {
    move |e| TopologyError::iceoryx(what)(e).into()
}

fn io_err(what: &'static str) -> impl FnOnce(std::io::Error) -> IpcError {
    move |source| IpcError::Io {
        what: what.into(),
        source,
    }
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
    /// Whether the polling receivers yielded on every empty poll (busy-poll and timed-poll,
    /// same core).
    pub yielding: bool,
    /// The entry's cadence ([`IpcEntry::period_us`]): timed-poll's knobs depend on it.
    pub period_us: Option<u64>,
    /// The initiator's knobs; `None` where nothing was asked.
    pub initiator: RtGranted,
    /// The echo's knobs, as it reported them in its replies.
    pub echo: RtGranted,
}

impl RtReport {
    fn same_entry(&self, transport: Transport, placement: Placement, period: Option<u64>) -> bool {
        self.transport == transport && self.placement == placement && self.period_us == period
    }
}

static LAST_REPORTS: Mutex<Vec<RtReport>> = Mutex::new(Vec::new());

/// The real-time knobs granted in the latest entry of each transport x placement x cadence that
/// [`run`] measured in this process, in the order first measured (empty before the first; a
/// back-to-back [`run`] followed by one at the cadence yields the reports of both).
pub fn last_rt_granted() -> Vec<RtReport> {
    LAST_REPORTS.lock().map(|v| v.clone()).unwrap_or_default()
}

/// Record `r`, replacing an earlier report of the same entry.
fn record_report(r: RtReport) {
    if let Ok(mut all) = LAST_REPORTS.lock() {
        match all
            .iter_mut()
            .find(|o| o.same_entry(r.transport, r.placement, r.period_us))
        {
            Some(o) => *o = r,
            None => all.push(r),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Messages

/// The part of a message the protocol uses; the rest of the payload is padding.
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
// The echo's command line

/// Everything the echo process needs: `puma-bench __ipc-echo --transport ... [--core N] ...`
/// ([`ECHO_ARG`] in the place of the program name), built by [`EchoArgs::to_args`].
#[derive(Debug, Clone, PartialEq, Eq, Parser)]
#[command(name = ECHO_ARG, about = "(internal) The echo process of `puma-bench ipc`")]
struct EchoArgs {
    /// The transport to echo.
    #[arg(long, value_parser = Transport::parse)]
    transport: Transport,
    /// Pin to this core.
    #[arg(long)]
    core: Option<usize>,
    /// SCHED_FIFO priority.
    #[arg(long)]
    fifo: Option<i32>,
    /// Hold /dev/cpu_dma_latency at 0.
    #[arg(long)]
    pm_qos: bool,
    /// sched_yield on every empty poll (busy-poll).
    #[arg(long = "yield")]
    yield_spin: bool,
    /// The entry's id, which names its iceoryx2 services (iceoryx2 transports).
    #[arg(long)]
    run_id: Option<String>,
    /// Inherited descriptors `R,W` (socket: the same one twice; socket and pipe).
    #[arg(long, value_parser = parse_fds)]
    fds: Option<(RawFd, RawFd)>,
    /// Exit at once if this is no longer the parent.
    #[arg(long)]
    parent_pid: Option<u32>,
    /// A spinning echo gives up after this long without a message, ms.
    #[arg(long, default_value_t = ECHO_IDLE_TIMEOUT.as_millis() as u64)]
    idle_timeout_ms: u64,
    /// The initiator's period, µs (none: back to back); timed-poll's due times.
    #[arg(long)]
    period_us: Option<u64>,
    /// timed-poll: start polling this long before a message is due, µs.
    #[arg(long, default_value_t = poll_defaults().0)]
    poll_lead_us: u64,
    /// timed-poll: poll at most this long, then the event wait, µs.
    #[arg(long, default_value_t = poll_defaults().1)]
    poll_window_us: u64,
}

/// The stack's timed-poll lead and window, µs (`realtime.poll_lead_us`, `poll_window_us`).
fn poll_defaults() -> (u64, u64) {
    let r = puma_scenario::RealtimeSpec::default();
    (r.poll_lead_us, r.poll_window_us)
}

fn parse_fds(v: &str) -> Result<(RawFd, RawFd), String> {
    let bad = || format!("expected R,W, got {v:?}");
    let (r, w) = v.split_once(',').ok_or_else(bad)?;
    Ok((r.parse().map_err(|_| bad())?, w.parse().map_err(|_| bad())?))
}

impl EchoArgs {
    /// The echo's arguments, [`ECHO_ARG`] first.
    fn to_args(&self) -> Vec<String> {
        let mut a = vec![
            ECHO_ARG.to_string(),
            "--transport".into(),
            self.transport.name().into(),
            "--idle-timeout-ms".into(),
            self.idle_timeout_ms.to_string(),
            "--poll-lead-us".into(),
            self.poll_lead_us.to_string(),
            "--poll-window-us".into(),
            self.poll_window_us.to_string(),
        ];
        for (flag, v) in [
            ("--core", self.core.map(|c| c.to_string())),
            ("--fifo", self.fifo.map(|p| p.to_string())),
            ("--run-id", self.run_id.clone()),
            ("--fds", self.fds.map(|(r, w)| format!("{r},{w}"))),
            ("--parent-pid", self.parent_pid.map(|p| p.to_string())),
            ("--period-us", self.period_us.map(|p| p.to_string())),
        ] {
            if let Some(v) = v {
                a.extend([flag.to_string(), v]);
            }
        }
        for (on, flag) in [(self.pm_qos, "--pm-qos"), (self.yield_spin, "--yield")] {
            if on {
                a.push(flag.to_string());
            }
        }
        a
    }

    /// Parse `argv` ([`ECHO_ARG`] first) and check that the transport has what it needs.
    fn from_argv(argv: &[String]) -> Result<Self, IpcError> {
        let a = EchoArgs::try_parse_from(argv).map_err(|e| IpcError::Args(e.to_string()))?;
        if a.transport.is_iceoryx2() && a.run_id.is_none() {
            return Err(IpcError::Args("--run-id missing".into()));
        }
        if !a.transport.is_iceoryx2() && a.fds.is_none() {
            return Err(IpcError::Args("--fds missing".into()));
        }
        Ok(a)
    }
}

// ---------------------------------------------------------------------------------------------
// iceoryx2 plumbing: the runtime's topology with the benchmark's prefix and namespace

/// A publish-subscribe service of [`State`] of service type `S`.
type PubSubOf<S> = publish_subscribe::PortFactory<S, State, ()>;
/// An event service of service type `S`.
type EventOf<S> = event::PortFactory<S>;
/// `ping-wake` and `pong-wake`.
type EventPair<S> = (EventOf<S>, EventOf<S>);

/// An iceoryx2 service type the benchmark measures, with the file-name prefix of its resources
/// and how its nodes and services are made: [`Ipc`] (the project's, events on a Unix datagram
/// socket) through the runtime's [`Topology`], as the stack's own services;
/// [`IpcSemaphore`] (events on a POSIX semaphore) with the same properties by the same builder
/// calls, typed on it (the runtime's topology is typed on [`Ipc`]).
trait BenchService: iceoryx2::service::Service + 'static {
    /// The file-name prefix of every resource of this service type.
    const PREFIX: &'static [u8];

    /// Node `"<who>/<run id>"`.
    fn node(topo: &Topology, who: &str) -> Result<Node<Self>, TopologyError>;

    /// `create` in the initiator, `open` in the echo and the watchdog.
    fn pubsub(
        topo: &Topology,
        node: &Node<Self>,
        name: &str,
        access: Access,
    ) -> Result<PubSubOf<Self>, TopologyError>;

    /// An event service with [`EVENTS`].
    fn event(
        topo: &Topology,
        node: &Node<Self>,
        name: &str,
        access: Access,
    ) -> Result<EventOf<Self>, TopologyError>;

    /// iceoryx2's dead-node scan over the prefix of `cfg`, removing the stale resources.
    fn scan_dead_nodes(cfg: &Config);
}

impl BenchService for Ipc {
    const PREFIX: &'static [u8] = PREFIX;

    fn node(topo: &Topology, who: &str) -> Result<Node<Self>, TopologyError> {
        topo.named_node(who)
    }

    fn pubsub(
        topo: &Topology,
        node: &Node<Self>,
        name: &str,
        access: Access,
    ) -> Result<PubSubOf<Self>, TopologyError> {
        topo.pubsub_service(node, name, &PUBSUB, access)
    }

    fn event(
        topo: &Topology,
        node: &Node<Self>,
        name: &str,
        access: Access,
    ) -> Result<EventOf<Self>, TopologyError> {
        topo.event_service(node, name, &EVENTS, access)
    }

    fn scan_dead_nodes(cfg: &Config) {
        scan_dead_nodes_with(cfg);
    }
}

impl BenchService for IpcSemaphore {
    const PREFIX: &'static [u8] = SEM_PREFIX;

    fn node(topo: &Topology, who: &str) -> Result<Node<Self>, TopologyError> {
        topo.named_node_of(who)
    }

    fn pubsub(
        topo: &Topology,
        node: &Node<Self>,
        name: &str,
        access: Access,
    ) -> Result<PubSubOf<Self>, TopologyError> {
        topo.pubsub_service(node, name, &PUBSUB, access)
    }

    fn event(
        topo: &Topology,
        node: &Node<Self>,
        name: &str,
        access: Access,
    ) -> Result<EventOf<Self>, TopologyError> {
        topo.event_service(node, name, &EVENTS, access)
    }

    fn scan_dead_nodes(cfg: &Config) {
        puma_runtime::topology::scan_dead_nodes_of::<IpcSemaphore>(cfg);
    }
}

/// The services of entry `id` of service type `S`:
/// `pumabench/ipc/<id>/{ping,pong,ping-wake,pong-wake}` under `S`'s prefix.
fn topology<S: BenchService>(id: &str) -> Result<Topology, IpcError> {
    Ok(Topology::builder()
        .prefix(S::PREFIX)
        .namespace(NAMESPACE)
        .run_id(id)
        .create()?)
}

fn publisher<S: iceoryx2::service::Service>(
    service: &PubSubOf<S>,
) -> Result<Publisher<S, State, ()>, TopologyError> {
    service
        .publisher_builder()
        .create()
        .map_err(TopologyError::iceoryx("creating a publisher"))
}

fn subscriber<S: iceoryx2::service::Service>(
    service: &PubSubOf<S>,
) -> Result<Subscriber<S, State, ()>, TopologyError> {
    service
        .subscriber_builder()
        .buffer_size(SUB_BUFFER)
        .create()
        .map_err(TopologyError::iceoryx("creating a subscriber"))
}

fn notifier<S: iceoryx2::service::Service>(
    service: &EventOf<S>,
) -> Result<Notifier<S>, TopologyError> {
    service
        .notifier_builder()
        .create()
        .map_err(TopologyError::iceoryx("creating a notifier"))
}

fn listener<S: iceoryx2::service::Service>(
    service: &EventOf<S>,
) -> Result<Listener<S>, TopologyError> {
    service
        .listener_builder()
        .create()
        .map_err(TopologyError::iceoryx("creating a listener"))
}

// ---------------------------------------------------------------------------------------------
// The echo process and its watchdog

/// Set by the watchdog: the initiator stops waiting.
#[derive(Default)]
struct Control {
    abort: AtomicBool,
    /// Why the watchdog aborted.
    reason: Mutex<Option<String>>,
}

/// The watchdog's reason when the echo exited by itself (its status follows once reaped).
const EXITED_EARLY: &str = "exited early";

impl Control {
    fn set_abort(&self, reason: String) {
        if let Ok(mut r) = self.reason.lock() {
            *r = Some(reason);
        }
        self.abort.store(true, Ordering::SeqCst);
    }

    fn reason(&self) -> Option<String> {
        self.abort.load(Ordering::Relaxed).then(|| {
            self.reason
                .lock()
                .ok()
                .and_then(|r| r.clone())
                .unwrap_or_else(|| "aborted".into())
        })
    }

    fn aborted(&self) -> Option<IpcError> {
        self.reason().map(IpcError::Echo)
    }
}

/// The watchdog's way to wake an initiator blocked in `Listener::blocking_wait`: the `pong-wake`
/// service, opened by a node of its own before the entry starts; the notifier is made in the
/// watchdog's thread when it fires (an `ipc::Service` port stays in its thread).
struct Waker<S: BenchService> {
    // Drops before its node.
    service: EventOf<S>,
    _node: Node<S>,
}

impl<S: BenchService> Waker<S> {
    fn open(topo: &Topology) -> Result<Self, IpcError> {
        let node = S::node(topo, "pumabench-ipc-watchdog")?;
        let service = S::event(topo, &node, PONG_WAKE, Access::Open)?;
        Ok(Waker {
            service,
            _node: node,
        })
    }

    fn wake(&self) {
        if let Ok(n) = notifier(&self.service) {
            let _ = n.notify();
        }
    }
}

/// What the watchdog calls to wake the initiator ([`Waker::wake`]).
type WakeFn = Box<dyn Fn() + Send>;

/// How the echo ended.
struct EchoExit {
    status: Option<ExitStatus>,
    /// [`Echo::finish`] killed it (the status is then its doing).
    killed: bool,
}

/// The echo process of one entry, watched by the runtime's [`Watchdog`] (fed with each round
/// trip): the watchdog aborts the entry when the echo exits early, and kills it when no round
/// trip completed for [`STALL_TIMEOUT`]; then it wakes the initiator (event transport; a
/// socket or pipe read sees EOF). Dropping it kills and reaps the echo.
struct Echo {
    child: Child,
    watchdog: Option<Watchdog>,
}

impl Echo {
    fn start(
        args: &EchoArgs,
        inherit: &[RawFd],
        ctl: &Arc<Control>,
        waker: Option<WakeFn>,
    ) -> Result<Self, IpcError> {
        let mut echo = Echo {
            child: spawn_echo(args, inherit)?,
            watchdog: None,
        };
        let pid = echo.child.id();
        let ctl = ctl.clone();
        echo.watchdog = Some(
            Watchdog::builder("puma-bench ipc")
                .child(pid)
                .timeout(STALL_TIMEOUT)
                .armed()
                // Never compete with the measured threads at their priority.
                .normal_scheduling()
                .on_expiry(move |e| {
                    let reason = match e {
                        Expiry::Idle { .. } => {
                            // Kill first: a blocked socket/pipe read then sees EOF.
                            // SAFETY: a plain kill(2); the pid is still our unreaped child (the
                            // watchdog is stopped before the echo is reaped).
                            unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
                            format!(
                                "no round trip completed for {} s; killed it",
                                STALL_TIMEOUT.as_secs()
                            )
                        }
                        _ => EXITED_EARLY.to_string(),
                    };
                    ctl.set_abort(reason);
                    if let Some(w) = &waker {
                        w();
                    }
                })
                .spawn()
                .map_err(io_err("spawning the watchdog thread"))?,
        );
        Ok(echo)
    }

    /// A round trip completed.
    #[inline]
    fn feed(&self, now_ns: u64) {
        if let Some(w) = &self.watchdog {
            w.feed(now_ns);
        }
    }

    /// Stop watching (the echo's exit is expected from now on).
    fn stop_watching(&mut self) {
        if let Some(w) = self.watchdog.take() {
            w.stop();
        }
    }

    /// Stop watching, then wait for the echo to exit: at most [`EXIT_TIMEOUT`], or with
    /// `kill_now` not at all, before killing it.
    fn finish(&mut self, kill_now: bool) -> EchoExit {
        self.stop_watching();
        let deadline = Instant::now()
            + if kill_now {
                Duration::ZERO
            } else {
                EXIT_TIMEOUT
            };
        loop {
            match self.child.try_wait() {
                Ok(Some(status)) => {
                    return EchoExit {
                        status: Some(status),
                        killed: false,
                    }
                }
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(1));
                }
                _ => {
                    let _ = self.child.kill();
                    return EchoExit {
                        status: self.child.wait().ok(),
                        killed: true,
                    };
                }
            }
        }
    }
}

impl Drop for Echo {
    fn drop(&mut self) {
        // A no-op once reaped (the child keeps its status).
        self.finish(true);
    }
}

/// The error of an entry that failed with `e`, told with what the watchdog saw and how the echo
/// ended.
fn failure(e: IpcError, ctl: &Control, exit: &EchoExit) -> IpcError {
    let status = exit.status.filter(|_| !exit.killed);
    let reason = ctl.reason().map(|r| match status {
        Some(s) if r == EXITED_EARLY => format!("{r} ({s})"),
        _ => r,
    });
    match (reason, status) {
        (Some(r), _) if matches!(e, IpcError::Echo(_)) => IpcError::Echo(r),
        (Some(r), _) => IpcError::Echo(format!("{r}; then: {e}")),
        (None, Some(s)) if !s.success() => IpcError::Echo(format!("exited ({s}); then: {e}")),
        (None, _) => e,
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
struct IoxLink<S: BenchService> {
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
    fn create(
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
            (Some((_, listener)), Wait::TimedPoll) => {
                // The reply is due at once: poll for at most the window (no sleep, so no
                // stale notification is dropped either, as in the stack), then the event wait.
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
            _ => {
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
    }

    fn stop(&mut self) -> Result<(), IpcError> {
        self.send(&Msg {
            seq: STOP_SEQ,
            ..Msg::default()
        })
    }
}

/// Socket or pipes: blocking reads and writes of whole messages of `PAYLOAD_BYTES`.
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
    transport: Transport,
    placement: Placement,
    opts: &IpcOptions,
) -> Result<(IpcEntry, RtReport), IpcError> {
    let id = Topology::fresh_run_id();
    let (init_core, echo_core) = placement.cores();
    let available = core_affinity::get_core_ids().unwrap_or_default();
    let pinned = [init_core, echo_core]
        .iter()
        .all(|c| available.iter().any(|a| a.id == *c));
    let yield_spin = transport.polls() && (placement == Placement::SameCore || !pinned);
    let fifo = (opts.rt && !transport.spins_unbounded(opts.period_us)).then_some(FIFO_PRIORITY);
    let (poll_lead_us, poll_window_us) = poll_defaults();
    let mut echo_args = EchoArgs {
        transport,
        core: pinned.then_some(echo_core),
        fifo,
        pm_qos: opts.rt,
        yield_spin,
        run_id: None,
        fds: None,
        parent_pid: Some(std::process::id()),
        idle_timeout_ms: ECHO_IDLE_TIMEOUT.as_millis() as u64,
        period_us: opts.period_us,
        poll_lead_us,
        poll_window_us,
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
        Transport::Iceoryx2BusyPoll | Transport::Iceoryx2Event | Transport::Iceoryx2TimedPoll => {
            drive_iceoryx2::<Ipc>(&id, yield_spin, &mut echo_args, &ctl, opts, &initiator_req)?
        }
        Transport::Iceoryx2EventSemaphore => drive_iceoryx2::<IpcSemaphore>(
            &id,
            yield_spin,
            &mut echo_args,
            &ctl,
            opts,
            &initiator_req,
        )?,
        Transport::UnixSocket => {
            let (ours, theirs) = UnixStream::pair().map_err(io_err("socketpair"))?;
            let fd = theirs.as_raw_fd();
            echo_args.fds = Some((fd, fd));
            let echo = Echo::start(&echo_args, &[fd], &ctl, None)?;
            drop(theirs);
            let w = ours.try_clone().map_err(io_err("dup"))?;
            let link = StreamLink {
                r: File::from(OwnedFd::from(ours)),
                w: Some(File::from(OwnedFd::from(w))),
                buf: [0; PAYLOAD_BYTES],
            };
            drive(link, echo, &ctl, opts, &initiator_req)?
        }
        Transport::Pipe => {
            let (ping_r, ping_w) = new_pipe()?;
            let (pong_r, pong_w) = new_pipe()?;
            let fds = (ping_r.as_raw_fd(), pong_w.as_raw_fd());
            echo_args.fds = Some(fds);
            let echo = Echo::start(&echo_args, &[fds.0, fds.1], &ctl, None)?;
            drop((ping_r, pong_w));
            let link = StreamLink {
                r: File::from(pong_r),
                w: Some(File::from(ping_w)),
                buf: [0; PAYLOAD_BYTES],
            };
            drive(link, echo, &ctl, opts, &initiator_req)?
        }
    };
    Ok((
        IpcEntry {
            transport,
            placement,
            one_way_us: one_way.percentiles(),
            round_trip_us: round_trip.percentiles(),
            period_us: opts.period_us,
        },
        RtReport {
            transport,
            placement,
            pinned,
            yielding: yield_spin,
            period_us: opts.period_us,
            initiator,
            echo: RtGranted::from_bits(echo_bits),
        },
    ))
}

/// An iceoryx2 entry on service type `S`: the initiator's ports, the echo (with its watchdog's
/// waker for the event and timed-poll transports), then [`drive`].
fn drive_iceoryx2<S: BenchService>(
    id: &str,
    yield_spin: bool,
    echo_args: &mut EchoArgs,
    ctl: &Arc<Control>,
    opts: &IpcOptions,
    req: &RtRequest,
) -> Result<(RtGranted, u32, LatencyHistogram, LatencyHistogram), IpcError> {
    let wait = echo_args
        .transport
        .wait()
        .ok_or_else(|| IpcError::Options("not an iceoryx2 transport".into()))?;
    let topo = topology::<S>(id)?;
    let window_ns = echo_args.poll_window_us * 1_000;
    let link = IoxLink::<S>::create(&topo, wait, yield_spin, window_ns)?;
    echo_args.run_id = Some(id.to_string());
    let waker: Option<WakeFn> = if wait != Wait::Spin {
        let w = Waker::<S>::open(&topo)?;
        Some(Box::new(move || w.wake()))
    } else {
        None
    };
    let echo = Echo::start(echo_args, &[], ctl, waker)?;
    drive(link, echo, ctl, opts, req)
}

/// The initiator's part of one entry once the echo runs: its RT knobs (the echo and the
/// watchdog exist already, so they do not inherit them), the measurement, the stop, the echo's
/// exit. Returns the initiator's knobs, the echo's RT bits and the histograms.
fn drive<L: Link>(
    mut link: L,
    mut echo: Echo,
    ctl: &Control,
    opts: &IpcOptions,
    req: &RtRequest,
) -> Result<(RtGranted, u32, LatencyHistogram, LatencyHistogram), IpcError> {
    let saved = ThreadSched::save();
    let (initiator, pm_qos, _warnings) = rt::apply(req, "ipc initiator");
    let scope = RtScope {
        saved,
        _pm_qos: pm_qos,
    };
    let result = measure(&mut link, opts, ctl, &echo);
    drop(scope);
    let (echo_bits, one_way, round_trip) = match result {
        Ok(v) => v,
        Err(e) => {
            let exit = echo.finish(true);
            drop(link);
            return Err(failure(e, ctl, &exit));
        }
    };
    echo.stop_watching();
    if let Some(reason) = ctl.reason() {
        return Err(IpcError::Echo(reason));
    }
    let stopped = link.stop();
    let exit = echo.finish(false);
    drop(link);
    stopped?;
    match exit.status {
        _ if exit.killed => Err(IpcError::Echo(format!(
            "did not exit within {} s of the stop message; killed it",
            EXIT_TIMEOUT.as_secs()
        ))),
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
    echo: &Echo,
) -> Result<(u32, LatencyHistogram, LatencyHistogram), IpcError> {
    let hello = link.hello(ctl)?;
    let mut one_way = LatencyHistogram::new();
    let mut round_trip = LatencyHistogram::new();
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
            one_way.record_ns(reply.t_echo_ns.saturating_sub(t0));
            round_trip.record_ns(t2.saturating_sub(t0));
        }
        echo.feed(t2);
        if let Some(p) = opts.period_us {
            puma_runtime::clock::sleep_until_ns(t0 + p * 1_000);
        }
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
    quiet_iceoryx_logs();
    Ipc::scan_dead_nodes(&config_with_prefix(Ipc::PREFIX)?);
    IpcSemaphore::scan_dead_nodes(&config_with_prefix(IpcSemaphore::PREFIX)?);
    let total = opts.transports.len() * opts.placements.len();
    let mut entries = Vec::with_capacity(total);
    for &t in &opts.transports {
        for &p in &opts.placements {
            let (entry, report) = run_one(t, p, opts)?;
            entries.push(entry);
            record_report(report);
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
    let code = match EchoArgs::from_argv(&args[1..]).and_then(|a| run_echo(&a)) {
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
    if a.parent_pid.is_some_and(|p| p != parent_pid()) {
        return Err(IpcError::Echo("the initiator is gone".into()));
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
        Transport::Iceoryx2BusyPoll | Transport::Iceoryx2Event | Transport::Iceoryx2TimedPoll => {
            quiet_iceoryx_logs();
            echo_iceoryx2::<Ipc>(a, &req, idle)
        }
        Transport::Iceoryx2EventSemaphore => {
            quiet_iceoryx_logs();
            echo_iceoryx2::<IpcSemaphore>(a, &req, idle)
        }
        Transport::UnixSocket | Transport::Pipe => {
            let (rfd, wfd) = a.fds.expect("checked by from_argv");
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

fn echo_iceoryx2<S: BenchService>(
    a: &EchoArgs,
    req: &RtRequest,
    idle: Duration,
) -> Result<(), IpcError> {
    let id = a.run_id.as_deref().expect("checked by from_argv");
    let wait = a.transport.wait().expect("an iceoryx2 transport");
    let yield_spin = a.yield_spin;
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
    let bits = granted.to_bits();
    let mut out = State::zeroed(0);
    // Echo every sample.
    let mut echo_all = |after: &dyn Fn()| -> Result<Drained, IpcError> {
        let mut echoed = Drained::Nothing;
        while let Some(s) = rx.receive().map_err(ice("receive"))? {
            let t1 = monotonic_ns();
            let mut m = Msg::from_state(&s);
            drop(s);
            if m.seq == STOP_SEQ {
                return Ok(Drained::Stop);
            }
            m.t_echo_ns = t1;
            m.rt_bits = bits;
            m.write_state(&mut out);
            tx.send_copy(out).map_err(ice("send"))?;
            after();
            echoed = Drained::Echoed {
                last_sent_ns: m.t_sent_ns,
            };
        }
        Ok(echoed)
    };
    if wait == Wait::Spin {
        let idle_ns = idle.as_nanos() as u64;
        let mut last = monotonic_ns();
        let mut spins: u32 = 0;
        loop {
            match echo_all(&|| {})? {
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
    let ping_wake = retry(CONNECT_TIMEOUT, || {
        S::event(&topo, &node, PING_WAKE, Access::Open)
    })?;
    let pong_wake = retry(CONNECT_TIMEOUT, || {
        S::event(&topo, &node, PONG_WAKE, Access::Open)
    })?;
    let listener = listener(&ping_wake)?;
    let notifier = notifier(&pong_wake)?;
    let notify_failed = std::cell::Cell::new(None);
    let has = || rx.has_samples().map_err(ice("has_samples"));
    let lead_ns = a.poll_lead_us * 1_000;
    let window_ns = a.poll_window_us * 1_000;
    let period_ns = a.period_us.map(|p| p * 1_000);
    // timed-poll: the send stamp of the last measured message.
    let mut last_sent = None;
    loop {
        // timed-poll: when the next message is due. At the cadence the initiator sleeps to one
        // period after its last send stamp and sends then; back to back it sends at once.
        // Unknown before the first stamped message: the event wait alone.
        let due = match (wait, period_ns) {
            (Wait::TimedPoll, Some(p)) => last_sent.map(|t: u64| t + p),
            (Wait::TimedPoll, None) => Some(monotonic_ns()),
            _ => None,
        };
        let mut ready = false;
        if let Some(due) = due {
            let start = due.saturating_sub(lead_ns);
            if monotonic_ns() < start && !has()? {
                // As in the stack: the notifications of messages taken by polling are stale;
                // drop them before sleeping, off the path of any message.
                let _ = listener.try_wait(|_| {});
                sleep_until_ns(start);
            }
            let until = monotonic_ns() + window_ns;
            loop {
                if has()? {
                    ready = true;
                    break;
                }
                if monotonic_ns() >= until {
                    break;
                }
                if yield_spin {
                    std::thread::yield_now();
                } else {
                    core::hint::spin_loop();
                }
            }
        }
        while !ready {
            // Blocks without bound: a dead initiator kills us (PDEATHSIG), a stalled one
            // through its watchdog. timed-poll waits until a message is there (a stale
            // notification must not start another poll window), as the stack does.
            listener
                .blocking_wait(|_| {})
                .map_err(ice("listener blocking_wait"))?;
            ready = wait != Wait::TimedPoll || has()?;
        }
        let r = echo_all(&|| {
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

/// "back-to-back" or "1 per N us".
fn cadence_label(period_us: Option<u64>) -> String {
    match period_us {
        None => "back-to-back".to_string(),
        Some(p) => format!("1 per {p} us"),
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
        "{:<24} {:<11} {:<14} {:<10} {:>8} {:>8} {:>8} {:>8} {:>9} {:>8}",
        "transport", "placement", "cadence", "path", "p50", "p90", "p99", "p99.9", "max", "count"
    );
    for e in entries {
        let cadence = cadence_label(e.period_us);
        for (path, p) in [("one-way", &e.one_way_us), ("round-trip", &e.round_trip_us)] {
            let _ = writeln!(
                s,
                "{:<24} {:<11} {:<14} {:<10} {:>8} {:>8} {:>8} {:>8} {:>9} {:>8}",
                e.transport,
                e.placement,
                cadence,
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
        "- cadence: back-to-back sends the next message as soon as the reply is in (the receiver is still awake); \"1 per N us\" sleeps to the next period first, so the receiver has gone idle, as in the loop"
    );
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
        "- iceoryx2-event: Listener::blocking_wait, then drain the subscriber (event service with iceoryx2's defaults, event_id_max_value 255; trigger: a Unix datagram socket); unix-socket / pipe: blocking read of whole messages"
    );
    let _ = writeln!(
        s,
        "- iceoryx2-event-semaphore: iceoryx2-event with every service of the project's IpcSemaphore service type (trigger: a POSIX semaphore in shared memory, iceoryx2_cal SemaphoreShmCountingBitSet)"
    );
    let (lead, window) = poll_defaults();
    let _ = writeln!(
        s,
        "- iceoryx2-timed-poll: the stack's timed-poll (socket trigger): sleep to due - {lead} us, poll has_samples for at most {window} us, then the event wait; the echo's message is due one period after the last send stamp, the reply at once. Back to back every message is due at once, so it is a busy-poll of at most {window} us, then the event, and stays SCHED_OTHER like busy-poll; at the cadence it runs with the rt knobs (each spin is bounded by the window); same-core it yields on every empty poll"
    );
    let reports = last_rt_granted();
    let mut knob_lines = Vec::new();
    for e in entries {
        if let Some(r) = reports
            .iter()
            .find(|r| r.same_entry(e.transport, e.placement, e.period_us))
        {
            let mut line = format!(
                "  {:<24} {:<11} {:<14} initiator: {}; echo: {}",
                r.transport,
                r.placement,
                cadence_label(r.period_us),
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
        let _ = writeln!(s, "- knobs granted (the latest run of each entry):");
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
    fn histograms_are_the_runtime_percentiles() {
        let mut h = LatencyHistogram::new();
        for v in 1..=1000u64 {
            h.record_ns(v * 1000);
        }
        let p: Percentiles = h.percentiles();
        assert_eq!(p.count, 1000);
        assert!((p.p50 - 500.0).abs() <= 0.5, "{p:?}");
        assert_eq!(
            LatencyHistogram::new().percentiles(),
            Percentiles::default()
        );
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
        let mut s = State::zeroed(0);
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
            run_id: Some("1-2-3".into()),
            fds: None,
            parent_pid: Some(77),
            idle_timeout_ms: 1234,
            period_us: Some(1000),
            poll_lead_us: 40,
            poll_window_us: 160,
        };
        let args = a.to_args();
        assert_eq!(args[0], ECHO_ARG);
        assert_eq!(EchoArgs::try_parse_from(&args).unwrap(), a);
        assert_eq!(EchoArgs::from_argv(&args).unwrap(), a);
        let b = EchoArgs {
            transport: Transport::Pipe,
            core: None,
            fifo: None,
            pm_qos: false,
            yield_spin: true,
            run_id: None,
            fds: Some((5, 8)),
            parent_pid: None,
            idle_timeout_ms: 10,
            period_us: None,
            poll_lead_us: 50,
            poll_window_us: 150,
        };
        assert_eq!(EchoArgs::from_argv(&b.to_args()).unwrap(), b);
        // The idle timeout has its default.
        let c = EchoArgs::from_argv(&s(&[
            ECHO_ARG,
            "--transport",
            "unix-socket",
            "--fds",
            "3,3",
        ]))
        .unwrap();
        assert_eq!(c.idle_timeout_ms, ECHO_IDLE_TIMEOUT.as_millis() as u64);
        assert_eq!(c.fds, Some((3, 3)));
        // No period: back to back; lead and window are the stack's defaults.
        assert_eq!(c.period_us, None);
        assert_eq!((c.poll_lead_us, c.poll_window_us), poll_defaults());
        assert_eq!(poll_defaults(), (50, 150));
        // The new transports parse and need a run id like every iceoryx2 transport.
        for t in ["iceoryx2-event-semaphore", "iceoryx2-timed-poll"] {
            let d = EchoArgs::from_argv(&s(&[
                ECHO_ARG,
                "--transport",
                t,
                "--run-id",
                "1-a",
                "--period-us",
                "500",
            ]))
            .unwrap();
            assert_eq!(d.transport.name(), t);
            assert_eq!(d.period_us, Some(500));
            assert!(EchoArgs::from_argv(&s(&[ECHO_ARG, "--transport", t])).is_err());
        }
    }

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn echo_args_reject_garbage() {
        let parse = |v: &[&str]| {
            let mut argv = s(&[ECHO_ARG]);
            argv.extend(s(v));
            EchoArgs::from_argv(&argv)
        };
        assert!(parse(&["--transport", "carrier-pigeon"]).is_err());
        assert!(parse(&["--transport", "pipe"]).is_err()); // no --fds
        assert!(parse(&["--transport", "iceoryx2-event"]).is_err()); // no --run-id
        assert!(parse(&["--transport", "pipe", "--fds", "3"]).is_err());
        assert!(parse(&["--transport"]).is_err());
        assert!(parse(&["--transport", "pipe", "--fds", "3,4", "--core", "x"]).is_err());
        assert!(parse(&["--transport", "pipe", "--fds", "3,4", "--bogus"]).is_err());
        assert!(matches!(parse(&[]), Err(IpcError::Args(_))));
        assert!(maybe_run_echo(&s(&["puma-bench", "ipc"])).is_none());
        assert_eq!(
            maybe_run_echo(&s(&["puma-bench", ECHO_ARG, "--transport", "pipe"])),
            Some(2)
        );
    }

    #[test]
    fn the_bench_topology_has_its_own_prefix() {
        let t = topology::<Ipc>("9-1-ab").unwrap();
        assert_eq!(t.run_id(), "9-1-ab");
        assert_eq!(
            t.config().unwrap().global.prefix,
            config_with_prefix(b"pumabench_").unwrap().global.prefix
        );
        // The semaphore service type lives under a prefix of its own.
        let u = topology::<IpcSemaphore>("9-1-ab").unwrap();
        assert_eq!(
            u.config().unwrap().global.prefix,
            config_with_prefix(b"pumabenchsem_").unwrap().global.prefix
        );
        assert_ne!(
            u.config().unwrap().global.prefix,
            t.config().unwrap().global.prefix
        );
        assert_eq!(
            format!("{}/{PING}", u.service_prefix()),
            "pumabench/ipc/9-1-ab/ping"
        );
    }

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
            period_us: None,
        };
        let t = table(&[e]);
        assert_eq!(t.matches("unix-socket").count(), 3, "{t}"); // 2 rows + the notes line
        assert!(t.contains("1.50"));
    }

    #[test]
    fn knobs_are_reported_per_cadence() {
        // The only test that records reports (the table test's entry is another transport).
        let report = |period_us, fifo| RtReport {
            transport: Transport::Iceoryx2TimedPoll,
            placement: Placement::SameCore,
            pinned: true,
            yielding: true,
            period_us,
            initiator: RtGranted {
                sched_fifo: fifo,
                ..RtGranted::default()
            },
            echo: RtGranted::default(),
        };
        record_report(report(None, None));
        record_report(report(Some(1000), Some(true)));
        record_report(report(Some(1000), Some(false)));
        let mine: Vec<_> = last_rt_granted()
            .into_iter()
            .filter(|r| r.transport == Transport::Iceoryx2TimedPoll)
            .collect();
        assert_eq!(mine.len(), 2, "{mine:?}");
        assert_eq!(mine[0].period_us, None);
        assert_eq!(mine[1].initiator.sched_fifo, Some(false));
        let entry = |period_us| IpcEntry {
            transport: Transport::Iceoryx2TimedPoll,
            placement: Placement::SameCore,
            one_way_us: Percentiles::default(),
            round_trip_us: Percentiles::default(),
            period_us,
        };
        let t = table(&[entry(None), entry(Some(1000))]);
        let lines: Vec<_> = t
            .lines()
            .filter(|l| l.contains("initiator:") && l.contains("iceoryx2-timed-poll"))
            .collect();
        assert_eq!(lines.len(), 2, "{t}");
        assert!(lines[0].contains("back-to-back") && lines[0].contains("initiator: none"));
        assert!(lines[1].contains("1 per 1000 us") && lines[1].contains("fifo:refused"));
        assert!(lines.iter().all(|l| l.contains("(yielding spin)")));
    }
}
