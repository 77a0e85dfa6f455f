//! The photogrammetry model once, on `/model/points`, as a
//! `foxglove.PointCloud` of f32 points in its own `model` frame, and
//! `/model/tf` placing that frame in `mission`, so that Foxglove overlays
//! the model on the soundings without the 0.25 m quantisation of UTM
//! coordinates in 32-bit floats.
//!
//! The `model` frame sits at the model's bounding-box centre (rounded to
//! whole model units) with the placement's rotation; the placement's scale
//! is applied to the points. Both messages carry the time of the first
//! pose and wait for it (the mission frame is set by that pose), so the
//! dive and its replay log the same two messages whenever the model was
//! read.

use crate::encode::{
    FLOAT32, FRAME_TRANSFORMS, MISSION_FRAME, POINT_CLOUD, Quaternion, Time, UINT8, Vector3,
    base64_encode,
};
use crate::writer::{LogError, LogWriter};
use serde::Serialize;

pub use crate::encode::{MAX_MODEL_POINTS, ModelRecord};

pub const MODEL_TOPIC: &str = "/model/points";
pub const MODEL_TF_TOPIC: &str = "/model/tf";
pub const MODEL_FRAME: &str = "model";

#[derive(Serialize)]
struct Field {
    name: &'static str,
    offset: u32,
    #[serde(rename = "type")]
    kind: u8,
}

#[derive(Serialize)]
struct Transform {
    timestamp: Time,
    parent_frame_id: &'static str,
    child_frame_id: &'static str,
    translation: Vector3,
    rotation: Quaternion,
}

#[derive(Serialize)]
struct Transforms {
    transforms: [Transform; 1],
}

#[derive(Serialize)]
struct Pose {
    position: Vector3,
    orientation: Quaternion,
}

#[derive(Serialize)]
struct Summary {
    model_points: usize,
    stride: usize,
    points: usize,
}

/// Serialized straight into the message buffer: the base64 text (about
/// 22 MB at the most) is borrowed, not copied into a JSON tree.
#[derive(Serialize)]
struct Cloud<'a> {
    timestamp: Time,
    frame_id: &'static str,
    pose: Pose,
    point_stride: u32,
    fields: &'a [Field],
    data: &'a str,
    seafuse_model: Summary,
}

impl LogWriter {
    /// The model, once: now if the mission frame is set, else right after
    /// the first pose (see the module's note).
    pub fn write_model(&mut self, model: ModelRecord) -> Result<(), LogError> {
        self.pending_model = Some(model);
        self.write_pending_model()
    }

    /// Writes the model waiting for the mission frame, if it is set now.
    /// A write that fails (a full disk, a file being rotated) keeps it
    /// waiting, so the next pose tries again rather than the run losing it
    /// (the small `/model/tf` may then be logged twice, the same both times).
    pub(crate) fn write_pending_model(&mut self) -> Result<(), LogError> {
        let (Some((_, o)), Some(t)) = (self.mission_origin(), self.first_pose_ns) else {
            return Ok(());
        };
        let Some(m) = self.pending_model.take() else { return Ok(()) };
        let r = self.write_model_now(&m, o, t);
        if r.is_err() {
            self.pending_model = Some(m);
        }
        r
    }

    fn write_model_now(&mut self, m: &ModelRecord, o: [f64; 2], t: i64) -> Result<(), LogError> {
        let time = Time::from_ns(t);
        let [x, y, z, w] = m.rotation;
        let tf = Transforms {
            transforms: [Transform {
                timestamp: time,
                parent_frame_id: MISSION_FRAME,
                child_frame_id: MODEL_FRAME,
                translation: Vector3 {
                    x: m.origin_utm[0] - o[0],
                    y: m.origin_utm[1] - o[1],
                    z: m.origin_utm[2],
                },
                rotation: Quaternion { x, y, z, w },
            }],
        };
        let colours = m.colours.as_deref();
        let stride = if colours.is_some() { 16 } else { 12 };
        let mut bytes = Vec::with_capacity(m.points.len() * stride);
        for (k, p) in m.points.iter().enumerate() {
            for v in p {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
            if let Some(c) = colours {
                let [r, g, b] = c.get(k).copied().unwrap_or([255; 3]);
                bytes.extend_from_slice(&[r, g, b, 255]);
            }
        }
        let mut data = String::new();
        base64_encode(&bytes, &mut data);
        drop(bytes);
        let field = |name, offset, kind| Field { name, offset, kind };
        let mut fields =
            vec![field("x", 0, FLOAT32), field("y", 4, FLOAT32), field("z", 8, FLOAT32)];
        if colours.is_some() {
            for (k, name) in ["red", "green", "blue", "alpha"].into_iter().enumerate() {
                fields.push(field(name, 12 + k as u32, UINT8));
            }
        }
        let cloud = Cloud {
            timestamp: time,
            frame_id: MODEL_FRAME,
            pose: Pose {
                position: Vector3 { x: 0.0, y: 0.0, z: 0.0 },
                orientation: Quaternion::IDENTITY,
            },
            point_stride: stride as u32,
            fields: &fields,
            data: &data,
            seafuse_model: Summary {
                model_points: m.model_points,
                stride: m.stride,
                points: m.points.len(),
            },
        };
        // The frame first: a reader knows where the points go when they come.
        self.write_json_as(MODEL_TF_TOPIC, FRAME_TRANSFORMS, t, &tf)?;
        self.write_json_as(MODEL_TOPIC, POINT_CLOUD, t, &cloud)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::LogReader;

    #[test]
    fn the_mission_set_by_the_caller_places_the_model_whatever_pose_comes_first() {
        let dir = tempfile::tempdir().unwrap();
        let config = seafuse_config::LogConfig { dir: dir.path().into(), ..Default::default() };
        let mut w = LogWriter::create(&config, "t").unwrap();
        let model = ModelRecord::new(&[[500_010.0, 4_000_020.0, -30.0]], None, None);
        w.write_model(model).unwrap();
        // The service's first swath (its own entry dropped from the log),
        // then a later pose 100 m on.
        w.set_mission(1_000_000_000, 33, 500_000.4, 4_000_000.6).unwrap();
        let pose = crate::PoseRecord {
            time_utc_ns: 2_000_000_000,
            utm_zone: 33,
            pose: seafuse_core::sounding::VehiclePose {
                easting: 500_100.0,
                northing: 4_000_000.0,
                ..Default::default()
            },
        };
        w.write_pose(&pose).unwrap();
        w.finish().unwrap();
        let file = crate::log_files_in(dir.path()).unwrap().remove(0);
        let m = LogReader::open(&file).unwrap().with_topics([MODEL_TF_TOPIC]).next();
        let v: serde_json::Value = serde_json::from_slice(&m.unwrap().unwrap().data).unwrap();
        let tf = &v["transforms"][0];
        assert_eq!(
            (tf["timestamp"]["sec"].as_i64(), tf["translation"]["x"].as_f64()),
            (Some(1), Some(10.0))
        );
        assert_eq!(tf["translation"]["y"], 19.0);
    }
}
