//! The writer's channels: their topics, the schema and message encoding
//! each declares, and which topics take JSON from [`super::LogWriter::write_json`].

use super::error::LogError;
use crate::encode::{
    FRAME_TRANSFORMS, JsonSchema, LOCATION_FIX, LOG, OBJECT_SCHEMA, POINT_CLOUD, POSE_IN_FRAME,
    POSES_IN_FRAME, RAW_SCHEMA, known_schema,
};
use crate::frames::{TF_TOPIC, TRACK_TOPIC};
use std::collections::BTreeMap;

/// Topic of the swath channel.
pub const SWATH_TOPIC: &str = "/mbes/swath";
/// Topic of the vehicle pose channel.
pub const POSE_TOPIC: &str = "/nav/pose";
/// Topic of the geodetic fix channel.
pub const FIX_TOPIC: &str = "/nav/fix";
/// Topic of the log line channel.
pub const LOG_TOPIC: &str = "/log";
/// Prefix of the raw channels: `/raw/<sensor>`.
pub const RAW_PREFIX: &str = "/raw/";

/// One channel of this run, declared in each file at its first message there.
pub(super) struct Channel {
    pub(super) topic: String,
    /// Takes any JSON value; the writer's own formats (raw, swath, pose,
    /// fix, log) do not.
    json: bool,
    pub(super) message_encoding: &'static str,
    pub(super) schema_name: String,
    pub(super) schema_encoding: &'static str,
    pub(super) schema: &'static [u8],
    pub(super) messages: u64,
    pub(super) sequence: u32,
}

impl Channel {
    fn json(topic: &str, schema: JsonSchema, open: bool) -> Self {
        Self::new(
            topic,
            open,
            "json",
            schema.name.to_string(),
            "jsonschema",
            schema.text.as_bytes(),
        )
    }

    pub(super) fn new(
        topic: &str,
        json: bool,
        message_encoding: &'static str,
        schema_name: String,
        schema_encoding: &'static str,
        schema: &'static [u8],
    ) -> Self {
        Self {
            topic: topic.to_string(),
            json,
            message_encoding,
            schema_name,
            schema_encoding,
            schema,
            messages: 0,
            sequence: 0,
        }
    }
}

/// The channels of this run, by index, topic and raw sensor name.
#[derive(Default)]
pub(super) struct Channels {
    list: Vec<Channel>,
    by_topic: BTreeMap<String, usize>,
    raw_by_sensor: BTreeMap<String, usize>,
}

fn valid_sensor(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 64
        && s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

impl Channels {
    /// `/raw/<sensor>`, `seafuse.RawBytes` in protobuf.
    pub(super) fn raw(&mut self, sensor: &str) -> Result<usize, LogError> {
        if let Some(&ch) = self.raw_by_sensor.get(sensor) {
            return Ok(ch);
        }
        if !valid_sensor(sensor) {
            return Err(LogError::BadSensor(sensor.to_string()));
        }
        let topic = format!("{RAW_PREFIX}{sensor}");
        let ch = self.register(&topic, || {
            let schema: &'static [u8] = &RAW_SCHEMA;
            Channel::new(&topic, false, "protobuf", "seafuse.RawBytes".into(), "protobuf", schema)
        });
        self.raw_by_sensor.insert(sensor.to_string(), ch);
        Ok(ch)
    }

    pub(super) fn swath(&mut self) -> usize {
        self.register(SWATH_TOPIC, || Channel::json(SWATH_TOPIC, POINT_CLOUD, false))
    }

    pub(super) fn pose(&mut self) -> usize {
        self.register(POSE_TOPIC, || Channel::json(POSE_TOPIC, POSE_IN_FRAME, false))
    }

    pub(super) fn fix(&mut self) -> usize {
        self.register(FIX_TOPIC, || Channel::json(FIX_TOPIC, LOCATION_FIX, false))
    }

    pub(super) fn tf(&mut self) -> usize {
        self.register(TF_TOPIC, || Channel::json(TF_TOPIC, FRAME_TRANSFORMS, false))
    }

    pub(super) fn track(&mut self) -> usize {
        self.register(TRACK_TOPIC, || Channel::json(TRACK_TOPIC, POSES_IN_FRAME, false))
    }

    pub(super) fn log(&mut self) -> usize {
        self.register(LOG_TOPIC, || Channel::json(LOG_TOPIC, LOG, false))
    }

    /// A channel of JSON values on `topic`, declared with `schema`, or with
    /// `seafuse.<topic>` and the topic's known schema (`encode/topics.rs`;
    /// `{"type":"object"}` for a topic seafuse does not know) when `None`. Writes without a
    /// schema go to a channel declared with one as well.
    pub(super) fn json(
        &mut self,
        topic: &str,
        schema: Option<JsonSchema>,
    ) -> Result<usize, LogError> {
        if let Some(&ch) = self.by_topic.get(topic) {
            return match self.list.get(ch) {
                Some(c) if !c.json => Err(LogError::BadTopic(topic.to_string())),
                Some(c)
                    if schema.is_some_and(|s| {
                        s.name != c.schema_name || s.text.as_bytes() != c.schema
                    }) =>
                {
                    Err(LogError::SchemaConflict {
                        topic: topic.to_string(),
                        schema: c.schema_name.clone(),
                    })
                }
                _ => Ok(ch),
            };
        }
        let ok = topic.starts_with('/')
            && topic.len() > 1
            && !topic.starts_with(RAW_PREFIX)
            && topic.bytes().all(|b| b.is_ascii_graphic());
        if !ok {
            return Err(LogError::BadTopic(topic.to_string()));
        }
        Ok(self.register(topic, || match schema {
            Some(s) => Channel::json(topic, s, true),
            None => {
                let name = format!("seafuse{}", topic.replace('/', "."));
                let text = known_schema(topic).unwrap_or(OBJECT_SCHEMA);
                Channel::new(topic, true, "json", name, "jsonschema", text.as_bytes())
            }
        }))
    }

    /// The channel on `topic`, made by `new` if there is none yet.
    fn register(&mut self, topic: &str, new: impl FnOnce() -> Channel) -> usize {
        if let Some(&ch) = self.by_topic.get(topic) {
            return ch;
        }
        let ch = self.list.len();
        self.list.push(new());
        self.by_topic.insert(topic.to_string(), ch);
        ch
    }

    pub(super) fn get_mut(&mut self, ch: usize) -> Option<&mut Channel> {
        self.list.get_mut(ch)
    }

    /// Messages logged per topic.
    pub(super) fn messages(&self) -> BTreeMap<String, u64> {
        self.list.iter().map(|c| (c.topic.clone(), c.messages)).collect()
    }
}
