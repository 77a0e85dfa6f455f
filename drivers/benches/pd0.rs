//! PD0 decode throughput on the ExplorerDVL glider recording (with bottom
//! track), repeated to ~8 MB.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use seafuse_drivers::RxTime;
use seafuse_drivers::pd0::Pd0Decoder;
use std::hint::black_box;

mod common;
use common::ThreadCpuTime;

fn benches(c: &mut Criterion<ThreadCpuTime>) {
    let one = std::fs::read(seafuse_fixtures::fixture("pd0/ooi-glider-dvl/LA101636.PD0")).unwrap();
    let data = one.repeat(64);
    let mut dec = Pd0Decoder::new();
    let mut out = Vec::new();
    dec.feed(&data, RxTime::default(), &mut out);
    let n = out.len() as u64;
    eprintln!("pd0: {} bytes, {n} ensembles per iteration", data.len());
    let mut g = c.benchmark_group("pd0_glider");
    g.throughput(Throughput::Bytes(data.len() as u64));
    g.bench_function("bytes", |b| {
        b.iter(|| {
            let mut dec = Pd0Decoder::new();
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
    g.bench_function("ensembles", |b| {
        b.iter(|| {
            let mut dec = Pd0Decoder::new();
            let mut out = Vec::with_capacity(n as usize);
            dec.feed(black_box(&data), RxTime::default(), &mut out);
            black_box(out.len())
        })
    });
    g.finish();
}

criterion_group! {
    name = pd0;
    config = Criterion::default().with_measurement(ThreadCpuTime::new());
    targets = benches
}
criterion_main!(pd0);
