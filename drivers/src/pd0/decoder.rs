//! The streaming decoder: resync on `7F 7F`, ensembles with offsets and receive times.

use super::{
    Ensemble, ID_BOTTOM_TRACK, ID_CORRELATION, ID_ECHO_INTENSITY, ID_FIXED_LEADER, ID_PERCENT_GOOD,
    ID_VARIABLE_LEADER, ID_VELOCITY, Pd0Error, SYNC, parse_ensemble,
};
use crate::rx::RxTime;
use crate::summary::DecodeSummary;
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
    buf: Vec<u8>,
    /// Stream offset of `buf[0]`.
    buf_start: u64,
    /// (stream offset, receive time) of each chunk still (partly) in `buf`.
    chunks: VecDeque<(u64, RxTime)>,
    fed: u64,
    summary: DecodeSummary,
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
        let mut pos = 0usize;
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
            match parse_ensemble(cand) {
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
                        self.summary.issue(offset, e.to_string());
                    }
                    // A damaged or false header: look again from the next byte,
                    // so an ensemble starting inside it is still found.
                    skipped_from.get_or_insert(pos);
                    pos += 1;
                }
            }
        }
        self.close_skip(&mut skipped_from, pos);
        self.buf.drain(..pos.min(self.buf.len()));
        self.buf_start += pos as u64;
        while self.chunks.len() > 1 && self.chunks.get(1).is_some_and(|(s, _)| *s <= self.buf_start)
        {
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
}

/// Decodes a whole buffer (a PD0 file) received at `rx`.
pub fn decode_pd0(bytes: &[u8], rx: RxTime) -> (Vec<Ensemble>, DecodeSummary) {
    let mut dec = Pd0Decoder::new();
    let mut out = Vec::new();
    dec.feed(bytes, rx, &mut out);
    dec.finish(&mut out);
    (out, dec.summary().clone())
}

/// What `seafuse decode --format pd0` prints.
pub fn decode_pd0_summary(bytes: &[u8]) -> DecodeSummary {
    let mut dec = Pd0Decoder::new();
    let mut out = Vec::new();
    for block in bytes.chunks(1 << 16) {
        dec.feed(block, RxTime::default(), &mut out);
        out.clear();
    }
    dec.finish(&mut out);
    dec.summary().clone()
}
