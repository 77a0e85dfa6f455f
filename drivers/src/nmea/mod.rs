//! NMEA 0183: checksum-validated, talker-agnostic sentences; encoder for the simulator.
//!
//! [`NmeaDecoder`] is a streaming line decoder: feed it bytes as they arrive
//! (serial reads, UDP datagrams, file blocks) with the host receive time of
//! each chunk; chunk boundaries may fall anywhere. It resynchronises on every
//! `$`/`!`, so a sentence cut short by a new one loses only the fragment. A
//! `*hh` checksum, when present, must match or the sentence is rejected and
//! counted; sentences without one are kept and marked [`Checksum::Unchecked`].
//! Lines may carry a host ISO-8601 receive stamp before the sentence, as data
//! loggers write them; it is exposed as [`NmeaRecord::host_time_ns`].

mod encode;
pub(crate) mod num;
mod sentence;

pub use encode::{encode, encode_into};
pub use sentence::{
    Date, Dbt, Dpt, FieldError, Gga, Gll, Hdg, Hdt, Mtw, Pashr, Phtro, Psxn, RawSentence, Rmc, Rot,
    SensorTime, Sentence, TYPED_KINDS, TimeOfDay, Vtg, Zda,
};

use crate::rx::RxTime;
use crate::summary::DecodeSummary;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Longest sentence accepted, start character to checksum. NMEA says 82;
/// proprietary INS sentences run longer, so the guard is generous.
pub const MAX_SENTENCE_LEN: usize = 256;
/// Longest line (host stamp + sentences) buffered while waiting for its end;
/// past this the buffered bytes are garbage, not a sentence.
pub const MAX_LINE_LEN: usize = 1024;

/// How far the sentence's integrity was checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Checksum {
    /// `*hh` present and matching.
    Valid,
    /// The sentence carried no checksum (some instruments send none).
    Unchecked,
}

/// One decoded sentence with where and when it arrived.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NmeaRecord {
    /// Host receive time of the chunk holding the sentence's first byte.
    pub rx: RxTime,
    /// Byte offset of the `$`/`!` in the stream.
    pub offset: u64,
    /// Host stamp written before the sentence by a logger, ns since the Unix epoch.
    pub host_time_ns: Option<i64>,
    /// Two-letter talker (`GP`, `IN`, `HE`); `None` for proprietary sentences.
    pub talker: Option<[u8; 2]>,
    pub checksum: Checksum,
    pub sentence: Sentence,
}

impl NmeaRecord {
    /// The talker as text (`"GP"`), empty for proprietary sentences.
    pub fn talker_str(&self) -> &str {
        self.talker.as_ref().and_then(|t| std::str::from_utf8(t).ok()).unwrap_or("")
    }
    /// The sentence's own time, if it carries one.
    pub fn sensor_time(&self) -> Option<SensorTime> {
        self.sentence.sensor_time()
    }
}

/// Why a single sentence could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NmeaError {
    #[error("no `$` or `!` sentence start")]
    NoStart,
    #[error("sentence is {len} bytes, longer than {MAX_SENTENCE_LEN}")]
    TooLong { len: usize },
    #[error("checksum field {0:?} is not two hex digits")]
    ChecksumField(String),
    #[error("bad checksum: computed {computed:02X}, sentence says {stated:02X}")]
    BadChecksum { computed: u8, stated: u8 },
    #[error("byte 0x{byte:02X} at position {pos} is not printable ASCII")]
    NotPrintable { pos: usize, byte: u8 },
    #[error("address field {0:?} is not a sentence type")]
    BadAddress(String),
    #[error(transparent)]
    Field(#[from] FieldError),
}

/// A sentence decoded on its own (no stream, no host stamp).
#[derive(Debug, Clone, PartialEq)]
pub struct Parsed {
    pub talker: Option<[u8; 2]>,
    pub checksum: Checksum,
    pub sentence: Sentence,
}

/// XOR of the bytes between the start character and `*`.
pub fn checksum(body: &[u8]) -> u8 {
    body.iter().fold(0u8, |acc, &b| acc ^ b)
}

