//! [`Hub`]: the channels advertised so far, the viewers connected, what each
//! subscribed to, and the fan-out of each message into each viewer's own
//! bounded queue. Never waits: a viewer whose queue is full loses that
//! message (counted), and nobody else notices.
//!
//! Kept messages (the first of each channel, the latest of a latched one:
//! see [`super::tap::LATCHED_TOPICS`]) go another way: the hub holds them
//! and hands each to a viewer when it subscribes, into a slot per
//! subscription that a newer one replaces and no queue bound drops. So a
//! viewer that joins an hour into the dive still gets the model.

use super::protocol::{self, Advertised, ClientOp, Level};
use super::tap::{ViewEvent, Wanted};
use std::collections::{BTreeMap, BTreeSet};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use tokio::sync::{Notify, mpsc};

/// What the view has done, for the health answer (`view`).
#[derive(Debug, Default)]
pub struct ViewCounters {
    /// Message frames written to viewers' sockets.
    pub sent: AtomicU64,
    /// Messages a viewer lost for being slow (its queue was full).
    pub dropped: AtomicU64,
}

/// Text messages (server info, advertisements, statuses) held per viewer.
/// Bounded: a viewer that sends bad requests and never reads loses its own
/// statuses rather than growing the vehicle's memory.
const CONTROL_QUEUE: usize = 256;

/// Connections past `max_clients` that are still given a handshake, to be
/// told why they are refused; more than these at once are closed at once.
pub const MAX_REFUSING: usize = 4;

/// What a new connection may do, decided before its handshake so that
/// connections still in one count against the bound.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Admit {
    /// A slot is held for it ([`Hub::join`] takes it, [`Hub::release`] gives it back).
    Viewer,
    /// Past the bound: it is told so after its handshake ([`Hub::release`] after).
    Refuse,
    /// Past the bound and past [`MAX_REFUSING`]: closed without a word.
    Drop,
}

/// A viewer's two queues: protocol text ([`CONTROL_QUEUE`]) and message
/// data (`view.client_queue_messages`).
pub struct Queues {
    pub control: mpsc::Receiver<String>,
    pub data: mpsc::Receiver<Vec<u8>>,
    pub kept: Arc<KeptFrames>,
}

/// A viewer's kept messages not yet sent: one frame per subscription at
/// most, so bounded by its subscriptions.
#[derive(Debug, Default)]
pub struct KeptFrames {
    frames: Mutex<BTreeMap<u32, Vec<u8>>>,
    pub ready: Notify,
}

impl KeptFrames {
    fn lock(&self) -> std::sync::MutexGuard<'_, BTreeMap<u32, Vec<u8>>> {
        match self.frames.lock() {
            Ok(g) => g,
            Err(poisoned) => poisoned.into_inner(),
        }
    }

    fn put(&self, subscription: u32, frame: Vec<u8>) {
        self.lock().insert(subscription, frame);
        self.ready.notify_one();
    }

    fn forget(&self, subscription: u32) {
        self.lock().remove(&subscription);
    }

    /// Everything waiting, in subscription order.
    pub fn take(&self) -> Vec<Vec<u8>> {
        std::mem::take(&mut *self.lock()).into_values().collect()
    }
}

/// A kept message: whether its channel is latched, its log time, its data.
struct Kept {
    latched: bool,
    log_time_ns: u64,
    data: Vec<u8>,
}

struct Viewer {
    control: mpsc::Sender<String>,
    data: mpsc::Sender<Vec<u8>>,
    kept: Arc<KeptFrames>,
    /// subscription id → channel id.
    subscriptions: BTreeMap<u32, u64>,
    dropped: u64,
}

pub struct Hub {
    name: String,
    session: String,
    max_viewers: usize,
    queue_messages: usize,
    channels: BTreeMap<u64, Advertised>,
    kept: BTreeMap<u64, Kept>,
    viewers: BTreeMap<u64, Viewer>,
    /// Connections in their handshake holding a viewer's slot, and ones
    /// being refused.
    connecting: usize,
    refusing: usize,
    next_viewer: u64,
    wanted: Arc<Wanted>,
    counters: Arc<ViewCounters>,
}

/// A viewer past `max_clients`.
#[derive(Debug, PartialEq, Eq)]
pub struct Full(pub usize);

impl Hub {
    pub fn new(
        name: String,
        max_viewers: usize,
        queue_messages: usize,
        wanted: Arc<Wanted>,
    ) -> Self {
        let session = format!("{}", std::process::id());
        Self {
            name,
            session,
            max_viewers,
            queue_messages: queue_messages.max(1),
            channels: BTreeMap::new(),
            kept: BTreeMap::new(),
            viewers: BTreeMap::new(),
            connecting: 0,
            refusing: 0,
            next_viewer: 0,
            wanted,
            counters: Arc::default(),
        }
    }

