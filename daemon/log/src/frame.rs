//! MCAP record framing and chunk decompression, with every length, size
//! and offset the file claims checked against what the input can hold and
//! against a documented maximum before anything is allocated for it.
//!
//! Why not mcap's `LinearReader` (0.24): it has one `record_length_limit`
//! for both a record's length and a chunk's decompressed size, so a limit
//! that lets a well-compressed chunk through (more than the file's size)
//! lets any record claim that much too; and when a chunk's zstd frame ends
//! before its `uncompressed_size`, its decompress loop asks the decoder for
//! more output from no input forever. The framing is an opcode and a length
//! per record and a chunk is one compressed stream, so the reader does both
//! itself and hands the mcap crate only whole, bounded record bodies to
//! parse.

use crate::layout::prefixes_fit;
use mcap::records::{ChunkHeader, Record, op};
use std::io::{self, Read};
use std::ops::Range;

/// The largest chunk, decompressed, the reader accepts: the writer's
/// largest (`log.chunk_size_kib` is validated to at most 1 GiB) plus room
/// for the message that closes it, which may run past the size.
pub const MAX_CHUNK_BYTES: u64 = (1 << 30) + (1 << 28);

/// The largest record the reader accepts, whatever the input's length.
/// A chunk record is at most its decompressed size plus framing.
pub const MAX_RECORD_BYTES: u64 = MAX_CHUNK_BYTES;

/// How many times zstd can expand its input at most: a 4-byte RLE block
/// makes at most 128 KiB, so 32768; doubled for margin.
const ZSTD_MAX_RATIO: u64 = 1 << 16;

/// A zstd chunk that claims at most this many times its compressed size
/// (a log's chunks claim about twice theirs) is decompressed in one call
/// into a buffer of the claimed size; one that claims more is decompressed
/// as a stream, its buffer growing only as output comes.
const ZSTD_ONE_CALL_RATIO: u64 = 64;

/// What a reader keeps from one chunk to the next: the buffer the last one
/// was decompressed into (its capacity) and zstd's decompression context.
#[derive(Default)]
pub(crate) struct Inflater {
    pub buffer: Vec<u8>,
    zstd: Option<zstd::bulk::Decompressor<'static>>,
}

/// How many times LZ4 can expand its input at most: each length byte adds
/// at most 255 output bytes, so about 255; doubled for margin.
const LZ4_MAX_RATIO: u64 = 1 << 9;

pub(crate) const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// An opcode and a length.
const RECORD_HEADER: usize = 9;

/// Why a file stops being readable where it does.
#[derive(Debug, thiserror::Error)]
pub enum Damage {
    #[error("file ends before its footer (cut off)")]
    CutOff,
    #[error("file ends {have} bytes into a record of {len} (opcode 0x{opcode:02x}) (cut off)")]
    EndsInRecord { opcode: u8, len: u64, have: u64 },
    #[error("not an MCAP file (bad magic)")]
    BadMagic,
    #[error(
        "record (opcode 0x{opcode:02x}) claims {len} bytes, but only {remaining} follow \
         (cut off, or its length is damaged)"
    )]
    RecordPastEnd { opcode: u8, len: u64, remaining: u64 },
    #[error("record (opcode 0x{opcode:02x}) claims {len} bytes, more than {max}")]
    RecordTooLong { opcode: u8, len: u64, max: u64 },
    /// A record that does not parse where the stream of records is intact.
    #[error("bad record (opcode 0x{opcode:02x}): {source}")]
    BadRecord { opcode: u8, source: mcap::McapError },
    #[error("bad record (opcode 0x{opcode:02x}): {what}")]
    Malformed { opcode: u8, what: &'static str },
    #[error(
        "chunk claims {claimed} bytes uncompressed (uncompressed_size), more than {max}, {}",
        bound(*.max, *.compressed, .compression)
    )]
    ChunkTooLarge { claimed: u64, max: u64, compressed: u64, compression: String },
    #[error("chunk compression {0:?} is not supported")]
    Compression(String),
    #[error("chunk claims {claimed} bytes uncompressed but its data holds {}", describe(*.got, *.claimed))]
    ChunkSize { claimed: u64, got: u64 },
    #[error("chunk does not decompress ({compression}): {source}")]
    Decompress { compression: String, source: io::Error },
    #[error("chunk CRC 0x{saved:08x}, its data 0x{calculated:08x}")]
    ChunkCrc { saved: u32, calculated: u32 },
    #[error(
        "record at chunk byte {at} (opcode 0x{opcode:02x}) claims {len} bytes, \
         but only {remaining} follow in the chunk"
    )]
    ChunkRecordPastEnd { at: u64, opcode: u8, len: u64, remaining: u64 },
    #[error("chunk content ends inside a record header at chunk byte {at}")]
    ChunkEndsInHeader { at: u64 },
}

