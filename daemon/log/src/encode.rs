//! What goes into each channel, byte for byte, and back.
//!
//! Processed channels are JSON with Foxglove's well-known schema names, so
//! the file opens in Foxglove as it is. Where Foxglove's fields cannot hold
//! a value exactly (quaternions, JSON floats that a parser may round by one
//! ulp, NaN altitudes), an extra `seafuse_*` object carries the exact value
//! with each `f64` written as its shortest round-trip decimal *string*
//! (`"NaN"` included); Foxglove ignores the extra key, and [`super::LogReader`]
//! reads the exact values back.
//!
//! Raw channels are protobuf `seafuse.RawBytes { bytes data = 1; uint64
//! rx_mono_ns = 2; }` with its `FileDescriptorSet` as schema: Foxglove shows
//! it, any protobuf tool decodes it, and the sensor bytes sit contiguous and
//! untouched after a 2-6 byte prefix.

use seafuse_core::sounding::{Flags, Sounding, Swath, VehiclePose};
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;

/// An `f64` written as its exact decimal string (Rust's shortest
/// round-trip formatting) and parsed back bit for bit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Exact(pub f64);

impl Serialize for Exact {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if self.0.is_nan() && self.0.to_bits() != f64::NAN.to_bits() {
            // A NaN with a sign or payload: keep its bits.
            return s.collect_str(&format_args!("NaN:{:016x}", self.0.to_bits()));
        }
        s.collect_str(&self.0)
    }
}

impl<'de> Deserialize<'de> for Exact {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = <std::borrow::Cow<'de, str>>::deserialize(d)?;
        let parsed = match text.strip_prefix("NaN:") {
            Some(hex) => u64::from_str_radix(hex, 16).ok().map(f64::from_bits),
            None => text.parse::<f64>().ok(),
        };
        parsed.map(Exact).ok_or_else(|| D::Error::custom(format!("not a number: {text:?}")))
    }
}

/// Foxglove `time`: seconds and nanoseconds since the Unix epoch.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub(crate) struct Time {
    pub sec: i64,
    pub nsec: u32,
}

