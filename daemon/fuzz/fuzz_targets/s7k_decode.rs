//! `.s7k` file stream: arbitrary bytes, arbitrary chunking; every frame's
//! body is decoded to its typed record, re-encoded and decoded again.
#![no_main]

use libfuzzer_sys::fuzz_target;
use seafuse_drivers::s7k::{Decoded, Flavour, Record, S7kDecoder};

fuzz_target!(|data: &[u8]| {
    // First byte picks the chunk size, so chunk boundaries are fuzzed too.
    let Some((&c, data)) = data.split_first() else { return };
    let chunk = usize::from(c) * 7 + 1;
    let flavour = match c % 3 {
        0 => Flavour::Reson,
        1 => Flavour::BlueView,
        _ => Flavour::Auto,
    };
    let mut dec = S7kDecoder::new(flavour);
    let mut records = 0u64;
    let mut sink = |d: Decoded<'_>| {
        if let Decoded::Record { frame, .. } = d {
            records += 1;
            if let Ok(r) = frame.record() {
                let body = r.encode_body();
                let again =
                    Record::decode(r.record_type(), &body).expect("re-encoded body decodes");
                assert_eq!(again.encode_body(), body);
            }
        }
    };
    for part in data.chunks(chunk) {
        dec.push(part, &mut sink);
    }
    dec.finish(&mut sink);
    let s = dec.summary();
    assert_eq!(s.bytes, data.len() as u64);
    assert!(s.skipped_bytes <= s.bytes);
    assert_eq!(s.total_records(), records);
});
