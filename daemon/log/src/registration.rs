//! On-board registration in the log: `/registration/correction` (one JSON
//! message per update, schema `seafuse.RegistrationUpdate`) and
//! `/mbes/fused` (corrected soundings as a `foxglove.PointCloud`).
//!
//! # `/mbes/fused` point layout (stride 40, little-endian)
//! | field | offset | type |
//! |---|---|---|
//! | x, y, z (corrected: east, north, up of the pose) | 0, 4, 8 | f32 |
//! | raw_x, raw_y, raw_z (as georeferenced, same origin) | 12, 16, 20 | f32 |
//! | model_distance (signed, m; NaN unmatched) | 24 | f32 |
//! | ping | 28 | u32 |
//! | beam | 32 | u16 |
//! | flags | 34 | u16 |
//! | red, green, blue (0 unmatched) | 36, 37, 38 | u8 |
//!
//! Points are metres from the message's pose (the vehicle's navigated
//! position at the ping, in the `utm_<zone><N|S>` frame, as `/mbes/swath`
//! has it), in f32: Foxglove draws in 32-bit floats, and absolute UTM
//! coordinates there are only good to 0.25 m. The exact corrected
//! soundings are `seafuse_fused.correction` applied to the ping's exact
//! soundings on `/mbes/swath`.

use super::encode::{
    DecodeError, FLOAT32, JsonSchema, POINT_CLOUD, PackedField, REGISTRATION_UPDATE, Time, UINT8,
    UINT16, UINT32, base64_encode, utm_frame,
};
use super::writer::{LogError, LogWriter};
use seafuse_core::onboard::{FusedSwath, Update, UpdateKind};
use seafuse_core::transform::Mat4;
use serde::Serialize;

pub const REGISTRATION_TOPIC: &str = crate::totals::CORRECTION_TOPIC;
/// Host compute time of each update: diagnostics, the one registration
/// output that differs between two replays of the same log.
pub const REGISTRATION_TIMING_TOPIC: &str = "/registration/timing";
pub const FUSED_TOPIC: &str = "/mbes/fused";
pub const FUSED_STRIDE: usize = 40;

/// Readers of the on-board registration expect this schema name.
const REGISTRATION_SCHEMA: JsonSchema = REGISTRATION_UPDATE;

