//! Streaming decoder: bytes in any chunking → records, with resync,
//! skipped-byte counts and errors at absolute byte offsets.

use memchr::memmem;

use super::frame::{
    DEFAULT_MAX_RECORD_LEN, Frame, Framing, Verdict, check_frame, could_be_frame_start, frame_at,
    header_missing,
};
use super::network::{
    Dropped, NF_LEN, NetworkFrame, Reassembled, Reassembler, packet_cap, pending_bound,
};
use super::sync::{DrfSearch, network_frame_finder};
use super::{Flavour, FrameError};
use crate::bytesum::ByteSums;
use crate::held::Held;
use crate::summary::DecodeSummary;

/// How records arrive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StreamMode {
    /// Bare DRFs one after another, as in a `.s7k` file.
    #[default]
    File,
    /// DRFs wrapped in 36-byte network frames, as on a 7k TCP/UDP socket.
    Network,
}

/// One thing the decoder found.
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded<'a> {
    /// A valid record, starting at `offset` bytes into the stream (network
    /// mode: offset of its transmission's first packet plus its place in the
    /// reassembled payload).
    Record { offset: u64, frame: Frame<'a> },
    /// Something that looked like a record (or a network packet) but was not
    /// valid; the decoder resynchronised after it.
    Bad { offset: u64, error: FrameError },
}

/// Reads DRFs out of byte slices, keeping the running [`DecodeSummary`].
#[derive(Debug)]
struct FrameScanner {
    flavour: Flavour,
    /// What `Flavour::Auto` settled on after its first valid record.
    locked: Option<Flavour>,
    max_len: usize,
    /// Stream offset before which [`FrameScanner::lookahead`] found no valid record.
    lookahead_from: u64,
    summary: DecodeSummary,
    search: DrfSearch,
    /// Running sums over the bytes being scanned, at their stream offsets.
    sums: ByteSums,
    /// Bytes from where the last scan stopped that the candidate there
    /// waits for (0 when it stopped for want of a candidate).
    waiting: usize,
    /// The bytes being scanned stop short of what has been read: a
    /// candidate waiting for more is left waiting rather than settled by
    /// what the cut view shows after it, so that the scan ends exactly
    /// where the same scan over the whole read would decide differently.
    part_of_read: bool,
}

impl FrameScanner {
    /// Judges the record at `d[start..]`, `d` holding the stream from
    /// offset `base`, and the flavour it was read in. The header's fields
    /// are read once for both flavours, and nothing is built unless the
    /// candidate fits: most candidates in a hostile stream are rejected.
    #[inline(always)]
    fn judge(&mut self, d: &[u8], base: u64, start: usize, eof: bool) -> (Verdict, Flavour) {
        let fixed = match self.flavour {
            Flavour::Auto => self.locked,
            f => Some(f),
        };
        let rest = d.get(start..).unwrap_or_default();
        let Some(f) = Framing::read(rest) else {
            return (header_missing(rest, eof), fixed.unwrap_or(Flavour::Reson));
        };
        let max_len = self.max_len;
        let sums = &mut self.sums;
        let mut sum = |n: usize| sums.sum(d, base, start..start.saturating_add(n));
        if let Some(fl) = fixed {
            return (check_frame(f, rest, fl, eof, max_len, &mut sum), fl);
        }
        // A reading of `size` out of range fails with BadSize whatever
        // follows: checked first, it spares a header that claims the
        // maximum a second attempt.
        let reson = if f.size_in_range(Flavour::Reson, max_len) {
            check_frame(f, rest, Flavour::Reson, eof, max_len, &mut sum)
        } else {
            Verdict::Bad(FrameError::BadSize { size: f.size, max: max_len as u64 })
        };
        if let Verdict::Fits(_) = reson {
            self.locked = Some(Flavour::Reson);
            return (reson, Flavour::Reson);
        }
        if !f.size_in_range(Flavour::BlueView, max_len) {
            return (reson, Flavour::Reson);
        }
        let blueview = check_frame(f, rest, Flavour::BlueView, eof, max_len, &mut sum);
        let verdict = match (reson, blueview) {
            // Read whole, the first reading might yet fit, and it is tried first.
            (r @ Verdict::NeedMore { .. }, Verdict::Fits(_)) if self.part_of_read => r,
            (_, b @ Verdict::Fits(_)) => {
                self.locked = Some(Flavour::BlueView);
                return (b, Flavour::BlueView);
            }
            (Verdict::NeedMore { need: r }, Verdict::NeedMore { need: b }) => {
                Verdict::NeedMore { need: r.max(b) }
            }
            (r @ Verdict::NeedMore { .. }, _) | (_, r @ Verdict::NeedMore { .. }) => r,
            (r, _) => r,
        };
        (verdict, Flavour::Reson)
    }

