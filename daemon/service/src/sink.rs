//! [`LogSink`]: the [`LogWriter`] on its own thread, fed through a bounded
//! queue, so zstd, `write` and `fdatasync` never run on the async core.
//!
//! The queue is bounded in KiB of payload (`log.queue_kib`), not in
//! messages, so a backlog of 64 KiB sonar chunks and one of 100-byte fixes
//! cost the same memory. Each entry is sent with a [`Policy`]:
//! - [`Policy::Wait`]: the sender waits for room. Raw data uses it, so raw
//!   bytes are never dropped before they are logged: when the disk is slow
//!   the core task waits, the source channel fills, the sources wait and
//!   the kernel's socket and tty buffers take up the slack (and, if the
//!   stall lasts, the watchdog stops being fed: see `service`).
//! - [`Policy::DropNewest`]: if the queue is full the entry is dropped and
//!   counted ([`SinkCounters::dropped_processed`]). Processed outputs use it
//!   live: they can be rebuilt from the raw channels by a replay.
//!
//! The thread closes chunks on time ([`LogWriter::tick`]) even when nothing
//! arrives (live; a replay's writer closes them on data time instead), publishes [`LogWriter::health`] for the health socket, and
//! after a failure (full disk) calls [`LogWriter::retry`] every
//! `log.retry_period_s`, so logging resumes by itself once space is back.

use bytes::Bytes;
use seafuse_config::LogConfig;
use seafuse_core::sounding::Swath;
use seafuse_log::{
    ChunkClock, Fix, LogError, LogHealth, LogLevel, LogSettings, LogState, LogWriter, MessageTap,
    PoseRecord, SideMode, SonarMount, Storage,
};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc as std_mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{OwnedSemaphorePermit, Semaphore, TryAcquireError, oneshot};

/// A write the log thread runs on the [`LogWriter`] (for writers defined in
/// other modules, e.g. `impl LogWriter` blocks under `log/`).
pub type WriteFn = Box<dyn FnOnce(&mut LogWriter) -> Result<(), LogError> + Send>;

/// One thing to log.
pub enum Entry {
    /// Raw sensor bytes with their receive times.
    Raw {
        sensor: Arc<str>,
        rx_utc_ns: i64,
        rx_mono_ns: Option<u64>,
        bytes: Bytes,
    },
    /// A filtered swath: its pose on `/nav/pose`, then the swath on `/mbes/swath`.
    Swath(Arc<Swath>),
    Fix(Fix),
    Log {
        time_utc_ns: i64,
        level: LogLevel,
        name: String,
        text: String,
    },
    /// A JSON value on its own topic (`/health`, `/raw_events`, ...).
    Json {
        topic: String,
        time_utc_ns: i64,
        value: serde_json::Value,
    },
    /// Anything else, with an estimate of its size in bytes for the queue bound.
    With {
        bytes: usize,
        write: WriteFn,
    },
}

impl std::fmt::Debug for Entry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Entry::Raw { sensor, bytes, .. } => write!(f, "Raw({sensor}, {} B)", bytes.len()),
            Entry::Swath(s) => write!(f, "Swath(ping {})", s.ping),
            Entry::Fix(_) => f.write_str("Fix"),
            Entry::Log { .. } => f.write_str("Log"),
            Entry::Json { topic, .. } => write!(f, "Json({topic})"),
            Entry::With { bytes, .. } => write!(f, "With({bytes} B)"),
        }
    }
}

/// Bytes per sounding in the swath encoding (points, base64, JSON).
const SWATH_BYTES_PER_SOUNDING: usize = 100;

impl Entry {
    /// Size in the queue's units (KiB, at least 1).
    fn weight_kib(&self) -> u32 {
        let bytes = match self {
            Entry::Raw { bytes, .. } => bytes.len(),
            Entry::Swath(s) => s.soundings.len().saturating_mul(SWATH_BYTES_PER_SOUNDING),
            Entry::Fix(_) | Entry::Log { .. } | Entry::Json { .. } => 0,
            Entry::With { bytes, .. } => *bytes,
        };
        u32::try_from(bytes / 1024 + 1).unwrap_or(u32::MAX)
    }

    fn write(self, w: &mut LogWriter) -> Result<(), LogError> {
        match self {
            Entry::Raw { sensor, rx_utc_ns, rx_mono_ns, bytes } => {
                w.write_raw_rx(&sensor, rx_utc_ns, rx_mono_ns, &bytes)
            }
            Entry::Swath(s) => {
                let pose =
                    PoseRecord { time_utc_ns: s.time_utc_ns, utm_zone: s.utm_zone, pose: s.pose };
                w.write_pose(&pose).and_then(|()| w.write_swath(&s))
            }
            Entry::Fix(fix) => w.write_fix(&fix),
            Entry::Log { time_utc_ns, level, name, text } => {
                w.write_log(time_utc_ns, level, &name, &text)
            }
            Entry::Json { topic, time_utc_ns, value } => w.write_json(&topic, time_utc_ns, &value),
            Entry::With { write, .. } => write(w),
        }
    }
}

