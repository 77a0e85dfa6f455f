//! A second file beside each log file (`<name>.<suffix>.mcap`), holding
//! every message the log file takes, converted as it goes by a
//! [`Converter`]: `log.ros2` writes the log as a rosbag2 MCAP this way
//! (`crate::ros2::live`), for vehicles whose software stack is ROS 2. The
//! file opens, rotates and closes its chunks with the log file, the same
//! crash-safe way (chunks written whole, so a cut-off file is a clean
//! prefix that `seafuse recover` finishes).
//!
//! It never stops the log: a message that does not convert is left out
//! (counted, said once), and a file that cannot be written is closed until
//! the next rotation, said once.

use super::channel::Channel;
use super::file::OpenFile;
use super::settings::LogSettings;
use super::tap::TappedChannel;
use crate::storage::Storage;
use std::path::Path;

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

/// Converts each message the log file takes, in the order it takes them.
pub trait Converter: Send {
    fn format(&self) -> ConvertedFormat;
    /// `Err`: the message is left out of the converted file, for this reason.
    fn convert(
        &mut self,
        channel: TappedChannel<'_>,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<Converted, String>;
    /// A new file starts: what the conversion carries from one message to
    /// the next (the mission frame) starts again, as a reader of that file
    /// alone would.
    fn new_file(&mut self) {}
}

/// The converted file beside the open log file.
pub(super) struct ConvertedSide {
    converter: Box<dyn Converter>,
    file: Option<OpenFile>,
    /// Per writer channel: its channel in the converted file.
    channels: Vec<Option<Channel>>,
    /// Messages left out: they did not convert, or their file was closed.
    skipped: u64,
}

/// `<stem>.<suffix>.mcap` beside the log file `path`.
pub(super) fn converted_name(path: &Path, suffix: &str) -> String {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let stem = name.strip_suffix(".mcap").unwrap_or(&name);
    format!("{stem}.{suffix}.mcap")
}

impl ConvertedSide {
    pub(super) fn new(converter: Box<dyn Converter>) -> Self {
        Self { converter, file: None, channels: Vec::new(), skipped: 0 }
    }

    /// Opens the converted file for the log file just opened at `main`.
    pub(super) fn open(
        &mut self,
        storage: &mut dyn Storage,
        settings: &LogSettings,
        main: &Path,
        start_log_time: u64,
    ) {
        let format = self.converter.format();
        let name = converted_name(main, format.suffix);
        self.converter.new_file();
        self.channels.clear();
        match OpenFile::create_named(storage, settings, start_log_time, name, Some(format.profile))
        {
            Ok(f) => self.file = Some(f),
            Err(e) => {
                tracing::error!("{} log beside {}: {e}", format.suffix, main.display());
                self.file = None;
            }
        }
    }

    /// One message the log file took, on writer channel `ch`.
    pub(super) fn write(
        &mut self,
        ch: usize,
        main: TappedChannel<'_>,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) {
        if self.file.is_none() {
            self.skipped += 1;
            return;
        }
        let c = match self.converter.convert(main, sequence, log_time, publish_time, data) {
            Ok(c) => c,
            Err(e) => {
                if self.skipped == 0 {
                    tracing::warn!("{} log: {} message left out: {e}", c_suffix(self), main.topic);
                }
                self.skipped += 1;
                return;
            }
        };
        if self.channels.len() <= ch {
            self.channels.resize_with(ch + 1, || None);
        }
        let Some(slot) = self.channels.get_mut(ch) else { return };
        let channel = slot.get_or_insert_with(|| {
            let f = c.format;
            let name = c.schema_name.to_string();
            let schema = c.schema.as_bytes();
            Channel::new(main.topic, false, f.message_encoding, name, f.schema_encoding, schema)
        });
        let Some(f) = self.file.as_mut() else { return };
        match f.write(ch, channel, log_time, publish_time, &c.data) {
            Ok(()) => channel.sequence = channel.sequence.wrapping_add(1),
            Err(e) => {
                tracing::error!("{}: {e}; off until the next file", f.path().display());
                self.file = None;
            }
        }
    }

    /// The log file closed a chunk: so does this one.
    pub(super) fn close_chunk(&mut self, settings: &LogSettings) {
        let Some(f) = self.file.as_mut() else { return };
        if !f.has_open_chunk() {
            return;
        }
        if let Err(e) = f.close_chunk(settings.fsync) {
            tracing::error!("{}: {e}; off until the next file", f.path().display());
            self.file = None;
        }
    }

    /// The log file is finished (rotation, stop): so is this one.
    pub(super) fn finish(&mut self, settings: &LogSettings) {
        if let Some(mut f) = self.file.take()
            && let Err(e) = f.finish(settings.fsync)
        {
            tracing::error!("{}: {e}", f.path().display());
        }
    }

    /// The log file was dropped after a failure: this one is too.
    pub(super) fn drop_file(&mut self) {
        self.file = None;
    }
}

fn c_suffix(s: &ConvertedSide) -> &'static str {
    s.converter.format().suffix
}
