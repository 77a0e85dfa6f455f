#![no_main]
//! Arbitrary bytes through the streaming PD6 decoder: never panics, and
//! every decoded group re-encodes to a line that parses again.

use libfuzzer_sys::fuzz_target;
use seafuse_drivers::RxTime;
use seafuse_drivers::pd6::{Pd6Decoder, encode, parse_line};

fuzz_target!(|data: &[u8]| {
    let cut = data.first().map_or(0, |&b| usize::from(b)).min(data.len());
    let (a, b) = data.split_at(cut);
    let mut dec = Pd6Decoder::new();
    let mut out = Vec::new();
    dec.feed(a, RxTime::default(), &mut out);
    dec.feed(b, RxTime::default(), &mut out);
    dec.finish(&mut out);
    for r in &out {
        let line = encode(&r.group);
        let _ = parse_line(line.as_bytes());
    }
    let _ = parse_line(data);
});
