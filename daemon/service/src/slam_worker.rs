//! On-board SLAM on its own thread, beside the ping path and the tracker.
//!
//! As with the tracker ([`crate::worker`]), the core task offers every
//! filtered swath through a bounded queue: live, a full queue drops the
//! swath for the graph (counted), so registering submaps and solving the
//! graph never delay a ping; a replay waits instead, so the graph depends
//! on the data alone. The thread runs at a lower priority and leaves a core
//! to the ping path. What the graph holds is published for health's
//! `registration` answer whenever it changes. Past `[slam] max_mib` the
//! thread takes no more swaths (the graph keeps every submap): it says so
//! on health rather than grow until the vehicle's memory runs out.

use crate::swath_queue::SwathQueue;
use seafuse_config::SlamConfig;
use seafuse_core::slam::{GraphHealth, SlamParams, SlamSurvey};
use seafuse_core::sounding::Swath;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Receiver;
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

pub struct SlamWorker {
    swaths: SwathQueue,
    status: Arc<Mutex<GraphHealth>>,
    /// Set at a stop: the thread skips what is still queued.
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl SlamWorker {
    /// Starts the graph's thread when `[slam]` is enabled. `wait_when_full`:
    /// a replay (never drop).
    pub fn spawn(config: &SlamConfig, wait_when_full: bool) -> Option<SlamWorker> {
        if !config.enabled {
            return None;
        }
        let (queue, swaths) = SwathQueue::new(config.queue_swaths, wait_when_full);
        let status = Arc::new(Mutex::new(GraphHealth { running: true, ..Default::default() }));
        let shared = status.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let stopped = stop.clone();
        let (nice, max_bytes) = (config.worker_nice, config.max_mib.saturating_mul(1 << 20));
        let spawned = std::thread::Builder::new()
            .name("slam".into())
            .spawn(move || run(swaths, shared, stopped, nice, max_bytes));
        let handle = match spawned {
            Ok(h) => h,
            Err(e) => {
                tracing::error!("slam: cannot start its thread: {e}");
                return None;
            }
        };
        Some(SlamWorker { swaths: queue, status, stop, handle: Some(handle) })
    }

    /// Hands a swath to the graph's thread (see [`SwathQueue::offer`]).
    pub fn offer(&self, swath: &Arc<Swath>) {
        self.swaths.offer(swath);
    }

    /// The `graph` of health's `registration` answer. A thread that ended
    /// while swaths still come (it panicked) shows as not running.
    pub fn health(&self) -> GraphHealth {
        let mut h = self.status.lock().unwrap_or_else(PoisonError::into_inner).clone();
        h.dropped_swaths = self.swaths.dropped();
        h.running = self.handle.as_ref().is_some_and(|t| !t.is_finished());
        h
    }

    /// Closes the queue and waits for the thread to work through it and
    /// close the last submap (the end of a recording). Blocks.
    pub fn finish(mut self) -> GraphHealth {
        self.swaths.close();
        self.join();
        self.health()
    }

    /// The first half of a stop: the thread skips what is queued from now
    /// on, so that it ends while other workers are waited for.
    pub fn begin_stop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.swaths.close();
    }

