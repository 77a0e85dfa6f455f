//! A seafuse log of arbitrary bytes, read from start to end with every
//! message decoded: never panics, never allocates past the input (libFuzzer's
//! `-rss_limit_mb` and `-malloc_limit_mb` make an allocation bomb a crash).
#![no_main]

use libfuzzer_sys::fuzz_target;
use seafuse_log::LogReader;
use std::io::Cursor;

fuzz_target!(|data: &[u8]| {
    let reader = LogReader::from_reader(Cursor::new(data), "fuzz.mcap", data.len() as u64);
    for message in reader {
        match message {
            Ok(m) => {
                let _ = m.decode();
            }
            Err(_) => {}
        }
    }
});