impl Time {
    pub fn from_ns(ns: i64) -> Self {
        Self { sec: ns.div_euclid(1_000_000_000), nsec: ns.rem_euclid(1_000_000_000) as u32 }
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
pub(crate) struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub(crate) struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quaternion {
    pub const IDENTITY: Quaternion = Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 };

    /// The vehicle's attitude in an ENU frame with a forward-left-up body.
    /// Heading is clockwise from north, so ENU yaw is `π/2 - heading`; bow
    /// up is a negative turn about the left axis; starboard down a positive
    /// turn about forward.
    pub fn from_attitude(roll: f64, pitch: f64, heading: f64) -> Self {
        let yaw = std::f64::consts::FRAC_PI_2 - heading;
        let (sr, cr) = (roll * 0.5).sin_cos();
        let (sp, cp) = (-pitch * 0.5).sin_cos();
        let (sy, cy) = (yaw * 0.5).sin_cos();
        let q = Quaternion {
            w: cr * cp * cy + sr * sp * sy,
            x: sr * cp * cy - cr * sp * sy,
            y: cr * sp * cy + sr * cp * sy,
            z: cr * cp * sy - sr * sp * cy,
        };
        if q.w.is_finite() && q.x.is_finite() && q.y.is_finite() && q.z.is_finite() {
            q
        } else {
            Self::IDENTITY
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
pub(crate) struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

/// Foxglove frame name for a UTM zone, e.g. `utm_33N`, `utm_19S`.
pub(crate) fn utm_frame(zone: i8, out: &mut String) {
    use std::fmt::Write as _;
    out.clear();
    let hemi = if zone < 0 { 'S' } else { 'N' };
    let _ = write!(out, "utm_{}{hemi}", zone.unsigned_abs());
}

/// JSON number or `null` for non-finite values (JSON has no NaN).
fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() { v } else { 0.0 }
}

// ---------------------------------------------------------------------------
// Swaths as foxglove.PointCloud

/// Foxglove `NumericType`.
const UINT16: u8 = 3;
const UINT32: u8 = 5;
const FLOAT32: u8 = 7;
const FLOAT64: u8 = 8;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct PackedField<'a> {
    pub name: &'a str,
    pub offset: u32,
    #[serde(rename = "type")]
    pub kind: u8,
}

/// Bytes per sounding in a swath's point data.
pub const POINT_STRIDE: usize = 68;

/// The packed layout of one sounding. `x, y, z` are metres east, north and
/// up of the vehicle (f32, for display); `easting, northing, depth` are the
/// exact f64 values; the rest are the sounding's own fields.
pub(crate) const POINT_FIELDS: [PackedField<'static>; 15] = [
    PackedField { name: "x", offset: 0, kind: FLOAT32 },
    PackedField { name: "y", offset: 4, kind: FLOAT32 },
    PackedField { name: "z", offset: 8, kind: FLOAT32 },
    PackedField { name: "easting", offset: 12, kind: FLOAT64 },
    PackedField { name: "northing", offset: 20, kind: FLOAT64 },
    PackedField { name: "depth", offset: 28, kind: FLOAT64 },
    PackedField { name: "angle", offset: 36, kind: FLOAT32 },
    PackedField { name: "range", offset: 40, kind: FLOAT32 },
    PackedField { name: "across", offset: 44, kind: FLOAT32 },
    PackedField { name: "along", offset: 48, kind: FLOAT32 },
    PackedField { name: "below_sonar", offset: 52, kind: FLOAT32 },
    PackedField { name: "uncertainty", offset: 56, kind: FLOAT32 },
    PackedField { name: "quality", offset: 60, kind: UINT32 },
    PackedField { name: "beam", offset: 64, kind: UINT16 },
    PackedField { name: "flags", offset: 66, kind: UINT16 },
];

/// The exact swath header, beside Foxglove's fields.
#[derive(Debug, Serialize, Deserialize)]
pub(crate) struct SwathHeader {
    pub ping: u32,
    pub time_utc_ns: i64,
    pub utm_zone: i8,
    pub vehicle: ExactPose,
}

/// A [`VehiclePose`] with every value exact.
#[derive(Debug, Serialize, Deserialize)]
pub(crate) struct ExactPose {
    pub easting: Exact,
    pub northing: Exact,
    pub depth: Exact,
    pub altitude: Exact,
    pub roll: Exact,
    pub pitch: Exact,
    pub heading: Exact,
}

impl From<&VehiclePose> for ExactPose {
    fn from(p: &VehiclePose) -> Self {
        Self {
            easting: Exact(p.easting),
            northing: Exact(p.northing),
            depth: Exact(p.depth),
            altitude: Exact(p.altitude),
            roll: Exact(p.roll),
            pitch: Exact(p.pitch),
            heading: Exact(p.heading),
        }
    }
}

impl From<&ExactPose> for VehiclePose {
    fn from(p: &ExactPose) -> Self {
        Self {
            easting: p.easting.0,
            northing: p.northing.0,
            depth: p.depth.0,
            altitude: p.altitude.0,
            roll: p.roll.0,
            pitch: p.pitch.0,
            heading: p.heading.0,
        }
    }
}

#[derive(Serialize)]
struct PointCloudOut<'a> {
    timestamp: Time,
    frame_id: &'a str,
    pose: Pose,
    point_stride: u32,
    fields: &'static [PackedField<'static>],
    data: &'a str,
    seafuse_swath: SwathHeader,
}

#[derive(Deserialize)]
struct PointCloudIn<'a> {
    point_stride: u32,
    #[serde(borrow)]
    fields: Vec<PackedField<'a>>,
    #[serde(borrow)]
    data: std::borrow::Cow<'a, str>,
    seafuse_swath: SwathHeader,
}

/// Reusable buffers so a swath is encoded without fresh allocations once
/// they have grown to the largest ping.
#[derive(Debug, Default)]
pub(crate) struct SwathEncoder {
    points: Vec<u8>,
    base64: String,
    frame: String,
}

