//! 7k network stream (36-byte network frames around records), arbitrary
//! bytes and chunking.
#![no_main]

use libfuzzer_sys::fuzz_target;
use seafuse_drivers::s7k::{Decoded, Flavour, S7kDecoder, StreamMode};

fuzz_target!(|data: &[u8]| {
    let Some((&c, data)) = data.split_first() else { return };
    let chunk = usize::from(c) * 13 + 1;
    let mut dec =
        S7kDecoder::with_mode(Flavour::Auto, StreamMode::Network).with_max_record_len(1 << 20);
    let mut records = 0u64;
    let mut sink = |d: Decoded<'_>| {
        if let Decoded::Record { frame, .. } = d {
            records += 1;
            let _ = frame.record();
        }
    };
    for part in data.chunks(chunk) {
        dec.push(part, &mut sink);
    }
    dec.finish(&mut sink);
    let s = dec.summary();
    assert_eq!(s.bytes, data.len() as u64);
    assert_eq!(s.total_records(), records);
});
