//! The sending side every source shares, and the shutdown signal: the
//! part of the transports that runs on tokio.

use super::{
    RawChunk, SHUTDOWN_GRACE, SourceEvent, SourceEventRecord, SourceMessage, SourceStats, Stop,
};
use crate::RxTime;
use bytes::Bytes;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{mpsc, watch};

/// Shutdown signal for every source: `true` (or a dropped sender) means stop.
pub type ShutdownWatch = watch::Receiver<bool>;

/// Resolves once shutdown is signalled or the signal's sender is gone.
pub async fn shutdown_signalled(shutdown: &mut ShutdownWatch) {
    // `wait_for` errs when the sender is dropped: nobody can tell us to keep
    // going any more, so that is a shutdown too.
    let _ = shutdown.wait_for(|stop| *stop).await;
}

/// Sleeps `delay` unless shutdown comes first; `true` if shutdown came.
pub(crate) async fn sleep_or_shutdown(delay: Duration, shutdown: &mut ShutdownWatch) -> bool {
    tokio::select! {
        _ = tokio::time::sleep(delay) => false,
        _ = shutdown_signalled(shutdown) => true,
    }
}

/// The sending side shared by every source: stamps, counts and delivers.
#[derive(Debug, Clone)]
pub struct Outlet {
    sensor: Arc<str>,
    tx: mpsc::Sender<SourceMessage>,
    stats: Arc<SourceStats>,
    offset: u64,
    /// The consumer already let a shutdown grace expire: it is not draining,
    /// so later messages do not wait for it again.
    gave_up: bool,
}

impl Outlet {
    pub fn new(sensor: Arc<str>, tx: mpsc::Sender<SourceMessage>, stats: Arc<SourceStats>) -> Self {
        Self { sensor, tx, stats, offset: 0, gave_up: false }
    }

    pub fn sensor(&self) -> &Arc<str> {
        &self.sensor
    }

    pub fn stats(&self) -> &Arc<SourceStats> {
        &self.stats
    }

    /// Counts and delivers bytes received at `rx`; awaits when the consumer
    /// is full (see the module's backpressure policy).
    pub async fn chunk(
        &mut self,
        rx: RxTime,
        bytes: Bytes,
        shutdown: &mut ShutdownWatch,
    ) -> Result<(), Stop> {
        let Some(msg) = self.counted(rx, bytes) else { return Ok(()) };
        self.deliver(msg, shutdown, true).await
    }

    /// Counts bytes received at `rx` and places them in the stream; `None`
    /// for an empty read, which carries nothing to deliver.
    fn counted(&mut self, rx: RxTime, bytes: Bytes) -> Option<SourceMessage> {
        if bytes.is_empty() {
            return None;
        }
        self.stats.record_rx(rx, bytes.len());
        let offset = self.offset;
        self.offset = self.offset.saturating_add(bytes.len() as u64);
        Some(SourceMessage::Chunk(RawChunk { sensor: self.sensor.clone(), rx, offset, bytes }))
    }

    /// Counts and delivers bytes received at `rx` if the consumer has room,
    /// else drops and counts them: for senders that cannot be slowed down
    /// (UDP), whose waiting would only move the loss into the kernel.
    pub fn chunk_or_drop(&mut self, rx: RxTime, bytes: Bytes) -> Result<(), Stop> {
        let Some(msg) = self.counted(rx, bytes) else { return Ok(()) };
        match self.tx.try_send(msg) {
            Ok(()) => Ok(()),
            Err(mpsc::error::TrySendError::Full(_)) => {
                self.stats.record_dropped();
                Ok(())
            }
            Err(mpsc::error::TrySendError::Closed(_)) => Err(Stop::Closed),
        }
    }

    /// Delivers a connection event (also reflected in the counters).
    pub async fn event(
        &mut self,
        event: SourceEvent,
        shutdown: &mut ShutdownWatch,
    ) -> Result<(), Stop> {
        match &event {
            SourceEvent::Connected { .. } => self.stats.record_connected(),
            SourceEvent::Disconnected { .. } | SourceEvent::EndOfStream => {
                self.stats.record_disconnected()
            }
            SourceEvent::Reconnecting { .. } => {}
        }
        let msg = SourceMessage::Event(SourceEventRecord {
            sensor: self.sensor.clone(),
            at: RxTime::now(),
            event,
        });
        self.deliver(msg, shutdown, false).await
    }

    async fn deliver(
        &mut self,
        msg: SourceMessage,
        shutdown: &mut ShutdownWatch,
        is_data: bool,
    ) -> Result<(), Stop> {
        // Fast path: no await at all while the consumer keeps up.
        let msg = match self.tx.try_send(msg) {
            Ok(()) => return Ok(()),
            Err(mpsc::error::TrySendError::Closed(_)) => return Err(Stop::Closed),
            Err(mpsc::error::TrySendError::Full(_)) if self.gave_up => {
                if is_data {
                    self.stats.record_dropped();
                }
                return Err(Stop::Shutdown);
            }
            Err(mpsc::error::TrySendError::Full(msg)) => msg,
        };
        let stopping = *shutdown.borrow();
        if !stopping {
            let permit = tokio::select! {
                p = self.tx.reserve() => Some(p),
                _ = shutdown_signalled(shutdown) => None,
            };
            match permit {
                Some(Ok(permit)) => {
                    permit.send(msg);
                    return Ok(());
                }
                Some(Err(_)) => return Err(Stop::Closed),
                None => {}
            }
        }
        // Shutting down with a full consumer: give it a bounded grace.
        match self.tx.send_timeout(msg, SHUTDOWN_GRACE).await {
            Ok(()) => Ok(()),
            Err(mpsc::error::SendTimeoutError::Closed(_)) => Err(Stop::Closed),
            Err(mpsc::error::SendTimeoutError::Timeout(_)) => {
                self.gave_up = true;
                if is_data {
                    self.stats.record_dropped();
                }
                Err(Stop::Shutdown)
            }
        }
    }
}

