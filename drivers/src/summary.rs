//! What a decoder saw: counts, skipped bytes, errors with byte offsets.
//! This is what `seafuse decode --json` prints and what the health socket
//! reports per sensor.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Read;

/// Errors kept in full; past this only the total grows, so a stream of
/// garbage cannot grow memory without bound.
pub const MAX_KEPT_ISSUES: usize = 100;

/// Distinct record kinds counted by name. Kinds come from the input (a 7k
/// record type, an NMEA sentence name, a PD0 block id), so a stream of
/// ever-new ones would otherwise grow the map, and every copy of the
/// health status with it. Real sensors send a dozen or two.
pub const MAX_RECORD_KINDS: usize = 64;

/// The key under which kinds past [`MAX_RECORD_KINDS`] are counted together.
pub const OTHER_KIND: &str = "other";

/// Adds `n` records of `kind` to `counts`, keeping at most
/// [`MAX_RECORD_KINDS`] kinds besides [`OTHER_KIND`].
pub fn count_kind(counts: &mut BTreeMap<String, u64>, kind: &str, n: u64) {
    if let Some(c) = counts.get_mut(kind) {
        *c += n;
        return;
    }
    let kinds = counts.len() - usize::from(counts.contains_key(OTHER_KIND));
    let key = if kinds < MAX_RECORD_KINDS { kind } else { OTHER_KIND };
    *counts.entry(key.to_string()).or_insert(0) += n;
}

/// One problem in the input, located by byte offset from the start of the stream.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct DecodeIssue {
    pub offset: u64,
    pub reason: String,
}

/// Running tally of a decode.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DecodeSummary {
    /// `s7k`, `nmea`, `pd0`, `pd6`, `can`.
    pub format: String,
    /// Bytes fed to the decoder.
    pub bytes: u64,
    /// Bytes that belonged to no valid record.
    pub skipped_bytes: u64,
    /// Records decoded, by the name a surveyor looks for (`GGA`, `PSXN`, `7027`, `ensemble`, `bottom_track`).
    pub records: BTreeMap<String, u64>,
    /// Records whose checksum did not match.
    pub bad_checksum: u64,
    /// The first [`MAX_KEPT_ISSUES`] problems.
    pub errors: Vec<DecodeIssue>,
    /// All problems, including those not kept.
    pub errors_total: u64,
}

impl DecodeSummary {
    pub fn new(format: &str) -> Self {
        Self { format: format.to_string(), ..Self::default() }
    }

    /// Counts one decoded record of `kind` (see [`count_kind`] for the cap).
    pub fn count(&mut self, kind: &str) {
        count_kind(&mut self.records, kind, 1);
    }

    /// Records a problem at `offset`.
    pub fn issue(&mut self, offset: u64, reason: impl Into<String>) {
        self.issue_with(offset, || reason.into());
    }

    /// Whether the next problem will be kept in full rather than only
    /// counted: a caller can then build the text out of its hot path.
    pub fn keeps_issues(&self) -> bool {
        self.errors.len() < MAX_KEPT_ISSUES
    }

    /// Records a problem at `offset`; the text is only built while it will
    /// be kept, so a stream of garbage costs counting, not formatting.
    #[inline]
    pub fn issue_with(&mut self, offset: u64, reason: impl FnOnce() -> String) {
        self.errors_total += 1;
        if self.errors.len() < MAX_KEPT_ISSUES {
            self.errors.push(DecodeIssue { offset, reason: reason() });
        }
    }

    /// Total records decoded.
    pub fn total_records(&self) -> u64 {
        self.records.values().sum()
    }
}

/// A decode tallied as it streams: chunks in (any chunking, any size),
/// the [`DecodeSummary`] out. Holds only what its decoder must buffer.
pub trait Summarise {
    /// Feeds the next chunk of the recording.
    fn push(&mut self, chunk: &[u8]);
    /// End of the recording: what is left is decoded or reported.
    fn finish(self) -> DecodeSummary;
}

/// Reads `reader` to its end in chunks of `chunk_len` bytes (at least 1)
/// through `summariser`; memory stays bounded whatever the input's length.
pub fn summarise_reader<S: Summarise>(
    mut summariser: S,
    mut reader: impl Read,
    chunk_len: usize,
) -> std::io::Result<DecodeSummary> {
    let mut chunk = vec![0u8; chunk_len.max(1)];
    loop {
        let n = match reader.read(&mut chunk) {
            Ok(0) => return Ok(summariser.finish()),
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        summariser.push(chunk.get(..n).unwrap_or_default());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_past_the_cap_are_counted_as_other() {
        let mut s = DecodeSummary::new("test");
        for i in 0..1000 {
            s.count(&format!("k{i}"));
            s.count("k0");
        }
        assert_eq!(s.records.len(), MAX_RECORD_KINDS + 1);
        assert_eq!(s.records[OTHER_KIND], 1000 - MAX_RECORD_KINDS as u64);
        assert_eq!(s.records["k0"], 1001);
        assert_eq!(s.total_records(), 2000);
    }

    #[test]
    fn kept_errors_are_capped_and_the_rest_counted() {
        let mut s = DecodeSummary::new("test");
        for i in 0..1000 {
            s.issue(i, "bad");
        }
        assert_eq!((s.errors.len(), s.errors_total), (MAX_KEPT_ISSUES, 1000));
    }
}
