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

pub(crate) async fn replay(
    mut reader: LogReader,
    speed: Option<f64>,
    tx: mpsc::Sender<SourceMessage>,
    mut stop: watch::Receiver<bool>,
) -> seafuse_drivers::transport::SourceExit {
    use seafuse_drivers::transport::SourceExit;
    let start = Instant::now();
    let mut first_log_time = None;
    // Stream offset per sensor, as a live source counts it.
    let mut offsets: std::collections::BTreeMap<String, u64> = std::collections::BTreeMap::new();
    for item in reader.by_ref() {
        if *stop.borrow_and_update() {
            return SourceExit::Shutdown;
        }
        let message = match item {
            Ok(m) => m,
            Err(e) => {
                // A cut-off recording: everything before the cut has been replayed.
                tracing::warn!("replay: {e}");
                break;
            }
        };
        let topic = message.topic().to_string();
        let is_raw = topic.starts_with(seafuse_log::RAW_PREFIX);
        if !is_raw && topic != EVENTS_TOPIC {
            continue;
        }
        if let Some(speed) = speed.filter(|s| *s > 0.0) {
            let t0 = *first_log_time.get_or_insert(message.log_time);
            let due = Duration::from_nanos(message.log_time.saturating_sub(t0)).div_f64(speed);
            tokio::time::sleep_until((start + due).into()).await;
        }
        let msg = if is_raw {
            let Ok(seafuse_log::Decoded::Raw(raw)) = message.decode() else { continue };
            let offset = offsets.entry(raw.sensor.clone()).or_insert(0u64);
            let chunk = RawChunk {
                sensor: raw.sensor.as_str().into(),
                rx: RxTime { mono_ns: raw.rx_mono_ns.unwrap_or(0), utc_ns: raw.rx_utc_ns },
                offset: *offset,
                bytes: raw.bytes.into(),
            };
            *offset += chunk.bytes.len() as u64;
            SourceMessage::Chunk(chunk)
        } else {
            let Ok(seafuse_log::Decoded::Json(v)) = message.decode() else { continue };
            let Some(event) = event_from_json(&v) else { continue };
            event
        };
        if tx.send(msg).await.is_err() {
            return SourceExit::ReceiverClosed;
        }
    }
    SourceExit::EndOfStream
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
