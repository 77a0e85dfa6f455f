//! CAN bus: raw `struct can_frame`s to named vehicle signals (depth,
//! altitude, time tags, vehicle state) through a table from config; the
//! SocketCAN transport; and candump log files as recorded input.
//!
//! The split: [`CanFrame`] parses the 16 bytes a SocketCAN raw socket
//! gives, [`CanSignalTable`] / [`CanDecoder`] turn frames into
//! [`CanSignalValue`]s (pure, no I/O), [`CanSource`] moves frames from a
//! socket into the raw [`SourceMessage`] stream (each chunk a whole number
//! of 16-byte frames, logged before decoding), and [`CandumpReader`] reads
//! `candump` output.

use crate::RxTime;
use crate::transport::{
    Backoff, Outlet, ShutdownWatch, SourceEvent, SourceExit, SourceMessage, SourceStats, Stop,
    shutdown_signalled, sleep_or_shutdown,
};
use bytes::Bytes;
use seafuse_config::{CanConfig, CanSignalConfig, Endianness};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::BufRead;
use std::os::fd::{AsRawFd, FromRawFd, IntoRawFd, OwnedFd};
use std::sync::Arc;
use tokio::io::unix::AsyncFd;
use tokio::sync::mpsc;

/// Extended (29-bit) frame format flag in `can_id`.
pub const CAN_EFF_FLAG: u32 = 0x8000_0000;
/// Remote transmission request flag.
pub const CAN_RTR_FLAG: u32 = 0x4000_0000;
/// Error frame flag.
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;
pub const CAN_SFF_MASK: u32 = 0x0000_07FF;
pub const CAN_EFF_MASK: u32 = 0x1FFF_FFFF;
/// `sizeof(struct can_frame)`.
pub const CAN_FRAME_LEN: usize = 16;

/// One classic CAN frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct CanFrame {
    /// 11- or 29-bit identifier, flags stripped.
    pub id: u32,
    pub extended: bool,
    pub remote: bool,
    pub error: bool,
    /// Payload length, 0..=8.
    pub len: u8,
    pub data: [u8; 8],
}

/// Bytes that are not a classic `struct can_frame`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CanFrameError {
    #[error("CAN frame is {got} bytes, expected 16 (a CAN FD frame is 72)")]
    WrongSize { got: usize },
    #[error("CAN frame length {len} exceeds 8")]
    BadLength { len: u8 },
    #[error("CAN id {id:#x} does not fit in {bits} bits")]
    BadId { id: u32, bits: u8 },
}

impl CanFrame {
    /// A data frame with `payload` (at most 8 bytes).
    pub fn data_frame(id: u32, extended: bool, payload: &[u8]) -> Result<Self, CanFrameError> {
        let (mask, bits) = if extended { (CAN_EFF_MASK, 29) } else { (CAN_SFF_MASK, 11) };
        if id & !mask != 0 {
            return Err(CanFrameError::BadId { id, bits });
        }
        let len = u8::try_from(payload.len()).unwrap_or(u8::MAX);
        let mut data = [0u8; 8];
        data.get_mut(..payload.len())
            .ok_or(CanFrameError::BadLength { len })?
            .copy_from_slice(payload);
        Ok(Self { id, extended, remote: false, error: false, len, data })
    }

    /// Parses `struct can_frame` as a SocketCAN raw socket delivers it
    /// (`can_id` in host byte order, `len`, 3 pad bytes, 8 data bytes).
    pub fn from_wire(bytes: &[u8]) -> Result<Self, CanFrameError> {
        let wire: &[u8; CAN_FRAME_LEN] =
            bytes.try_into().map_err(|_| CanFrameError::WrongSize { got: bytes.len() })?;
        let [i0, i1, i2, i3, len, _, _, _, d @ ..] = *wire;
        let raw = u32::from_ne_bytes([i0, i1, i2, i3]);
        if len > 8 {
            return Err(CanFrameError::BadLength { len });
        }
        let extended = raw & CAN_EFF_FLAG != 0;
        Ok(Self {
            id: raw & if extended { CAN_EFF_MASK } else { CAN_SFF_MASK },
            extended,
            remote: raw & CAN_RTR_FLAG != 0,
            error: raw & CAN_ERR_FLAG != 0,
            len,
            data: d,
        })
    }

    /// The 16 wire bytes (host byte order, as a raw socket writes them).
    pub fn to_wire(&self) -> [u8; CAN_FRAME_LEN] {
        let mut raw = self.id;
        if self.extended {
            raw |= CAN_EFF_FLAG;
        }
        if self.remote {
            raw |= CAN_RTR_FLAG;
        }
        if self.error {
            raw |= CAN_ERR_FLAG;
        }
        let mut out = [0u8; CAN_FRAME_LEN];
        let (head, data) = out.split_at_mut(8);
        head[..4].copy_from_slice(&raw.to_ne_bytes());
        head[4] = self.len;
        data.copy_from_slice(&self.data);
        out
    }

