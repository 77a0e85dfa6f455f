//! A recording as the source: its raw channels and connection events, in
//! log order, at a chosen speed, into the same queue the sensors feed.

use seafuse_drivers::RxTime;
use seafuse_drivers::transport::{RawChunk, SourceEvent, SourceEventRecord, SourceMessage};
use seafuse_log::LogReader;
use serde_json::json;
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};

/// Topic of source connection events, replayed like raw data.
pub const EVENTS_TOPIC: &str = "/raw_events";

/// How many decoded messages may wait between the reading thread and the
/// paced sender: enough to hide a chunk's decompression, few enough that
/// memory stays a chunk's worth.
const READ_AHEAD: usize = 256;

pub(crate) async fn replay(
    reader: LogReader,
    speed: Option<f64>,
    tx: mpsc::Sender<SourceMessage>,
    mut stop: watch::Receiver<bool>,
) -> seafuse_drivers::transport::SourceExit {
    use seafuse_drivers::transport::SourceExit;
    // Reading and decompressing block for as long as a chunk takes: on a
    // thread of their own, never on the runtime's, feeding this task
    // through a bounded queue. Dropping `items` (shutdown, receiver gone)
    // makes the thread's next send fail, and it ends.
    let (items_tx, mut items) = mpsc::channel(READ_AHEAD);
    let spawned = std::thread::Builder::new()
        .name("seafuse-replay".into())
        .spawn(move || read_recording(reader, &items_tx));
    if let Err(e) = spawned {
        tracing::error!("replay: cannot start the reading thread: {e}");
        return SourceExit::EndOfStream;
    }
    let start = Instant::now();
    let mut first_log_time = None;
    let mut watching = true;
    loop {
        // Stop is watched while waiting for the reader too: a large chunk
        // can take a while.
        let next = tokio::select! {
            next = items.recv() => next,
            changed = stop.changed(), if watching => {
                watching = changed.is_ok();
                if watching && *stop.borrow_and_update() {
                    return SourceExit::Shutdown;
                }
                continue;
            }
        };
        let Some((log_time, msg)) = next else { break };
        if *stop.borrow_and_update() {
            return SourceExit::Shutdown;
        }
        if let Some(speed) = speed.filter(|s| *s > 0.0) {
            let t0 = *first_log_time.get_or_insert(log_time);
            let due = Duration::from_nanos(log_time.saturating_sub(t0)).div_f64(speed);
            tokio::time::sleep_until((start + due).into()).await;
        }
        if tx.send(msg).await.is_err() {
            return SourceExit::ReceiverClosed;
        }
    }
    SourceExit::EndOfStream
}

/// The recording's raw chunks and connection events, in log order, with
/// their log times, into `out` until the recording or the receiver ends.
/// Messages that do not decode are skipped and counted; the first is
/// kept as an example, so a damaged recording cannot grow a list.
fn read_recording(mut reader: LogReader, out: &mpsc::Sender<(u64, SourceMessage)>) {
    // Stream offset per sensor, as a live source counts it.
    let mut offsets: std::collections::BTreeMap<String, u64> = std::collections::BTreeMap::new();
    let (mut skipped, mut first_skipped) = (0u64, None);
    for item in reader.by_ref() {
        let message = match item {
            Ok(m) => m,
            Err(e) => {
                // A cut-off recording: everything before the cut has been replayed.
                tracing::warn!("replay: {e}");
                break;
            }
        };
        let topic = message.topic();
        let is_raw = topic.starts_with(seafuse_log::RAW_PREFIX);
        if !is_raw && topic != EVENTS_TOPIC {
            continue;
        }
        let decoded = match message.decode() {
            Ok(d) => d,
            Err(e) => {
                skipped += 1;
                first_skipped.get_or_insert_with(|| e.to_string());
                continue;
            }
        };
        let msg = match decoded {
            seafuse_log::Decoded::Raw(raw) if is_raw => {
                let offset = offsets.entry(raw.sensor.clone()).or_insert(0u64);
                let chunk = RawChunk {
                    sensor: raw.sensor.as_str().into(),
                    rx: RxTime { mono_ns: raw.rx_mono_ns.unwrap_or(0), utc_ns: raw.rx_utc_ns },
                    offset: *offset,
                    bytes: raw.bytes.into(),
                };
                *offset += chunk.bytes.len() as u64;
                SourceMessage::Chunk(chunk)
            }
            // Events replay does not reproduce (reconnect attempts) are left out.
            seafuse_log::Decoded::Json(v) if !is_raw => {
                let Some(event) = event_from_json(&v) else { continue };
                event
            }
            _ => continue,
        };
        if out.blocking_send((message.log_time, msg)).is_err() {
            return;
        }
    }
    if let Some(first) = first_skipped {
        tracing::warn!(
            "replay: {skipped} messages did not decode and were skipped; the first: {first}"
        );
    }
}

