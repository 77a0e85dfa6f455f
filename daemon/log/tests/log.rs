//! The MCAP log: round trips, rotation, flushing, a full disk, recovery.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use seafuse_config::{FsyncPolicy, LogConfig};
use seafuse_core::sounding::{Flags, Sounding, Swath, VehiclePose};
use seafuse_log::{
    Decoded, Fix, LogLevel, LogReader, LogSettings, LogState, LogWriter, NewFile, PoseRecord,
    Storage, recover,
};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

fn config(dir: &Path) -> LogConfig {
    LogConfig { dir: dir.to_path_buf(), min_free_mib: 0, ..LogConfig::default() }
}

fn swath(rng: &mut ChaCha8Rng, ping: u32, beams: u16) -> Swath {
    let pose = VehiclePose {
        easting: 512_345.0 + rng.r#gen::<f64>(),
        northing: 6_543_210.0 + rng.r#gen::<f64>(),
        depth: 20.0 + rng.r#gen::<f64>(),
        altitude: if ping.is_multiple_of(3) { f64::NAN } else { 6.0 + rng.r#gen::<f64>() },
        roll: rng.gen_range(-0.1..0.1),
        pitch: rng.gen_range(-0.1..0.1),
        heading: rng.gen_range(0.0..std::f64::consts::TAU),
    };
    let soundings = (0..beams)
        .map(|beam| Sounding {
            ping,
            beam,
            easting: pose.easting + rng.gen_range(-6.0..6.0),
            northing: pose.northing + rng.gen_range(-1.0..1.0),
            depth: pose.depth + rng.gen_range(4.0..8.0),
            angle: rng.gen_range(-1.0..1.0),
            range: rng.gen_range(5.0..10.0),
            across: rng.gen_range(-6.0..6.0),
            along: rng.gen_range(-0.1..0.1),
            below_sonar: rng.gen_range(4.0..8.0),
            quality: rng.r#gen(),
            uncertainty: if beam == 7 { f32::NAN } else { rng.gen_range(0.0..0.1) },
            flags: Flags(rng.r#gen::<u16>() & 0x1ff),
        })
        .collect();
    Swath {
        ping,
        time_utc_ns: 1_700_000_000_000_000_000 + i64::from(ping) * 33_333_333,
        pose,
        utm_zone: -33,
        soundings,
    }
}

fn files_in(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    v.sort();
    v
}

fn same_swath(a: &Swath, b: &Swath) {
    assert_eq!(a.ping, b.ping);
    assert_eq!(a.time_utc_ns, b.time_utc_ns);
    assert_eq!(a.utm_zone, b.utm_zone);
    let bits = |p: &VehiclePose| {
        [p.easting, p.northing, p.depth, p.altitude, p.roll, p.pitch, p.heading].map(f64::to_bits)
    };
    assert_eq!(bits(&a.pose), bits(&b.pose));
    assert_eq!(a.soundings.len(), b.soundings.len());
    for (x, y) in a.soundings.iter().zip(&b.soundings) {
        // Bitwise, so NaN uncertainties compare too.
        assert_eq!(format!("{x:?}"), format!("{y:?}"));
        assert_eq!(x.uncertainty.to_bits(), y.uncertainty.to_bits());
        assert_eq!(x.easting.to_bits(), y.easting.to_bits());
    }
}

#[test]
fn every_channel_reads_back_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = LogWriter::create(&config(dir.path()), "gavia").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let t0 = 1_700_000_000_000_000_000i64;
    let raw: Vec<Vec<u8>> =
        (0..50).map(|i| (0..(i * 97 + 1)).map(|_| rng.r#gen()).collect()).collect();
    let swaths: Vec<Swath> = (0..10).map(|p| swath(&mut rng, p, 512)).collect();
    for (i, r) in raw.iter().enumerate() {
        w.write_raw_rx("sonar", t0 + i as i64, Some(1000 + i as u64), r).unwrap();
        w.write_raw("ins", t0 + i as i64, r).unwrap();
    }
    for s in &swaths {
        w.write_swath(s).unwrap();
    }
    let pose = PoseRecord { time_utc_ns: t0, utm_zone: 33, pose: swaths[0].pose };
    w.write_pose(&pose).unwrap();
    let fix = Fix {
        time_utc_ns: t0,
        latitude_deg: 59.123_456_789_012,
        longitude_deg: 10.1 / 3.0,
        altitude_m: -20.5,
        horizontal_std_m: Some(0.3),
        vertical_std_m: None,
    };
    w.write_fix(&fix).unwrap();
    w.write_log(t0, LogLevel::Warning, "sonar", "reconnected").unwrap();
    let state = serde_json::json!({"state": "tracking", "fitness": 0.93});
    w.write_json("/registration/state", t0, &state).unwrap();
    assert!(w.write_raw("bad/name", t0, b"x").is_err());
    assert!(w.write_json("/raw/sonar", t0, &state).is_err());
    let health = w.finish().unwrap();
    assert_eq!(health.messages["/raw/sonar"], 50);
    assert_eq!(health.messages["/mbes/swath"], 10);
    assert_eq!(health.files, 1);

    let files = files_in(dir.path());
    assert_eq!(files.len(), 1);
    let name = files[0].file_name().unwrap().to_str().unwrap();
    assert_eq!(name, "gavia_20231114T221320Z.mcap");

    let mut reader = LogReader::open(&files[0]).unwrap();
    let (mut raws, mut got_swaths) = (0, Vec::new());
    let mut topics = Vec::new();
    for m in reader.by_ref() {
        let m = m.unwrap();
        topics.push(m.topic().to_string());
        match m.decode().unwrap() {
            Decoded::Raw(r) if r.sensor == "sonar" => {
                assert_eq!(r.bytes, raw[raws]);
                assert_eq!(r.rx_utc_ns, t0 + raws as i64);
                assert_eq!(r.rx_mono_ns, Some(1000 + raws as u64));
                assert_eq!(m.sequence as usize, raws);
                raws += 1;
            }
            Decoded::Raw(r) => assert_eq!(r.rx_mono_ns, None),
            Decoded::Swath(s) => got_swaths.push(s),
            Decoded::Pose(p) => {
                assert_eq!(p.time_utc_ns, pose.time_utc_ns);
                assert_eq!(p.pose.altitude.to_bits(), pose.pose.altitude.to_bits());
                assert_eq!(p.pose.heading.to_bits(), pose.pose.heading.to_bits());
            }
            Decoded::Fix(f) => assert_eq!(f, fix),
            Decoded::Log(l) => {
                assert_eq!(
                    (l.level, l.name.as_str(), l.message.as_str()),
                    (LogLevel::Warning, "sonar", "reconnected")
                )
            }
            Decoded::Json(v) if m.topic() == "/registration/state" => assert_eq!(v, state),
            // The frame tree and the track, from the poses (see `frames.rs`).
            Decoded::Json(v) if m.topic() == "/tf" => {
                assert_eq!(v["transforms"].as_array().unwrap().len(), 3)
            }
            Decoded::Json(v) if m.topic() == "/nav/track" => {
                assert_eq!(v["frame_id"], "mission")
            }
            Decoded::Json(v) => panic!("{}: {v}", m.topic()),
        }
    }
    assert!(reader.finished(), "a finished file has its footer");
    assert_eq!(raws, 50);
    assert_eq!(got_swaths.len(), swaths.len());
    for (a, b) in swaths.iter().zip(&got_swaths) {
        same_swath(a, b);
    }
    for t in [
        "/raw/sonar",
        "/raw/ins",
        "/mbes/swath",
        "/nav/pose",
        "/nav/fix",
        "/log",
        "/registration/state",
        "/tf",
        "/nav/track",
    ] {
        assert!(topics.iter().any(|x| x == t), "{t} missing");
    }

    // The standard reader (summary, indexes) agrees.
    let bytes = std::fs::read(&files[0]).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("summary");
    let stats = summary.stats.unwrap();
    // raw, swaths, pose + fix + log + state, and the pose's `/tf` and `/nav/track`.
    assert_eq!(stats.message_count, 100 + 10 + 4 + 2);
    let schemas: Vec<String> = summary.schemas.values().map(|s| s.name.clone()).collect();
    for s in [
        "foxglove.PointCloud",
        "foxglove.PoseInFrame",
        "foxglove.LocationFix",
        "foxglove.Log",
        "foxglove.FrameTransforms",
        "foxglove.PosesInFrame",
        "seafuse.RawBytes",
    ] {
        assert!(schemas.iter().any(|x| x == s), "{s} not in {schemas:?}");
    }
    assert_eq!(mcap::MessageStream::new(&bytes).unwrap().count(), 116);
}

#[test]
fn topic_filter_skips_other_channels() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = LogWriter::create(&config(dir.path()), "gavia").unwrap();
    for i in 0..20 {
        w.write_raw("a", 1_000 + i, b"aaa").unwrap();
        w.write_raw("b", 1_000 + i, b"bbb").unwrap();
    }
    w.finish().unwrap();
    let file = &files_in(dir.path())[0];
    let r = LogReader::open(file).unwrap().with_topics(["/raw/b"]);
    let msgs: Vec<_> = r.map(Result::unwrap).collect();
    assert_eq!(msgs.len(), 20);
    assert!(msgs.iter().all(|m| m.topic() == "/raw/b"));
}

#[test]
fn rotates_by_duration_and_size_without_overwriting() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.rotate_duration_s = 10.0;
    cfg.rotate_size_mib = 1;
    let mut w = LogWriter::create(&cfg, "gavia").unwrap();
    let t0 = 1_700_000_000_000_000_000i64;
    // 30 s of data at 1 Hz: duration rotation every 10 s.
    for i in 0..30 {
        w.write_raw("nav", t0 + i * 1_000_000_000, b"$GPGGA").unwrap();
    }
    assert_eq!(w.health().files, 3);
    // Incompressible bytes: size rotation past 1 MiB on disk. The writer
    // checks size on flush, so force chunks.
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let big: Vec<u8> = (0..200_000).map(|_| rng.r#gen()).collect();
    for i in 0..12 {
        w.write_raw("sonar", t0 + 29_000_000_000 + i, &big).unwrap();
        w.flush().unwrap();
    }
    let health = w.finish().unwrap();
    assert!(health.files >= 4, "{health:?}");
    let files = files_in(dir.path());
    assert_eq!(files.len() as u32, health.files);
    let mut total = 0;
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        assert!(bytes.len() < 2 << 20, "{} is {} bytes", f.display(), bytes.len());
        mcap::Summary::read(&bytes).unwrap().expect("each rotated file is finished");
        total += mcap::MessageStream::new(&bytes).unwrap().count();
    }
    assert_eq!(total, 42);
    // Same start second twice gives a suffixed name, never an overwrite.
    let names: Vec<_> =
        files.iter().map(|f| f.file_name().unwrap().to_string_lossy().into_owned()).collect();
    assert!(names.iter().any(|n| n == "gavia_20231114T221320Z.mcap"), "{names:?}");
    assert!(names.iter().any(|n| n == "gavia_20231114T221330Z.mcap"), "{names:?}");
}

#[test]
fn quiet_log_is_flushed_by_tick_within_the_period() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.flush_period_s = 0.1;
    let mut w = LogWriter::create(&cfg, "gavia").unwrap();
    w.write_raw("nav", 1_000, b"one").unwrap();
    let due = w.next_flush_due().expect("a chunk is open");
    let file = w.current_file().unwrap().to_path_buf();
    let count = |f: &Path| LogReader::open(f).unwrap().filter(|m| m.is_ok()).count();
    assert_eq!(count(&file), 0, "not flushed yet");
    std::thread::sleep(
        due.saturating_duration_since(std::time::Instant::now()) + Duration::from_millis(5),
    );
    w.tick();
    assert!(w.next_flush_due().is_none());
    assert_eq!(count(&file), 1, "flushed by tick");
    let h = w.health();
    assert_eq!(h.chunks, 1);
    assert!(h.last_flush_utc_ns.is_some());
    assert!(h.file_bytes > 0 && h.disk_free_bytes.is_some());
}

