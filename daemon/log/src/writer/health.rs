//! Where the log stands and what it has written, for the health socket.

use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;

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
    /// The converted file beside each log file (`log.ros2`); `None`: off.
    pub converted: Option<super::ConvertedHealth>,
}
