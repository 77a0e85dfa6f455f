//! What the tracker says at each attempt: the [`Update`], which is also the
//! `/registration/correction` message (schema `seafuse.RegistrationUpdate`),
//! written and read back as this one type.
//!
//! The message is every field but `seconds` (the update's host compute
//! time, logged apart on `/registration/timing` so the correction topic of
//! two replays is identical). Reading accepts what the service writes and
//! what older logs lack: no `drift_mps` is no drift, no
//! `max_extrapolation_s` is no limit, and a rejected attempt may carry no
//! transform (it is never applied; read as identity).

use crate::transform::{self, IDENTITY, Mat4};
use serde::{Deserialize, Deserializer, Serialize};

/// The contract's axis names, in covariance order.
pub const AXES: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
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
/// `/registration/correction`. Read a message with [`Update::from_json`],
/// which also holds the one rule across two fields (an accepted update
/// carries its transform).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Update {
    pub time_utc_ns: i64,
    /// State after this update.
    pub state: TrackState,
    #[serde(default)]
    pub accepted: bool,
    /// Why it was rejected or not attempted (`None` when accepted).
    #[serde(default)]
    pub reason: Option<String>,
    /// Raw → corrected (easting, northing, z up, on the UTM grid). The
    /// applied correction when accepted; the candidate when rejected; the
    /// held one when not attempted. Written flat, row by row.
    #[serde(
        serialize_with = "transform::flat::serialize",
        deserialize_with = "read::transform",
        default = "identity"
    )]
    pub transform: Mat4,
    /// Row-major 6×6, order tx ty tz rx ry rz (metres, radians; rotations
    /// about `centre_utm`).
    #[serde(default, deserialize_with = "read::numbers")]
    pub covariance: Vec<f64>,
    #[serde(default, deserialize_with = "read::number")]
    pub fitness: f64,
    #[serde(default, deserialize_with = "read::number")]
    pub inlier_rmse: f64,
    #[serde(default)]
    pub correspondences: usize,
    /// Directions left at their last value (geometry does not constrain them).
    #[serde(default)]
    pub degenerate: Vec<String>,
    #[serde(default)]
    pub soundings_in_map: usize,
    /// Map soundings over the model footprint.
    #[serde(default)]
    pub overlap: usize,
    /// Compute time of the registration, seconds (the only host-time
    /// value): not in the message (`/registration/timing` has it), 0 read back.
    #[serde(skip)]
    pub seconds: f64,
    #[serde(default)]
    pub kind: UpdateKind,
    /// Mahalanobis distance of the change from the last accepted correction.
    #[serde(default)]
    pub jump_sigma: Option<f64>,
    /// Point the rotations and covariance refer to (easting, northing, z up).
    #[serde(default, deserialize_with = "read::point")]
    pub centre_utm: [f64; 3],
    /// Estimated drift of the correction, m/s (easting, northing, up): a
    /// sounding `dt` seconds after this update is corrected by `transform`
    /// shifted by `drift_mps · dt` (see [`super::timeline::carried_forward`]).
    #[serde(default, deserialize_with = "read::drift")]
    pub drift_mps: [f64; 3],
    /// How far ahead `drift_mps` is carried: a sounding more than this
    /// after the update takes the correction as it stood then.
    #[serde(default = "unbounded", deserialize_with = "read::max_extrapolation")]
    pub max_extrapolation_s: f64,
}

fn identity() -> Mat4 {
    IDENTITY
}

fn unbounded() -> f64 {
    f64::INFINITY
}

/// Why a `/registration/correction` message does not read as an [`Update`].
#[derive(Debug, thiserror::Error)]
pub enum CorrectionError {
    /// A field missing, of the wrong type or out of range (the message
    /// names the field).
    #[error("{0}")]
    Field(#[from] serde_json::Error),
    /// An accepted update is applied, so it must say what it applies.
    #[error("transform: expected 16 numbers (row-major 4x4)")]
    NoTransform,
}

impl Update {
    /// Reads one message as written by
    /// `seafuse_log::LogWriter::write_registration_update`.
    pub fn from_json(v: &serde_json::Value) -> Result<Update, CorrectionError> {
        // The one rule across two fields: a transform that is not 16
        // numbers reads as identity, which only a rejected attempt may carry.
        let accepted = v.get("accepted").and_then(serde_json::Value::as_bool).unwrap_or(false);
        let has_transform =
            v.get("transform").and_then(serde_json::Value::as_array).is_some_and(|t| t.len() == 16);
        if accepted && !has_transform {
            return Err(CorrectionError::NoTransform);
        }
        Ok(Update::deserialize(v)?)
    }
}

/// Field readers: each error names its field. A number the service wrote
/// as `null` was not finite (JSON has no NaN); where a field's value is
/// only reported, it reads back as NaN.
mod read {
    use super::{Deserialize, Deserializer, IDENTITY, Mat4};
    use serde::de::Error;
    use serde_json::Value;

