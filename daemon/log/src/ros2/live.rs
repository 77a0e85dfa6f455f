//! `log.ros2`: the [`Converter`] that has the log writer write each file
//! a second time as it goes, as `<name>.ros2.mcap`, message for message
//! what `seafuse convert --ros2` makes of that file.

use super::{Mission, Ros2Error, convert_message, ros2_type};
use crate::reader::{ChannelInfo, LogMessage};
use crate::writer::{ConvertError, Converted, ConvertedFormat, Converter, TappedChannel};
use std::collections::BTreeMap;
use std::sync::Arc;

/// A rosbag2 MCAP, as [`super::convert_to_ros2`] writes one.
pub const ROS2_FORMAT: ConvertedFormat = ConvertedFormat {
    suffix: "ros2",
    profile: "ros2",
    message_encoding: "cdr",
    schema_encoding: "ros2msg",
};

#[derive(Default)]
struct Ros2Live {
    mission: Mission,
    /// Each channel as a reader of the log file sees it: what the
    /// conversion decodes the message by.
    channels: BTreeMap<usize, Arc<ChannelInfo>>,
}

/// The converter for [`crate::LogWriter::with_converter`].
pub fn ros2_live() -> Box<dyn Converter> {
    Box::<Ros2Live>::default()
}

impl Converter for Ros2Live {
    fn format(&self) -> ConvertedFormat {
        ROS2_FORMAT
    }

    fn convert(
        &mut self,
        channel: TappedChannel<'_>,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: Vec<u8>,
    ) -> Result<Converted, ConvertError> {
        let info = self.channels.entry(channel.id).or_insert_with(|| {
            Arc::new(ChannelInfo {
                topic: channel.topic.to_string(),
                message_encoding: channel.message_encoding.to_string(),
                schema_name: channel.schema_name.to_string(),
                schema_encoding: channel.schema_encoding.to_string(),
                schema: Arc::from(channel.schema),
                metadata: BTreeMap::new(),
            })
        });
        let m = LogMessage { channel: info.clone(), sequence, log_time, publish_time, data };
        let data = convert_message(&m, &mut self.mission).map_err(|e| {
            let kind = match &e {
                Ros2Error::Read(_) => "decode",
                Ros2Error::Message { .. } => "missing field",
                Ros2Error::Create { .. } | Ros2Error::Write { .. } => "write",
            };
            ConvertError { kind, source: Box::new(e) }
        })?;
        let t = ros2_type(channel.topic);
        Ok(Converted { format: ROS2_FORMAT, schema_name: t.name, schema: t.definition, data })
    }

    fn new_file(&mut self) {
        self.mission = Mission::default();
    }
}
