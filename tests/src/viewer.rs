//! A Foxglove WebSocket viewer for the live-view tests and the load bench:
//! the handshake with the `foxglove.websocket.v1` subprotocol, the
//! advertisements, subscriptions, and message-data frames taken apart.

use std::collections::BTreeMap;
use std::net::TcpStream;
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

/// What the server sent.
#[derive(Debug)]
pub enum Incoming {
    /// A protocol message (`serverInfo`, `advertise`, `status`, ...).
    Text(serde_json::Value),
    /// Message data: subscription id, log time, payload as logged.
    Data { subscription: u32, log_time_ns: u64, payload: Vec<u8> },
}

pub struct Viewer {
    ws: WebSocket<TcpStream>,
    /// Advertised channels by topic.
    pub channels: BTreeMap<String, serde_json::Value>,
    /// subscription id → topic.
    pub subscriptions: BTreeMap<u32, String>,
    /// The `serverInfo` message.
    pub server_info: serde_json::Value,
}

impl Viewer {
    /// Connects to `addr` (`host:port`), offering the Foxglove subprotocol;
    /// each read gives up after `read_timeout` (a watchdog, not a measure).
    pub fn connect(addr: &str, read_timeout: Duration) -> Result<Viewer, String> {
        let stream = TcpStream::connect(addr).map_err(|e| format!("connect {addr}: {e}"))?;
        stream.set_read_timeout(Some(read_timeout)).map_err(|e| e.to_string())?;
        let mut request =
            format!("ws://{addr}/").into_client_request().map_err(|e| e.to_string())?;
        request.headers_mut().insert(
            "sec-websocket-protocol",
            tungstenite::http::HeaderValue::from_static("foxglove.websocket.v1"),
        );
        // Room for the model, one message of up to about 22 MB (as a
        // browser's WebSocket has).
        let config = tungstenite::protocol::WebSocketConfig::default()
            .max_message_size(Some(64 << 20))
            .max_frame_size(Some(64 << 20));
        let (ws, response) = tungstenite::client::client_with_config(request, stream, Some(config))
            .map_err(|e| e.to_string())?;
        let chosen = response.headers().get("sec-websocket-protocol").and_then(|v| v.to_str().ok());
        if chosen != Some("foxglove.websocket.v1") {
            return Err(format!("server chose subprotocol {chosen:?}"));
        }
        let mut v = Viewer {
            ws,
            channels: BTreeMap::new(),
            subscriptions: BTreeMap::new(),
            server_info: serde_json::Value::Null,
        };
        match v.read()? {
            Incoming::Text(t) => v.server_info = t,
            other => return Err(format!("first message is not text: {other:?}")),
        }
        Ok(v)
    }

    /// The next message, noting advertisements.
    pub fn read(&mut self) -> Result<Incoming, String> {
        loop {
            let m = self.ws.read().map_err(|e| e.to_string())?;
            match m {
                Message::Text(t) => {
                    let v: serde_json::Value =
                        serde_json::from_str(t.as_str()).map_err(|e| format!("{e}: {t}"))?;
                    if v["op"] == "advertise" {
                        for c in v["channels"].as_array().into_iter().flatten() {
                            let topic = c["topic"].as_str().unwrap_or_default().to_string();
                            self.channels.insert(topic, c.clone());
                        }
                    }
                    return Ok(Incoming::Text(v));
                }
                Message::Binary(b) => return parse_data(&b),
                Message::Close(c) => return Err(format!("closed: {c:?}")),
                _ => {}
            }
        }
    }

    /// Waits (up to `within`) until every one of `topics` is advertised,
    /// then subscribes to them, subscription ids counting on from the last
    /// (from 0 on a new viewer): the protocol forbids reusing one.
    pub fn subscribe(&mut self, topics: &[&str], within: Duration) -> Result<(), String> {
        let t = Instant::now();
        while !topics.iter().all(|tp| self.channels.contains_key(*tp)) {
            if t.elapsed() > within {
                let seen: Vec<_> = self.channels.keys().collect();
                return Err(format!("never advertised: {topics:?}; seen {seen:?}"));
            }
            self.read()?;
        }
        let mut subs = Vec::new();
        let first = self.subscriptions.last_key_value().map_or(0, |(id, _)| id + 1);
        for (i, topic) in topics.iter().enumerate() {
            let id = u32::try_from(i).ok().and_then(|i| first.checked_add(i)).ok_or("ids")?;
            subs.push(serde_json::json!({"id": id, "channelId": self.channels[*topic]["id"]}));
            self.subscriptions.insert(id, topic.to_string());
        }
        let text = serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string();
        self.ws.send(Message::Text(text.into())).map_err(|e| e.to_string())
    }

    /// Every advertised topic not yet subscribed to.
    pub fn subscribe_all(&mut self) -> Result<(), String> {
        let topics: Vec<String> = self
            .channels
            .keys()
            .filter(|t| !self.subscriptions.values().any(|s| s == *t))
            .cloned()
            .collect();
        if topics.is_empty() {
            return Ok(());
        }
        let topics: Vec<&str> = topics.iter().map(String::as_str).collect();
        self.subscribe(&topics, Duration::ZERO)
    }

    /// The socket, to change its buffers.
    pub fn socket(&self) -> &TcpStream {
        self.ws.get_ref()
    }
}

fn parse_data(b: &[u8]) -> Result<Incoming, String> {
    let (Some(&op), Some(sub), Some(time)) = (b.first(), b.get(1..5), b.get(5..13)) else {
        return Err(format!("binary frame of {} bytes", b.len()));
    };
    if op != 1 {
        return Err(format!("binary opcode {op}, not message data"));
    }
    let subscription = u32::from_le_bytes(sub.try_into().map_err(|_| "id")?);
    let log_time_ns = u64::from_le_bytes(time.try_into().map_err(|_| "time")?);
    Ok(Incoming::Data { subscription, log_time_ns, payload: b[13..].to_vec() })
}
