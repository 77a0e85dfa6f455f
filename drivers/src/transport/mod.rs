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
//! line overruns, which the parser sees as garbage and counts). Two drops,
//! both counted in `dropped_chunks`: at shutdown, a chunk still blocked
//! [`SHUTDOWN_GRACE`] after the signal is abandoned; and a UDP source,
//! which has no sender to slow down, drops a datagram its full queue has
//! no room for rather than wait and let the socket buffer overflow unseen.

mod backoff;
#[cfg(feature = "io")]
mod file;
#[cfg(feature = "io")]
mod outlet;
#[cfg(feature = "io")]
mod reconnect;
#[cfg(feature = "io")]
mod serial;
#[cfg(feature = "io")]
mod tcp;
#[cfg(feature = "io")]
mod udp;

pub use backoff::Backoff;
#[cfg(feature = "io")]
pub use file::{FileSource, FileSourceError, Pacing};
#[cfg(feature = "io")]
pub use outlet::{Outlet, ShutdownWatch, shutdown_signalled};
#[cfg(feature = "io")]
pub(crate) use outlet::{PumpEnd, pump, sleep_or_shutdown};
#[cfg(feature = "io")]
pub use serial::{SerialError, SerialSource, serial_builder};
#[cfg(feature = "io")]
pub use tcp::TcpSource;
#[cfg(feature = "io")]
pub use udp::{UdpBindError, UdpSource};

use crate::RxTime;
use bytes::Bytes;
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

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
    rejected_datagrams: AtomicU64,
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
    /// Chunks abandoned: at shutdown, or (UDP) over the source's queue bound.
    pub dropped_chunks: u64,
    /// UDP datagrams from senders not in the sensor's `allow` list.
    pub rejected_datagrams: u64,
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
            rejected_datagrams: self.rejected_datagrams.load(Ordering::Relaxed),
            connected: self.connected.load(Ordering::Relaxed),
            last_error: self.last_error.lock().map(|e| e.clone()).unwrap_or(None),
        }
    }

    /// Counters now.
    pub fn snapshot_now(&self) -> SourceStatsSnapshot {
        self.snapshot(crate::rx::monotonic_ns())
    }

    #[cfg(feature = "io")]
    pub(crate) fn record_rx(&self, rx: RxTime, len: usize) {
        self.bytes.fetch_add(len as u64, Ordering::Relaxed);
        self.chunks.fetch_add(1, Ordering::Relaxed);
        self.last_rx_mono_ns.store(rx.mono_ns.max(1), Ordering::Relaxed);
    }

    #[cfg(feature = "io")]
    pub(crate) fn record_connected(&self) {
        if self.connects.fetch_add(1, Ordering::Relaxed) > 0 {
            self.reconnects.fetch_add(1, Ordering::Relaxed);
        }
        self.connected.store(true, Ordering::Relaxed);
    }

    #[cfg(feature = "io")]
    pub(crate) fn record_disconnected(&self) {
        self.connected.store(false, Ordering::Relaxed);
    }

    #[cfg(feature = "io")]
    pub(crate) fn record_open_failure(&self, reason: &str) {
        self.open_failures.fetch_add(1, Ordering::Relaxed);
        self.set_error(reason);
    }

    #[cfg(feature = "io")]
    pub(crate) fn record_io_error(&self, reason: &str) {
        self.io_errors.fetch_add(1, Ordering::Relaxed);
        self.set_error(reason);
    }

    #[cfg(feature = "io")]
    pub(crate) fn record_dropped(&self) {
        self.dropped_chunks.fetch_add(1, Ordering::Relaxed);
    }

    #[cfg(feature = "io")]
    pub(crate) fn record_rejected(&self) {
        self.rejected_datagrams.fetch_add(1, Ordering::Relaxed);
    }

    #[cfg(feature = "io")]
    fn set_error(&self, reason: &str) {
        if let Ok(mut e) = self.last_error.lock() {
            *e = Some(reason.to_string());
        }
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

/// Default read size for stream sources: big enough for a 7k ping burst in
/// a few reads, small enough that a chunk's rx time is close to its bytes'.
pub const DEFAULT_READ_SIZE: usize = 64 * 1024;

/// Seconds from config to a `Duration`, clamped to something sane so a
/// NaN or negative value (which validation rejects anyway) cannot panic.
#[cfg(feature = "io")]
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
}