    /// 16 finite numbers; anything else is no transform (identity, see
    /// [`super::Update::from_json`]).
    pub fn transform<'de, D: Deserializer<'de>>(d: D) -> Result<Mat4, D::Error> {
        let v = Value::deserialize(d)?;
        let Some(t) = v.as_array().filter(|t| t.len() == 16) else { return Ok(IDENTITY) };
        let mut m = IDENTITY;
        for (k, x) in t.iter().enumerate() {
            let x = x.as_f64().filter(|x| x.is_finite()).ok_or_else(|| {
                D::Error::custom(format_args!("transform[{k}]: not a finite number"))
            })?;
            if let Some(cell) = m.get_mut(k / 4).and_then(|r| r.get_mut(k % 4)) {
                *cell = x;
            }
        }
        Ok(m)
    }

    /// No drift when absent or `null`; else 3 finite numbers.
    pub fn drift<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
        let v = Value::deserialize(d)?;
        let mut out = [0.0; 3];
        if v.is_null() {
            return Ok(out);
        }
        let v = v
            .as_array()
            .filter(|v| v.len() == 3)
            .ok_or_else(|| D::Error::custom("drift_mps: expected 3 numbers"))?;
        for (k, (x, o)) in v.iter().zip(&mut out).enumerate() {
            *o = x.as_f64().filter(|x| x.is_finite()).ok_or_else(|| {
                D::Error::custom(format_args!("drift_mps[{k}]: not a finite number"))
            })?;
        }
        Ok(out)
    }

    /// No limit when absent or `null`; else seconds, at least 0.
    pub fn max_extrapolation<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        match Option::<Value>::deserialize(d)? {
            None | Some(Value::Null) => Ok(f64::INFINITY),
            Some(x) => x.as_f64().filter(|x| *x >= 0.0).ok_or_else(|| {
                D::Error::custom("max_extrapolation_s: expected a number of seconds >= 0")
            }),
        }
    }

    /// A reported number (`null`: NaN).
    pub fn number<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }

    /// Reported numbers (`null`: NaN).
    pub fn numbers<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        let v = Vec::<Option<f64>>::deserialize(d)?;
        Ok(v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect())
    }

    /// A reported point (`null` coordinates: NaN).
    pub fn point<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
        let v = <[Option<f64>; 3]>::deserialize(d)?;
        Ok(v.map(|x| x.unwrap_or(f64::NAN)))
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reading_names_what_is_wrong_and_fills_what_older_logs_lack() {
        let t = [1.0, 0.0, 0.0, 2.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let v = serde_json::json!({"time_utc_ns": 5, "state": "tracking", "accepted": true,
            "transform": t, "drift_mps": null});
        let u = Update::from_json(&v).unwrap();
        assert_eq!(u.transform[0][3], 2.0);
        assert_eq!((u.drift_mps, u.max_extrapolation_s), ([0.0; 3], f64::INFINITY));
        assert_eq!(u.kind, UpdateKind::None);
        let no_transform = serde_json::json!({"time_utc_ns": 5, "state": "lost", "accepted": true});
        assert!(matches!(Update::from_json(&no_transform), Err(CorrectionError::NoTransform)));
        let mut bad = v.clone();
        bad["transform"][4] = serde_json::Value::Null;
        let e = Update::from_json(&bad).unwrap_err().to_string();
        assert!(e.contains("transform[4]"), "{e}");
        let mut bad = v.clone();
        bad["state"] = "drifting".into();
        assert!(matches!(Update::from_json(&bad), Err(CorrectionError::Field(_))));
        let mut bad = v;
        bad["max_extrapolation_s"] = (-1.0).into();
        let e = Update::from_json(&bad).unwrap_err().to_string();
        assert!(e.contains("max_extrapolation_s"), "{e}");
    }
}
