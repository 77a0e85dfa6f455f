//! `[log]`: the crash-safe MCAP log.

use crate::Validator;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogConfig {
    /// Directory for MCAP files.
    pub dir: PathBuf,
    /// Close and flush the open chunk at least this often, seconds: the most a power cut can lose.
    pub flush_period_s: f64,
    /// Start a new file past this size, MiB.
    pub rotate_size_mib: u64,
    /// Start a new file past this duration, seconds.
    pub rotate_duration_s: f64,
    /// zstd level for chunks.
    pub zstd_level: i32,
}

impl Default for LogConfig {
    fn default() -> Self {
        Self {
            dir: PathBuf::from("/var/lib/seafuse/log"),
            flush_period_s: 2.0,
            rotate_size_mib: 1024,
            rotate_duration_s: 3600.0,
            zstd_level: 3,
        }
    }
}

impl LogConfig {
    pub(crate) fn validate(&self, v: &mut Validator) {
        v.check(!self.dir.as_os_str().is_empty(), "log.dir", "\"\"", "must be a directory path");
        v.range("log.flush_period_s", self.flush_period_s, 0.05, 5.0);
        v.check(
            (1..=1 << 20).contains(&self.rotate_size_mib),
            "log.rotate_size_mib",
            self.rotate_size_mib,
            "must be between 1 and 1048576",
        );
        v.range("log.rotate_duration_s", self.rotate_duration_s, 10.0, 86400.0);
        v.check(
            (1..=19).contains(&self.zstd_level),
            "log.zstd_level",
            self.zstd_level,
            "must be 1..=19",
        );
    }
}
