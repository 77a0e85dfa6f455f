//! The Data Record Frame (DRF): 64-byte header, record body, optional data,
//! u32 checksum. Layout: `shared/reference/7k-and-pd0-layouts.md`.

use serde::{Deserialize, Serialize};

use super::time::SevenKTime;
use super::{Flavour, FrameError};

/// Largest record accepted by default (a 7008 water-column record of a
/// 512-beam sonar is a few MiB; anything claiming more is taken for garbage).
pub const DEFAULT_MAX_RECORD_LEN: usize = 32 << 20;

/// Protocol version every DRF and network frame carries.
pub const PROTOCOL_VERSION: u16 = 5;
/// Bytes 4..8 of every DRF.
pub const SYNC_PATTERN: u32 = 0x0000_FFFF;
/// DRF header length; the record type header starts here.
pub const DRF_HEADER_LEN: usize = 64;
/// Trailing checksum length.
pub const CHECKSUM_LEN: usize = 4;
/// Smallest possible record: header and checksum, empty body.
pub const MIN_RECORD_LEN: usize = DRF_HEADER_LEN + CHECKSUM_LEN;
/// `offset` field value for the standard header (sync pattern to RTH).
pub const STANDARD_OFFSET: u16 = 60;
/// Flags bit 0: the checksum field is valid and must be verified.
pub const FLAG_CHECKSUM: u16 = 0x0001;
/// Flags bit 15: the record was recorded (file) rather than streamed live.
pub const FLAG_RECORDED: u16 = 0x8000;

/// The 64-byte DRF header, every field kept so a record re-encodes to the
/// same bytes. `size` is as found on the wire; its meaning depends on the
/// [`Flavour`] (see [`Frame::flavour`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RecordHeader {
    pub protocol_version: u16,
    /// Bytes from the sync pattern (offset 4) to the record type header.
    pub offset: u16,
    pub sync_pattern: u32,
    pub size: u32,
    /// From the start of the record; 0 = no optional data.
    pub optional_data_offset: u32,
    pub optional_data_id: u32,
    pub time: SevenKTime,
    pub record_version: u16,
    pub record_type: u32,
    pub device_id: u32,
    pub reserved0: u16,
    pub system_enumerator: u16,
    /// Reserved in the DFD, "record count" in Teledyne's 7k.h.
    pub record_count: u32,
    pub flags: u16,
    pub reserved1: u16,
    pub reserved2: u32,
    pub total_records_fragmented: u32,
    pub fragment_number: u32,
}

impl RecordHeader {
    /// A standard header for `record_type` from `device_id` at `time`, with
    /// the checksum flag set. Sizes and offsets are filled in by the encoder.
    pub fn new(record_type: u32, device_id: u32, time: SevenKTime) -> Self {
        Self {
            protocol_version: PROTOCOL_VERSION,
            offset: STANDARD_OFFSET,
            sync_pattern: SYNC_PATTERN,
            size: 0,
            optional_data_offset: 0,
            optional_data_id: 0,
            time,
            record_version: 1,
            record_type,
            device_id,
            reserved0: 0,
            system_enumerator: 0,
            record_count: 0,
            flags: FLAG_CHECKSUM,
            reserved1: 0,
            reserved2: 0,
            total_records_fragmented: 0,
            fragment_number: 0,
        }
    }

    /// Reads the header from the first 64 bytes of `b`.
    pub fn parse(b: &[u8]) -> Option<Self> {
        let h: &[u8; DRF_HEADER_LEN] = b.get(..DRF_HEADER_LEN)?.try_into().ok()?;
        let u16_at = |i: usize| u16::from_le_bytes([h[i], h[i + 1]]);
        let u32_at = |i: usize| u32::from_le_bytes([h[i], h[i + 1], h[i + 2], h[i + 3]]);
        let mut t = [0u8; 10];
        t.copy_from_slice(&h[20..30]);
        Some(Self {
            protocol_version: u16_at(0),
            offset: u16_at(2),
            sync_pattern: u32_at(4),
            size: u32_at(8),
            optional_data_offset: u32_at(12),
            optional_data_id: u32_at(16),
            time: SevenKTime::from_bytes(&t),
            record_version: u16_at(30),
            record_type: u32_at(32),
            device_id: u32_at(36),
            reserved0: u16_at(40),
            system_enumerator: u16_at(42),
            record_count: u32_at(44),
            flags: u16_at(48),
            reserved1: u16_at(50),
            reserved2: u32_at(52),
            total_records_fragmented: u32_at(56),
            fragment_number: u32_at(60),
        })
    }

