//! Transports: move raw sensor bytes from the operating system into the
//! pipeline, one async task per source. Nothing here decodes: record
//! reassembly belongs to the parsers, which are fed [`RawChunk`]s in order.
//!
//! Every source:
//! - delivers [`SourceMessage`]s (chunks and connection events, in the order
//!   they happened) into a bounded `tokio::sync::mpsc::Sender`;
//! - publishes counters in a shared [`SourceStats`] (atomics, readable from
//!   the health socket without touching the data path), so a stalled sensor
//!   shows as a growing `last_rx_age_s`, never as a hang;
//! - stops when its [`ShutdownWatch`] turns `true` (or its sender is
//!   dropped), the pingora `BackgroundService` pattern;
//! - never panics on I/O errors: they become events, counters and retries.
//!
//! Backpressure, common to every source: raw data is never dropped before it
//! is logged, so a source whose consumer is full *awaits* (and stops reading
//! its device; the kernel buffers, then the sender's own flow control or the
//! line overruns, which the parser sees as garbage and counts). The only
//! drop is at shutdown: a chunk still blocked [`SHUTDOWN_GRACE`] after the
//! shutdown signal is abandoned and counted in `dropped_chunks`.

mod backoff;
mod file;
mod reconnect;
mod serial;
mod tcp;
mod udp;

pub use backoff::Backoff;
pub use file::{FileSource, FileSourceError, Pacing};
pub use serial::{SerialError, SerialSource, serial_builder};
pub use tcp::TcpSource;
pub use udp::{UdpBindError, UdpSource};

use crate::RxTime;
use bytes::Bytes;
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;
use tokio::sync::{mpsc, watch};

/// Shutdown signal for every source: `true` (or a dropped sender) means stop.
pub type ShutdownWatch = watch::Receiver<bool>;

/// How long a source keeps trying to hand over a chunk after shutdown was
/// signalled, so a draining pipeline still gets the last bytes.
pub const SHUTDOWN_GRACE: Duration = Duration::from_secs(1);

/// Bytes as they came from one source, with the host time they arrived.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawChunk {
    /// Sensor name from the config (`/raw/<sensor>` in the log).
    pub sensor: Arc<str>,
    /// Host receive time: taken when the read returned, i.e. as close after
    /// the first byte's arrival as the OS lets us see it.
    pub rx: RxTime,
    /// Offset of the first byte in this source's stream since the source
    /// started (across reconnects), for error messages.
    pub offset: u64,
    pub bytes: Bytes,
}

/// Something that happened to a source's connection.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum SourceEvent {
    /// Device opened / connection established; `peer` names it.
    Connected { peer: String },
    /// The connection ended. Every byte read before it has been delivered
    /// ahead of this event; a decoder must drop its partial record here.
    Disconnected { reason: String },
    /// Opening/connecting failed or the link was lost; next try after `delay_ms`.
    Reconnecting { attempt: u32, delay_ms: u64, reason: String },
    /// A finite source (file) reached its end.
    EndOfStream,
}

/// A [`SourceEvent`] with its sensor and time.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SourceEventRecord {
    pub sensor: Arc<str>,
    pub at: RxTime,
    pub event: SourceEvent,
}

/// What a source sends: its bytes and its connection events, in order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SourceMessage {
    Chunk(RawChunk),
    Event(SourceEventRecord),
}

/// Per-source counters, shared between the source task (writer) and the
/// health reporter (reader). Relaxed atomics: each counter is independent
/// and a snapshot a few nanoseconds stale is fine for health.
#[derive(Debug, Default)]
pub struct SourceStats {
    bytes: AtomicU64,
    chunks: AtomicU64,
    /// `CLOCK_MONOTONIC` ns of the last chunk; 0 = nothing yet.
    last_rx_mono_ns: AtomicU64,
    connects: AtomicU64,
    reconnects: AtomicU64,
    open_failures: AtomicU64,
    io_errors: AtomicU64,
    dropped_chunks: AtomicU64,
    connected: AtomicBool,
    /// Last error text; written only on errors, never on the data path.
    last_error: Mutex<Option<String>>,
}

