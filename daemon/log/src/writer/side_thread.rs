//! The converted file's thread (see `converted.rs`) and the queue that
//! feeds it: events in the log file's order, messages bounded by bytes.

use super::channel::Channel;
use super::conversion::{ConvertedHealth, Converter, set_error};
use super::file::OpenFile;
use super::tap::TappedChannel;
use seafuse_config::FsyncPolicy;
use std::collections::{BTreeSet, VecDeque};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;

/// A writer channel as the converter sees it.
pub(super) struct ChannelDesc {
    id: usize,
    topic: String,
    message_encoding: String,
    schema_name: String,
    schema_encoding: String,
    schema: Vec<u8>,
}

impl ChannelDesc {
    pub(super) fn of(c: TappedChannel<'_>) -> Self {
        Self {
            id: c.id,
            topic: c.topic.to_string(),
            message_encoding: c.message_encoding.to_string(),
            schema_name: c.schema_name.to_string(),
            schema_encoding: c.schema_encoding.to_string(),
            schema: c.schema.to_vec(),
        }
    }

    fn tapped(&self) -> TappedChannel<'_> {
        TappedChannel {
            id: self.id,
            topic: &self.topic,
            message_encoding: &self.message_encoding,
            schema_name: &self.schema_name,
            schema_encoding: &self.schema_encoding,
            schema: &self.schema,
        }
    }
}

/// What the log thread tells the converted file's thread, in order.
pub(super) enum Event {
    /// The log file opened; its converted file, unless creating it failed.
    Open(Option<Box<OpenFile>>),
    /// A writer channel's first message in this run comes next.
    Channel(ChannelDesc),
    Message {
        ch: usize,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: Vec<u8>,
    },
    CloseChunk,
    Finish,
    /// The log file was dropped after a failure.
    Drop,
    Stop,
}

struct State {
    events: VecDeque<(Event, usize)>,
    bytes: usize,
    /// Events pushed and events the thread has done with.
    pushed: u64,
    done: u64,
    /// The thread has ended (or never started): nothing waits for it.
    dead: bool,
}

/// A queue of events whose messages hold at most `limit` bytes. Events
/// other than messages are small and always go in: leaving out a chunk
/// close or a rotation would break the file, not just thin it.
pub(super) struct Queue {
    state: Mutex<State>,
    changed: Condvar,
    limit: usize,
}

impl Queue {
    pub(super) fn new(limit: usize) -> Self {
        let state = State { events: VecDeque::new(), bytes: 0, pushed: 0, done: 0, dead: false };
        Self { state: Mutex::new(state), changed: Condvar::new(), limit }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn wait<'a>(&self, g: MutexGuard<'a, State>) -> MutexGuard<'a, State> {
        self.changed.wait(g).unwrap_or_else(PoisonError::into_inner)
    }

    pub(super) fn push_control(&self, e: Event) {
        let mut s = self.lock();
        if s.dead {
            return;
        }
        s.events.push_back((e, 0));
        s.pushed += 1;
        self.changed.notify_all();
    }

    /// Queues a message of `bytes`; when that would pass the limit, waits
    /// for room (`wait`) or returns false. An empty queue takes any message.
    pub(super) fn push_message(&self, e: Event, bytes: usize, wait: bool) -> bool {
        let mut s = self.lock();
        while !s.dead && s.bytes > 0 && s.bytes + bytes > self.limit {
            if !wait {
                return false;
            }
            s = self.wait(s);
        }
        if s.dead {
            return false;
        }
        s.bytes += bytes;
        s.events.push_back((e, bytes));
        s.pushed += 1;
        self.changed.notify_all();
        true
    }

    /// Returns once the thread has done with every event pushed so far.
    pub(super) fn wait_drained(&self) {
        let mut s = self.lock();
        while !s.dead && s.done < s.pushed {
            s = self.wait(s);
        }
    }

    pub(super) fn queued_bytes(&self) -> usize {
        self.lock().bytes
    }

    fn pop(&self) -> (Event, usize) {
        let mut s = self.lock();
        loop {
            if let Some(e) = s.events.pop_front() {
                return e;
            }
            s = self.wait(s);
        }
    }

    /// The thread is done with an event of `bytes`: room for more.
    fn done(&self, bytes: usize) {
        let mut s = self.lock();
        s.bytes = s.bytes.saturating_sub(bytes);
        s.done += 1;
        self.changed.notify_all();
    }

    fn set_dead(&self) {
        let mut s = self.lock();
        s.dead = true;
        s.events.clear();
        s.bytes = 0;
        self.changed.notify_all();
    }
}

/// Marks the queue dead however the thread ends, so the log thread never
/// waits for a thread that is gone.
struct DeadOnExit(Arc<Queue>);

impl Drop for DeadOnExit {
    fn drop(&mut self) {
        self.0.set_dead();
    }
}

pub(super) fn spawn(
    converter: Box<dyn Converter>,
    queue: Arc<Queue>,
    stats: Arc<Mutex<ConvertedHealth>>,
    fsync: FsyncPolicy,
) -> Option<JoinHandle<()>> {
    let name = format!("seafuse-log-{}", converter.format().suffix);
    let q = queue.clone();
    let side = Side {
        converter,
        file: None,
        descs: Vec::new(),
        channels: Vec::new(),
        said: BTreeSet::new(),
        closed_bytes: 0,
        stats,
        fsync,
    };
    match std::thread::Builder::new().name(name).spawn(move || side.run(q)) {
        Ok(t) => Some(t),
        Err(e) => {
            tracing::error!("converted log off: cannot start its thread: {e}");
            queue.set_dead();
            None
        }
    }
}