    /// One line in candump's log format (`candump -l`/`-L`), the form
    /// [`parse_candump_line`] reads back: `(sec.usec) iface ID#DATA`.
    /// candump keeps microseconds, so `time_ns` is truncated to them.
    pub fn to_candump_log(&self, time_ns: i64, interface: &str) -> String {
        use std::fmt::Write;
        let sign = if time_ns < 0 { "-" } else { "" };
        let abs = time_ns.unsigned_abs();
        let mut line = format!(
            "({sign}{}.{:06}) {interface} ",
            abs / 1_000_000_000,
            abs % 1_000_000_000 / 1000
        );
        if self.extended || self.error {
            let flag = if self.error { CAN_ERR_FLAG } else { 0 };
            let _ = write!(line, "{:08X}#", self.id | flag);
        } else {
            let _ = write!(line, "{:03X}#", self.id);
        }
        if self.remote {
            line.push('R');
            if self.len > 0 {
                let _ = write!(line, "{}", self.len);
            }
        } else {
            for b in self.payload() {
                let _ = write!(line, "{b:02X}");
            }
        }
        line
    }

    /// The valid payload bytes.
    pub fn payload(&self) -> &[u8] {
        self.data.get(..usize::from(self.len)).unwrap_or(&self.data)
    }
}

/// A decoded vehicle signal.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CanSignalValue {
    #[serde(serialize_with = "as_str")]
    pub name: Arc<str>,
    pub value: f64,
    #[serde(serialize_with = "as_str")]
    pub unit: Arc<str>,
    /// The frame it came from.
    pub id: u32,
}

fn as_str<S: serde::Serializer>(s: &Arc<str>, ser: S) -> Result<S::Ok, S::Error> {
    ser.serialize_str(s)
}

#[derive(Debug, Clone)]
struct Signal {
    name: Arc<str>,
    unit: Arc<str>,
    start: usize,
    length: usize,
    scale: f64,
    offset: f64,
    signed: bool,
    big_endian: bool,
}

impl Signal {
    fn decode(&self, payload: &[u8]) -> Option<f64> {
        let bytes = payload.get(self.start..self.start.checked_add(self.length)?)?;
        let mut raw: u64 = 0;
        if self.big_endian {
            for &b in bytes {
                raw = (raw << 8) | u64::from(b);
            }
        } else {
            for &b in bytes.iter().rev() {
                raw = (raw << 8) | u64::from(b);
            }
        }
        let bits = u32::try_from(self.length * 8).ok()?;
        let value = if self.signed {
            // Sign-extend from `bits` by shifting the sign bit to bit 63.
            let shift = 64 - bits;
            (((raw << shift) as i64) >> shift) as f64
        } else {
            raw as f64
        };
        Some(value * self.scale + self.offset)
    }
}

/// The config's signal table is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CanTableError {
    #[error("sensors.can.signals[{index}] ({name}): {reason}")]
    Signal { index: usize, name: String, reason: String },
}

/// Why a frame produced no values.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CanDecodeError {
    #[error("no signals configured for CAN id {id:#x}{}", if *.extended { " (extended)" } else { "" })]
    UnknownId { id: u32, extended: bool },
    #[error("CAN id {id:#x}: remote frame carries no data")]
    Remote { id: u32 },
    #[error("CAN error frame (class {id:#x})")]
    ErrorFrame { id: u32 },
    #[error("CAN id {id:#x}: signal {signal} needs bytes {start}..{end} but the frame has {len}")]
    Short { id: u32, signal: String, start: usize, end: usize, len: u8 },
}

/// id -> signals, built once from [`CanConfig`]; decoding is pure.
#[derive(Debug, Clone, Default)]
pub struct CanSignalTable {
    // BTreeMap: decoded values come out in a deterministic order.
    by_id: BTreeMap<(bool, u32), Vec<Signal>>,
}

impl CanSignalTable {
    pub fn from_config(config: &CanConfig) -> Result<Self, CanTableError> {
        let mut by_id: BTreeMap<(bool, u32), Vec<Signal>> = BTreeMap::new();
        for (index, s) in config.signals.iter().enumerate() {
            let signal = Self::signal(s).map_err(|reason| CanTableError::Signal {
                index,
                name: s.name.clone(),
                reason,
            })?;
            by_id.entry((s.extended, s.id)).or_default().push(signal);
        }
        Ok(Self { by_id })
    }

    fn signal(s: &CanSignalConfig) -> Result<Signal, String> {
        let mask = if s.extended { CAN_EFF_MASK } else { CAN_SFF_MASK };
        if s.id & !mask != 0 {
            return Err(format!(
                "id {:#x} does not fit in {} bits",
                s.id,
                if s.extended { 29 } else { 11 }
            ));
        }
        if !matches!(s.length, 1 | 2 | 4 | 8) {
            return Err(format!("length {} is not 1, 2, 4 or 8", s.length));
        }
        if usize::from(s.start_byte) + usize::from(s.length) > 8 {
            return Err(format!(
                "bytes {}..{} run past the 8-byte payload",
                s.start_byte,
                s.start_byte + s.length
            ));
        }
        if !(s.scale.is_finite() && s.scale != 0.0 && s.offset.is_finite()) {
            return Err(format!(
                "scale {} / offset {} must be finite, scale non-zero",
                s.scale, s.offset
            ));
        }
        Ok(Signal {
            name: s.name.as_str().into(),
            unit: s.unit.as_str().into(),
            start: usize::from(s.start_byte),
            length: usize::from(s.length),
            scale: s.scale,
            offset: s.offset,
            signed: s.signed,
            big_endian: s.endianness == Endianness::Big,
        })
    }

