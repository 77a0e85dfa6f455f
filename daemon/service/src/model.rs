//! The photogrammetry model, read once on a thread of its own.
//!
//! Coverage (in the core task) and the registration worker both need the
//! model. It is read once, after the log and the core task are up, so the
//! first pings are logged and processed at once instead of waiting for a
//! dense model to parse; each user is handed what it needs when it is ready
//! (coverage its footprint, the worker the shared points).

use seafuse_config::Config;
use seafuse_core::cloud::{PointCloud, read_cloud};
use std::path::Path;
use std::sync::Arc;
use std::sync::mpsc::SyncSender;
use tokio::sync::oneshot;

/// The model for the registration worker, or why there is none.
pub type ModelResult = Result<Arc<PointCloud>, String>;

/// Where the model goes once read.
#[derive(Default)]
pub(crate) struct Deliveries {
    /// The coverage footprint, for the core task.
    /// With the model as the log shows it (`seafuse_log::ModelRecord`).
    pub(crate) coverage: Option<oneshot::Sender<crate::core::ModelReady>>,
    /// The points, for the registration worker.
    pub(crate) worker: Option<SyncSender<ModelResult>>,
}

/// Reads `registration.model` on the `seafuse-model` thread and delivers
/// it. Nothing to do (no model, or no one waiting) starts no thread.
pub(crate) fn load(config: &Config, to: Deliveries) {
    let Some(path) = config.registration.model.clone() else { return };
    if to.coverage.is_none() && to.worker.is_none() {
        return;
    }
    let config = config.clone();
    let shown = path.display().to_string();
    let spawned = std::thread::Builder::new()
        .name("seafuse-model".into())
        .spawn(move || deliver(&path, &config, to));
    if let Err(e) = spawned {
        // The senders went with the closure: both users see a closed channel
        // and report the model as unavailable.
        tracing::error!("model {shown}: cannot start the reading thread: {e}");
    }
}

fn deliver(path: &Path, config: &Config, to: Deliveries) {
    let cloud =
        read_cloud(path).map(Arc::new).map_err(|e| format!("model {}: {e}", path.display()));
    // Coverage first: its footprint takes milliseconds, the worker's
    // preparation seconds.
    if let Some(tx) = to.coverage {
        let footprint = match &cloud {
            Ok(c) => seafuse_core::onsite::coverage_tracker(config, c),
            Err(e) => Err(format!("model unreadable: {e}")),
        };
        // Copied to f32 here, off the ping path.
        let placement = config.registration.placement.map(|p| p.model_to_world());
        let logged = cloud.as_ref().ok().map(|c| {
            seafuse_log::ModelRecord::new(&c.positions, c.colours.as_deref(), placement.as_ref())
        });
        // The grid the log draws coverage on, coarsened here too.
        let layer = footprint.as_ref().ok().map(|t| {
            let f = seafuse_core::layer::LayerFootprint::new(&t.grid().footprint);
            (f, config.coverage.min_soundings)
        });
        let _ = tx.send((footprint, logged, layer));
    }
    if let Some(tx) = to.worker {
        let _ = tx.send(cloud);
    }
}
