//! NMEA decode throughput on a realistic INS stream (host-stamped Seapath
//! log from the fixtures, repeated to ~8 MB) and on bare sentences.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use seafuse_drivers::RxTime;
use seafuse_drivers::nmea::NmeaDecoder;
use std::hint::black_box;

mod common;
use common::ThreadCpuTime;

fn corpus(rel: &str, copies: usize) -> Vec<u8> {
    let one = std::fs::read(seafuse_fixtures::fixture(rel)).unwrap();
    one.repeat(copies)
}

fn decode(c: &mut Criterion<ThreadCpuTime>, name: &str, data: &[u8]) {
    let mut dec = NmeaDecoder::new();
    let mut out = Vec::new();
    dec.feed(data, RxTime::default(), &mut out);
    let n = out.len() as u64;
    eprintln!(
        "{name}: {} bytes, {n} sentences per iteration, {} B per record",
        data.len(),
        std::mem::size_of::<seafuse_drivers::nmea::NmeaRecord>()
    );
    let mut g = c.benchmark_group(name);
    g.throughput(Throughput::Bytes(data.len() as u64));
    g.bench_function("bytes", |b| {
        b.iter(|| {
            let mut dec = NmeaDecoder::new();
            // As the daemon does: records are handed on after each read.
            let mut out = Vec::new();
            let mut total = 0;
            for chunk in data.chunks(64 * 1024) {
                dec.feed(black_box(chunk), RxTime::default(), &mut out);
                total += out.len();
                out.clear();
            }
            dec.finish(&mut out);
            black_box(total + out.len())
        })
    });
    g.throughput(Throughput::Elements(n));
    g.bench_function("sentences", |b| {
        b.iter(|| {
            let mut dec = NmeaDecoder::new();
            let mut out = Vec::with_capacity(n as usize);
            dec.feed(black_box(data), RxTime::default(), &mut out);
            black_box(out.len())
        })
    });
    g.finish();
}

fn benches(c: &mut Criterion<ThreadCpuTime>) {
    decode(c, "nmea_s330_stamped", &corpus("nmea/openrvdas/NBP1406_s330-2014-08-01", 24));
    decode(c, "nmea_hemi_bare", &corpus("nmea/gpsd/hemi.log", 400));
}

criterion_group! {
    name = nmea;
    config = Criterion::default().with_measurement(ThreadCpuTime::new());
    targets = benches
}
criterion_main!(nmea);
