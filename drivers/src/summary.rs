//! What a decoder saw: counts, skipped bytes, errors with byte offsets.
//! This is what `seafuse decode --json` prints and what the health socket
//! reports per sensor.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Errors kept in full; past this only the total grows, so a stream of
/// garbage cannot grow memory without bound.
pub const MAX_KEPT_ISSUES: usize = 100;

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

    /// Counts one decoded record of `kind`.
    pub fn count(&mut self, kind: &str) {
        if let Some(n) = self.records.get_mut(kind) {
            *n += 1;
        } else {
            self.records.insert(kind.to_string(), 1);
        }
    }

    /// Records a problem at `offset`.
    pub fn issue(&mut self, offset: u64, reason: impl Into<String>) {
        self.errors_total += 1;
        if self.errors.len() < MAX_KEPT_ISSUES {
            self.errors.push(DecodeIssue { offset, reason: reason.into() });
        }
    }

    /// Total records decoded.
    pub fn total_records(&self) -> u64 {
        self.records.values().sum()
    }
}
