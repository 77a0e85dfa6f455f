//! Every message decoder of the log (raw bytes, swath, pose, fix, log line,
//! correction) on arbitrary bytes: never panics, never allocates by a count
//! the bytes cannot hold. The first byte picks the decoder.
#![no_main]

use libfuzzer_sys::fuzz_target;
use seafuse_log::{ChannelInfo, LogMessage};
use std::sync::Arc;

const SCHEMAS: [(&str, &str, &str); 6] = [
    ("/raw/sonar", "seafuse.RawBytes", "protobuf"),
    ("/mbes/swath", "foxglove.PointCloud", "json"),
    ("/nav/pose", "foxglove.PoseInFrame", "json"),
    ("/nav/fix", "foxglove.LocationFix", "json"),
    ("/log", "foxglove.Log", "json"),
    ("/registration/correction", "seafuse.RegistrationUpdate", "json"),
];

fuzz_target!(|data: &[u8]| {
    let Some((&pick, data)) = data.split_first() else { return };
    let (topic, schema, encoding) = SCHEMAS[usize::from(pick) % SCHEMAS.len()];
    let channel = Arc::new(ChannelInfo {
        topic: topic.into(),
        message_encoding: encoding.into(),
        schema_name: schema.into(),
        schema_encoding: "jsonschema".into(),
        schema: Arc::from([]),
        metadata: Default::default(),
    });
    let message =
        LogMessage { channel, sequence: 0, log_time: 0, publish_time: 0, data: data.to_vec() };
    let _ = message.decode();
    if topic.starts_with("/registration") {
        let _ = seafuse_log::decode_correction(&message.data);
    }
});