    /// The 64 header bytes as stored.
    pub fn to_bytes(&self) -> [u8; DRF_HEADER_LEN] {
        let mut h = [0u8; DRF_HEADER_LEN];
        h[0..2].copy_from_slice(&self.protocol_version.to_le_bytes());
        h[2..4].copy_from_slice(&self.offset.to_le_bytes());
        h[4..8].copy_from_slice(&self.sync_pattern.to_le_bytes());
        h[8..12].copy_from_slice(&self.size.to_le_bytes());
        h[12..16].copy_from_slice(&self.optional_data_offset.to_le_bytes());
        h[16..20].copy_from_slice(&self.optional_data_id.to_le_bytes());
        h[20..30].copy_from_slice(&self.time.to_bytes());
        h[30..32].copy_from_slice(&self.record_version.to_le_bytes());
        h[32..36].copy_from_slice(&self.record_type.to_le_bytes());
        h[36..40].copy_from_slice(&self.device_id.to_le_bytes());
        h[40..42].copy_from_slice(&self.reserved0.to_le_bytes());
        h[42..44].copy_from_slice(&self.system_enumerator.to_le_bytes());
        h[44..48].copy_from_slice(&self.record_count.to_le_bytes());
        h[48..50].copy_from_slice(&self.flags.to_le_bytes());
        h[50..52].copy_from_slice(&self.reserved1.to_le_bytes());
        h[52..56].copy_from_slice(&self.reserved2.to_le_bytes());
        h[56..60].copy_from_slice(&self.total_records_fragmented.to_le_bytes());
        h[60..64].copy_from_slice(&self.fragment_number.to_le_bytes());
        h
    }

    /// Whether the checksum field is valid (flags bit 0).
    pub fn has_checksum(&self) -> bool {
        self.flags & FLAG_CHECKSUM != 0
    }

    /// Whole record length (header to checksum) that `size` means in `flavour`.
    pub fn record_len(&self, flavour: Flavour) -> u64 {
        match flavour {
            Flavour::BlueView => u64::from(self.size) + MIN_RECORD_LEN as u64,
            Flavour::Reson | Flavour::Auto => u64::from(self.size),
        }
    }
}

/// One record as found in the stream, borrowing its bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame<'a> {
    pub header: RecordHeader,
    /// How `size` was read: [`Flavour::Reson`] or [`Flavour::BlueView`], never `Auto`.
    pub flavour: Flavour,
    /// Record type header + record data (everything between the DRF header
    /// and the optional data, or the checksum when there is none).
    pub body: &'a [u8],
    /// The optional data section, when `optional_data_offset` is set.
    pub optional: Option<&'a [u8]>,
    pub checksum: u32,
    /// True when flags bit 0 was set and the checksum matched; false when
    /// the record carries no checksum.
    pub checksum_verified: bool,
    /// The whole record, header to checksum.
    pub bytes: &'a [u8],
}

impl Frame<'_> {
    /// The typed record (or [`super::Record::Raw`] for unknown types).
    pub fn record(&self) -> Result<super::Record, super::S7kError> {
        super::Record::decode(self.header.record_type, self.body)
    }
}

/// u32 sum of all bytes, as the DFD defines the checksum.
pub fn checksum(bytes: &[u8]) -> u32 {
    crate::bytesum::sum_bytes(bytes)
}

/// True when `b` begins like a DRF: protocol version 5 and the sync pattern.
pub fn looks_like_frame_start(b: &[u8]) -> bool {
    matches!(b.get(..8), Some([5, 0, _, _, 0xFF, 0xFF, 0, 0]))
}

