//! `recover` of an arbitrary file: never panics; whatever it writes is a
//! finished log that reads back whole, with the messages it counted.
#![no_main]

use libfuzzer_sys::fuzz_target;
use seafuse_log::{LogReader, recover};
use std::sync::OnceLock;

fn dir() -> &'static tempfile::TempDir {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| tempfile::tempdir().expect("a temporary directory"))
}

fuzz_target!(|data: &[u8]| {
    let input = dir().path().join("in.mcap");
    let output = dir().path().join("out.mcap");
    let _ = std::fs::remove_file(&output);
    std::fs::write(&input, data).expect("write the input");
    if let Ok(report) = recover(&input, &output) {
        let mut reader = LogReader::open(&output).expect("recover wrote a file");
        let mut messages = 0u64;
        for m in reader.by_ref() {
            m.expect("a recovered log reads whole");
            messages += 1;
        }
        assert!(reader.finished(), "a recovered log has its footer");
        assert_eq!(messages, report.messages);
    }
});