    /// Number of configured ids.
    pub fn ids(&self) -> usize {
        self.by_id.len()
    }

    /// All signals of `frame`, in config order. A frame too short for any
    /// configured signal is rejected whole: a length mismatch means the
    /// table and the bus disagree, and half a frame's values would mislead.
    pub fn decode(&self, frame: &CanFrame) -> Result<Vec<CanSignalValue>, CanDecodeError> {
        let mut out = Vec::new();
        self.decode_into(frame, &mut out)?;
        Ok(out)
    }

    /// [`Self::decode`] appending to `out` (no allocation per frame); on
    /// error nothing is appended. Returns the number of values.
    pub fn decode_into(
        &self,
        frame: &CanFrame,
        out: &mut Vec<CanSignalValue>,
    ) -> Result<usize, CanDecodeError> {
        if frame.error {
            return Err(CanDecodeError::ErrorFrame { id: frame.id });
        }
        let signals = self
            .by_id
            .get(&(frame.extended, frame.id))
            .ok_or(CanDecodeError::UnknownId { id: frame.id, extended: frame.extended })?;
        if frame.remote {
            return Err(CanDecodeError::Remote { id: frame.id });
        }
        let payload = frame.payload();
        if let Some(s) = signals.iter().find(|s| s.start + s.length > payload.len()) {
            return Err(CanDecodeError::Short {
                id: frame.id,
                signal: s.name.to_string(),
                start: s.start,
                end: s.start + s.length,
                len: frame.len,
            });
        }
        let before = out.len();
        out.extend(signals.iter().filter_map(|s| {
            Some(CanSignalValue {
                name: s.name.clone(),
                value: s.decode(payload)?,
                unit: s.unit.clone(),
                id: frame.id,
            })
        }));
        Ok(out.len() - before)
    }
}

/// What a [`CanDecoder`] has seen, for health.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct CanDecodeCounts {
    pub frames: u64,
    pub decoded_frames: u64,
    pub values: u64,
    pub unknown_id: u64,
    pub short: u64,
    pub remote: u64,
    pub error_frames: u64,
    /// Trailing bytes of a raw chunk that were not a whole 16-byte frame.
    pub skipped_bytes: u64,
}

/// A [`CanSignalTable`] plus counters: what the pipeline runs on raw CAN chunks.
#[derive(Debug, Clone)]
pub struct CanDecoder {
    table: CanSignalTable,
    counts: CanDecodeCounts,
}

impl CanDecoder {
    pub fn new(table: CanSignalTable) -> Self {
        Self { table, counts: CanDecodeCounts::default() }
    }

    pub fn counts(&self) -> CanDecodeCounts {
        self.counts
    }

    /// Decodes one frame; failures are counted, not returned.
    pub fn decode_frame(&mut self, frame: &CanFrame, out: &mut Vec<CanSignalValue>) {
        self.counts.frames += 1;
        match self.table.decode_into(frame, out) {
            Ok(n) => {
                self.counts.decoded_frames += 1;
                self.counts.values += n as u64;
            }
            Err(CanDecodeError::UnknownId { .. }) => self.counts.unknown_id += 1,
            Err(CanDecodeError::Short { .. }) => self.counts.short += 1,
            Err(CanDecodeError::Remote { .. }) => self.counts.remote += 1,
            Err(CanDecodeError::ErrorFrame { .. }) => self.counts.error_frames += 1,
        }
    }

    /// Decodes a raw chunk from [`CanSource`] (whole 16-byte frames).
    pub fn decode_chunk(&mut self, bytes: &[u8], out: &mut Vec<CanSignalValue>) {
        let mut frames = bytes.chunks_exact(CAN_FRAME_LEN);
        for wire in frames.by_ref() {
            match CanFrame::from_wire(wire) {
                Ok(frame) => self.decode_frame(&frame, out),
                Err(_) => self.counts.skipped_bytes += CAN_FRAME_LEN as u64,
            }
        }
        self.counts.skipped_bytes += frames.remainder().len() as u64;
    }
}

/// A socket that yields one `struct can_frame` per read: a SocketCAN raw
/// socket on the vehicle, or (in tests, where the kernel has no CAN) one end
/// of a `socketpair(AF_UNIX, SOCK_SEQPACKET)`, which keeps the same
/// one-record-per-read semantics.
#[derive(Debug)]
pub struct CanFrameSocket {
    fd: AsyncFd<OwnedFd>,
}

/// What one read from a [`CanFrameSocket`] gave.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CanRead {
    Frame([u8; CAN_FRAME_LEN]),
    /// A record of another size (e.g. a 72-byte CAN FD frame).
    WrongSize(usize),
    /// The peer closed (socketpair only; a CAN socket never does).
    Closed,
}