/// True when `b` (possibly shorter than 8 bytes) agrees with the start of a DRF as far as it goes.
pub(crate) fn could_be_frame_start(b: &[u8]) -> bool {
    const START: [Option<u8>; 8] =
        [Some(5), Some(0), None, None, Some(0xFF), Some(0xFF), Some(0), Some(0)];
    b.iter().zip(START).all(|(&x, want)| want.is_none_or(|w| w == x))
}

/// The header fields that decide whether a candidate is a record, read
/// straight from its bytes. A scanner may judge a candidate every few
/// bytes; rejecting one then builds neither the whole header nor a frame.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Framing {
    pub size: u32,
    pub offset: u16,
    pub optional_data_offset: u32,
    pub has_checksum: bool,
}

impl Framing {
    /// Reads the fields from the first 64 bytes of `b` (None when shorter).
    #[inline]
    pub(crate) fn read(b: &[u8]) -> Option<Self> {
        let h: &[u8; DRF_HEADER_LEN] = b.get(..DRF_HEADER_LEN)?.try_into().ok()?;
        let u16_at = |i: usize| u16::from_le_bytes([h[i], h[i + 1]]);
        let u32_at = |i: usize| u32::from_le_bytes([h[i], h[i + 1], h[i + 2], h[i + 3]]);
        Some(Self {
            size: u32_at(8),
            offset: u16_at(2),
            optional_data_offset: u32_at(12),
            has_checksum: u16_at(48) & FLAG_CHECKSUM != 0,
        })
    }

    /// Whole record length (header to checksum) that `size` means in `flavour`.
    pub(crate) fn record_len(&self, flavour: Flavour) -> u64 {
        match flavour {
            Flavour::BlueView => u64::from(self.size) + MIN_RECORD_LEN as u64,
            Flavour::Reson | Flavour::Auto => u64::from(self.size),
        }
    }

    /// Whether `size`, read as `flavour`, is in the range [`check_frame`] accepts.
    pub(crate) fn size_in_range(&self, flavour: Flavour, max_len: usize) -> bool {
        (MIN_RECORD_LEN as u64..=max_len as u64).contains(&self.record_len(flavour))
    }
}

/// A candidate that holds together: its length, and its checksum as stored
/// and whether it was verified.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fit {
    pub len: usize,
    pub stored: u32,
    pub verified: bool,
}

/// What [`check_frame`] found, small enough that judging a candidate moves
/// no frame around.
pub(crate) enum Verdict {
    Fits(Fit),
    /// Not decidable before `need` bytes from the candidate's start are held.
    NeedMore {
        need: usize,
    },
    Bad(FrameError),
}

/// What a scanner answers when `data` is shorter than a DRF header.
pub(crate) fn header_missing(data: &[u8], eof: bool) -> Verdict {
    if eof {
        Verdict::Bad(FrameError::Truncated { have: data.len() as u64, need: DRF_HEADER_LEN as u64 })
    } else {
        Verdict::NeedMore { need: DRF_HEADER_LEN }
    }
}

