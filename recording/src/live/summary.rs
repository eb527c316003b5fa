//! What the live server did, at the end of the run ([`LiveSummary`]: `live` in `summary.json`,
//! and the line printed).

use serde::Serialize;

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
    /// Of those, the ones disconnected because they fell
    /// [`CLIENT_QUEUE`](super::CLIENT_QUEUE) messages behind.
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