/// What every log file says about the vehicle that recorded it.
#[derive(Debug, Clone, Default)]
pub struct Recorded {
    /// The sonar's mounting, for the frame tree.
    pub sonar: SonarMount,
    /// The configuration, as TOML.
    pub config_toml: Option<String>,
}

impl Recorded {
    /// From the configuration the service runs with. `log.dir` is left
    /// empty: where a log was written is not part of how it was recorded,
    /// and two replays into two directories then write the same bytes.
    pub fn from_config(config: &seafuse_config::Config) -> Self {
        let s = &config.georef.sonar;
        let sonar = SonarMount {
            lever_arm_m: s.lever_arm_m,
            roll_deg: s.roll_deg,
            pitch_deg: s.pitch_deg,
            yaw_deg: s.yaw_deg,
        };
        let mut described = config.clone();
        described.log.dir = std::path::PathBuf::new();
        Self { sonar, config_toml: described.to_toml_string().ok() }
    }
}

/// What a sender does when the queue is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// Wait for room (raw data; everything in a replay).
    Wait,
    /// Drop this entry and count it (processed outputs, live).
    DropNewest,
}

/// What became of an entry offered without waiting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Offered {
    Queued,
    /// The queue had no room: the entry was dropped.
    Full,
    /// The log thread has ended.
    Closed,
}

/// Counters shared by every [`LogHandle`] and the thread.
#[derive(Debug, Default)]
pub struct SinkCounters {
    /// Entries dropped because the queue was full ([`Policy::DropNewest`]).
    pub dropped_processed: AtomicU64,
    /// Entries the writer refused or lost (logging failed: full disk).
    pub failed_writes: AtomicU64,
    /// Times logging went from working to failed.
    pub failures: AtomicU64,
}

/// The log as the health socket sees it, refreshed by the log thread.
#[derive(Debug, Clone, PartialEq)]
pub struct SinkStatus {
    pub writer: LogHealth,
    /// The latest write error, kept after a retry succeeded.
    pub last_error: Option<String>,
    /// KiB waiting in the queue.
    pub queued_kib: u64,
    pub dropped_processed: u64,
    pub failed_writes: u64,
    pub failures: u64,
    /// When the thread last published this; a thread stuck in a write
    /// (a hung disk) stops refreshing it.
    pub refreshed_at: Instant,
}

enum Msg {
    Entry(Entry, OwnedSemaphorePermit),
    Finish,
}

/// A sender into the log thread; cheap to clone, one per producer.
#[derive(Clone)]
pub struct LogHandle {
    tx: std_mpsc::Sender<Msg>,
    permits: Arc<Semaphore>,
    capacity_kib: u32,
    counters: Arc<SinkCounters>,
}

impl std::fmt::Debug for LogHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogHandle").field("capacity_kib", &self.capacity_kib).finish()
    }
}

impl LogHandle {
    /// Queues `entry`. With [`Policy::Wait`] this waits for room; with
    /// [`Policy::DropNewest`] it never waits. False if the entry was
    /// dropped or the log thread has ended.
    pub async fn send(&self, entry: Entry, policy: Policy) -> bool {
        // An entry larger than the whole queue waits for an empty queue.
        let weight = entry.weight_kib().min(self.capacity_kib);
        let permit = match policy {
            Policy::Wait => match self.permits.clone().acquire_many_owned(weight).await {
                Ok(p) => p,
                Err(_) => return false,
            },
            Policy::DropNewest => return self.offer(entry),
        };
        self.tx.send(Msg::Entry(entry, permit)).is_ok()
    }

    /// Queues `entry` if there is room, else drops and counts it. Never
    /// waits, so any task (or a blocking worker thread) may call it.
    pub fn offer(&self, entry: Entry) -> bool {
        match self.try_offer(entry) {
            Offered::Queued => true,
            Offered::Full => {
                self.counters.dropped_processed.fetch_add(1, Ordering::Relaxed);
                false
            }
            Offered::Closed => false,
        }
    }

