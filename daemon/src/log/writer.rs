//! [`LogWriter`]: the one owner of the open MCAP file.

use super::encode::{self, Fix, LogLevel, PoseRecord, SwathEncoder};
use super::storage::{DirStorage, NewFile, Storage, file_name};
use crate::sounding::Swath;
use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};
use seafuse_config::{FsyncPolicy, LogConfig};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::{self, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// How the writer behaves, from `[log]` and the vehicle name.
#[derive(Debug, Clone, PartialEq)]
pub struct LogSettings {
    /// Vehicle name for file names and the file's metadata.
    pub vehicle: String,
    /// The open chunk is closed, flushed and synced at least this often.
    pub flush_period: Duration,
    /// A chunk is closed early past this much uncompressed data.
    pub chunk_bytes: u64,
    /// A new file is started past this many bytes...
    pub rotate_bytes: u64,
    /// ...or once messages span this long (by their log time).
    pub rotate_duration_ns: u64,
    pub zstd_level: u32,
    pub fsync: FsyncPolicy,
    /// Logging stops cleanly below this much free disk.
    pub min_free_bytes: u64,
    /// File name pattern, see `LogConfig::file_name`.
    pub file_name: String,
}

impl LogSettings {
    pub fn from_config(c: &LogConfig, vehicle: &str) -> Self {
        Self {
            vehicle: vehicle.to_string(),
            flush_period: Duration::from_secs_f64(c.flush_period_s.clamp(0.001, 3600.0)),
            chunk_bytes: c.chunk_size_kib.saturating_mul(1024),
            rotate_bytes: c.rotate_size_mib.saturating_mul(1 << 20),
            rotate_duration_ns: (c.rotate_duration_s.clamp(1.0, 1e7) * 1e9) as u64,
            zstd_level: u32::try_from(c.zstd_level).unwrap_or(3),
            fsync: c.fsync,
            min_free_bytes: c.min_free_mib.saturating_mul(1 << 20),
            file_name: c.file_name.clone(),
        }
    }
}

/// Where the log stands, for the health socket.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum LogState {
    /// Nothing written yet (files are opened at the first message).
    Waiting,
    Logging,
    /// Logging has stopped; the rest of the service goes on. Messages
    /// offered from now on are counted as dropped.
    Failed {
        reason: String,
        since_utc_ns: i64,
    },
}

/// Figures for the health socket's `log` answer.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LogHealth {
    #[serde(flatten)]
    pub state: LogState,
    /// The file being written, if any.
    pub file: Option<PathBuf>,
    /// Bytes of the current file that reached the file system.
    pub file_bytes: u64,
    /// Bytes written over all files of this run.
    pub total_bytes: u64,
    /// Files started in this run (finished ones included).
    pub files: u32,
    /// Chunks closed in this run.
    pub chunks: u64,
    /// Messages logged per topic in this run.
    pub messages: BTreeMap<String, u64>,
    /// Messages refused because logging had failed.
    pub dropped: u64,
    /// UTC of the last completed flush.
    pub last_flush_utc_ns: Option<i64>,
    /// Free space where the log directory is.
    pub disk_free_bytes: Option<u64>,
}

#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// Logging has stopped; the reason is in [`LogHealth`].
    #[error("log stopped: {0}")]
    Failed(String),
    /// Logging stopped earlier; this message was dropped.
    #[error("log stopped earlier, message dropped")]
    Stopped,
    #[error("cannot use log directory {dir}: {source}")]
    Dir { dir: PathBuf, source: io::Error },
    #[error("invalid sensor name {0:?} (letters, digits, '-', '_')")]
    BadSensor(String),
    #[error("invalid topic {0:?} (starts with '/', no '/raw/', printable)")]
    BadTopic(String),
    #[error("cannot encode {topic}: {source}")]
    Encode { topic: String, source: serde_json::Error },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Raw,
    Swath,
    Pose,
    Fix,
    Log,
    Json,
}