/// A copy of [`SourceStats`] at one instant, for health reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SourceStatsSnapshot {
    pub bytes: u64,
    pub chunks: u64,
    /// Seconds since the last chunk; `None` before the first one.
    pub last_rx_age_s: Option<f64>,
    /// Successful opens/connections, the first included.
    pub connects: u64,
    /// Successful re-opens after a loss (connects - 1, once connected).
    pub reconnects: u64,
    pub open_failures: u64,
    pub io_errors: u64,
    pub dropped_chunks: u64,
    pub connected: bool,
    pub last_error: Option<String>,
}

impl SourceStats {
    pub fn new() -> Arc<Self> {
        Arc::new(Self::default())
    }

    /// Counters as of `now_mono_ns` (`crate::rx::monotonic_ns()` live).
    pub fn snapshot(&self, now_mono_ns: u64) -> SourceStatsSnapshot {
        let last = self.last_rx_mono_ns.load(Ordering::Relaxed);
        SourceStatsSnapshot {
            bytes: self.bytes.load(Ordering::Relaxed),
            chunks: self.chunks.load(Ordering::Relaxed),
            last_rx_age_s: (last != 0).then(|| now_mono_ns.saturating_sub(last) as f64 * 1e-9),
            connects: self.connects.load(Ordering::Relaxed),
            reconnects: self.reconnects.load(Ordering::Relaxed),
            open_failures: self.open_failures.load(Ordering::Relaxed),
            io_errors: self.io_errors.load(Ordering::Relaxed),
            dropped_chunks: self.dropped_chunks.load(Ordering::Relaxed),
            connected: self.connected.load(Ordering::Relaxed),
            last_error: self.last_error.lock().map(|e| e.clone()).unwrap_or(None),
        }
    }

    /// Counters now.
    pub fn snapshot_now(&self) -> SourceStatsSnapshot {
        self.snapshot(crate::rx::monotonic_ns())
    }

    pub(crate) fn record_rx(&self, rx: RxTime, len: usize) {
        self.bytes.fetch_add(len as u64, Ordering::Relaxed);
        self.chunks.fetch_add(1, Ordering::Relaxed);
        self.last_rx_mono_ns.store(rx.mono_ns.max(1), Ordering::Relaxed);
    }

    pub(crate) fn record_connected(&self) {
        if self.connects.fetch_add(1, Ordering::Relaxed) > 0 {
            self.reconnects.fetch_add(1, Ordering::Relaxed);
        }
        self.connected.store(true, Ordering::Relaxed);
    }

    pub(crate) fn record_disconnected(&self) {
        self.connected.store(false, Ordering::Relaxed);
    }

    pub(crate) fn record_open_failure(&self, reason: &str) {
        self.open_failures.fetch_add(1, Ordering::Relaxed);
        self.set_error(reason);
    }

    pub(crate) fn record_io_error(&self, reason: &str) {
        self.io_errors.fetch_add(1, Ordering::Relaxed);
        self.set_error(reason);
    }

    pub(crate) fn record_dropped(&self) {
        self.dropped_chunks.fetch_add(1, Ordering::Relaxed);
    }

    fn set_error(&self, reason: &str) {
        if let Ok(mut e) = self.last_error.lock() {
            *e = Some(reason.to_string());
        }
    }
}

/// Resolves once shutdown is signalled or the signal's sender is gone.
pub async fn shutdown_signalled(shutdown: &mut ShutdownWatch) {
    // `wait_for` errs when the sender is dropped: nobody can tell us to keep
    // going any more, so that is a shutdown too.
    let _ = shutdown.wait_for(|stop| *stop).await;
}

/// Sleeps `delay` unless shutdown comes first; `true` if shutdown came.
pub(crate) async fn sleep_or_shutdown(delay: Duration, shutdown: &mut ShutdownWatch) -> bool {
    tokio::select! {
        _ = tokio::time::sleep(delay) => false,
        _ = shutdown_signalled(shutdown) => true,
    }
}

/// Why a source stopped handing over messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    /// Shutdown was signalled.
    Shutdown,
    /// The receiving end of the channel is gone; nothing to deliver to.
    Closed,
}

/// How a source task ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceExit {
    Shutdown,
    ReceiverClosed,
    /// A finite source delivered everything.
    EndOfStream,
}

impl From<Stop> for SourceExit {
    fn from(s: Stop) -> Self {
        match s {
            Stop::Shutdown => SourceExit::Shutdown,
            Stop::Closed => SourceExit::ReceiverClosed,
        }
    }
}