impl SwathEncoder {
    /// Appends the swath's JSON message to `out` (cleared first).
    pub fn encode(&mut self, swath: &Swath, out: &mut Vec<u8>) -> Result<(), serde_json::Error> {
        let p = &swath.pose;
        self.points.clear();
        self.points.reserve(swath.soundings.len() * POINT_STRIDE);
        for s in &swath.soundings {
            let x = (s.easting - p.easting) as f32;
            let y = (s.northing - p.northing) as f32;
            let z = (p.depth - s.depth) as f32;
            for v in [x, y, z] {
                self.points.extend_from_slice(&v.to_le_bytes());
            }
            for v in [s.easting, s.northing, s.depth] {
                self.points.extend_from_slice(&v.to_le_bytes());
            }
            for v in [s.angle, s.range, s.across, s.along, s.below_sonar, s.uncertainty] {
                self.points.extend_from_slice(&v.to_le_bytes());
            }
            self.points.extend_from_slice(&s.quality.to_le_bytes());
            self.points.extend_from_slice(&s.beam.to_le_bytes());
            self.points.extend_from_slice(&s.flags.0.to_le_bytes());
        }
        base64_encode(&self.points, &mut self.base64);
        utm_frame(swath.utm_zone, &mut self.frame);
        let msg = PointCloudOut {
            timestamp: Time::from_ns(swath.time_utc_ns),
            frame_id: &self.frame,
            pose: Pose {
                position: Vector3 {
                    x: finite_or_zero(p.easting),
                    y: finite_or_zero(p.northing),
                    z: finite_or_zero(-p.depth),
                },
                orientation: Quaternion::IDENTITY,
            },
            point_stride: POINT_STRIDE as u32,
            fields: &POINT_FIELDS,
            data: &self.base64,
            seafuse_swath: SwathHeader {
                ping: swath.ping,
                time_utc_ns: swath.time_utc_ns,
                utm_zone: swath.utm_zone,
                vehicle: ExactPose::from(p),
            },
        };
        out.clear();
        serde_json::to_writer(&mut *out, &msg)
    }
}

/// Reads a swath message back into the exact [`Swath`] that was written.
pub(crate) fn decode_swath(data: &[u8]) -> Result<Swath, String> {
    let msg: PointCloudIn<'_> = serde_json::from_slice(data).map_err(|e| e.to_string())?;
    if msg.point_stride as usize != POINT_STRIDE {
        return Err(format!("point_stride {} is not seafuse's {POINT_STRIDE}", msg.point_stride));
    }
    if msg.fields[..] != POINT_FIELDS[..] {
        return Err("point fields are not seafuse's swath layout".to_string());
    }
    let mut bytes = Vec::new();
    base64_decode(&msg.data, &mut bytes)?;
    if bytes.len() % POINT_STRIDE != 0 {
        return Err(format!(
            "point data is {} bytes, not a multiple of {POINT_STRIDE}",
            bytes.len()
        ));
    }
    let h = &msg.seafuse_swath;
    let soundings = bytes
        .chunks_exact(POINT_STRIDE)
        .map(|b| decode_sounding(h.ping, b))
        .collect::<Option<Vec<_>>>()
        .ok_or_else(|| "truncated sounding".to_string())?;
    Ok(Swath {
        ping: h.ping,
        time_utc_ns: h.time_utc_ns,
        pose: VehiclePose::from(&h.vehicle),
        utm_zone: h.utm_zone,
        soundings,
    })
}

fn decode_sounding(ping: u32, b: &[u8]) -> Option<Sounding> {
    let f64_at = |o: usize| Some(f64::from_le_bytes(b.get(o..o + 8)?.try_into().ok()?));
    let f32_at = |o: usize| Some(f32::from_le_bytes(b.get(o..o + 4)?.try_into().ok()?));
    let u32_at = |o: usize| Some(u32::from_le_bytes(b.get(o..o + 4)?.try_into().ok()?));
    let u16_at = |o: usize| Some(u16::from_le_bytes(b.get(o..o + 2)?.try_into().ok()?));
    Some(Sounding {
        ping,
        beam: u16_at(64)?,
        easting: f64_at(12)?,
        northing: f64_at(20)?,
        depth: f64_at(28)?,
        angle: f32_at(36)?,
        range: f32_at(40)?,
        across: f32_at(44)?,
        along: f32_at(48)?,
        below_sonar: f32_at(52)?,
        uncertainty: f32_at(56)?,
        quality: u32_at(60)?,
        flags: Flags(u16_at(66)?),
    })
}

