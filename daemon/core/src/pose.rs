//! Vehicle pose at ping time: navigation interpolation.
//!
//! A [`NavBuffer`] keeps, for a bounded time, one stream per kind of
//! navigation: position fixes, depth, attitude, DVL altitude and DVL
//! velocity. They arrive from different sensors at different rates, so each
//! is interpolated on its own at the ping's UTC time:
//! * position linearly in UTM (a metric frame; over the second between two
//!   fixes the projection's curvature is far below a millimetre),
//! * depth, altitude and velocity linearly,
//! * attitude as a quaternion with SLERP, so heading 359° → 1° passes
//!   through north and roll/pitch are interpolated consistently with it.
//!
//! A ping further than `max_extrapolation_s` outside a stream's samples, or
//! between two samples further apart than `max_nav_gap_s`, gets a typed
//! [`NoNav`] reason instead of a guessed pose. Position, depth and attitude
//! are required; altitude and velocity are optional (NaN / `None`).
//!
//! Attitude convention (as [`crate::sounding::VehiclePose`]): the rotation
//! from the vehicle frame (x forward, y starboard, z down) to north-east-down
//! is `Rz(heading) · Ry(pitch) · Rx(roll)`; roll positive starboard down,
//! pitch positive bow up, heading clockwise from true north.

use crate::geodesy::{GeodesyError, Utm, UtmZone};
use crate::sounding::VehiclePose;
use seafuse_config::GeorefConfig;
use std::collections::VecDeque;
use std::f64::consts::TAU;
use std::fmt;

const NS_PER_S: f64 = 1e9;
/// Cap on samples per stream whatever the history length, unless raised
/// with [`NavBuffer::hold_samples`]: a 100 Hz attitude stream over a
/// minute fits; a flood cannot exhaust memory.
pub const MAX_SAMPLES: usize = 16_384;

/// A unit quaternion `w + xi + yj + zk`, body (vehicle) to NED.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attitude {
    pub w: f64,
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Attitude {
    /// From roll, pitch, heading in radians (`Rz(h)·Ry(p)·Rx(r)`).
    pub fn from_euler(roll: f64, pitch: f64, heading: f64) -> Self {
        let (sr, cr) = (roll * 0.5).sin_cos();
        let (sp, cp) = (pitch * 0.5).sin_cos();
        let (sh, ch) = (heading * 0.5).sin_cos();
        Self {
            w: cr * cp * ch + sr * sp * sh,
            x: sr * cp * ch - cr * sp * sh,
            y: cr * sp * ch + sr * cp * sh,
            z: cr * cp * sh - sr * sp * ch,
        }
    }

    /// `(roll, pitch, heading)` radians, heading in `[0, 2π)`.
    pub fn to_euler(&self) -> (f64, f64, f64) {
        let Self { w, x, y, z } = *self;
        let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
        let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
        let heading = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z)).rem_euclid(TAU);
        // rem_euclid can return TAU itself for tiny negative inputs.
        (roll, pitch, if heading >= TAU { 0.0 } else { heading })
    }

    /// Rotation matrix, vehicle frame to NED, row-major.
    pub fn matrix(&self) -> [[f64; 3]; 3] {
        let Self { w, x, y, z } = *self;
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ]
    }

    fn dot(&self, o: &Self) -> f64 {
        self.w * o.w + self.x * o.x + self.y * o.y + self.z * o.z
    }

    fn normalized(self) -> Self {
        let n = self.dot(&self).sqrt();
        if n > 0.0 && n.is_finite() {
            Self { w: self.w / n, x: self.x / n, y: self.y / n, z: self.z / n }
        } else {
            Self { w: 1.0, x: 0.0, y: 0.0, z: 0.0 }
        }
    }

    /// Spherical linear interpolation along the shorter arc; `u` outside
    /// 0..1 extrapolates along the same great circle.
    pub fn slerp(&self, other: &Self, u: f64) -> Self {
        let mut b = *other;
        let mut d = self.dot(&b);
        // q and -q are the same rotation: take the shorter way round.
        if d < 0.0 {
            b = Self { w: -b.w, x: -b.x, y: -b.y, z: -b.z };
            d = -d;
        }
        // sin θ from the component of b orthogonal to a: accurate for the
        // small angles between successive attitude samples, where acos(d)
        // would lose half the digits.
        let o = [b.w - d * self.w, b.x - d * self.x, b.y - d * self.y, b.z - d * self.z];
        let sin_theta = o.iter().map(|v| v * v).sum::<f64>().sqrt();
        let (ka, kb) = if sin_theta < 1e-12 {
            (1.0 - u, u)
        } else {
            let theta = sin_theta.atan2(d);
            (((1.0 - u) * theta).sin() / sin_theta, (u * theta).sin() / sin_theta)
        };
        Self {
            w: ka * self.w + kb * b.w,
            x: ka * self.x + kb * b.x,
            y: ka * self.y + kb * b.y,
            z: ka * self.z + kb * b.z,
        }
        .normalized()
    }
}