impl CanFrameSocket {
    /// Wraps an already-open socket; sets it non-blocking. Must be called
    /// inside a tokio runtime.
    pub fn from_fd(fd: OwnedFd) -> std::io::Result<Self> {
        let raw = fd.as_raw_fd();
        // SAFETY: `raw` is an open fd owned by `fd` for the whole call.
        let flags = unsafe { libc::fcntl(raw, libc::F_GETFL) };
        if flags < 0 {
            return Err(std::io::Error::last_os_error());
        }
        // SAFETY: as above; only adds O_NONBLOCK.
        if unsafe { libc::fcntl(raw, libc::F_SETFL, flags | libc::O_NONBLOCK) } < 0 {
            return Err(std::io::Error::last_os_error());
        }
        // SAFETY: an `OwnedFd` is open and always reports the same fd; the
        // AsyncFd owns it until dropped.
        let fd = unsafe { AsyncFd::register_with_interest(fd, tokio::io::Interest::READABLE) }?;
        Ok(Self { fd })
    }

    /// Opens a SocketCAN raw socket bound to `interface` (e.g. `can0`).
    pub fn open_interface(interface: &str) -> std::io::Result<Self> {
        use socketcan::Socket;
        let socket = socketcan::CanSocket::open(interface)?;
        // SAFETY: `into_raw_fd` hands over sole ownership of an open fd.
        let fd = unsafe { OwnedFd::from_raw_fd(socket.into_raw_fd()) };
        Self::from_fd(fd)
    }

    /// Waits for the next record.
    pub async fn recv(&self) -> std::io::Result<CanRead> {
        // Room for a CAN FD frame so one is recognised rather than truncated
        // into something that looks like a classic frame.
        let mut buf = [0u8; 72];
        loop {
            let mut guard = self.fd.readable().await?;
            let result = guard.try_io(|fd| {
                // SAFETY: `buf` is writable for its full length; fd is open.
                let n = unsafe {
                    libc::recv(fd.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len(), libc::MSG_TRUNC)
                };
                if n < 0 { Err(std::io::Error::last_os_error()) } else { Ok(n as usize) }
            });
            match result {
                Ok(Ok(0)) => return Ok(CanRead::Closed),
                Ok(Ok(n)) if n == CAN_FRAME_LEN => {
                    let mut frame = [0u8; CAN_FRAME_LEN];
                    frame.copy_from_slice(&buf[..CAN_FRAME_LEN]);
                    return Ok(CanRead::Frame(frame));
                }
                Ok(Ok(n)) => return Ok(CanRead::WrongSize(n)),
                Ok(Err(e)) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Ok(Err(e)) => return Err(e),
                Err(_would_block) => continue,
            }
        }
    }
}

/// Opens (or reopens) the socket a [`CanSource`] reads, naming it for events.
pub type CanOpener = Box<dyn FnMut() -> std::io::Result<(CanFrameSocket, String)> + Send>;

/// Reads CAN frames into the raw stream: one chunk per frame (16 bytes, the
/// wire form), so each frame has its own receive time in the log.
///
/// On a socket error (interface down) the socket is closed and reopened on
/// a capped backoff, counted as a reconnect. Records of the wrong size are
/// counted as I/O errors and skipped (a raw CAN socket without
/// `CAN_RAW_FD_FRAMES` never produces them).
///
/// Backpressure: awaits a full consumer (nothing dropped by us); meanwhile
/// the socket's receive buffer fills and then the kernel drops frames,
/// counted by the kernel (`ip -s link show can0`).
pub struct CanSource {
    name: Arc<str>,
    opener: CanOpener,
    backoff: Backoff,
    stats: Arc<SourceStats>,
}

impl std::fmt::Debug for CanSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CanSource").field("name", &self.name).finish_non_exhaustive()
    }
}

impl CanSource {
    /// The configured SocketCAN interface.
    pub fn new(config: &CanConfig) -> Self {
        let interface = config.interface.clone();
        let opener: CanOpener = Box::new(move || {
            CanFrameSocket::open_interface(&interface).map(|s| (s, interface.clone())).map_err(
                |e| std::io::Error::new(e.kind(), format!("CAN interface {interface}: {e}")),
            )
        });
        Self::with_opener(&config.name, config, opener)
    }

    /// Any socket source, e.g. socketpairs in tests; `opener` is called for
    /// the first open and for every reopen.
    pub fn with_opener(name: &str, config: &CanConfig, opener: CanOpener) -> Self {
        Self {
            name: name.into(),
            opener,
            backoff: Backoff::new(
                crate::transport::secs(config.reopen_initial_s),
                crate::transport::secs(config.reopen_max_s),
            ),
            stats: SourceStats::new(),
        }
    }

    pub fn stats(&self) -> Arc<SourceStats> {
        self.stats.clone()
    }

