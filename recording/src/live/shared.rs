//! What the live server's threads share ([`Shared`]: the counts, the clients, the `/log` lines
//! for the recording), one connected client ([`Client`]) and one message on its way to the
//! fan-out ([`Feed`]).

use super::protocol::N_CHANNELS;
use puma_record::log::Level;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::mpsc::SyncSender;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// What the server's threads share.
pub(super) struct Shared {
    pub(super) stopping: AtomicBool,
    /// Topics some client subscribes to (bit i: `TOPIC_SCHEMAS[i]`): the tap copies only those.
    pub(super) subscribed: AtomicU32,
    pub(super) clients: Mutex<Vec<Arc<Client>>>,
    pub(super) connected: AtomicU64,
    pub(super) kicked: AtomicU64,
    pub(super) sent: AtomicU64,
    pub(super) dropped_feed: AtomicU64,
    pub(super) dropped_clients: AtomicU64,
    /// `/log` lines for the recording (drained by the tap on the recorder's side).
    pub(super) notes: Mutex<Vec<(Level, String)>>,
    pub(super) server_info: String,
    pub(super) advertise: String,
    pub(super) threads: Mutex<Vec<JoinHandle<()>>>,
}

impl Shared {
    /// Nothing connected yet; `server_info` and `advertise` are what each client gets first.
    pub(super) fn new(server_info: String, advertise: String) -> Self {
        Shared {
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
        }
    }

    /// A `/log` line for the recording, also printed (stderr).
    pub(super) fn note(&self, level: Level, text: String) {
        if level >= Level::Warning {
            eprintln!("warning: {text}");
        } else {
            eprintln!("{text}");
        }
        self.log_only(level, text);
    }

    /// A `/log` line for the recording only.
    pub(super) fn log_only(&self, level: Level, text: String) {
        if let Ok(mut n) = self.notes.lock() {
            if n.len() < 1024 {
                n.push((level, text));
            }
        }
    }

    pub(super) fn recompute_subscribed(&self) {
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
pub(super) struct Client {
    pub(super) addr: SocketAddr,
    /// Subscription id per channel.
    pub(super) subs: Mutex<[Option<u32>; N_CHANNELS]>,
    /// Its queue (`None` once it is disconnected or the server stops).
    pub(super) tx: Mutex<Option<SyncSender<Vec<u8>>>>,
    /// It fell behind: its thread closes the connection.
    pub(super) kicked: AtomicBool,
}

impl Client {
    pub(super) fn mask(&self) -> u32 {
        self.subs.lock().map_or(0, |s| {
            s.iter()
                .enumerate()
                .filter(|(_, x)| x.is_some())
                .fold(0, |m, (i, _)| m | (1 << i))
        })
    }
}

/// One encoded message on its way to the fan-out.
pub(super) struct Feed {
    pub(super) channel: u8,
    pub(super) log_time: u64,
    pub(super) data: Vec<u8>,
}
