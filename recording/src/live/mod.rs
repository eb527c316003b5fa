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
//! [`TF_DECIMATION`](crate::schemas::TF_DECIMATION)-th), so the 3D panel moves with every tick
//! it gets; `/log` is never decimated. A realtime run serves every tick (unless
//! `--live-rate-hz` asks otherwise). The recording always has every tick.
//!
//! The protocol is the small subset a data source needs (server info, advertise, subscribe,
//! unsubscribe, binary message data), on `tungstenite`; README "Watching a run live" says why
//! not the `foxglove` SDK's server (it drops a slow client's messages without telling, and
//! cannot disconnect one).
//!
//! The parts:
//!
//! - `options.rs`: `--live` and `--live-rate-hz` checked ([`options()`], [`LiveOptions`]),
//!   which ticks go live ([`Decimation`]);
//! - `server.rs`: the [`LiveServer`] (bind, start its threads on the run's side cores, finish);
//! - `tap.rs`: the recorder's end of the stream ([`LiveTap`]: decimation, the copy into the
//!   feed, the `/log` lines for the recording);
//! - `shared.rs`: what the server's threads share (the counts, the clients, the notes);
//! - `fanout.rs`: the fan-out thread (the feed to each subscribed client's queue);
//! - `connection.rs`: the accept thread and each client's thread (its queue to its socket);
//! - `protocol.rs`: the protocol's messages (server info, advertise, message data, the
//!   handshake, subscribe and unsubscribe);
//! - `summary.rs`: the counts at the end ([`LiveSummary`]);
//! - [`client`]: a minimal client of the protocol, for `puma-bench live` and the tests.

mod connection;
mod fanout;
mod options;
mod protocol;
mod server;
mod shared;
mod summary;
mod tap;

pub mod client;

pub use options::{options, Decimation, LiveOptions};
pub use server::LiveServer;
pub use summary::LiveSummary;
pub use tap::LiveTap;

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