    pub async fn run(
        mut self,
        tx: mpsc::Sender<SourceMessage>,
        mut shutdown: ShutdownWatch,
    ) -> SourceExit {
        let mut outlet = Outlet::new(self.name.clone(), tx, self.stats.clone());
        loop {
            if *shutdown.borrow() {
                return SourceExit::Shutdown;
            }
            let reason = match (self.opener)() {
                Err(e) => {
                    let reason = e.to_string();
                    outlet.stats().record_open_failure(&reason);
                    reason
                }
                Ok((socket, peer)) => {
                    if let Err(stop) =
                        outlet.event(SourceEvent::Connected { peer }, &mut shutdown).await
                    {
                        return stop.into();
                    }
                    let before = outlet.stats().snapshot(0).bytes;
                    let reason = match read_frames(&socket, &mut outlet, &mut shutdown).await {
                        Ok(reason) => reason,
                        Err(Stop::Closed) => return SourceExit::ReceiverClosed,
                        Err(Stop::Shutdown) => {
                            let event = SourceEvent::Disconnected { reason: "shutdown".into() };
                            let _ = outlet.event(event, &mut shutdown).await;
                            return SourceExit::Shutdown;
                        }
                    };
                    drop(socket);
                    let event = SourceEvent::Disconnected { reason: reason.clone() };
                    if let Err(stop) = outlet.event(event, &mut shutdown).await {
                        return stop.into();
                    }
                    if outlet.stats().snapshot(0).bytes > before {
                        self.backoff.reset();
                    }
                    reason
                }
            };
            let delay = self.backoff.next_delay();
            let event = SourceEvent::Reconnecting {
                attempt: self.backoff.attempt(),
                delay_ms: u64::try_from(delay.as_millis()).unwrap_or(u64::MAX),
                reason,
            };
            if let Err(stop) = outlet.event(event, &mut shutdown).await {
                return stop.into();
            }
            if sleep_or_shutdown(delay, &mut shutdown).await {
                return SourceExit::Shutdown;
            }
        }
    }
}

/// Reads until the socket fails or closes; `Ok(reason)` says why.
async fn read_frames(
    socket: &CanFrameSocket,
    outlet: &mut Outlet,
    shutdown: &mut ShutdownWatch,
) -> Result<String, Stop> {
    loop {
        let read = tokio::select! {
            r = socket.recv() => r,
            _ = shutdown_signalled(shutdown) => return Err(Stop::Shutdown),
        };
        let rx = RxTime::now();
        match read {
            Ok(CanRead::Frame(wire)) => {
                outlet.chunk(rx, Bytes::copy_from_slice(&wire), shutdown).await?;
            }
            Ok(CanRead::WrongSize(n)) => {
                outlet
                    .stats()
                    .record_io_error(&format!("{n}-byte record is not a classic CAN frame"));
            }
            Ok(CanRead::Closed) => return Ok("socket closed".into()),
            Err(e) => {
                let reason = format!("read error: {e}");
                outlet.stats().record_io_error(&reason);
                return Ok(reason);
            }
        }
    }
}

/// One frame from a candump file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CandumpRecord {
    /// `(sec.frac)` timestamp as ns (absolute for `-ta`/log files,
    /// relative for `-td`/`-tz`); `None` when candump printed none.
    pub time_ns: Option<i64>,
    pub interface: String,
    pub frame: CanFrame,
}

/// A candump line that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CandumpError {
    #[error("candump line {line}: {reason}")]
    Line { line: u64, reason: String },
    #[error("candump read error after line {line}: {source}")]
    Io { line: u64, source: std::io::Error },
}

/// Parses one candump line, in the log format (`candump -l`/`-L`:
/// `(1600000000.123456) can0 123#DEADBEEF`) or the screen format
/// (`can0  123   [4]  DE AD BE EF`, optionally after a `(...)` timestamp).
/// `Ok(None)` for blank and `#` comment lines.
pub fn parse_candump_line(line: &str) -> Result<Option<CandumpRecord>, String> {
    let mut rest = line.trim();
    if rest.is_empty() || rest.starts_with('#') {
        return Ok(None);
    }
    let mut time_ns = None;
    if let Some(after) = rest.strip_prefix('(') {
        let (stamp, tail) = after.split_once(')').ok_or("timestamp '(' without ')'")?;
        time_ns = Some(parse_timestamp(stamp.trim())?);
        rest = tail.trim_start();
    }
    let mut tokens = rest.split_whitespace();
    let interface = tokens.next().ok_or("missing interface name")?.to_string();
    let frame_token = tokens.next().ok_or("missing CAN frame")?;
    let frame = if frame_token.contains('#') {
        parse_log_frame(frame_token)?
    } else {
        parse_screen_frame(frame_token, &mut tokens)?
    };
    Ok(Some(CandumpRecord { time_ns, interface, frame }))
}

