//! Coverage and change on `/coverage/grid` and `/change/grid` as
//! `foxglove.Grid` (JSON, `f32` cells base64), drawn in the mission frame
//! so that Foxglove lays them under the soundings. The caller gives each
//! grid's corner on the UTM grid; the writer knows the mission origin.
//!
//! A grid written before the first pose (no mission frame yet), or in
//! another zone than the mission's, is placed in the `utm_<zone>` frame
//! instead: the pose is `f64` in JSON, and only the cells' extent is drawn
//! in 32-bit floats.

use crate::encode::{
    FLOAT32, JsonSchema, MISSION_FRAME, Quaternion, Time, Vector3, base64_encode, utm_frame,
};
use crate::writer::{LogError, LogWriter};
use serde::Serialize;

/// Sounding counts per footprint cell.
pub const COVERAGE_GRID_TOPIC: &str = "/coverage/grid";
/// Mean signed distance to the model and whether the cell changed, per judged cell.
pub const CHANGE_GRID_TOPIC: &str = "/change/grid";

pub(crate) const GRID: JsonSchema = JsonSchema { name: "foxglove.Grid", text: GRID_SCHEMA };

/// One grid to log: `values` holds `fields.len()` values per cell, cells
/// row-major from the corner at `origin_utm` (rows along the grid's +y).
#[derive(Debug, Clone)]
pub struct GridRecord<'a> {
    pub time_utc_ns: i64,
    pub utm_zone: i8,
    /// UTM easting, northing, height of cell (0, 0)'s outer corner.
    pub origin_utm: [f64; 3],
    /// Heading of the grid's +x axis, radians counter-clockwise from east.
    pub yaw_rad: f64,
    /// Cell edge on the grid, metres.
    pub cell_m: f64,
    pub columns: usize,
    pub rows: usize,
    pub fields: &'a [&'a str],
    pub values: &'a [f32],
    /// Figures to carry beside the cells (`seafuse_grid`), e.g. the
    /// summary a reader checks the cells against.
    pub summary: serde_json::Value,
}

#[derive(Serialize)]
struct Field<'a> {
    name: &'a str,
    offset: u32,
    #[serde(rename = "type")]
    kind: u32,
}

#[derive(Serialize)]
struct Pose {
    position: Vector3,
    orientation: Quaternion,
}

#[derive(Serialize)]
struct CellSize {
    x: f64,
    y: f64,
}

#[derive(Serialize)]
struct Grid<'a> {
    timestamp: Time,
    frame_id: &'a str,
    pose: Pose,
    column_count: u32,
    cell_size: CellSize,
    row_stride: u32,
    cell_stride: u32,
    fields: Vec<Field<'a>>,
    data: &'a str,
    seafuse_grid: &'a serde_json::Value,
}