    /// Queues `entry` if there is room; never waits, and counts nothing
    /// (the caller counts what it loses).
    pub fn try_offer(&self, entry: Entry) -> Offered {
        let weight = entry.weight_kib().min(self.capacity_kib);
        match self.permits.clone().try_acquire_many_owned(weight) {
            Ok(permit) => match self.tx.send(Msg::Entry(entry, permit)) {
                Ok(()) => Offered::Queued,
                Err(_) => Offered::Closed,
            },
            Err(TryAcquireError::NoPermits) => Offered::Full,
            Err(TryAcquireError::Closed) => Offered::Closed,
        }
    }

    pub fn counters(&self) -> &Arc<SinkCounters> {
        &self.counters
    }

    /// KiB waiting for the log thread right now.
    pub fn queued_kib(&self) -> u64 {
        u64::from(self.capacity_kib).saturating_sub(self.permits.available_permits() as u64)
    }
}

/// The log thread; [`LogSink::finish`] ends it and finishes the file.
pub struct LogSink {
    handle: LogHandle,
    status: Arc<Mutex<SinkStatus>>,
    done: oneshot::Receiver<Result<LogHealth, LogError>>,
}

#[derive(Debug, thiserror::Error)]
pub enum SinkError {
    #[error("{0}")]
    Log(#[from] LogError),
    #[error("cannot start the log thread: {0}")]
    Thread(std::io::Error),
}

fn tapped(writer: LogWriter, tap: Option<Box<dyn MessageTap>>) -> LogWriter {
    match tap {
        Some(t) => writer.with_tap(t),
        None => writer,
    }
}

/// How often the thread wakes when idle: chunk deadlines are checked and
/// health refreshed at least this often.
fn tick_period(settings: &LogSettings) -> Duration {
    (settings.flush_period / 4).clamp(Duration::from_millis(10), Duration::from_millis(250))
}

impl LogSink {
    /// Starts the thread with a writer into `config.dir`, closing chunks
    /// on `clock` (a replay: [`ChunkClock::Data`]), its files describing
    /// the vehicle as `recorded` says, every message also offered to `tap`
    /// (the live view).
    pub fn start(
        config: &LogConfig,
        vehicle: &str,
        clock: ChunkClock,
        recorded: Recorded,
        tap: Option<Box<dyn MessageTap>>,
    ) -> Result<Self, SinkError> {
        let writer = LogWriter::create(config, vehicle)?
            .with_chunk_clock(clock)
            .with_recorded(recorded.sonar, recorded.config_toml);
        Self::spawn(tapped(writer, tap), config)
    }

    /// Starts the thread over any storage (tests: one that fills up or stalls).
    pub fn with_storage(
        config: &LogConfig,
        vehicle: &str,
        storage: Box<dyn Storage>,
        clock: ChunkClock,
        recorded: Recorded,
        tap: Option<Box<dyn MessageTap>>,
    ) -> Result<Self, SinkError> {
        let writer = LogWriter::with_storage(LogSettings::from_config(config, vehicle), storage)
            .with_chunk_clock(clock)
            .with_recorded(recorded.sonar, recorded.config_toml);
        Self::spawn(tapped(writer, tap), config)
    }

    fn spawn(writer: LogWriter, config: &LogConfig) -> Result<Self, SinkError> {
        // `log.ros2`: each file also as a rosbag2 MCAP beside it, as it goes,
        // on its own thread. Live it drops when behind (the log thread must
        // not wait: raw data waits for it); a replay (data clock) waits, so
        // its ROS 2 files are complete and the same each time.
        let mode = match writer.settings().chunk_clock {
            ChunkClock::Data => SideMode::Wait,
            ChunkClock::Host => SideMode::DropWhenFull,
        };
        let writer = match config.ros2 {
            true => writer.with_converter(seafuse_log::ros2_live(), mode),
            false => writer,
        };
        let capacity_kib = u32::try_from(config.queue_kib.max(1)).unwrap_or(u32::MAX);
        let permits = Arc::new(Semaphore::new(capacity_kib as usize));
        let counters = Arc::new(SinkCounters::default());
        let status = Arc::new(Mutex::new(SinkStatus {
            writer: writer.health(),
            last_error: None,
            queued_kib: 0,
            dropped_processed: 0,
            failed_writes: 0,
            failures: 0,
            refreshed_at: Instant::now(),
        }));
        let (tx, rx) = std_mpsc::channel();
        let (done_tx, done) = oneshot::channel();
        let retry = Duration::from_secs_f64(config.retry_period_s.clamp(0.01, 3600.0));
        let thread = Thread {
            writer,
            rx,
            retry,
            out: Publisher {
                permits: permits.clone(),
                capacity_kib,
                counters: counters.clone(),
                status: status.clone(),
                last_error: None,
            },
        };
        std::thread::Builder::new()
            .name("seafuse-log".into())
            .spawn(move || {
                let result = thread.run();
                let _ = done_tx.send(result);
            })
            .map_err(SinkError::Thread)?;
        Ok(Self { handle: LogHandle { tx, permits, capacity_kib, counters }, status, done })
    }

