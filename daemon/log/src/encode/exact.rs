//! Values written exactly, and the Foxglove types every message shares.

use seafuse_core::sounding::VehiclePose;
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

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
pub(crate) fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() { v } else { 0.0 }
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

#[cfg(test)]
mod tests {
    use super::*;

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
    fn quaternion_of_level_north_heading_turns_east_to_north() {
        let q = Quaternion::from_attitude(0.0, 0.0, 0.0);
        // yaw = +90° about up
        assert!((q.w - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
        assert!((q.z - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
    }
}
