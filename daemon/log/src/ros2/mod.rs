//! `seafuse convert --ros2`: a seafuse log as a rosbag2 MCAP (profile
//! `ros2`, `cdr` messages with `ros2msg` schemas), so that `ros2 bag play`
//! publishes it and ROS 2 tools read it. Topic for topic:
//!
//! | seafuse topic | ROS 2 type |
//! |---|---|
//! | `/mbes/swath` | `sensor_msgs/msg/PointCloud2` (`mission` frame: x, y, z, uncertainty, beam, flags) |
//! | `/mbes/fused` | `sensor_msgs/msg/PointCloud2` (`mission` frame: x, y, z, model_distance, beam, flags) |
//! | `/nav/pose` | `geometry_msgs/msg/PoseStamped` (`mission` frame) |
//! | `/nav/fix` | `sensor_msgs/msg/NavSatFix` |
//! | `/nav/track` | `nav_msgs/msg/Path` |
//! | `/tf`, `/model/tf` | `tf2_msgs/msg/TFMessage` (`/model/tf` places the model's frame: play it with `--remap /model/tf:=/tf_static`) |
//! | `/health` | `diagnostic_msgs/msg/DiagnosticArray` |
//! | `/log` | `rcl_interfaces/msg/Log` |
//! | `/raw/<sensor>` | `std_msgs/msg/UInt8MultiArray` (the bytes as received; receive time = log time; the monotonic receive time is left out) |
//! | any other JSON topic | `std_msgs/msg/String` (the JSON text) |
//!
//! Every message keeps its log and publish time. With `log.ros2` the
//! service writes the same conversion live, beside each log file
//! ([`ros2_live`]).

mod cdr;
mod live;
mod msgs;
mod to_ros;

pub use live::{ROS2_FORMAT, ros2_live};
pub use msgs::Ros2Type;
pub use to_ros::POINT_STEP as ROS2_POINT_STEP;

use crate::frames::{MISSION_FRAME, TF_TOPIC, TRACK_TOPIC, mission_origin};
use crate::model::MODEL_TF_TOPIC;
use crate::registration::FUSED_TOPIC;
use crate::writer::{FIX_TOPIC, LOG_TOPIC, POSE_TOPIC, SWATH_TOPIC};
use crate::{Decoded, LogMessage, LogReadError, LogReader};
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum Ros2Error {
    #[error(transparent)]
    Read(#[from] LogReadError),
    #[error("cannot create {file}: {source}")]
    Create { file: PathBuf, source: std::io::Error },
    #[error("{file}: {source}")]
    Write { file: PathBuf, source: mcap::McapError },
    #[error("{topic} message (sequence {sequence}, log time {log_time}): {reason}")]
    Message { topic: String, sequence: u32, log_time: u64, reason: to_ros::MissingField },
}

/// What a conversion wrote: messages per topic, and each topic's type.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Ros2Report {
    pub messages: BTreeMap<String, u64>,
    pub types: BTreeMap<String, String>,
}

/// The ROS 2 type a seafuse topic becomes.
pub fn ros2_type(topic: &str) -> Ros2Type {
    match topic {
        SWATH_TOPIC | FUSED_TOPIC => msgs::POINT_CLOUD2,
        POSE_TOPIC => msgs::POSE_STAMPED_TYPE,
        FIX_TOPIC => msgs::NAV_SAT_FIX,
        TRACK_TOPIC => msgs::PATH,
        TF_TOPIC | MODEL_TF_TOPIC => msgs::TF_MESSAGE,
        "/health" => msgs::DIAGNOSTIC_ARRAY,
        LOG_TOPIC => msgs::LOG,
        t if t.starts_with(crate::RAW_PREFIX) => msgs::BYTES,
        _ => msgs::STRING,
    }
}

struct Output {
    mcap: mcap::Writer<BufWriter<std::fs::File>>,
    file: PathBuf,
    channels: BTreeMap<String, u16>,
    schemas: BTreeMap<&'static str, u16>,
    report: Ros2Report,
}

impl Output {
    fn write(&mut self, m: &LogMessage, data: &[u8]) -> Result<(), Ros2Error> {
        let err = |source| Ros2Error::Write { file: self.file.clone(), source };
        let topic = m.topic();
        let channel = match self.channels.get(topic) {
            Some(&c) => c,
            None => {
                let t = ros2_type(topic);
                let schema = match self.schemas.get(t.name) {
                    Some(&s) => s,
                    None => {
                        let s = self
                            .mcap
                            .add_schema(t.name, "ros2msg", t.definition.as_bytes())
                            .map_err(err)?;
                        self.schemas.insert(t.name, s);
                        s
                    }
                };
                let c =
                    self.mcap.add_channel(schema, topic, "cdr", &BTreeMap::new()).map_err(err)?;
                self.channels.insert(topic.to_string(), c);
                self.report.types.insert(topic.to_string(), t.name.to_string());
                c
            }
        };
        let count = self.report.messages.entry(topic.to_string()).or_default();
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: u32::try_from(*count).unwrap_or(u32::MAX),
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        *count += 1;
        self.mcap.write_to_known_channel(&header, data).map_err(err)
    }
}