const FUSED_FIELDS: [PackedField<'static>; 13] = [
    PackedField { name: "x", offset: 0, kind: FLOAT32 },
    PackedField { name: "y", offset: 4, kind: FLOAT32 },
    PackedField { name: "z", offset: 8, kind: FLOAT32 },
    PackedField { name: "raw_x", offset: 12, kind: FLOAT32 },
    PackedField { name: "raw_y", offset: 16, kind: FLOAT32 },
    PackedField { name: "raw_z", offset: 20, kind: FLOAT32 },
    PackedField { name: "model_distance", offset: 24, kind: FLOAT32 },
    PackedField { name: "ping", offset: 28, kind: UINT32 },
    PackedField { name: "beam", offset: 32, kind: UINT16 },
    PackedField { name: "flags", offset: 34, kind: UINT16 },
    PackedField { name: "red", offset: 36, kind: UINT8 },
    PackedField { name: "green", offset: 37, kind: UINT8 },
    PackedField { name: "blue", offset: 38, kind: UINT8 },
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
    #[serde(serialize_with = "seafuse_core::transform::flat::serialize")]
    correction: Mat4,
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

/// Reads a `/registration/correction` message back into its update (with
/// `seconds` 0: the message leaves it out).
pub fn decode_correction(data: &[u8]) -> Result<Update, DecodeError> {
    let value: serde_json::Value = serde_json::from_slice(data)?;
    Ok(Update::from_json(&value)?)
}

/// The position the points of a fused swath are relative to: the
/// vehicle's at the ping (easting, northing, up), zero where not finite.
pub fn fused_origin(f: &FusedSwath) -> [f64; 3] {
    let p = &f.swath.pose;
    let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
    [finite(p.easting), finite(p.northing), finite(-p.depth)]
}

/// The packed points of a fused swath.
pub fn fused_points(f: &FusedSwath) -> Vec<u8> {
    let o = fused_origin(f);
    let mut out = Vec::with_capacity(f.swath.soundings.len() * FUSED_STRIDE);
    for ((s, c), fu) in f.swath.soundings.iter().zip(&f.corrected).zip(&f.fused) {
        let local = [c[0] - o[0], c[1] - o[1], c[2] - o[2]];
        let raw = [s.easting - o[0], s.northing - o[1], -s.depth - o[2]];
        for v in local.into_iter().chain(raw) {
            out.extend_from_slice(&(v as f32).to_le_bytes());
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
    /// with everything but its host compute time (the message leaves
    /// `seconds` out), which goes to `/registration/timing` (attempted
    /// updates only): the correction topic then depends on the data alone.
    pub fn write_registration_update(&mut self, u: &Update) -> Result<(), LogError> {
        let value = serde_json::to_value(u)
            .map_err(|source| LogError::Encode { topic: REGISTRATION_TOPIC.to_string(), source })?;
        self.write_json_as(REGISTRATION_TOPIC, REGISTRATION_SCHEMA, u.time_utc_ns, &value)?;
        if u.kind == UpdateKind::None {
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
        let [x, y, z] = fused_origin(f);
        let msg = FusedOut {
            timestamp: Time::from_ns(f.swath.time_utc_ns),
            frame_id: &frame,
            pose: PoseOut {
                position: Position { x, y, z },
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
                correction: f.correction,
            },
        };
        let value = serde_json::to_value(&msg)
            .map_err(|source| LogError::Encode { topic: FUSED_TOPIC.to_string(), source })?;
        self.write_json_as(FUSED_TOPIC, POINT_CLOUD, f.swath.time_utc_ns, &value)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{LogReader, REGISTRATION_TIMING_TOPIC as TIMING};
    use seafuse_core::onboard::TrackState;

    /// An accepted refinement, a rejected acquisition (a NaN jump, as a
    /// failed gate can leave) and a not-attempted one.
    fn sample() -> Vec<Update> {
        let s = 1_700_000_000_000_000_000i64;
        let accepted = Update {
            time_utc_ns: s + 123_456_789,
            state: TrackState::Tracking,
            accepted: true,
            reason: None,
            transform: [
                [0.9999, -0.0123, 0.0, 1.25],
                [0.0123, 0.9999, 0.0, -0.5],
                [0.0, 0.0, 1.0, 0.0625],
                [0.0, 0.0, 0.0, 1.0],
            ],
            covariance: (0..36)
                .map(|k| if k % 7 == 0 { 1e-4 * (k + 1) as f64 } else { 0.0 })
                .collect(),
            fitness: 0.8125,
            inlier_rmse: 0.031_25,
            correspondences: 4321,
            degenerate: vec!["yaw".into()],
            soundings_in_map: 54_321,
            overlap: 12_345,
            seconds: 0.042,
            kind: UpdateKind::Refine,
            jump_sigma: Some(1.5),
            centre_utm: [450_000.5, 3_960_000.25, -57.125],
            drift_mps: [0.01, -0.02, 0.0],
            max_extrapolation_s: 10.0,
        };
        let rejected = Update {
            time_utc_ns: s + 500_000_000,
            state: TrackState::Lost,
            accepted: false,
            reason: Some("jump: NaN sigma from the last accepted correction (gate 5)".into()),
            jump_sigma: Some(f64::NAN),
            covariance: vec![f64::NAN; 36],
            kind: UpdateKind::Acquire,
            degenerate: Vec::new(),
            seconds: 1.5,
            ..accepted.clone()
        };
        let none = Update {
            time_utc_ns: s + 1_000_000_000,
            covariance: vec![0.0; 36],
            state: TrackState::Searching,
            reason: Some("not attempted: 12 map soundings over the model (need 2000)".into()),
            kind: UpdateKind::None,
            jump_sigma: None,
            seconds: 0.0,
            ..rejected.clone()
        };
        vec![accepted, rejected, none]
    }

    /// Today's bytes of `/registration/correction` and `/registration/timing`,
    /// pinned: logs already written must read back, and new ones must not change.
    #[test]
    fn correction_messages_keep_their_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let config = seafuse_config::LogConfig {
            dir: dir.path().to_path_buf(),
            min_free_mib: 0,
            ..Default::default()
        };
        let mut w = LogWriter::create(&config, "gavia").unwrap();
        for u in sample() {
            w.write_registration_update(&u).unwrap();
        }
        w.finish().unwrap();
        let file = std::fs::read_dir(dir.path()).unwrap().next().unwrap().unwrap().path();
        let mut got: Vec<(String, String)> = Vec::new();
        for m in LogReader::open(&file).unwrap() {
            let m = m.unwrap();
            if m.topic() == REGISTRATION_TOPIC || m.topic() == TIMING {
                got.push((m.topic().to_string(), String::from_utf8(m.data).unwrap()));
            }
        }
        let want = [
            (
                REGISTRATION_TOPIC,
                r#"{"accepted":true,"centre_utm":[450000.5,3960000.25,-57.125],"correspondences":4321,"covariance":[0.0001,0.0,0.0,0.0,0.0,0.0,0.0,0.0008,0.0,0.0,0.0,0.0,0.0,0.0,0.0015,0.0,0.0,0.0,0.0,0.0,0.0,0.0022,0.0,0.0,0.0,0.0,0.0,0.0,0.0029000000000000002,0.0,0.0,0.0,0.0,0.0,0.0,0.0036000000000000003],"degenerate":["yaw"],"drift_mps":[0.01,-0.02,0.0],"fitness":0.8125,"inlier_rmse":0.03125,"jump_sigma":1.5,"kind":"refine","max_extrapolation_s":10.0,"overlap":12345,"reason":null,"soundings_in_map":54321,"state":"tracking","time_utc_ns":1700000000123456789,"transform":[0.9999,-0.0123,0.0,1.25,0.0123,0.9999,0.0,-0.5,0.0,0.0,1.0,0.0625,0.0,0.0,0.0,1.0]}"#,
            ),
            (
                TIMING,
                r#"{"accepted":true,"kind":"refine","seconds":0.042,"soundings_in_map":54321,"time_utc_ns":1700000000123456789}"#,
            ),
            (
                REGISTRATION_TOPIC,
                r#"{"accepted":false,"centre_utm":[450000.5,3960000.25,-57.125],"correspondences":4321,"covariance":[null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null,null],"degenerate":[],"drift_mps":[0.01,-0.02,0.0],"fitness":0.8125,"inlier_rmse":0.03125,"jump_sigma":null,"kind":"acquire","max_extrapolation_s":10.0,"overlap":12345,"reason":"jump: NaN sigma from the last accepted correction (gate 5)","soundings_in_map":54321,"state":"lost","time_utc_ns":1700000000500000000,"transform":[0.9999,-0.0123,0.0,1.25,0.0123,0.9999,0.0,-0.5,0.0,0.0,1.0,0.0625,0.0,0.0,0.0,1.0]}"#,
            ),
            (
                TIMING,
                r#"{"accepted":false,"kind":"acquire","seconds":1.5,"soundings_in_map":54321,"time_utc_ns":1700000000500000000}"#,
            ),
            (
                REGISTRATION_TOPIC,
                r#"{"accepted":false,"centre_utm":[450000.5,3960000.25,-57.125],"correspondences":4321,"covariance":[0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0],"degenerate":[],"drift_mps":[0.01,-0.02,0.0],"fitness":0.8125,"inlier_rmse":0.03125,"jump_sigma":null,"kind":"none","max_extrapolation_s":10.0,"overlap":12345,"reason":"not attempted: 12 map soundings over the model (need 2000)","soundings_in_map":54321,"state":"searching","time_utc_ns":1700000001000000000,"transform":[0.9999,-0.0123,0.0,1.25,0.0123,0.9999,0.0,-0.5,0.0,0.0,1.0,0.0625,0.0,0.0,0.0,1.0]}"#,
            ),
        ];
        assert_eq!(got.len(), want.len());
        for ((t, d), (wt, wd)) in got.iter().zip(want) {
            assert_eq!((t.as_str(), d.as_str()), (wt, wd));
        }
        // And they read back as they were, but for the host time (not in
        // the message) and a NaN jump (JSON has no NaN: null, none). From
        // the text, numbers are as serde_json parses them (to the last
        // digit, not always to the last bit), so the fields compared there
        // are the discrete ones; through a JSON value, every bit.
        let read = want
            .iter()
            .filter(|(t, _)| *t == REGISTRATION_TOPIC)
            .map(|(_, d)| Update::from_json(&serde_json::from_str(d).unwrap()).unwrap());
        for (u, r) in sample().into_iter().zip(read) {
            let jump_sigma = u.jump_sigma.filter(|x| !x.is_nan());
            let want = Update { seconds: 0.0, jump_sigma, ..u };
            let discrete = |u: &Update| {
                (u.time_utc_ns, u.state, u.accepted, u.kind, u.reason.clone(), u.jump_sigma)
            };
            assert_eq!(discrete(&r), discrete(&want));
            let exact = Update::from_json(&serde_json::to_value(&want).unwrap()).unwrap();
            assert_eq!(format!("{exact:?}"), format!("{want:?}"));
        }
    }
}