/// Judges one length interpretation (`flavour`) of the record at the start
/// of `data`, whose header fields are `f`. `eof`: no more bytes will follow
/// `data`. `sum(n)` is the checksum of `data[..n]`: a scanner passes a
/// lookup into its running sums, so that a candidate claiming megabytes
/// costs no more to reject than a short one. The fields are checked
/// cheapest first; the checksum, the only test that reads the record's
/// bytes, comes last.
#[inline]
pub(crate) fn check_frame(
    f: Framing,
    data: &[u8],
    flavour: Flavour,
    eof: bool,
    max_len: usize,
    sum: impl FnOnce(usize) -> u32,
) -> Verdict {
    let len64 = f.record_len(flavour);
    if len64 < MIN_RECORD_LEN as u64 || len64 > max_len as u64 {
        return Verdict::Bad(FrameError::BadSize { size: f.size, max: max_len as u64 });
    }
    let len = len64 as usize; // bounded by max_len just above
    let body_start = 4 + usize::from(f.offset);
    let end_of_data = len - CHECKSUM_LEN;
    if body_start < DRF_HEADER_LEN || body_start > end_of_data {
        return Verdict::Bad(FrameError::BadHeader { field: "offset", value: u64::from(f.offset) });
    }
    let od = f.optional_data_offset as usize;
    if od != 0 && (od < body_start || od > end_of_data) {
        return Verdict::Bad(FrameError::BadHeader {
            field: "optional_data_offset",
            value: u64::from(f.optional_data_offset),
        });
    }
    let stored = data.get(end_of_data..len).and_then(|s| <[u8; CHECKSUM_LEN]>::try_from(s).ok());
    let Some(stored) = stored else {
        return if eof {
            Verdict::Bad(FrameError::Truncated { have: data.len() as u64, need: len64 })
        } else {
            Verdict::NeedMore { need: len }
        };
    };
    let stored = u32::from_le_bytes(stored);
    let verified = if f.has_checksum {
        let computed = sum(end_of_data);
        if computed != stored {
            return Verdict::Bad(FrameError::BadChecksum { stored, computed });
        }
        true
    } else {
        // Without a checksum the only evidence that `size` is right is that
        // the next record starts (or the stream ends) exactly there.
        match data.get(len..len + 8) {
            Some(next) if looks_like_frame_start(next) => {}
            Some(_) => return Verdict::Bad(FrameError::Unconfirmed),
            None if eof && data.len() == len => {}
            None if eof => return Verdict::Bad(FrameError::Unconfirmed),
            None => return Verdict::NeedMore { need: len + 8 },
        }
        false
    };
    Verdict::Fits(Fit { len, stored, verified })
}

/// The frame that [`check_frame`] found to fit at the start of `data`.
pub(crate) fn frame_at(data: &[u8], flavour: Flavour, fit: Fit) -> Result<Frame<'_>, FrameError> {
    let Some(header) = RecordHeader::parse(data) else {
        return Err(FrameError::Truncated { have: data.len() as u64, need: DRF_HEADER_LEN as u64 });
    };
    let bad_offset = || FrameError::BadHeader { field: "offset", value: u64::from(header.offset) };
    let Some(bytes) = data.get(..fit.len) else { return Err(bad_offset()) };
    let body_start = 4 + usize::from(header.offset);
    let end_of_data = fit.len.saturating_sub(CHECKSUM_LEN);
    let od = header.optional_data_offset as usize;
    let body_end = if od != 0 { od } else { end_of_data };
    let (Some(body), optional) =
        (bytes.get(body_start..body_end), if od != 0 { bytes.get(od..end_of_data) } else { None })
    else {
        return Err(bad_offset());
    };
    Ok(Frame {
        header,
        flavour,
        body,
        optional,
        checksum: fit.stored,
        checksum_verified: fit.verified,
        bytes,
    })
}

/// Encodes one record: `header` (its `size`, `offset` and
/// `optional_data_offset` are recomputed; everything else is written as
/// given), `body` (record type header + data), optional data, and the
/// checksum (always the true sum, whether or not flags bit 0 is set).
pub fn encode_frame(
    header: &RecordHeader,
    body: &[u8],
    optional: Option<&[u8]>,
    flavour: Flavour,
) -> Vec<u8> {
    let opt_len = optional.map_or(0, <[u8]>::len);
    let len = MIN_RECORD_LEN + body.len() + opt_len;
    let mut h = *header;
    h.offset = STANDARD_OFFSET;
    h.size = match flavour {
        Flavour::BlueView => (len - MIN_RECORD_LEN) as u32,
        Flavour::Reson | Flavour::Auto => len as u32,
    };
    h.optional_data_offset =
        if optional.is_some() { (DRF_HEADER_LEN + body.len()) as u32 } else { 0 };
    let mut out = Vec::with_capacity(len);
    out.extend_from_slice(&h.to_bytes());
    out.extend_from_slice(body);
    if let Some(o) = optional {
        out.extend_from_slice(o);
    }
    let sum = checksum(&out);
    out.extend_from_slice(&sum.to_le_bytes());
    out
}
