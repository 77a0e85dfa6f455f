//! The Foxglove WebSocket protocol (`foxglove.websocket.v1`), the part a
//! read-only server speaks: `serverInfo`, `advertise`, `status` out;
//! `subscribe` and `unsubscribe` in; message data as binary frames (opcode
//! 1). Plain functions over text and bytes, no sockets.
//! Spec: <https://github.com/foxglove/ws-protocol/blob/main/docs/spec.md>.

use seafuse_log::TappedChannel;
use serde_json::json;

/// The subprotocol a Foxglove client offers in its handshake.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// Opcode of a server's binary message-data frame.
const MESSAGE_DATA: u8 = 0x01;

/// A channel as the viewers are told of it.
#[derive(Debug, Clone, PartialEq)]
pub struct Advertised {
    pub id: u64,
    pub topic: String,
    pub encoding: String,
    pub schema_name: String,
    pub schema_encoding: String,
    /// Text as the protocol carries it: a JSON Schema as is, a protobuf
    /// descriptor set in base64.
    pub schema: String,
}

impl Advertised {
    pub fn from_tapped(c: &TappedChannel<'_>) -> Self {
        let schema = match c.schema_encoding {
            "protobuf" | "flatbuffer" => data_encoding::BASE64.encode(c.schema),
            _ => String::from_utf8_lossy(c.schema).into_owned(),
        };
        Self {
            id: c.id as u64,
            topic: c.topic.to_string(),
            encoding: c.message_encoding.to_string(),
            schema_name: c.schema_name.to_string(),
            schema_encoding: c.schema_encoding.to_string(),
            schema,
        }
    }
}

/// The first message on every connection. No capabilities: a viewer can
/// only subscribe (no publishing, parameters, services or seeking).
pub fn server_info(name: &str, session_id: &str) -> String {
    json!({
        "op": "serverInfo",
        "name": name,
        "capabilities": [],
        "supportedEncodings": [],
        "metadata": {},
        "sessionId": session_id,
    })
    .to_string()
}

pub fn advertise<'a>(channels: impl IntoIterator<Item = &'a Advertised>) -> String {
    let channels: Vec<_> = channels
        .into_iter()
        .map(|c| {
            json!({
                "id": c.id,
                "topic": c.topic,
                "encoding": c.encoding,
                "schemaName": c.schema_name,
                "schema": c.schema,
                "schemaEncoding": c.schema_encoding,
            })
        })
        .collect();
    json!({ "op": "advertise", "channels": channels }).to_string()
}

/// How bad a `status` message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info = 0,
    Warning = 1,
    Error = 2,
}

pub fn status(level: Level, message: &str) -> String {
    json!({ "op": "status", "level": level as u8, "message": message }).to_string()
}

