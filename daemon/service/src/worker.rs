//! The tracker on its own thread, beside the ping path.
//!
//! The core task offers every filtered swath through a bounded queue. Live,
//! a full queue drops the swath for the tracker (counted; the swath itself
//! is logged as always), so registration can never stall the pings. In a
//! replay the core task waits instead, so the tracker sees every swath and
//! its outputs depend on the data alone; this is the one place live and
//! replay differ, and only the registration outputs are affected.
//!
//! Fused swaths wait in [`seafuse_core::onboard::FixedLag`] (`fused_lag_s` of data
//! time, `fused_return_wait_s` after a gap) for the updates after their
//! ping; updates are sent at once.
//!
//! The worker prepares the model itself (seconds for a dense model) once
//! [`crate::model`] has read it, so the service starts at once; swaths
//! offered meanwhile queue (replay) or are dropped once the queue is full (live).
//!
//! At a stop the queue is abandoned, not worked through ([`Worker::abandon`]):
//! a full queue of global searches could outlast `TimeoutStopSec`, and
//! systemd would kill the service before its log is finished.

use crate::model::ModelResult;
use crate::swath_queue::SwathQueue;
use seafuse_config::RegistrationConfig;
use seafuse_core::fusion::FusionModel;
use seafuse_core::health::RegistrationState;
use seafuse_core::onboard::lag::{FixedLag, Released};
use seafuse_core::onboard::tracker::Tracker;
use seafuse_core::onboard::update::{TrackState, TrackerCounts, Update};
use seafuse_core::onboard::{FusedSwath, fuse, fusion_params};
use seafuse_core::registration::{Params, PreparedModel};
use seafuse_core::sounding::Swath;
use seafuse_core::transform::Mat4;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Results the core task logs.
#[derive(Debug, Clone)]
pub enum WorkerOutput {
    Update(Update),
    Fused(FusedSwath),
}

/// What the health socket shows.
#[derive(Debug, Clone, Default)]
pub struct WorkerStatus {
    /// `starting`, `searching`, `tracking`, `lost`, or `failed`.
    pub state: RegistrationState,
    pub counts: TrackerCounts,
    pub last: Option<Update>,
    /// Last accepted correction and its time.
    pub correction: Option<(i64, Mat4)>,
    /// Data time of the newest swath the tracker has seen.
    pub newest_swath_ns: Option<i64>,
    pub map_soundings: usize,
    pub map_voxels: usize,
    pub map_bytes: usize,
    pub error: Option<String>,
}

pub struct Worker {
    swaths: SwathQueue,
    rx: Receiver<WorkerOutput>,
    status: Arc<Mutex<WorkerStatus>>,
    /// Set at a stop: the tracker skips what is still queued.
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl Worker {
    /// Starts the worker when a model is configured and the tracker
    /// enabled; the model's points arrive on `model`. `wait_when_full`: a
    /// replay (never drop).
    pub fn spawn(
        config: &RegistrationConfig,
        model: Receiver<ModelResult>,
        wait_when_full: bool,
    ) -> Option<Worker> {
        config.model.as_ref()?;
        if !config.onboard.enabled {
            return None;
        }
        let (queue, swaths) = SwathQueue::new(config.onboard.queue_swaths, wait_when_full);
        // Results are drained by the core task after every message; the
        // bound only matters if the core task stalls, and then the worker waits.
        let (out, rx) = sync_channel::<WorkerOutput>(4096);
        let status = Arc::new(Mutex::new(WorkerStatus {
            state: RegistrationState::Starting,
            ..Default::default()
        }));
        let shared = status.clone();
        let config = config.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let stopped = stop.clone();
        let handle = std::thread::Builder::new()
            .name("registration".into())
            .spawn(move || run(model, config, swaths, out, shared, stopped))
            .ok()?;
        Some(Worker { swaths: queue, rx, status, stop, handle: Some(handle) })
    }

    /// Hands a swath to the tracker (see [`SwathQueue::offer`]).
    pub fn offer(&self, swath: &Arc<Swath>) {
        self.swaths.offer(swath);
    }

    /// Results ready now.
    pub fn drain(&self, mut f: impl FnMut(WorkerOutput)) {
        while let Ok(o) = self.rx.try_recv() {
            f(o);
        }
    }

    /// Swaths the tracker never saw because its queue was full.
    pub fn dropped(&self) -> u64 {
        self.swaths.dropped()
    }

    pub fn status(&self) -> WorkerStatus {
        self.status.lock().map(|s| s.clone()).unwrap_or_default()
    }

    /// Closes the queue, lets the tracker finish what is queued, and hands
    /// over every remaining result.
    pub fn finish(mut self, mut f: impl FnMut(WorkerOutput)) {
        self.swaths.close();
        // Drain while the worker finishes so it never waits on a full result queue.
        while let Ok(o) = self.rx.recv() {
            f(o);
        }
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }

    /// At a stop: the tracker skips what is queued, and what it hands over
    /// within `within` is passed to `f`. A tracker still busy then (a
    /// global search, a model still being read) is left to end with the
    /// process, so the log can be finished in time. Returns whether the
    /// tracker ended within the time.
    pub fn abandon(mut self, within: Duration, mut f: impl FnMut(WorkerOutput)) -> bool {
        self.stop.store(true, Ordering::Relaxed);
        self.swaths.close();
        let deadline = Instant::now() + within;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.rx.recv_timeout(left) {
                Ok(o) => f(o),
                Err(RecvTimeoutError::Disconnected) => break,
                Err(RecvTimeoutError::Timeout) => {
                    tracing::warn!(
                        "registration: still busy {within:?} after the stop; not waited for"
                    );
                    return false;
                }
            }
        }
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
        true
    }
}