/// XOR checksum and whether every byte is printable ASCII, in one pass.
fn checksum_and_printable(body: &[u8]) -> (u8, bool) {
    let mut sum = 0u8;
    let mut odd = 0u8;
    for &b in body {
        sum ^= b;
        // Printable is 0x20..=0x7E: below 0x20 or at/above 0x7F sets a flag.
        odd |= u8::from(b < 0x20) | u8::from(b > 0x7e);
    }
    (sum, odd == 0)
}

fn not_printable(body: &[u8]) -> NmeaError {
    let pos = body.iter().position(|&b| !(0x20..=0x7e).contains(&b)).unwrap_or(0);
    NmeaError::NotPrintable { pos: pos + 1, byte: body.get(pos).copied().unwrap_or(0) }
}

fn hex_digit(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'A'..=b'F' => Some(b - b'A' + 10),
        b'a'..=b'f' => Some(b - b'a' + 10),
        _ => None,
    }
}

fn trim_end(mut s: &[u8]) -> &[u8] {
    while let Some((last, rest)) = s.split_last() {
        if last.is_ascii_whitespace() {
            s = rest;
        } else {
            break;
        }
    }
    s
}

fn trim(mut s: &[u8]) -> &[u8] {
    while let Some((first, rest)) = s.split_first() {
        if first.is_ascii_whitespace() {
            s = rest;
        } else {
            break;
        }
    }
    trim_end(s)
}

/// The checked envelope of a sentence.
struct Frame<'a> {
    start: u8,
    body: &'a [u8],
    checksum: Checksum,
    /// Bytes after `*hh` on the same line that belong to no sentence.
    trailing: usize,
}

/// Splits `seg` (starting at `$`/`!`, trailing whitespace removed) into its
/// body and verifies the checksum and the characters.
fn frame(seg: &[u8]) -> Result<Frame<'_>, NmeaError> {
    let Some((&start, after)) = seg.split_first() else { return Err(NmeaError::NoStart) };
    if start != b'$' && start != b'!' {
        return Err(NmeaError::NoStart);
    }
    if seg.len() > MAX_SENTENCE_LEN {
        return Err(NmeaError::TooLong { len: seg.len() });
    }
    let (body, checksum, trailing) = match memchr::memchr(b'*', after) {
        Some(star) => {
            let body = after.get(..star).unwrap_or(&[]);
            let hh = after.get(star + 1..).unwrap_or(&[]);
            let stated = match hh {
                [h, l, ..] => hex_digit(*h).zip(hex_digit(*l)).map(|(h, l)| h << 4 | l),
                _ => None,
            }
            .ok_or_else(|| NmeaError::ChecksumField(String::from_utf8_lossy(hh).into_owned()))?;
            let (computed, printable) = checksum_and_printable(body);
            if computed != stated {
                return Err(NmeaError::BadChecksum { computed, stated });
            }
            if !printable {
                return Err(not_printable(body));
            }
            (body, Checksum::Valid, trim(hh.get(2..).unwrap_or(&[])).len())
        }
        None => {
            if !checksum_and_printable(after).1 {
                return Err(not_printable(after));
            }
            (after, Checksum::Unchecked, 0)
        }
    };
    Ok(Frame { start, body, checksum, trailing })
}

/// Address → (talker, counting kind).
fn split_address(address: &[u8]) -> Result<(Option<[u8; 2]>, &[u8]), NmeaError> {
    let ok = (2..=10).contains(&address.len())
        && address.iter().all(|b| b.is_ascii_uppercase() || b.is_ascii_digit());
    if !ok {
        return Err(NmeaError::BadAddress(String::from_utf8_lossy(address).into_owned()));
    }
    match address {
        [b'P', ..] => Ok((None, address)),
        [a, b, kind @ ..] if address.len() == 5 => Ok((Some([*a, *b]), kind)),
        _ => Ok((None, address)),
    }
}

/// Decoded sentence plus the field problem that made it fall back to raw.
struct Decoded {
    talker: Option<[u8; 2]>,
    checksum: Checksum,
    sentence: Sentence,
    field_error: Option<FieldError>,
    trailing: usize,
}

