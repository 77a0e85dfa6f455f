//! The bounded queue the core task offers filtered swaths through to a
//! worker thread (the tracker's, SLAM's). Live, a full queue drops the
//! swath for that worker and counts it, so a worker that falls behind
//! never holds up a ping; in a replay the offer waits instead, so the
//! worker sees every swath and its outputs depend on the data alone.

use seafuse_core::sounding::Swath;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};

pub(crate) struct SwathQueue {
    tx: Option<SyncSender<Arc<Swath>>>,
    dropped: AtomicU64,
    wait_when_full: bool,
}

impl SwathQueue {
    /// A queue of at most `bound` swaths (at least one), and the worker's end.
    pub(crate) fn new(bound: usize, wait_when_full: bool) -> (SwathQueue, Receiver<Arc<Swath>>) {
        let (tx, rx) = sync_channel(bound.max(1));
        (SwathQueue { tx: Some(tx), dropped: AtomicU64::new(0), wait_when_full }, rx)
    }

    /// Hands a swath over, shared, not copied: the ping path only bumps a
    /// count. A closed or ended worker's swaths count as dropped (live).
    pub(crate) fn offer(&self, swath: &Arc<Swath>) {
        let Some(tx) = &self.tx else { return };
        if self.wait_when_full {
            let _ = tx.send(swath.clone());
            return;
        }
        if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) =
            tx.try_send(swath.clone())
        {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Swaths the worker never saw because its queue was full.
    pub(crate) fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// No more swaths: the worker's `recv` ends once it has taken what is queued.
    pub(crate) fn close(&mut self) {
        self.tx.take();
    }
}