struct Side {
    converter: Box<dyn Converter>,
    file: Option<Box<OpenFile>>,
    /// Per writer channel: what it is.
    descs: Vec<Option<ChannelDesc>>,
    /// Per writer channel: its channel in the converted file.
    channels: Vec<Option<Channel>>,
    /// Kinds of error said for the current file.
    said: BTreeSet<&'static str>,
    closed_bytes: u64,
    stats: Arc<Mutex<ConvertedHealth>>,
    fsync: FsyncPolicy,
}

impl Side {
    fn run(mut self, queue: Arc<Queue>) {
        let _dead = DeadOnExit(queue.clone());
        loop {
            let (event, bytes) = queue.pop();
            let stop = matches!(event, Event::Stop);
            self.on(event);
            queue.done(bytes);
            if stop {
                return;
            }
        }
    }

    fn stats(&self) -> MutexGuard<'_, ConvertedHealth> {
        self.stats.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn on(&mut self, event: Event) {
        match event {
            Event::Open(file) => {
                self.close(true);
                self.converter.new_file();
                self.channels.clear();
                self.said.clear();
                let mut s = self.stats();
                if let Some(f) = &file {
                    s.files += 1;
                    s.file = Some(f.path().to_path_buf());
                }
                drop(s);
                self.file = file;
            }
            Event::Channel(d) => {
                let id = d.id;
                if self.descs.len() <= id {
                    self.descs.resize_with(id + 1, || None);
                }
                if let Some(slot) = self.descs.get_mut(id) {
                    *slot = Some(d);
                }
            }
            Event::Message { ch, sequence, log_time, publish_time, data } => {
                self.message(ch, sequence, log_time, publish_time, data);
            }
            Event::CloseChunk => self.close_chunk(),
            Event::Finish | Event::Stop => self.close(true),
            Event::Drop => self.close(false),
        }
    }

    /// Says an error once per file and kind, and keeps it for health.
    fn tell(&mut self, kind: &'static str, e: String) {
        if self.said.insert(kind) {
            tracing::warn!("{e}");
        }
        self.stats().last_error = Some(e);
    }

    fn message(&mut self, ch: usize, seq: u32, log_time: u64, publish_time: u64, data: Vec<u8>) {
        let (Some(_), Some(Some(desc))) = (self.file.as_ref(), self.descs.get(ch)) else {
            self.stats().skipped += 1;
            return;
        };
        let suffix = self.converter.format().suffix;
        let topic = desc.topic.clone();
        let c = match self.converter.convert(desc.tapped(), seq, log_time, publish_time, data) {
            Ok(c) => c,
            Err(e) => {
                self.stats().skipped += 1;
                self.tell(e.kind, format!("{suffix} log: {topic} message left out: {e}"));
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
            Channel::new(&topic, false, f.message_encoding, name, f.schema_encoding, schema)
        });
        let Some(f) = self.file.as_mut() else { return };
        match f.write(ch, channel, log_time, publish_time, &c.data) {
            Ok(()) => {
                channel.sequence = channel.sequence.wrapping_add(1);
                let bytes = self.closed_bytes + f.bytes();
                let mut s = self.stats();
                s.messages += 1;
                s.total_bytes = bytes;
            }
            Err(e) => {
                let e = format!("{}: {e}; off until the next file", f.path().display());
                self.stats().skipped += 1;
                self.off(e);
            }
        }
    }

    /// The file cannot be written: closed until the next one, said.
    fn off(&mut self, e: String) {
        if let Some(f) = self.file.take() {
            self.closed_bytes += f.bytes();
        }
        self.stats().file = None;
        tracing::error!("{e}");
        set_error(&self.stats, e);
    }

    fn close_chunk(&mut self) {
        let Some(f) = self.file.as_mut() else { return };
        if !f.has_open_chunk() {
            return;
        }
        if let Err(e) = f.close_chunk(self.fsync) {
            let e = format!("{}: {e}; off until the next file", f.path().display());
            self.off(e);
        }
    }

    /// Ends the current file: with its summary (`finish`) or, after the
    /// log file failed, as it stands.
    fn close(&mut self, finish: bool) {
        let Some(mut f) = self.file.take() else { return };
        if finish && let Err(e) = f.finish(self.fsync) {
            let e = format!("{}: {e}", f.path().display());
            tracing::error!("{e}");
            set_error(&self.stats, e);
        }
        self.closed_bytes += f.bytes();
        let bytes = self.closed_bytes;
        let mut s = self.stats();
        s.file = None;
        s.total_bytes = bytes;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn message(n: usize) -> Event {
        Event::Message { ch: 0, sequence: 0, log_time: 0, publish_time: 0, data: vec![0; n] }
    }

    #[test]
    fn a_full_queue_refuses_a_message_but_takes_events_and_any_message_when_empty() {
        let q = Queue::new(10);
        assert!(q.push_message(message(20), 20, false), "an empty queue takes any message");
        assert!(!q.push_message(message(1), 1, false));
        q.push_control(Event::CloseChunk);
        let (_, bytes) = q.pop();
        q.done(bytes);
        assert!(q.push_message(message(8), 8, false));
        assert!(!q.push_message(message(8), 8, false));
        assert_eq!(q.queued_bytes(), 8);
    }

    #[test]
    fn waiting_for_room_ends_when_the_thread_takes_a_message_or_is_gone() {
        let q = Arc::new(Queue::new(10));
        assert!(q.push_message(message(8), 8, true));
        let taker = {
            let q = q.clone();
            std::thread::spawn(move || {
                let (_, bytes) = q.pop();
                q.done(bytes);
                q.set_dead();
            })
        };
        assert!(q.push_message(message(8), 8, true) || q.lock().dead);
        taker.join().unwrap();
        assert!(!q.push_message(message(1), 1, true), "nothing waits for a dead thread");
        q.wait_drained();
    }
}