fn parse_timestamp(stamp: &str) -> Result<i64, String> {
    let bad = || format!("bad timestamp '{stamp}'");
    let (negative, unsigned) = match stamp.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, stamp),
    };
    let (sec, frac) = unsigned.split_once('.').unwrap_or((unsigned, ""));
    if frac.len() > 9
        || !frac.bytes().all(|b| b.is_ascii_digit())
        || sec.is_empty()
        || !sec.bytes().all(|b| b.is_ascii_digit())
    {
        return Err(bad());
    }
    let sec: i64 = sec.parse().map_err(|_| bad())?;
    let mut ns: i64 = 0;
    for i in 0..9 {
        let digit = frac.as_bytes().get(i).map_or(0, |b| i64::from(b - b'0'));
        ns = ns * 10 + digit;
    }
    let total = sec.checked_mul(1_000_000_000).and_then(|s| s.checked_add(ns)).ok_or_else(bad)?;
    Ok(if negative { -total } else { total })
}

/// candump prints 3 hex digits for a standard id and 8 for an extended one
/// (error frames too, with `CAN_ERR_FLAG` set in those 8).
fn parse_id(text: &str) -> Result<(u32, bool, bool), String> {
    if text.is_empty() || text.len() > 8 || !text.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(format!("bad CAN id '{text}'"));
    }
    let raw = u32::from_str_radix(text, 16).map_err(|_| format!("bad CAN id '{text}'"))?;
    let error = text.len() == 8 && raw & CAN_ERR_FLAG != 0;
    if text.len() <= 3 {
        if raw > CAN_SFF_MASK {
            return Err(format!("standard CAN id '{text}' exceeds 0x7FF"));
        }
        Ok((raw, false, false))
    } else {
        Ok((raw & CAN_EFF_MASK, !error, error))
    }
}

fn parse_hex_byte(text: &str) -> Result<u8, String> {
    if text.len() != 2 {
        return Err(format!("bad data byte '{text}'"));
    }
    u8::from_str_radix(text, 16).map_err(|_| format!("bad data byte '{text}'"))
}

fn frame_from(id: u32, extended: bool, error: bool, data: &[u8]) -> Result<CanFrame, String> {
    if data.len() > 8 {
        return Err(format!("{} data bytes (at most 8 in a classic frame)", data.len()));
    }
    let mut frame = CanFrame::data_frame(id, extended, data).map_err(|e| e.to_string())?;
    frame.error = error;
    Ok(frame)
}

fn parse_log_frame(token: &str) -> Result<CanFrame, String> {
    let (id_text, data_text) = token.split_once('#').ok_or("missing '#'")?;
    if data_text.starts_with('#') {
        return Err("CAN FD frames ('##') are not supported".into());
    }
    let (id, extended, error) = parse_id(id_text)?;
    if let Some(len) = data_text.strip_prefix(['R', 'r']) {
        let mut frame = frame_from(id, extended, error, &[])?;
        frame.remote = true;
        if !len.is_empty() {
            frame.len = len
                .parse::<u8>()
                .ok()
                .filter(|l| *l <= 8)
                .ok_or_else(|| format!("bad remote frame length '{len}'"))?;
        }
        return Ok(frame);
    }
    let hex: String = data_text.chars().filter(|c| *c != '.').collect();
    if !hex.len().is_multiple_of(2) {
        return Err(format!("odd number of hex digits in data '{data_text}'"));
    }
    let data = (0..hex.len() / 2)
        .map(|i| parse_hex_byte(hex.get(2 * i..2 * i + 2).unwrap_or("")))
        .collect::<Result<Vec<u8>, String>>()?;
    frame_from(id, extended, error, &data)
}

fn parse_screen_frame<'a>(
    id_text: &str,
    tokens: &mut impl Iterator<Item = &'a str>,
) -> Result<CanFrame, String> {
    let (id, extended, error) = parse_id(id_text)?;
    let len_token = tokens.next().ok_or("missing '[len]'")?;
    let len: u8 = len_token
        .strip_prefix('[')
        .and_then(|t| t.strip_suffix(']'))
        .and_then(|t| t.parse().ok())
        .filter(|l| *l <= 8)
        .ok_or_else(|| format!("bad length '{len_token}'"))?;
    let mut rest = tokens.peekable();
    if rest.peek() == Some(&"remote") {
        let mut frame = frame_from(id, extended, error, &[])?;
        frame.remote = true;
        frame.len = len;
        return Ok(frame);
    }
    let data = (0..len)
        .map(|_| parse_hex_byte(rest.next().ok_or("fewer data bytes than [len]")?))
        .collect::<Result<Vec<u8>, String>>()?;
    // Anything after the data (`ERRORFRAME` text, ASCII column) is ignored.
    frame_from(id, extended, error, &data)
}

/// Reads a candump file line by line; bad lines are errors naming the line,
/// and reading continues after them.
#[derive(Debug)]
pub struct CandumpReader<R> {
    reader: R,
    line: u64,
    buf: String,
}

impl<R: BufRead> CandumpReader<R> {
    pub fn new(reader: R) -> Self {
        Self { reader, line: 0, buf: String::new() }
    }
}