// ---------------------------------------------------------------------------
// Pose, fix, log

/// The vehicle pose at one instant, as logged on `/nav/pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseRecord {
    /// UTC, nanoseconds since the Unix epoch.
    pub time_utc_ns: i64,
    /// UTM zone of the projected position (negative: southern hemisphere).
    pub utm_zone: i8,
    pub pose: VehiclePose,
}

#[derive(Serialize)]
struct PoseInFrameOut<'a> {
    timestamp: Time,
    frame_id: &'a str,
    pose: Pose,
    seafuse_pose: ExactPose,
    utm_zone: i8,
}

#[derive(Deserialize)]
struct PoseInFrameIn {
    timestamp: Time,
    seafuse_pose: ExactPose,
    utm_zone: i8,
    #[serde(default)]
    time_utc_ns: Option<i64>,
}

pub(crate) fn encode_pose(
    rec: &PoseRecord,
    frame: &mut String,
    out: &mut Vec<u8>,
) -> Result<(), serde_json::Error> {
    utm_frame(rec.utm_zone, frame);
    let p = &rec.pose;
    let msg = PoseInFrameOut {
        timestamp: Time::from_ns(rec.time_utc_ns),
        frame_id: frame,
        pose: Pose {
            position: Vector3 {
                x: finite_or_zero(p.easting),
                y: finite_or_zero(p.northing),
                z: finite_or_zero(-p.depth),
            },
            orientation: Quaternion::from_attitude(p.roll, p.pitch, p.heading),
        },
        seafuse_pose: ExactPose::from(p),
        utm_zone: rec.utm_zone,
    };
    out.clear();
    serde_json::to_writer(&mut *out, &msg)
}

pub(crate) fn decode_pose(data: &[u8]) -> Result<PoseRecord, String> {
    let m: PoseInFrameIn = serde_json::from_slice(data).map_err(|e| e.to_string())?;
    let time_utc_ns = match m.time_utc_ns {
        Some(t) => t,
        None => m
            .timestamp
            .sec
            .checked_mul(1_000_000_000)
            .and_then(|s| s.checked_add(i64::from(m.timestamp.nsec)))
            .ok_or_else(|| "timestamp out of range".to_string())?,
    };
    Ok(PoseRecord { time_utc_ns, utm_zone: m.utm_zone, pose: VehiclePose::from(&m.seafuse_pose) })
}

/// A geodetic position fix, as logged on `/nav/fix`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fix {
    /// UTC, nanoseconds since the Unix epoch.
    pub time_utc_ns: i64,
    /// Degrees, WGS84, north positive.
    pub latitude_deg: f64,
    /// Degrees, WGS84, east positive.
    pub longitude_deg: f64,
    /// Metres above the ellipsoid (negative under water).
    pub altitude_m: f64,
    /// Horizontal 1-sigma, metres, when the source gives one.
    pub horizontal_std_m: Option<f64>,
    /// Vertical 1-sigma, metres, when the source gives one.
    pub vertical_std_m: Option<f64>,
}

#[derive(Serialize, Deserialize)]
struct ExactFix {
    latitude_deg: Exact,
    longitude_deg: Exact,
    altitude_m: Exact,
    horizontal_std_m: Option<Exact>,
    vertical_std_m: Option<Exact>,
}

#[derive(Serialize)]
struct LocationFixOut<'a> {
    timestamp: Time,
    frame_id: &'a str,
    latitude: f64,
    longitude: f64,
    altitude: f64,
    position_covariance: [f64; 9],
    position_covariance_type: u8,
    seafuse_fix: ExactFix,
    time_utc_ns: i64,
}