/// The sending side shared by every source: stamps, counts and delivers.
#[derive(Debug, Clone)]
pub struct Outlet {
    sensor: Arc<str>,
    tx: mpsc::Sender<SourceMessage>,
    stats: Arc<SourceStats>,
    offset: u64,
    /// The consumer already let a shutdown grace expire: it is not draining,
    /// so later messages do not wait for it again.
    gave_up: bool,
}

impl Outlet {
    pub fn new(sensor: Arc<str>, tx: mpsc::Sender<SourceMessage>, stats: Arc<SourceStats>) -> Self {
        Self { sensor, tx, stats, offset: 0, gave_up: false }
    }

    pub fn sensor(&self) -> &Arc<str> {
        &self.sensor
    }

    pub fn stats(&self) -> &Arc<SourceStats> {
        &self.stats
    }

    /// Counts and delivers bytes received at `rx`; awaits when the consumer
    /// is full (see the module's backpressure policy).
    pub async fn chunk(
        &mut self,
        rx: RxTime,
        bytes: Bytes,
        shutdown: &mut ShutdownWatch,
    ) -> Result<(), Stop> {
        if bytes.is_empty() {
            return Ok(());
        }
        self.stats.record_rx(rx, bytes.len());
        let offset = self.offset;
        self.offset = self.offset.saturating_add(bytes.len() as u64);
        let msg = SourceMessage::Chunk(RawChunk { sensor: self.sensor.clone(), rx, offset, bytes });
        self.deliver(msg, shutdown, true).await
    }

    /// Delivers a connection event (also reflected in the counters).
    pub async fn event(
        &mut self,
        event: SourceEvent,
        shutdown: &mut ShutdownWatch,
    ) -> Result<(), Stop> {
        match &event {
            SourceEvent::Connected { .. } => self.stats.record_connected(),
            SourceEvent::Disconnected { .. } | SourceEvent::EndOfStream => {
                self.stats.record_disconnected()
            }
            SourceEvent::Reconnecting { .. } => {}
        }
        let msg = SourceMessage::Event(SourceEventRecord {
            sensor: self.sensor.clone(),
            at: RxTime::now(),
            event,
        });
        self.deliver(msg, shutdown, false).await
    }

    async fn deliver(
        &mut self,
        msg: SourceMessage,
        shutdown: &mut ShutdownWatch,
        is_data: bool,
    ) -> Result<(), Stop> {
        // Fast path: no await at all while the consumer keeps up.
        let msg = match self.tx.try_send(msg) {
            Ok(()) => return Ok(()),
            Err(mpsc::error::TrySendError::Closed(_)) => return Err(Stop::Closed),
            Err(mpsc::error::TrySendError::Full(_)) if self.gave_up => {
                if is_data {
                    self.stats.record_dropped();
                }
                return Err(Stop::Shutdown);
            }
            Err(mpsc::error::TrySendError::Full(msg)) => msg,
        };
        let stopping = *shutdown.borrow();
        if !stopping {
            let permit = tokio::select! {
                p = self.tx.reserve() => Some(p),
                _ = shutdown_signalled(shutdown) => None,
            };
            match permit {
                Some(Ok(permit)) => {
                    permit.send(msg);
                    return Ok(());
                }
                Some(Err(_)) => return Err(Stop::Closed),
                None => {}
            }
        }
        // Shutting down with a full consumer: give it a bounded grace.
        match self.tx.send_timeout(msg, SHUTDOWN_GRACE).await {
            Ok(()) => Ok(()),
            Err(mpsc::error::SendTimeoutError::Closed(_)) => Err(Stop::Closed),
            Err(mpsc::error::SendTimeoutError::Timeout(_)) => {
                self.gave_up = true;
                if is_data {
                    self.stats.record_dropped();
                }
                Err(Stop::Shutdown)
            }
        }
    }
}

/// How a byte-stream read loop ended.
#[derive(Debug)]
pub(crate) enum PumpEnd {
    Eof,
    Error(std::io::Error),
    Stop(Stop),
}

