//! The frame tree on `/tf` and the vehicle track on `/nav/track`, derived
//! from the poses as they are logged, so that Foxglove draws everything in
//! one tree whose local frames keep coordinates small (its 3D view draws
//! in 32-bit floats: at a northing of 4×10⁶ m a UTM coordinate is only
//! good to 0.25 m).
//!
//! Frames: `utm_<zone><N|S>` (the grid) → `mission` (east-north-up, at the
//! first logged pose rounded to whole metres, on the sea surface) →
//! `vehicle` (forward-left-up, at the navigated position) → `sonar` (the
//! configured mounting, `georef.sonar`). Every `/tf` message carries all
//! three transforms, so each file of a rotated log stands on its own.

use crate::encode::{PoseRecord, Quaternion, Time, Vector3, utm_frame};
use serde::Serialize;

pub const TF_TOPIC: &str = "/tf";
pub const TRACK_TOPIC: &str = "/nav/track";
pub use crate::encode::{MISSION_FRAME, SONAR_FRAME, VEHICLE_FRAME};

/// Data time between two points of the track, ns.
const TRACK_SPACING_NS: i64 = 1_000_000_000;
/// Data time between two `/nav/track` messages, ns.
const TRACK_PERIOD_NS: i64 = 10_000_000_000;
/// Points the track keeps; past it every other one is dropped, so a long
/// dive's track keeps its whole extent at half the density.
const TRACK_MAX_POINTS: usize = 4096;

/// Where the sonar sits on the vehicle, as `georef.sonar` gives it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SonarMount {
    /// Metres `[forward, starboard, down]` from the vehicle reference point.
    pub lever_arm_m: [f64; 3],
    /// Degrees, in the vehicle's forward-starboard-down frame.
    pub roll_deg: f64,
    pub pitch_deg: f64,
    pub yaw_deg: f64,
}

/// The origin of the mission frame on the grid: the first pose's
/// position rounded to whole metres.
pub fn mission_origin(easting: f64, northing: f64) -> [f64; 2] {
    let round = |v: f64| if v.is_finite() { v.round() } else { 0.0 };
    [round(easting), round(northing)]
}

#[derive(Serialize)]
struct FrameTransform<'a> {
    timestamp: Time,
    parent_frame_id: &'a str,
    child_frame_id: &'a str,
    translation: Vector3,
    rotation: Quaternion,
}

#[derive(Serialize)]
struct FrameTransforms<'a> {
    transforms: [FrameTransform<'a>; 3],
}

#[derive(Clone, Copy, Serialize)]
struct TrackPose {
    position: Vector3,
    orientation: Quaternion,
}

#[derive(Serialize)]
struct PosesInFrame<'a> {
    timestamp: Time,
    frame_id: &'a str,
    poses: &'a [TrackPose],
}

/// The tree's state across poses: the mission origin, the track so far.
#[derive(Debug, Default)]
pub(crate) struct FrameTree {
    pub sonar: SonarMount,
    /// The zone and the origin in it; a pose in another zone starts anew.
    mission: Option<(i8, [f64; 2])>,
    track: Vec<TrackPoseRecord>,
    last_track_point_ns: Option<i64>,
    last_track_message_ns: Option<i64>,
    utm: String,
}

#[derive(Debug, Clone, Copy)]
struct TrackPoseRecord {
    position: [f64; 3],
    orientation: [f64; 4],
}

fn finite(v: f64) -> f64 {
    if v.is_finite() { v } else { 0.0 }
}

impl FrameTree {
    /// The mission origin on the grid of `zone`, set by the first pose.
    pub fn origin(&mut self, zone: i8, easting: f64, northing: f64) -> [f64; 2] {
        match self.mission {
            Some((z, o)) if z == zone => o,
            _ => {
                let o = mission_origin(easting, northing);
                self.mission = Some((zone, o));
                self.track.clear();
                o
            }
        }
    }

    /// The mission frame's zone and origin, once a pose has set them.
    pub fn mission(&self) -> Option<(i8, [f64; 2])> {
        self.mission
    }

    /// The `/tf` message for a pose, and the `/nav/track` message when
    /// one is due.
    pub fn on_pose(
        &mut self,
        rec: &PoseRecord,
        tf: &mut Vec<u8>,
        track: &mut Vec<u8>,
    ) -> Result<bool, serde_json::Error> {
        let p = &rec.pose;
        let o = self.origin(rec.utm_zone, p.easting, p.northing);
        utm_frame(rec.utm_zone, &mut self.utm);
        let t = Time::from_ns(rec.time_utc_ns);
        let position = Vector3 {
            x: finite(p.easting - o[0]),
            y: finite(p.northing - o[1]),
            z: finite(-p.depth),
        };
        let orientation = Quaternion::from_attitude(p.roll, p.pitch, p.heading);
        let s = &self.sonar;
        let msg = FrameTransforms {
            transforms: [
                FrameTransform {
                    timestamp: t,
                    parent_frame_id: &self.utm,
                    child_frame_id: MISSION_FRAME,
                    translation: Vector3 { x: o[0], y: o[1], z: 0.0 },
                    rotation: Quaternion::IDENTITY,
                },
                FrameTransform {
                    timestamp: t,
                    parent_frame_id: MISSION_FRAME,
                    child_frame_id: VEHICLE_FRAME,
                    translation: position,
                    rotation: orientation,
                },
                FrameTransform {
                    timestamp: t,
                    parent_frame_id: VEHICLE_FRAME,
                    child_frame_id: SONAR_FRAME,
                    // forward-starboard-down to forward-left-up
                    translation: Vector3 {
                        x: s.lever_arm_m[0],
                        y: -s.lever_arm_m[1],
                        z: -s.lever_arm_m[2],
                    },
                    rotation: Quaternion::from_attitude(
                        s.roll_deg.to_radians(),
                        s.pitch_deg.to_radians(),
                        std::f64::consts::FRAC_PI_2 + s.yaw_deg.to_radians(),
                    ),
                },
            ],
        };
        tf.clear();
        serde_json::to_writer(&mut *tf, &msg)?;
        let ns = rec.time_utc_ns;
        if self.last_track_point_ns.is_none_or(|l| ns.saturating_sub(l) >= TRACK_SPACING_NS) {
            self.last_track_point_ns = Some(ns);
            if self.track.len() >= TRACK_MAX_POINTS {
                let kept: Vec<_> = self.track.iter().copied().step_by(2).collect();
                self.track = kept;
            }
            let q = orientation;
            self.track.push(TrackPoseRecord {
                position: [position.x, position.y, position.z],
                orientation: [q.x, q.y, q.z, q.w],
            });
        }
        let due =
            self.last_track_message_ns.is_none_or(|l| ns.saturating_sub(l) >= TRACK_PERIOD_NS);
        if !due {
            return Ok(false);
        }
        self.last_track_message_ns = Some(ns);
        let poses: Vec<TrackPose> = self
            .track
            .iter()
            .map(|r| TrackPose {
                position: Vector3 { x: r.position[0], y: r.position[1], z: r.position[2] },
                orientation: Quaternion {
                    x: r.orientation[0],
                    y: r.orientation[1],
                    z: r.orientation[2],
                    w: r.orientation[3],
                },
            })
            .collect();
        track.clear();
        serde_json::to_writer(
            &mut *track,
            &PosesInFrame { timestamp: t, frame_id: MISSION_FRAME, poses: &poses },
        )?;
        Ok(true)
    }
}