pub(crate) fn event_to_json(e: &SourceEventRecord) -> serde_json::Value {
    json!({"sensor": &*e.sensor, "rx_utc_ns": e.at.utc_ns, "rx_mono_ns": e.at.mono_ns, "event": e.event})
}

fn event_from_json(v: &serde_json::Value) -> Option<SourceMessage> {
    let sensor = v.get("sensor")?.as_str()?;
    let at =
        RxTime { utc_ns: v.get("rx_utc_ns")?.as_i64()?, mono_ns: v.get("rx_mono_ns")?.as_u64()? };
    let e = v.get("event")?;
    let event = match e.get("event")?.as_str()? {
        "connected" => SourceEvent::Connected { peer: e.get("peer")?.as_str()?.to_string() },
        "disconnected" => {
            SourceEvent::Disconnected { reason: e.get("reason")?.as_str()?.to_string() }
        }
        "end_of_stream" => SourceEvent::EndOfStream,
        _ => return None,
    };
    Some(SourceMessage::Event(SourceEventRecord { sensor: sensor.into(), at, event }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use seafuse_drivers::transport::SourceExit;

    /// More messages than the read-ahead queue holds, so the reading
    /// thread waits on the paced side at least once.
    fn recording(dir: &std::path::Path) -> std::path::PathBuf {
        let config = seafuse_config::LogConfig {
            dir: dir.to_path_buf(),
            min_free_mib: 0,
            ..Default::default()
        };
        let mut w = seafuse_log::LogWriter::create(&config, "gavia").unwrap();
        for i in 0..(3 * READ_AHEAD as i64) {
            w.write_raw("nav", 1_000 + i, format!("line {i}\n").as_bytes()).unwrap();
        }
        let file = w.current_file().unwrap().to_path_buf();
        w.finish().unwrap();
        file
    }

    #[tokio::test(flavor = "current_thread")]
    async fn replays_every_raw_chunk_in_order_through_the_reading_thread() {
        let dir = tempfile::tempdir().unwrap();
        let reader = LogReader::open(&recording(dir.path())).unwrap();
        let (tx, mut rx) = mpsc::channel(4);
        let (_stop_tx, stop) = watch::channel(false);
        let task = tokio::spawn(replay(reader, None, tx, stop));
        let mut offset = 0;
        for i in 0..3 * READ_AHEAD {
            let Some(SourceMessage::Chunk(c)) = rx.recv().await else { panic!("message {i}") };
            assert_eq!(&c.bytes[..], format!("line {i}\n").as_bytes());
            assert_eq!(c.offset, offset);
            offset += c.bytes.len() as u64;
        }
        assert!(rx.recv().await.is_none());
        assert!(matches!(task.await.unwrap(), SourceExit::EndOfStream));
    }

    #[tokio::test(flavor = "current_thread")]
    async fn stops_on_request_with_the_recording_unread() {
        let dir = tempfile::tempdir().unwrap();
        let reader = LogReader::open(&recording(dir.path())).unwrap();
        let (tx, _rx) = mpsc::channel(4);
        let (stop_tx, stop) = watch::channel(false);
        stop_tx.send(true).unwrap();
        assert!(matches!(replay(reader, None, tx, stop).await, SourceExit::Shutdown));
    }
}
