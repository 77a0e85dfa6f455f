//! Coverage and change as `foxglove.Grid` topics, kept on the log thread.
//!
//! The core task does nothing for them: each fused swath's log entry also
//! counts the swath into the grids ([`seafuse_core::layer::Layers`], a
//! cell update per sounding), and every `LAYERS_PERIOD_NS` of fused data
//! time the same entry copies the grids out and writes them. That
//! whole-grid work (a bounded number of cells, see `MAX_LAYER_CELLS`) so
//! runs behind the log queue, where raw data already waits, and never in
//! front of a ping. The grids follow the fused swaths in log order, so a
//! replay writes them bit for bit.

use seafuse_core::layer::Layers;
use seafuse_core::onboard::FusedSwath;
use seafuse_log::{GridRecord, LogError, LogWriter};
use std::sync::{Arc, Mutex, MutexGuard};

/// Shared by the log entries that carry it to the log thread; only that
/// thread locks it, one entry after another, so the lock never waits.
pub(crate) type SharedLayers = Arc<Mutex<Layers>>;

pub(crate) fn lock(layers: &Mutex<Layers>) -> MutexGuard<'_, Layers> {
    match layers.lock() {
        Ok(g) => g,
        Err(poisoned) => poisoned.into_inner(),
    }
}

/// A fused swath on `/mbes/fused`, counted into the grids, and the grids
/// after it when they are due.
pub(crate) fn write_fused(
    w: &mut LogWriter,
    f: &FusedSwath,
    layers: Option<&SharedLayers>,
) -> Result<(), LogError> {
    // Counted first: a write that fails (a full disk) loses the message,
    // not the swath's place in the grids.
    let due = layers.map(|l| {
        let mut l = lock(l);
        l.add_fused(f);
        l.due(f.swath.time_utc_ns)
    });
    w.write_fused(f)?;
    let (Some(true), Some(layers)) = (due, layers) else { return Ok(()) };
    let l = lock(layers);
    let m = l.model_to_utm().copied();
    for (topic, layer) in [
        (seafuse_log::COVERAGE_GRID_TOPIC, l.coverage()),
        (seafuse_log::CHANGE_GRID_TOPIC, l.change()),
    ] {
        let Some((layer, summary)) = layer else { continue };
        let p = layer.placement(m.as_ref());
        w.write_grid(
            topic,
            &GridRecord {
                time_utc_ns: f.swath.time_utc_ns,
                utm_zone: f.swath.utm_zone,
                origin_utm: p.origin_utm,
                yaw_rad: p.yaw_rad,
                cell_m: layer.cell_m * p.scale,
                columns: layer.columns,
                rows: layer.rows,
                fields: layer.fields,
                values: &layer.values,
                summary,
            },
        )?;
    }
    Ok(())
}