/// Which navigation stream a [`NoNav`] refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NavStream {
    Position,
    Depth,
    Attitude,
    Altitude,
    Velocity,
}

impl fmt::Display for NavStream {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            NavStream::Position => "position",
            NavStream::Depth => "depth",
            NavStream::Attitude => "attitude",
            NavStream::Altitude => "altitude",
            NavStream::Velocity => "velocity",
        })
    }
}

/// Why a ping has no pose: it is kept raw and counted as `no_nav`.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum NoNav {
    #[error("no {0} samples yet")]
    Empty(NavStream),
    #[error("{stream}: ping is {by_s:.3} s before the first sample (limit {limit_s} s)")]
    BeforeFirst { stream: NavStream, by_s: f64, limit_s: f64 },
    #[error("{stream}: ping is {by_s:.3} s past the last sample (limit {limit_s} s)")]
    PastLast { stream: NavStream, by_s: f64, limit_s: f64 },
    #[error("{stream}: gap of {gap_s:.3} s between samples around the ping (limit {limit_s} s)")]
    Gap { stream: NavStream, gap_s: f64, limit_s: f64 },
}

/// Bad navigation input (not a ping without pose).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    #[error("{stream} sample at {time_utc_ns} ns has a non-finite value")]
    NotFinite { stream: NavStream, time_utc_ns: i64 },
    #[error("position fix: {0}")]
    Geodesy(#[from] GeodesyError),
    #[error("a grid fix needs the UTM zone fixed in the config (georef.utm_zone)")]
    NoZone,
}

trait Lerp: Copy {
    fn lerp(&self, other: &Self, u: f64) -> Self;
}
impl Lerp for f64 {
    fn lerp(&self, o: &Self, u: f64) -> Self {
        self + (o - self) * u
    }
}
impl<const N: usize> Lerp for [f64; N] {
    fn lerp(&self, o: &Self, u: f64) -> Self {
        std::array::from_fn(|i| self[i] + (o[i] - self[i]) * u)
    }
}
impl Lerp for Attitude {
    fn lerp(&self, o: &Self, u: f64) -> Self {
        self.slerp(o, u)
    }
}

#[derive(Debug, Clone)]
struct Stream<T> {
    kind: NavStream,
    samples: VecDeque<(i64, T)>,
}

impl<T: Lerp> Stream<T> {
    fn new(kind: NavStream) -> Self {
        Self { kind, samples: VecDeque::new() }
    }

    fn push(&mut self, t: i64, v: T, history_ns: i64, cap: usize) {
        match self.samples.back() {
            Some(&(last, _)) if t <= last => {
                // Late or repeated sample: keep time order; a repeat replaces.
                let i = self.samples.partition_point(|&(s, _)| s < t);
                match self.samples.get_mut(i) {
                    Some(slot) if slot.0 == t => slot.1 = v,
                    _ => self.samples.insert(i, (t, v)),
                }
            }
            _ => self.samples.push_back((t, v)),
        }
        let newest = self.samples.back().map_or(t, |s| s.0);
        while self.samples.len() > 2 {
            let old = self.samples.front().is_some_and(|f| newest.saturating_sub(f.0) > history_ns);
            if old || self.samples.len() > cap {
                self.samples.pop_front();
            } else {
                break;
            }
        }
    }

    fn at(&self, t: i64, max_extrap_ns: i64, max_gap_ns: i64) -> Result<T, NoNav> {
        let kind = self.kind;
        let s = |ns: i64| ns as f64 / NS_PER_S;
        let (Some(&(t_first, v_first)), Some(&(t_last, v_last))) =
            (self.samples.front(), self.samples.back())
        else {
            return Err(NoNav::Empty(kind));
        };
        let limit_s = s(max_extrap_ns);
        let pair = |i: usize| -> Option<((i64, T), (i64, T))> {
            Some((*self.samples.get(i)?, *self.samples.get(i + 1)?))
        };
        let interp = |(ta, va): (i64, T), (tb, vb): (i64, T)| -> T {
            let span = tb.saturating_sub(ta);
            if span <= 0 { vb } else { va.lerp(&vb, t.saturating_sub(ta) as f64 / span as f64) }
        };
        if t > t_last {
            let by = t.saturating_sub(t_last);
            if by > max_extrap_ns {
                return Err(NoNav::PastLast { stream: kind, by_s: s(by), limit_s });
            }
            return Ok(match pair(self.samples.len().saturating_sub(2)) {
                Some((a, b)) if b.0.saturating_sub(a.0) <= max_gap_ns => interp(a, b),
                _ => v_last,
            });
        }
        if t < t_first {
            let by = t_first.saturating_sub(t);
            if by > max_extrap_ns {
                return Err(NoNav::BeforeFirst { stream: kind, by_s: s(by), limit_s });
            }
            return Ok(match pair(0) {
                Some((a, b)) if b.0.saturating_sub(a.0) <= max_gap_ns => interp(a, b),
                _ => v_first,
            });
        }
        // First sample at or after t; t_first <= t <= t_last so it exists.
        let i = self.samples.partition_point(|&(st, _)| st < t);
        match (i.checked_sub(1).and_then(|j| self.samples.get(j)), self.samples.get(i)) {
            (_, Some(&(tb, vb))) if tb == t => Ok(vb),
            (Some(&a), Some(&b)) => {
                let gap = b.0.saturating_sub(a.0);
                if gap > max_gap_ns {
                    Err(NoNav::Gap { stream: kind, gap_s: s(gap), limit_s: s(max_gap_ns) })
                } else {
                    Ok(interp(a, b))
                }
            }
            _ => Ok(v_last),
        }
    }
}

