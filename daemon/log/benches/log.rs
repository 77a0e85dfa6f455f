//! MCAP log writer throughput: raw sonar records (~40 KB at 30 Hz),
//! navigation lines, swaths, and one mixed second of a survey.
//!
//! `discard` benches write through a storage that throws bytes away, so
//! they measure the writer itself (framing, JSON, zstd); `file` benches
//! write a real file in a temporary directory with fdatasync per chunk.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use seafuse_config::{FsyncPolicy, LogConfig};
use seafuse_core::sounding::{Flags, Sounding, Swath, VehiclePose};
use seafuse_log::{LogSettings, LogWriter, NewFile, PoseRecord, Storage};
use std::hint::black_box;
use std::io;
use std::path::PathBuf;

struct Discard;

impl Storage for Discard {
    fn create(&mut self, name: &str) -> io::Result<NewFile> {
        Ok(NewFile {
            path: PathBuf::from(name),
            writer: Box::new(io::sink()),
            sync: Box::new(|_| Ok(())),
        })
    }
    fn free_bytes(&self) -> Option<u64> {
        None
    }
}

fn settings() -> LogSettings {
    let mut s = LogSettings::from_config(&LogConfig::default(), "gavia");
    s.fsync = FsyncPolicy::None;
    s.min_free_bytes = 0;
    s
}

/// A 7027-like record: 512 beams of smoothly varying ranges and angles
/// with noise, so zstd sees sonar-like entropy rather than zeros or noise.
fn sonar_record(rng: &mut ChaCha8Rng) -> Vec<u8> {
    let mut v = Vec::with_capacity(40_000);
    v.extend_from_slice(&[0x05, 0x00, 0x40, 0x00, 0xff, 0xff, 0x00, 0x00]);
    while v.len() < 40_000 {
        let beam = (v.len() / 78) as f32;
        for f in [
            6.0 + (beam * 0.01).sin() + rng.gen_range(-0.02..0.02),
            -1.05 + beam * 0.0041,
            rng.gen_range(0.0..1.0f32),
        ] {
            v.extend_from_slice(&f.to_le_bytes());
        }
        v.extend_from_slice(&(rng.r#gen::<u16>() & 0x0f0f).to_le_bytes());
    }
    v.truncate(40_000);
    v
}

fn swath(rng: &mut ChaCha8Rng, ping: u32) -> Swath {
    let pose = VehiclePose {
        easting: 512_345.0,
        northing: 6_543_210.0,
        depth: 20.0,
        altitude: 6.0,
        roll: 0.01,
        pitch: -0.02,
        heading: 1.0,
    };
    let soundings = (0..512u16)
        .map(|beam| {
            let angle = -1.047 + f32::from(beam) * 0.0041;
            Sounding {
                ping,
                beam,
                easting: pose.easting + f64::from(angle.sin() * 7.0),
                northing: pose.northing + rng.gen_range(-0.05..0.05),
                depth: pose.depth + 6.0 + rng.gen_range(-0.05..0.05),
                angle,
                range: 7.0 + rng.gen_range(-0.05..0.05),
                across: angle.sin() * 7.0,
                along: 0.01,
                below_sonar: 6.0,
                quality: 3,
                uncertainty: 0.02,
                flags: Flags(0),
            }
        })
        .collect();
    Swath { ping, time_utc_ns: 1_700_000_000_000_000_000, pose, utm_zone: 33, soundings }
}

const NMEA: &[u8] =
    b"$GPGGA,123519.00,4807.038123,N,01131.000456,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n";

fn bench(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let sonar: Vec<Vec<u8>> = (0..30).map(|_| sonar_record(&mut rng)).collect();
    let swaths: Vec<Swath> = (0..30).map(|p| swath(&mut rng, p)).collect();
    let mut g = c.benchmark_group("log");

    g.throughput(Throughput::Bytes(40_000));
    g.bench_function("discard/raw_sonar_40k", |b| {
        let mut w = LogWriter::with_storage(settings(), Box::new(Discard));
        let mut i = 0usize;
        b.iter(|| {
            i += 1;
            w.write_raw("sonar", 1_700_000_000_000_000_000 + i as i64, &sonar[i % 30]).unwrap();
        });
    });

    g.throughput(Throughput::Bytes(NMEA.len() as u64));
    g.bench_function("discard/raw_nav_nmea", |b| {
        let mut w = LogWriter::with_storage(settings(), Box::new(Discard));
        let mut i = 0i64;
        b.iter(|| {
            i += 1;
            w.write_raw("ins", 1_700_000_000_000_000_000 + i, black_box(NMEA)).unwrap();
        });
    });

    g.throughput(Throughput::Elements(1));
    g.bench_function("discard/pose", |b| {
        let mut w = LogWriter::with_storage(settings(), Box::new(Discard));
        let pose = PoseRecord {
            time_utc_ns: 1_700_000_000_000_000_000,
            utm_zone: 33,
            pose: swaths[0].pose,
        };
        b.iter(|| w.write_pose(black_box(&pose)).unwrap());
    });

    g.throughput(Throughput::Elements(512));
    g.bench_function("discard/swath_512_beams", |b| {
        let mut w = LogWriter::with_storage(settings(), Box::new(Discard));
        let mut i = 0usize;
        b.iter(|| {
            i += 1;
            w.write_swath(&swaths[i % 30]).unwrap();
        });
    });

    // One second of survey at the MB2250's maximum: 30 sonar records, 30
    // swaths, 200 INS/DVL lines, 50 poses.
    let second_bytes = 30 * 40_000 + 200 * NMEA.len() as u64;
    let mixed = |w: &mut LogWriter, s: i64| {
        let t0 = 1_700_000_000_000_000_000 + s * 1_000_000_000;
        for k in 0..200i64 {
            let t = t0 + k * 5_000_000;
            w.write_raw("ins", t, NMEA).unwrap();
            if k % 4 == 0 {
                let pose = PoseRecord { time_utc_ns: t, utm_zone: 33, pose: swaths[0].pose };
                w.write_pose(&pose).unwrap();
            }
            if k % 7 == 0 && k / 7 < 30 {
                let j = (k / 7) as usize;
                w.write_raw("sonar", t, &sonar[j]).unwrap();
                w.write_swath(&swaths[j]).unwrap();
            }
        }
    };
    g.throughput(Throughput::Bytes(second_bytes));
    g.bench_function("discard/mixed_survey_second", |b| {
        let mut w = LogWriter::with_storage(settings(), Box::new(Discard));
        let mut s = 0;
        b.iter(|| {
            s += 1;
            mixed(&mut w, s);
        });
    });
    g.bench_function("file_fdatasync/mixed_survey_second", |b| {
        let dir = tempfile::tempdir().unwrap();
        let cfg = LogConfig {
            dir: dir.path().to_path_buf(),
            min_free_mib: 0,
            rotate_size_mib: 256,
            ..LogConfig::default()
        };
        let mut w = LogWriter::create(&cfg, "gavia").unwrap();
        let mut s = 0;
        b.iter(|| {
            s += 1;
            mixed(&mut w, s);
            // A real second closes one chunk per flush period; close one per
            // simulated second so the fdatasync cost is in the figure.
            w.flush().unwrap();
        });
        w.finish().unwrap();
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
