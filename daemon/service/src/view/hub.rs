//! [`Hub`]: the channels advertised so far, the viewers connected, what each
//! subscribed to, and the fan-out of each message into each viewer's own
//! bounded queue. Never waits: a viewer whose queue is full loses that
//! message (counted), and nobody else notices.

use super::protocol::{self, Advertised, ClientOp, Level};
use super::tap::{ViewEvent, Wanted};
use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use tokio::sync::mpsc;

/// Text messages (server info, advertisements, statuses) held per viewer.
/// Bounded: a viewer that sends bad requests and never reads loses its own
/// statuses rather than growing the vehicle's memory.
const CONTROL_QUEUE: usize = 256;

/// A viewer's two queues: protocol text ([`CONTROL_QUEUE`]) and message
/// data (`view.client_queue_messages`).
pub struct Queues {
    pub control: mpsc::Receiver<String>,
    pub data: mpsc::Receiver<Vec<u8>>,
}

struct Viewer {
    control: mpsc::Sender<String>,
    data: mpsc::Sender<Vec<u8>>,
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
    viewers: BTreeMap<u64, Viewer>,
    next_viewer: u64,
    wanted: Arc<Wanted>,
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
            viewers: BTreeMap::new(),
            next_viewer: 0,
            wanted,
        }
    }

    /// A new viewer, told who we are and every channel so far.
    pub fn join(&mut self) -> Result<(u64, Queues), Full> {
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
        self.viewers
            .insert(id, Viewer { control, data, subscriptions: BTreeMap::new(), dropped: 0 });
        Ok((id, Queues { control: control_rx, data: data_rx }))
    }

    /// A viewer gone; its messages dropped for being slow.
    pub fn leave(&mut self, viewer: u64) -> u64 {
        let dropped = self.viewers.remove(&viewer).map_or(0, |v| v.dropped);
        self.update_wanted();
        dropped
    }

    pub fn on_event(&mut self, event: ViewEvent) {
        match event {
            ViewEvent::Channel(c) => {
                let text = protocol::advertise([&c]);
                for v in self.viewers.values() {
                    let _ = v.control.try_send(text.clone());
                }
                self.channels.insert(c.id, c);
            }
            ViewEvent::Message { channel, log_time_ns, data } => {
                for v in self.viewers.values_mut() {
                    for (&sub, _) in v.subscriptions.iter().filter(|(_, c)| **c == channel) {
                        let frame = protocol::message_data(sub, log_time_ns, &data);
                        if v.data.try_send(frame).is_err() {
                            v.dropped += 1;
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

    fn channel(id: u64, topic: &str) -> ViewEvent {
        ViewEvent::Channel(Advertised {
            id,
            topic: topic.into(),
            encoding: "json".into(),
            schema_name: "foxglove.PointCloud".into(),
            schema_encoding: "jsonschema".into(),
            schema: "{}".into(),
        })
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
    fn viewers_are_bounded() {
        let mut hub = Hub::new("t".into(), 1, 4, Arc::new(Wanted::default()));
        let (a, _q) = hub.join().unwrap();
        assert_eq!(hub.join().err(), Some(Full(1)));
        hub.leave(a);
        assert!(hub.join().is_ok());
    }
}