fn decode_frame(seg: &[u8]) -> Result<Decoded, NmeaError> {
    let fr = frame(seg)?;
    let comma = memchr::memchr(b',', fr.body);
    let (address, data) = match comma {
        Some(c) => (fr.body.get(..c).unwrap_or(&[]), fr.body.get(c + 1..).unwrap_or(&[])),
        None => (fr.body, &[][..]),
    };
    let (talker, kind) = split_address(address)?;
    let raw = |kind: &[u8]| {
        Sentence::Raw(RawSentence {
            kind: String::from_utf8_lossy(kind).into_owned(),
            start: char::from(fr.start),
            body: String::from_utf8_lossy(fr.body).into_owned(),
        })
    };
    let (sentence, field_error) = match sentence::parse_typed(kind, data) {
        Ok(Some(s)) => (s, None),
        Ok(None) => (raw(kind), None),
        Err(e) => (raw(kind), Some(e)),
    };
    Ok(Decoded { talker, checksum: fr.checksum, sentence, field_error, trailing: fr.trailing })
}

/// Decodes one sentence (`$…*hh`, trailing CR/LF allowed). A field that
/// cannot be read is an error here; the stream decoder instead keeps such a
/// sentence raw and reports it.
pub fn parse_sentence(text: &[u8]) -> Result<Parsed, NmeaError> {
    let d = decode_frame(trim_end(text))?;
    if let Some(e) = d.field_error {
        return Err(NmeaError::Field(e));
    }
    Ok(Parsed { talker: d.talker, checksum: d.checksum, sentence: d.sentence })
}

/// Which receive time applies to a stream offset: bytes buffered from
/// earlier chunks keep the time of the chunk they came in.
#[derive(Clone, Copy)]
struct RxMap<'a> {
    chunk_start: u64,
    /// (stream offset, receive time) of each earlier chunk in the line buffer.
    earlier: &'a [(u64, RxTime)],
    current: RxTime,
}

impl RxMap<'_> {
    fn at(&self, offset: u64) -> RxTime {
        if offset >= self.chunk_start {
            return self.current;
        }
        self.earlier
            .iter()
            .rev()
            .find(|(start, _)| *start <= offset)
            .or(self.earlier.first())
            .map_or(self.current, |(_, rx)| *rx)
    }
}

/// Drops chunk entries wholly before `from`, keeping the one that covers it.
fn trim_chunks(chunks: &mut Vec<(u64, RxTime)>, from: u64) {
    let keep = chunks.iter().rposition(|(start, _)| *start <= from).unwrap_or(0);
    chunks.drain(..keep);
}

/// Streaming NMEA decoder. See the module documentation.
#[derive(Debug, Default)]
pub struct NmeaDecoder {
    pending: Vec<u8>,
    pending_start: u64,
    pending_chunks: Vec<(u64, RxTime)>,
    fed: u64,
    skipped: u64,
    bad_checksum: u64,
    unchecked: u64,
    typed_counts: [u64; TYPED_KINDS.len()],
    raw_counts: BTreeMap<String, u64>,
    problems: DecodeSummary,
}

impl NmeaDecoder {
    pub fn new() -> Self {
        Self::default()
    }

    /// Decodes every sentence completed by `chunk`, appending them to `out`.
    /// `rx` is when the chunk's first byte arrived.
    pub fn feed(&mut self, chunk: &[u8], rx: RxTime, out: &mut Vec<NmeaRecord>) {
        let chunk_start = self.fed;
        self.fed += chunk.len() as u64;
        let mut earlier = std::mem::take(&mut self.pending_chunks);
        let map = RxMap { chunk_start, earlier: &earlier, current: rx };
        let mut pos = 0usize;
        if !self.pending.is_empty() {
            match memchr::memchr2(b'\n', b'\r', chunk) {
                None => {
                    self.pending.extend_from_slice(chunk);
                    earlier.push((chunk_start, rx));
                    let map = RxMap { chunk_start: self.fed, earlier: &earlier, current: rx };
                    self.guard_pending(map, out);
                    trim_chunks(&mut earlier, self.pending_start);
                    self.pending_chunks = earlier;
                    return;
                }
                Some(end) => {
                    let mut line = std::mem::take(&mut self.pending);
                    line.extend_from_slice(chunk.get(..end).unwrap_or(&[]));
                    self.line(&line, self.pending_start, map, false, out);
                    line.clear();
                    self.pending = line;
                    pos = end + 1;
                }
            }
        }
        let rest = chunk.get(pos..).unwrap_or(&[]);
        let mut at = 0usize;
        for end in memchr::memchr2_iter(b'\n', b'\r', rest) {
            if end > at {
                self.line(
                    rest.get(at..end).unwrap_or(&[]),
                    chunk_start + (pos + at) as u64,
                    map,
                    false,
                    out,
                );
            }
            at = end + 1;
        }
        let tail = rest.get(at..).unwrap_or(&[]);
        if !tail.is_empty() {
            self.pending.extend_from_slice(tail);
            self.pending_start = chunk_start + (pos + at) as u64;
            let map = RxMap { chunk_start, earlier: &[], current: rx };
            self.guard_pending(map, out);
            earlier.clear();
            earlier.push((self.pending_start, rx));
            self.pending_chunks = earlier;
        }
    }