impl<R: BufRead> Iterator for CandumpReader<R> {
    type Item = Result<CandumpRecord, CandumpError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            self.buf.clear();
            match self.reader.read_line(&mut self.buf) {
                Ok(0) => return None,
                Ok(_) => {}
                Err(source) => {
                    // A non-UTF-8 line is one bad line, not the end of the file.
                    if source.kind() == std::io::ErrorKind::InvalidData {
                        self.line += 1;
                        return Some(Err(CandumpError::Line {
                            line: self.line,
                            reason: "not UTF-8 text".into(),
                        }));
                    }
                    return Some(Err(CandumpError::Io { line: self.line, source }));
                }
            }
            self.line += 1;
            match parse_candump_line(&self.buf) {
                Ok(Some(record)) => return Some(Ok(record)),
                Ok(None) => continue,
                Err(reason) => return Some(Err(CandumpError::Line { line: self.line, reason })),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signal(name: &str, id: u32, start: u8, length: u8) -> CanSignalConfig {
        CanSignalConfig {
            name: name.into(),
            id,
            extended: false,
            start_byte: start,
            length,
            scale: 1.0,
            offset: 0.0,
            unit: String::new(),
            signed: false,
            endianness: Endianness::Little,
        }
    }

    fn table(signals: Vec<CanSignalConfig>) -> CanSignalTable {
        CanSignalTable::from_config(&CanConfig { signals, ..CanConfig::default() }).unwrap()
    }

    #[test]
    fn wire_round_trip_keeps_flags_and_data() {
        let mut f = CanFrame::data_frame(0x1234_5678, true, &[1, 2, 3]).unwrap();
        f.remote = true;
        let back = CanFrame::from_wire(&f.to_wire()).unwrap();
        assert_eq!(back, f);
        assert_eq!(back.payload(), &[1, 2, 3]);
    }

    #[test]
    fn wire_rejects_wrong_size_and_length() {
        assert_eq!(CanFrame::from_wire(&[0; 15]), Err(CanFrameError::WrongSize { got: 15 }));
        let mut w = [0u8; 16];
        w[4] = 9;
        assert_eq!(CanFrame::from_wire(&w), Err(CanFrameError::BadLength { len: 9 }));
    }

    #[test]
    fn depth_in_centimetres_little_endian_unsigned() {
        let mut depth = signal("depth", 0x120, 0, 2);
        depth.scale = 0.01;
        depth.unit = "m".into();
        let t = table(vec![depth]);
        let f = CanFrame::data_frame(0x120, false, &[0x39, 0x30]).unwrap(); // 12345
        let v = t.decode(&f).unwrap();
        assert_eq!(v.len(), 1);
        assert!((v[0].value - 123.45).abs() < 1e-9);
        assert_eq!(&*v[0].unit, "m");
    }

    #[test]
    fn signed_big_endian_with_offset() {
        let mut pitch = signal("pitch", 0x200, 2, 2);
        pitch.signed = true;
        pitch.endianness = Endianness::Big;
        pitch.scale = 0.1;
        pitch.offset = 1.0;
        let t = table(vec![pitch]);
        // 0xFF38 = -200 big-endian at bytes 2..4.
        let f = CanFrame::data_frame(0x200, false, &[0, 0, 0xFF, 0x38]).unwrap();
        assert!((t.decode(&f).unwrap()[0].value - (-19.0)).abs() < 1e-9);
    }

    #[test]
    fn eight_byte_signed_and_one_byte_signed_extremes() {
        let mut a = signal("a", 0x10, 0, 8);
        a.signed = true;
        let mut b = signal("b", 0x11, 0, 1);
        b.signed = true;
        let t = table(vec![a, b]);
        let f = CanFrame::data_frame(0x10, false, &[0xFF; 8]).unwrap();
        assert_eq!(t.decode(&f).unwrap()[0].value, -1.0);
        let f = CanFrame::data_frame(0x11, false, &[0x80]).unwrap();
        assert_eq!(t.decode(&f).unwrap()[0].value, -128.0);
    }

    #[test]
    fn standard_and_extended_ids_are_different_frames() {
        let mut ext = signal("ext", 0x120, 0, 1);
        ext.extended = true;
        let t = table(vec![signal("std", 0x120, 0, 1), ext]);
        let s = CanFrame::data_frame(0x120, false, &[1]).unwrap();
        let e = CanFrame::data_frame(0x120, true, &[2]).unwrap();
        assert_eq!(&*t.decode(&s).unwrap()[0].name, "std");
        assert_eq!(&*t.decode(&e).unwrap()[0].name, "ext");
    }

    #[test]
    fn short_unknown_remote_and_error_frames_are_rejected_and_counted() {
        let t = table(vec![signal("alt", 0x130, 2, 2)]);
        let short = CanFrame::data_frame(0x130, false, &[1, 2, 3]).unwrap();
        assert!(matches!(t.decode(&short), Err(CanDecodeError::Short { end: 4, len: 3, .. })));
        let mut d = CanDecoder::new(t);
        let mut out = Vec::new();
        d.decode_frame(&short, &mut out);
        d.decode_frame(&CanFrame::data_frame(0x131, false, &[0; 8]).unwrap(), &mut out);
        let mut remote = CanFrame::data_frame(0x130, false, &[]).unwrap();
        remote.remote = true;
        d.decode_frame(&remote, &mut out);
        let mut err = CanFrame::data_frame(0x4, true, &[0; 8]).unwrap();
        err.error = true;
        d.decode_frame(&err, &mut out);
        d.decode_frame(&CanFrame::data_frame(0x130, false, &[0, 0, 5, 0]).unwrap(), &mut out);
        let c = d.counts();
        assert_eq!(
            (c.frames, c.decoded_frames, c.short, c.unknown_id, c.remote, c.error_frames),
            (5, 1, 1, 1, 1, 1)
        );
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].value, 5.0);
    }

    #[test]
    fn decode_chunk_counts_a_torn_tail() {
        let mut d = CanDecoder::new(table(vec![signal("x", 0x1, 0, 1)]));
        let mut bytes = CanFrame::data_frame(0x1, false, &[7]).unwrap().to_wire().to_vec();
        bytes.extend_from_slice(&[0; 5]);
        let mut out = Vec::new();
        d.decode_chunk(&bytes, &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(d.counts().skipped_bytes, 5);
    }

    #[test]
    fn table_rejects_signal_past_payload_naming_it() {
        let cfg = CanConfig { signals: vec![signal("depth", 0x1, 6, 4)], ..CanConfig::default() };
        let e = CanSignalTable::from_config(&cfg).unwrap_err().to_string();
        assert!(e.contains("signals[0]") && e.contains("depth"), "{e}");
    }

    #[test]
    fn candump_log_format() {
        let r = parse_candump_line("(1600000000.123456) can0 123#DEADBEEF").unwrap().unwrap();
        assert_eq!(r.time_ns, Some(1_600_000_000_123_456_000));
        assert_eq!(r.interface, "can0");
        assert_eq!(
            (r.frame.id, r.frame.extended, r.frame.payload()),
            (0x123, false, &[0xDE, 0xAD, 0xBE, 0xEF][..])
        );
        let r = parse_candump_line("(0.5) vcan1 12345678#11.22.33").unwrap().unwrap();
        assert_eq!((r.frame.id, r.frame.extended, r.frame.len), (0x1234_5678, true, 3));
        assert_eq!(r.time_ns, Some(500_000_000));
        let r = parse_candump_line("(1.000001) can0 7FF#R5").unwrap().unwrap();
        assert!(r.frame.remote && r.frame.len == 5);
        let r = parse_candump_line("(1.0) can0 20000004#0004000000000000").unwrap().unwrap();
        assert!(r.frame.error && !r.frame.extended && r.frame.id == 4);
        let r = parse_candump_line("(1.0) can0 123#").unwrap().unwrap();
        assert_eq!(r.frame.len, 0);
    }

    #[test]
    fn candump_screen_format() {
        let r = parse_candump_line("  can0  123   [4]  DE AD BE EF").unwrap().unwrap();
        assert_eq!((r.time_ns, r.frame.payload()), (None, &[0xDE, 0xAD, 0xBE, 0xEF][..]));
        let r = parse_candump_line(" (1600000000.123456)  can0  1FFFFFFF   [2]  01 02   '..'")
            .unwrap()
            .unwrap();
        assert_eq!((r.frame.id, r.frame.extended, r.frame.len), (0x1FFF_FFFF, true, 2));
        let r = parse_candump_line("  can0  123   [2]  remote request").unwrap().unwrap();
        assert!(r.frame.remote && r.frame.len == 2);
    }

    #[test]
    fn candump_bad_lines_say_what_is_wrong() {
        for (line, want) in [
            ("(1.0) can0 123##0112233", "CAN FD"),
            ("(1.0) can0 800#00", "exceeds 0x7FF"),
            ("(1.0) can0 123#ABC", "odd number"),
            ("(1.0) can0 123#001122334455667788", "at most 8"),
            ("(x.0) can0 123#00", "bad timestamp"),
            ("  can0  123   [4]  DE AD", "fewer data bytes"),
            ("can0", "missing CAN frame"),
            ("(1.0 can0 123#00", "without ')'"),
        ] {
            let e = parse_candump_line(line).unwrap_err();
            assert!(e.contains(want), "{line}: {e}");
        }
        assert_eq!(parse_candump_line("   ").unwrap(), None);
        assert_eq!(parse_candump_line("# comment").unwrap(), None);
    }

    #[test]
    fn candump_reader_numbers_lines_and_continues_after_errors() {
        let text = b"(1.0) can0 123#01\n\n(2.0) can0 123#zz\n(3.0) can0 124#02\n\xff\xfe\n(4.0) can0 125#03\n";
        let items: Vec<_> = CandumpReader::new(&text[..]).collect();
        assert_eq!(items.len(), 5);
        assert!(items[0].is_ok());
        assert!(items[1].as_ref().unwrap_err().to_string().contains("line 3"));
        assert_eq!(items[2].as_ref().unwrap().frame.id, 0x124);
        assert!(items[3].as_ref().unwrap_err().to_string().contains("line 5"));
        assert_eq!(items[4].as_ref().unwrap().frame.id, 0x125);
    }
}