    /// At a stop: the queue is skipped, and the thread waited for at most
    /// `within` (a solve in progress is left to end with the process).
    /// Blocks. What the graph held when it was left.
    pub fn abandon(mut self, within: Duration) -> GraphHealth {
        self.begin_stop();
        let deadline = Instant::now() + within;
        while self.handle.as_ref().is_some_and(|h| !h.is_finished()) {
            if Instant::now() >= deadline {
                tracing::warn!("slam: still busy {within:?} after the stop; not waited for");
                return self.health();
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        self.join();
        self.health()
    }

    fn join(&mut self) {
        if let Some(h) = self.handle.take()
            && h.join().is_err()
        {
            tracing::error!("slam: its thread panicked; the graph stopped there");
        }
    }
}

fn run(
    swaths: Receiver<Arc<Swath>>,
    status: Arc<Mutex<GraphHealth>>,
    stop: Arc<AtomicBool>,
    nice: i32,
    max_bytes: usize,
) {
    crate::worker::lower_priority("slam", nice);
    // Nice alone does not keep a split over every core off the ping path's.
    seafuse_core::registration::par::spare_cores(1);
    let mut slam = SlamSurvey::new(SlamParams::default());
    let mut full = false;
    while let Ok(swath) = swaths.recv() {
        if stop.load(Ordering::Relaxed) || full {
            // Emptied, not worked through: the senders may be waiting (replay).
            continue;
        }
        let (started, before) = (Instant::now(), slam.counts());
        slam.push(&swath);
        full = slam.bytes() > max_bytes;
        if full {
            tracing::warn!(
                "slam: the graph holds {} bytes, past [slam] max_mib; no more swaths taken",
                slam.bytes()
            );
        }
        // A submap left out (the clock went back) changes the counts too.
        if slam.counts() != before || full {
            publish(&status, &slam, started, full);
        }
    }
    if !stop.load(Ordering::Relaxed) && !full {
        let (started, before) = (Instant::now(), slam.counts());
        slam.finish();
        if slam.counts() != before {
            publish(&status, &slam, started, full);
        }
    }
}

fn publish(status: &Mutex<GraphHealth>, slam: &SlamSurvey, started: Instant, full: bool) {
    let ms = started.elapsed().as_secs_f64() * 1e3;
    let health =
        GraphHealth { full, running: true, ..GraphHealth::new(&slam.counts(), slam.bytes(), ms) };
    *status.lock().unwrap_or_else(PoisonError::into_inner) = health;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A swath across a line running north at `north` metres up it, over
    /// a seabed with texture in both directions.
    fn swath(t: f64, north: f64) -> Arc<Swath> {
        Arc::new(Swath::across_track(t, north, |east| {
            40.0 + 0.05 * (east * 3.0).sin() + 0.05 * (north * 2.0).cos()
        }))
    }

    /// Up a 45 m line and back down over it at 1.5 m/s and 20 Hz.
    fn there_and_back() -> Vec<Arc<Swath>> {
        (0..1200)
            .map(|i| {
                let t = f64::from(i) * 0.05;
                let north = if i < 600 { t * 1.5 } else { (60.0 - t) * 1.5 };
                swath(t, north)
            })
            .collect()
    }

    fn config() -> SlamConfig {
        SlamConfig { enabled: true, ..Default::default() }
    }

    #[test]
    fn off_unless_enabled() {
        assert!(SlamWorker::spawn(&SlamConfig::default(), true).is_none());
    }

    /// A replay's worker sees every swath: the graph it reports is the one
    /// the same swaths give `SlamSurvey` on this thread.
    #[test]
    fn a_replay_reports_the_graph_the_swaths_give() {
        let swaths = there_and_back();
        let worker = SlamWorker::spawn(&config(), true).unwrap();
        for s in &swaths {
            worker.offer(s);
        }
        let health = worker.finish();

        let expected = direct(&swaths);
        assert!(expected.submaps >= 8, "{expected:?}");
        assert!(expected.closures_accepted + expected.closures_rejected > 0, "{expected:?}");
        assert_eq!(GraphHealth { last_update_ms: 0.0, ..health.clone() }, expected);
        assert!(health.last_update_ms > 0.0);
        assert_eq!(health.dropped_swaths, 0);
    }

    /// What `SlamSurvey` gives for `swaths` on this thread.
    fn direct(swaths: &[Arc<Swath>]) -> GraphHealth {
        let mut slam = SlamSurvey::new(SlamParams::default());
        for s in swaths {
            slam.push(s);
        }
        slam.finish();
        GraphHealth::new(&slam.counts(), slam.bytes(), 0.0)
    }

    /// Submaps left out because the clock went back change no graph, yet
    /// health must count them: a clock an hour behind is what they say.
    #[test]
    fn submaps_left_out_are_shown() {
        let swaths: Vec<_> = (0..1200)
            .map(|i| {
                let t = f64::from(i) * 0.05 - if i < 600 { 0.0 } else { 3600.0 };
                swath(t, f64::from(i) * 0.075)
            })
            .collect();
        let worker = SlamWorker::spawn(&config(), true).unwrap();
        for s in &swaths {
            worker.offer(s);
        }
        let health = worker.finish();
        let expected = direct(&swaths);
        assert!(expected.submaps_out_of_order > 0, "{expected:?}");
        assert_eq!(health.submaps_out_of_order, expected.submaps_out_of_order);
    }

    /// Past `max_mib` the thread takes no more swaths and says so.
    #[test]
    fn a_full_graph_takes_no_more_swaths() {
        let worker = SlamWorker::spawn(&SlamConfig { max_mib: 0, ..config() }, true).unwrap();
        for s in &there_and_back() {
            worker.offer(s);
        }
        let health = worker.finish();
        assert!(health.full, "{health:?}");
        assert_eq!(health.submaps, 1, "{health:?}");
        assert!(direct(&there_and_back()).submaps > 1);
    }

    /// At a stop the queue is skipped: a worker offered a whole survey and
    /// abandoned at once builds almost none of it.
    #[test]
    fn abandon_skips_the_queue() {
        let swaths = there_and_back();
        let worker =
            SlamWorker::spawn(&SlamConfig { queue_swaths: 2000, ..config() }, true).unwrap();
        for s in &swaths {
            worker.offer(s);
        }
        let health = worker.abandon(Duration::from_secs(30));
        assert!(!health.running);
        assert!(health.submaps < direct(&swaths).submaps, "{health:?}");
    }
}