    /// A connection accepted, before its handshake.
    pub fn admit(&mut self) -> Admit {
        if self.viewers.len() + self.connecting < self.max_viewers {
            self.connecting += 1;
            Admit::Viewer
        } else if self.refusing < MAX_REFUSING {
            self.refusing += 1;
            Admit::Refuse
        } else {
            Admit::Drop
        }
    }

    /// An admitted connection that did not become a viewer (its handshake
    /// failed, or it was refused) gives its place back.
    pub fn release(&mut self, admitted: Admit) {
        match admitted {
            Admit::Viewer => self.connecting = self.connecting.saturating_sub(1),
            Admit::Refuse => self.refusing = self.refusing.saturating_sub(1),
            Admit::Drop => {}
        }
    }

    pub fn counters(&self) -> Arc<ViewCounters> {
        self.counters.clone()
    }

    /// The health answer `view`: viewers connected and in their
    /// handshake, messages sent, and messages lost, by slow viewers and
    /// (`tap_dropped`) on the way from the log thread.
    pub fn health(&self, tap_dropped: u64) -> serde_json::Value {
        serde_json::json!({
            "clients": self.viewers.len(),
            "connecting": self.connecting,
            "max_clients": self.max_viewers,
            "channels": self.channels.len(),
            "sent": self.counters.sent.load(Ordering::Relaxed),
            "dropped_slow_viewers": self.counters.dropped.load(Ordering::Relaxed),
            "dropped_before_view": tap_dropped,
        })
    }

    /// The bound: `max_clients`.
    pub fn max_viewers(&self) -> usize {
        self.max_viewers
    }

    /// A new viewer, on the slot [`Hub::admit`] held for it, told who we
    /// are and every channel so far.
    pub fn join(&mut self) -> Result<(u64, Queues), Full> {
        self.connecting = self.connecting.saturating_sub(1);
        if self.viewers.len() >= self.max_viewers {
            return Err(Full(self.max_viewers));
        }
        let (control, control_rx) = mpsc::channel(CONTROL_QUEUE);
        let (data, data_rx) = mpsc::channel(self.queue_messages);
        let _ = control.try_send(protocol::server_info(&self.name, &self.session));
        if !self.channels.is_empty() {
            let _ = control.try_send(protocol::advertise(self.channels.values()));
        }
        let id = self.next_viewer;
        self.next_viewer += 1;
        let kept = Arc::new(KeptFrames::default());
        let subscriptions = BTreeMap::new();
        let viewer = Viewer { control, data, kept: kept.clone(), subscriptions, dropped: 0 };
        self.viewers.insert(id, viewer);
        Ok((id, Queues { control: control_rx, data: data_rx, kept }))
    }

    /// A viewer gone; its messages dropped for being slow.
    pub fn leave(&mut self, viewer: u64) -> u64 {
        let dropped = self.viewers.remove(&viewer).map_or(0, |v| v.dropped);
        self.update_wanted();
        dropped
    }

