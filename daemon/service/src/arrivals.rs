//! The sources' queues as the core task sees them: one bounded queue per
//! source, taken from in turn. A source that floods fills its own queue
//! and waits (or, for UDP, drops) at its own bound; the sonar's chunks
//! never stand behind it. The order the core task takes messages in is
//! the order they are logged, so a replay still reproduces the run.

use seafuse_drivers::transport::SourceMessage;
use std::task::{Context, Poll};
use tokio::sync::mpsc;

/// The sonar's queue (and a serial port's, and a replay's): at the
/// MB2250's ~1 MB/s this is several seconds of data before the source has to wait.
pub const RAW_QUEUE: usize = 4096;

/// The queue of a UDP listener, the CAN bus and PPS: they send a few
/// hundred small messages a second at most, so this is seconds too, and
/// bounds what one misbehaving sender can hold in memory.
pub const SENSOR_QUEUE: usize = 256;

/// The queues, taken from round-robin.
#[derive(Debug, Default)]
pub(crate) struct Arrivals {
    queues: Vec<mpsc::Receiver<SourceMessage>>,
    /// Where the next turn starts, so a busy queue cannot keep the turn.
    next: usize,
}

impl Arrivals {
    pub(crate) fn new() -> Arrivals {
        Arrivals::default()
    }

    /// A new queue of `bound` messages; its sender belongs to one source.
    pub(crate) fn queue(&mut self, bound: usize) -> mpsc::Sender<SourceMessage> {
        let (tx, rx) = mpsc::channel(bound.max(1));
        self.queues.push(rx);
        tx
    }

    /// The next message of the next queue that has one; `None` once every
    /// sender is gone and every queue empty. Cancel-safe: nothing is taken
    /// unless it is returned.
    pub(crate) async fn recv(&mut self) -> Option<SourceMessage> {
        std::future::poll_fn(|cx| self.poll_recv(cx)).await
    }

    fn poll_recv(&mut self, cx: &mut Context<'_>) -> Poll<Option<SourceMessage>> {
        let mut i = 0;
        let n = self.queues.len();
        let mut open = 0;
        while i < n {
            let at = (self.next + i) % n;
            i += 1;
            let Some(queue) = self.queues.get_mut(at) else { continue };
            match queue.poll_recv(cx) {
                Poll::Ready(Some(m)) => {
                    self.next = (at + 1) % n;
                    return Poll::Ready(Some(m));
                }
                Poll::Ready(None) => {}
                Poll::Pending => open += 1,
            }
        }
        // Closed queues stay in the list (empty, they cost a poll each);
        // removing them would shift the turn for no gain.
        if open == 0 { Poll::Ready(None) } else { Poll::Pending }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bytes::Bytes;
    use seafuse_drivers::RxTime;
    use seafuse_drivers::transport::RawChunk;

    fn chunk(sensor: &str, i: u8) -> SourceMessage {
        SourceMessage::Chunk(RawChunk {
            sensor: sensor.into(),
            rx: RxTime::now(),
            offset: u64::from(i),
            bytes: Bytes::from(vec![i]),
        })
    }

    fn who(m: &SourceMessage) -> (String, u64) {
        match m {
            SourceMessage::Chunk(c) => (c.sensor.to_string(), c.offset),
            SourceMessage::Event(e) => (e.sensor.to_string(), u64::MAX),
        }
    }

    #[tokio::test]
    async fn a_full_queue_does_not_keep_the_others_waiting() {
        let mut arrivals = Arrivals::new();
        let flood = arrivals.queue(8);
        let sonar = arrivals.queue(8);
        for i in 0..8 {
            flood.try_send(chunk("flood", i)).unwrap();
        }
        // The flooder is at its bound; the sonar still has room.
        assert!(flood.try_send(chunk("flood", 8)).is_err());
        sonar.try_send(chunk("sonar", 0)).unwrap();
        sonar.try_send(chunk("sonar", 1)).unwrap();
        let mut order = Vec::new();
        for _ in 0..4 {
            order.push(who(&arrivals.recv().await.unwrap()));
        }
        let s = |n: &str, i| (n.to_string(), i);
        assert_eq!(order, vec![s("flood", 0), s("sonar", 0), s("flood", 1), s("sonar", 1)]);
    }

    #[tokio::test]
    async fn each_queue_keeps_its_order_and_the_end_comes_when_all_are_done() {
        let mut arrivals = Arrivals::new();
        let a = arrivals.queue(16);
        let b = arrivals.queue(16);
        for i in 0..5 {
            a.try_send(chunk("a", i)).unwrap();
        }
        b.try_send(chunk("b", 0)).unwrap();
        drop(a);
        drop(b);
        let mut seen = Vec::new();
        while let Some(m) = arrivals.recv().await {
            seen.push(who(&m));
        }
        let of = |n: &str| seen.iter().filter(|(s, _)| s == n).map(|(_, i)| *i).collect::<Vec<_>>();
        assert_eq!(of("a"), vec![0, 1, 2, 3, 4]);
        assert_eq!(of("b"), vec![0]);
    }

    #[tokio::test]
    async fn an_open_sender_with_nothing_to_say_keeps_the_core_waiting() {
        let mut arrivals = Arrivals::new();
        let _keep_open = arrivals.queue(1);
        let mut cx = Context::from_waker(std::task::Waker::noop());
        assert!(arrivals.poll_recv(&mut cx).is_pending());
        assert!(Arrivals::new().recv().await.is_none());
    }
}