    /// A sender for a producer.
    pub fn handle(&self) -> LogHandle {
        self.handle.clone()
    }

    /// The latest figures (refreshed every few hundred ms).
    pub fn status(&self) -> SinkStatus {
        self.status.lock().map(|s| s.clone()).unwrap_or_else(|e| e.into_inner().clone())
    }

    /// A shared view of [`Self::status`] for another task.
    pub fn status_cell(&self) -> Arc<Mutex<SinkStatus>> {
        self.status.clone()
    }

    /// Writes everything queued so far, finishes the file with its summary
    /// and ends the thread. Entries offered after this are dropped.
    pub async fn finish(self) -> (Result<LogHealth, LogError>, SinkStatus) {
        let _ = self.handle.tx.send(Msg::Finish);
        let result = match self.done.await {
            Ok(r) => r,
            Err(_) => Err(LogError::Failed("log thread ended unexpectedly".into())),
        };
        let status =
            self.status.lock().map(|s| s.clone()).unwrap_or_else(|e| e.into_inner().clone());
        (result, status)
    }
}

struct Thread {
    writer: LogWriter,
    rx: std_mpsc::Receiver<Msg>,
    retry: Duration,
    out: Publisher,
}

/// What the thread shares with the senders and the health task.
struct Publisher {
    permits: Arc<Semaphore>,
    capacity_kib: u32,
    counters: Arc<SinkCounters>,
    status: Arc<Mutex<SinkStatus>>,
    last_error: Option<String>,
}

impl Thread {
    fn run(mut self) -> Result<LogHealth, LogError> {
        let period = tick_period(self.writer.settings());
        let mut last_tick = Instant::now();
        let mut failed_at: Option<Instant> = None;
        loop {
            match self.rx.recv_timeout(period) {
                Ok(Msg::Entry(entry, permit)) => {
                    let was_failed = self.failed();
                    if let Err(e) = entry.write(&mut self.writer) {
                        self.out.counters.failed_writes.fetch_add(1, Ordering::Relaxed);
                        if !matches!(e, LogError::Stopped) {
                            self.out.last_error = Some(e.to_string());
                        }
                    }
                    drop(permit);
                    if self.failed() && !was_failed {
                        self.out.counters.failures.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Ok(Msg::Finish) | Err(std_mpsc::RecvTimeoutError::Disconnected) => break,
                Err(std_mpsc::RecvTimeoutError::Timeout) => {}
            }
            if last_tick.elapsed() < period {
                continue;
            }
            last_tick = Instant::now();
            let was_failed = self.failed();
            self.writer.tick();
            if self.failed() {
                if !was_failed {
                    self.out.counters.failures.fetch_add(1, Ordering::Relaxed);
                }
                let since = *failed_at.get_or_insert_with(Instant::now);
                if since.elapsed() >= self.retry {
                    // A retry that fails again waits another period.
                    failed_at = Some(Instant::now());
                    self.writer.retry();
                }
            } else {
                failed_at = None;
            }
            self.out.publish(self.writer.health());
        }
        let Thread { writer, mut out, .. } = self;
        let last = writer.health();
        let mut result = writer.finish();
        if let Ok(h) = &mut result {
            // The file just finished, for the caller's report.
            h.file = h.file.take().or_else(|| last.file.clone());
        }
        match &result {
            Ok(h) => out.publish(h.clone()),
            Err(e) => {
                out.last_error.get_or_insert_with(|| e.to_string());
                out.publish(last);
            }
        }
        result
    }

    fn failed(&self) -> bool {
        matches!(self.writer.state(), LogState::Failed { .. })
    }
}

impl Publisher {
    fn publish(&self, writer: LogHealth) {
        let queued =
            u64::from(self.capacity_kib).saturating_sub(self.permits.available_permits() as u64);
        let status = SinkStatus {
            writer,
            last_error: self.last_error.clone(),
            queued_kib: queued,
            dropped_processed: self.counters.dropped_processed.load(Ordering::Relaxed),
            failed_writes: self.counters.failed_writes.load(Ordering::Relaxed),
            failures: self.counters.failures.load(Ordering::Relaxed),
            refreshed_at: Instant::now(),
        };
        match self.status.lock() {
            Ok(mut s) => *s = status,
            Err(e) => *e.into_inner() = status,
        }
    }
}
