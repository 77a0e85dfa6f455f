//! Rewriting a cut-off log into a finished one.

use super::mcap_reason::McapReason;
use super::reader::{Item, LogReadError, LogReader};
use super::totals::TOTALS_METADATA;
use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::OpenOptions;
use std::io::{BufWriter, Read, Seek, Write};
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum RecoverError {
    #[error(transparent)]
    Read(#[from] LogReadError),
    #[error("cannot create {file}: {source}")]
    Create { file: String, source: std::io::Error },
    #[error("writing {file}: {}", McapReason(.source))]
    Write { file: String, source: mcap::McapError },
    /// Flushing or syncing the finished file.
    #[error("writing {file}: {source}")]
    Sync { file: String, source: std::io::Error },
}

/// What `recover` found and wrote.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RecoverReport {
    pub messages: u64,
    /// Messages per topic.
    pub topics: BTreeMap<String, u64>,
    pub metadata: u64,
    pub attachments: u64,
    /// The input already had its footer (nothing was lost).
    pub input_finished: bool,
    /// Why reading stopped early, if it did (what follows was discarded).
    pub stopped: Option<String>,
    /// Messages left out because their channel was never declared.
    pub skipped: u64,
    /// Why the first of them was left out; the rest are only counted.
    pub first_skipped: Option<String>,
    pub first_log_time: Option<u64>,
    pub last_log_time: Option<u64>,
}

/// Copies every complete chunk's messages (and metadata, attachments) of
/// `input` into a new, finished MCAP at `output` (which must not exist),
/// with a fresh summary, flushed and synced. A damaged or cut-off tail is
/// reported, not fatal.
pub fn recover(input: &Path, output: &Path) -> Result<RecoverReport, RecoverError> {
    let reader = LogReader::open(input)?;
    let out_name = output.display().to_string();
    let file = OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(output)
        .map_err(|source| RecoverError::Create { file: out_name.clone(), source })?;
    let (report, inner) = recover_to(reader, BufWriter::new(file), &out_name)?;
    let sync = |source| RecoverError::Sync { file: out_name.clone(), source };
    let file = inner.into_inner().map_err(|e| sync(e.into_error()))?;
    file.sync_all().map_err(sync)?;
    Ok(report)
}

/// [`recover`] from any reader into any writer (`out_name` names it in
/// errors): e.g. `LogReader::from_reader(Cursor::new(bytes), "mem", len)`
/// into a `Cursor<Vec<u8>>`. Gives the writer back, flushed.
pub fn recover_to<R: Read, W: Write + Seek>(
    mut reader: LogReader<R>,
    output: W,
    out_name: &str,
) -> Result<(RecoverReport, W), RecoverError> {
    let out_name = out_name.to_string();
    let werr = |source: mcap::McapError| RecoverError::Write { file: out_name.clone(), source };
    let options = WriteOptions::new()
        .compression(Some(Compression::Zstd))
        .compression_level(3)
        .compression_threads(0)
        .library(concat!("seafuse recover ", env!("CARGO_PKG_VERSION")));
    let mut writer = options.create(output).map_err(werr)?;
    let mut report = RecoverReport::default();
    // Input channel id -> output channel id. Channels are keyed by their
    // Arc so the same input channel maps once.
    let mut ids: BTreeMap<(String, String, String), u16> = BTreeMap::new();
    while let Some(item) = reader.next_item() {
        match item {
            Ok(Item::Message(m)) => {
                let c = &m.channel;
                let key = (c.topic.clone(), c.message_encoding.clone(), c.schema_name.clone());
                let id = match ids.get(&key) {
                    Some(&id) => id,
                    None => {
                        let sid = if c.schema_name.is_empty() && c.schema.is_empty() {
                            0
                        } else {
                            writer
                                .add_schema(&c.schema_name, &c.schema_encoding, &c.schema)
                                .map_err(werr)?
                        };
                        let id = writer
                            .add_channel(sid, &c.topic, &c.message_encoding, &c.metadata)
                            .map_err(werr)?;
                        ids.insert(key, id);
                        id
                    }
                };
                let header = MessageHeader {
                    channel_id: id,
                    sequence: m.sequence,
                    log_time: m.log_time,
                    publish_time: m.publish_time,
                };
                writer.write_to_known_channel(&header, &m.data).map_err(werr)?;
                report.messages += 1;
                *report.topics.entry(c.topic.clone()).or_insert(0) += 1;
                report.first_log_time =
                    Some(report.first_log_time.map_or(m.log_time, |t| t.min(m.log_time)));
                report.last_log_time =
                    Some(report.last_log_time.map_or(m.log_time, |t| t.max(m.log_time)));
            }
            // A file's totals come after all its messages: they still hold
            // when none of them was skipped.
            Ok(Item::Metadata(md)) if md.name == TOTALS_METADATA && report.skipped > 0 => {}
            Ok(Item::Metadata(md)) => {
                writer.write_metadata(&md).map_err(werr)?;
                report.metadata += 1;
            }
            Ok(Item::Attachment(a)) => {
                writer.attach(&a).map_err(werr)?;
                report.attachments += 1;
            }
            Err(e @ LogReadError::UnknownChannel { .. }) => {
                // A message whose channel record was lost cannot be placed.
                // Counted, not listed: a damaged file could hold millions.
                report.skipped += 1;
                report.first_skipped.get_or_insert_with(|| e.to_string());
            }
            Err(e) => {
                report.stopped = Some(e.to_string());
                break;
            }
        }
    }
    report.input_finished = reader.finished();
    writer.finish().map_err(werr)?;
    let mut inner = writer.into_inner();
    inner.flush().map_err(|source| RecoverError::Sync { file: out_name.clone(), source })?;
    Ok((report, inner))
}
