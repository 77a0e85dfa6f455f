//! The whole processing chain fed arbitrary bytes on every input (7k over
//! the network and from a file, NMEA, PD0, PD6, PPS) in arbitrary chunks
//! and arrival times: never panics, and what it emits is finite.
#![no_main]

use libfuzzer_sys::fuzz_target;
use seafuse_config::{Config, StreamFormat};
use seafuse_core::pipeline::{Input, Output, Processor};
use seafuse_drivers::RxTime;

fn inputs() -> Vec<Input> {
    let input = |name: &str, format, network| Input { name: name.into(), format, network };
    vec![
        input("sonar", StreamFormat::S7k, true),
        input("sonar_file", StreamFormat::S7k, false),
        input("ins", StreamFormat::Nmea, false),
        input("dvl", StreamFormat::Pd0, false),
        input("dvl6", StreamFormat::Pd6, false),
        // Named as the PPS input, whatever its format.
        input("pps", StreamFormat::Nmea, false),
    ]
}

fuzz_target!(|data: &[u8]| {
    let config = Config::default();
    let Ok(mut processor) = Processor::new(&config, inputs()) else { return };
    let sensors = inputs().len();
    let mut out = Vec::new();
    let mut rx = RxTime { mono_ns: 1_000_000_000, utc_ns: 1_700_000_000_000_000_000 };
    // Each chunk: sensor byte, length byte, arrival step byte, then bytes.
    let mut rest = data;
    while let [sensor, len, step, tail @ ..] = rest {
        let n = usize::from(*len).min(tail.len());
        let (chunk, after) = tail.split_at(n);
        rx.mono_ns += u64::from(*step) * 1_000_000;
        rx.utc_ns += i64::from(*step) * 1_000_000;
        processor.push(usize::from(*sensor) % (sensors + 1), rx, chunk, &mut out);
        rest = after;
        check(&mut out);
    }
    processor.finish(&mut out);
    check(&mut out);
});

fn check(out: &mut Vec<Output>) {
    for o in out.drain(..) {
        if let Output::Swath(s) = o {
            for p in &s.soundings {
                let finite = [p.easting, p.northing, p.depth].iter().all(|v| v.is_finite());
                assert!(finite, "sounding {p:?}");
            }
        }
    }
}
