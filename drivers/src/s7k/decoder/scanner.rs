//! Reading DRFs out of one contiguous run of stream bytes: the sync
//! search, judging each candidate, and what is counted of it.

use super::super::frame::{Framing, Verdict, check_frame, frame_at, header_missing};
use super::super::sync::DrfSearch;
use super::super::{Flavour, FrameError};
use super::Decoded;
use crate::bytesum::ByteSums;
use crate::summary::DecodeSummary;

/// Reads DRFs out of byte slices, keeping the running [`DecodeSummary`].
#[derive(Debug)]
pub(super) struct FrameScanner {
    pub(super) flavour: Flavour,
    /// What `Flavour::Auto` settled on after its first valid record.
    pub(super) locked: Option<Flavour>,
    pub(super) max_len: usize,
    /// Stream offset before which [`FrameScanner::lookahead`] found no valid record.
    pub(super) lookahead_from: u64,
    pub(super) summary: DecodeSummary,
    pub(super) search: DrfSearch,
    /// Running sums over the bytes being scanned, at their stream offsets.
    pub(super) sums: ByteSums,
    /// Bytes from where the last scan stopped that the candidate there
    /// waits for (0 when it stopped for want of a candidate).
    pub(super) waiting: usize,
    /// The bytes being scanned stop short of what has been read: a
    /// candidate waiting for more is left waiting rather than settled by
    /// what the cut view shows after it, so that the scan ends exactly
    /// where the same scan over the whole read would decide differently.
    pub(super) part_of_read: bool,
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
    pub(super) fn fits(&mut self, d: &[u8], base: u64, start: usize, eof: bool) -> bool {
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
    pub(super) fn scan<F: FnMut(Decoded<'_>)>(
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
