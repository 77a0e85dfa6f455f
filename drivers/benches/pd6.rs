//! PD6 decode throughput on a DVL stream as an ExplorerDVL sends it at
//! 5 Hz: one `:SA :TS :BI :BS :BE :BD` burst per ensemble.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use seafuse_drivers::RxTime;
use seafuse_drivers::pd6::{Pd6, Pd6Decoder, Reference, encode};
use std::hint::black_box;

fn stream(ensembles: usize) -> Vec<u8> {
    let mut text = String::new();
    for i in 0..ensembles {
        let k = i as i32;
        let groups = [
            Pd6::Attitude { pitch_deg: 1.25, roll_deg: -0.5, heading_deg: f64::from(k % 360) },
            Pd6::Timing {
                stamp: [24, 6, 12, 9, (k / 300 % 60) as u8, (k / 5 % 60) as u8, (k % 5 * 20) as u8],
                salinity_ppt: 38.0,
                temperature_c: 14.5,
                transducer_depth_m: 51.0,
                sound_speed_m_s: 1510.0,
                bit_result: 0,
            },
            Pd6::Instrument {
                reference: Reference::Bottom,
                x: 1500 + k % 7,
                y: -12,
                z: 3,
                error: 1,
                valid: true,
            },
            Pd6::Ship {
                reference: Reference::Bottom,
                transverse: -12,
                longitudinal: 1500,
                normal: 3,
                valid: true,
            },
            Pd6::Earth { reference: Reference::Bottom, east: 30, north: 1499, up: 3, valid: true },
            Pd6::Distance {
                reference: Reference::Bottom,
                east_m: 0.5,
                north_m: f64::from(k) * 0.3,
                up_m: 0.0,
                range_to_bottom_m: 6.0 + f64::from(k % 10) * 0.01,
                time_since_good_s: 0.2,
            },
        ];
        for g in &groups {
            text.push_str(&encode(g));
        }
    }
    text.into_bytes()
}

fn benches(c: &mut Criterion) {
    let data = stream(20_000);
    let mut g = c.benchmark_group("pd6_explorer_stream");
    g.throughput(Throughput::Bytes(data.len() as u64));
    g.bench_function("bytes", |b| {
        b.iter(|| {
            let mut dec = Pd6Decoder::new();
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
    g.finish();
}

criterion_group!(pd6, benches);
criterion_main!(pd6);