/// The interpolated navigation at one UTC time, for the INS reference point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavPose {
    pub time_utc_ns: i64,
    pub zone: UtmZone,
    /// UTM of the INS reference point, metres.
    pub easting: f64,
    pub northing: f64,
    /// Depth of the INS reference point, metres, positive down.
    pub depth: f64,
    pub attitude: Attitude,
    /// DVL altitude above the seabed, metres; NaN when unknown.
    pub altitude: f64,
    /// DVL velocity in the vehicle frame `[forward, starboard, down]`, m/s.
    pub velocity: Option<[f64; 3]>,
}

impl NavPose {
    /// Roll, pitch, heading and position as the shared [`VehiclePose`]
    /// (position still of the INS point; see `georef` for the vehicle
    /// reference point).
    pub fn vehicle_pose(&self) -> VehiclePose {
        let (roll, pitch, heading) = self.attitude.to_euler();
        VehiclePose {
            easting: self.easting,
            northing: self.northing,
            depth: self.depth,
            altitude: self.altitude,
            roll,
            pitch,
            heading,
        }
    }
}

/// One navigation message with whatever it carries (an INS solution
/// usually has all of position, depth and attitude).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NavSample {
    pub time_utc_ns: i64,
    /// `(lat_deg, lon_deg)` WGS84.
    pub lat_lon_deg: Option<(f64, f64)>,
    /// `(easting, northing)` already in the configured UTM zone.
    pub grid: Option<(f64, f64)>,
    /// Depth, metres, positive down.
    pub depth: Option<f64>,
    /// `(roll, pitch, heading)` radians.
    pub attitude: Option<(f64, f64, f64)>,
    pub altitude: Option<f64>,
    pub velocity: Option<[f64; 3]>,
}

/// Bounded, time-ordered navigation history with per-stream interpolation.
#[derive(Debug, Clone)]
pub struct NavBuffer {
    utm: Option<Utm>,
    max_extrap_ns: i64,
    max_gap_ns: i64,
    history_ns: i64,
    sample_cap: usize,
    position: Stream<[f64; 2]>,
    depth: Stream<f64>,
    attitude: Stream<Attitude>,
    altitude: Stream<f64>,
    velocity: Stream<[f64; 3]>,
}

fn finite(stream: NavStream, t: i64, vals: &[f64]) -> Result<(), PoseError> {
    if vals.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(PoseError::NotFinite { stream, time_utc_ns: t })
    }
}

impl NavBuffer {
    pub fn new(cfg: &GeorefConfig) -> Result<Self, PoseError> {
        let utm = match cfg.utm_zone {
            0 => None,
            z => Some(Utm::new(UtmZone::new(z, !cfg.utm_south)?)),
        };
        let ns = |s: f64| (s * NS_PER_S).round() as i64;
        Ok(Self {
            utm,
            max_extrap_ns: ns(cfg.max_extrapolation_s),
            max_gap_ns: ns(cfg.max_nav_gap_s),
            history_ns: ns(cfg.nav_history_s),
            sample_cap: MAX_SAMPLES,
            position: Stream::new(NavStream::Position),
            depth: Stream::new(NavStream::Depth),
            attitude: Stream::new(NavStream::Attitude),
            altitude: Stream::new(NavStream::Altitude),
            velocity: Stream::new(NavStream::Velocity),
        })
    }

    /// Holds up to `cap` samples per stream (never fewer than
    /// [`MAX_SAMPLES`]). A whole recording fed navigation first needs every
    /// fix until the sonar comes; its caller bounds `cap` by what its files
    /// can hold, so memory still follows the input, never a count in it.
    pub fn hold_samples(&mut self, cap: usize) {
        self.sample_cap = cap.max(MAX_SAMPLES);
    }