/// Reads `reader` until EOF, error or shutdown, delivering every byte read.
pub(crate) async fn pump<R>(
    reader: &mut R,
    outlet: &mut Outlet,
    shutdown: &mut ShutdownWatch,
    read_size: usize,
) -> PumpEnd
where
    R: tokio::io::AsyncRead + Unpin,
{
    use tokio::io::AsyncReadExt;
    let mut buf = bytes::BytesMut::with_capacity(read_size);
    loop {
        // `split` leaves only the unused capacity behind; with none left a
        // read would return 0 and look like EOF.
        if buf.capacity() < (read_size / 4).max(1) {
            buf.reserve(read_size);
        }
        let read = tokio::select! {
            r = reader.read_buf(&mut buf) => r,
            _ = shutdown_signalled(shutdown) => return PumpEnd::Stop(Stop::Shutdown),
        };
        let rx = RxTime::now();
        match read {
            Ok(0) => return PumpEnd::Eof,
            Ok(_) => {
                let bytes = buf.split().freeze();
                if let Err(stop) = outlet.chunk(rx, bytes, shutdown).await {
                    return PumpEnd::Stop(stop);
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return PumpEnd::Error(e),
        }
    }
}

/// Default read size for stream sources: big enough for a 7k ping burst in
/// a few reads, small enough that a chunk's rx time is close to its bytes'.
pub const DEFAULT_READ_SIZE: usize = 64 * 1024;

/// Seconds from config to a `Duration`, clamped to something sane so a
/// NaN or negative value (which validation rejects anyway) cannot panic.
pub(crate) fn secs(s: f64) -> Duration {
    if s.is_finite() && s > 0.0 {
        Duration::from_secs_f64(s.min(3600.0))
    } else {
        Duration::from_millis(100)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn age_is_none_before_first_chunk_and_grows_after() {
        let s = SourceStats::new();
        assert_eq!(s.snapshot(5_000_000_000).last_rx_age_s, None);
        s.record_rx(RxTime { mono_ns: 1_000_000_000, utc_ns: 0 }, 10);
        let snap = s.snapshot(3_500_000_000);
        assert_eq!(snap.bytes, 10);
        assert_eq!(snap.chunks, 1);
        assert!((snap.last_rx_age_s.unwrap() - 2.5).abs() < 1e-9);
    }

    #[test]
    fn reconnects_count_connections_after_the_first() {
        let s = SourceStats::new();
        s.record_connected();
        assert_eq!(s.snapshot(0).reconnects, 0);
        s.record_disconnected();
        assert!(!s.snapshot(0).connected);
        s.record_connected();
        s.record_connected();
        let snap = s.snapshot(0);
        assert_eq!((snap.connects, snap.reconnects, snap.connected), (3, 2, true));
    }

    #[tokio::test]
    async fn full_consumer_at_shutdown_drops_and_counts_after_grace() {
        tokio::time::pause();
        let (tx, _rx_keep) = mpsc::channel(1);
        let stats = SourceStats::new();
        let mut outlet = Outlet::new("x".into(), tx, stats.clone());
        let (stop_tx, mut stop) = watch::channel(false);
        outlet.chunk(RxTime::now(), Bytes::from_static(b"a"), &mut stop).await.unwrap();
        stop_tx.send(true).unwrap();
        let r = outlet.chunk(RxTime::now(), Bytes::from_static(b"b"), &mut stop).await;
        assert_eq!(r, Err(Stop::Shutdown));
        assert_eq!(stats.snapshot(0).dropped_chunks, 1);
    }

    #[test]
    fn events_serialise_tagged_and_back() {
        let e = SourceEvent::Reconnecting { attempt: 2, delay_ms: 200, reason: "refused".into() };
        let text = serde_json::to_string(&e).unwrap();
        assert_eq!(
            text,
            r#"{"event":"reconnecting","attempt":2,"delay_ms":200,"reason":"refused"}"#
        );
        assert_eq!(serde_json::from_str::<SourceEvent>(&text).unwrap(), e);
    }

    #[tokio::test]
    async fn offsets_run_on_across_chunks() {
        let (tx, mut rx) = mpsc::channel(8);
        let mut outlet = Outlet::new("x".into(), tx, SourceStats::new());
        let (_stop_tx, mut stop) = watch::channel(false);
        outlet.chunk(RxTime::now(), Bytes::from_static(b"abc"), &mut stop).await.unwrap();
        outlet.chunk(RxTime::now(), Bytes::from_static(b"de"), &mut stop).await.unwrap();
        let mut offsets = Vec::new();
        while let Ok(SourceMessage::Chunk(c)) = rx.try_recv() {
            offsets.push(c.offset);
        }
        assert_eq!(offsets, vec![0, 3]);
    }
}
