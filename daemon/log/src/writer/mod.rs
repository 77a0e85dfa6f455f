//! [`LogWriter`]: the one owner of the open MCAP file.

mod channel;
mod conversion;
mod converted;
mod error;
mod file;
mod health;
mod settings;
mod side_thread;
mod tap;

pub use channel::{FIX_TOPIC, LOG_TOPIC, POSE_TOPIC, RAW_PREFIX, SWATH_TOPIC};
pub use conversion::{ConvertError, Converted, ConvertedFormat, ConvertedHealth, Converter};
pub use converted::{SIDE_QUEUE_BYTES, SideMode};
pub use error::LogError;
pub use health::{LogHealth, LogState};
pub use settings::{ChunkClock, LogSettings};
pub use tap::{MessageTap, TappedChannel};

use super::encode::{self, Fix, JsonSchema, LogLevel, PoseRecord, SwathEncoder};
use super::frames::{FrameTree, SonarMount, TF_TOPIC};
use super::storage::{DirStorage, Storage};
use super::totals::{CORRECTION_TOPIC, SwathTotals};
use channel::Channels;
use error::FileError;
use file::{OpenFile, low_disk};
use seafuse_config::LogConfig;
use seafuse_core::sounding::Swath;
use std::path::Path;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

/// The MCAP log writer. Synchronous and owned by one sink task (run it on a
/// blocking thread): every method returns promptly, never panics on I/O
/// errors, and after a failure only counts what it had to drop.
///
/// Durability: chunks are zstd-compressed in memory and written whole, so
/// the file on disk is always a sequence of complete records plus at most
/// one partial record at its end. A chunk is closed (written, flushed and
/// synced per [`FsyncPolicy`](seafuse_config::FsyncPolicy)) when it is
/// older than the flush period (on the next write or [`LogWriter::tick`])
/// or larger than the chunk size.
/// Call `tick` at least every half flush period so a quiet log still
/// flushes on time. [`LogWriter::finish`] writes the summary and footer.
pub struct LogWriter {
    settings: LogSettings,
    storage: Box<dyn Storage>,
    file: Option<OpenFile>,
    channels: Channels,
    state: LogState,
    files: u32,
    chunks: u64,
    total_bytes_closed: u64,
    dropped: u64,
    last_flush_utc_ns: Option<i64>,
    scratch: Vec<u8>,
    frame: String,
    swath_encoder: SwathEncoder,
    frames: FrameTree,
    side: Vec<u8>,
    tap: Option<Box<dyn MessageTap>>,
    /// The converted file beside the open file (`converted.rs`).
    converted: Option<converted::ConvertedSide>,
    /// The model waiting for the mission frame (`model.rs`).
    pub(crate) pending_model: Option<encode::ModelRecord>,
    /// Data time of the first pose: the model's messages carry it.
    pub(crate) first_pose_ns: Option<i64>,
    /// What the swath being written adds to its file's totals.
    pending_swath: Option<SwathTotals>,
}

/// The scratch buffer's size at start, and the most it keeps between
/// messages: a swath of a few thousand soundings fits under it.
const SCRATCH_BYTES: usize = 64 * 1024;
const SCRATCH_KEEP_BYTES: usize = 4 << 20;

fn utc_now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
        .unwrap_or(0)
}

