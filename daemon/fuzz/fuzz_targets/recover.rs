//! `recover` of arbitrary bytes, in memory: never panics; whatever it
//! writes is a finished log that reads back whole, with the messages it
//! counted.
#![no_main]

use libfuzzer_sys::fuzz_target;
use seafuse_log::{LogReader, recover_to};
use std::io::Cursor;

fuzz_target!(|data: &[u8]| {
    let input = LogReader::from_reader(Cursor::new(data), "fuzz.mcap", data.len() as u64);
    if let Ok((report, out)) = recover_to(input, Cursor::new(Vec::new()), "out.mcap") {
        let written = out.into_inner();
        let len = written.len() as u64;
        let mut reader = LogReader::from_reader(Cursor::new(written.as_slice()), "out.mcap", len);
        let mut messages = 0u64;
        for m in reader.by_ref() {
            m.expect("a recovered log reads whole");
            messages += 1;
        }
        assert!(reader.finished(), "a recovered log has its footer");
        assert_eq!(messages, report.messages);
    }
});
