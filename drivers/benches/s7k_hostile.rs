//! `seafuse decode` of 7k recordings (file reading, network fallback,
//! typed bodies), 1 MiB at a time: a clean MB2250 stream against the
//! crafted worst case for checksum verification, back-to-back record
//! headers each claiming a full-size record with a wrong checksum. The two
//! throughputs side by side show what a stream built to cost the most
//! costs against an honest one. Measured in the bench thread's CPU time
//! (`cpu_time`), so that a busy machine changes the figures less.

mod cpu_time;

use cpu_time::ThreadCpu;
use criterion::{Criterion, Throughput, black_box, criterion_group, criterion_main};
use seafuse_drivers::s7k::*;
use seafuse_drivers::summary::Summarise;
use std::time::Duration;

const LEN: usize = 64 << 20;
const BEAMS: u16 = 512;

/// Sonar and navigation records as a 30 Hz MB2250 writes them, to `LEN` bytes or just past.
fn clean() -> Vec<u8> {
    let t0 = 1_765_000_000_000_000_000i64;
    let angles: Vec<f32> =
        (0..BEAMS).map(|i| (f32::from(i) / f32::from(BEAMS - 1) - 0.5) * 2.094).collect();
    let put = |out: &mut Vec<u8>, r: Record, ns: i64| {
        let h = RecordHeader::new(0, 7125, SevenKTime::from_unix_ns(ns));
        out.extend_from_slice(&encode_record(&r, &h, None, Flavour::Reson));
    };
    let mut out = Vec::with_capacity(LEN + (1 << 20));
    let mut ping = 0u32;
    while out.len() < LEN {
        let ns = t0 + i64::from(ping) * 33_333_333;
        if ping.is_multiple_of(30) {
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
        let p = Position { lat_or_northing: 0.7, lon_or_easting: 0.1, ..Default::default() };
        put(&mut out, Record::Position(p), ns);
        let m = RollPitchHeave { roll_rad: 0.01, pitch_rad: 0.02, heave_m: 0.0 };
        put(&mut out, Record::RollPitchHeave(m), ns);
        put(&mut out, Record::Heading(Heading { heading_rad: 1.0 }), ns);
        ping += 1;
    }
    out
}

/// Record headers back to back, each claiming the largest record accepted
/// with its checksum flag set: half of them are complete, and wrong.
/// `S7K_HOSTILE_CLAIM=BYTES` makes them claim that instead, to tell the
/// cost of holding a claim's bytes from the cost of judging a candidate.
fn hostile() -> Vec<u8> {
    let claim = std::env::var("S7K_HOSTILE_CLAIM").ok().and_then(|v| v.parse().ok());
    let mut h = RecordHeader::new(7000, 7125, SevenKTime::from_unix_ns(0));
    h.size = claim.unwrap_or(DEFAULT_MAX_RECORD_LEN as u32);
    let header = h.to_bytes();
    header.iter().copied().cycle().take(LEN).collect()
}

fn summarise(bytes: &[u8]) -> seafuse_drivers::DecodeSummary {
    let mut s = S7kSummariser::recording();
    for chunk in bytes.chunks(1 << 20) {
        s.push(black_box(chunk));
    }
    s.finish()
}

fn decode(c: &mut Criterion<ThreadCpu>) {
    let mut g = c.benchmark_group("s7k_decode_64mib");
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(20));
    let clean = clean();
    let hostile = hostile();
    write_streams(&clean, &hostile);
    let expected = summarise(&clean).total_records();
    g.throughput(Throughput::Bytes(clean.len() as u64));
    g.bench_function("clean", |b| {
        b.iter(|| assert_eq!(summarise(&clean).total_records(), expected))
    });
    let bad = summarise(&hostile).bad_checksum;
    assert!(bad > 0);
    g.throughput(Throughput::Bytes(hostile.len() as u64));
    g.bench_function("hostile_bad_checksums", |b| {
        b.iter(|| assert_eq!(summarise(&hostile).bad_checksum, bad))
    });
    g.finish();
}

/// With `S7K_HOSTILE_WRITE=DIR`, the two streams are also written to
/// `DIR/clean.s7k` and `DIR/hostile.s7k`, so that `seafuse decode` can be
/// timed on them as files: the command reads them into its own buffers,
/// which this bench's borrowed chunks leave out.
fn write_streams(clean: &[u8], hostile: &[u8]) {
    let Some(dir) = std::env::var_os("S7K_HOSTILE_WRITE") else { return };
    let dir = std::path::Path::new(&dir);
    for (name, bytes) in [("clean.s7k", clean), ("hostile.s7k", hostile)] {
        let path = dir.join(name);
        if let Err(e) = std::fs::write(&path, bytes) {
            panic!("writing {}: {e}", path.display());
        }
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().with_measurement(ThreadCpu);
    targets = decode
}
criterion_main!(benches);