impl Kind {
    fn schema(self, topic: &str, raw_schema: &[u8]) -> (String, &'static str, Vec<u8>) {
        let json = |name: &str, s: &str| (name.to_string(), "jsonschema", s.as_bytes().to_vec());
        match self {
            Kind::Raw => ("seafuse.RawBytes".to_string(), "protobuf", raw_schema.to_vec()),
            Kind::Swath => json("foxglove.PointCloud", encode::POINT_CLOUD.text),
            Kind::Pose => json("foxglove.PoseInFrame", encode::POSE_IN_FRAME.text),
            Kind::Fix => json("foxglove.LocationFix", encode::LOCATION_FIX.text),
            Kind::Log => json("foxglove.Log", encode::LOG.text),
            // The on-board registration's channels keep the names their readers expect.
            Kind::Json if topic == super::registration::REGISTRATION_TOPIC => {
                json("seafuse.RegistrationUpdate", encode::OBJECT_SCHEMA)
            }
            Kind::Json if topic == super::registration::FUSED_TOPIC => {
                json("foxglove.PointCloud", encode::POINT_CLOUD.text)
            }
            Kind::Json => {
                let name = format!("seafuse{}", topic.replace('/', "."));
                (name, "jsonschema", encode::OBJECT_SCHEMA.as_bytes().to_vec())
            }
        }
    }

    fn message_encoding(self) -> &'static str {
        if self == Kind::Raw { "protobuf" } else { "json" }
    }
}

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

struct Channel {
    topic: String,
    kind: Kind,
    messages: u64,
    sequence: u32,
}

/// A `Write + Seek` over a plain writer: MCAP's non-seeking mode only asks
/// for the current position, which is counted here, and the count is what
/// health reports as bytes on disk.
struct Counted {
    inner: Box<dyn Write + Send>,
    pos: u64,
    shared: Arc<AtomicU64>,
}

impl Write for Counted {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.pos += n as u64;
        self.shared.store(self.pos, Ordering::Relaxed);
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

impl Seek for Counted {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        match pos {
            SeekFrom::Current(0) => Ok(self.pos),
            SeekFrom::Start(p) if p == self.pos => Ok(self.pos),
            _ => Err(io::Error::new(io::ErrorKind::Unsupported, "log files are append-only")),
        }
    }
}

struct OpenFile {
    mcap: mcap::Writer<Counted>,
    path: PathBuf,
    sync: Box<dyn FnMut(FsyncPolicy) -> io::Result<()> + Send>,
    bytes: Arc<AtomicU64>,
    /// MCAP channel id per entry of `LogWriter::channels`, once used here.
    ids: Vec<Option<u16>>,
    first_log_time: u64,
    /// Uncompressed bytes in the open chunk.
    chunk_bytes: u64,
    /// When the oldest message not yet flushed was written.
    unflushed_since: Option<Instant>,
}

/// The MCAP log writer. Synchronous and owned by one sink task (run it on a
/// blocking thread): every method returns promptly, never panics on I/O
/// errors, and after a failure only counts what it had to drop.
///
/// Durability: chunks are zstd-compressed in memory and written whole, so
/// the file on disk is always a sequence of complete records plus at most
/// one partial record at its end. A chunk is closed (written, flushed and
/// synced per [`FsyncPolicy`]) when it is older than the flush period (on
/// the next write or [`LogWriter::tick`]) or larger than the chunk size.
/// Call `tick` at least every half flush period so a quiet log still
/// flushes on time. [`LogWriter::finish`] writes the summary and footer.
pub struct LogWriter {
    settings: LogSettings,
    storage: Box<dyn Storage>,
    file: Option<OpenFile>,
    channels: Vec<Channel>,
    by_topic: BTreeMap<String, usize>,
    raw_by_sensor: BTreeMap<String, usize>,
    state: LogState,
    files: u32,
    chunks: u64,
    total_bytes_closed: u64,
    dropped: u64,
    last_flush_utc_ns: Option<i64>,
    raw_schema: Vec<u8>,
    scratch: Vec<u8>,
    frame: String,
    swath_encoder: SwathEncoder,
}

fn utc_now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
        .unwrap_or(0)
}

fn log_time(ns: i64) -> u64 {
    u64::try_from(ns).unwrap_or(0)
}

