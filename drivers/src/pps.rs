//! PPS edges from the Linux PPS API (`/dev/ppsN`, `PPS_FETCH` ioctl).
//!
//! Three parts: [`PpsDevice`], a small safe wrapper around the ioctl;
//! [`PpsEdgeFilter`], the pure rule deciding which fetched edges are new
//! (what chrony's `refclock_pps.c` does); and [`PpsSource`], a dedicated
//! std thread doing the blocking fetch and forwarding accepted edges.
//!
//! Why not the `pps-time` crate: it is small and from a maintained project
//! (pendulum / ntpd-rs), but it hard-codes the ioctl numbers for 64-bit
//! targets and exposes bindgen structs; the part we need is ~60 lines, and
//! here the request number is derived from the struct layout and the layout
//! is checked in tests.

use crate::RxTime;
use crate::transport::RawChunk;
#[cfg(feature = "io")]
use crate::transport::{Backoff, SourceEvent, SourceEventRecord, SourceMessage, SourceStats};
#[cfg(feature = "io")]
use bytes::Bytes;
#[cfg(feature = "io")]
use seafuse_config::PpsConfig;
use serde::Serialize;
use std::fs::File;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
#[cfg(feature = "io")]
use std::sync::Arc;
use std::time::Duration;
#[cfg(feature = "io")]
use tokio::sync::{mpsc, watch};

/// `struct pps_ktime` from `<linux/pps.h>`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
struct PpsKTime {
    sec: i64,
    nsec: i32,
    flags: u32,
}

/// `struct pps_kinfo`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
struct PpsKInfo {
    assert_sequence: u32,
    clear_sequence: u32,
    assert_tu: PpsKTime,
    clear_tu: PpsKTime,
    current_mode: i32,
}

/// `struct pps_fdata`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
struct PpsFData {
    info: PpsKInfo,
    timeout: PpsKTime,
}

/// `PPS_TIME_INVALID`: in a fetch timeout, "wait forever".
#[cfg(test)]
const PPS_TIME_INVALID: u32 = 1 << 0;

/// `_IOWR('p', 0xa4, struct pps_fdata *)`. The kernel header encodes the
/// size of a *pointer* (8 on 64-bit), not of the struct: a classic trap.
const PPS_FETCH: libc::c_ulong = {
    const IOC_READ_WRITE: libc::c_ulong = 3;
    let size = std::mem::size_of::<*mut PpsFData>() as libc::c_ulong;
    (IOC_READ_WRITE << 30) | (size << 16) | ((b'p' as libc::c_ulong) << 8) | 0xa4
};

/// PPS device errors, each naming the device.
#[derive(Debug, thiserror::Error)]
pub enum PpsError {
    #[error("PPS device {}: cannot open: {source}", device.display())]
    Open { device: PathBuf, source: std::io::Error },
    #[error("PPS device {}: PPS_FETCH failed: {source}{hint}", device.display())]
    Fetch { device: PathBuf, source: std::io::Error, hint: &'static str },
    #[error("PPS device {}: no edge within {timeout:?}", device.display())]
    Timeout { device: PathBuf, timeout: Duration },
}

/// One raw fetch result: the latest assert edge the kernel holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PpsFetch {
    pub sequence: u32,
    /// Assert timestamp on the host's `CLOCK_REALTIME`, ns since the epoch.
    pub assert_ns: i64,
}

/// An open `/dev/ppsN`.
#[derive(Debug)]
pub struct PpsDevice {
    file: File,
    path: PathBuf,
}

