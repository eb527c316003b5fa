//! The connections: the accept thread (a thread per client) and each client's thread
//! (handshake, server info and channels, then its queue to its socket and its subscriptions
//! from it, until it leaves, falls behind or the stream ends).

use super::protocol::{self, N_CHANNELS};
use super::shared::{Client, Shared};
use super::CLIENT_QUEUE;
use puma_record::log::Level;
use std::io::ErrorKind;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, TryRecvError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message, WebSocket};

/// The accept thread: a thread per client.
pub(super) fn accept(listener: TcpListener, shared: &Arc<Shared>) {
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
    let Some(mut ws) = handshake(stream, shared) else {
        return;
    };
    let Some((client, rx)) = register(addr, shared) else {
        return;
    };
    let _ = ws
        .get_mut()
        .set_read_timeout(Some(Duration::from_millis(5)));
    let _ = ws
        .get_mut()
        .set_write_timeout(Some(Duration::from_millis(100)));
    let mut sent = 0u64;
    let (end, left) = pump(&mut ws, &rx, &client, shared, &mut sent);
    leave(&mut ws, &rx, &client, shared, end, left, sent);
}

/// The WebSocket handshake (the client must ask for the subprotocol), then the server info
/// and the channels. `None`: the client is gone or refused.
fn handshake(stream: TcpStream, shared: &Shared) -> Option<WebSocket<TcpStream>> {
    let _ = stream.set_nonblocking(false);
    let _ = stream.set_nodelay(true);
    let _ = stream.set_read_timeout(Some(Duration::from_secs(5)));
    let _ = stream.set_write_timeout(Some(Duration::from_secs(5)));
    let config = WebSocketConfig::default().max_write_buffer_size(4 << 20);
    let mut ws =
        tungstenite::accept_hdr_with_config(stream, protocol::negotiate, Some(config)).ok()?;
    if ws
        .send(Message::text(shared.server_info.clone()))
        .and_then(|_| ws.send(Message::text(shared.advertise.clone())))
        .is_err()
    {
        return None;
    }
    Some(ws)
}

/// A connected client joins the list the fan-out serves, with a queue of its own
/// ([`CLIENT_QUEUE`]); counted, with a `/log` line.
fn register(addr: SocketAddr, shared: &Shared) -> Option<(Arc<Client>, Receiver<Vec<u8>>)> {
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
        Err(_) => return None,
    };
    shared.connected.fetch_add(1, Ordering::Relaxed);
    shared.note(
        Level::Info,
        format!("live: client {addr} connected ({n} connected)"),
    );
    Some((client, rx))
}

/// The client's connection ended (`end`; `left` frames taken from its queue but not sent,
/// `sent` sent): what is still queued for it is counted as dropped, it leaves the list, a
/// `/log` line says why (unless the run ended), and the connection is closed if still open.
fn leave(
    ws: &mut WebSocket<TcpStream>,
    rx: &Receiver<Vec<u8>>,
    client: &Arc<Client>,
    shared: &Shared,
    end: End,
    left: u64,
    sent: u64,
) {
    let addr = client.addr;
    // Whatever is still queued never reached it.
    let mut lost = left;
    while rx.try_recv().is_ok() {
        lost += 1;
    }
    shared.dropped_clients.fetch_add(lost, Ordering::Relaxed);
    if let Ok(mut cs) = shared.clients.lock() {
        cs.retain(|c| !Arc::ptr_eq(c, client));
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
                protocol::on_request(t.as_str(), client);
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
