#![no_main]
//! Arbitrary bytes, split at an arbitrary point, through the streaming NMEA
//! decoder and the single-sentence parser: never panics, and every accepted
//! typed sentence of sane length re-encodes to something that parses again.

use libfuzzer_sys::fuzz_target;
use seafuse_drivers::RxTime;
use seafuse_drivers::nmea::{MAX_SENTENCE_LEN, NmeaDecoder, Sentence, encode, parse_sentence};

fuzz_target!(|data: &[u8]| {
    let cut = data.first().map_or(0, |&b| usize::from(b)).min(data.len());
    let (a, b) = data.split_at(cut);
    let mut dec = NmeaDecoder::new();
    let mut out = Vec::new();
    dec.feed(a, RxTime::default(), &mut out);
    dec.feed(b, RxTime::default(), &mut out);
    dec.finish(&mut out);
    let s = dec.summary();
    assert_eq!(s.bytes, data.len() as u64);
    for r in &out {
        if !matches!(r.sentence, Sentence::Raw(_)) {
            let wire = encode(r.talker.unwrap_or(*b"GP"), &r.sentence);
            // Absurd values (hundreds of digits) can encode past the length guard.
            if wire.len() <= MAX_SENTENCE_LEN {
                assert!(parse_sentence(wire.as_bytes()).is_ok(), "{wire:?}");
            }
        }
    }
    let _ = parse_sentence(data);
});