impl PpsDevice {
    pub fn open(path: &Path) -> Result<Self, PpsError> {
        let file = File::open(path)
            .map_err(|source| PpsError::Open { device: path.to_path_buf(), source })?;
        Ok(Self { file, path: path.to_path_buf() })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Waits up to `timeout` for the next assert edge (the device must
    /// support `PPS_CANWAIT`, as every in-tree GPIO/serial PPS client does).
    pub fn fetch(&self, timeout: Duration) -> Result<PpsFetch, PpsError> {
        let mut data = PpsFData {
            timeout: PpsKTime {
                sec: i64::try_from(timeout.as_secs()).unwrap_or(i64::MAX),
                nsec: i32::try_from(timeout.subsec_nanos()).unwrap_or(0),
                flags: 0,
            },
            ..PpsFData::default()
        };
        // SAFETY: PPS_FETCH reads and writes exactly one `struct pps_fdata`,
        // whose layout `PpsFData` reproduces (checked in tests); `data`
        // lives across the call and the fd is open.
        let rc = unsafe { libc::ioctl(self.file.as_raw_fd(), PPS_FETCH, &mut data) };
        if rc != 0 {
            let source = std::io::Error::last_os_error();
            if source.raw_os_error() == Some(libc::ETIMEDOUT) {
                return Err(PpsError::Timeout { device: self.path.clone(), timeout });
            }
            let hint = match source.raw_os_error() {
                Some(libc::ENOTTY) | Some(libc::EINVAL) => " (is this a PPS device?)",
                Some(libc::EOPNOTSUPP) => " (the PPS client cannot wait for edges)",
                _ => "",
            };
            return Err(PpsError::Fetch { device: self.path.clone(), source, hint });
        }
        let t = data.info.assert_tu;
        let assert_ns = t.sec.saturating_mul(1_000_000_000).saturating_add(i64::from(t.nsec));
        Ok(PpsFetch { sequence: data.info.assert_sequence, assert_ns })
    }
}

/// An accepted PPS assert edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct PpsEdge {
    /// Kernel assert timestamp, host `CLOCK_REALTIME` ns since the epoch.
    pub host_utc_ns: i64,
    pub sequence: u32,
    /// When the fetch returned to us (user-space latency is `received - assert`).
    pub received: RxTime,
}

/// Counts of what the filter saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct PpsFilterCounts {
    pub accepted: u64,
    /// Same sequence as the previous edge: no new pulse since last fetch.
    pub repeated: u64,
    /// Zero timestamp: the kernel has no edge yet.
    pub zero: u64,
}

/// chrony's rule: an edge with the same sequence as the last one seen, or a
/// zero timestamp, is not a new pulse and is ignored (and counted).
#[derive(Debug, Clone, Default)]
pub struct PpsEdgeFilter {
    last_sequence: Option<u32>,
    counts: PpsFilterCounts,
}

impl PpsEdgeFilter {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn accept(&mut self, fetch: PpsFetch, received: RxTime) -> Option<PpsEdge> {
        if fetch.assert_ns == 0 {
            self.counts.zero += 1;
            return None;
        }
        if self.last_sequence == Some(fetch.sequence) {
            self.counts.repeated += 1;
            return None;
        }
        self.last_sequence = Some(fetch.sequence);
        self.counts.accepted += 1;
        Some(PpsEdge { host_utc_ns: fetch.assert_ns, sequence: fetch.sequence, received })
    }

    pub fn counts(&self) -> PpsFilterCounts {
        self.counts
    }
}

/// How often the fetch thread wakes without an edge to check for shutdown;
/// also the granularity at which a lost PPS shows as a growing stale age.
pub const FETCH_TIMEOUT: Duration = Duration::from_millis(1500);

/// Runs the blocking fetch loop on its own std thread.
///
/// Backpressure: edges are sent with `blocking_send` (one per second; the
/// thread waits rather than drop, and at shutdown a full channel holds the
/// thread until the consumer drains or drops its receiver). If the device cannot be opened or fails,
/// the error is recorded in the stats and the device reopened on a backoff
/// (0.5 s doubling to 10 s) until shutdown.
#[cfg(feature = "io")]
#[derive(Debug)]
pub struct PpsSource {
    name: Arc<str>,
    device: PathBuf,
    stats: Arc<SourceStats>,
}

#[cfg(feature = "io")]
impl PpsSource {
    pub fn new(config: &PpsConfig) -> Self {
        Self {
            name: config.name.as_str().into(),
            device: config.device.clone(),
            stats: SourceStats::new(),
        }
    }

    pub fn name(&self) -> &Arc<str> {
        &self.name
    }

    /// `chunks` counts accepted edges; `connected` means the device is open.
    pub fn stats(&self) -> Arc<SourceStats> {
        self.stats.clone()
    }

    /// Starts the thread; it ends on shutdown (within [`FETCH_TIMEOUT`]) or
    /// when the receiver is dropped, returning the filter's counts.
    pub fn spawn(
        self,
        tx: mpsc::Sender<PpsEdge>,
        shutdown: watch::Receiver<bool>,
    ) -> std::io::Result<std::thread::JoinHandle<PpsFilterCounts>> {
        std::thread::Builder::new().name(format!("pps-{}", self.name)).spawn(move || {
            self.run_blocking(shutdown, 1, |emit| match emit {
                Emit::Edge(edge) => tx.blocking_send(edge).is_ok(),
                Emit::Event(_) => true,
            })
        })
    }