#[test]
fn chunk_closes_on_size() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.chunk_size_kib = 64;
    let mut w = LogWriter::create(&cfg, "gavia").unwrap();
    for i in 0..100 {
        w.write_raw("sonar", 1_000 + i, &[0u8; 10_000]).unwrap();
    }
    let h = w.health();
    assert!(h.chunks >= 14, "{} chunks for 1 MB at 64 KiB", h.chunks);
    w.finish().unwrap();
}

/// A disk that fills up after `limit` bytes: partial write, then ENOSPC.
#[derive(Clone)]
struct FillingDisk {
    written: Arc<Mutex<Vec<u8>>>,
    limit: usize,
    free: Arc<AtomicU64>,
}

struct FillingFile(FillingDisk);

impl Write for FillingFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let mut w = self.0.written.lock().unwrap();
        let room = self.0.limit.saturating_sub(w.len());
        if room == 0 {
            return Err(io::Error::from_raw_os_error(libc::ENOSPC));
        }
        let n = room.min(buf.len());
        w.extend_from_slice(&buf[..n]);
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl Storage for FillingDisk {
    fn create(&mut self, name: &str) -> io::Result<NewFile> {
        Ok(NewFile {
            path: PathBuf::from(name),
            writer: Box::new(FillingFile(self.clone())),
            sync: Box::new(|_| Ok(())),
        })
    }
    fn free_bytes(&self) -> Option<u64> {
        Some(self.free.load(Ordering::Relaxed))
    }
}