impl LogWriter {
    /// A grid on `topic` as a `foxglove.Grid`, in the mission frame.
    pub fn write_grid(&mut self, topic: &str, g: &GridRecord<'_>) -> Result<(), LogError> {
        let bad = |what: &str| LogError::BadGrid { topic: topic.to_string(), what: what.into() };
        let stride = g.fields.len().checked_mul(4).ok_or_else(|| bad("fields"))?;
        let row = g.columns.checked_mul(stride).ok_or_else(|| bad("columns"))?;
        let cells = g.columns.checked_mul(g.rows).ok_or_else(|| bad("rows"))?;
        if g.fields.is_empty() || cells.checked_mul(g.fields.len()) != Some(g.values.len()) {
            return Err(bad("values do not fill columns x rows x fields"));
        }
        let (u32_of, f) = (|v: usize| u32::try_from(v).map_err(|_| bad("size")), g.fields);
        let mut bytes = Vec::with_capacity(g.values.len() * 4);
        for v in g.values {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        let mut data = String::new();
        base64_encode(&bytes, &mut data);
        let mut utm = String::new();
        let (frame, offset) = match self.mission_origin() {
            Some((zone, o)) if zone == g.utm_zone => (MISSION_FRAME, o),
            _ => {
                utm_frame(g.utm_zone, &mut utm);
                (utm.as_str(), [0.0; 2])
            }
        };
        let (s, c) = (g.yaw_rad * 0.5).sin_cos();
        let mut fields = Vec::with_capacity(f.len());
        for (k, name) in f.iter().enumerate() {
            fields.push(Field { name, offset: u32_of(k * 4)?, kind: u32::from(FLOAT32) });
        }
        let msg = Grid {
            timestamp: Time::from_ns(g.time_utc_ns),
            frame_id: frame,
            pose: Pose {
                position: Vector3 {
                    x: g.origin_utm[0] - offset[0],
                    y: g.origin_utm[1] - offset[1],
                    z: g.origin_utm[2],
                },
                orientation: Quaternion { x: 0.0, y: 0.0, z: s, w: c },
            },
            column_count: u32_of(g.columns)?,
            cell_size: CellSize { x: g.cell_m, y: g.cell_m },
            row_stride: u32_of(row)?,
            cell_stride: u32_of(stride)?,
            fields,
            data: &data,
            seafuse_grid: &g.summary,
        };
        // Straight into the message buffer: no JSON tree copy of the cells.
        self.write_json_as(topic, GRID, g.time_utc_ns, &msg)
    }
}

const GRID_SCHEMA: &str = r#"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"foxglove.Grid","description":"a 2D grid of f32 cells, row-major from the corner at pose; NaN cells have no value","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}},"required":["sec","nsec"]},"frame_id":{"type":"string"},"pose":{"type":"object","properties":{"position":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}},"required":["x","y","z"]},"orientation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}},"required":["x","y","z","w"]}},"required":["position","orientation"]},"column_count":{"type":"integer","minimum":1},"cell_size":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"}},"required":["x","y"]},"row_stride":{"type":"integer"},"cell_stride":{"type":"integer"},"fields":{"type":"array","items":{"type":"object","properties":{"name":{"type":"string"},"offset":{"type":"integer"},"type":{"type":"integer"}},"required":["name","offset","type"]}},"data":{"type":"string","contentEncoding":"base64"},"seafuse_grid":{"type":"object","description":"the figures the cells are summarised by (coverage: cell_m, min_soundings, footprint_cells, covered_cells; change: cells, changed_cells)"}},"required":["timestamp","frame_id","pose","column_count","cell_size","row_stride","cell_stride","fields","data"]}"#;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::LogReader;

    #[test]
    fn a_grid_is_placed_in_the_mission_frame_and_its_cells_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = LogWriter::create(
            &seafuse_config::LogConfig { dir: dir.path().into(), ..Default::default() },
            "t",
        )
        .unwrap();
        let pose = crate::PoseRecord {
            time_utc_ns: 1_000_000_000,
            utm_zone: 33,
            pose: seafuse_core::sounding::VehiclePose {
                easting: 500_000.4,
                northing: 4_000_000.6,
                ..Default::default()
            },
        };
        w.write_pose(&pose).unwrap();
        let values = [1.0, f32::NAN, 3.0, 4.0];
        let g = GridRecord {
            time_utc_ns: 2_000_000_000,
            utm_zone: 33,
            origin_utm: [500_010.0, 4_000_020.0, -30.0],
            yaw_rad: 0.0,
            cell_m: 0.25,
            columns: 2,
            rows: 2,
            fields: &["soundings"],
            values: &values,
            summary: serde_json::json!({"covered_cells": 2}),
        };
        w.write_grid(COVERAGE_GRID_TOPIC, &g).unwrap();
        assert!(w.write_grid(COVERAGE_GRID_TOPIC, &GridRecord { rows: 3, ..g.clone() }).is_err());
        w.finish().unwrap();
        let file = crate::log_files_in(dir.path()).unwrap().remove(0);
        let m = LogReader::open(&file)
            .unwrap()
            .with_topics([COVERAGE_GRID_TOPIC])
            .next()
            .unwrap()
            .unwrap();
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        assert_eq!(v["frame_id"], "mission");
        assert_eq!(v["pose"]["position"]["x"], 10.0);
        assert_eq!(v["pose"]["position"]["y"], 19.0);
        assert_eq!((v["column_count"].as_u64(), v["row_stride"].as_u64()), (Some(2), Some(8)));
        let mut bytes = Vec::new();
        crate::encode::base64_decode(v["data"].as_str().unwrap(), &mut bytes).unwrap();
        let back: Vec<f32> =
            bytes.chunks(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        assert_eq!((back[0], back[2], back[3]), (1.0, 3.0, 4.0));
        assert!(back[1].is_nan());
    }
}