#[derive(Deserialize)]
struct LocationFixIn {
    seafuse_fix: ExactFix,
    time_utc_ns: i64,
}

pub(crate) fn encode_fix(fix: &Fix, out: &mut Vec<u8>) -> Result<(), serde_json::Error> {
    let h = fix.horizontal_std_m.filter(|v| v.is_finite());
    let v = fix.vertical_std_m.filter(|v| v.is_finite());
    let (cov, kind) = match (h, v) {
        (Some(h), Some(v)) => ([h * h, 0.0, 0.0, 0.0, h * h, 0.0, 0.0, 0.0, v * v], 2),
        (Some(h), None) => ([h * h, 0.0, 0.0, 0.0, h * h, 0.0, 0.0, 0.0, 0.0], 1),
        _ => ([0.0; 9], 0),
    };
    let msg = LocationFixOut {
        timestamp: Time::from_ns(fix.time_utc_ns),
        frame_id: "wgs84",
        latitude: finite_or_zero(fix.latitude_deg),
        longitude: finite_or_zero(fix.longitude_deg),
        altitude: finite_or_zero(fix.altitude_m),
        position_covariance: cov,
        position_covariance_type: kind,
        seafuse_fix: ExactFix {
            latitude_deg: Exact(fix.latitude_deg),
            longitude_deg: Exact(fix.longitude_deg),
            altitude_m: Exact(fix.altitude_m),
            horizontal_std_m: fix.horizontal_std_m.map(Exact),
            vertical_std_m: fix.vertical_std_m.map(Exact),
        },
        time_utc_ns: fix.time_utc_ns,
    };
    out.clear();
    serde_json::to_writer(&mut *out, &msg)
}

pub(crate) fn decode_fix(data: &[u8]) -> Result<Fix, String> {
    let m: LocationFixIn = serde_json::from_slice(data).map_err(|e| e.to_string())?;
    let f = &m.seafuse_fix;
    Ok(Fix {
        time_utc_ns: m.time_utc_ns,
        latitude_deg: f.latitude_deg.0,
        longitude_deg: f.longitude_deg.0,
        altitude_m: f.altitude_m.0,
        horizontal_std_m: f.horizontal_std_m.map(|e| e.0),
        vertical_std_m: f.vertical_std_m.map(|e| e.0),
    })
}

/// Foxglove log levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum LogLevel {
    Debug = 1,
    Info = 2,
    Warning = 3,
    Error = 4,
    Fatal = 5,
}

impl LogLevel {
    fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            1 => Self::Debug,
            2 => Self::Info,
            3 => Self::Warning,
            4 => Self::Error,
            5 => Self::Fatal,
            _ => return None,
        })
    }
}

/// One line on `/log`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogLine {
    pub time_utc_ns: i64,
    pub level: LogLevel,
    /// Which part of the service said it (e.g. `pipeline`, `sonar`).
    pub name: String,
    pub message: String,
}

#[derive(Serialize)]
struct LogOut<'a> {
    timestamp: Time,
    level: u8,
    message: &'a str,
    name: &'a str,
    file: &'a str,
    line: u32,
    time_utc_ns: i64,
}

#[derive(Deserialize)]
struct LogIn {
    level: u8,
    message: String,
    name: String,
    time_utc_ns: i64,
}

pub(crate) fn encode_log(
    time_utc_ns: i64,
    level: LogLevel,
    name: &str,
    message: &str,
    out: &mut Vec<u8>,
) -> Result<(), serde_json::Error> {
    let msg = LogOut {
        timestamp: Time::from_ns(time_utc_ns),
        level: level as u8,
        message,
        name,
        file: "",
        line: 0,
        time_utc_ns,
    };
    out.clear();
    serde_json::to_writer(&mut *out, &msg)
}