fn settings() -> LogSettings {
    let mut s = LogSettings::from_config(&LogConfig::default(), "gavia");
    s.min_free_bytes = 0;
    s.fsync = FsyncPolicy::None;
    s
}

#[test]
fn full_disk_fails_loudly_and_keeps_going() {
    let disk = FillingDisk {
        written: Arc::default(),
        limit: 50_000,
        free: Arc::new(AtomicU64::new(u64::MAX)),
    };
    let mut w = LogWriter::with_storage(settings(), Box::new(disk.clone()));
    let mut results = Vec::new();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let payloads: Vec<Vec<u8>> =
        (0..100).map(|_| (0..3000).map(|_| rng.r#gen()).collect()).collect();
    for (i, p) in payloads.iter().enumerate() {
        results.push(w.write_raw("sonar", 1_000 + i as i64, p));
        if i % 5 == 4 {
            let _ = w.flush();
        }
    }
    let first_err = results.iter().position(Result::is_err).expect("the disk filled up");
    assert!(first_err > 5, "wrote something first");
    assert!(results[first_err..].iter().all(Result::is_err));
    let h = w.health();
    match &h.state {
        LogState::Failed { reason, .. } => {
            assert!(reason.contains("space") || reason.contains("28"), "{reason}")
        }
        s => panic!("expected failed, got {s:?}"),
    }
    assert!(h.dropped >= (100 - first_err) as u64);
    assert!(h.file.is_none());
    let json = serde_json::to_value(&h).unwrap();
    assert_eq!(json["state"], "failed");
    // What reached the disk before it filled is a readable prefix.
    let bytes = disk.written.lock().unwrap().clone();
    let dir = tempfile::tempdir().unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes).unwrap();
    let ok: Vec<_> =
        LogReader::open(&cut).unwrap().take_while(Result::is_ok).map(Result::unwrap).collect();
    assert!(ok.len() >= 5 && ok.len() <= first_err, "{} of {first_err}", ok.len());
    for (i, m) in ok.iter().enumerate() {
        let Decoded::Raw(r) = m.decode().unwrap() else { panic!() };
        assert_eq!(r.bytes, payloads[i]);
    }
    // finish() after failure is an error, not a panic.
    assert!(w.finish().is_err());
}

#[test]
fn low_free_space_stops_cleanly_with_a_finished_file() {
    let disk = FillingDisk {
        written: Arc::default(),
        limit: usize::MAX,
        free: Arc::new(AtomicU64::new(1 << 30)),
    };
    let mut s = settings();
    s.min_free_bytes = 100 << 20;
    let mut w = LogWriter::with_storage(s, Box::new(disk.clone()));
    for i in 0..10 {
        w.write_raw("nav", 1_000 + i, b"$GPGGA").unwrap();
    }
    disk.free.store(50 << 20, Ordering::Relaxed);
    assert!(w.flush().is_err());
    assert!(
        matches!(w.state(), LogState::Failed { reason, .. } if reason.contains("log.min_free_mib"))
    );
    assert!(w.write_raw("nav", 2_000, b"late").is_err());
    let bytes = disk.written.lock().unwrap().clone();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("finished before stopping");
    assert_eq!(summary.stats.unwrap().message_count, 10);
    // Space freed: retry opens a new file on the next message.
    assert!(!w.retry(), "still under the floor");
    disk.free.store(1 << 30, Ordering::Relaxed);
    assert!(w.retry());
    w.write_raw("nav", 3_000, b"back").unwrap();
    assert_eq!(w.state(), &LogState::Logging);
    assert_eq!(w.health().files, 2);
    // Below the floor from the start: the first write fails, nothing opens.
    disk.free.store(50 << 20, Ordering::Relaxed);
    let mut w = LogWriter::with_storage(settings_with_floor(), Box::new(disk.clone()));
    assert!(w.write_raw("nav", 1, b"x").is_err());
    assert!(matches!(w.state(), LogState::Failed { .. }));
}

fn settings_with_floor() -> LogSettings {
    let mut s = settings();
    s.min_free_bytes = 100 << 20;
    s
}

#[test]
fn recover_rewrites_a_cut_file_into_a_finished_one() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = LogWriter::create(&config(dir.path()), "gavia").unwrap();
    let mut lens = Vec::new();
    for i in 0..30 {
        w.write_raw("nav", 1_000 + i, format!("line {i}").as_bytes()).unwrap();
        if i % 10 == 9 {
            w.flush().unwrap();
            lens.push(w.health().file_bytes as usize);
        }
    }
    let file = w.current_file().unwrap().to_path_buf();
    // Simulate the kill: never finish, just forget the writer.
    std::mem::forget(w);
    let bytes = std::fs::read(&file).unwrap();
    assert_eq!(bytes.len(), lens[2]);
    // Cut inside the last chunk as well.
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..(lens[1] + lens[2]) / 2]).unwrap();
    // A power cut can also leave zeroed blocks past the last good write.
    let zeroed = dir.path().join("zeroed.mcap");
    let mut z = bytes[..(lens[1] + lens[2]) / 2].to_vec();
    z.extend(std::iter::repeat_n(0u8, 8192));
    std::fs::write(&zeroed, &z).unwrap();
    for (input, expect) in [(&file, 30), (&cut, 20), (&zeroed, 20)] {
        let out = dir
            .path()
            .join(format!("{}.recovered.mcap", input.file_stem().unwrap().to_string_lossy()));
        let report = recover(input, &out).unwrap();
        assert_eq!(report.messages, expect, "{report:?}");
        assert!(!report.input_finished);
        assert!(report.stopped.is_some(), "no footer in any of them: {report:?}");
        let out_bytes = std::fs::read(&out).unwrap();
        let summary =
            mcap::Summary::read(&out_bytes).unwrap().expect("recovered file has a summary");
        assert_eq!(summary.stats.unwrap().message_count, expect);
        let msgs: Vec<_> = LogReader::open(&out).unwrap().map(Result::unwrap).collect();
        for (i, m) in msgs.iter().enumerate() {
            let Decoded::Raw(r) = m.decode().unwrap() else { panic!() };
            assert_eq!(r.bytes, format!("line {i}").as_bytes());
        }
        // Never overwrites.
        assert!(recover(input, &out).is_err());
    }
}

