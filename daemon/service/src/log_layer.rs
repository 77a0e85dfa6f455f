//! [`LogLayer`]: the service's warnings and errors from `tracing` onto the
//! MCAP `/log` topic too, so a log file tells what went wrong while it was
//! written, beside the journal.
//!
//! The layer never blocks the thread that logs: it takes its target with
//! `try_lock`, queues without waiting (bounded by the log queue) and drops
//! and counts what does not fit. An event raised on a thread that is
//! already forwarding one (the log path itself warning) is not forwarded,
//! so a sink that logs cannot loop.
//!
//! Live only: [`run`](crate::run) attaches the log in a live run and not in
//! a replay. These events come from any thread at moments the data do not
//! fix, so in a replay they would make two replays of one recording
//! differ; the pipeline's own data warnings (pings without navigation) are
//! written by the core task in data order at data time, and stay.

use crate::sink::{Entry, LogHandle, Offered};
use seafuse_drivers::RxTime;
use seafuse_log::LogLevel;
use std::cell::Cell;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock, TryLockError};
use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::layer::{Context, Layer};

/// Where forwarded events go: the log queue, or (tests) anything that
/// takes an entry without waiting.
pub trait Outlet: Send {
    fn put(&self, entry: Entry) -> Offered;
}

impl Outlet for LogHandle {
    fn put(&self, entry: Entry) -> Offered {
        self.try_offer(entry)
    }
}

/// The switch between the layer (installed once, at start) and the log
/// (opened by each run).
#[derive(Default)]
pub struct LogForward {
    target: Mutex<Option<Box<dyn Outlet>>>,
    forwarded: AtomicU64,
    dropped: AtomicU64,
}

impl std::fmt::Debug for LogForward {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogForward")
            .field("forwarded", &self.forwarded())
            .field("dropped", &self.dropped())
            .finish()
    }
}

/// The process's own switch, the one [`LogLayer::global`] reads.
fn global() -> &'static Arc<LogForward> {
    static GLOBAL: OnceLock<Arc<LogForward>> = OnceLock::new();
    GLOBAL.get_or_init(Arc::default)
}

/// Detaches the outlet when dropped (the run's log is finishing).
pub struct Attached(Arc<LogForward>);

impl Drop for Attached {
    fn drop(&mut self) {
        let mut target = self.0.target.lock().unwrap_or_else(|e| e.into_inner());
        *target = None;
    }
}

impl LogForward {
    pub fn new() -> Arc<Self> {
        Arc::default()
    }

    /// Sends forwarded events to `outlet` until the guard is dropped.
    pub fn attach(self: &Arc<Self>, outlet: Box<dyn Outlet>) -> Attached {
        let mut target = self.target.lock().unwrap_or_else(|e| e.into_inner());
        *target = Some(outlet);
        Attached(self.clone())
    }

    /// [`Self::attach`] on the switch [`LogLayer::global`] reads.
    pub fn attach_global(outlet: Box<dyn Outlet>) -> Attached {
        global().attach(outlet)
    }

    /// Events queued for `/log`.
    pub fn forwarded(&self) -> u64 {
        self.forwarded.load(Ordering::Relaxed)
    }

    /// Events lost because the queue was full or busy.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    fn forward(&self, entry: Entry) {
        let target = match self.target.try_lock() {
            Ok(t) => t,
            Err(TryLockError::Poisoned(e)) => e.into_inner(),
            Err(TryLockError::WouldBlock) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
                return;
            }
        };
        // No log attached (between runs, a replay): stderr has the event.
        let Some(outlet) = target.as_ref() else { return };
        match outlet.put(entry) {
            Offered::Queued => self.forwarded.fetch_add(1, Ordering::Relaxed),
            Offered::Full => self.dropped.fetch_add(1, Ordering::Relaxed),
            Offered::Closed => 0,
        };
    }
}

thread_local! {
    /// This thread is inside [`LogLayer::on_event`].
    static FORWARDING: Cell<bool> = const { Cell::new(false) };
}

/// A `tracing` layer forwarding WARN and ERROR events to a [`LogForward`].
#[derive(Debug, Clone)]
pub struct LogLayer {
    forward: Arc<LogForward>,
}

impl LogLayer {
    pub fn new(forward: Arc<LogForward>) -> Self {
        Self { forward }
    }

    /// The layer on the process's switch, which [`run`](crate::run) attaches.
    pub fn global() -> Self {
        Self::new(global().clone())
    }
}

fn level(level: &Level) -> Option<LogLevel> {
    match *level {
        Level::ERROR => Some(LogLevel::Error),
        Level::WARN => Some(LogLevel::Warning),
        _ => None,
    }
}

/// The event's message, then its other fields as `name=value`.
#[derive(Default)]
struct Text(String);

