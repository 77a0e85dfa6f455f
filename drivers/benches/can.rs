//! CAN decoding: raw 16-byte frames to signals, and candump log parsing.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use seafuse_config::{CanConfig, CanSignalConfig, Endianness};
use seafuse_drivers::can::{CanDecoder, CanFrame, CanSignalTable, CandumpReader};
use std::hint::black_box;

fn signal(name: &str, id: u32, start: u8, length: u8, big: bool) -> CanSignalConfig {
    CanSignalConfig {
        name: name.into(),
        id,
        extended: false,
        start_byte: start,
        length,
        scale: 0.01,
        offset: 0.0,
        unit: "m".into(),
        signed: true,
        endianness: if big { Endianness::Big } else { Endianness::Little },
    }
}

/// A vehicle bus: 8 configured ids with 2-3 signals each, plus unknown ids.
fn bus() -> (CanConfig, Vec<CanFrame>) {
    let mut signals = Vec::new();
    for i in 0..8u32 {
        let id = 0x100 + i;
        signals.push(signal(&format!("a{i}"), id, 0, 4, i % 2 == 0));
        signals.push(signal(&format!("b{i}"), id, 4, 2, false));
        if i % 3 == 0 {
            signals.push(signal(&format!("c{i}"), id, 6, 2, true));
        }
    }
    let cfg = CanConfig { signals, ..CanConfig::default() };
    let frames = (0..10_000u32)
        .map(|k| {
            let id = if k % 10 == 9 { 0x300 } else { 0x100 + k % 8 };
            let data = (k.wrapping_mul(2_654_435_761)).to_le_bytes();
            CanFrame::data_frame(id, false, &[data[0], data[1], data[2], data[3], 1, 2, 3, 4])
                .unwrap()
        })
        .collect();
    (cfg, frames)
}

fn decode(c: &mut Criterion) {
    let (cfg, frames) = bus();
    let wire: Vec<u8> = frames.iter().flat_map(|f| f.to_wire()).collect();
    let table = CanSignalTable::from_config(&cfg).unwrap();
    let mut g = c.benchmark_group("can");
    g.throughput(Throughput::Elements(frames.len() as u64));
    g.bench_function("decode_chunk_10k_frames", |b| {
        let mut decoder = CanDecoder::new(table.clone());
        let mut out = Vec::with_capacity(40_000);
        b.iter(|| {
            out.clear();
            decoder.decode_chunk(black_box(&wire), &mut out);
            black_box(out.len())
        })
    });
    let log: String = frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            f.to_candump_log(1_600_000_000_000_000_000 + i as i64 * 1_000_000, "can0") + "\n"
        })
        .collect();
    g.bench_function("candump_parse_10k_lines", |b| {
        b.iter(|| CandumpReader::new(black_box(log.as_bytes())).filter(|r| r.is_ok()).count())
    });
    g.finish();
}

criterion_group!(benches, decode);
criterion_main!(benches);