fn log_time(ns: i64) -> u64 {
    u64::try_from(ns).unwrap_or(0)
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
            channels: Channels::default(),
            state: LogState::Waiting,
            files: 0,
            chunks: 0,
            total_bytes_closed: 0,
            dropped: 0,
            last_flush_utc_ns: None,
            scratch: Vec::with_capacity(SCRATCH_BYTES),
            frame: String::new(),
            swath_encoder: SwathEncoder::default(),
            frames: FrameTree::default(),
            side: Vec::new(),
            tap: None,
            converted: None,
            pending_model: None,
            first_pose_ns: None,
            pending_swath: None,
        }
    }

    /// Takes `buf` back as the scratch buffer, unless one message (the
    /// model, a grid) made it far larger than the usual ones: the log
    /// thread would hold that peak for the rest of the run.
    fn keep_scratch(&mut self, mut buf: Vec<u8>) {
        if buf.capacity() > SCRATCH_KEEP_BYTES {
            buf = Vec::with_capacity(SCRATCH_BYTES);
        }
        self.scratch = buf;
    }

    /// The same writer also writing each file converted beside it
    /// (`log.ros2`: [`crate::ros2_live`]), from its first message on, on
    /// its own thread; `mode` says what a full queue does (a replay:
    /// [`SideMode::Wait`]).
    #[must_use]
    pub fn with_converter(mut self, converter: Box<dyn Converter>, mode: SideMode) -> Self {
        self.converted = Some(converted::ConvertedSide::new(converter, mode, &self.settings));
        self
    }

    /// The same writer closing chunks on `clock` (before its first message).
    #[must_use]
    pub fn with_chunk_clock(mut self, clock: ChunkClock) -> Self {
        self.settings.chunk_clock = clock;
        self
    }

    /// The same writer describing the vehicle: the sonar's mounting for the
    /// frame tree, and the configuration recorded in every file (before
    /// its first message).
    #[must_use]
    pub fn with_recorded(mut self, sonar: SonarMount, config_toml: Option<String>) -> Self {
        self.frames.sonar = sonar;
        self.settings.config_toml = config_toml;
        self
    }

    /// The same writer also offering every message it logs to `tap`.
    #[must_use]
    pub fn with_tap(mut self, tap: Box<dyn MessageTap>) -> Self {
        self.tap = Some(tap);
        self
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
        let ch = self.channels.raw(sensor)?;
        let mut buf = std::mem::take(&mut self.scratch);
        encode::raw_prefix(bytes.len(), &mut buf);
        buf.extend_from_slice(bytes);
        encode::raw_suffix(rx_mono_ns, &mut buf);
        let t = log_time(rx_utc_ns);
        let r = self.write_message(ch, t, t, &buf);
        self.keep_scratch(buf);
        r
    }

    /// A filtered swath as a `foxglove.PointCloud` on `/mbes/swath`.
    pub fn write_swath(&mut self, swath: &Swath) -> Result<(), LogError> {
        self.check_state()?;
        let ch = self.channels.swath();
        let mut buf = std::mem::take(&mut self.scratch);
        let r = self
            .swath_encoder
            .encode(swath, &mut buf)
            .map_err(|source| LogError::Encode { topic: SWATH_TOPIC.to_string(), source });
        let t = log_time(swath.time_utc_ns);
        self.pending_swath = Some(SwathTotals::of(swath));
        let r = r.and_then(|()| self.write_message(ch, t, t, &buf));
        self.pending_swath = None;
        self.keep_scratch(buf);
        r
    }

    /// The frame tree at a pose on `/tf`, then the vehicle pose as a
    /// `foxglove.PoseInFrame` on `/nav/pose`, and the track on `/nav/track`
    /// when it is due (see `frames.rs`). The tree comes first, so that a
    /// reader (`seafuse convert`) knows the mission frame before anything
    /// placed in it, in every file of a rotated log.
    pub fn write_pose(&mut self, pose: &PoseRecord) -> Result<(), LogError> {
        self.check_state()?;
        let (mut tf, mut track) =
            (std::mem::take(&mut self.scratch), std::mem::take(&mut self.side));
        let r = self
            .frames
            .on_pose(pose, &mut tf, &mut track)
            .map_err(|source| LogError::Encode { topic: TF_TOPIC.to_string(), source });
        let t = log_time(pose.time_utc_ns);
        let r = r.and_then(|track_due| {
            let ch = self.channels.tf();
            self.write_message(ch, t, t, &tf)?;
            self.scratch = std::mem::take(&mut tf);
            self.write_pose_only(pose)?;
            if track_due {
                let ch = self.channels.track();
                self.write_message(ch, t, t, &track)?;
            }
            self.first_pose_ns.get_or_insert(pose.time_utc_ns);
            if self.pending_model.is_some() {
                self.write_pending_model()?;
            }
            Ok(())
        });
        if self.scratch.capacity() < tf.capacity() {
            self.keep_scratch(tf);
        }
        self.side = track;
        r
    }

    fn write_pose_only(&mut self, pose: &PoseRecord) -> Result<(), LogError> {
        self.check_state()?;
        let ch = self.channels.pose();
        let mut buf = std::mem::take(&mut self.scratch);
        let mut frame = std::mem::take(&mut self.frame);
        let r = encode::encode_pose(pose, &mut frame, &mut buf)
            .map_err(|source| LogError::Encode { topic: POSE_TOPIC.to_string(), source });
        let t = log_time(pose.time_utc_ns);
        let r = r.and_then(|()| self.write_message(ch, t, t, &buf));
        self.keep_scratch(buf);
        self.frame = frame;
        r
    }

    /// A geodetic fix as a `foxglove.LocationFix` on `/nav/fix`.
    pub fn write_fix(&mut self, fix: &Fix) -> Result<(), LogError> {
        self.check_state()?;
        let ch = self.channels.fix();
        let mut buf = std::mem::take(&mut self.scratch);
        let r = encode::encode_fix(fix, &mut buf)
            .map_err(|source| LogError::Encode { topic: FIX_TOPIC.to_string(), source });
        let t = log_time(fix.time_utc_ns);
        let r = r.and_then(|()| self.write_message(ch, t, t, &buf));
        self.keep_scratch(buf);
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
        let ch = self.channels.log();
        let mut buf = std::mem::take(&mut self.scratch);
        let r = encode::encode_log(time_utc_ns, level, name, message, &mut buf)
            .map_err(|source| LogError::Encode { topic: LOG_TOPIC.to_string(), source });
        let t = log_time(time_utc_ns);
        let r = r.and_then(|()| self.write_message(ch, t, t, &buf));
        self.keep_scratch(buf);
        r
    }

    /// Any JSON value on its own topic (`/registration/state`, `/health`...),
    /// declared as `seafuse.<topic>` `{"type":"object"}` unless the topic
    /// already has a schema ([`Self::write_json_as`]).
    pub fn write_json(
        &mut self,
        topic: &str,
        time_utc_ns: i64,
        value: &serde_json::Value,
    ) -> Result<(), LogError> {
        self.write_json_value(topic, None, time_utc_ns, value)
    }

    /// A JSON value on a topic whose channel declares `schema` (a
    /// well-known name readers key on); a topic keeps the schema it was
    /// first written with, and another one is refused.
    /// `value` is serialized straight into the message buffer, so a big
    /// message (the model, a grid) is not first copied into a JSON tree.
    pub fn write_json_as<T: serde::Serialize + ?Sized>(
        &mut self,
        topic: &str,
        schema: JsonSchema,
        time_utc_ns: i64,
        value: &T,
    ) -> Result<(), LogError> {
        self.write_json_value(topic, Some(schema), time_utc_ns, value)
    }

    fn write_json_value<T: serde::Serialize + ?Sized>(
        &mut self,
        topic: &str,
        schema: Option<JsonSchema>,
        time_utc_ns: i64,
        value: &T,
    ) -> Result<(), LogError> {
        self.check_state()?;
        let ch = self.channels.json(topic, schema)?;
        let mut buf = std::mem::take(&mut self.scratch);
        buf.clear();
        let r = serde_json::to_writer(&mut buf, value)
            .map_err(|source| LogError::Encode { topic: topic.to_string(), source });
        let t = log_time(time_utc_ns);
        let r = r.and_then(|()| self.write_message(ch, t, t, &buf));
        self.keep_scratch(buf);
        r
    }

    /// Closes the open chunk if it is due. Call at least every half flush
    /// period (see [`Self::next_flush_due`]).
    pub fn tick(&mut self) {
        if self.settings.chunk_clock == ChunkClock::Host {
            self.tick_at(Instant::now());
        }
    }

    /// When the open chunk must be closed, if one is open.
    pub fn next_flush_due(&self) -> Option<Instant> {
        let since = self.file.as_ref()?.unflushed_since()?;
        Some(since + self.settings.flush_period)
    }

    /// Closes the open chunk now (flush + sync), whatever its age.
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.check_state()?;
        match self.close_chunk() {
            Ok(()) => {
                if let Some(c) = &self.converted {
                    c.flushed();
                }
                Ok(())
            }
            Err(reason) => Err(self.fail(reason)),
        }
    }

    /// Finishes the current file with its summary and footer (the SIGTERM
    /// path) and returns the final figures.
    /// An error if logging had failed earlier (the figures are then in
    /// [`Self::health`] before calling this).
    pub fn finish(mut self) -> Result<LogHealth, LogError> {
        let r = self.finish_file();
        // The converted file is complete before the figures are taken.
        if let Some(c) = self.converted.as_mut() {
            c.stop();
        }
        if let Err(reason) = r {
            return Err(self.fail(reason));
        }
        if let LogState::Failed { reason, .. } = &self.state {
            return Err(LogError::Failed(reason.clone()));
        }
        Ok(self.health())
    }

    /// The figures for the health socket.
    pub fn health(&self) -> LogHealth {
        let file_bytes = self.file.as_ref().map_or(0, OpenFile::bytes);
        LogHealth {
            state: self.state.clone(),
            file: self.file.as_ref().map(|f| f.path().to_path_buf()),
            file_bytes,
            total_bytes: self.total_bytes_closed + file_bytes,
            files: self.files,
            chunks: self.chunks,
            messages: self.channels.messages(),
            dropped: self.dropped,
            last_flush_utc_ns: self.last_flush_utc_ns,
            disk_free_bytes: self.storage.free_bytes(),
            converted: self.converted.as_ref().map(converted::ConvertedSide::health),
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

    /// Sets the mission frame from the pose the caller counts as the
    /// first (the service: the first swath its core task saw), so that the
    /// frame, and the model and grids placed in it, do not depend on which
    /// poses reached the log (a live log may drop processed entries). A
    /// later pose in the same zone keeps it. Writes the model if it waits.
    pub fn set_mission(
        &mut self,
        time_utc_ns: i64,
        utm_zone: i8,
        easting: f64,
        northing: f64,
    ) -> Result<(), LogError> {
        if self.frames.mission().is_none() {
            self.frames.origin(utm_zone, easting, northing);
        }
        self.first_pose_ns.get_or_insert(time_utc_ns);
        self.write_pending_model()
    }

    /// The mission frame's zone and origin on the grid, once the first
    /// pose has set them (see `frames.rs`).
    pub(crate) fn mission_origin(&self) -> Option<(i8, [f64; 2])> {
        self.frames.mission()
    }

    /// The file being written, if any.
    pub fn current_file(&self) -> Option<&Path> {
        self.file.as_ref().map(OpenFile::path)
    }

    // -----------------------------------------------------------------------

    fn check_state(&mut self) -> Result<(), LogError> {
        if matches!(self.state, LogState::Failed { .. }) {
            self.dropped += 1;
            return Err(LogError::Stopped);
        }
        Ok(())
    }

    fn tick_at(&mut self, now: Instant) {
        let due = self.file.as_ref().and_then(OpenFile::unflushed_since).is_some_and(|since| {
            now.saturating_duration_since(since) >= self.settings.flush_period
        });
        if due && let Err(reason) = self.close_chunk() {
            self.fail(reason);
        }
    }

    /// [`ChunkClock::Data`]: closes the open chunk once the message just
    /// written at `log_time` is a flush period past the chunk's first.
    fn close_chunk_spanning(&mut self, log_time: u64) {
        let period = u64::try_from(self.settings.flush_period.as_nanos()).unwrap_or(u64::MAX);
        let due = self
            .file
            .as_ref()
            .and_then(OpenFile::chunk_first_log_time)
            .is_some_and(|first| log_time.saturating_sub(first) >= period);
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
        if let (Some(tap), Some(c)) = (self.tap.as_mut(), self.channels.get_mut(ch)) {
            let channel = TappedChannel {
                id: ch,
                topic: &c.topic,
                message_encoding: c.message_encoding,
                schema_name: &c.schema_name,
                schema_encoding: c.schema_encoding,
                schema: c.schema,
            };
            tap.message(channel, log_time, data);
        }
        match self.try_write(ch, log_time, publish_time, data) {
            Ok(()) => {
                match self.settings.chunk_clock {
                    ChunkClock::Host => self.tick_at(Instant::now()),
                    ChunkClock::Data => self.close_chunk_spanning(log_time),
                }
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
    ) -> Result<(), FileError> {
        if self.file.as_ref().is_some_and(|f| f.rotation_due(log_time, &self.settings)) {
            self.finish_file()?;
        }
        if self.file.is_none() {
            self.open_file(log_time)?;
        }
        if self.file.as_ref().is_some_and(|f| f.chunk_full(data.len(), self.settings.chunk_bytes)) {
            self.close_chunk()?;
        }
        let swath = self.pending_swath.take();
        let channel = self.channels.get_mut(ch).ok_or(FileError::UnknownChannel)?;
        let f = self.file.as_mut().ok_or(FileError::NoFile)?;
        f.write(ch, channel, log_time, publish_time, data)?;
        if let Some(t) = f.totals_mut() {
            if channel.topic == SWATH_TOPIC {
                t.add_swath(swath);
            } else if channel.topic == CORRECTION_TOPIC {
                t.add_correction(channel.message_encoding, data);
            }
        }
        if let Some(c) = self.converted.as_mut() {
            let tapped = TappedChannel {
                id: ch,
                topic: &channel.topic,
                message_encoding: channel.message_encoding,
                schema_name: &channel.schema_name,
                schema_encoding: channel.schema_encoding,
                schema: channel.schema,
            };
            c.write(tapped, channel.sequence, log_time, publish_time, data);
        }
        channel.sequence = channel.sequence.wrapping_add(1);
        channel.messages += 1;
        Ok(())
    }

    fn open_file(&mut self, start_log_time: u64) -> Result<(), FileError> {
        let file = OpenFile::create(self.storage.as_mut(), &self.settings, start_log_time)?;
        if let Some(c) = self.converted.as_mut() {
            c.open(self.storage.as_mut(), &self.settings, file.path(), start_log_time);
        }
        self.files += 1;
        self.state = LogState::Logging;
        self.file = Some(file);
        Ok(())
    }

    fn close_chunk(&mut self) -> Result<(), FileError> {
        let Some(f) = self.file.as_mut() else {
            return Ok(());
        };
        if !f.has_open_chunk() {
            return Ok(());
        }
        f.close_chunk(self.settings.fsync)?;
        if let Some(c) = self.converted.as_mut() {
            c.close_chunk();
        }
        self.chunks += 1;
        self.last_flush_utc_ns = Some(utc_now_ns());
        if let Some(reason) = low_disk(self.storage.as_ref(), &self.settings) {
            // Stop while there is still room for a clean summary.
            self.finish_file()?;
            return Err(reason);
        }
        Ok(())
    }

    fn finish_file(&mut self) -> Result<(), FileError> {
        let Some(mut f) = self.file.take() else {
            return Ok(());
        };
        let had_chunk = f.has_open_chunk();
        let r = f.finish(self.settings.fsync);
        if let Some(c) = self.converted.as_mut() {
            c.finish();
        }
        if had_chunk {
            self.chunks += 1;
        }
        self.total_bytes_closed += f.bytes();
        if r.is_ok() {
            self.last_flush_utc_ns = Some(utc_now_ns());
        }
        r
    }

    /// Enters the failed state (loudly, once) and drops the open file: what
    /// was flushed stays readable, and `seafuse recover` can finish it.
    fn fail(&mut self, reason: FileError) -> LogError {
        let reason = reason.to_string();
        if !matches!(self.state, LogState::Failed { .. }) {
            tracing::error!(%reason, "MCAP log stopped");
            self.state = LogState::Failed { reason: reason.clone(), since_utc_ns: utc_now_ns() };
        }
        if let Some(c) = self.converted.as_mut() {
            c.drop_file();
        }
        if let Some(f) = self.file.take() {
            self.total_bytes_closed += f.bytes();
            // Dropping the mcap writer tries to write a summary; on a full
            // disk that fails quietly, which is what we want.
            drop(f);
        }
        LogError::Failed(reason)
    }
}
