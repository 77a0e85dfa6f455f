//! Soundings georeferenced per second on one core: MB2250 pings of 512
//! beams over a 120° swath, each at a different attitude.

use criterion::{Criterion, Throughput, black_box, criterion_group, criterion_main};
use seafuse_config::GeorefConfig;
use seafuse_core::geodesy::UtmZone;
use seafuse_core::georef::{BeamObservation, BeamRange, Georeferencer, PingObservation};
use seafuse_core::pose::{Attitude, NavPose};

const BEAMS: usize = 512;

fn ping(i: u32) -> PingObservation {
    let beams = (0..BEAMS)
        .map(|b| {
            let angle = (-60.0 + 120.0 * b as f64 / (BEAMS - 1) as f64).to_radians();
            BeamObservation {
                beam: b as u16,
                angle_rad: angle,
                along_angle_rad: 0.0,
                range: BeamRange::TwoWayTravelTime(2.0 * 6.0 / angle.cos() / 1500.0),
                quality: 3,
                detected: true,
            }
        })
        .collect();
    PingObservation {
        ping: i,
        time_utc_ns: 0,
        sound_speed_mps: 1500.0,
        sample_rate_hz: 0.0,
        beams,
        ..PingObservation::default()
    }
}

fn nav(i: u32) -> NavPose {
    let t = f64::from(i) * 0.05;
    NavPose {
        time_utc_ns: 0,
        zone: UtmZone::new(33, true).unwrap(),
        easting: 456_000.0 + 1.5 * t,
        northing: 3_975_000.0,
        depth: 100.0,
        attitude: Attitude::from_euler(0.03 * t.sin(), 0.02 * t.cos(), 1.2 + 0.01 * t),
        altitude: 6.0,
        velocity: None,
    }
}

fn bench(c: &mut Criterion) {
    let g = Georeferencer::new(&GeorefConfig::default());
    let pings: Vec<_> = (0..32).map(|i| (ping(i), nav(i))).collect();
    let mut group = c.benchmark_group("georef");
    group.throughput(Throughput::Elements((BEAMS * pings.len()) as u64));
    let mut out = Vec::with_capacity(BEAMS);
    group.bench_function("soundings_reused_buffer", |b| {
        b.iter(|| {
            for (p, n) in &pings {
                black_box(g.georeference_into(black_box(p), black_box(n), &mut out).unwrap());
                black_box(&out);
            }
        })
    });
    group.bench_function("swaths_allocating", |b| {
        b.iter(|| {
            for (p, n) in &pings {
                black_box(g.georeference(black_box(p), black_box(n)).unwrap());
            }
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