#[test]
fn recover_handles_the_mcap_crates_unclosed_chunk() {
    let input = seafuse_fixtures::fixture("mcap/chunk_not_closed.mcap");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.mcap");
    let report = recover(&input, &out).unwrap();
    assert_eq!(report.messages, 0);
    assert!(report.stopped.is_some(), "{report:?}");
    let bytes = std::fs::read(&out).unwrap();
    assert!(mcap::Summary::read(&bytes).unwrap().is_some());
    // A finished file from elsewhere passes through whole.
    let input = seafuse_fixtures::fixture("mcap/compressed.mcap");
    let out = dir.path().join("compressed.mcap");
    let report = recover(&input, &out).unwrap();
    assert!(report.input_finished && report.stopped.is_none(), "{report:?}");
    let original = std::fs::read(&input).unwrap();
    let n = mcap::MessageStream::new(&original).unwrap().count() as u64;
    assert_eq!(report.messages, n);
}

#[test]
fn the_writer_can_move_to_a_blocking_thread() {
    fn is_send<T: Send>() {}
    is_send::<LogWriter>();
}

mod exact {
    use super::*;
    use proptest::prelude::*;

    fn any_f64() -> impl Strategy<Value = f64> {
        prop_oneof![
            any::<u64>().prop_map(f64::from_bits),
            Just(f64::NAN),
            Just(-f64::NAN),
            Just(f64::from_bits(0x7ff0_0000_0000_0001)),
            Just(-0.0),
            Just(f64::INFINITY),
            -1e7..1e7f64,
        ]
    }

