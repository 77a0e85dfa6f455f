//! The streaming decoder: resync on `7F 7F`, ensembles with offsets and receive times.

use super::parse::parse_ensemble_with;
use super::{
    Ensemble, ID_BOTTOM_TRACK, ID_CORRELATION, ID_ECHO_INTENSITY, ID_FIXED_LEADER, ID_PERCENT_GOOD,
    ID_VARIABLE_LEADER, ID_VELOCITY, Pd0Error, SYNC,
};
use crate::bytesum::ByteSums;
use crate::rx::RxTime;
use crate::summary::{DecodeSummary, Summarise};
use std::collections::VecDeque;

/// Summary keys per block kind, in the order `seafuse decode` lists them.
fn block_key(id: u16) -> Option<&'static str> {
    Some(match id {
        ID_FIXED_LEADER => "fixed_leader",
        ID_VARIABLE_LEADER => "variable_leader",
        ID_VELOCITY => "velocity",
        ID_CORRELATION => "correlation",
        ID_ECHO_INTENSITY => "echo_intensity",
        ID_PERCENT_GOOD => "percent_good",
        ID_BOTTOM_TRACK => "bottom_track",
        _ => return None,
    })
}

/// Streaming PD0 decoder. See the module documentation.
#[derive(Debug, Default)]
pub struct Pd0Decoder {
    /// Bytes not yet consumed from `buf[head]` on; consumed ones are
    /// dropped from the front only once they outnumber the rest, so that a
    /// false header waiting for its 64 KiB costs no copying per small chunk.
    buf: Vec<u8>,
    head: usize,
    /// Stream offset of `buf[0]`.
    buf_start: u64,
    /// (stream offset, receive time) of each chunk still (partly) in `buf`.
    chunks: VecDeque<(u64, RxTime)>,
    fed: u64,
    summary: DecodeSummary,
    /// Running sums over `buf`, at stream offsets.
    sums: ByteSums,
}

impl Pd0Decoder {
    pub fn new() -> Self {
        Self { summary: DecodeSummary::new("pd0"), ..Self::default() }
    }

    fn rx_at(&self, offset: u64) -> RxTime {
        self.chunks
            .iter()
            .rev()
            .find(|(start, _)| *start <= offset)
            .map(|(_, rx)| *rx)
            .unwrap_or_default()
    }

    /// Decodes every ensemble completed by `chunk`, appending them to `out`.
    pub fn feed(&mut self, chunk: &[u8], rx: RxTime, out: &mut Vec<Ensemble>) {
        if chunk.is_empty() {
            return;
        }
        self.chunks.push_back((self.fed, rx));
        self.fed += chunk.len() as u64;
        self.summary.bytes = self.fed;
        self.buf.extend_from_slice(chunk);
        self.run(false, out);
    }

    /// Ends the stream: whatever is left cannot complete and is reported.
    pub fn finish(&mut self, out: &mut Vec<Ensemble>) {
        self.run(true, out);
    }

    fn run(&mut self, at_end: bool, out: &mut Vec<Ensemble>) {
        let mut pos = self.head;
        let mut skipped_from: Option<usize> = None;
        while pos < self.buf.len() {
            let rest = self.buf.get(pos..).unwrap_or(&[]);
            // Jump to the next candidate header.
            let next = memchr::memmem::find(rest, &SYNC);
            let Some(found) = next else {
                // Keep a trailing 7F: it may be the first half of a header.
                let keep = usize::from(!at_end && rest.last() == Some(&0x7f));
                skipped_from.get_or_insert(pos);
                pos = self.buf.len() - keep;
                break;
            };
            if found > 0 {
                skipped_from.get_or_insert(pos);
                pos += found;
            }
            let cand = self.buf.get(pos..).unwrap_or(&[]);
            let offset = self.buf_start + pos as u64;
            let (buf, base, sums) = (&self.buf, self.buf_start, &mut self.sums);
            // The PD0 checksum is the u16 sum: the low half of the u32 one.
            let sum = |n: usize| sums.sum(buf, base, pos..pos.saturating_add(n)) as u16;
            match parse_ensemble_with(cand, sum) {
                Ok((mut e, len, issues)) => {
                    self.close_skip(&mut skipped_from, pos);
                    for issue in issues {
                        self.summary.issue(offset, issue.to_string());
                    }
                    e.offset = offset;
                    e.rx = self.rx_at(offset);
                    self.count(&e);
                    out.push(e);
                    pos += len;
                }
                Err(Pd0Error::Truncated { have, need }) => {
                    if at_end {
                        self.summary.issue(
                            offset,
                            format!("ensemble truncated at end of input: {have} of {need} bytes"),
                        );
                        skipped_from.get_or_insert(pos);
                        pos += 1;
                    } else {
                        break;
                    }
                }
                Err(e) => {
                    if let Pd0Error::Checksum { .. } = e {
                        self.summary.bad_checksum += 1;
                        self.summary.issue_with(offset, || e.to_string());
                    }
                    // A damaged or false header: look again from the next byte,
                    // so an ensemble starting inside it is still found.
                    skipped_from.get_or_insert(pos);
                    pos += 1;
                }
            }
        }
        self.close_skip(&mut skipped_from, pos);
        self.head = pos.min(self.buf.len());
        if self.head >= self.buf.len() - self.head {
            self.buf.drain(..self.head);
            self.buf_start += self.head as u64;
            self.head = 0;
        }
        let live_start = self.buf_start + self.head as u64;
        while self.chunks.len() > 1 && self.chunks.get(1).is_some_and(|(s, _)| *s <= live_start) {
            self.chunks.pop_front();
        }
    }

