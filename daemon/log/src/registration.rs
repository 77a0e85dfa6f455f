//! On-board registration in the log: `/registration/correction` (one JSON
//! message per update, schema `seafuse.RegistrationUpdate`) and
//! `/mbes/fused` (corrected soundings as a `foxglove.PointCloud`).
//!
//! # `/mbes/fused` point layout (stride 64, little-endian)
//! | field | offset | type |
//! |---|---|---|
//! | x, y, z (corrected easting, northing, z up) | 0, 8, 16 | f64 |
//! | raw_x, raw_y, raw_z (as georeferenced) | 24, 32, 40 | f64 |
//! | model_distance (signed, m; NaN unmatched) | 48 | f32 |
//! | ping | 52 | u32 |
//! | beam | 56 | u16 |
//! | flags | 58 | u16 |
//! | red, green, blue (0 unmatched) | 60, 61, 62 | u8 |
//!
//! Coordinates are absolute in the `utm_<zone><N|S>` frame (identity pose),
//! so a reader needs nothing but the message.

use super::encode::{
    FLOAT32, FLOAT64, JsonSchema, OBJECT_SCHEMA, POINT_CLOUD, PackedField, Time, UINT8, UINT16,
    UINT32, base64_encode, utm_frame,
};
use super::writer::{LogError, LogWriter};
use seafuse_core::onboard::FusedSwath;
use seafuse_core::onboard::Update;
use serde::Serialize;

pub const REGISTRATION_TOPIC: &str = "/registration/correction";
/// Host compute time of each update: diagnostics, the one registration
/// output that differs between two replays of the same log.
pub const REGISTRATION_TIMING_TOPIC: &str = "/registration/timing";
pub const FUSED_TOPIC: &str = "/mbes/fused";
pub const FUSED_STRIDE: usize = 64;

/// Readers of the on-board registration expect this schema name.
const REGISTRATION_SCHEMA: JsonSchema =
    JsonSchema { name: "seafuse.RegistrationUpdate", text: OBJECT_SCHEMA };

const FUSED_FIELDS: [PackedField<'static>; 13] = [
    PackedField { name: "x", offset: 0, kind: FLOAT64 },
    PackedField { name: "y", offset: 8, kind: FLOAT64 },
    PackedField { name: "z", offset: 16, kind: FLOAT64 },
    PackedField { name: "raw_x", offset: 24, kind: FLOAT64 },
    PackedField { name: "raw_y", offset: 32, kind: FLOAT64 },
    PackedField { name: "raw_z", offset: 40, kind: FLOAT64 },
    PackedField { name: "model_distance", offset: 48, kind: FLOAT32 },
    PackedField { name: "ping", offset: 52, kind: UINT32 },
    PackedField { name: "beam", offset: 56, kind: UINT16 },
    PackedField { name: "flags", offset: 58, kind: UINT16 },
    PackedField { name: "red", offset: 60, kind: UINT8 },
    PackedField { name: "green", offset: 61, kind: UINT8 },
    PackedField { name: "blue", offset: 62, kind: UINT8 },
];

#[derive(Serialize)]
struct Position {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize)]
struct Orientation {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize)]
struct PoseOut {
    position: Position,
    orientation: Orientation,
}

#[derive(Serialize)]
struct FusedHeader {
    ping: u32,
    time_utc_ns: i64,
    utm_zone: i8,
    correction_time_utc_ns: i64,
    correction: [f64; 16],
}

#[derive(Serialize)]
struct FusedOut<'a> {
    timestamp: Time,
    frame_id: &'a str,
    pose: PoseOut,
    point_stride: u32,
    fields: &'static [PackedField<'static>],
    data: &'a str,
    seafuse_fused: FusedHeader,
}

/// The packed points of a fused swath.
pub fn fused_points(f: &FusedSwath) -> Vec<u8> {
    let mut out = Vec::with_capacity(f.swath.soundings.len() * FUSED_STRIDE);
    for ((s, c), fu) in f.swath.soundings.iter().zip(&f.corrected).zip(&f.fused) {
        for v in [c[0], c[1], c[2], s.easting, s.northing, -s.depth] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&fu.map_or(f32::NAN, |f| f.distance).to_le_bytes());
        out.extend_from_slice(&s.ping.to_le_bytes());
        out.extend_from_slice(&s.beam.to_le_bytes());
        out.extend_from_slice(&s.flags.0.to_le_bytes());
        out.extend_from_slice(&fu.and_then(|f| f.colour).unwrap_or([0, 0, 0]));
        out.push(0);
    }
    out
}

impl LogWriter {
    /// One tracker update on `/registration/correction`, at its data time,
    /// with everything but its host compute time, which goes to
    /// `/registration/timing` (attempted updates only): the correction
    /// topic then depends on the data alone.
    pub fn write_registration_update(&mut self, u: &Update) -> Result<(), LogError> {
        let mut value = serde_json::to_value(u)
            .map_err(|source| LogError::Encode { topic: REGISTRATION_TOPIC.to_string(), source })?;
        if let Some(o) = value.as_object_mut() {
            o.remove("seconds");
        }
        self.write_json_as(REGISTRATION_TOPIC, REGISTRATION_SCHEMA, u.time_utc_ns, &value)?;
        if u.kind == "none" {
            return Ok(());
        }
        let timing = serde_json::json!({
            "time_utc_ns": u.time_utc_ns,
            "kind": u.kind,
            "seconds": u.seconds,
            "soundings_in_map": u.soundings_in_map,
            "accepted": u.accepted,
        });
        self.write_json(REGISTRATION_TIMING_TOPIC, u.time_utc_ns, &timing)
    }

    /// Corrected soundings of one swath on `/mbes/fused`, at ping time.
    pub fn write_fused(&mut self, f: &FusedSwath) -> Result<(), LogError> {
        let mut data = String::new();
        base64_encode(&fused_points(f), &mut data);
        let mut frame = String::new();
        utm_frame(f.swath.utm_zone, &mut frame);
        let msg = FusedOut {
            timestamp: Time::from_ns(f.swath.time_utc_ns),
            frame_id: &frame,
            pose: PoseOut {
                position: Position { x: 0.0, y: 0.0, z: 0.0 },
                orientation: Orientation { x: 0.0, y: 0.0, z: 0.0, w: 1.0 },
            },
            point_stride: FUSED_STRIDE as u32,
            fields: &FUSED_FIELDS,
            data: &data,
            seafuse_fused: FusedHeader {
                ping: f.swath.ping,
                time_utc_ns: f.swath.time_utc_ns,
                utm_zone: f.swath.utm_zone,
                correction_time_utc_ns: f.correction_time_utc_ns,
                correction: std::array::from_fn(|k| f.correction[k / 4][k % 4]),
            },
        };
        let value = serde_json::to_value(&msg)
            .map_err(|source| LogError::Encode { topic: FUSED_TOPIC.to_string(), source })?;
        self.write_json_as(FUSED_TOPIC, POINT_CLOUD, f.swath.time_utc_ns, &value)
    }
}