fn valid_sensor(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 64
        && s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

impl LogWriter {
    /// A writer into `config.dir` (created if missing).
    pub fn create(config: &LogConfig, vehicle: &str) -> Result<Self, LogError> {
        let storage = DirStorage::new(&config.dir)
            .map_err(|source| LogError::Dir { dir: config.dir.clone(), source })?;
        Ok(Self::with_storage(LogSettings::from_config(config, vehicle), Box::new(storage)))
    }

    /// A writer over any storage (tests use one that fills up).
    pub fn with_storage(settings: LogSettings, storage: Box<dyn Storage>) -> Self {
        Self {
            settings,
            storage,
            file: None,
            channels: Vec::new(),
            by_topic: BTreeMap::new(),
            raw_by_sensor: BTreeMap::new(),
            state: LogState::Waiting,
            files: 0,
            chunks: 0,
            total_bytes_closed: 0,
            dropped: 0,
            last_flush_utc_ns: None,
            raw_schema: encode::RAW_SCHEMA.clone(),
            scratch: Vec::with_capacity(64 * 1024),
            frame: String::new(),
            swath_encoder: SwathEncoder::default(),
        }
    }

    /// Raw sensor bytes exactly as received, on `/raw/<sensor>`, with the
    /// host UTC receive time as log and publish time.
    pub fn write_raw(
        &mut self,
        sensor: &str,
        rx_utc_ns: i64,
        bytes: &[u8],
    ) -> Result<(), LogError> {
        self.write_raw_rx(sensor, rx_utc_ns, None, bytes)
    }

    /// As [`Self::write_raw`], also keeping the host monotonic receive time
    /// (the clock alignment needs it to replay identically).
    pub fn write_raw_rx(
        &mut self,
        sensor: &str,
        rx_utc_ns: i64,
        rx_mono_ns: Option<u64>,
        bytes: &[u8],
    ) -> Result<(), LogError> {
        self.check_state()?;
        let ch = match self.raw_by_sensor.get(sensor) {
            Some(&ch) => ch,
            None => {
                if !valid_sensor(sensor) {
                    return Err(LogError::BadSensor(sensor.to_string()));
                }
                let ch = self.channel(&format!("{RAW_PREFIX}{sensor}"), Kind::Raw);
                self.raw_by_sensor.insert(sensor.to_string(), ch);
                ch
            }
        };
        let mut buf = std::mem::take(&mut self.scratch);
        encode::raw_prefix(bytes.len(), &mut buf);
        buf.extend_from_slice(bytes);
        encode::raw_suffix(rx_mono_ns, &mut buf);
        let t = log_time(rx_utc_ns);
        let r = self.write_message(ch, t, t, &buf);
        self.scratch = buf;
        r
    }

    /// A filtered swath as a `foxglove.PointCloud` on `/mbes/swath`.
    pub fn write_swath(&mut self, swath: &Swath) -> Result<(), LogError> {
        self.check_state()?;
        let ch = self.channel(SWATH_TOPIC, Kind::Swath);
        let mut buf = std::mem::take(&mut self.scratch);
        let r = self
            .swath_encoder
            .encode(swath, &mut buf)
            .map_err(|source| LogError::Encode { topic: SWATH_TOPIC.to_string(), source });
        let t = log_time(swath.time_utc_ns);
        let r = r.and_then(|()| self.write_message(ch, t, t, &buf));
        self.scratch = buf;
        r
    }

    /// The vehicle pose as a `foxglove.PoseInFrame` on `/nav/pose`.
    pub fn write_pose(&mut self, pose: &PoseRecord) -> Result<(), LogError> {
        self.check_state()?;
        let ch = self.channel(POSE_TOPIC, Kind::Pose);
        let mut buf = std::mem::take(&mut self.scratch);
        let mut frame = std::mem::take(&mut self.frame);
        let r = encode::encode_pose(pose, &mut frame, &mut buf)
            .map_err(|source| LogError::Encode { topic: POSE_TOPIC.to_string(), source });
        let t = log_time(pose.time_utc_ns);
        let r = r.and_then(|()| self.write_message(ch, t, t, &buf));
        self.scratch = buf;
        self.frame = frame;
        r
    }

    /// A geodetic fix as a `foxglove.LocationFix` on `/nav/fix`.
    pub fn write_fix(&mut self, fix: &Fix) -> Result<(), LogError> {
        self.check_state()?;
        let ch = self.channel(FIX_TOPIC, Kind::Fix);
        let mut buf = std::mem::take(&mut self.scratch);
        let r = encode::encode_fix(fix, &mut buf)
            .map_err(|source| LogError::Encode { topic: FIX_TOPIC.to_string(), source });
        let t = log_time(fix.time_utc_ns);
        let r = r.and_then(|()| self.write_message(ch, t, t, &buf));
        self.scratch = buf;
        r
    }

    /// A log line as a `foxglove.Log` on `/log`.
    pub fn write_log(
        &mut self,
        time_utc_ns: i64,
        level: LogLevel,
        name: &str,
        message: &str,
    ) -> Result<(), LogError> {
        self.check_state()?;
        let ch = self.channel(LOG_TOPIC, Kind::Log);
        let mut buf = std::mem::take(&mut self.scratch);
        let r = encode::encode_log(time_utc_ns, level, name, message, &mut buf)
            .map_err(|source| LogError::Encode { topic: LOG_TOPIC.to_string(), source });
        let t = log_time(time_utc_ns);
        let r = r.and_then(|()| self.write_message(ch, t, t, &buf));
        self.scratch = buf;
        r
    }

    /// Any JSON value on its own topic (`/registration/state`, `/health`...).
    pub fn write_json(
        &mut self,
        topic: &str,
        time_utc_ns: i64,
        value: &serde_json::Value,
    ) -> Result<(), LogError> {
        self.check_state()?;
        let ch = match self.by_topic.get(topic) {
            Some(&ch) if self.channels.get(ch).is_some_and(|c| c.kind == Kind::Json) => ch,
            Some(_) => return Err(LogError::BadTopic(topic.to_string())),
            None => {
                let ok = topic.starts_with('/')
                    && topic.len() > 1
                    && !topic.starts_with(RAW_PREFIX)
                    && topic.bytes().all(|b| b.is_ascii_graphic());
                if !ok {
                    return Err(LogError::BadTopic(topic.to_string()));
                }
                self.channel(topic, Kind::Json)
            }
        };
        let mut buf = std::mem::take(&mut self.scratch);
        buf.clear();
        let r = serde_json::to_writer(&mut buf, value)
            .map_err(|source| LogError::Encode { topic: topic.to_string(), source });
        let t = log_time(time_utc_ns);
        let r = r.and_then(|()| self.write_message(ch, t, t, &buf));
        self.scratch = buf;
        r
    }

    /// Closes the open chunk if it is due. Call at least every half flush
    /// period (see [`Self::next_flush_due`]).
    pub fn tick(&mut self) {
        self.tick_at(Instant::now());
    }

    /// When the open chunk must be closed, if one is open.
    pub fn next_flush_due(&self) -> Option<Instant> {
        let since = self.file.as_ref()?.unflushed_since?;
        Some(since + self.settings.flush_period)
    }

    /// Closes the open chunk now (flush + sync), whatever its age.
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.check_state()?;
        match self.close_chunk() {
            Ok(()) => Ok(()),
            Err(reason) => Err(self.fail(reason)),
        }
    }

    /// Finishes the current file with its summary and footer (the SIGTERM
    /// path) and returns the final figures.
    /// An error if logging had failed earlier (the figures are then in
    /// [`Self::health`] before calling this).
    pub fn finish(mut self) -> Result<LogHealth, LogError> {
        if let Err(reason) = self.finish_file() {
            return Err(self.fail(reason));
        }
        if let LogState::Failed { reason, .. } = &self.state {
            return Err(LogError::Failed(reason.clone()));
        }
        Ok(self.health())
    }

    /// The figures for the health socket.
    pub fn health(&self) -> LogHealth {
        let file_bytes = self.file.as_ref().map_or(0, |f| f.bytes.load(Ordering::Relaxed));
        LogHealth {
            state: self.state.clone(),
            file: self.file.as_ref().map(|f| f.path.clone()),
            file_bytes,
            total_bytes: self.total_bytes_closed + file_bytes,
            files: self.files,
            chunks: self.chunks,
            messages: self.channels.iter().map(|c| (c.topic.clone(), c.messages)).collect(),
            dropped: self.dropped,
            last_flush_utc_ns: self.last_flush_utc_ns,
            disk_free_bytes: self.storage.free_bytes(),
        }
    }

    /// After a failure (an operator freed disk space), lets the next
    /// message open a new file. Returns false if free space is still under
    /// the floor (or under one chunk, so a disk that is still full does not
    /// collect an empty file per retry) or logging had not failed.
    pub fn retry(&mut self) -> bool {
        if !matches!(self.state, LogState::Failed { .. }) {
            return false;
        }
        if let Some(free) = self.storage.free_bytes()
            && free < self.settings.min_free_bytes.max(self.settings.chunk_bytes)
        {
            return false;
        }
        tracing::warn!("MCAP log restarting after failure");
        self.state = LogState::Waiting;
        true
    }

    pub fn state(&self) -> &LogState {
        &self.state
    }

    pub fn settings(&self) -> &LogSettings {
        &self.settings
    }

    /// The file being written, if any.
    pub fn current_file(&self) -> Option<&Path> {
        self.file.as_ref().map(|f| f.path.as_path())
    }

    // -----------------------------------------------------------------------

    fn check_state(&mut self) -> Result<(), LogError> {
        if matches!(self.state, LogState::Failed { .. }) {
            self.dropped += 1;
            return Err(LogError::Stopped);
        }
        Ok(())
    }

    fn channel(&mut self, topic: &str, kind: Kind) -> usize {
        if let Some(&ch) = self.by_topic.get(topic) {
            return ch;
        }
        let ch = self.channels.len();
        self.channels.push(Channel { topic: topic.to_string(), kind, messages: 0, sequence: 0 });
        self.by_topic.insert(topic.to_string(), ch);
        ch
    }

    fn tick_at(&mut self, now: Instant) {
        let due = self.file.as_ref().and_then(|f| f.unflushed_since).is_some_and(|since| {
            now.saturating_duration_since(since) >= self.settings.flush_period
        });
        if due && let Err(reason) = self.close_chunk() {
            self.fail(reason);
        }
    }

    fn write_message(
        &mut self,
        ch: usize,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), LogError> {
        match self.try_write(ch, log_time, publish_time, data) {
            Ok(()) => {
                self.tick_at(Instant::now());
                if let LogState::Failed { reason, .. } = &self.state {
                    return Err(LogError::Failed(reason.clone()));
                }
                Ok(())
            }
            Err(reason) => {
                self.dropped += 1;
                Err(self.fail(reason))
            }
        }
    }

    fn try_write(
        &mut self,
        ch: usize,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), String> {
        if let Some(f) = &self.file {
            let age = log_time.saturating_sub(f.first_log_time);
            if f.bytes.load(Ordering::Relaxed) >= self.settings.rotate_bytes
                || age >= self.settings.rotate_duration_ns
            {
                self.finish_file()?;
            }
        }
        if self.file.is_none() {
            self.open_file(log_time)?;
        }
        let record_bytes = data.len() as u64 + 31;
        let needs_close = self.file.as_ref().is_some_and(|f| {
            f.chunk_bytes > 0 && f.chunk_bytes + record_bytes > self.settings.chunk_bytes
        });
        if needs_close {
            self.close_chunk()?;
        }
        let channel = self.channels.get_mut(ch).ok_or("unknown channel")?;
        let Some(f) = self.file.as_mut() else {
            return Err("no open file".to_string());
        };
        let id = match f.ids.get(ch).copied().flatten() {
            Some(id) => id,
            None => {
                let (name, enc, schema) = channel.kind.schema(&channel.topic, &self.raw_schema);
                let sid = f.mcap.add_schema(&name, enc, &schema).map_err(why)?;
                let cid = f
                    .mcap
                    .add_channel(
                        sid,
                        &channel.topic,
                        channel.kind.message_encoding(),
                        &BTreeMap::new(),
                    )
                    .map_err(why)?;
                if f.ids.len() <= ch {
                    f.ids.resize(ch + 1, None);
                }
                if let Some(slot) = f.ids.get_mut(ch) {
                    *slot = Some(cid);
                }
                f.chunk_bytes += schema.len() as u64 + channel.topic.len() as u64 + 64;
                cid
            }
        };
        let header =
            MessageHeader { channel_id: id, sequence: channel.sequence, log_time, publish_time };
        f.mcap.write_to_known_channel(&header, data).map_err(why)?;
        channel.sequence = channel.sequence.wrapping_add(1);
        channel.messages += 1;
        f.chunk_bytes += record_bytes;
        f.unflushed_since.get_or_insert_with(Instant::now);
        Ok(())
    }

    fn open_file(&mut self, start_log_time: u64) -> Result<(), String> {
        if let Some(free) = self.storage.free_bytes()
            && free < self.settings.min_free_bytes
        {
            return Err(low_disk(free, self.settings.min_free_bytes));
        }
        let start_ns = i64::try_from(start_log_time).unwrap_or(i64::MAX);
        let name = file_name(&self.settings.file_name, &self.settings.vehicle, start_ns);
        let NewFile { path, writer, sync } = self
            .storage
            .create(&name)
            .map_err(|e| format!("cannot create log file {name}: {e}"))?;
        let bytes = Arc::new(AtomicU64::new(0));
        let counted = Counted { inner: writer, pos: 0, shared: bytes.clone() };
        let options = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .compression_level(self.settings.zstd_level)
            // One core for compression: the vehicle computer has two, shared
            // with the pipeline.
            .compression_threads(0)
            // Chunks are closed here (period, size), never by the library.
            .chunk_size(None)
            // Chunks built in memory and written whole: nothing on disk is
            // ever rewritten, so a cut-off file is a clean prefix.
            .disable_seeking(true)
            .library(concat!("seafuse ", env!("CARGO_PKG_VERSION")));
        let mut mcap =
            options.create(counted).map_err(|e| format!("{}: {}", path.display(), why(e)))?;
        let metadata = Metadata {
            name: "seafuse".to_string(),
            metadata: BTreeMap::from([
                ("vehicle".to_string(), self.settings.vehicle.clone()),
                ("start_utc_ns".to_string(), start_ns.to_string()),
                ("seafuse_version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
            ]),
        };
        mcap.write_metadata(&metadata).map_err(|e| format!("{}: {}", path.display(), why(e)))?;
        self.files += 1;
        self.state = LogState::Logging;
        self.file = Some(OpenFile {
            mcap,
            path,
            sync,
            bytes,
            ids: Vec::new(),
            first_log_time: start_log_time,
            chunk_bytes: 0,
            unflushed_since: None,
        });
        Ok(())
    }

    fn close_chunk(&mut self) -> Result<(), String> {
        let Some(f) = self.file.as_mut() else {
            return Ok(());
        };
        if f.chunk_bytes == 0 && f.unflushed_since.is_none() {
            return Ok(());
        }
        f.mcap.flush().map_err(|e| format!("{}: {}", f.path.display(), why(e)))?;
        (f.sync)(self.settings.fsync).map_err(|e| format!("{}: sync: {e}", f.path.display()))?;
        f.chunk_bytes = 0;
        f.unflushed_since = None;
        self.chunks += 1;
        self.last_flush_utc_ns = Some(utc_now_ns());
        if let Some(free) = self.storage.free_bytes()
            && free < self.settings.min_free_bytes
        {
            // Stop while there is still room for a clean summary.
            let reason = low_disk(free, self.settings.min_free_bytes);
            self.finish_file()?;
            return Err(reason);
        }
        Ok(())
    }

    fn finish_file(&mut self) -> Result<(), String> {
        let Some(mut f) = self.file.take() else {
            return Ok(());
        };
        let had_chunk = f.chunk_bytes > 0 || f.unflushed_since.is_some();
        let r = f
            .mcap
            .finish()
            .map_err(|e| format!("{}: finishing: {}", f.path.display(), why(e)))
            .and_then(|_| {
                (f.sync)(self.settings.fsync)
                    .map_err(|e| format!("{}: sync: {e}", f.path.display()))
            });
        if had_chunk {
            self.chunks += 1;
        }
        self.total_bytes_closed += f.bytes.load(Ordering::Relaxed);
        if r.is_ok() {
            self.last_flush_utc_ns = Some(utc_now_ns());
        }
        r
    }

    /// Enters the failed state (loudly, once) and drops the open file: what
    /// was flushed stays readable, and `seafuse recover` can finish it.
    fn fail(&mut self, reason: String) -> LogError {
        if !matches!(self.state, LogState::Failed { .. }) {
            tracing::error!(%reason, "MCAP log stopped");
            self.state = LogState::Failed { reason: reason.clone(), since_utc_ns: utc_now_ns() };
        }
        if let Some(f) = self.file.take() {
            self.total_bytes_closed += f.bytes.load(Ordering::Relaxed);
            // Dropping the mcap writer tries to write a summary; on a full
            // disk that fails quietly, which is what we want.
            drop(f);
        }
        LogError::Failed(reason)
    }
}

/// The mcap error with its I/O cause spelled out ("No space left on device").
fn why(e: mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => io.to_string(),
        other => other.to_string(),
    }
}

fn low_disk(free: u64, min: u64) -> String {
    format!("disk nearly full: {} MiB free, below log.min_free_mib = {} MiB", free >> 20, min >> 20)
}
