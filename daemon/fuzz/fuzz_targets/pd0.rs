#![no_main]
//! Arbitrary bytes through the streaming PD0 decoder in two chunks: never
//! panics, and every decoded ensemble re-encodes and decodes to itself.

use libfuzzer_sys::fuzz_target;
use seafuse_drivers::RxTime;
use seafuse_drivers::pd0::{Pd0Decoder, encode_ensemble, parse_ensemble};

fuzz_target!(|data: &[u8]| {
    let cut = data.first().map_or(0, |&b| usize::from(b)).min(data.len());
    let (a, b) = data.split_at(cut);
    let mut dec = Pd0Decoder::new();
    let mut out = Vec::new();
    dec.feed(a, RxTime::default(), &mut out);
    dec.feed(b, RxTime::default(), &mut out);
    dec.finish(&mut out);
    for e in &out {
        if let Some(wire) = encode_ensemble(e) {
            let (back, _, _) = parse_ensemble(&wire).expect("re-encoded ensemble parses");
            assert_eq!(back.fixed_leader, e.fixed_leader);
            assert_eq!(back.bottom_track, e.bottom_track);
        }
    }
    let _ = parse_ensemble(data);
});
