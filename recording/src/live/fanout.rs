//! The fan-out thread: each message of the feed, framed, into each subscribed client's own
//! bounded queue; a client whose queue is full is disconnected at once.

use super::protocol;
use super::shared::{Client, Feed, Shared};
use super::CLIENT_QUEUE;
use crate::schemas::TOPIC_SCHEMAS;
use puma_record::log::Level;
use std::sync::atomic::Ordering;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::Duration;

/// The fan-out thread: each message to each subscribed client's queue; a full queue
/// disconnects the client.
pub(super) fn fanout(rx: Receiver<Feed>, shared: &Shared) {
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
        if !to_clients(&f, shared) {
            break;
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

/// One message to each subscribed client's queue; the clients that fell behind leave the
/// list. `false`: the list cannot be had (the fan-out ends).
fn to_clients(f: &Feed, shared: &Shared) -> bool {
    // Held while the message is queued for each client (every send is a try_send).
    let Ok(mut clients) = shared.clients.lock() else {
        return false;
    };
    let mut kicked_any = false;
    for c in clients.iter() {
        kicked_any |= to_client(c, f, shared);
    }
    if kicked_any {
        clients.retain(|c| !c.kicked.load(Ordering::Relaxed));
        drop(clients);
        shared.recompute_subscribed();
    }
    true
}

/// The message into client `c`'s queue if it subscribes to its topic. Returns whether the
/// client fell behind (its queue was full): it is then disconnected, with a `/log` line.
fn to_client(c: &Client, f: &Feed, shared: &Shared) -> bool {
    let Some(sub) = c.subs.lock().ok().and_then(|s| s[f.channel as usize]) else {
        return false;
    };
    let frame = protocol::message_data(sub, f.log_time, &f.data);
    let Ok(mut tx) = c.tx.lock() else {
        return false;
    };
    let Some(sender) = tx.as_ref() else {
        return false;
    };
    match sender.try_send(frame) {
        Ok(()) => false,
        Err(std::sync::mpsc::TrySendError::Full(_)) => {
            shared.dropped_clients.fetch_add(1, Ordering::Relaxed);
            c.kicked.store(true, Ordering::Relaxed);
            *tx = None;
            shared.kicked.fetch_add(1, Ordering::Relaxed);
            shared.note(
                Level::Warning,
                format!(
                    "live: client {} fell {CLIENT_QUEUE} messages behind ({} and later not sent to it): disconnected",
                    c.addr,
                    TOPIC_SCHEMAS[f.channel as usize].0
                ),
            );
            true
        }
        Err(std::sync::mpsc::TrySendError::Disconnected(_)) => {
            *tx = None;
            false
        }
    }
}