    fn any_f32() -> impl Strategy<Value = f32> {
        prop_oneof![any::<u32>().prop_map(f32::from_bits), -100.0..100.0f32]
    }

    prop_compose! {
        fn any_sounding()(
            beam in any::<u16>(),
            e in any_f64(), n in any_f64(), d in any_f64(),
            f in prop::array::uniform6(any_f32()),
            quality in any::<u32>(), flags in any::<u16>(),
        ) -> Sounding {
            Sounding {
                ping: 0, beam, easting: e, northing: n, depth: d,
                angle: f[0], range: f[1], across: f[2], along: f[3], below_sonar: f[4],
                uncertainty: f[5], quality, flags: Flags(flags),
            }
        }
    }

    prop_compose! {
        fn any_swath()(
            ping in any::<u32>(),
            time in any::<i64>(),
            zone in any::<i8>(),
            p in prop::array::uniform7(any_f64()),
            soundings in prop::collection::vec(any_sounding(), 0..40),
        ) -> Swath {
            let soundings = soundings.into_iter().map(|s| Sounding { ping, ..s }).collect();
            Swath {
                ping,
                time_utc_ns: time,
                utm_zone: zone,
                pose: VehiclePose {
                    easting: p[0], northing: p[1], depth: p[2], altitude: p[3],
                    roll: p[4], pitch: p[5], heading: p[6],
                },
                soundings,
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// Any swath, any pose, any bit pattern: read back bit for bit.
        #[test]
        fn swaths_and_poses_round_trip_bit_for_bit(swath in any_swath()) {
            let disk = FillingDisk { written: Arc::default(), limit: usize::MAX, free: Arc::new(AtomicU64::new(u64::MAX)) };
            let mut w = LogWriter::with_storage(settings(), Box::new(disk.clone()));
            w.write_swath(&swath).unwrap();
            let pose = PoseRecord { time_utc_ns: swath.time_utc_ns, utm_zone: swath.utm_zone, pose: swath.pose };
            w.write_pose(&pose).unwrap();
            w.finish().unwrap();
            let bytes = disk.written.lock().unwrap().clone();
            let len = bytes.len() as u64;
            let msgs: Vec<_> = LogReader::from_reader(std::io::Cursor::new(bytes), "mem", len)
                .map(Result::unwrap)
                .collect();
            // The swath, then the pose with its frame tree first and the track.
            prop_assert_eq!(msgs.len(), 4);
            let Decoded::Swath(back) = msgs[0].decode().unwrap() else { panic!("not a swath") };
            same_swath(&swath, &back);
            prop_assert_eq!(msgs[1].topic(), "/tf");
            let Decoded::Pose(p) = msgs[2].decode().unwrap() else { panic!("not a pose") };
            prop_assert_eq!(p.time_utc_ns, pose.time_utc_ns);
            prop_assert_eq!(p.utm_zone, pose.utm_zone);
            prop_assert_eq!(format!("{:?}", p.pose), format!("{:?}", pose.pose));
            let bits = |v: &VehiclePose| [v.easting, v.northing, v.depth, v.altitude, v.roll, v.pitch, v.heading].map(f64::to_bits);
            prop_assert_eq!(bits(&p.pose), bits(&pose.pose));
        }
    }
}