pub(crate) fn decode_log(data: &[u8]) -> Result<LogLine, String> {
    let m: LogIn = serde_json::from_slice(data).map_err(|e| e.to_string())?;
    let level = LogLevel::from_code(m.level).ok_or_else(|| format!("log level {}", m.level))?;
    Ok(LogLine { time_utc_ns: m.time_utc_ns, level, name: m.name, message: m.message })
}

// ---------------------------------------------------------------------------
// Raw bytes as protobuf seafuse.RawBytes

/// Appends a protobuf varint.
fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// Reads a protobuf varint at `*pos`, advancing it.
fn get_varint(data: &[u8], pos: &mut usize) -> Option<u64> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let b = *data.get(*pos)?;
        *pos += 1;
        v |= u64::from(b & 0x7f) << shift;
        if b & 0x80 == 0 {
            return Some(v);
        }
    }
    None
}

fn put_len_field(out: &mut Vec<u8>, field: u32, bytes: &[u8]) {
    put_varint(out, u64::from(field << 3 | 2));
    put_varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

fn put_varint_field(out: &mut Vec<u8>, field: u32, v: u64) {
    put_varint(out, u64::from(field << 3));
    put_varint(out, v);
}

/// The protobuf prefix written before the raw bytes (tag and length of
/// field 1); the suffix (field 2) follows them.
pub(crate) fn raw_prefix(len: usize, out: &mut Vec<u8>) {
    out.clear();
    put_varint(out, 1 << 3 | 2);
    put_varint(out, len as u64);
}

pub(crate) fn raw_suffix(rx_mono_ns: Option<u64>, out: &mut Vec<u8>) {
    if let Some(m) = rx_mono_ns.filter(|&m| m != 0) {
        put_varint_field(out, 2, m);
    }
}

/// Splits a `seafuse.RawBytes` message into the sensor bytes and the
/// monotonic receive time. Unknown fields are skipped, as protobuf allows.
pub(crate) fn decode_raw(data: &[u8]) -> Result<(&[u8], Option<u64>), String> {
    let mut pos = 0;
    let mut bytes: &[u8] = &[];
    let mut mono = None;
    while pos < data.len() {
        let key = get_varint(data, &mut pos).ok_or("truncated protobuf key")?;
        match (key >> 3, key & 7) {
            (1, 2) => {
                let len = get_varint(data, &mut pos).ok_or("truncated length")?;
                let end = usize::try_from(len)
                    .ok()
                    .and_then(|l| pos.checked_add(l))
                    .filter(|&e| e <= data.len())
                    .ok_or("raw bytes run past the message")?;
                bytes = data.get(pos..end).ok_or("raw bytes run past the message")?;
                pos = end;
            }
            (2, 0) => mono = Some(get_varint(data, &mut pos).ok_or("truncated rx_mono_ns")?),
            (_, 0) => {
                get_varint(data, &mut pos).ok_or("truncated varint")?;
            }
            (_, 2) => {
                let len = get_varint(data, &mut pos).ok_or("truncated length")?;
                pos = usize::try_from(len)
                    .ok()
                    .and_then(|l| pos.checked_add(l))
                    .filter(|&e| e <= data.len())
                    .ok_or("field runs past the message")?;
            }
            (_, 1) => pos = pos.checked_add(8).filter(|&e| e <= data.len()).ok_or("truncated")?,
            (_, 5) => pos = pos.checked_add(4).filter(|&e| e <= data.len()).ok_or("truncated")?,
            (f, w) => return Err(format!("protobuf field {f} with wire type {w}")),
        }
    }
    Ok((bytes, mono))
}

/// `FileDescriptorSet` for `seafuse/raw.proto`:
/// `syntax = "proto3"; package seafuse; message RawBytes { bytes data = 1; uint64 rx_mono_ns = 2; }`
pub(crate) fn raw_schema() -> Vec<u8> {
    const LABEL_OPTIONAL: u64 = 1;
    const TYPE_UINT64: u64 = 4;
    const TYPE_BYTES: u64 = 12;
    let field = |name: &str, number: u64, kind: u64, json: &str| {
        let mut f = Vec::new();
        put_len_field(&mut f, 1, name.as_bytes());
        put_varint_field(&mut f, 3, number);
        put_varint_field(&mut f, 4, LABEL_OPTIONAL);
        put_varint_field(&mut f, 5, kind);
        put_len_field(&mut f, 10, json.as_bytes());
        f
    };
    let mut message = Vec::new();
    put_len_field(&mut message, 1, b"RawBytes");
    put_len_field(&mut message, 2, &field("data", 1, TYPE_BYTES, "data"));
    put_len_field(&mut message, 2, &field("rx_mono_ns", 2, TYPE_UINT64, "rxMonoNs"));
    let mut file = Vec::new();
    put_len_field(&mut file, 1, b"seafuse/raw.proto");
    put_len_field(&mut file, 2, b"seafuse");
    put_len_field(&mut file, 4, &message);
    put_len_field(&mut file, 12, b"proto3");
    let mut set = Vec::new();
    put_len_field(&mut set, 1, &file);
    set
}

// ---------------------------------------------------------------------------
// JSON schemas (compact; Foxglove keys on the schema name)

pub(crate) const POINT_CLOUD_SCHEMA: &str = r#"{"title":"foxglove.PointCloud","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"frame_id":{"type":"string"},"pose":{"type":"object","properties":{"position":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"orientation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}},"point_stride":{"type":"integer"},"fields":{"type":"array","items":{"type":"object","properties":{"name":{"type":"string"},"offset":{"type":"integer"},"type":{"type":"integer"}}}},"data":{"type":"string","contentEncoding":"base64"},"seafuse_swath":{"type":"object","description":"exact swath header; f64 values as round-trip decimal strings"}}}"#;

pub(crate) const POSE_IN_FRAME_SCHEMA: &str = r#"{"title":"foxglove.PoseInFrame","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"frame_id":{"type":"string"},"pose":{"type":"object","properties":{"position":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"orientation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}},"seafuse_pose":{"type":"object","description":"exact vehicle pose; f64 values as round-trip decimal strings"},"utm_zone":{"type":"integer"}}}"#;

pub(crate) const LOCATION_FIX_SCHEMA: &str = r#"{"title":"foxglove.LocationFix","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"frame_id":{"type":"string"},"latitude":{"type":"number"},"longitude":{"type":"number"},"altitude":{"type":"number"},"position_covariance":{"type":"array","items":{"type":"number"},"minItems":9,"maxItems":9},"position_covariance_type":{"type":"integer"},"seafuse_fix":{"type":"object","description":"exact fix; f64 values as round-trip decimal strings"},"time_utc_ns":{"type":"integer"}}}"#;

pub(crate) const LOG_SCHEMA: &str = r#"{"title":"foxglove.Log","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"level":{"type":"integer","description":"1 debug, 2 info, 3 warning, 4 error, 5 fatal"},"message":{"type":"string"},"name":{"type":"string"},"file":{"type":"string"},"line":{"type":"integer"},"time_utc_ns":{"type":"integer"}}}"#;

pub(crate) const OBJECT_SCHEMA: &str = r#"{"type":"object"}"#;

// ---------------------------------------------------------------------------
// base64 (RFC 4648, padded), as Foxglove's JSON `bytes` fields use

const B64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

pub(crate) fn base64_encode(data: &[u8], out: &mut String) {
    let mut bytes = std::mem::take(out).into_bytes();
    base64_encode_bytes(data, &mut bytes);
    // Only ASCII from the table went in, so this never fails; the check is
    // a fast scan and keeps the crate free of `unsafe`.
    *out = String::from_utf8(bytes).unwrap_or_default();
}

fn base64_encode_bytes(data: &[u8], out: &mut Vec<u8>) {
    out.clear();
    out.reserve(data.len().div_ceil(3) * 4);
    let sym = |v: u32| B64[(v & 63) as usize];
    let mut chunks = data.chunks_exact(3);
    for c in &mut chunks {
        if let [a, b, c] = *c {
            let v = u32::from(a) << 16 | u32::from(b) << 8 | u32::from(c);
            out.extend_from_slice(&[sym(v >> 18), sym(v >> 12), sym(v >> 6), sym(v)]);
        }
    }
    match *chunks.remainder() {
        [a] => {
            let v = u32::from(a) << 16;
            out.extend_from_slice(&[sym(v >> 18), sym(v >> 12), b'=', b'=']);
        }
        [a, b] => {
            let v = u32::from(a) << 16 | u32::from(b) << 8;
            out.extend_from_slice(&[sym(v >> 18), sym(v >> 12), sym(v >> 6), b'=']);
        }
        _ => {}
    }
}

pub(crate) fn base64_decode(text: &str, out: &mut Vec<u8>) -> Result<(), String> {
    fn val(c: u8) -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        } as u32)
    }
    let bytes = text.as_bytes();
    if !bytes.len().is_multiple_of(4) {
        return Err(format!("base64 length {} is not a multiple of 4", bytes.len()));
    }
    out.clear();
    out.reserve(bytes.len() / 4 * 3);
    let quads = bytes.len() / 4;
    for (i, q) in bytes.chunks_exact(4).enumerate() {
        let last = i + 1 == quads;
        let pad = if last { q.iter().rev().take_while(|&&c| c == b'=').count() } else { 0 };
        if pad > 2 {
            return Err(format!("bad base64 padding at {}", i * 4));
        }
        let mut v = 0u32;
        for (j, &c) in q.iter().enumerate() {
            let d = if j >= 4 - pad {
                0
            } else {
                val(c).ok_or_else(|| format!("bad base64 character at {}", i * 4 + j))?
            };
            v = v << 6 | d;
        }
        let [_, a, b, c] = v.to_be_bytes();
        out.extend_from_slice(&[a, b, c][..3 - pad]);
    }
    Ok(())
}