fn run(
    model: Receiver<ModelResult>,
    config: RegistrationConfig,
    swaths: Receiver<Arc<Swath>>,
    out: SyncSender<WorkerOutput>,
    status: Arc<Mutex<WorkerStatus>>,
    stop: Arc<AtomicBool>,
) {
    lower_priority("registration", config.onboard.worker_nice);
    // The ping path keeps a core whatever the worker starts.
    seafuse_core::registration::par::spare_cores(1);
    let fail = |why: String| {
        tracing::error!("registration: {why}");
        if let Ok(mut s) = status.lock() {
            s.state = RegistrationState::Failed;
            s.error = Some(why);
        }
        // Keep taking swaths so the core task never waits on a dead worker.
        while swaths.recv().is_ok() {}
    };
    let path = config.model.as_deref().unwrap_or(std::path::Path::new("")).display().to_string();
    let cloud = match model.recv() {
        Ok(Ok(c)) => c,
        Ok(Err(why)) => return fail(why),
        Err(_) => return fail(format!("model {path}: not read")),
    };
    // Every `[registration]` setting, the coarse and global search's included:
    // a cold acquisition on board searches as `seafuse register` does.
    let params = Params::from_config(&config);
    let model = match PreparedModel::new(&cloud, &params) {
        Ok(m) => m,
        Err(e) => return fail(format!("model {path}: {e}")),
    };
    let fusion = match FusionModel::new(&cloud, fusion_params(&config)) {
        Ok(f) => f,
        Err(e) => return fail(format!("model {path}: {e}")),
    };
    drop(cloud);
    let mut tracker = Tracker::new(model, params, config.onboard.clone());
    publish(&status, &tracker, None);
    // UTM → model frame, inverted once per placement (it is set once, or
    // anchored by the first acquisition), not once per swath.
    let mut frame: Option<(Mat4, Mat4)> = None;
    // `/mbes/fused` waits here for the updates after each ping (data time).
    let mut lag =
        FixedLag::with_return_wait(config.onboard.fused_lag_s, config.onboard.fused_return_wait_s);
    let send = |ready: Vec<Released>, frame: &Option<(Mat4, Mat4)>| {
        for r in ready {
            if let (Some((_, to_model)), Some(c)) = (frame, r.correction) {
                let f = fuse((c.latest_utc_ns(), c.correction), &fusion, to_model, r.swath);
                out.send(WorkerOutput::Fused(f)).map_err(|_| ())?;
            }
        }
        Ok::<(), ()>(())
    };
    while let Ok(swath) = swaths.recv() {
        if stop.load(Ordering::Relaxed) {
            // Emptied, not worked through: the senders may be waiting (replay).
            continue;
        }
        let time = swath.time_utc_ns;
        if let Some(u) = tracker.push(&swath) {
            lag.push_update(&u);
            if out.send(WorkerOutput::Update(u)).is_err() {
                return;
            }
        }
        let placement = tracker.placement();
        if placement != frame.map(|f| f.0) {
            // A placement is a validated rigid (or scaled) transform or the
            // tracker's own anchor, so it is never singular.
            frame = placement.map(|p| {
                (
                    p,
                    seafuse_core::transform::inverse(&p)
                        .unwrap_or(seafuse_core::transform::IDENTITY),
                )
            });
        }
        lag.push_swath(swath);
        if send(lag.ready(), &frame).is_err() {
            return;
        }
        publish(&status, &tracker, Some(time));
    }
    let _ = send(lag.finish(), &frame);
}

/// Runs this thread at niceness `nice`, so the tracker and fusion take only
/// the CPU the ping path (the core task, the log writer) leaves: on a
/// two-core vehicle computer a registration update must not delay pings.
pub(crate) fn lower_priority(thread: &str, nice: i32) {
    // SAFETY: gettid and setpriority take plain integers and touch no
    // memory of ours; on Linux PRIO_PROCESS with a thread id affects only
    // that thread. Failure (not permitted) leaves the priority as it was.
    let r = unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, nice)
    };
    if r != 0 {
        tracing::warn!("{thread}: cannot lower the worker's priority to nice {nice}");
    }
}

