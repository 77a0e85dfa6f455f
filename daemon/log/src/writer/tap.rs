//! [`MessageTap`]: every message the writer logs, offered as it is written
//! to something else that shows it (the service's live view), encoded once.

/// A channel as the writer declares it in the file.
#[derive(Debug, Clone, Copy)]
pub struct TappedChannel<'a> {
    /// The writer's index for the channel: stable for the whole run, across
    /// file rotations.
    pub id: usize,
    pub topic: &'a str,
    pub message_encoding: &'a str,
    pub schema_name: &'a str,
    pub schema_encoding: &'a str,
    pub schema: &'a [u8],
}

/// Receives each message the writer logs, on the writer's thread, before
/// the writer touches the disk. It must return at once (offer and drop
/// rather than wait): the log thread is behind it, and raw data waits for
/// the log thread.
pub trait MessageTap: Send {
    fn message(&mut self, channel: TappedChannel<'_>, log_time_ns: u64, data: &[u8]);
}
