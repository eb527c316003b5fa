//! The protocol's messages (`foxglove.websocket.v1`, the subset a data source needs): the
//! server's `serverInfo` and `advertise`, the binary `messageData` frame, the subprotocol
//! check of the handshake, and the client's `subscribe` and `unsubscribe`.

use super::shared::Client;
use super::SUBPROTOCOL;
use crate::schemas::{SCHEMAS, TOPIC_SCHEMAS};
use std::collections::BTreeMap;
use tungstenite::handshake::server::{ErrorResponse, Request, Response};

/// `messageData` opcode of the protocol.
const OP_MESSAGE_DATA: u8 = 0x01;
/// Channels: channel id i is `TOPIC_SCHEMAS[i]`.
pub(super) const N_CHANNELS: usize = TOPIC_SCHEMAS.len();

/// `serverInfo`: `metadata` (the recording's `run` metadata, with the server's `url` and
/// `rate` added) as the session info, `session` its id.
pub(super) fn server_info(
    metadata: &BTreeMap<String, String>,
    url: &str,
    rate: &str,
    mode: &str,
    session: &str,
) -> String {
    let mut meta = metadata.clone();
    meta.insert("live_url".into(), url.to_string());
    meta.insert("live_rate".into(), rate.to_string());
    let name = format!(
        "puma-supervisor {} {} ({})",
        metadata.get("scenario").map_or("", |s| s.as_str()),
        metadata.get("controller").map_or("", |s| s.as_str()),
        mode
    );
    serde_json::json!({
        "op": "serverInfo",
        "name": name,
        "capabilities": [],
        "metadata": meta,
        "sessionId": session,
    })
    .to_string()
}

/// `advertise`: every topic of the recording, with its schema (as in `run.mcap`).
pub(super) fn advertise() -> String {
    let schemas: BTreeMap<&str, &str> = SCHEMAS.iter().copied().collect();
    let channels: Vec<_> = TOPIC_SCHEMAS
        .iter()
        .enumerate()
        .map(|(i, (topic, schema))| {
            serde_json::json!({
                "id": i,
                "topic": topic,
                "encoding": "json",
                "schemaName": schema,
                "schema": schemas.get(schema).copied().unwrap_or("{}"),
                "schemaEncoding": "jsonschema",
            })
        })
        .collect();
    serde_json::json!({"op": "advertise", "channels": channels}).to_string()
}

/// The binary `messageData` frame of one message for subscription `sub`.
pub(super) fn message_data(sub: u32, log_time: u64, data: &[u8]) -> Vec<u8> {
    let mut frame = Vec::with_capacity(13 + data.len());
    frame.push(OP_MESSAGE_DATA);
    frame.extend_from_slice(&sub.to_le_bytes());
    frame.extend_from_slice(&log_time.to_le_bytes());
    frame.extend_from_slice(data);
    frame
}

/// The handshake's check: the client must ask for [`SUBPROTOCOL`], which the answer names.
pub(super) fn negotiate(req: &Request, mut resp: Response) -> Result<Response, ErrorResponse> {
    let offered = req
        .headers()
        .get_all("Sec-WebSocket-Protocol")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == SUBPROTOCOL);
    if !offered {
        let mut e = ErrorResponse::new(Some(format!(
            "puma-supervisor speaks the Foxglove WebSocket protocol: ask for subprotocol {SUBPROTOCOL}"
        )));
        *e.status_mut() = tungstenite::http::StatusCode::BAD_REQUEST;
        return Err(e);
    }
    resp.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        tungstenite::http::HeaderValue::from_static(SUBPROTOCOL),
    );
    Ok(resp)
}

/// `subscribe` and `unsubscribe` (the rest of the protocol's client requests is not offered:
/// no capability is advertised).
pub(super) fn on_request(text: &str, client: &Client) {
    let Ok(v) = serde_json::from_str::<serde_json::Value>(text) else {
        return;
    };
    let Ok(mut subs) = client.subs.lock() else {
        return;
    };
    match v.get("op").and_then(|o| o.as_str()) {
        Some("subscribe") => {
            for s in v
                .get("subscriptions")
                .and_then(|s| s.as_array())
                .into_iter()
                .flatten()
            {
                let id = s.get("id").and_then(|x| x.as_u64());
                let ch = s.get("channelId").and_then(|x| x.as_u64());
                if let (Some(id), Some(ch)) = (id, ch) {
                    if let (Ok(id), true) = (u32::try_from(id), (ch as usize) < N_CHANNELS) {
                        subs[ch as usize] = Some(id);
                    }
                }
            }
        }
        Some("unsubscribe") => {
            for id in v
                .get("subscriptionIds")
                .and_then(|s| s.as_array())
                .into_iter()
                .flatten()
                .filter_map(|x| x.as_u64())
            {
                for s in subs.iter_mut() {
                    if s.is_some_and(|x| u64::from(x) == id) {
                        *s = None;
                    }
                }
            }
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicBool;
    use std::sync::Mutex;

    #[test]
    fn a_subscribe_sets_and_an_unsubscribe_clears() {
        let c = Client {
            addr: "127.0.0.1:1".parse().unwrap(),
            subs: Mutex::new([None; N_CHANNELS]),
            tx: Mutex::new(None),
            kicked: AtomicBool::new(false),
        };
        on_request(
            r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":0},{"id":8,"channelId":99}]}"#,
            &c,
        );
        assert_eq!(c.mask(), 1);
        on_request(r#"{"op":"unsubscribe","subscriptionIds":[7]}"#, &c);
        assert_eq!(c.mask(), 0);
    }
}