    /// Ends the stream: a last line without terminator is decoded, except
    /// that a sentence without checksum is taken as cut off.
    pub fn finish(&mut self, out: &mut Vec<NmeaRecord>) {
        if self.pending.is_empty() {
            return;
        }
        let line = std::mem::take(&mut self.pending);
        let chunks = std::mem::take(&mut self.pending_chunks);
        let map = RxMap { chunk_start: self.fed, earlier: &chunks, current: RxTime::default() };
        self.line(&line, self.pending_start, map, true, out);
    }

    /// Keeps the line buffer bounded: a line this long is garbage, except a
    /// sentence starting near its end, which is kept.
    fn guard_pending(&mut self, map: RxMap, out: &mut Vec<NmeaRecord>) {
        if self.pending.len() <= MAX_LINE_LEN {
            return;
        }
        let line = std::mem::take(&mut self.pending);
        let keep_from = memchr::memrchr2(b'$', b'!', &line)
            .filter(|&p| line.len() - p <= MAX_SENTENCE_LEN)
            .unwrap_or(line.len());
        let (junk, keep) = line.split_at_checked(keep_from).unwrap_or((&line, &[]));
        self.line(junk, self.pending_start, map, true, out);
        let keep_start = self.pending_start + keep_from as u64;
        self.pending = keep.to_vec();
        self.pending_start = keep_start;
    }

    /// Records a problem; the text is only built while it will be kept, so
    /// a stream of garbage costs counting, not formatting.
    fn note(&mut self, offset: u64, reason: impl FnOnce() -> String) {
        if self.problems.errors.len() < crate::summary::MAX_KEPT_ISSUES {
            self.problems.issue(offset, reason());
        } else {
            self.problems.errors_total += 1;
        }
    }

    fn junk(&mut self, bytes: &[u8], offset: u64, what: &str) {
        let t = trim(bytes);
        if !t.is_empty() {
            self.skipped += t.len() as u64;
            self.note(offset, || format!("{} bytes {what}", t.len()));
        }
    }

    fn reject(&mut self, len: usize, offset: u64, reason: impl FnOnce() -> String) {
        self.skipped += len as u64;
        self.note(offset, reason);
    }

    /// One line (no terminator): optional host stamp, then one or more sentences.
    fn line(
        &mut self,
        line: &[u8],
        offset: u64,
        map: RxMap,
        cut_off: bool,
        out: &mut Vec<NmeaRecord>,
    ) {
        let Some(first) = memchr::memchr2(b'$', b'!', line) else {
            self.junk(line, offset, "outside any sentence");
            return;
        };
        let (prefix, rest) = line.split_at_checked(first).unwrap_or((&[], line));
        let host_time_ns = if prefix.is_empty() {
            None
        } else {
            let stamp = num::parse_iso8601(trim(prefix));
            if stamp.is_none() {
                self.junk(prefix, offset, "before a sentence are not a host time stamp");
            }
            stamp
        };
        let rest_off = offset + first as u64;
        let mut seg_start = 0usize;
        loop {
            let next = rest
                .get(seg_start + 1..)
                .and_then(|r| memchr::memchr2(b'$', b'!', r))
                .map(|i| seg_start + 1 + i);
            let seg = rest.get(seg_start..next.unwrap_or(rest.len())).unwrap_or(&[]);
            let seg_off = rest_off + seg_start as u64;
            self.sentence(
                seg,
                seg_off,
                next.is_some() || cut_off,
                host_time_ns,
                map.at(seg_off),
                out,
            );
            match next {
                Some(n) => seg_start = n,
                None => break,
            }
        }
    }

