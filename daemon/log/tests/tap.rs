//! The writer's tap sees exactly what the file holds: every message of every
//! channel, byte for byte, with the channel's declared schema, and a channel
//! keeps its id across a file rotation.

use seafuse_config::LogConfig;
use seafuse_log::{LogLevel, LogReader, LogWriter, MessageTap, TappedChannel};
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

#[derive(Default)]
struct Seen {
    /// (channel id, topic, log time, bytes) in order.
    messages: Vec<(usize, String, u64, Vec<u8>)>,
    /// topic → (message encoding, schema name, schema encoding, schema).
    channels: BTreeMap<String, (String, String, String, Vec<u8>)>,
}

struct Recorder(Arc<Mutex<Seen>>);

impl MessageTap for Recorder {
    fn message(&mut self, c: TappedChannel<'_>, log_time_ns: u64, data: &[u8]) {
        let mut seen = self.0.lock().unwrap();
        seen.channels.insert(
            c.topic.to_string(),
            (
                c.message_encoding.to_string(),
                c.schema_name.to_string(),
                c.schema_encoding.to_string(),
                c.schema.to_vec(),
            ),
        );
        seen.messages.push((c.id, c.topic.to_string(), log_time_ns, data.to_vec()));
    }
}

#[test]
fn the_tap_sees_every_logged_message_as_the_file_holds_it() {
    let dir = tempfile::tempdir().unwrap();
    let config = LogConfig {
        dir: dir.path().to_path_buf(),
        min_free_mib: 0,
        rotate_duration_s: 60.0,
        ..LogConfig::default()
    };
    let seen = Arc::new(Mutex::new(Seen::default()));
    let mut w =
        LogWriter::create(&config, "gavia").unwrap().with_tap(Box::new(Recorder(seen.clone())));
    let t0 = 1_700_000_000_000_000_000i64;
    for i in 0..40i64 {
        // 30 s apart: the log rotates into a new file every other message.
        let t = t0 + i * 30_000_000_000;
        w.write_raw("sonar", t, &[i as u8; 100]).unwrap();
        w.write_log(t, LogLevel::Info, "test", &format!("line {i}")).unwrap();
        w.write_json("/registration/state", t, &serde_json::json!({"i": i})).unwrap();
    }
    let health = w.finish().unwrap();
    assert!(health.files > 1, "{health:?}");

    let mut from_files = Vec::new();
    let mut ids: BTreeMap<String, usize> = BTreeMap::new();
    for f in seafuse_log::log_files_in(dir.path()).unwrap() {
        for m in LogReader::open(&f).unwrap() {
            let m = m.unwrap();
            from_files.push((m.topic().to_string(), m.log_time, m.data.clone()));
            let c = &m.channel;
            let seen = seen.lock().unwrap();
            let (enc, name, schema_enc, text) = &seen.channels[m.topic()];
            assert_eq!(
                (enc.as_str(), name.as_str(), schema_enc.as_str(), text.as_slice()),
                (
                    c.message_encoding.as_str(),
                    c.schema_name.as_str(),
                    c.schema_encoding.as_str(),
                    &c.schema[..]
                ),
                "{}",
                m.topic()
            );
        }
    }
    let seen = seen.lock().unwrap();
    let tapped: Vec<_> =
        seen.messages.iter().map(|(_, t, lt, d)| (t.clone(), *lt, d.clone())).collect();
    assert_eq!(tapped.len(), 120);
    assert_eq!(tapped, from_files);
    for (id, topic, _, _) in &seen.messages {
        assert_eq!(*ids.entry(topic.clone()).or_insert(*id), *id, "{topic} changed id");
    }
    assert_eq!(ids.len(), 3);
}