/// How a byte-stream read loop ended.
#[derive(Debug)]
pub(crate) enum PumpEnd {
    Eof,
    Error(std::io::Error),
    Stop(Stop),
}

/// Reads `reader` until EOF, error or shutdown, delivering every byte read.
pub(crate) async fn pump<R>(
    reader: &mut R,
    outlet: &mut Outlet,
    shutdown: &mut ShutdownWatch,
    read_size: usize,
) -> PumpEnd
where
    R: tokio::io::AsyncRead + Unpin,
{
    use tokio::io::AsyncReadExt;
    let mut buf = bytes::BytesMut::with_capacity(read_size);
    loop {
        // `split` leaves only the unused capacity behind; with none left a
        // read would return 0 and look like EOF.
        if buf.capacity() < (read_size / 4).max(1) {
            buf.reserve(read_size);
        }
        let read = tokio::select! {
            r = reader.read_buf(&mut buf) => r,
            _ = shutdown_signalled(shutdown) => return PumpEnd::Stop(Stop::Shutdown),
        };
        let rx = RxTime::now();
        match read {
            Ok(0) => return PumpEnd::Eof,
            Ok(_) => {
                let bytes = buf.split().freeze();
                if let Err(stop) = outlet.chunk(rx, bytes, shutdown).await {
                    return PumpEnd::Stop(stop);
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return PumpEnd::Error(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn full_consumer_at_shutdown_drops_and_counts_after_grace() {
        tokio::time::pause();
        let (tx, _rx_keep) = mpsc::channel(1);
        let stats = SourceStats::new();
        let mut outlet = Outlet::new("x".into(), tx, stats.clone());
        let (stop_tx, mut stop) = watch::channel(false);
        outlet.chunk(RxTime::now(), Bytes::from_static(b"a"), &mut stop).await.unwrap();
        stop_tx.send(true).unwrap();
        let r = outlet.chunk(RxTime::now(), Bytes::from_static(b"b"), &mut stop).await;
        assert_eq!(r, Err(Stop::Shutdown));
        assert_eq!(stats.snapshot(0).dropped_chunks, 1);
    }

    #[test]
    fn events_serialise_tagged_and_back() {
        let e = SourceEvent::Reconnecting { attempt: 2, delay_ms: 200, reason: "refused".into() };
        let text = serde_json::to_string(&e).unwrap();
        assert_eq!(
            text,
            r#"{"event":"reconnecting","attempt":2,"delay_ms":200,"reason":"refused"}"#
        );
        assert_eq!(serde_json::from_str::<SourceEvent>(&text).unwrap(), e);
    }

    #[tokio::test]
    async fn offsets_run_on_across_chunks() {
        let (tx, mut rx) = mpsc::channel(8);
        let mut outlet = Outlet::new("x".into(), tx, SourceStats::new());
        let (_stop_tx, mut stop) = watch::channel(false);
        outlet.chunk(RxTime::now(), Bytes::from_static(b"abc"), &mut stop).await.unwrap();
        outlet.chunk(RxTime::now(), Bytes::from_static(b"de"), &mut stop).await.unwrap();
        let mut offsets = Vec::new();
        while let Ok(SourceMessage::Chunk(c)) = rx.try_recv() {
            offsets.push(c.offset);
        }
        assert_eq!(offsets, vec![0, 3]);
    }

    #[tokio::test]
    async fn a_full_consumer_costs_a_dropping_source_its_chunk_not_a_wait() {
        let (tx, mut rx) = mpsc::channel(1);
        let stats = SourceStats::new();
        let mut outlet = Outlet::new("x".into(), tx, stats.clone());
        outlet.chunk_or_drop(RxTime::now(), Bytes::from_static(b"a")).unwrap();
        outlet.chunk_or_drop(RxTime::now(), Bytes::from_static(b"b")).unwrap();
        assert_eq!(stats.snapshot(0).dropped_chunks, 1);
        assert!(matches!(rx.try_recv(), Ok(SourceMessage::Chunk(c)) if c.bytes == "a"));
        outlet.chunk_or_drop(RxTime::now(), Bytes::from_static(b"c")).unwrap();
        assert!(matches!(rx.try_recv(), Ok(SourceMessage::Chunk(c)) if c.bytes == "c"));
        drop(rx);
        let r = outlet.chunk_or_drop(RxTime::now(), Bytes::from_static(b"d"));
        assert_eq!(r, Err(Stop::Closed));
    }
}