    /// The projection: fixed in the config, or from the first fix.
    pub fn utm(&self) -> Option<&Utm> {
        self.utm.as_ref()
    }

    /// A WGS84 position fix; the first one picks the zone when not fixed.
    pub fn push_fix(
        &mut self,
        time_utc_ns: i64,
        lat_deg: f64,
        lon_deg: f64,
    ) -> Result<(), PoseError> {
        let utm = match &self.utm {
            Some(u) => u,
            None => self.utm.insert(Utm::for_position(lat_deg, lon_deg)?),
        };
        let p = utm.forward(lat_deg, lon_deg)?;
        self.position.push(time_utc_ns, [p.easting, p.northing], self.history_ns, self.sample_cap);
        Ok(())
    }

    /// A fix already in the configured UTM zone.
    pub fn push_grid_fix(
        &mut self,
        time_utc_ns: i64,
        easting: f64,
        northing: f64,
    ) -> Result<(), PoseError> {
        finite(NavStream::Position, time_utc_ns, &[easting, northing])?;
        if self.utm.is_none() {
            return Err(PoseError::NoZone);
        }
        self.position.push(time_utc_ns, [easting, northing], self.history_ns, self.sample_cap);
        Ok(())
    }

    pub fn push_depth(&mut self, time_utc_ns: i64, depth: f64) -> Result<(), PoseError> {
        finite(NavStream::Depth, time_utc_ns, &[depth])?;
        self.depth.push(time_utc_ns, depth, self.history_ns, self.sample_cap);
        Ok(())
    }

    /// Roll, pitch, heading in radians.
    pub fn push_attitude(
        &mut self,
        time_utc_ns: i64,
        roll: f64,
        pitch: f64,
        heading: f64,
    ) -> Result<(), PoseError> {
        finite(NavStream::Attitude, time_utc_ns, &[roll, pitch, heading])?;
        self.attitude.push(
            time_utc_ns,
            Attitude::from_euler(roll, pitch, heading),
            self.history_ns,
            self.sample_cap,
        );
        Ok(())
    }

    pub fn push_altitude(&mut self, time_utc_ns: i64, altitude: f64) -> Result<(), PoseError> {
        finite(NavStream::Altitude, time_utc_ns, &[altitude])?;
        self.altitude.push(time_utc_ns, altitude, self.history_ns, self.sample_cap);
        Ok(())
    }

    /// DVL velocity `[forward, starboard, down]` m/s in the vehicle frame.
    pub fn push_velocity(&mut self, time_utc_ns: i64, velocity: [f64; 3]) -> Result<(), PoseError> {
        finite(NavStream::Velocity, time_utc_ns, &velocity)?;
        self.velocity.push(time_utc_ns, velocity, self.history_ns, self.sample_cap);
        Ok(())
    }

    /// Splits a combined message into its streams.
    pub fn push(&mut self, s: &NavSample) -> Result<(), PoseError> {
        let t = s.time_utc_ns;
        if let Some((lat, lon)) = s.lat_lon_deg {
            self.push_fix(t, lat, lon)?;
        }
        if let Some((e, n)) = s.grid {
            self.push_grid_fix(t, e, n)?;
        }
        if let Some(d) = s.depth {
            self.push_depth(t, d)?;
        }
        if let Some((r, p, h)) = s.attitude {
            self.push_attitude(t, r, p, h)?;
        }
        if let Some(a) = s.altitude {
            self.push_altitude(t, a)?;
        }
        if let Some(v) = s.velocity {
            self.push_velocity(t, v)?;
        }
        Ok(())
    }

    /// The pose at `time_utc_ns`, or why there is none.
    pub fn pose_at(&self, time_utc_ns: i64) -> Result<NavPose, NoNav> {
        let (x, g) = (self.max_extrap_ns, self.max_gap_ns);
        let zone = self.utm.as_ref().map(Utm::zone).ok_or(NoNav::Empty(NavStream::Position))?;
        let [easting, northing] = self.position.at(time_utc_ns, x, g)?;
        let depth = self.depth.at(time_utc_ns, x, g)?;
        let attitude = self.attitude.at(time_utc_ns, x, g)?;
        let altitude = self.altitude.at(time_utc_ns, x, g).unwrap_or(f64::NAN);
        let velocity = self.velocity.at(time_utc_ns, x, g).ok();
        Ok(NavPose { time_utc_ns, zone, easting, northing, depth, attitude, altitude, velocity })
    }

    /// Time of the newest sample of each required stream; pings later than
    /// the oldest of these plus `max_extrapolation_s` cannot be posed yet,
    /// which a live pipeline uses to decide how long to hold a ping.
    pub fn newest_complete_ns(&self) -> Option<i64> {
        let p = self.position.samples.back()?.0;
        let d = self.depth.samples.back()?.0;
        let a = self.attitude.samples.back()?.0;
        Some(p.min(d).min(a))
    }
}
