//! What `seafuse decode` reports of a 7k stream, tallied chunk by chunk so
//! a recording of any length is read in bounded memory.

use super::Flavour;
use super::decoder::{Decoded, S7kDecoder, StreamMode};
use crate::summary::{DecodeSummary, MAX_KEPT_ISSUES, Summarise};

/// One decoder's tally plus the record bodies that did not fit their layout.
#[derive(Debug)]
struct Tally {
    decoder: S7kDecoder,
    /// The first body errors; only these can ever be kept (see [`Tally::finish`]).
    body_errors: Vec<(u64, String)>,
    body_errors_not_kept: u64,
}

impl Tally {
    fn new(mode: StreamMode, flavour: Flavour) -> Self {
        Self {
            decoder: S7kDecoder::with_mode(flavour, mode),
            body_errors: Vec::new(),
            body_errors_not_kept: 0,
        }
    }

    fn push(&mut self, chunk: &[u8]) {
        let (errors, not_kept) = (&mut self.body_errors, &mut self.body_errors_not_kept);
        self.decoder.push(chunk, &mut |d| check_body(d, errors, not_kept));
    }

    fn records(&self) -> u64 {
        self.decoder.summary().total_records()
    }

    /// The decoder's own problems come first in the kept list, then body
    /// errors fill what room is left; all count in `errors_total`.
    fn finish(mut self) -> DecodeSummary {
        let (errors, not_kept) = (&mut self.body_errors, &mut self.body_errors_not_kept);
        self.decoder.finish(&mut |d| check_body(d, errors, not_kept));
        let mut summary = self.decoder.summary().clone();
        for (offset, reason) in self.body_errors {
            summary.issue(offset, reason);
        }
        summary.errors_total += self.body_errors_not_kept;
        summary.errors.sort_by_key(|e| e.offset);
        summary
    }
}

fn check_body(d: Decoded<'_>, errors: &mut Vec<(u64, String)>, not_kept: &mut u64) {
    if let Decoded::Record { offset, frame } = d
        && let Err(e) = frame.record()
    {
        if errors.len() < MAX_KEPT_ISSUES {
            errors.push((offset, e.to_string()));
        } else {
            *not_kept += 1;
        }
    }
}

/// Tallies a 7k stream as `seafuse decode` reports it: each valid frame's
/// body is also decoded to its typed record, and a body that does not fit
/// its layout is reported (the frame still counts).
///
/// ```
/// use seafuse_drivers::s7k::S7kSummariser;
/// use seafuse_drivers::summary::Summarise;
/// let mut s = S7kSummariser::recording();
/// s.push(&[0u8; 100]);
/// let summary = s.finish();
/// assert_eq!((summary.bytes, summary.skipped_bytes), (100, 100));
/// ```
#[derive(Debug)]
pub struct S7kSummariser {
    tally: Tally,
    /// Network-mode tally, run alongside until the main one finds a record.
    fallback: Option<Tally>,
}

impl S7kSummariser {
    /// One reading of the stream: `mode` and `flavour` as given.
    pub fn new(mode: StreamMode, flavour: Flavour) -> Self {
        Self { tally: Tally::new(mode, flavour), fallback: None }
    }

    /// A recording that may be a `.s7k` file or a capture of a 7k socket:
    /// read as bare records, and if none is found, as network frames.
    /// Both readings run over the same chunks until the first record
    /// turns up, so the input is read once and never held whole.
    pub fn recording() -> Self {
        Self {
            tally: Tally::new(StreamMode::File, Flavour::Auto),
            fallback: Some(Tally::new(StreamMode::Network, Flavour::Auto)),
        }
    }
}

impl Summarise for S7kSummariser {
    fn push(&mut self, chunk: &[u8]) {
        self.tally.push(chunk);
        if self.tally.records() > 0 {
            // A record found as a bare DRF settles it: the network reading is never reported.
            self.fallback = None;
        } else if let Some(f) = &mut self.fallback {
            f.push(chunk);
        }
    }

    fn finish(self) -> DecodeSummary {
        let main = self.tally.finish();
        if main.total_records() == 0
            && main.bytes > 0
            && let Some(f) = self.fallback
        {
            let network = f.finish();
            if network.total_records() > 0 {
                return network;
            }
        }
        main
    }
}