/// What a viewer asked for.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientOp {
    /// (subscription id, channel id) pairs.
    Subscribe(Vec<(u32, u64)>),
    Unsubscribe(Vec<u32>),
    /// An operation this server does not offer (it is read-only).
    Refused(String),
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ProtocolError {
    #[error("not a JSON object with an \"op\": {0}")]
    NotAnOp(String),
    #[error("{op}: {field} is missing or not what the protocol says")]
    BadField { op: String, field: &'static str },
}

/// Reads one text message from a viewer.
pub fn parse_client(text: &str) -> Result<ClientOp, ProtocolError> {
    let v: serde_json::Value =
        serde_json::from_str(text).map_err(|e| ProtocolError::NotAnOp(e.to_string()))?;
    let Some(op) = v.get("op").and_then(|o| o.as_str()) else {
        return Err(ProtocolError::NotAnOp("no \"op\" field".into()));
    };
    let bad = |field| ProtocolError::BadField { op: op.to_string(), field };
    match op {
        "subscribe" => {
            let subs =
                v.get("subscriptions").and_then(|s| s.as_array()).ok_or(bad("subscriptions"))?;
            let mut out = Vec::with_capacity(subs.len());
            for s in subs {
                let id = s.get("id").and_then(|i| i.as_u64()).and_then(|i| u32::try_from(i).ok());
                let channel = s.get("channelId").and_then(|c| c.as_u64());
                match (id, channel) {
                    (Some(id), Some(channel)) => out.push((id, channel)),
                    (None, _) => return Err(bad("subscriptions[].id")),
                    (_, None) => return Err(bad("subscriptions[].channelId")),
                }
            }
            Ok(ClientOp::Subscribe(out))
        }
        "unsubscribe" => {
            let ids = v
                .get("subscriptionIds")
                .and_then(|s| s.as_array())
                .ok_or(bad("subscriptionIds"))?;
            ids.iter()
                .map(|i| {
                    i.as_u64().and_then(|i| u32::try_from(i).ok()).ok_or(bad("subscriptionIds[]"))
                })
                .collect::<Result<_, _>>()
                .map(ClientOp::Unsubscribe)
        }
        other => Ok(ClientOp::Refused(other.to_string())),
    }
}

/// One message for one subscription: opcode, subscription id (u32 LE),
/// log time in ns (u64 LE), the payload as logged.
pub fn message_data(subscription: u32, log_time_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(13 + payload.len());
    out.push(MESSAGE_DATA);
    out.extend_from_slice(&subscription.to_le_bytes());
    out.extend_from_slice(&log_time_ns.to_le_bytes());
    out.extend_from_slice(payload);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_what_foxglove_sends() {
        let s =
            r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":3},{"id":7,"channelId":1}]}"#;
        assert_eq!(parse_client(s), Ok(ClientOp::Subscribe(vec![(0, 3), (7, 1)])));
        let u = r#"{"op":"unsubscribe","subscriptionIds":[7]}"#;
        assert_eq!(parse_client(u), Ok(ClientOp::Unsubscribe(vec![7])));
        let p = r#"{"op":"advertise","channels":[]}"#;
        assert_eq!(parse_client(p), Ok(ClientOp::Refused("advertise".into())));
    }

    #[test]
    fn bad_requests_say_what_is_wrong() {
        assert!(matches!(parse_client("not json"), Err(ProtocolError::NotAnOp(_))));
        assert!(matches!(parse_client("[1]"), Err(ProtocolError::NotAnOp(_))));
        let e = parse_client(r#"{"op":"subscribe","subscriptions":[{"id":-1,"channelId":3}]}"#);
        assert_eq!(
            e.map_err(|e| e.to_string()),
            Err("subscribe: subscriptions[].id is missing or not what the protocol says".into())
        );
        let e = parse_client(r#"{"op":"unsubscribe"}"#).map_err(|e| e.to_string());
        assert!(e.is_err_and(|e| e.contains("subscriptionIds")));
    }

    #[test]
    fn message_data_is_opcode_id_time_payload() {
        let b = message_data(0x0403_0201, 0x0c0b_0a09_0807_0605, b"xyz");
        assert_eq!(b, [1, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, b'x', b'y', b'z']);
    }

    #[test]
    fn protobuf_schemas_travel_in_base64_json_schemas_as_text() {
        let c = TappedChannel {
            id: 2,
            topic: "/raw/sonar",
            message_encoding: "protobuf",
            schema_name: "seafuse.RawBytes",
            schema_encoding: "protobuf",
            schema: &[0, 1, 2, 255],
        };
        assert_eq!(Advertised::from_tapped(&c).schema, "AAEC/w==");
        let c =
            TappedChannel { schema_encoding: "jsonschema", schema: b"{\"type\":\"object\"}", ..c };
        assert_eq!(Advertised::from_tapped(&c).schema, "{\"type\":\"object\"}");
        let a = advertise([&Advertised::from_tapped(&c)]);
        let v: serde_json::Value = serde_json::from_str(&a).unwrap();
        assert_eq!(v["channels"][0]["schemaName"], "seafuse.RawBytes");
        assert_eq!(v["channels"][0]["id"], 2);
    }
}