    fn close_skip(&mut self, from: &mut Option<usize>, to: usize) {
        if let Some(f) = from.take() {
            self.summary.skipped_bytes += to.saturating_sub(f) as u64;
        }
    }

    fn count(&mut self, e: &Ensemble) {
        self.summary.count("ensemble");
        let present = [
            (ID_FIXED_LEADER, e.fixed_leader.is_some()),
            (ID_VARIABLE_LEADER, e.variable_leader.is_some()),
            (ID_VELOCITY, e.velocity.is_some()),
            (ID_CORRELATION, e.correlation.is_some()),
            (ID_ECHO_INTENSITY, e.echo_intensity.is_some()),
            (ID_PERCENT_GOOD, e.percent_good.is_some()),
            (ID_BOTTOM_TRACK, e.bottom_track.is_some()),
        ];
        for (id, yes) in present {
            if let (true, Some(key)) = (yes, block_key(id)) {
                self.summary.count(key);
            }
        }
        for b in &e.other_blocks {
            let key = format!("block_{:04X}", b.id);
            self.summary.count(&key);
        }
    }

    /// Counts so far (format `pd0`, keys `ensemble` and one per block kind).
    pub fn summary(&self) -> &DecodeSummary {
        &self.summary
    }

    /// Work done summing bytes for checksums (grows with the input only).
    pub fn checksum_work(&self) -> u64 {
        self.sums.work()
    }
}

/// What `seafuse decode --format pd0` prints, tallied chunk by chunk.
#[derive(Debug)]
pub struct Pd0Summariser {
    decoder: Pd0Decoder,
    out: Vec<Ensemble>,
}

impl Default for Pd0Summariser {
    fn default() -> Self {
        Self::new()
    }
}

impl Pd0Summariser {
    pub fn new() -> Self {
        Self { decoder: Pd0Decoder::new(), out: Vec::new() }
    }
}

impl Summarise for Pd0Summariser {
    fn push(&mut self, chunk: &[u8]) {
        // Bounded blocks bound the ensembles held between clears.
        for block in chunk.chunks(1 << 16) {
            self.decoder.feed(block, RxTime::default(), &mut self.out);
            self.out.clear();
        }
    }

    fn finish(mut self) -> DecodeSummary {
        self.decoder.finish(&mut self.out);
        self.decoder.summary
    }
}

/// Decodes a whole buffer (a PD0 file) received at `rx`.
pub fn decode_pd0(bytes: &[u8], rx: RxTime) -> (Vec<Ensemble>, DecodeSummary) {
    let mut dec = Pd0Decoder::new();
    let mut out = Vec::new();
    dec.feed(bytes, rx, &mut out);
    dec.finish(&mut out);
    (out, dec.summary().clone())
}

/// What `seafuse decode --format pd0` prints (see [`Pd0Summariser`]).
pub fn decode_pd0_summary(bytes: &[u8]) -> DecodeSummary {
    let mut s = Pd0Summariser::new();
    s.push(bytes);
    s.finish()
}
