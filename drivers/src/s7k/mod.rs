//! Teledyne 7k records (incl. the BlueView flavour): frames, records, pings;
//! encoders for the simulator.
//!
//! Layers, bottom up:
//! - [`SevenKTime`]: the 10-byte time tag.
//! - [`RecordHeader`] / [`Frame`]: the Data Record Frame (64-byte header,
//!   body, optional data, u32 checksum verified when flags bit 0 is set).
//! - [`Record`]: typed bodies of 7000, 7001, 7004, 7006, 7027, 7200, 7300,
//!   1003, 1012, 1013, 1015, 1016; any other type kept whole as `Raw`.
//! - [`NetworkFrame`]: the 36-byte wrapper on 7k sockets, reassembled by
//!   transmission id and sequence number ([`NetworkEncoder`] splits).
//! - [`S7kDecoder`]: streaming, any chunking, resync on the next sync
//!   pattern, skipped bytes counted, errors at absolute byte offsets.
//! - [`PingAssembler`] / [`Ping`] / [`PingSource`]: the records of one ping
//!   number as one value.
//!
//! # Flavours
//! Reson sonars (and Teledyne's DFD) put the whole record length, header to
//! checksum, in the DRF `size` field. BlueView ProScan (DFD chapter 12,
//! "BlueView") writes the same frames but its `size` counts only what lies
//! between the 64-byte header and the checksum (record type header, data
//! and optional data), i.e. 68 bytes less. Its network frames carry the
//! same fields; those the Reson stack leaves reserved are ignored here
//! anyway. [`Flavour::Auto`] tries both readings at the first record and keeps the one whose
//! checksum matches (or, for records without a checksum, the one after which
//! the next record starts); everything else is identical.

mod bytes;
mod decoder;
mod frame;
mod network;
mod ping;
mod records;
mod summarise;
mod sync;
mod time;

pub use decoder::{Decoded, S7kDecoder, StreamMode};
pub use frame::{
    CHECKSUM_LEN, DEFAULT_MAX_RECORD_LEN, DRF_HEADER_LEN, FLAG_CHECKSUM, FLAG_RECORDED, Frame,
    MIN_RECORD_LEN, PROTOCOL_VERSION, RecordHeader, STANDARD_OFFSET, SYNC_PATTERN, checksum,
    encode_frame, looks_like_frame_start,
};
pub use network::{
    DEFAULT_MAX_PACKET, Dropped, MAX_PACKET_ACCEPTED, MAX_PACKETS_PER_TRANSMISSION,
    MAX_PENDING_TRANSMISSIONS, MIN_SENSIBLE_PAYLOAD, NF_LEN, NetworkAddress, NetworkEncoder,
    NetworkFrame, PACKET_OVERHEAD, Reassembled, Reassembler, packet_cap, pending_bound,
};
pub use ping::{
    FilePingSource, MAX_GEOMETRY_DEVICES, Ping, PingAssembler, PingSource, PingSourceError,
};
pub use records::*;
pub use summarise::S7kSummariser;
pub use time::{SEVENK_TIME_LEN, SevenKTime};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::summary::{DecodeSummary, Summarise};

/// How the DRF `size` field is to be read (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Flavour {
    /// Teledyne Reson: `size` is the whole record.
    Reson,
    /// Teledyne BlueView ProScan: `size` excludes the 64-byte header and the checksum.
    BlueView,
    /// Decide at the first valid record, then keep to it.
    #[default]
    Auto,
}