    fn sentence(
        &mut self,
        seg: &[u8],
        offset: u64,
        interrupted: bool,
        host_time_ns: Option<i64>,
        rx: RxTime,
        out: &mut Vec<NmeaRecord>,
    ) {
        let seg = trim_end(seg);
        let d = match decode_frame(seg) {
            Ok(d) => d,
            Err(e) => {
                if matches!(e, NmeaError::BadChecksum { .. }) {
                    self.bad_checksum += 1;
                }
                self.reject(seg.len(), offset, || e.to_string());
                return;
            }
        };
        if d.checksum == Checksum::Unchecked && interrupted {
            self.reject(seg.len(), offset, || {
                "sentence without checksum cut off before its line ended".to_string()
            });
            return;
        }
        if d.trailing > 0 {
            self.skipped += d.trailing as u64;
            let n = d.trailing;
            self.note(offset, || format!("{n} bytes after the checksum"));
        }
        if let Some(e) = &d.field_error {
            self.note(offset, || e.to_string());
        }
        if d.checksum == Checksum::Unchecked {
            self.unchecked += 1;
        }
        match d.sentence.typed_index() {
            Some(i) => {
                if let Some(n) = self.typed_counts.get_mut(i) {
                    *n += 1;
                }
            }
            None => {
                crate::summary::count_kind(&mut self.raw_counts, d.sentence.kind(), 1);
            }
        }
        out.push(NmeaRecord {
            rx,
            offset,
            host_time_ns,
            talker: d.talker,
            checksum: d.checksum,
            sentence: d.sentence,
        });
    }

    /// Sentences accepted without a checksum.
    pub fn unchecked(&self) -> u64 {
        self.unchecked
    }

    /// Counts so far (format `nmea`, keys = sentence type).
    pub fn summary(&self) -> DecodeSummary {
        let mut s = self.problems.clone();
        s.format = "nmea".into();
        s.bytes = self.fed;
        s.skipped_bytes = self.skipped;
        s.bad_checksum = self.bad_checksum;
        let mut records = self.raw_counts.clone();
        for (kind, &n) in TYPED_KINDS.iter().zip(self.typed_counts.iter()) {
            if n > 0 {
                crate::summary::count_kind(&mut records, kind, n);
            }
        }
        s.records = records;
        s
    }
}

/// Decodes a whole byte buffer (a log file) as one chunk received at `rx`.
pub fn decode_nmea(bytes: &[u8], rx: RxTime) -> (Vec<NmeaRecord>, DecodeSummary) {
    let mut dec = NmeaDecoder::new();
    let mut out = Vec::new();
    dec.feed(bytes, rx, &mut out);
    dec.finish(&mut out);
    (out, dec.summary())
}

/// What `seafuse decode --format nmea` prints (see [`NmeaSummariser`]).
pub fn decode_nmea_summary(bytes: &[u8]) -> DecodeSummary {
    let mut s = NmeaSummariser::new();
    crate::summary::Summarise::push(&mut s, bytes);
    crate::summary::Summarise::finish(s)
}

/// What `seafuse decode --format nmea` prints, tallied chunk by chunk.
#[derive(Debug, Default)]
pub struct NmeaSummariser {
    decoder: NmeaDecoder,
    out: Vec<NmeaRecord>,
}

impl NmeaSummariser {
    pub fn new() -> Self {
        Self { decoder: NmeaDecoder::new(), out: Vec::new() }
    }
}

impl crate::summary::Summarise for NmeaSummariser {
    fn push(&mut self, chunk: &[u8]) {
        // Bounded blocks bound the sentences held between clears.
        for block in chunk.chunks(1 << 16) {
            self.decoder.feed(block, RxTime::default(), &mut self.out);
            self.out.clear();
        }
    }

    fn finish(mut self) -> DecodeSummary {
        self.decoder.finish(&mut self.out);
        self.decoder.summary()
    }
}
