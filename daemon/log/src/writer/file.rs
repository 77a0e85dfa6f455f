//! One open MCAP file: started with its metadata, fed messages, its chunks
//! closed and synced, finished with its summary; and when a file is full.

use super::channel::Channel;
use super::error::FileError;
use super::settings::LogSettings;
use crate::storage::{NewFile, Storage, file_name};
use crate::totals::TotalsBuilder;
use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};
use seafuse_config::FsyncPolicy;
use std::collections::BTreeMap;
use std::io::{self, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// Bytes a message record adds to a chunk beside its data.
const MESSAGE_RECORD_BYTES: u64 = 31;
/// Bytes a channel record adds to a chunk beside its schema and topic.
const CHANNEL_RECORD_BYTES: u64 = 64;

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

pub(super) struct OpenFile {
    mcap: mcap::Writer<Counted>,
    path: PathBuf,
    sync: Box<dyn FnMut(FsyncPolicy) -> io::Result<()> + Send>,
    bytes: Arc<AtomicU64>,
    /// MCAP channel id per entry of the writer's channels, once used here.
    ids: Vec<Option<u16>>,
    first_log_time: u64,
    /// Uncompressed bytes in the open chunk.
    chunk_bytes: u64,
    /// When the oldest message not yet flushed was written.
    unflushed_since: Option<Instant>,
    /// The log time of the open chunk's first message.
    chunk_first_log_time: Option<u64>,
    /// What the file holds, for its `seafuse.totals` record (a seafuse
    /// log's file; a converted file has none).
    totals: Option<TotalsBuilder>,
}

/// The reason to stop when the disk holding the log is under
/// `log.min_free_mib`.
pub(super) fn low_disk(storage: &dyn Storage, settings: &LogSettings) -> Option<FileError> {
    let free = storage.free_bytes()?;
    let min = settings.min_free_bytes;
    (free < min).then_some(FileError::LowDisk { free, min })
}

impl OpenFile {
    /// A new file whose first message has log time `start_log_time`.
    pub(super) fn create(
        storage: &mut dyn Storage,
        settings: &LogSettings,
        start_log_time: u64,
    ) -> Result<Self, FileError> {
        if let Some(low) = low_disk(storage, settings) {
            return Err(low);
        }
        let start_ns = i64::try_from(start_log_time).unwrap_or(i64::MAX);
        let name = file_name(&settings.file_name, &settings.vehicle, start_ns);
        Self::create_named(storage, settings, start_log_time, name, None)
    }

    /// A new file named `name`: a seafuse log, or (`profile`) a converted
    /// one (`converted.rs`, no seafuse metadata) built the same crash-safe way.
    pub(super) fn create_named(
        storage: &mut dyn Storage,
        settings: &LogSettings,
        start_log_time: u64,
        name: String,
        profile: Option<&str>,
    ) -> Result<Self, FileError> {
        let start_ns = i64::try_from(start_log_time).unwrap_or(i64::MAX);
        let NewFile { path, writer, sync } =
            storage.create(&name).map_err(|source| FileError::Create { name, source })?;
        let bytes = Arc::new(AtomicU64::new(0));
        let counted = Counted { inner: writer, pos: 0, shared: bytes.clone() };
        let options = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .compression_level(settings.zstd_level)
            // One core for compression: the vehicle computer has two, shared
            // with the pipeline.
            .compression_threads(0)
            // Chunks are closed here (period, size), never by the library.
            .chunk_size(None)
            // Chunks built in memory and written whole: nothing on disk is
            // ever rewritten, so a cut-off file is a clean prefix.
            .disable_seeking(true)
            // The summary repeats schemas and channels in id order (mcap
            // ≥ 0.26), so a replay's file is the same bytes each time.
            .library(concat!("seafuse ", env!("CARGO_PKG_VERSION")));
        let options = match profile {
            Some(p) => options.profile(p),
            None => options,
        };
        let mut mcap = match options.create(counted) {
            Ok(m) => m,
            Err(source) => return Err(FileError::Write { path, source }),
        };
        if profile.is_some() {
            return Ok(Self::new(mcap, path, sync, bytes, start_log_time, None));
        }
        let metadata = Metadata {
            name: "seafuse".to_string(),
            metadata: BTreeMap::from([
                ("vehicle".to_string(), settings.vehicle.clone()),
                ("start_utc_ns".to_string(), start_ns.to_string()),
                ("seafuse_version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
            ]),
        };
        if let Err(source) = mcap.write_metadata(&metadata) {
            return Err(FileError::Write { path, source });
        }
        if let Some(toml) = &settings.config_toml {
            let config = Metadata {
                name: "seafuse.config".to_string(),
                metadata: BTreeMap::from([("seafused.toml".to_string(), toml.clone())]),
            };
            if let Err(source) = mcap.write_metadata(&config) {
                return Err(FileError::Write { path, source });
            }
        }
        Ok(Self::new(mcap, path, sync, bytes, start_log_time, Some(TotalsBuilder::default())))
    }

    fn new(
        mcap: mcap::Writer<Counted>,
        path: PathBuf,
        sync: Box<dyn FnMut(FsyncPolicy) -> io::Result<()> + Send>,
        bytes: Arc<AtomicU64>,
        start_log_time: u64,
        totals: Option<TotalsBuilder>,
    ) -> Self {
        Self {
            mcap,
            path,
            sync,
            bytes,
            ids: Vec::new(),
            first_log_time: start_log_time,
            chunk_bytes: 0,
            unflushed_since: None,
            chunk_first_log_time: None,
            totals,
        }
    }

    /// The totals of what was written so far (none for a converted file).
    pub(super) fn totals_mut(&mut self) -> Option<&mut TotalsBuilder> {
        self.totals.as_mut()
    }

    /// The file is full (`log.rotate_size_mib`) or spans
    /// `log.rotate_duration_s` by the time a message at `log_time` comes.
    pub(super) fn rotation_due(&self, log_time: u64, settings: &LogSettings) -> bool {
        let age = log_time.saturating_sub(self.first_log_time);
        self.bytes() >= settings.rotate_bytes || age >= settings.rotate_duration_ns
    }

    /// The open chunk has data and `data_len` more would take it past
    /// `chunk_limit` bytes.
    pub(super) fn chunk_full(&self, data_len: usize, chunk_limit: u64) -> bool {
        let record_bytes = data_len as u64 + MESSAGE_RECORD_BYTES;
        self.chunk_bytes > 0 && self.chunk_bytes + record_bytes > chunk_limit
    }

    /// Writes one message on the writer's channel `ch`, declaring the
    /// channel (and its schema) in this file first if it is new here.
    /// The channel's sequence is the caller's to advance.
    pub(super) fn write(
        &mut self,
        ch: usize,
        channel: &Channel,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), FileError> {
        let id = match self.ids.get(ch).copied().flatten() {
            Some(id) => id,
            None => {
                let sid = self
                    .mcap
                    .add_schema(&channel.schema_name, channel.schema_encoding, channel.schema)
                    .map_err(|source| FileError::Record { source })?;
                let cid = self
                    .mcap
                    .add_channel(sid, &channel.topic, channel.message_encoding, &BTreeMap::new())
                    .map_err(|source| FileError::Record { source })?;
                if self.ids.len() <= ch {
                    self.ids.resize(ch + 1, None);
                }
                if let Some(slot) = self.ids.get_mut(ch) {
                    *slot = Some(cid);
                }
                self.chunk_bytes +=
                    channel.schema.len() as u64 + channel.topic.len() as u64 + CHANNEL_RECORD_BYTES;
                cid
            }
        };
        let header =
            MessageHeader { channel_id: id, sequence: channel.sequence, log_time, publish_time };
        self.mcap
            .write_to_known_channel(&header, data)
            .map_err(|source| FileError::Record { source })?;
        self.chunk_bytes += data.len() as u64 + MESSAGE_RECORD_BYTES;
        self.unflushed_since.get_or_insert_with(Instant::now);
        self.chunk_first_log_time.get_or_insert(log_time);
        Ok(())
    }

    /// Something was written since the last chunk closed.
    pub(super) fn has_open_chunk(&self) -> bool {
        self.chunk_bytes > 0 || self.unflushed_since.is_some()
    }

    /// When the oldest message not yet flushed was written.
    pub(super) fn unflushed_since(&self) -> Option<Instant> {
        self.unflushed_since
    }

    /// The log time of the open chunk's first message, if one is open.
    pub(super) fn chunk_first_log_time(&self) -> Option<u64> {
        self.chunk_first_log_time
    }

    /// Closes the open chunk: written, flushed and synced per `fsync`.
    pub(super) fn close_chunk(&mut self, fsync: FsyncPolicy) -> Result<(), FileError> {
        if let Err(source) = self.mcap.flush() {
            return Err(FileError::Write { path: self.path.clone(), source });
        }
        (self.sync)(fsync).map_err(|source| FileError::Sync { path: self.path.clone(), source })?;
        self.chunk_bytes = 0;
        self.unflushed_since = None;
        self.chunk_first_log_time = None;
        Ok(())
    }

    /// Writes the totals, the summary and the footer, and syncs them per
    /// `fsync`.
    pub(super) fn finish(&mut self, fsync: FsyncPolicy) -> Result<(), FileError> {
        if let Some(m) = self.totals.take().and_then(|t| t.metadata())
            && let Err(e) = self.mcap.write_metadata(&m)
        {
            // The totals only spare a reader a pass: the file's summary
            // and footer, which make it a finished file, are still tried.
            tracing::warn!(path = %self.path.display(), "the file's totals were not written: {e}");
        }
        if let Err(source) = self.mcap.finish() {
            return Err(FileError::Finish { path: self.path.clone(), source });
        }
        (self.sync)(fsync).map_err(|source| FileError::Sync { path: self.path.clone(), source })
    }

    /// Bytes of this file that reached the file system.
    pub(super) fn bytes(&self) -> u64 {
        self.bytes.load(Ordering::Relaxed)
    }

    pub(super) fn path(&self) -> &Path {
        &self.path
    }
}