/// Why bytes that looked like a record (or packet) were not one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum FrameError {
    #[error("bad checksum: stored {stored:#010x}, computed {computed:#010x}")]
    BadChecksum { stored: u32, computed: u32 },
    #[error("truncated record: {have} of {need} bytes")]
    Truncated { have: u64, need: u64 },
    #[error("record cut short after {have} bytes: a whole record follows")]
    Interrupted { have: u64 },
    #[error("implausible record size {size} (limit {max} bytes)")]
    BadSize { size: u32, max: u64 },
    #[error("bad header field {field} = {value}")]
    BadHeader { field: &'static str, value: u64 },
    #[error("record without checksum not followed by another record: size unconfirmed")]
    Unconfirmed,
    #[error("bad network frame field {field} = {value}")]
    BadNetworkFrame { field: &'static str, value: u64 },
    #[error("network packet of transmission {transmission_id} rejected: {reason}")]
    PacketRejected { transmission_id: u16, reason: &'static str },
    #[error("transmission {transmission_id} incomplete: {received} of {total_packets} packets")]
    IncompleteTransmission { transmission_id: u16, received: u32, total_packets: u32 },
}

/// A record body that does not fit its type's layout.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum S7kError {
    #[error(
        "record {record_type}: field {field} at body offset {offset} needs {need} bytes, {have} left"
    )]
    Short { record_type: u32, field: &'static str, offset: usize, need: usize, have: usize },
    #[error("record {record_type}: field {field} = {value} out of range")]
    Field { record_type: u32, field: &'static str, value: u64 },
    #[error("7k time: {field} = {value} out of range")]
    BadTime { field: &'static str, value: f64 },
}

/// Encodes `record` with `header` (record type taken from the record; size,
/// offsets and checksum computed) and optional data.
pub fn encode_record(
    record: &Record,
    header: &RecordHeader,
    optional: Option<&[u8]>,
    flavour: Flavour,
) -> Vec<u8> {
    let mut h = *header;
    h.record_type = record.record_type();
    encode_frame(&h, &record.encode_body(), optional, flavour)
}

/// Decodes a whole stream held in memory and tallies it as `seafuse decode`
/// reports it (see [`S7kSummariser`], which does the same chunk by chunk).
pub fn decode_summary(bytes: &[u8], mode: StreamMode, flavour: Flavour) -> DecodeSummary {
    let mut s = S7kSummariser::new(mode, flavour);
    s.push(bytes);
    s.finish()
}

/// One record decoded and owned (see [`decode_all`]).
#[derive(Debug, Clone, PartialEq)]
pub struct OwnedRecord {
    /// Byte offset of the record in the stream.
    pub offset: u64,
    pub header: RecordHeader,
    /// The typed record, or why its body does not fit its layout.
    pub record: Result<Record, S7kError>,
    pub optional: Option<Vec<u8>>,
}

/// Decodes a whole stream held in memory into owned records plus the tally.
/// Convenient for tests and tools; the pipeline uses [`S7kDecoder`] directly.
pub fn decode_all(
    bytes: &[u8],
    mode: StreamMode,
    flavour: Flavour,
) -> (Vec<OwnedRecord>, DecodeSummary) {
    let mut dec = S7kDecoder::with_mode(flavour, mode);
    let mut out = Vec::new();
    let mut sink = |d: Decoded<'_>| {
        if let Decoded::Record { offset, frame } = d {
            out.push(OwnedRecord {
                offset,
                header: frame.header,
                record: frame.record(),
                optional: frame.optional.map(<[u8]>::to_vec),
            });
        }
    };
    dec.push(bytes, &mut sink);
    dec.finish(&mut sink);
    (out, dec.summary().clone())
}

/// [`decode_summary`] of a `.s7k` file's bytes (bare DRFs, flavour detected).
pub fn decode_file_summary(bytes: &[u8]) -> DecodeSummary {
    decode_summary(bytes, StreamMode::File, Flavour::Auto)
}

/// [`decode_summary`] of a captured 7k network stream (network frames).
pub fn decode_network_summary(bytes: &[u8]) -> DecodeSummary {
    decode_summary(bytes, StreamMode::Network, Flavour::Auto)
}

/// [`S7kSummariser::recording`] over a whole recording held in memory.
pub fn decode_recording_summary(bytes: &[u8]) -> DecodeSummary {
    let mut s = S7kSummariser::recording();
    s.push(bytes);
    s.finish()
}
