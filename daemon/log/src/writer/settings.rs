//! [`LogSettings`]: the writer's settings, from `[log]` and the vehicle name.

use seafuse_config::{FsyncPolicy, LogConfig};
use std::time::Duration;

/// Which clock closes chunks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ChunkClock {
    /// The host's monotonic clock: live, a chunk is on disk within
    /// `flush_period` of its first message, whatever the data's times.
    #[default]
    Host,
    /// The messages' log times: a chunk closes once its messages span
    /// `flush_period`, and [`LogWriter::tick`](super::LogWriter::tick)
    /// does nothing. A replay uses it, so where chunks end (and so the
    /// file's bytes) depends on the data alone, not on how fast the
    /// replaying machine ran. The summary then leaves out its repeated
    /// schema and channel records (see `OpenFile::create`).
    Data,
}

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
    pub chunk_clock: ChunkClock,
    /// The configuration the service runs with, as TOML, recorded in every
    /// file as the metadata record `seafuse.config` (key `seafused.toml`),
    /// so that a log says how it was recorded.
    pub config_toml: Option<String>,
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
            chunk_clock: ChunkClock::Host,
            config_toml: None,
        }
    }
}