fn publish(status: &Mutex<WorkerStatus>, tracker: &Tracker, newest: Option<i64>) {
    if let Ok(mut s) = status.lock() {
        s.state = registration_state(tracker.state());
        s.counts = tracker.counts();
        if s.last.as_ref().map(|u| u.time_utc_ns) != tracker.last_update().map(|u| u.time_utc_ns) {
            s.last = tracker.last_update().cloned();
        }
        s.correction = tracker.correction();
        if newest.is_some() {
            s.newest_swath_ns = newest;
        }
        s.map_soundings = tracker.map().len();
        s.map_voxels = tracker.map().voxels();
        s.map_bytes = tracker.map().heap_bytes();
    }
}

/// The tracker's state as the health socket says it.
fn registration_state(s: TrackState) -> RegistrationState {
    match s {
        TrackState::Searching => RegistrationState::Searching,
        TrackState::Tracking => RegistrationState::Tracking,
        TrackState::Lost => RegistrationState::Lost,
    }
}

/// The health socket's `registration` answer.
pub fn health(worker: Option<&Worker>) -> seafuse_core::health::RegistrationHealth {
    let Some(w) = worker else {
        return seafuse_core::health::RegistrationHealth {
            state: RegistrationState::Disabled,
            ..Default::default()
        };
    };
    let s = w.status();
    let last = s.last.as_ref();
    seafuse_core::health::RegistrationHealth {
        state: s.state,
        accepted_updates: s.counts.accepted,
        rejected_updates: s.counts.rejected(),
        last_correction: s.correction.map(|(_, m)| {
            // At the model centre when known: translation there and yaw.
            let c = last.map_or([0.0; 3], |u| u.centre_utm);
            let d = seafuse_core::transform::apply(&m, c);
            [d[0] - c[0], d[1] - c[1], c[2] - d[2], m[1][0].atan2(m[0][0]).to_degrees()]
        }),
        fitness: last.map(|u| u.fitness),
        inlier_rmse: last.map(|u| u.inlier_rmse),
        correspondences: last.map(|u| u.correspondences as u64),
        degenerate: last.map(|u| u.degenerate.clone()).unwrap_or_default(),
        last_transform: s.correction.map(|(_, m)| seafuse_core::transform::to_flat(&m)),
        last_correction_age_s: match (s.correction, s.newest_swath_ns) {
            (Some((t, _)), Some(n)) => Some((n - t) as f64 * 1e-9),
            _ => None,
        },
        last_reason: s.error.clone().or_else(|| last.and_then(|u| u.reason.clone())),
        dropped_swaths: w.dropped(),
        map_soundings: s.map_soundings as u64,
        graph: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> RegistrationConfig {
        let mut config =
            RegistrationConfig { model: Some("model.xyz".into()), ..Default::default() };
        config.onboard.enabled = true;
        config.onboard.queue_swaths = 2;
        config
    }

    fn swath() -> Arc<Swath> {
        Arc::new(Swath {
            ping: 0,
            time_utc_ns: 0,
            pose: Default::default(),
            utm_zone: 32,
            soundings: Vec::new(),
        })
    }

    /// A worker that falls behind (here: its model not read yet) loses
    /// swaths, counted, and never holds up the core task that offers them.
    #[test]
    fn a_worker_that_falls_behind_drops_swaths_and_never_blocks_the_offer() {
        let (model_tx, model) = sync_channel(1);
        let worker = Worker::spawn(&config(), model, false).unwrap();
        let swath = swath();
        for _ in 0..50 {
            worker.offer(&swath);
        }
        assert_eq!(worker.dropped(), 48);
        // An unreadable model: the worker fails, drains what it held and ends.
        model_tx.send(Err("model model.xyz: empty".into())).unwrap();
        let mut outputs = 0;
        worker.finish(|_| outputs += 1);
        assert_eq!(outputs, 0);
    }

    /// At a stop the worker is not waited for past its time, even when it
    /// is stuck (here: on a model that never arrives) with a full queue.
    #[test]
    fn abandon_gives_up_on_a_stuck_worker_and_returns() {
        let (_model_tx, model) = sync_channel(1);
        let worker = Worker::spawn(&config(), model, false).unwrap();
        for _ in 0..10 {
            worker.offer(&swath());
        }
        assert!(!worker.abandon(Duration::from_millis(100), |_| {}));

        // A worker that can end does so within the time, its queue skipped.
        let (model_tx, model) = sync_channel(1);
        let worker = Worker::spawn(&config(), model, true).unwrap();
        worker.offer(&swath());
        drop(model_tx);
        assert!(worker.abandon(Duration::from_secs(60), |_| {}));
    }
}
