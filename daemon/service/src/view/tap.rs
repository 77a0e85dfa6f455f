//! [`ViewTap`]: the log writer's side of the live view. It runs on the log
//! thread for every message logged, so it only ever offers: a message no
//! viewer subscribed to costs a set lookup, one that is wanted a copy, and
//! a full queue drops it (counted) instead of holding up the log.

use super::protocol::Advertised;
use seafuse_log::{MessageTap, TappedChannel};
use std::collections::BTreeSet;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, RwLock};
use tokio::sync::mpsc;

/// From the log thread to the view's thread.
#[derive(Debug)]
pub enum ViewEvent {
    /// A channel seen for the first time.
    Channel(Advertised),
    Message {
        channel: u64,
        log_time_ns: u64,
        data: Vec<u8>,
    },
}

/// Channel ids at least one viewer subscribed to, kept by the hub.
#[derive(Debug, Default)]
pub struct Wanted(RwLock<BTreeSet<u64>>);

impl Wanted {
    pub fn contains(&self, channel: u64) -> bool {
        match self.0.read() {
            Ok(set) => set.contains(&channel),
            Err(poisoned) => poisoned.into_inner().contains(&channel),
        }
    }

    pub fn replace(&self, channels: BTreeSet<u64>) {
        match self.0.write() {
            Ok(mut set) => *set = channels,
            Err(poisoned) => *poisoned.into_inner() = channels,
        }
    }
}

/// What the view lost on the way from the log thread.
#[derive(Debug, Default)]
pub struct TapCounters {
    /// Wanted messages dropped because the view's thread was behind.
    pub dropped: AtomicU64,
}

pub struct ViewTap {
    tx: mpsc::Sender<ViewEvent>,
    announced: BTreeSet<u64>,
    wanted: Arc<Wanted>,
    counters: Arc<TapCounters>,
}

impl ViewTap {
    pub fn new(
        tx: mpsc::Sender<ViewEvent>,
        wanted: Arc<Wanted>,
        counters: Arc<TapCounters>,
    ) -> Self {
        Self { tx, announced: BTreeSet::new(), wanted, counters }
    }
}

impl MessageTap for ViewTap {
    fn message(&mut self, channel: TappedChannel<'_>, log_time_ns: u64, data: &[u8]) {
        let id = channel.id as u64;
        if !self.announced.contains(&id) {
            // Not marked when the queue is full: the next message tries again.
            let event = ViewEvent::Channel(Advertised::from_tapped(&channel));
            if self.tx.try_send(event).is_ok() {
                self.announced.insert(id);
            }
            return;
        }
        if !self.wanted.contains(id) {
            return;
        }
        let event = ViewEvent::Message { channel: id, log_time_ns, data: data.to_vec() };
        if let Err(mpsc::error::TrySendError::Full(_)) = self.tx.try_send(event) {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}