impl fmt::Display for LogLevel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Debug => "debug",
            Self::Info => "info",
            Self::Warning => "warning",
            Self::Error => "error",
            Self::Fatal => "fatal",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trips_every_length() {
        let data: Vec<u8> = (0..=255u8).collect();
        for n in 0..40 {
            let mut s = String::new();
            base64_encode(&data[..n], &mut s);
            let mut back = Vec::new();
            base64_decode(&s, &mut back).unwrap();
            assert_eq!(back, &data[..n]);
        }
        let mut s = String::new();
        base64_encode(b"foobar", &mut s);
        assert_eq!(s, "Zm9vYmFy");
        base64_encode(b"fo", &mut s);
        assert_eq!(s, "Zm8=");
        let mut out = Vec::new();
        assert!(base64_decode("Zm8*", &mut out).is_err());
        assert!(base64_decode("Zm8", &mut out).is_err());
    }

    #[test]
    fn exact_f64_survives_json() {
        for v in [
            0.1,
            -0.0,
            f64::NAN,
            -f64::NAN,
            f64::from_bits(0x7ff0_0000_0000_0001),
            f64::INFINITY,
            6_123_456.789_012_345,
            1e-310,
            f64::MAX,
        ] {
            let s = serde_json::to_string(&Exact(v)).unwrap();
            let back: Exact = serde_json::from_str(&s).unwrap();
            assert_eq!(back.0.to_bits(), v.to_bits(), "{s}");
        }
    }

    #[test]
    fn raw_framing_round_trips() {
        let payload = vec![7u8; 300];
        let mut msg = Vec::new();
        raw_prefix(payload.len(), &mut msg);
        msg.extend_from_slice(&payload);
        raw_suffix(Some(123_456_789), &mut msg);
        let (bytes, mono) = decode_raw(&msg).unwrap();
        assert_eq!(bytes, &payload[..]);
        assert_eq!(mono, Some(123_456_789));
        // Truncated inside the bytes: an error, not a panic.
        assert!(decode_raw(&msg[..100]).is_err());
    }

    #[test]
    fn quaternion_of_level_north_heading_turns_east_to_north() {
        let q = Quaternion::from_attitude(0.0, 0.0, 0.0);
        // yaw = +90° about up
        assert!((q.w - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
        assert!((q.z - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
    }
}
