//! A minimal client of the protocol (for `puma-bench live` and the tests): connect, subscribe
//! to `topics` (all if empty), count what arrives until `stop` is set or the server closes.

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
            Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => break,
            Err(e) => return Err(e.into()),
        }
    }
    Ok(got)
}
