//! What the tracker says at each attempt: the [`Update`], published on
//! `/registration/correction` (schema `seafuse.RegistrationUpdate`), and its
//! running [`TrackerCounts`].

use crate::transform::Mat4;
use serde::Serialize;

/// The contract's axis names, in covariance order.
pub const AXES: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TrackState {
    Searching,
    Tracking,
    Lost,
}

impl TrackState {
    pub fn name(self) -> &'static str {
        match self {
            TrackState::Searching => "searching",
            TrackState::Tracking => "tracking",
            TrackState::Lost => "lost",
        }
    }
}

impl std::fmt::Display for TrackState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What an attempt ran.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum UpdateKind {
    /// A cold registration (a search of the model).
    Acquire,
    /// A warm refinement from the prediction.
    Refine,
    /// Not attempted.
    #[default]
    None,
}

impl UpdateKind {
    pub fn name(self) -> &'static str {
        match self {
            UpdateKind::Acquire => "acquire",
            UpdateKind::Refine => "refine",
            UpdateKind::None => "none",
        }
    }
}

impl std::fmt::Display for UpdateKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One update attempt (or a periodic "not attempted"), as published on
/// `/registration/correction`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Update {
    pub time_utc_ns: i64,
    /// State after this update.
    pub state: TrackState,
    pub accepted: bool,
    /// Why it was rejected or not attempted (`None` when accepted).
    pub reason: Option<String>,
    /// Raw → corrected (easting, northing, z up, on the UTM grid). The
    /// applied correction when accepted; the candidate when rejected; the
    /// held one when not attempted. Written flat, row by row.
    #[serde(serialize_with = "crate::transform::flat::serialize")]
    pub transform: Mat4,
    /// Row-major 6×6, order tx ty tz rx ry rz (metres, radians; rotations
    /// about `centre_utm`).
    pub covariance: Vec<f64>,
    pub fitness: f64,
    pub inlier_rmse: f64,
    pub correspondences: usize,
    /// Directions left at their last value (geometry does not constrain them).
    pub degenerate: Vec<String>,
    pub soundings_in_map: usize,
    /// Map soundings over the model footprint.
    pub overlap: usize,
    /// Compute time of the registration, seconds (the only host-time value).
    pub seconds: f64,
    pub kind: UpdateKind,
    /// Mahalanobis distance of the change from the last accepted correction.
    pub jump_sigma: Option<f64>,
    /// Point the rotations and covariance refer to (easting, northing, z up).
    pub centre_utm: [f64; 3],
    /// Estimated drift of the correction, m/s (easting, northing, up): a
    /// sounding `dt` seconds after this update is corrected by `transform`
    /// shifted by `drift_mps · dt` (see [`super::tracker::carried_forward`]).
    pub drift_mps: [f64; 3],
    /// How far ahead `drift_mps` is carried: a sounding more than this
    /// after the update takes the correction as it stood then.
    pub max_extrapolation_s: f64,
}

/// Running counts for health.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct TrackerCounts {
    pub attempts: u64,
    pub accepted: u64,
    pub rejected_quality: u64,
    pub rejected_jump: u64,
    /// Acquisitions from an untrusted prediction held back until the next
    /// attempt finds the same answer: not applied, and not a jump.
    pub unconfirmed: u64,
    pub failed: u64,
    pub acquisitions: u64,
    pub losses: u64,
    pub swaths: u64,
    pub soundings: u64,
}

impl TrackerCounts {
    pub fn rejected(&self) -> u64 {
        self.rejected_quality + self.rejected_jump + self.unconfirmed + self.failed
    }
}