fn bound(max: u64, compressed: u64, compression: &str) -> String {
    if max == MAX_CHUNK_BYTES {
        "the reader's maximum".to_string()
    } else {
        format!("the most {compressed} bytes of {compression:?} can expand to")
    }
}

fn describe(got: u64, claimed: u64) -> String {
    if got > claimed { "more".to_string() } else { got.to_string() }
}

/// Where reading stopped.
#[derive(Debug)]
pub(crate) enum Stop {
    Damage { offset: u64, reason: Damage },
    Io { offset: u64, source: io::Error },
}

/// One record as it sits in the file.
pub(crate) struct Frame {
    /// Byte offset of the opcode in the file.
    pub offset: u64,
    pub opcode: u8,
    pub body: Vec<u8>,
}

/// Records, one at a time, from a byte source of known or unknown length.
pub(crate) struct Framer<R> {
    src: R,
    /// Bytes consumed so far.
    offset: u64,
    /// The input's length, when known: no record may claim more than what
    /// is left of it.
    len: Option<u64>,
}

impl<R: Read> Framer<R> {
    pub fn new(src: R, len: Option<u64>) -> Self {
        Self { src, offset: 0, len }
    }

    pub fn offset(&self) -> u64 {
        self.offset
    }

    fn damage(&self, offset: u64, reason: Damage) -> Stop {
        Stop::Damage { offset, reason }
    }

    /// Reads into `buf` until it is full or the input ends; how much came.
    fn fill(&mut self, buf: &mut [u8]) -> Result<usize, Stop> {
        let mut n = 0;
        while n < buf.len() {
            let rest = buf.get_mut(n..).unwrap_or_default();
            match self.src.read(rest) {
                Ok(0) => break,
                Ok(k) => {
                    n += k;
                    self.offset += k as u64;
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(source) => return Err(Stop::Io { offset: self.offset, source }),
            }
        }
        Ok(n)
    }

    /// The 8-byte magic at the start or after the footer.
    pub fn magic(&mut self) -> Result<(), Stop> {
        let at = self.offset;
        let mut m = [0u8; 8];
        match self.fill(&mut m)? {
            8 if &m == MAGIC => Ok(()),
            8 => Err(self.damage(at, Damage::BadMagic)),
            _ => Err(self.damage(at, Damage::CutOff)),
        }
    }

    /// The next record; `None` when the input ends between records.
    pub fn next_frame(&mut self) -> Result<Option<Frame>, Stop> {
        let offset = self.offset;
        let mut head = [0u8; RECORD_HEADER];
        match self.fill(&mut head)? {
            0 => return Ok(None),
            RECORD_HEADER => {}
            _ => return Err(self.damage(offset, Damage::CutOff)),
        }
        let [opcode, l0, l1, l2, l3, l4, l5, l6, l7] = head;
        let len = u64::from_le_bytes([l0, l1, l2, l3, l4, l5, l6, l7]);
        if let Some(total) = self.len {
            let remaining = total.saturating_sub(self.offset);
            if len > remaining {
                return Err(self.damage(offset, Damage::RecordPastEnd { opcode, len, remaining }));
            }
        }
        if len > MAX_RECORD_BYTES {
            let max = MAX_RECORD_BYTES;
            return Err(self.damage(offset, Damage::RecordTooLong { opcode, len, max }));
        }
        // Only a length checked against the input's is trusted for the
        // allocation up front; otherwise the buffer grows as bytes come.
        let hint = if self.len.is_some() { len } else { len.min(1 << 16) };
        let mut body = Vec::with_capacity(usize::try_from(hint).unwrap_or(0));
        let got = (&mut self.src)
            .take(len)
            .read_to_end(&mut body)
            .map_err(|source| Stop::Io { offset: self.offset, source })?;
        self.offset += got as u64;
        if (got as u64) < len {
            let reason = Damage::EndsInRecord { opcode, len, have: got as u64 };
            return Err(self.damage(offset, reason));
        }
        Ok(Some(Frame { offset, opcode, body }))
    }
}

/// Parses a record body, after checking its length prefixes against it
/// (see [`crate::layout`]): the mcap crate reserves by them, and slices an
/// attachment by its fields, without checking.
pub(crate) fn parse(opcode: u8, body: &[u8]) -> Result<Record<'static>, Damage> {
    if !prefixes_fit(opcode, body) {
        return Err(Damage::Malformed { opcode, what: "a length prefix runs past the record" });
    }
    mcap::parse_record(opcode, body)
        .map(Record::into_owned)
        .map_err(|source| Damage::BadRecord { opcode, source })
}

