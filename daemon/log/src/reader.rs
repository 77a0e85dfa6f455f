//! [`LogReader`]: messages back out of a seafuse MCAP file, finished or cut
//! off, as typed values.

use super::encode::{self, DecodeError, Fix, LogLine, PoseRecord};
pub use super::frame::Damage;
use super::frame::{ChunkRecords, Frame, Framer, Inflater, Stop, parse};
use super::registration::FUSED_TOPIC;
use super::writer::RAW_PREFIX;
use mcap::records::{Record, op};
use seafuse_core::sounding::Swath;
use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;
use std::sync::Arc;

#[derive(Debug, thiserror::Error)]
pub enum LogReadError {
    #[error("cannot open {file}: {source}")]
    Open { file: String, source: std::io::Error },
    #[error("{file}: read error after byte {offset}: {source}")]
    Io { file: String, offset: u64, source: std::io::Error },
    /// The file ends inside a record (SIGKILL, power cut), or a record (at
    /// byte `offset`) is damaged or claims more than the file or the
    /// reader's bounds allow; everything before it was yielded.
    #[error("{file}: cut off or damaged at byte {offset}: {reason}")]
    Truncated { file: String, offset: u64, reason: Damage },
    #[error("{file}: message on unknown channel {channel} (sequence {sequence})")]
    UnknownChannel { file: String, channel: u16, sequence: u32 },
    #[error("{topic} message (sequence {sequence}, log time {log_time}): {reason}")]
    Decode { topic: String, sequence: u32, log_time: u64, reason: DecodeError },
}

/// A channel as the file declares it.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    pub topic: String,
    pub message_encoding: String,
    pub schema_name: String,
    pub schema_encoding: String,
    /// Shared by every channel of the schema: a file may declare one large
    /// schema and thousands of channels that use it.
    pub schema: Arc<[u8]>,
    pub metadata: BTreeMap<String, String>,
}

/// One message as stored.
#[derive(Debug, Clone)]
pub struct LogMessage {
    pub channel: Arc<ChannelInfo>,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

/// Raw sensor bytes as they were received.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawRecord {
    /// Sensor name (the topic without `/raw/`).
    pub sensor: String,
    pub rx_utc_ns: i64,
    pub rx_mono_ns: Option<u64>,
    pub bytes: Vec<u8>,
}

/// A message decoded back into the value that was written.
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    Raw(RawRecord),
    Swath(Swath),
    Pose(PoseRecord),
    Fix(Fix),
    Log(LogLine),
    Json(serde_json::Value),
}

impl LogMessage {
    pub fn topic(&self) -> &str {
        &self.channel.topic
    }

    /// For a swath (a message [`Self::decode`] gives as
    /// [`Decoded::Swath`]), its header and point count without its points
    /// decoded ([`encode::swath_count`]); `None` for any other message.
    pub fn swath_count(&self) -> Option<Result<encode::SwathCount, LogReadError>> {
        let c = &self.channel;
        let swath = c.schema_name == "foxglove.PointCloud"
            && c.message_encoding == "json"
            && c.topic != FUSED_TOPIC;
        swath.then(|| {
            encode::swath_count(&self.data).map_err(|reason| LogReadError::Decode {
                topic: self.channel.topic.clone(),
                sequence: self.sequence,
                log_time: self.log_time,
                reason,
            })
        })
    }

    /// Decodes by schema name, so files from other writers with the same
    /// schemas decode too.
    pub fn decode(&self) -> Result<Decoded, LogReadError> {
        let err = |reason: DecodeError| LogReadError::Decode {
            topic: self.channel.topic.clone(),
            sequence: self.sequence,
            log_time: self.log_time,
            reason,
        };
        let c = &self.channel;
        match (c.schema_name.as_str(), c.message_encoding.as_str()) {
            ("seafuse.RawBytes", "protobuf") => {
                let (bytes, rx_mono_ns) =
                    encode::decode_raw(&self.data).map_err(|e| err(e.into()))?;
                let sensor = c.topic.strip_prefix(RAW_PREFIX).unwrap_or(&c.topic).to_string();
                Ok(Decoded::Raw(RawRecord {
                    sensor,
                    rx_utc_ns: i64::try_from(self.log_time).unwrap_or(i64::MAX),
                    rx_mono_ns,
                    bytes: bytes.to_vec(),
                }))
            }
            // `/mbes/fused` and `/model/points` are point clouds of other
            // layouts: plain JSON here.
            ("foxglove.PointCloud", "json")
                if c.topic != FUSED_TOPIC && c.topic != crate::model::MODEL_TOPIC =>
            {
                encode::decode_swath(&self.data).map(Decoded::Swath).map_err(err)
            }
            ("foxglove.PoseInFrame", "json") => {
                encode::decode_pose(&self.data).map(Decoded::Pose).map_err(err)
            }
            ("foxglove.LocationFix", "json") => {
                encode::decode_fix(&self.data).map(Decoded::Fix).map_err(err)
            }
            ("foxglove.Log", "json") => {
                encode::decode_log(&self.data).map(Decoded::Log).map_err(err)
            }
            (_, "json") => {
                serde_json::from_slice(&self.data).map(Decoded::Json).map_err(|e| err(e.into()))
            }
            (schema, enc) => Err(err(DecodeError::NoDecoder {
                schema: schema.to_string(),
                encoding: enc.to_string(),
            })),
        }
    }
}