    /// Like [`Self::spawn`], but into the raw stream every other source
    /// uses: each accepted edge is one [`RawChunk`] holding a
    /// [`PpsEdge::to_record`] (received time = chunk rx time), and the
    /// device's open/lost/retry are [`SourceEvent`]s. So PPS is logged under
    /// `/raw/<name>` and replayed exactly like bytes from a port.
    pub fn spawn_raw(
        self,
        tx: mpsc::Sender<SourceMessage>,
        shutdown: watch::Receiver<bool>,
    ) -> std::io::Result<std::thread::JoinHandle<PpsFilterCounts>> {
        let sensor = self.name.clone();
        let mut offset: u64 = 0;
        std::thread::Builder::new().name(format!("pps-{}", self.name)).spawn(move || {
            self.run_blocking(shutdown, PPS_RECORD_LEN, |emit| {
                let msg = match emit {
                    Emit::Edge(edge) => {
                        let chunk = RawChunk {
                            sensor: sensor.clone(),
                            rx: edge.received,
                            offset,
                            bytes: Bytes::copy_from_slice(&edge.to_record()),
                        };
                        offset += PPS_RECORD_LEN as u64;
                        SourceMessage::Chunk(chunk)
                    }
                    Emit::Event(event) => SourceMessage::Event(SourceEventRecord {
                        sensor: sensor.clone(),
                        at: RxTime::now(),
                        event,
                    }),
                };
                tx.blocking_send(msg).is_ok()
            })
        })
    }

    /// The fetch loop; `emit` returns `false` when nobody listens any more.
    fn run_blocking(
        self,
        shutdown: watch::Receiver<bool>,
        record_len: usize,
        mut emit: impl FnMut(Emit) -> bool,
    ) -> PpsFilterCounts {
        let stop = || *shutdown.borrow() || shutdown.has_changed().is_err();
        let mut filter = PpsEdgeFilter::new();
        let mut backoff = Backoff::new(Duration::from_millis(500), Duration::from_secs(10));
        let retry = |backoff: &mut Backoff, reason: String, emit: &mut dyn FnMut(Emit) -> bool| {
            let delay = backoff.next_delay();
            let event = SourceEvent::Reconnecting {
                attempt: backoff.attempt(),
                delay_ms: u64::try_from(delay.as_millis()).unwrap_or(u64::MAX),
                reason,
            };
            let listening = emit(Emit::Event(event));
            sleep_unless(delay, &stop);
            listening
        };
        while !stop() {
            let device = match PpsDevice::open(&self.device) {
                Ok(d) => d,
                Err(e) => {
                    tracing::warn!(sensor = %self.name, error = %e, "PPS unavailable");
                    self.stats.record_open_failure(&e.to_string());
                    if !retry(&mut backoff, e.to_string(), &mut emit) {
                        return filter.counts();
                    }
                    continue;
                }
            };
            self.stats.record_connected();
            let peer = self.device.display().to_string();
            if !emit(Emit::Event(SourceEvent::Connected { peer })) {
                return filter.counts();
            }
            loop {
                if stop() {
                    return filter.counts();
                }
                match device.fetch(FETCH_TIMEOUT) {
                    Ok(fetch) => {
                        let received = RxTime::now();
                        if let Some(edge) = filter.accept(fetch, received) {
                            backoff.reset();
                            self.stats.record_rx(received, record_len);
                            if !emit(Emit::Edge(edge)) {
                                return filter.counts();
                            }
                        }
                    }
                    // No pulse: the stale age grows, the device stays open.
                    Err(PpsError::Timeout { .. }) => {}
                    Err(e) => {
                        let reason = e.to_string();
                        self.stats.record_io_error(&reason);
                        self.stats.record_disconnected();
                        let lost = SourceEvent::Disconnected { reason: reason.clone() };
                        if !emit(Emit::Event(lost)) || !retry(&mut backoff, reason, &mut emit) {
                            return filter.counts();
                        }
                        break;
                    }
                }
            }
        }
        filter.counts()
    }
}

#[cfg(feature = "io")]
enum Emit {
    Edge(PpsEdge),
    Event(SourceEvent),
}

/// Size of one PPS edge in the raw stream.
pub const PPS_RECORD_LEN: usize = 16;

/// A raw PPS record that is not [`PPS_RECORD_LEN`] bytes.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("PPS raw record at byte {offset} is {len} bytes, expected 16")]
pub struct PpsRecordError {
    pub offset: u64,
    pub len: usize,
}

impl PpsEdge {
    /// The edge as logged raw: assert ns (i64 LE), sequence (u32 LE), 4
    /// reserved zero bytes. The receive time travels as the chunk's rx.
    pub fn to_record(&self) -> [u8; PPS_RECORD_LEN] {
        let mut out = [0u8; PPS_RECORD_LEN];
        out[..8].copy_from_slice(&self.host_utc_ns.to_le_bytes());
        out[8..12].copy_from_slice(&self.sequence.to_le_bytes());
        out
    }