/// A chunk's records, decompressed and CRC-checked, one at a time.
pub(crate) struct ChunkRecords {
    /// Byte offset of the chunk record in the file.
    pub offset: u64,
    content: Vec<u8>,
    pos: usize,
}

impl ChunkRecords {
    /// Decompresses a chunk record's body whole, checking its claimed size
    /// before and its CRC (when the writer gave one) after. The records
    /// inside are framed as they are read: without a CRC, those before a
    /// damaged record length are yielded.
    /// `inflater` is what the chunk before left (see [`Inflater`]), so a
    /// log's chunks are decompressed without a fresh buffer and context each.
    pub fn open(offset: u64, body: &[u8], inflater: &mut Inflater) -> Result<Self, Damage> {
        if !prefixes_fit(op::CHUNK, body) {
            let what = "a length prefix runs past the record";
            return Err(Damage::Malformed { opcode: op::CHUNK, what });
        }
        // Borrowed: the compressed bytes are not copied.
        let record = mcap::parse_record(op::CHUNK, body)
            .map_err(|source| Damage::BadRecord { opcode: op::CHUNK, source })?;
        let Record::Chunk { header, data } = record else {
            return Err(Damage::Malformed { opcode: op::CHUNK, what: "not a chunk" });
        };
        let content = decompress(&header, &data, inflater)?;
        if header.uncompressed_crc != 0 {
            let calculated = crc32fast::hash(&content);
            if calculated != header.uncompressed_crc {
                return Err(Damage::ChunkCrc { saved: header.uncompressed_crc, calculated });
            }
        }
        Ok(Self { offset, content, pos: 0 })
    }

    /// The next record's opcode and the range of its body in
    /// [`Self::body`]; `None` at the chunk's end.
    pub fn next_record(&mut self) -> Option<Result<(u8, Range<usize>), Damage>> {
        let rest = self.content.get(self.pos..).unwrap_or_default();
        if rest.is_empty() {
            return None;
        }
        let at = self.pos as u64;
        let Some((&[opcode, l0, l1, l2, l3, l4, l5, l6, l7], rest)) = rest.split_first_chunk()
        else {
            self.pos = self.content.len();
            return Some(Err(Damage::ChunkEndsInHeader { at }));
        };
        let len = u64::from_le_bytes([l0, l1, l2, l3, l4, l5, l6, l7]);
        let remaining = rest.len() as u64;
        if len > remaining {
            self.pos = self.content.len();
            return Some(Err(Damage::ChunkRecordPastEnd { at, opcode, len, remaining }));
        }
        // `len <= remaining`, a slice length, so both fit in usize.
        let start = self.pos + RECORD_HEADER;
        let end = start + len as usize;
        self.pos = end;
        Some(Ok((opcode, start..end)))
    }