/// Everything in the data section, in file order.
#[derive(Debug)]
pub(crate) enum Item {
    Message(LogMessage),
    Metadata(mcap::records::Metadata),
    Attachment(mcap::Attachment<'static>),
}

/// Streams an MCAP file from start to end with memory bounded by one
/// chunk, checking each chunk's size claims before decompressing it and
/// its CRC before yielding any message from it. A file cut off by SIGKILL
/// or power loss, or damaged, yields every complete chunk before the
/// damage, then one [`LogReadError::Truncated`] naming the byte offset.
pub struct LogReader<R: Read = BufReader<File>> {
    frames: Framer<R>,
    file: String,
    chunk: Option<ChunkRecords>,
    /// What the last chunk leaves the next.
    inflater: Inflater,
    schemas: BTreeMap<u16, (String, String, Arc<[u8]>)>,
    channels: BTreeMap<u16, Arc<ChannelInfo>>,
    topics: Option<BTreeSet<String>>,
    started: bool,
    done: bool,
    finished: bool,
}

impl LogReader<BufReader<File>> {
    pub fn open(path: &Path) -> Result<Self, LogReadError> {
        let file = path.display().to_string();
        let f =
            File::open(path).map_err(|source| LogReadError::Open { file: file.clone(), source })?;
        // A pipe or device has no length to bound records by.
        let len = f.metadata().ok().filter(|m| m.is_file()).map_or(u64::MAX, |m| m.len());
        Ok(Self::from_reader(BufReader::with_capacity(1 << 20, f), &file, len))
    }
}

impl<R: Read> LogReader<R> {
    /// Reads from any byte source of `len` bytes (`u64::MAX`: unknown).
    /// No record may claim more than what is left of `len`, nor more than
    /// [`MAX_RECORD_BYTES`](crate::MAX_RECORD_BYTES); no chunk more than
    /// [`MAX_CHUNK_BYTES`](crate::MAX_CHUNK_BYTES) decompressed or than its
    /// compressed bytes can expand to. `name` names the input in errors.
    pub fn from_reader(src: R, name: &str, len: u64) -> Self {
        Self {
            frames: Framer::new(src, (len != u64::MAX).then_some(len)),
            file: name.to_string(),
            chunk: None,
            inflater: Inflater::default(),
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            topics: None,
            started: false,
            done: false,
            finished: false,
        }
    }

    /// Only messages on these topics.
    pub fn with_topics<I, S>(mut self, topics: I) -> Self
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        self.topics = Some(topics.into_iter().map(Into::into).collect());
        self
    }

    /// True once the footer was read: the file was finished properly.
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// Channels seen so far, by id.
    pub fn channels(&self) -> impl Iterator<Item = &Arc<ChannelInfo>> {
        self.channels.values()
    }

    fn fail(&mut self, stop: Stop) -> LogReadError {
        self.done = true;
        self.chunk = None;
        let file = self.file.clone();
        match stop {
            Stop::Damage { offset, reason } => LogReadError::Truncated { file, offset, reason },
            Stop::Io { offset, source } => LogReadError::Io { file, offset, source },
        }
    }

