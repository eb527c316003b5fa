//! The recorder's end of the live stream ([`LiveTap`]): which ticks go live, the copy of each
//! encoded message into the fan-out's bounded queue (never waiting), and the server's `/log`
//! lines for the recording.

use super::options::Decimation;
use super::shared::{Feed, Shared};
use super::FEED_QUEUE;
use crate::schemas::{TF_DECIMATION, TOPIC_SCHEMAS};
use puma_record::log::Level;
use std::sync::atomic::Ordering;
use std::sync::mpsc::SyncSender;
use std::sync::Arc;
use std::time::{Duration, Instant};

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
    pub(super) fn detached(decimation: Decimation) -> Self {
        LiveTap::new(None, None, decimation)
    }

    /// A tap on `feed`, the fan-out's queue, of the server `shared` describes.
    pub(super) fn new(
        feed: Option<SyncSender<Feed>>,
        shared: Option<Arc<Shared>>,
        decimation: Decimation,
    ) -> Self {
        LiveTap {
            feed,
            shared,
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
