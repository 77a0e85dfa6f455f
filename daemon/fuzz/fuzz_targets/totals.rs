//! A file's `seafuse.totals` record found from arbitrary bytes, in memory:
//! never panics, and never sizes anything by a length the bytes claim
//! before checking it against them. What it gives back is what export
//! trusts before its first point.
#![no_main]

use libfuzzer_sys::fuzz_target;
use seafuse_log::read_totals_from;
use std::io::Cursor;

fuzz_target!(|data: &[u8]| {
    if let Ok(Some(t)) = read_totals_from(Cursor::new(data), "fuzz.mcap", data.len() as u64) {
        // The record is read from the file's own bytes: its corrections
        // cannot outnumber them.
        assert!(t.corrections.len() <= data.len());
    }
});