/// The mission origin as the log's frame tree gives it (`utm_* →
/// mission` on `/tf`), or, in a log without one, from the first pose.
#[derive(Default)]
struct Mission(Option<[f64; 2]>);

impl Mission {
    fn take_tf(&mut self, v: &serde_json::Value) {
        let Some(list) = v["transforms"].as_array() else { return };
        for t in list.iter().filter(|t| t["child_frame_id"] == MISSION_FRAME) {
            let tr = &t["translation"];
            if let (Some(x), Some(y)) = (tr["x"].as_f64(), tr["y"].as_f64()) {
                self.0 = Some([x, y]);
            }
        }
    }

    fn at(&mut self, easting: f64, northing: f64) -> [f64; 2] {
        *self.0.get_or_insert_with(|| mission_origin(easting, northing))
    }
}

/// Writes the ROS 2 form of the log `input` to `output` (which must not
/// exist), message for message.
pub fn convert_to_ros2(input: &Path, output: &Path) -> Result<Ros2Report, Ros2Error> {
    let create = |source| Ros2Error::Create { file: output.to_path_buf(), source };
    let file = std::fs::File::create_new(output).map_err(create)?;
    let mcap = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(Some(mcap::Compression::Zstd))
        .library(concat!("seafuse ", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .map_err(|source| Ros2Error::Write { file: output.to_path_buf(), source })?;
    let mut out = Output {
        mcap,
        file: output.to_path_buf(),
        channels: BTreeMap::new(),
        schemas: BTreeMap::new(),
        report: Ros2Report::default(),
    };
    let mut mission = Mission::default();
    for m in LogReader::open(input)? {
        let m = m?;
        let data = convert_message(&m, &mut mission)?;
        out.write(&m, &data)?;
    }
    out.mcap.finish().map_err(|source| Ros2Error::Write { file: output.to_path_buf(), source })?;
    Ok(out.report)
}

/// One message of a seafuse log in its ROS 2 form (`cdr`); `mission`
/// follows the log's frame tree, so messages must come in log order.
fn convert_message(m: &LogMessage, mission: &mut Mission) -> Result<Vec<u8>, Ros2Error> {
    let bad = |reason| Ros2Error::Message {
        topic: m.topic().to_string(),
        sequence: m.sequence,
        log_time: m.log_time,
        reason,
    };
    let stamp = i64::try_from(m.log_time).unwrap_or(i64::MAX);
    let json = || -> Result<serde_json::Value, Ros2Error> {
        match m.decode()? {
            Decoded::Json(v) => Ok(v),
            _ => serde_json::from_slice(&m.data).map_err(|e| {
                Ros2Error::Read(LogReadError::Decode {
                    topic: m.topic().to_string(),
                    sequence: m.sequence,
                    log_time: m.log_time,
                    reason: e.into(),
                })
            }),
        }
    };
    Ok(match m.topic() {
        FUSED_TOPIC => {
            let v = json()?;
            let p = &v["pose"]["position"];
            let origin = mission.at(p["x"].as_f64().unwrap_or(0.0), p["y"].as_f64().unwrap_or(0.0));
            to_ros::fused(&v, stamp, origin).map_err(bad)?
        }
        POSE_TOPIC => {
            let v = json()?;
            let Decoded::Pose(p) = m.decode()? else {
                return Err(bad(to_ros::MissingField("pose")));
            };
            let origin = mission.at(p.pose.easting, p.pose.northing);
            to_ros::pose(&v, stamp, origin).map_err(bad)?
        }
        TF_TOPIC => {
            let v = json()?;
            mission.take_tf(&v);
            to_ros::tf(&v).map_err(bad)?
        }
        // The model's placement: a transform of its own, not the mission's.
        MODEL_TF_TOPIC => to_ros::tf(&json()?).map_err(bad)?,
        TRACK_TOPIC => to_ros::track(&json()?).map_err(bad)?,
        "/health" => to_ros::health(&json()?, stamp),
        // Any other JSON topic is its text: no need to parse it (the model
        // is ~21 MB of it).
        t if m.channel.message_encoding == "json" && ros2_type(t).name == msgs::STRING.name => {
            to_ros::string(&String::from_utf8_lossy(&m.data))
        }
        _ => match m.decode()? {
            Decoded::Swath(s) => {
                let origin = mission.at(s.pose.easting, s.pose.northing);
                to_ros::swath(&s, origin)
            }
            Decoded::Fix(f) => {
                let v: serde_json::Value = serde_json::from_slice(&m.data).map_err(|e| {
                    Ros2Error::Read(LogReadError::Decode {
                        topic: m.topic().to_string(),
                        sequence: m.sequence,
                        log_time: m.log_time,
                        reason: e.into(),
                    })
                })?;
                to_ros::fix(&f, &v).map_err(bad)?
            }
            Decoded::Log(l) => to_ros::log(&l),
            Decoded::Raw(r) => to_ros::raw(&r),
            Decoded::Pose(_) | Decoded::Json(_) => {
                to_ros::string(&String::from_utf8_lossy(&m.data))
            }
        },
    })
}