impl Visit for Text {
    fn record_str(&mut self, field: &Field, value: &str) {
        self.push(field, format_args!("{value}"));
    }

    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        self.push(field, format_args!("{value:?}"));
    }
}

impl Text {
    fn push(&mut self, field: &Field, value: std::fmt::Arguments<'_>) {
        if field.name() == "message" {
            let rest = std::mem::take(&mut self.0);
            let _ = write!(self.0, "{value}");
            if !rest.is_empty() {
                let _ = write!(self.0, " {rest}");
            }
        } else {
            let sep = if self.0.is_empty() { "" } else { " " };
            let _ = write!(self.0, "{sep}{}={value}", field.name());
        }
    }
}

impl<S: Subscriber> Layer<S> for LogLayer {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        let meta = event.metadata();
        let Some(level) = level(meta.level()) else { return };
        if FORWARDING.with(|busy| busy.replace(true)) {
            return;
        }
        let mut text = Text::default();
        event.record(&mut text);
        self.forward.forward(Entry::Log {
            time_utc_ns: RxTime::now().utc_ns,
            level,
            name: meta.target().to_string(),
            text: text.0,
        });
        FORWARDING.with(|busy| busy.set(false));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tracing_subscriber::layer::SubscriberExt;

    /// What the test queue took: level, name, text.
    type Got = Arc<Mutex<Vec<(LogLevel, String, String)>>>;

    /// Holds `room` entries; logs a warning of its own on every put when
    /// `noisy`, as a sink reporting trouble would.
    struct Queue {
        room: usize,
        noisy: bool,
        got: Got,
    }

    impl Outlet for Queue {
        fn put(&self, entry: Entry) -> Offered {
            if self.noisy {
                tracing::warn!("the sink is unhappy");
            }
            let mut got = self.got.lock().unwrap();
            if got.len() >= self.room {
                return Offered::Full;
            }
            let Entry::Log { level, name, text, .. } = entry else { panic!("{entry:?}") };
            got.push((level, name, text));
            Offered::Queued
        }
    }

    fn setup(room: usize, noisy: bool) -> (Arc<LogForward>, Attached, Got) {
        let forward = LogForward::new();
        let got = Arc::new(Mutex::new(Vec::new()));
        let attached = forward.attach(Box::new(Queue { room, noisy, got: got.clone() }));
        (forward, attached, got)
    }

    #[test]
    fn forwards_warnings_and_errors_and_not_info() {
        let (forward, _attached, got) = setup(10, false);
        let subscriber = tracing_subscriber::registry().with(LogLayer::new(forward.clone()));
        tracing::subscriber::with_default(subscriber, || {
            tracing::info!("connected");
            tracing::debug!("detail");
            tracing::warn!(sensor = "sonar", "connection refused");
            tracing::error!("log stopped: {}", "disk full");
        });
        let got = got.lock().unwrap();
        let levels: Vec<_> = got.iter().map(|g| g.0).collect();
        assert_eq!(levels, [LogLevel::Warning, LogLevel::Error]);
        assert_eq!(got[0].2, "connection refused sensor=sonar");
        assert_eq!(got[1].2, "log stopped: disk full");
        assert!(got[0].1.contains("log_layer"), "{}", got[0].1);
        assert_eq!((forward.forwarded(), forward.dropped()), (2, 0));
    }

    #[test]
    fn drops_and_counts_when_the_queue_is_full() {
        let (forward, _attached, got) = setup(3, false);
        let subscriber = tracing_subscriber::registry().with(LogLayer::new(forward.clone()));
        tracing::subscriber::with_default(subscriber, || {
            for i in 0..5 {
                tracing::warn!("warning {i}");
            }
        });
        assert_eq!(got.lock().unwrap().len(), 3);
        assert_eq!((forward.forwarded(), forward.dropped()), (3, 2));
    }

    #[test]
    fn a_sink_that_warns_does_not_recurse() {
        let (forward, _attached, got) = setup(100, true);
        let subscriber = tracing_subscriber::registry().with(LogLayer::new(forward.clone()));
        tracing::subscriber::with_default(subscriber, || {
            tracing::warn!("first");
            tracing::warn!("second");
        });
        // The sink's own warnings, raised while forwarding, are not forwarded.
        let texts: Vec<_> = got.lock().unwrap().iter().map(|g| g.2.clone()).collect();
        assert_eq!(texts, ["first", "second"]);
        assert_eq!((forward.forwarded(), forward.dropped()), (2, 0));
    }

    #[test]
    fn nothing_is_forwarded_once_detached() {
        let (forward, attached, got) = setup(10, false);
        drop(attached);
        let subscriber = tracing_subscriber::registry().with(LogLayer::new(forward.clone()));
        tracing::subscriber::with_default(subscriber, || tracing::warn!("after the run"));
        assert!(got.lock().unwrap().is_empty());
        assert_eq!((forward.forwarded(), forward.dropped()), (0, 0));
    }
}
