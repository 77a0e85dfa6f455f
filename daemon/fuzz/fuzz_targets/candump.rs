//! A candump log file (`candump -l` text) of arbitrary bytes, read line by
//! line: never panics; every line is a record or an error naming the line.
#![no_main]

use libfuzzer_sys::fuzz_target;
use seafuse_drivers::can::CandumpReader;

fuzz_target!(|data: &[u8]| {
    for record in CandumpReader::new(data) {
        let _ = record;
    }
});
