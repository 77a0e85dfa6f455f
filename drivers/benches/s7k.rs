//! 7k framing and decoding throughput on a realistic MB2250 stream:
//! 512-beam 7027 pings at 30 Hz, each with its 7000, beam geometry (7004)
//! once a second, navigation (1003, 1012, 1013) at 50 Hz.

use criterion::{Criterion, Throughput, black_box, criterion_group, criterion_main};
use seafuse_drivers::s7k::*;

const BEAMS: u16 = 512;

/// `seconds` of sonar + navigation records as one `.s7k` byte stream; also the record count.
fn stream(seconds: u32) -> (Vec<u8>, u64) {
    let t0 = 1_765_000_000_000_000_000i64;
    let mut out = Vec::new();
    let mut n = 0u64;
    let mut put = |out: &mut Vec<u8>, r: Record, ns: i64| {
        let h = RecordHeader::new(0, 7125, SevenKTime::from_unix_ns(ns));
        out.extend_from_slice(&encode_record(&r, &h, None, Flavour::Reson));
        n += 1;
    };
    let angles: Vec<f32> =
        (0..BEAMS).map(|i| (f32::from(i) / f32::from(BEAMS - 1) - 0.5) * 2.094).collect();
    // Merge 30 Hz pings and 50 Hz navigation in time order (1/150 s ticks).
    for tick in 0..seconds * 150 {
        let ns = t0 + i64::from(tick) * 1_000_000_000 / 150;
        if tick % 150 == 0 {
            let g = BeamGeometry {
                sonar_id: 2250,
                along_track_angle_rad: vec![0.0; BEAMS.into()],
                across_track_angle_rad: angles.clone(),
                beamwidth_along_rad: vec![0.017; BEAMS.into()],
                beamwidth_across_rad: vec![0.017; BEAMS.into()],
                tx_delay_samples: None,
            };
            put(&mut out, Record::BeamGeometry(g), ns);
        }
        if tick % 5 == 0 {
            let ping = tick / 5;
            let s = SonarSettings {
                ping_number: ping,
                sample_rate_hz: 34_000.0,
                sound_velocity_mps: 1500.0,
                range_m: 10.0,
                ..Default::default()
            };
            put(&mut out, Record::SonarSettings(s), ns);
            let detections = (0..BEAMS)
                .map(|b| Detection {
                    beam: b,
                    detection_point: 272.0 + f32::from(b % 37),
                    rx_angle_rad: angles[usize::from(b)],
                    flags: 1,
                    quality: 3,
                    uncertainty: 0.01,
                    intensity: 1000.0,
                    min_limit: 100.0,
                    max_limit: 400.0,
                })
                .collect();
            let d = RawDetection {
                ping_number: ping,
                sample_rate_hz: 34_000.0,
                detections,
                ..Default::default()
            };
            put(&mut out, Record::RawDetection(d), ns + 1_000);
        }
        if tick % 3 == 0 {
            put(
                &mut out,
                Record::Position(Position {
                    lat_or_northing: 0.7,
                    lon_or_easting: 0.1,
                    ..Default::default()
                }),
                ns,
            );
            put(
                &mut out,
                Record::RollPitchHeave(RollPitchHeave {
                    roll_rad: 0.01,
                    pitch_rad: 0.02,
                    heave_m: 0.0,
                }),
                ns,
            );
            put(&mut out, Record::Heading(Heading { heading_rad: 1.0 }), ns);
        }
    }
    (out, n)
}

fn framing(c: &mut Criterion) {
    let (file, records) = stream(10);
    let mut net = Vec::new();
    let mut enc = NetworkEncoder::default();
    let mut pos = 0;
    while pos < file.len() {
        let len = RecordHeader::parse(&file[pos..]).unwrap().size as usize;
        enc.encode_into(&file[pos..pos + len], 1, &mut net);
        pos += len;
    }

    let mut g = c.benchmark_group("s7k_framing");
    g.throughput(Throughput::Bytes(file.len() as u64));
    g.bench_function("file_whole_buffer", |b| {
        b.iter(|| {
            let mut dec = S7kDecoder::new(Flavour::Reson);
            let mut n = 0u64;
            dec.push(black_box(&file), &mut |d| {
                n += u64::from(matches!(d, Decoded::Record { .. }))
            });
            dec.finish(&mut |_| {});
            assert_eq!(n, records);
        })
    });
    g.bench_function("file_64k_chunks", |b| {
        b.iter(|| {
            let mut dec = S7kDecoder::new(Flavour::Auto);
            let mut n = 0u64;
            for chunk in file.chunks(1 << 16) {
                dec.push(black_box(chunk), &mut |d| {
                    n += u64::from(matches!(d, Decoded::Record { .. }))
                });
            }
            dec.finish(&mut |_| {});
            assert_eq!(n, records);
        })
    });
    g.throughput(Throughput::Bytes(net.len() as u64));
    g.bench_function("network_1500b_chunks", |b| {
        b.iter(|| {
            let mut dec = S7kDecoder::with_mode(Flavour::Reson, StreamMode::Network);
            let mut n = 0u64;
            for chunk in net.chunks(1500) {
                dec.push(black_box(chunk), &mut |d| {
                    n += u64::from(matches!(d, Decoded::Record { .. }))
                });
            }
            dec.finish(&mut |_| {});
            assert_eq!(n, records);
        })
    });
    g.finish();

    let mut g = c.benchmark_group("s7k_records");
    g.throughput(Throughput::Elements(records));
    g.bench_function("frame_and_typed_decode", |b| {
        b.iter(|| {
            let mut dec = S7kDecoder::new(Flavour::Reson);
            let mut n = 0u64;
            dec.push(black_box(&file), &mut |d| {
                if let Decoded::Record { frame, .. } = d {
                    n += u64::from(frame.record().is_ok());
                }
            });
            assert_eq!(n, records);
        })
    });
    g.bench_function("pings_assembled", |b| {
        b.iter(|| {
            let mut src = FilePingSource::from_reader(
                "bench".into(),
                black_box(file.as_slice()),
                StreamMode::File,
            );
            let mut pings = 0;
            while let Some(p) = src.next_ping().unwrap() {
                pings += p.raw_detections.map_or(0, |d| d.detections.len());
            }
            assert_eq!(pings, 300 * usize::from(BEAMS));
        })
    });
    g.finish();
}

fn time_conversion(c: &mut Criterion) {
    let t0 = 1_765_000_000_123_456_789i64;
    c.bench_function("s7k_time_round_trip", |b| {
        let mut ns = t0;
        b.iter(|| {
            ns += 33_333_333;
            black_box(SevenKTime::from_unix_ns(black_box(ns)).to_unix_ns().unwrap())
        })
    });
}

criterion_group!(benches, framing, time_conversion);
criterion_main!(benches);