    /// Reads a raw PPS chunk back (live or from a log replay).
    pub fn from_chunk(chunk: &RawChunk) -> Result<PpsEdge, PpsRecordError> {
        let bad = PpsRecordError { offset: chunk.offset, len: chunk.bytes.len() };
        let record: &[u8; PPS_RECORD_LEN] = chunk.bytes.as_ref().try_into().map_err(|_| bad)?;
        Ok(Self::from_record(record, chunk.rx))
    }

    /// One raw record, received (fetched) at `received`.
    pub fn from_record(record: &[u8; PPS_RECORD_LEN], received: RxTime) -> PpsEdge {
        let [a0, a1, a2, a3, a4, a5, a6, a7, s0, s1, s2, s3, ..] = *record;
        PpsEdge {
            host_utc_ns: i64::from_le_bytes([a0, a1, a2, a3, a4, a5, a6, a7]),
            sequence: u32::from_le_bytes([s0, s1, s2, s3]),
            received,
        }
    }
}

/// Sleeps in short steps so shutdown is seen promptly.
#[cfg(feature = "io")]
fn sleep_unless(total: Duration, stop: &impl Fn() -> bool) {
    let step = Duration::from_millis(50);
    let mut slept = Duration::ZERO;
    while slept < total && !stop() {
        std::thread::sleep(step);
        slept += step;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rx() -> RxTime {
        RxTime { mono_ns: 1, utc_ns: 2 }
    }

    #[test]
    fn layout_matches_linux_pps_h() {
        assert_eq!(std::mem::size_of::<PpsKTime>(), 16);
        assert_eq!(std::mem::size_of::<PpsKInfo>(), 48);
        assert_eq!(std::mem::size_of::<PpsFData>(), 64);
        assert_eq!(std::mem::offset_of!(PpsKInfo, assert_tu), 8);
        assert_eq!(std::mem::offset_of!(PpsKInfo, current_mode), 40);
        #[cfg(target_pointer_width = "64")]
        assert_eq!(PPS_FETCH, 0xc008_70a4);
        assert_eq!(PPS_TIME_INVALID, 1);
    }

    #[test]
    fn filter_accepts_new_sequences_and_ignores_repeats_and_zero() {
        let mut f = PpsEdgeFilter::new();
        let a = f.accept(PpsFetch { sequence: 7, assert_ns: 1_000_000_000_123 }, rx());
        assert_eq!(a.map(|e| (e.sequence, e.host_utc_ns)), Some((7, 1_000_000_000_123)));
        assert!(f.accept(PpsFetch { sequence: 7, assert_ns: 1_000_000_000_123 }, rx()).is_none());
        assert!(f.accept(PpsFetch { sequence: 8, assert_ns: 0 }, rx()).is_none());
        let b = f.accept(PpsFetch { sequence: 8, assert_ns: 1_001_000_000_100 }, rx());
        assert_eq!(b.map(|e| e.sequence), Some(8));
        assert_eq!(f.counts(), PpsFilterCounts { accepted: 2, repeated: 1, zero: 1 });
    }

    #[test]
    fn raw_record_round_trip_and_wrong_size() {
        let edge = PpsEdge { host_utc_ns: -5, sequence: 0xDEAD_BEEF, received: rx() };
        let chunk = RawChunk {
            sensor: "pps".into(),
            rx: rx(),
            offset: 32,
            bytes: Bytes::copy_from_slice(&edge.to_record()),
        };
        assert_eq!(PpsEdge::from_chunk(&chunk).unwrap(), edge);
        let short = RawChunk { bytes: Bytes::from_static(&[0; 15]), ..chunk };
        let e = PpsEdge::from_chunk(&short).unwrap_err();
        assert_eq!(e, PpsRecordError { offset: 32, len: 15 });
    }

    #[test]
    fn zero_timestamp_before_any_edge_does_not_set_the_sequence() {
        // At start-up the kernel reports sequence 0 with a zero timestamp;
        // the first real edge (sequence 1) must still be accepted, and a
        // real edge with sequence 0 after wrap-around too.
        let mut f = PpsEdgeFilter::new();
        assert!(f.accept(PpsFetch { sequence: 0, assert_ns: 0 }, rx()).is_none());
        assert!(f.accept(PpsFetch { sequence: 0, assert_ns: 5 }, rx()).is_some());
        assert!(f.accept(PpsFetch { sequence: u32::MAX, assert_ns: 6 }, rx()).is_some());
        assert!(f.accept(PpsFetch { sequence: 0, assert_ns: 7 }, rx()).is_some());
    }
}
