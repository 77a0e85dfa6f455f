//! The vehicle pose as `foxglove.PoseInFrame` and geodetic fixes as
//! `foxglove.LocationFix`, each with its exact values beside.

use super::error::DecodeError;
use super::exact::{Exact, ExactPose, Pose, Quaternion, Time, Vector3, finite_or_zero, utm_frame};
use seafuse_core::sounding::VehiclePose;
use serde::{Deserialize, Serialize};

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

/// Reads a `/nav/pose` message (`foxglove.PoseInFrame` JSON).
pub fn decode_pose(data: &[u8]) -> Result<PoseRecord, DecodeError> {
    let m: PoseInFrameIn = serde_json::from_slice(data)?;
    let time_utc_ns = match m.time_utc_ns {
        Some(t) => t,
        None => m
            .timestamp
            .sec
            .checked_mul(1_000_000_000)
            .and_then(|s| s.checked_add(i64::from(m.timestamp.nsec)))
            .ok_or(DecodeError::Timestamp)?,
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
    /// Metres above the WGS84 ellipsoid; NaN when the source gives no
    /// height (an INS under water gives depth, which is on `/nav/pose`).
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
    /// `null` when unknown: JSON has no NaN.
    altitude: Option<f64>,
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
    // A vertical sigma of an unknown height says nothing.
    let v = fix.vertical_std_m.filter(|v| v.is_finite() && fix.altitude_m.is_finite());
    let (cov, kind) = match (h, v) {
        (Some(h), Some(v)) => ([h * h, 0.0, 0.0, 0.0, h * h, 0.0, 0.0, 0.0, v * v], 2),
        (Some(h), None) => ([h * h, 0.0, 0.0, 0.0, h * h, 0.0, 0.0, 0.0, 0.0], 1),
        _ => ([0.0; 9], 0),
    };
    let msg = LocationFixOut {
        timestamp: Time::from_ns(fix.time_utc_ns),
        // The fix is the vehicle's position: its frame in the tree.
        frame_id: super::VEHICLE_FRAME,
        latitude: finite_or_zero(fix.latitude_deg),
        longitude: finite_or_zero(fix.longitude_deg),
        altitude: Some(fix.altitude_m).filter(|a| a.is_finite()),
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

/// Reads a `/nav/fix` message (`foxglove.LocationFix` JSON).
pub fn decode_fix(data: &[u8]) -> Result<Fix, DecodeError> {
    let m: LocationFixIn = serde_json::from_slice(data)?;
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
