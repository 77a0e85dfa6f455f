//! One seafuse message as the CDR of its ROS 2 type. Positions go into the
//! `mission` frame (east-north-up from the mission origin, see
//! `frames.rs`): PointCloud2 has no pose, and f32 points at UTM
//! magnitudes are only good to 0.25 m.

use super::cdr::Cdr;
use crate::encode::base64_decode;
use crate::frames::MISSION_FRAME;
use crate::{Fix, LogLevel, LogLine, RawRecord};
use seafuse_core::sounding::Swath;
use serde_json::Value;

/// sensor_msgs/PointField datatypes.
const FLOAT32: u8 = 7;
const UINT16: u8 = 4;

/// Bytes per point of the converted swaths and fused soundings: x, y, z,
/// one f32 attribute, beam, flags.
pub const POINT_STEP: usize = 20;

/// A JSON field that is missing or of another type.
#[derive(Debug, thiserror::Error)]
#[error("field {0} missing or not of its type")]
pub struct MissingField(pub &'static str);

fn num(v: &Value, field: &'static str) -> Result<f64, MissingField> {
    v.as_f64().ok_or(MissingField(field))
}

/// The mission origin on the grid, `[easting, northing]`.
pub type Origin = [f64; 2];

fn point_cloud(
    c: &mut Cdr,
    stamp_ns: i64,
    attribute: &str,
    points: &[([f64; 3], f32, u16, u16)],
    origin: Origin,
) {
    c.header(stamp_ns, MISSION_FRAME);
    c.u32(1);
    c.len(points.len());
    let fields = [
        ("x", 0, FLOAT32),
        ("y", 4, FLOAT32),
        ("z", 8, FLOAT32),
        (attribute, 12, FLOAT32),
        ("beam", 16, UINT16),
        ("flags", 18, UINT16),
    ];
    c.len(fields.len());
    for (name, offset, kind) in fields {
        c.string(name);
        c.u32(offset);
        c.u8(kind);
        c.u32(1);
    }
    c.bool(false);
    c.u32(POINT_STEP as u32);
    c.len(points.len() * POINT_STEP); // row_step
    let mut data = Vec::with_capacity(points.len() * POINT_STEP);
    let mut dense = true;
    for (p, a, beam, flags) in points {
        let local = [p[0] - origin[0], p[1] - origin[1], p[2]];
        for v in local {
            let v = v as f32;
            dense &= v.is_finite();
            data.extend_from_slice(&v.to_le_bytes());
        }
        data.extend_from_slice(&a.to_le_bytes());
        data.extend_from_slice(&beam.to_le_bytes());
        data.extend_from_slice(&flags.to_le_bytes());
    }
    c.bytes(&data);
    c.bool(dense);
}

/// A swath: each sounding's exact position, its uncertainty, beam, flags.
pub fn swath(s: &Swath, origin: Origin) -> Vec<u8> {
    let points: Vec<_> = s
        .soundings
        .iter()
        .map(|p| ([p.easting, p.northing, -p.depth], p.uncertainty, p.beam, p.flags.0))
        .collect();
    let mut c = Cdr::new();
    point_cloud(&mut c, s.time_utc_ns, "uncertainty", &points, origin);
    c.finish()
}

/// A `/mbes/fused` message: each corrected sounding, its signed distance
/// to the model, beam, flags.
pub fn fused(v: &Value, stamp_ns: i64, origin: Origin) -> Result<Vec<u8>, MissingField> {
    let pos = &v["pose"]["position"];
    let o = [
        num(&pos["x"], "pose.position.x")?,
        num(&pos["y"], "pose.position.y")?,
        num(&pos["z"], "pose.position.z")?,
    ];
    let text = v["data"].as_str().ok_or(MissingField("data"))?;
    let mut bytes = Vec::new();
    base64_decode(text, &mut bytes).map_err(|_| MissingField("data"))?;
    let stride = crate::FUSED_STRIDE;
    // Logs written before /mbes/fused became f32 about the pose have
    // another layout: refused, not read as garbage.
    if v["point_stride"].as_u64() != Some(stride as u64) {
        return Err(MissingField("point_stride"));
    }
    let f32_at = |b: &[u8], at: usize| {
        b.get(at..at + 4).and_then(|x| x.try_into().ok()).map(f32::from_le_bytes)
    };
    let u16_at = |b: &[u8], at: usize| {
        b.get(at..at + 2).and_then(|x| x.try_into().ok()).map(u16::from_le_bytes)
    };
    let points = bytes
        .chunks_exact(stride)
        .map(|b| {
            let p = [
                o[0] + f64::from(f32_at(b, 0)?),
                o[1] + f64::from(f32_at(b, 4)?),
                o[2] + f64::from(f32_at(b, 8)?),
            ];
            Some((p, f32_at(b, 24)?, u16_at(b, 32)?, u16_at(b, 34)?))
        })
        .collect::<Option<Vec<_>>>()
        .ok_or(MissingField("data"))?;
    let mut c = Cdr::new();
    point_cloud(&mut c, stamp_ns, "model_distance", &points, origin);
    Ok(c.finish())
}

fn pose_body(c: &mut Cdr, p: [f64; 3], q: [f64; 4]) {
    for v in p.into_iter().chain(q) {
        c.f64(v);
    }
}

fn quaternion(v: &Value, field: &'static str) -> Result<[f64; 4], MissingField> {
    Ok([num(&v["x"], field)?, num(&v["y"], field)?, num(&v["z"], field)?, num(&v["w"], field)?])
}

fn exact(v: &Value, field: &'static str) -> Result<f64, MissingField> {
    v.as_str().and_then(|s| s.parse::<f64>().ok()).ok_or(MissingField(field))
}

/// A `/nav/pose` message as a `PoseStamped` in the mission frame: the
/// exact position from the origin, the attitude as Foxglove shows it.
pub fn pose(v: &Value, stamp_ns: i64, origin: Origin) -> Result<Vec<u8>, MissingField> {
    let e = &v["seafuse_pose"];
    let p = [
        exact(&e["easting"], "seafuse_pose.easting")? - origin[0],
        exact(&e["northing"], "seafuse_pose.northing")? - origin[1],
        -exact(&e["depth"], "seafuse_pose.depth")?,
    ];
    let q = quaternion(&v["pose"]["orientation"], "pose.orientation")?;
    let mut c = Cdr::new();
    c.header(stamp_ns, MISSION_FRAME);
    pose_body(&mut c, p, q);
    Ok(c.finish())
}

/// A fix as a `NavSatFix`: exact position, the covariance as logged.
pub fn fix(f: &Fix, v: &Value) -> Result<Vec<u8>, MissingField> {
    let cov: Vec<f64> = v["position_covariance"]
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default();
    let cov: [f64; 9] = cov.try_into().map_err(|_| MissingField("position_covariance"))?;
    let kind = v["position_covariance_type"]
        .as_u64()
        .and_then(|k| u8::try_from(k).ok())
        .ok_or(MissingField("position_covariance_type"))?;
    let frame = v["frame_id"].as_str().ok_or(MissingField("frame_id"))?;
    let mut c = Cdr::new();
    c.header(f.time_utc_ns, frame);
    c.i8(0); // STATUS_FIX
    c.u16(1); // SERVICE_GPS
    c.f64(f.latitude_deg);
    c.f64(f.longitude_deg);
    c.f64(f.altitude_m);
    for x in cov {
        c.f64(x);
    }
    c.u8(kind);
    Ok(c.finish())
}

fn stamp(v: &Value, field: &'static str) -> Result<i64, MissingField> {
    let sec = v["sec"].as_i64().ok_or(MissingField(field))?;
    let nsec = v["nsec"].as_i64().ok_or(MissingField(field))?;
    sec.checked_mul(1_000_000_000).and_then(|s| s.checked_add(nsec)).ok_or(MissingField(field))
}

/// A `foxglove.FrameTransforms` as a `TFMessage`, transform for transform.
pub fn tf(v: &Value) -> Result<Vec<u8>, MissingField> {
    let list = v["transforms"].as_array().ok_or(MissingField("transforms"))?;
    let mut c = Cdr::new();
    c.len(list.len());
    for t in list {
        c.header(
            stamp(&t["timestamp"], "timestamp")?,
            t["parent_frame_id"].as_str().ok_or(MissingField("parent_frame_id"))?,
        );
        c.string(t["child_frame_id"].as_str().ok_or(MissingField("child_frame_id"))?);
        let tr = &t["translation"];
        for k in ["x", "y", "z"] {
            c.f64(num(&tr[k], "translation")?);
        }
        for x in quaternion(&t["rotation"], "rotation")? {
            c.f64(x);
        }
    }
    Ok(c.finish())
}

/// A `foxglove.PosesInFrame` (the track) as a `nav_msgs/Path`.
pub fn track(v: &Value) -> Result<Vec<u8>, MissingField> {
    let t = stamp(&v["timestamp"], "timestamp")?;
    let frame = v["frame_id"].as_str().ok_or(MissingField("frame_id"))?;
    let poses = v["poses"].as_array().ok_or(MissingField("poses"))?;
    let mut c = Cdr::new();
    c.header(t, frame);
    c.len(poses.len());
    for p in poses {
        c.header(t, frame);
        let pos = &p["position"];
        let xyz =
            [num(&pos["x"], "position")?, num(&pos["y"], "position")?, num(&pos["z"], "position")?];
        pose_body(&mut c, xyz, quaternion(&p["orientation"], "orientation")?);
    }
    Ok(c.finish())
}

/// A log line as `rcl_interfaces/Log` (levels 10 to 50).
pub fn log(l: &LogLine) -> Vec<u8> {
    let level = match l.level {
        LogLevel::Debug => 10,
        LogLevel::Info => 20,
        LogLevel::Warning => 30,
        LogLevel::Error => 40,
        LogLevel::Fatal => 50,
    };
    let mut c = Cdr::new();
    c.time(l.time_utc_ns);
    c.u8(level);
    c.string(&l.name);
    c.string(&l.message);
    c.string("");
    c.string("");
    c.u32(0);
    c.finish()
}

/// Raw sensor bytes as a `UInt8MultiArray`, the bytes untouched.
pub fn raw(r: &RawRecord) -> Vec<u8> {
    let mut c = Cdr::new();
    c.len(1);
    c.string("bytes");
    c.len(r.bytes.len());
    c.len(1);
    c.u32(0);
    c.bytes(&r.bytes);
    c.finish()
}

/// Any JSON message as a `std_msgs/String` of its text.
pub fn string(text: &str) -> Vec<u8> {
    let mut c = Cdr::new();
    c.string(text);
    c.finish()
}

/// One `DiagnosticStatus`: level, name, message, key-values.
type Status = (u8, String, String, Vec<(String, String)>);

fn scalar(v: &Value) -> Option<String> {
    match v {
        Value::Null => Some(String::new()),
        Value::Bool(b) => Some(b.to_string()),
        Value::Number(n) => Some(n.to_string()),
        Value::String(s) => Some(s.clone()),
        _ => None,
    }
}

/// A `/health` snapshot as a `DiagnosticArray`: one status per sensor
/// (WARN when not connected), one per other section (`time`, `pipeline`,
/// `registration`, `log`, `coverage`; ERROR when the log has failed), and
/// one for SLAM's graph when it runs (WARN once full), each with the
/// section's scalar fields as key-values.
pub fn health(v: &Value, stamp_ns: i64) -> Vec<u8> {
    let mut statuses: Vec<Status> = Vec::new();
    let values = |o: &Value| -> Vec<(String, String)> {
        o.as_object()
            .map(|m| m.iter().filter_map(|(k, v)| Some((k.clone(), scalar(v)?))).collect())
            .unwrap_or_default()
    };
    for s in v["sensors"].as_array().into_iter().flatten() {
        let name = s["name"].as_str().unwrap_or_default();
        let connected = s["connected"].as_bool().unwrap_or(false);
        let (level, message) = if connected { (0, "connected") } else { (1, "not connected") };
        statuses.push((level, format!("seafuse/sensor/{name}"), message.into(), values(s)));
    }
    for section in ["time", "pipeline", "registration", "log", "coverage"] {
        let o = &v[section];
        let state = o["state"].as_str().or(o["pps_state"].as_str()).unwrap_or_default();
        let level = if section == "log" && state == "failed" { 2 } else { 0 };
        statuses.push((level, format!("seafuse/{section}"), state.to_string(), values(o)));
    }
    // On-board SLAM's pose graph, a status of its own (WARN once full).
    let graph = &v["registration"]["graph"];
    if graph.is_object() {
        let full = graph["full"].as_bool().unwrap_or(false);
        let running = graph["running"].as_bool().unwrap_or(false);
        let (level, message) = match (full, running) {
            (true, _) => (1, "full"),
            (false, true) => (0, "running"),
            (false, false) => (0, "ended"),
        };
        statuses.push((level, "seafuse/registration/graph".into(), message.into(), values(graph)));
    }
    let mut c = Cdr::new();
    c.header(stamp_ns, "");
    c.len(statuses.len());
    for (level, name, message, kv) in &statuses {
        c.u8(*level);
        c.string(name);
        c.string(message);
        c.string("seafuse");
        c.len(kv.len());
        for (k, v) in kv {
            c.string(k);
            c.string(v);
        }
    }
    c.finish()
}