    pub fn body(&self, range: Range<usize>) -> &[u8] {
        self.content.get(range).unwrap_or_default()
    }

    /// The decompressed buffer, for the next chunk to reuse.
    pub fn into_buffer(self) -> Vec<u8> {
        self.content
    }
}

/// Decompresses a chunk's data into exactly the size it claims, after
/// checking that size against [`MAX_CHUNK_BYTES`] and against what its
/// compressed bytes can expand to. Output is allocated as it is produced,
/// never by the claim, and stops one byte past it; except that a zstd
/// chunk claiming at most [`ZSTD_ONE_CALL_RATIO`] times its compressed
/// bytes is decompressed in one call into the claimed size plus one byte
/// (the same result, without streaming's copy through its window).
fn decompress(h: &ChunkHeader, data: &[u8], inflater: &mut Inflater) -> Result<Vec<u8>, Damage> {
    let claimed = h.uncompressed_size;
    let compressed = data.len() as u64;
    let ratio = match h.compression.as_str() {
        "" => 1,
        "zstd" => ZSTD_MAX_RATIO,
        "lz4" => LZ4_MAX_RATIO,
        other => return Err(Damage::Compression(other.to_string())),
    };
    let max = MAX_CHUNK_BYTES.min(compressed.saturating_mul(ratio));
    if claimed > max {
        let compression = h.compression.clone();
        return Err(Damage::ChunkTooLarge { claimed, max, compressed, compression });
    }
    let derr = |source| Damage::Decompress { compression: h.compression.clone(), source };
    let mut out = std::mem::take(&mut inflater.buffer);
    let limit = claimed.saturating_add(1);
    if h.compression == "zstd"
        && claimed <= compressed.saturating_mul(ZSTD_ONE_CALL_RATIO)
        && let Some(n) = zstd_one_call(data, limit, &mut out, &mut inflater.zstd)
    {
        out.truncate(n);
        if n as u64 != claimed {
            return Err(Damage::ChunkSize { claimed, got: n as u64 });
        }
        return Ok(out);
    }
    // Streamed (or the one call failed: the stream says why, as always).
    out.clear();
    match h.compression.as_str() {
        "zstd" => {
            let dec = zstd::stream::read::Decoder::with_buffer(data).map_err(derr)?;
            dec.take(limit).read_to_end(&mut out).map_err(derr)?;
        }
        "lz4" => {
            let dec = lz4::Decoder::new(data).map_err(derr)?;
            dec.take(limit).read_to_end(&mut out).map_err(derr)?;
        }
        _ => out.extend_from_slice(data),
    }
    if out.len() as u64 != claimed {
        return Err(Damage::ChunkSize { claimed, got: out.len() as u64 });
    }
    Ok(out)
}

/// Decompresses `data` into the first `limit` bytes of `out` (resized to
/// that: only bytes past its old length are zeroed), in one call with the
/// reused context; the bytes written, or none when it fails (damaged, or
/// more than `limit`).
fn zstd_one_call(
    data: &[u8],
    limit: u64,
    out: &mut Vec<u8>,
    ctx: &mut Option<zstd::bulk::Decompressor<'static>>,
) -> Option<usize> {
    let limit = usize::try_from(limit).ok()?;
    if ctx.is_none() {
        *ctx = zstd::bulk::Decompressor::new().ok();
    }
    let dec = ctx.as_mut()?;
    out.resize(limit, 0);
    let room = out.get_mut(..limit)?;
    dec.decompress_to_buffer(data, room).ok()
}