    /// The next record, from the open chunk or else the file; `None` once
    /// the footer and end magic were read.
    fn next_record(&mut self) -> Result<Option<Record<'static>>, Stop> {
        if !self.started {
            self.started = true;
            self.frames.magic()?;
        }
        loop {
            if let Some(chunk) = &mut self.chunk {
                let offset = chunk.offset;
                match chunk.next_record() {
                    None => {
                        if let Some(done) = self.chunk.take() {
                            self.inflater.buffer = done.into_buffer();
                        }
                    }
                    Some(Err(reason)) => return Err(Stop::Damage { offset, reason }),
                    Some(Ok((opcode, range))) => {
                        let body = chunk.body(range);
                        // A message on a topic not asked for is passed over
                        // before it is parsed and copied: most of a log is
                        // topics a command does not read.
                        if opcode == op::MESSAGE && unwanted(&self.channels, &self.topics, body) {
                            continue;
                        }
                        return parse(opcode, body)
                            .map(Some)
                            .map_err(|reason| Stop::Damage { offset, reason });
                    }
                }
                continue;
            }
            let Some(Frame { offset, opcode, body }) = self.frames.next_frame()? else {
                let offset = self.frames.offset();
                return Err(Stop::Damage { offset, reason: Damage::CutOff });
            };
            let damage = |reason| Stop::Damage { offset, reason };
            match opcode {
                op::CHUNK => {
                    let chunk = ChunkRecords::open(offset, &body, &mut self.inflater);
                    self.chunk = Some(chunk.map_err(damage)?);
                }
                op::FOOTER => {
                    self.finished = true;
                    self.frames.magic()?;
                    return Ok(None);
                }
                _ => return parse(opcode, &body).map(Some).map_err(damage),
            }
        }
    }

    pub(crate) fn next_item(&mut self) -> Option<Result<Item, LogReadError>> {
        loop {
            if self.done {
                return None;
            }
            let record = match self.next_record() {
                Ok(Some(r)) => r,
                Ok(None) => {
                    self.done = true;
                    return None;
                }
                Err(stop) => return Some(Err(self.fail(stop))),
            };
            match record {
                Record::Schema { header, data } => {
                    self.schemas.insert(
                        header.id,
                        (header.name, header.encoding, Arc::from(data.into_owned())),
                    );
                }
                Record::Channel(c) => {
                    let (schema_name, schema_encoding, schema) = self
                        .schemas
                        .get(&c.schema_id)
                        .cloned()
                        .unwrap_or_else(|| (String::new(), String::new(), Arc::from([])));
                    let info = ChannelInfo {
                        topic: c.topic,
                        message_encoding: c.message_encoding,
                        schema_name,
                        schema_encoding,
                        schema,
                        metadata: c.metadata,
                    };
                    self.channels.insert(c.id, Arc::new(info));
                }
                Record::Message { header, data } => {
                    let Some(channel) = self.channels.get(&header.channel_id).cloned() else {
                        return Some(Err(LogReadError::UnknownChannel {
                            file: self.file.clone(),
                            channel: header.channel_id,
                            sequence: header.sequence,
                        }));
                    };
                    if let Some(t) = &self.topics
                        && !t.contains(&channel.topic)
                    {
                        continue;
                    }
                    return Some(Ok(Item::Message(LogMessage {
                        channel,
                        sequence: header.sequence,
                        log_time: header.log_time,
                        publish_time: header.publish_time,
                        data: data.into_owned(),
                    })));
                }
                Record::Metadata(m) => return Some(Ok(Item::Metadata(m))),
                Record::Attachment { header, data, .. } => {
                    return Some(Ok(Item::Attachment(mcap::Attachment {
                        log_time: header.log_time,
                        create_time: header.create_time,
                        name: header.name,
                        media_type: header.media_type,
                        data,
                    })));
                }
                _ => {}
            }
        }
    }
}

/// True for a message body whose channel is known and on a topic not
/// asked for (a message of an unknown channel is an error, reported by
/// the parse that follows).
fn unwanted(
    channels: &BTreeMap<u16, Arc<ChannelInfo>>,
    topics: &Option<BTreeSet<String>>,
    body: &[u8],
) -> bool {
    let (Some(topics), Some(&[a, b])) = (topics, body.first_chunk::<2>()) else {
        return false;
    };
    channels.get(&u16::from_le_bytes([a, b])).is_some_and(|c| !topics.contains(&c.topic))
}

impl<R: Read> Iterator for LogReader<R> {
    type Item = Result<LogMessage, LogReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.next_item()? {
                Ok(Item::Message(m)) => return Some(Ok(m)),
                Ok(_) => continue,
                Err(e) => return Some(Err(e)),
            }
        }
    }
}
