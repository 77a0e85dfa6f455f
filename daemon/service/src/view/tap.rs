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

/// Topics a viewer is sent the latest message of when it subscribes,
/// however long ago that message was logged: the model and its frame are
/// logged once per run.
pub const LATCHED_TOPICS: [&str; 2] = [seafuse_log::MODEL_TOPIC, seafuse_log::MODEL_TF_TOPIC];

/// From the log thread to the view's thread.
#[derive(Debug)]
pub enum ViewEvent {
    /// A message the hub keeps for viewers that subscribe later: the first
    /// of each channel (with the channel, seen for the first time), and
    /// every message of a [`LATCHED_TOPICS`] channel (`latched`).
    Kept {
        advertise: Option<Advertised>,
        channel: u64,
        latched: bool,
        log_time_ns: u64,
        data: Vec<u8>,
    },
    Message {
        channel: u64,
        log_time_ns: u64,
        data: Vec<u8>,
    },
    /// A channel's first message is no longer its latest: sent once per
    /// channel, whether or not a viewer wants it (the hub sees no message
    /// of an unwanted channel, and would otherwise keep the dive's first
    /// one, stale, for the whole run), and never dropped.
    Superseded {
        channel: u64,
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
    /// Channels the hub was told [`ViewEvent::Superseded`].
    superseded: BTreeSet<u64>,
    /// Kept messages the queue had no room for, latest per channel, in
    /// the order they came: offered again before anything else, so that
    /// none is lost to a full queue.
    pending: Vec<ViewEvent>,
    wanted: Arc<Wanted>,
    counters: Arc<TapCounters>,
}

impl ViewTap {
    pub fn new(
        tx: mpsc::Sender<ViewEvent>,
        wanted: Arc<Wanted>,
        counters: Arc<TapCounters>,
    ) -> Self {
        Self {
            tx,
            announced: BTreeSet::new(),
            superseded: BTreeSet::new(),
            pending: Vec::new(),
            wanted,
            counters,
        }
    }

    /// Offers what is pending, in order; false if some is still waiting.
    fn flush(&mut self) -> bool {
        while !self.pending.is_empty() {
            let event = self.pending.remove(0);
            match self.tx.try_send(event) {
                Ok(()) => {}
                Err(mpsc::error::TrySendError::Full(e)) => {
                    self.pending.insert(0, e);
                    return false;
                }
                Err(mpsc::error::TrySendError::Closed(_)) => self.pending.clear(),
            }
        }
        true
    }

    fn keep(&mut self, event: ViewEvent) {
        let ViewEvent::Kept { channel, .. } = &event else {
            self.pending.push(event);
            self.flush();
            return;
        };
        let channel = *channel;
        // A newer message of a latched channel replaces one still waiting,
        // but keeps its announcement: the channel must reach the hub.
        if let Some(old) = self.pending.iter_mut().find(
            |e| matches!(e, ViewEvent::Kept { channel: c, latched: true, .. } if *c == channel),
        ) {
            let advertise = match old {
                ViewEvent::Kept { advertise, .. } => advertise.take(),
                ViewEvent::Message { .. } | ViewEvent::Superseded { .. } => None,
            };
            *old = event;
            if let ViewEvent::Kept { advertise: a, .. } = old
                && a.is_none()
            {
                *a = advertise;
            }
        } else {
            self.pending.push(event);
        }
        self.flush();
    }
}

impl MessageTap for ViewTap {
    fn message(&mut self, channel: TappedChannel<'_>, log_time_ns: u64, data: &[u8]) {
        let flushed = self.flush();
        let id = channel.id as u64;
        let latched = LATCHED_TOPICS.contains(&channel.topic);
        let first = !self.announced.contains(&id);
        if first || latched {
            self.announced.insert(id);
            let advertise = first.then(|| Advertised::from_tapped(&channel));
            let data = data.to_vec();
            self.keep(ViewEvent::Kept { advertise, channel: id, latched, log_time_ns, data });
            return;
        }
        if self.superseded.insert(id) {
            // Queued like a kept message, behind the first one, so it is
            // never lost to a full queue; once per channel, so it costs
            // nothing per message.
            self.keep(ViewEvent::Superseded { channel: id });
        }
        if !self.wanted.contains(id) {
            return;
        }
        // Behind what is kept, so a viewer knows a channel before its data.
        if !flushed || !self.pending.is_empty() {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let event = ViewEvent::Message { channel: id, log_time_ns, data: data.to_vec() };
        if let Err(mpsc::error::TrySendError::Full(_)) = self.tx.try_send(event) {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tapped(id: usize, topic: &str) -> TappedChannel<'_> {
        TappedChannel {
            id,
            topic,
            message_encoding: "json",
            schema_name: "foxglove.PointCloud",
            schema_encoding: "jsonschema",
            schema: b"{}",
        }
    }

    #[test]
    fn kept_messages_wait_for_room_and_the_latest_model_wins() {
        let (tx, mut rx) = mpsc::channel(1);
        let mut tap = ViewTap::new(tx, Arc::default(), Arc::default());
        tap.message(tapped(0, "/mbes/swath"), 1, b"a");
        // The queue is full: these wait in the tap.
        tap.message(tapped(1, seafuse_log::MODEL_TOPIC), 2, b"m1");
        tap.message(tapped(1, seafuse_log::MODEL_TOPIC), 3, b"m2");
        tap.message(tapped(0, "/mbes/swath"), 4, b"b");
        let mut got = Vec::new();
        while let Ok(e) = rx.try_recv() {
            got.push(e);
            tap.message(tapped(0, "/mbes/swath"), 5, b"c");
        }
        let kept: Vec<_> = got
            .iter()
            .filter_map(|e| match e {
                ViewEvent::Kept { advertise, data, .. } => {
                    Some((advertise.is_some(), data.clone()))
                }
                ViewEvent::Message { .. } | ViewEvent::Superseded { .. } => None,
            })
            .collect();
        assert_eq!(kept, [(true, b"a".to_vec()), (true, b"m2".to_vec())]);
    }

    #[test]
    fn a_late_viewer_is_not_sent_a_first_message_that_was_superseded_unwatched() {
        let wanted = Arc::new(Wanted::default());
        let (tx, mut rx) = mpsc::channel(64);
        let mut tap = ViewTap::new(tx, Arc::clone(&wanted), Arc::default());
        let mut hub = super::super::hub::Hub::new("t".into(), 2, 4, Arc::clone(&wanted));
        // No viewer: the tap passes the first messages, and only a notice
        // of the swath's second one.
        tap.message(tapped(0, "/mbes/swath"), 1, b"first");
        tap.message(tapped(0, "/mbes/swath"), 2, b"second");
        tap.message(tapped(0, "/mbes/swath"), 3, b"third");
        tap.message(tapped(1, "/nav/pose"), 4, b"only");
        while let Ok(e) = rx.try_recv() {
            assert!(!matches!(e, ViewEvent::Message { .. }), "nobody wants it");
            hub.on_event(e);
        }
        let (viewer, q) = hub.join().unwrap();
        let sub =
            r#"{"op":"subscribe","subscriptions":[{"id":1,"channelId":0},{"id":2,"channelId":1}]}"#;
        hub.on_text(viewer, sub);
        let frames = q.kept.take();
        assert_eq!(frames.len(), 1, "the pose's only message, not the swath's stale first");
        assert!(frames[0].ends_with(b"only"));
    }
}
