//! The writer's errors: [`LogError`] for callers, [`FileError`] for why a
//! file stopped taking data (the reason health reports).

use crate::mcap_reason::McapReason;
use mcap::McapError;
use std::io;
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// Logging has stopped; the reason is in [`LogHealth`](super::LogHealth).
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
    #[error("grid on {topic}: {what}")]
    BadGrid { topic: String, what: String },
    #[error("topic {topic:?} is logged with schema {schema}")]
    SchemaConflict { topic: String, schema: String },
}

/// Why logging into the open file stopped; its text is the
/// [`LogState::Failed`](super::LogState::Failed) reason.
#[derive(Debug, thiserror::Error)]
pub(super) enum FileError {
    #[error("disk nearly full: {} MiB free, below log.min_free_mib = {} MiB", .free >> 20, .min >> 20)]
    LowDisk { free: u64, min: u64 },
    #[error("cannot create log file {name}: {source}")]
    Create { name: String, source: io::Error },
    /// Starting the file (header, metadata) or closing a chunk failed.
    #[error("{}: {}", .path.display(), McapReason(.source))]
    Write { path: PathBuf, source: McapError },
    #[error("{}: sync: {source}", .path.display())]
    Sync { path: PathBuf, source: io::Error },
    #[error("{}: finishing: {}", .path.display(), McapReason(.source))]
    Finish { path: PathBuf, source: McapError },
    /// A schema, channel or message record did not go in.
    #[error("{}", McapReason(.source))]
    Record { source: McapError },
    #[error("unknown channel")]
    UnknownChannel,
    #[error("no open file")]
    NoFile,
}
