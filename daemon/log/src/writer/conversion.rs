//! What converts the log file's messages for the file beside it
//! (`converted.rs`): the [`Converter`] and its results, and the figures
//! of the converted files.

use super::tap::TappedChannel;
use serde::Serialize;
use std::path::PathBuf;
use std::sync::{Mutex, PoisonError};

/// What a converted file declares: its MCAP profile and encodings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvertedFormat {
    /// File name `<stem>.<suffix>.mcap`.
    pub suffix: &'static str,
    pub profile: &'static str,
    pub message_encoding: &'static str,
    pub schema_encoding: &'static str,
}

/// One message converted, with the schema of its topic.
#[derive(Debug, Clone, PartialEq)]
pub struct Converted {
    pub format: ConvertedFormat,
    pub schema_name: &'static str,
    pub schema: &'static str,
    pub data: Vec<u8>,
}

/// Why a message did not convert. `kind` groups errors for the log:
/// each kind is said once per file, not once per message.
#[derive(Debug, thiserror::Error)]
#[error("{source}")]
pub struct ConvertError {
    pub kind: &'static str,
    #[source]
    pub source: Box<dyn std::error::Error + Send + Sync>,
}

/// Converts each message the log file takes, in the order it takes them,
/// on the converted file's own thread.
pub trait Converter: Send {
    fn format(&self) -> ConvertedFormat;
    /// `Err`: the message is left out of the converted file. `data` is
    /// the message's bytes, given (not lent) so no copy is needed.
    fn convert(
        &mut self,
        channel: TappedChannel<'_>,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: Vec<u8>,
    ) -> Result<Converted, ConvertError>;
    /// A new file starts: what the conversion carries from one message to
    /// the next (the mission frame) starts again, as a reader of that file
    /// alone would.
    fn new_file(&mut self) {}
}

/// The converted files' figures, for the health socket's `log` answer.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ConvertedHealth {
    /// The file suffix (`ros2`).
    pub format: &'static str,
    /// The converted file being written, if any.
    pub file: Option<PathBuf>,
    /// Converted files started in this run.
    pub files: u32,
    /// Bytes written over all converted files of this run.
    pub total_bytes: u64,
    /// Messages written into converted files.
    pub messages: u64,
    /// Messages left out: they did not convert, or their file was closed.
    pub skipped: u64,
    /// Messages left out because the queue was full (live only).
    pub dropped: u64,
    /// Bytes waiting in the queue.
    pub queued_bytes: u64,
    /// The last thing that went wrong, if anything did.
    pub last_error: Option<String>,
}

pub(super) fn set_error(stats: &Mutex<ConvertedHealth>, e: String) {
    stats.lock().unwrap_or_else(PoisonError::into_inner).last_error = Some(e);
}