    /// Whether a whole, valid record starts at `d[start..]`.
    fn fits(&mut self, d: &[u8], base: u64, start: usize, eof: bool) -> bool {
        matches!(self.judge(d, base, start, eof).0, Verdict::Fits(_))
    }

    /// Next candidate record start at or after `from`: the sync pattern at +4
    /// preceded by protocol version 5.
    fn find_candidate(&self, d: &[u8], from: usize) -> Option<usize> {
        self.search.find(d, from)
    }

    /// While the record at `start` waits for more bytes: the start of the
    /// first complete, valid record after it, if one has already arrived.
    /// Candidates already found invalid are not examined again
    /// (`lookahead_from`), so waiting for a large record stays linear.
    fn lookahead(&mut self, d: &[u8], start: usize, base: u64) -> Option<usize> {
        let resume =
            usize::try_from(self.lookahead_from.saturating_sub(base)).unwrap_or(usize::MAX);
        let mut from = resume.max(start + 1);
        loop {
            let Some(c) = self.find_candidate(d, from) else {
                let checked = d.len().saturating_sub(7).max(start + 1);
                self.lookahead_from = base + checked as u64;
                return None;
            };
            match self.judge(d, base, c, false).0 {
                Verdict::Fits(_) => return Some(c),
                Verdict::NeedMore { .. } => {
                    self.lookahead_from = base + c as u64;
                    return None;
                }
                Verdict::Bad(_) => from = c + 1,
            }
        }
    }

    /// Decodes every whole record of `d` (which begins at stream offset
    /// `base`); returns how many bytes are consumed. Unless `eof`, a possible
    /// record start cut off by the end of `d` is left unconsumed.
    fn scan<F: FnMut(Decoded<'_>)>(
        &mut self,
        d: &[u8],
        base: u64,
        eof: bool,
        sink: &mut F,
    ) -> usize {
        let mut pos = 0usize;
        self.waiting = 0;
        loop {
            let Some(start) = self.find_candidate(d, pos) else {
                // Keep the last 7 bytes: they may be the start of a frame
                // whose sync pattern has not arrived yet.
                let keep_from = if eof { d.len() } else { d.len().saturating_sub(7).max(pos) };
                self.summary.skipped_bytes += (keep_from - pos) as u64;
                return keep_from;
            };
            self.summary.skipped_bytes += (start - pos) as u64;
            pos = start;
            let (verdict, flavour) = self.judge(d, base, start, eof);
            let error = match verdict {
                Verdict::Fits(fit) => {
                    match frame_at(d.get(start..).unwrap_or_default(), flavour, fit) {
                        Ok(frame) => {
                            count_record(&mut self.summary, frame.header.record_type);
                            pos += frame.bytes.len();
                            sink(Decoded::Record { offset: base + start as u64, frame });
                            continue;
                        }
                        Err(error) => error,
                    }
                }
                Verdict::NeedMore { need } => {
                    let settled =
                        if self.part_of_read { None } else { self.lookahead(d, start, base) };
                    let Some(next) = settled else {
                        self.waiting = need;
                        return pos;
                    };
                    // A record cut short (e.g. by a sonar reconnect) is not
                    // waited for once a whole valid record follows it.
                    let offset = base + start as u64;
                    let error = FrameError::Interrupted { have: (next - start) as u64 };
                    self.summary.issue_with(offset, || error.to_string());
                    sink(Decoded::Bad { offset, error });
                    self.summary.skipped_bytes += (next - start) as u64;
                    pos = next;
                    continue;
                }
                Verdict::Bad(error) => error,
            };
            let offset = base + start as u64;
            if matches!(error, FrameError::BadChecksum { .. }) {
                self.summary.bad_checksum += 1;
            }
            if self.summary.keeps_issues() {
                keep_issue(&mut self.summary, offset, error);
            } else {
                self.summary.errors_total += 1;
            }
            sink(Decoded::Bad { offset, error });
            self.summary.skipped_bytes += 1;
            pos += 1;
        }
    }
}

/// Keeps an issue in full. Out of line and given the error by value, so
/// that the error of each candidate rejected once the kept list is full
/// never needs to be in memory before the sink.
#[cold]
fn keep_issue(summary: &mut DecodeSummary, offset: u64, error: FrameError) {
    summary.issue(offset, error.to_string());
}

