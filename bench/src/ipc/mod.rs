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
//!
//! # Layout
//! - `options`: the transports, placements and [`IpcOptions`]; `error`: [`IpcError`].
//! - `results`: [`IpcEntry`] and the knobs granted ([`RtReport`]); `table`: the
//!   text report.
//! - `runner`: [`run`] and one entry (handshake, warm-up, the round trips back to back or at
//!   the cadence), driving a `link` (the initiator's side of a transport).
//! - `protocol`: the message and the time limits; `echo_args`: the echo's command line.
//! - `child`: the echo process seen from the initiator (spawn, watchdog, exit);
//!   `sched`: the initiator's thread state, restored after each entry.
//! - `iox`: the iceoryx2 transports (services, the initiator's link, the echo's loop);
//!   `stream`: the socket and the pipes (the same three parts).
//! - `echo`: the echo process's entry point, [`maybe_run_echo`].
//!
//! [`State`]: puma_messages::State
//! [`IpcSemaphore`]: puma_runtime::semaphore_service::IpcSemaphore
//! [`SEM_PREFIX`]: iox::SEM_PREFIX
//! [`Topology`]: puma_runtime::topology::Topology
//! [`EchoArgs`]: echo_args::EchoArgs
//! [`Watchdog`]: puma_runtime::child::Watchdog

mod child;
mod echo;
mod echo_args;
mod error;
mod iox;
mod link;
mod options;
mod protocol;
mod results;
mod runner;
mod sched;
mod stream;
mod table;

pub use echo::maybe_run_echo;
pub use echo_args::ECHO_ARG;
pub use error::IpcError;
pub use options::{IpcOptions, Placement, Transport};
pub use results::{last_rt_granted, IpcEntry, Percentiles, RtReport};
pub use runner::run;
pub use table::table;
