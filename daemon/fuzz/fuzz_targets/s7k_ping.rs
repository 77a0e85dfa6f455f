//! The 7k ping assembler fed every record an arbitrary `.s7k` stream
//! decodes to, with an arbitrary window: never panics, and its memory stays
//! bounded however many devices and pings the stream invents.
#![no_main]

use libfuzzer_sys::fuzz_target;
use seafuse_drivers::s7k::{Decoded, Flavour, PingAssembler, S7kDecoder};

fuzz_target!(|data: &[u8]| {
    let Some((&w, data)) = data.split_first() else { return };
    let mut assembler = PingAssembler::new(usize::from(w % 8));
    let mut pings = Vec::new();
    let mut dec = S7kDecoder::new(Flavour::Auto);
    let mut sink = |d: Decoded<'_>| {
        if let Decoded::Record { frame, .. } = d
            && let Ok(record) = frame.record()
        {
            assembler.push(&frame.header, record, &mut pings);
            // Completed pings are the caller's to take.
            pings.clear();
        }
    };
    dec.push(data, &mut sink);
    dec.finish(&mut sink);
    assembler.flush(&mut pings);
});