    pub fn on_event(&mut self, event: ViewEvent) {
        match event {
            ViewEvent::Kept { advertise, channel, latched, log_time_ns, data } => {
                if let Some(c) = advertise {
                    let text = protocol::advertise([&c]);
                    for v in self.viewers.values() {
                        let _ = v.control.try_send(text.clone());
                    }
                    self.channels.insert(c.id, c);
                }
                for v in self.viewers.values() {
                    for (&sub, _) in v.subscriptions.iter().filter(|(_, c)| **c == channel) {
                        v.kept.put(sub, protocol::message_data(sub, log_time_ns, &data));
                    }
                }
                self.kept.insert(channel, Kept { latched, log_time_ns, data });
            }
            ViewEvent::Superseded { channel } => {
                if self.kept.get(&channel).is_some_and(|k| !k.latched) {
                    self.kept.remove(&channel);
                }
            }
            ViewEvent::Message { channel, log_time_ns, data } => {
                // A channel's first message is kept only while it is its latest.
                if self.kept.get(&channel).is_some_and(|k| !k.latched) {
                    self.kept.remove(&channel);
                }
                for v in self.viewers.values_mut() {
                    for (&sub, _) in v.subscriptions.iter().filter(|(_, c)| **c == channel) {
                        let frame = protocol::message_data(sub, log_time_ns, &data);
                        if v.data.try_send(frame).is_err() {
                            v.dropped += 1;
                            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                }
            }
        }
    }

    /// A text message from `viewer`.
    pub fn on_text(&mut self, viewer: u64, text: &str) {
        let op = protocol::parse_client(text);
        let Some(v) = self.viewers.get_mut(&viewer) else { return };
        match op {
            Ok(ClientOp::Subscribe(subs)) => {
                for (sub, channel) in subs {
                    // One subscription per channel and no reused id: each
                    // subscription is a copy of every message, so a viewer
                    // could otherwise multiply the view's memory at will.
                    let refusal = if !self.channels.contains_key(&channel) {
                        Some(format!("subscribe {sub}: no channel {channel}"))
                    } else if v.subscriptions.contains_key(&sub) {
                        Some(format!("subscribe {sub}: the id is in use"))
                    } else if v.subscriptions.values().any(|c| *c == channel) {
                        Some(format!("subscribe {sub}: channel {channel} is subscribed already"))
                    } else {
                        None
                    };
                    match refusal {
                        None => {
                            v.subscriptions.insert(sub, channel);
                            if let Some(k) = self.kept.get(&channel) {
                                let frame = protocol::message_data(sub, k.log_time_ns, &k.data);
                                v.kept.put(sub, frame);
                            }
                        }
                        Some(text) => {
                            let _ = v.control.try_send(protocol::status(Level::Warning, &text));
                        }
                    }
                }
            }
            Ok(ClientOp::Unsubscribe(subs)) => {
                for sub in subs {
                    v.subscriptions.remove(&sub);
                    v.kept.forget(sub);
                }
            }
            Ok(ClientOp::Refused(op)) => {
                let text = format!("{op}: this view is read-only; it serves subscriptions only");
                let _ = v.control.try_send(protocol::status(Level::Warning, &text));
            }
            Err(e) => {
                let _ = v.control.try_send(protocol::status(Level::Warning, &e.to_string()));
            }
        }
        self.update_wanted();
    }

    fn update_wanted(&self) {
        let wanted: BTreeSet<u64> =
            self.viewers.values().flat_map(|v| v.subscriptions.values().copied()).collect();
        self.wanted.replace(wanted);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn advertised(id: u64, topic: &str) -> Advertised {
        Advertised {
            id,
            topic: topic.into(),
            encoding: "json".into(),
            schema_name: "foxglove.PointCloud".into(),
            schema_encoding: "jsonschema".into(),
            schema: "{}".into(),
        }
    }

    /// A channel's first message, which announces it.
    fn channel(id: u64, topic: &str) -> ViewEvent {
        let advertise = Some(advertised(id, topic));
        ViewEvent::Kept { advertise, channel: id, latched: false, log_time_ns: 0, data: vec![1] }
    }

    fn message(channel: u64, t: u64) -> ViewEvent {
        ViewEvent::Message { channel, log_time_ns: t, data: vec![7; 3] }
    }

    fn ops(q: &mut Queues) -> Vec<String> {
        let mut out = Vec::new();
        while let Ok(t) = q.control.try_recv() {
            let v: serde_json::Value = serde_json::from_str(&t).unwrap();
            out.push(v["op"].as_str().unwrap().to_string());
        }
        out
    }

    #[test]
    fn a_viewer_gets_what_it_subscribed_to_and_no_more() {
        let wanted = Arc::new(Wanted::default());
        let mut hub = Hub::new("t".into(), 2, 8, wanted.clone());
        hub.on_event(channel(0, "/mbes/swath"));
        let (a, mut qa) = hub.join().unwrap();
        assert_eq!(ops(&mut qa), ["serverInfo", "advertise"]);
        hub.on_event(channel(1, "/nav/pose"));
        assert_eq!(ops(&mut qa), ["advertise"]);
        hub.on_text(
            a,
            r#"{"op":"subscribe","subscriptions":[{"id":5,"channelId":1},{"id":6,"channelId":9}]}"#,
        );
        assert_eq!(ops(&mut qa), ["status"], "channel 9 does not exist");
        assert!(wanted.contains(1) && !wanted.contains(0));
        hub.on_event(message(0, 10));
        hub.on_event(message(1, 11));
        let frame = qa.data.try_recv().unwrap();
        assert_eq!(&frame[..5], &[1, 5, 0, 0, 0]);
        assert!(qa.data.try_recv().is_err());
        hub.on_text(a, r#"{"op":"unsubscribe","subscriptionIds":[5]}"#);
        assert!(!wanted.contains(1));
        hub.on_text(a, r#"{"op":"publish"}"#);
        assert_eq!(ops(&mut qa), ["status"]);
    }

    #[test]
    fn a_slow_viewer_loses_its_own_messages_only() {
        let mut hub = Hub::new("t".into(), 2, 4, Arc::new(Wanted::default()));
        hub.on_event(channel(0, "/mbes/swath"));
        let (slow, _slow_queues) = hub.join().unwrap();
        let (fast, mut fast_queues) = hub.join().unwrap();
        let sub = r#"{"op":"subscribe","subscriptions":[{"id":1,"channelId":0}]}"#;
        hub.on_text(slow, sub);
        hub.on_text(fast, sub);
        let mut received = 0;
        for t in 0..100 {
            hub.on_event(message(0, t));
            while fast_queues.data.try_recv().is_ok() {
                received += 1;
            }
        }
        assert_eq!(received, 100);
        assert_eq!(hub.health(3)["dropped_slow_viewers"], 96);
        assert_eq!(hub.health(3)["clients"], 2);
        assert_eq!(hub.leave(slow), 96);
        assert_eq!(hub.leave(fast), 0);
    }

    #[test]
    fn a_viewer_cannot_multiply_its_subscriptions_or_its_statuses() {
        let mut hub = Hub::new("t".into(), 1, 8, Arc::new(Wanted::default()));
        hub.on_event(channel(0, "/mbes/swath"));
        let (a, mut q) = hub.join().unwrap();
        ops(&mut q);
        let sub = |id: u32| {
            format!(r#"{{"op":"subscribe","subscriptions":[{{"id":{id},"channelId":0}}]}}"#)
        };
        hub.on_text(a, &sub(1));
        hub.on_text(a, &sub(1));
        hub.on_text(a, &sub(2));
        assert_eq!(ops(&mut q), ["status", "status"], "a reused id, a second subscription");
        hub.on_event(message(0, 1));
        assert!(q.data.try_recv().is_ok() && q.data.try_recv().is_err(), "one copy only");
        // A viewer that sends bad requests and never reads holds at most
        // CONTROL_QUEUE statuses.
        for _ in 0..10 * CONTROL_QUEUE {
            hub.on_text(a, "not json");
        }
        assert_eq!(ops(&mut q).len(), CONTROL_QUEUE);
    }

    #[test]
    fn a_late_viewer_gets_the_model_and_a_first_message_still_the_latest() {
        let mut hub = Hub::new("t".into(), 2, 1, Arc::new(Wanted::default()));
        let model = Some(advertised(0, "/model/points"));
        let big = vec![9; 1 << 16];
        hub.on_event(ViewEvent::Kept {
            advertise: model,
            channel: 0,
            latched: true,
            log_time_ns: 5,
            data: big.clone(),
        });
        hub.on_event(channel(1, "/mbes/swath"));
        hub.on_event(channel(2, "/nav/pose"));
        hub.on_event(message(2, 7));
        for t in 0..10 {
            // A later message drops a first message that is not latched.
            hub.on_event(message(1, t));
        }
        let (a, q) = hub.join().unwrap();
        let sub = r#"{"op":"subscribe","subscriptions":[{"id":1,"channelId":0},{"id":2,"channelId":1},{"id":3,"channelId":2}]}"#;
        hub.on_text(a, sub);
        let frames = q.kept.take();
        assert_eq!(frames.len(), 1, "the model only: the others' first messages are old");
        assert_eq!(&frames[0][..5], &[1, 1, 0, 0, 0]);
        assert_eq!(&frames[0][13..], &big[..]);
        // A first message that is still the channel's latest is kept too.
        hub.on_event(channel(3, "/model/tf"));
        hub.on_text(a, r#"{"op":"subscribe","subscriptions":[{"id":4,"channelId":3}]}"#);
        assert_eq!(q.kept.take().len(), 1);
    }

    #[test]
    fn viewers_are_bounded() {
        let mut hub = Hub::new("t".into(), 1, 4, Arc::new(Wanted::default()));
        let (a, _q) = hub.join().unwrap();
        assert_eq!(hub.join().err(), Some(Full(1)));
        hub.leave(a);
        assert!(hub.join().is_ok());
    }

    #[test]
    fn connections_in_their_handshake_count_against_the_bound() {
        let mut hub = Hub::new("t".into(), 2, 4, Arc::new(Wanted::default()));
        assert_eq!(hub.admit(), Admit::Viewer);
        assert_eq!(hub.admit(), Admit::Viewer);
        // Two handshakes under way hold both slots.
        for _ in 0..MAX_REFUSING {
            assert_eq!(hub.admit(), Admit::Refuse);
        }
        assert_eq!(hub.admit(), Admit::Drop);
        hub.release(Admit::Refuse);
        assert_eq!(hub.admit(), Admit::Refuse);
        // One handshake fails: its slot is free again.
        hub.release(Admit::Viewer);
        let _joined = hub.join().unwrap();
        assert_eq!(hub.admit(), Admit::Viewer);
    }
}
