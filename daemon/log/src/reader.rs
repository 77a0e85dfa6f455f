//! [`LogReader`]: messages back out of a seafuse MCAP file, finished or cut
//! off, as typed values.

use super::encode::{self, DecodeError, Fix, LogLine, PoseRecord};
use super::registration::FUSED_TOPIC;
use super::writer::RAW_PREFIX;
use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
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
    /// The file ends inside a record (SIGKILL, power cut) or has a damaged
    /// record; everything before it was yielded.
    #[error("{file}: cut off or damaged after byte {offset}: {reason}")]
    Truncated { file: String, offset: u64, reason: Damage },
    #[error("{file}: message on unknown channel {channel} (sequence {sequence})")]
    UnknownChannel { file: String, channel: u16, sequence: u32 },
    #[error("{topic} message (sequence {sequence}, log time {log_time}): {reason}")]
    Decode { topic: String, sequence: u32, log_time: u64, reason: DecodeError },
}

/// Why a file stops being readable where it does.
#[derive(Debug, thiserror::Error)]
pub enum Damage {
    #[error("file ends before its footer (cut off)")]
    CutOff,
    /// A record that does not parse where the stream of records is intact.
    #[error("bad record (opcode 0x{opcode:02x}): {source}")]
    BadRecord { opcode: u8, source: mcap::McapError },
    /// The record stream itself is broken (bad magic, CRC, record length).
    #[error(transparent)]
    Stream(mcap::McapError),
}

/// A channel as the file declares it.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    pub topic: String,
    pub message_encoding: String,
    pub schema_name: String,
    pub schema_encoding: String,
    pub schema: Vec<u8>,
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
            // `/mbes/fused` is a point cloud of another layout: plain JSON here.
            ("foxglove.PointCloud", "json") if c.topic != FUSED_TOPIC => {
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

/// Streams an MCAP file from start to end with constant memory (one chunk
/// at a time), checking each chunk's CRC before yielding any message from
/// it. A file cut off by SIGKILL or power loss yields every complete chunk,
/// then one [`LogReadError::Truncated`].
pub struct LogReader<R: Read = BufReader<File>> {
    src: R,
    file: String,
    reader: LinearReader,
    schemas: BTreeMap<u16, (String, String, Vec<u8>)>,
    channels: BTreeMap<u16, Arc<ChannelInfo>>,
    topics: Option<BTreeSet<String>>,
    offset: u64,
    done: bool,
    finished: bool,
}

impl LogReader<BufReader<File>> {
    pub fn open(path: &Path) -> Result<Self, LogReadError> {
        let file = path.display().to_string();
        let f =
            File::open(path).map_err(|source| LogReadError::Open { file: file.clone(), source })?;
        let len = f.metadata().map(|m| m.len()).unwrap_or(u64::MAX);
        Ok(Self::from_reader(BufReader::with_capacity(1 << 20, f), &file, len))
    }
}

impl<R: Read> LogReader<R> {
    /// Reads from any byte source; `len` bounds record sizes (a damaged
    /// length field cannot make the reader allocate more than the file).
    pub fn from_reader(src: R, name: &str, len: u64) -> Self {
        // Non-chunk records cannot be longer than the file; a chunk (whose
        // decompressed size is checked against the same limit) is at most
        // `log.chunk_size_kib`, itself at most 1 GiB.
        let limit = usize::try_from(len).unwrap_or(usize::MAX).max(1 << 30);
        let options = LinearReaderOptions::default()
            .with_skip_end_magic(false)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(limit);
        Self {
            src,
            file: name.to_string(),
            reader: LinearReader::new_with_options(options),
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            topics: None,
            offset: 0,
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

    fn fail(&mut self, reason: Damage) -> LogReadError {
        self.done = true;
        LogReadError::Truncated { file: self.file.clone(), offset: self.offset, reason }
    }

    pub(crate) fn next_item(&mut self) -> Option<Result<Item, LogReadError>> {
        loop {
            if self.done {
                return None;
            }
            let event = match self.reader.next_event() {
                None => {
                    self.done = true;
                    return None;
                }
                Some(Err(e)) => {
                    let reason = match e {
                        mcap::McapError::UnexpectedEof => Damage::CutOff,
                        other => Damage::Stream(other),
                    };
                    return Some(Err(self.fail(reason)));
                }
                Some(Ok(ev)) => ev,
            };
            let (opcode, data) = match event {
                LinearReadEvent::ReadRequest(need) => {
                    let buf = self.reader.insert(need);
                    match read_retrying(&mut self.src, buf) {
                        Ok(n) => {
                            self.reader.notify_read(n);
                            self.offset += n as u64;
                        }
                        Err(source) => {
                            self.done = true;
                            return Some(Err(LogReadError::Io {
                                file: self.file.clone(),
                                offset: self.offset,
                                source,
                            }));
                        }
                    }
                    continue;
                }
                LinearReadEvent::Record { opcode, data } => (opcode, data),
            };
            let record = match mcap::parse_record(opcode, data) {
                Ok(r) => r.into_owned(),
                Err(source) => {
                    return Some(Err(self.fail(Damage::BadRecord { opcode, source })));
                }
            };
            match record {
                Record::Schema { header, data } => {
                    self.schemas
                        .insert(header.id, (header.name, header.encoding, data.into_owned()));
                }
                Record::Channel(c) => {
                    let (schema_name, schema_encoding, schema) =
                        self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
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
                Record::Footer(_) => self.finished = true,
                _ => {}
            }
        }
    }
}

fn read_retrying<R: Read>(src: &mut R, buf: &mut [u8]) -> std::io::Result<usize> {
    loop {
        match src.read(buf) {
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            other => return other,
        }
    }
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
