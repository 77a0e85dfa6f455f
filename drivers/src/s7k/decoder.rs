//! Streaming decoder: bytes in any chunking → records, with resync,
//! skipped-byte counts and errors at absolute byte offsets.

mod network_scan;
mod scanner;

use memchr::memmem;

use super::frame::{DEFAULT_MAX_RECORD_LEN, Frame};
use super::network::{Dropped, Reassembler};
use super::sync::{DrfSearch, network_frame_finder};
use super::{Flavour, FrameError};
use crate::bytesum::ByteSums;
use crate::held::Held;
use crate::summary::DecodeSummary;
use scanner::FrameScanner;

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
            nf_finder: network_frame_finder(),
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
}