/// Counts a record under its type id without allocating for known keys.
fn count_record(summary: &mut DecodeSummary, record_type: u32) {
    let mut buf = [0u8; 10];
    let mut i = buf.len();
    let mut v = record_type;
    loop {
        i -= 1;
        buf[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    if let Ok(s) = std::str::from_utf8(buf.get(i..).unwrap_or_default()) {
        summary.count(s);
    }
}

/// Bytes copied in after what a decoder holds, beyond what a waiting
/// record lacks, before the rest of a read is decoded in place: enough for
/// a header cut by the last read to be judged.
const STITCH: usize = 4096;

/// Streaming 7k decoder.
///
/// ```
/// use seafuse_drivers::s7k::{Decoded, Flavour, S7kDecoder};
/// let mut dec = S7kDecoder::new(Flavour::Auto);
/// let mut n = 0;
/// dec.push(&[0u8; 100], &mut |d| if let Decoded::Record { .. } = d { n += 1 });
/// dec.finish(&mut |_| {});
/// assert_eq!((n, dec.summary().skipped_bytes), (0, 100));
/// ```
#[derive(Debug)]
pub struct S7kDecoder {
    scanner: FrameScanner,
    mode: StreamMode,
    /// Bytes received and not yet consumed (a partial record or packet)
    /// from `buf[head]` on. Consumed bytes are dropped from the front only
    /// when a read needs the room and they are at least half of the
    /// buffer, so that a large record waiting while small pushes resolve
    /// what lies before it costs no quadratic copying.
    buf: Held,
    head: usize,
    /// Stream offset of `buf[head]` (or of the next byte, when nothing is held).
    offset: u64,
    reassembler: Reassembler,
    nf_finder: memmem::Finder<'static>,
    dropped: Vec<Dropped>,
    /// Whether a read after held bytes is decoded in place once they are
    /// resolved (always, except in [`S7kDecoder::copying_every_read`]).
    in_place: bool,
}

impl S7kDecoder {
    /// A decoder for bare DRFs (a `.s7k` file).
    pub fn new(flavour: Flavour) -> Self {
        Self::with_mode(flavour, StreamMode::File)
    }

    /// A decoder for the given stream mode.
    pub fn with_mode(flavour: Flavour, mode: StreamMode) -> Self {
        Self {
            scanner: FrameScanner {
                flavour,
                locked: None,
                max_len: DEFAULT_MAX_RECORD_LEN,
                lookahead_from: 0,
                summary: DecodeSummary::new("s7k"),
                search: DrfSearch::new(),
                sums: ByteSums::new(),
                waiting: 0,
                part_of_read: false,
            },
            mode,
            buf: Held::for_records_up_to(DEFAULT_MAX_RECORD_LEN),
            head: 0,
            offset: 0,
            reassembler: Reassembler::default(),
            nf_finder: network_frame_finder(NF_LEN as u8),
            dropped: Vec::new(),
            in_place: true,
        }
    }

    /// A decoder that copies every read in after what it holds, as this
    /// one did before it read in place: the reference the tests hold the
    /// in-place reading to, record for record.
    #[doc(hidden)]
    pub fn copying_every_read(mut self) -> Self {
        self.in_place = false;
        self
    }

    /// Records longer than `max` bytes are treated as garbage (and bound memory).
    pub fn with_max_record_len(mut self, max: usize) -> Self {
        self.scanner.max_len = max.max(super::frame::MIN_RECORD_LEN);
        self.buf = Held::for_records_up_to(self.scanner.max_len);
        self
    }

    /// The running tally.
    pub fn summary(&self) -> &DecodeSummary {
        &self.scanner.summary
    }

    /// The flavour in use: the configured one, or what `Auto` detected (None until then).
    pub fn flavour(&self) -> Option<Flavour> {
        match self.scanner.flavour {
            Flavour::Auto => self.scanner.locked,
            f => Some(f),
        }
    }

    /// Work done summing bytes for checksums: grows with the input, not
    /// with the lengths that candidate records claim.
    pub fn checksum_work(&self) -> u64 {
        self.scanner.sums.work()
    }

    /// Bytes held waiting for the rest of a record or packet.
    pub fn buffered(&self) -> usize {
        self.buf.len().saturating_sub(self.head)
    }

    /// Feeds the next chunk of the stream; `sink` sees every record and bad
    /// record completed by it, in stream order.
    pub fn push<F: FnMut(Decoded<'_>)>(&mut self, bytes: &[u8], sink: &mut F) {
        self.scanner.summary.bytes += bytes.len() as u64;
        if self.buffered() == 0 {
            self.read_in_place(bytes, sink);
            return;
        }
        // What is held is a record waiting for its last bytes, or a
        // possible header cut by the last read. Only what it lacks (as far
        // as the file reading knows), and a little more, is copied in after
        // it and scanned as part of a read; once the bytes held before this
        // read are resolved, the rest of it is read in place, exactly as
        // the same scan over everything held and read would go on from
        // there. Copying every read in would cost a copy of the whole
        // stream whenever a record straddles reads, as most do.
        let missing = self.scanner.waiting.saturating_sub(self.buffered());
        let take = missing.saturating_add(STITCH);
        let split = if self.in_place { bytes.get(..take).zip(bytes.get(take..)) } else { None };
        if let Some((first, rest)) = split {
            self.make_room(first.len());
            self.buf.extend(first);
            self.scanner.part_of_read = true;
            self.rescan(false, sink);
            self.scanner.part_of_read = false;
            let left = self.buffered();
            if let Some(from) = take.checked_sub(left) {
                // Everything still held came from `first`: read it again
                // from this read's own bytes.
                self.read_in_place(bytes.get(from..).unwrap_or_default(), sink);
                return;
            }
            self.make_room(rest.len());
            self.buf.extend(rest);
        } else {
            self.make_room(bytes.len());
            self.buf.extend(bytes);
        }
        self.rescan(false, sink);
    }

    /// Decodes `bytes`, the stream from [`S7kDecoder::offset`] on, straight
    /// from the caller's slice, with nothing held before them; keeps the tail.
    fn read_in_place<F: FnMut(Decoded<'_>)>(&mut self, bytes: &[u8], sink: &mut F) {
        self.buf.clear();
        self.head = 0;
        let consumed = self.scan(bytes, self.offset, false, sink);
        self.offset += consumed as u64;
        self.buf.expect(self.to_hold());
        self.buf.extend(bytes.get(consumed..).unwrap_or_default());
    }

    /// End of stream: whatever is left is decoded or reported as truncated.
    pub fn finish<F: FnMut(Decoded<'_>)>(&mut self, sink: &mut F) {
        self.rescan(true, sink);
        if self.mode == StreamMode::Network {
            let mut dropped = std::mem::take(&mut self.dropped);
            self.reassembler.drain(&mut dropped);
            self.report_dropped(&mut dropped, sink);
            self.dropped = dropped;
        }
    }

    fn rescan<F: FnMut(Decoded<'_>)>(&mut self, eof: bool, sink: &mut F) {
        let buf = self.buf.take();
        let consumed = self.scan(buf.get(self.head..).unwrap_or_default(), self.offset, eof, sink);
        self.head += consumed;
        self.offset += consumed as u64;
        self.buf.put(buf);
        self.buf.expect(self.to_hold());
    }

    /// Drops the consumed front before `n` more bytes are appended, when
    /// they would not fit and it is at least half of what is held. Only
    /// then: a copy made while room is left is wasted when the stream ends
    /// first, or when the next read is decoded in place.
    fn make_room(&mut self, n: usize) {
        let len = self.buf.len();
        if len.saturating_add(n) > self.buf.capacity() && self.head >= len - self.head.min(len) {
            self.buf.drop_front(self.head);
            self.head = 0;
        }
    }

    /// What the buffer is about to hold, when the scan stopped at a
    /// candidate waiting for its bytes: the candidate, and up to as much
    /// again, since the candidates after it may keep the bytes before them
    /// held until the consumed front is half the buffer (see
    /// [`S7kDecoder::buf`]). A consumed front larger than that is dropped
    /// before the buffer would grow for it.
    fn to_hold(&self) -> usize {
        self.scanner.waiting.saturating_mul(2)
    }

    fn scan<F: FnMut(Decoded<'_>)>(
        &mut self,
        d: &[u8],
        base: u64,
        eof: bool,
        sink: &mut F,
    ) -> usize {
        match self.mode {
            StreamMode::File => self.scanner.scan(d, base, eof, sink),
            StreamMode::Network => self.scan_network(d, base, eof, sink),
        }
    }

    fn scan_network<F: FnMut(Decoded<'_>)>(
        &mut self,
        d: &[u8],
        base: u64,
        eof: bool,
        sink: &mut F,
    ) -> usize {
        let mut pos = 0usize;
        let mut dropped = std::mem::take(&mut self.dropped);
        let max_total = self.scanner.max_len;
        loop {
            let found = d.get(pos..).and_then(|s| self.nf_finder.find(s)).map(|r| pos + r);
            let Some(start) = found else {
                let keep_from = if eof { d.len() } else { d.len().saturating_sub(3).max(pos) };
                self.scanner.summary.skipped_bytes += (keep_from - pos) as u64;
                pos = keep_from;
                break;
            };
            self.scanner.summary.skipped_bytes += (start - pos) as u64;
            pos = start;
            let offset = base + start as u64;
            let rest = d.get(start..).unwrap_or_default();
            let Some(nf) = NetworkFrame::parse(rest) else {
                if eof {
                    self.bad(
                        offset,
                        FrameError::Truncated { have: rest.len() as u64, need: NF_LEN as u64 },
                        sink,
                    );
                    pos += 1;
                    continue;
                }
                break;
            };
            if let Some((field, value)) = nf.implausible(max_total) {
                self.bad(offset, FrameError::BadNetworkFrame { field, value }, sink);
                pos += 1;
                continue;
            }
            let Some(packet) = rest.get(..nf.packet_size as usize) else {
                if eof {
                    let e = FrameError::Truncated {
                        have: rest.len() as u64,
                        need: u64::from(nf.packet_size),
                    };
                    self.bad(offset, e, sink);
                    pos += 1;
                    continue;
                }
                break;
            };
            let payload = packet.get(usize::from(nf.offset)..).unwrap_or_default();
            let payload_base = offset + u64::from(nf.offset);
            // A packet that should begin a record but does not is garbage
            // that happens to look like a network frame.
            if nf.sequence_number == 0 && !could_be_frame_start(payload) {
                self.bad(offset, FrameError::BadNetworkFrame { field: "payload", value: 0 }, sink);
                pos += 1;
                continue;
            }
            if nf.total_packets == 1 {
                // Common case: the whole transmission in one packet, decoded
                // in place. Network frames carry no checksum, so a packet cut
                // short (and so running into the next ones) shows only in its
                // record; then resync instead of swallowing what follows.
                // The payload is stream bytes at their offsets, but the
                // checkpoints may index a reassembled payload: start afresh.
                self.scanner.sums.reset();
                if !self.scanner.fits(payload, payload_base, 0, true) {
                    let e = FrameError::BadNetworkFrame {
                        field: "payload",
                        value: u64::from(nf.packet_size),
                    };
                    self.bad(offset, e, sink);
                    pos += 1;
                    continue;
                }
                pos += packet.len();
                let n = self.scanner.scan(payload, payload_base, true, sink);
                debug_assert_eq!(n, payload.len());
                continue;
            }
            pos += packet.len();
            // A lower record limit than the default lowers the packet cap too.
            let outcome = if nf.total_packets as usize > packet_cap(max_total) {
                Reassembled::Rejected("more packets than the largest record needs")
            } else {
                self.reassembler.add(&nf, payload, offset, pending_bound(max_total), &mut dropped)
            };
            match outcome {
                Reassembled::Complete { payload, offset } => {
                    self.scanner.sums.reset();
                    self.scanner.scan(&payload, offset + NF_LEN as u64, true, sink);
                }
                Reassembled::Waiting => {}
                Reassembled::Rejected(why) => {
                    self.scanner.summary.skipped_bytes += packet.len() as u64;
                    let e = FrameError::PacketRejected {
                        transmission_id: nf.transmission_id,
                        reason: why,
                    };
                    self.scanner.summary.issue_with(offset, || e.to_string());
                    sink(Decoded::Bad { offset, error: e });
                }
            }
            self.report_dropped(&mut dropped, sink);
        }
        self.report_dropped(&mut dropped, sink);
        self.dropped = dropped;
        pos
    }

    fn bad<F: FnMut(Decoded<'_>)>(&mut self, offset: u64, error: FrameError, sink: &mut F) {
        self.scanner.summary.skipped_bytes += 1;
        self.scanner.summary.issue_with(offset, || error.to_string());
        sink(Decoded::Bad { offset, error });
    }

    fn report_dropped<F: FnMut(Decoded<'_>)>(&mut self, dropped: &mut Vec<Dropped>, sink: &mut F) {
        for d in dropped.drain(..) {
            self.scanner.summary.skipped_bytes += d.bytes as u64;
            let e = FrameError::IncompleteTransmission {
                transmission_id: d.id,
                received: d.received,
                total_packets: d.total_packets,
            };
            self.scanner.summary.issue_with(d.offset, || e.to_string());
            sink(Decoded::Bad { offset: d.offset, error: e });
        }
    }
}
