//! A second file beside each log file (`<name>.<suffix>.mcap`), holding
//! every message the log file takes, converted by a [`Converter`]:
//! `log.ros2` writes the log as a rosbag2 MCAP this way
//! (`crate::ros2::live`), for vehicles whose software stack is ROS 2. The
//! file opens, rotates and closes its chunks with the log file, the same
//! crash-safe way (chunks written whole, so a cut-off file is a clean
//! prefix that `seafuse recover` finishes).
//!
//! The conversion and its file run on their own thread (`side_thread.rs`)
//! behind a queue bounded by bytes: the log thread only hands over the
//! bytes it just wrote and the file events, in order. The log thread's
//! stall would block raw data and so the ping path; the converted file is
//! an extra. So live, a message that finds the queue full is left out of
//! the converted file (counted); a replay ([`SideMode::Wait`]) waits, so
//! its converted file is complete and equals `seafuse convert` of its log.
//!
//! It never stops the log: a message that does not convert is left out
//! (counted, said once per file and kind of error), and a file that cannot
//! be written is closed until the next rotation.

use super::conversion::{ConvertedFormat, ConvertedHealth, Converter, set_error};
use super::file::OpenFile;
use super::settings::LogSettings;
use super::side_thread::{self, Event, Queue};
use super::tap::TappedChannel;
use crate::storage::Storage;
use std::path::Path;
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;

/// What to do with a message when the converted file's queue is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SideMode {
    /// Live: leave it out of the converted file (counted in `dropped`).
    DropWhenFull,
    /// Replay: wait for room, so the converted file is complete.
    Wait,
}

/// The most message bytes waiting for the converted file's thread. The
/// model (~21 MB) alone may exceed it: a message always goes into an empty
/// queue.
pub const SIDE_QUEUE_BYTES: usize = 32 << 20;

/// The converted file beside the open log file: the log thread's end.
pub(super) struct ConvertedSide {
    format: ConvertedFormat,
    mode: SideMode,
    queue: Arc<Queue>,
    thread: Option<JoinHandle<()>>,
    /// Per writer channel: told to the thread already.
    announced: Vec<bool>,
    stats: Arc<Mutex<ConvertedHealth>>,
    /// A full queue was said for the current file.
    dropped_said: bool,
}

/// `<stem>.<suffix>.mcap` beside the log file `path`.
pub(super) fn converted_name(path: &Path, suffix: &str) -> String {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let stem = name.strip_suffix(".mcap").unwrap_or(&name);
    format!("{stem}.{suffix}.mcap")
}

impl ConvertedSide {
    pub(super) fn new(
        converter: Box<dyn Converter>,
        mode: SideMode,
        settings: &LogSettings,
    ) -> Self {
        let format = converter.format();
        let queue = Arc::new(Queue::new(SIDE_QUEUE_BYTES));
        let stats =
            Arc::new(Mutex::new(ConvertedHealth { format: format.suffix, ..Default::default() }));
        let thread = side_thread::spawn(converter, queue.clone(), stats.clone(), settings.fsync);
        if thread.is_none() {
            set_error(&stats, "cannot start its thread".to_string());
        }
        Self { format, mode, queue, thread, announced: Vec::new(), stats, dropped_said: false }
    }

    /// Opens the converted file for the log file just opened at `main`.
    /// Creating it (and writing its header) stays on the log thread, which
    /// owns the storage; it happens once per file.
    pub(super) fn open(
        &mut self,
        storage: &mut dyn Storage,
        settings: &LogSettings,
        main: &Path,
        start_log_time: u64,
    ) {
        let name = converted_name(main, self.format.suffix);
        let file = match OpenFile::create_named(
            storage,
            settings,
            start_log_time,
            name,
            Some(self.format.profile),
        ) {
            Ok(f) => Some(f),
            Err(e) => {
                let e = format!("{} log beside {}: {e}", self.format.suffix, main.display());
                tracing::error!("{e}");
                set_error(&self.stats, e);
                None
            }
        };
        self.dropped_said = false;
        self.queue.push_control(Event::Open(file.map(Box::new)));
    }

    /// One message the log file took, on writer channel `ch`.
    pub(super) fn write(
        &mut self,
        main: TappedChannel<'_>,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) {
        let ch = main.id;
        if self.announced.len() <= ch {
            self.announced.resize(ch + 1, false);
        }
        if let Some(told) = self.announced.get_mut(ch)
            && !*told
        {
            *told = true;
            self.queue.push_control(Event::Channel(side_thread::ChannelDesc::of(main)));
        }
        // The one copy: the log thread's buffer is reused for its next message.
        let message = Event::Message { ch, sequence, log_time, publish_time, data: data.to_vec() };
        if self.queue.push_message(message, data.len(), self.mode == SideMode::Wait) {
            return;
        }
        let mut s = self.stats.lock().unwrap_or_else(PoisonError::into_inner);
        s.dropped += 1;
        if !self.dropped_said {
            self.dropped_said = true;
            let e = format!(
                "{} log: its queue is full ({} MiB); messages left out of this file",
                self.format.suffix,
                SIDE_QUEUE_BYTES >> 20
            );
            tracing::warn!("{e}");
            s.last_error = Some(e);
        }
    }

    /// The log file closed a chunk: so does this one.
    pub(super) fn close_chunk(&mut self) {
        self.queue.push_control(Event::CloseChunk);
    }

    /// An explicit flush: in a replay, returns once the converted file has
    /// closed its chunk too, so what the log file holds, it holds.
    pub(super) fn flushed(&self) {
        if self.mode == SideMode::Wait {
            self.queue.wait_drained();
        }
    }

    /// The log file is finished (rotation, stop): so is this one.
    pub(super) fn finish(&mut self) {
        self.queue.push_control(Event::Finish);
    }

    /// The log file was dropped after a failure: this one is too.
    pub(super) fn drop_file(&mut self) {
        self.queue.push_control(Event::Drop);
    }

    /// Waits for the thread to write everything queued and end.
    pub(super) fn stop(&mut self) {
        if let Some(t) = self.thread.take() {
            self.queue.push_control(Event::Stop);
            if t.join().is_err() {
                set_error(&self.stats, "its thread panicked".to_string());
            }
        }
    }

    pub(super) fn health(&self) -> ConvertedHealth {
        let mut h = self.stats.lock().unwrap_or_else(PoisonError::into_inner).clone();
        h.queued_bytes = self.queue.queued_bytes() as u64;
        h
    }
}

impl Drop for ConvertedSide {
    fn drop(&mut self) {
        self.stop();
    }
}
