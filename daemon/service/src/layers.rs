//! Coverage and change as `foxglove.Grid` topics: counted on the core
//! task, drawn on the log thread.
//!
//! The core task counts every swath into coverage and every fused swath
//! into change where they arrive ([`seafuse_core::layer::Layers`], a cell
//! update per sounding), and takes a snapshot when a grid is due on data
//! time (a copy of the counts, or the judged change cells: bounded by
//! `MAX_LAYER_CELLS`, once per 10 s of data). Only the snapshot goes to
//! the log thread, in an entry that waits for room rather than being
//! dropped: the grids' state never rides on an entry a full queue may
//! drop, so a live log draws the grids its replay does once the model's
//! footprint is in (a grid due before a live run has read the model is
//! not drawn; a replay reads it first). Making the message's cells and
//! encoding them is left to the log thread, behind the raw data.

use crate::sink::Entry;
use seafuse_core::layer::{CellLayer, ChangeSnapshot, CoverageSnapshot};
use seafuse_core::transform::Mat4;
use seafuse_log::{GridRecord, LogError, LogWriter};

/// Where and when a grid is drawn: the data time and zone of the swath
/// that made it due, and the model's placement.
#[derive(Debug, Clone, Copy)]
pub(crate) struct At {
    pub(crate) time_utc_ns: i64,
    pub(crate) utm_zone: i8,
    pub(crate) model_to_utm: Option<Mat4>,
}

/// The entry that draws a coverage snapshot on `/coverage/grid`.
pub(crate) fn coverage_entry(s: CoverageSnapshot, at: At) -> Entry {
    Entry::With {
        bytes: s.bytes(),
        write: Box::new(move |w| {
            let (layer, summary) = s.layer();
            write_grid(w, seafuse_log::COVERAGE_GRID_TOPIC, &layer, summary, at)
        }),
    }
}

/// The entry that draws a change snapshot on `/change/grid`.
pub(crate) fn change_entry(s: ChangeSnapshot, at: At) -> Entry {
    Entry::With {
        bytes: s.bytes(),
        write: Box::new(move |w| {
            let Some((layer, summary)) = s.layer() else { return Ok(()) };
            write_grid(w, seafuse_log::CHANGE_GRID_TOPIC, &layer, summary, at)
        }),
    }
}

fn write_grid(
    w: &mut LogWriter,
    topic: &str,
    layer: &CellLayer,
    summary: serde_json::Value,
    at: At,
) -> Result<(), LogError> {
    let p = layer.placement(at.model_to_utm.as_ref());
    w.write_grid(
        topic,
        &GridRecord {
            time_utc_ns: at.time_utc_ns,
            utm_zone: at.utm_zone,
            origin_utm: p.origin_utm,
            yaw_rad: p.yaw_rad,
            cell_m: layer.cell_m * p.scale,
            columns: layer.columns,
            rows: layer.rows,
            fields: layer.fields,
            values: &layer.values,
            summary,
        },
    )
}
