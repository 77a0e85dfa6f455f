//! Samples through the drivers' encoders and back through their decoders.

mod common;

use seafuse_drivers::RxTime;
use seafuse_drivers::nmea::{NmeaDecoder, Sentence};
use seafuse_drivers::s7k::{Decoded, Flavour, PingAssembler, S7kDecoder, StreamMode};
use seafuse_sim::wire::Wire;
use seafuse_sim::{Fault, Sample, SensorId, Simulation};

#[test]
fn sonar_and_ins_bytes_decode_to_what_was_simulated() {
    let mut s = common::short(5.0);
    s.faults.push(Fault::Garbage { sensor: SensorId::Sonar, at_s: 2.01, bytes: 3000 });
    s.faults.push(Fault::Garbage { sensor: SensorId::Ins, at_s: 3.01, bytes: 300 });
    let sim = Simulation::new(s).unwrap();
    let mut wire = Wire::new();
    let mut sonar = Vec::new();
    let mut ins = Vec::new();
    let mut pings = Vec::new();
    let mut fixes = Vec::new();
    for sample in sim.samples() {
        let chunk = wire.encode(&sample);
        match sample {
            Sample::Sonar(p, _) => pings.push(*p),
            Sample::Ins(i, _) => fixes.push(i),
            _ => {}
        }
        if let Some(c) = chunk {
            match c.sensor {
                SensorId::Sonar => sonar.extend_from_slice(&c.bytes),
                SensorId::Ins => ins.extend_from_slice(&c.bytes),
                _ => {}
            }
        }
    }

    // Sonar: every ping comes back whole, in order, with its detections.
    let mut dec = S7kDecoder::with_mode(Flavour::Auto, StreamMode::Network);
    let mut asm = PingAssembler::new(2);
    let mut out = Vec::new();
    let mut bad = 0;
    let mut sink = |d: Decoded<'_>| match d {
        Decoded::Record { frame, .. } => {
            let rec = frame.record().unwrap();
            asm.push(&frame.header, rec, &mut out);
        }
        Decoded::Bad { .. } => bad += 1,
    };
    dec.push(&sonar, &mut sink);
    dec.finish(&mut sink);
    asm.flush(&mut out);
    assert_eq!(out.len(), pings.len());
    assert!(dec.summary().skipped_bytes >= 3000 - 100, "{:?}", dec.summary().skipped_bytes);
    for (got, want) in out.iter().zip(&pings) {
        assert_eq!(got.ping_number, want.ping);
        let t = got.time_unix_ns().unwrap();
        // 7k time keeps seconds as f32: a few microseconds.
        assert!((t - want.stamp.sensor_ns).abs() < 10_000, "{t} {}", want.stamp.sensor_ns);
        let raw = got.raw_detections.as_ref().unwrap();
        let geo = got.beam_geometry.as_ref().unwrap();
        assert_eq!(geo.beam_count(), 512);
        let detected: Vec<_> = want.beams.iter().filter(|b| b.detection_sample.is_some()).collect();
        assert_eq!(raw.detections.len(), detected.len());
        for (d, b) in raw.detections.iter().zip(detected) {
            assert_eq!(d.beam, b.beam);
            assert_eq!(Some(d.detection_point), b.detection_sample);
            assert_eq!(d.rx_angle_rad, b.rx_angle);
            assert_eq!(d.quality, b.quality);
            let r = d.range_m(raw.sample_rate_hz, got.sound_velocity_mps().unwrap());
            let want_r = b.twtt_s.unwrap() * want.sound_speed / 2.0;
            assert!((r - want_r).abs() < 1e-4);
        }
    }

    // INS: one GGA and PASHR per sample, a ZDA per second, garbage skipped.
    let mut dec = NmeaDecoder::new();
    let mut recs = Vec::new();
    dec.feed(&ins, RxTime { mono_ns: 0, utc_ns: 0 }, &mut recs);
    dec.finish(&mut recs);
    let gga: Vec<_> = recs
        .iter()
        .filter_map(|r| match &r.sentence {
            Sentence::Gga(g) => Some(g.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(gga.len(), fixes.len());
    for (g, f) in gga.iter().zip(&fixes) {
        assert!((g.lat.unwrap() - f.lat_deg).abs() < 1e-8);
        assert!((g.lon.unwrap() - f.lon_deg).abs() < 1e-8);
        assert!((g.altitude_m.unwrap() + f.depth).abs() < 1e-3);
    }
    let pashr = recs.iter().filter(|r| matches!(r.sentence, Sentence::Pashr(_))).count();
    assert_eq!(pashr, fixes.len());
    let zda = recs.iter().filter(|r| matches!(r.sentence, Sentence::Zda(_))).count();
    assert!((5..=7).contains(&zda), "{zda}");
    assert!(dec.summary().skipped_bytes > 0);
    // Nothing that was sent is lost to the garbage.
    assert_eq!(dec.summary().bad_checksum, 0);
}

#[test]
fn mcap_recording_holds_every_raw_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = common::short(3.0);
    s.faults.push(Fault::Garbage { sensor: SensorId::Ins, at_s: 1.0, bytes: 50 });
    let sim = Simulation::new(s).unwrap();
    let summary = seafuse_sim::record::write_mcap(&sim, dir.path(), "sim").unwrap();
    assert_eq!(summary.sonar_chunks as usize, sim.ping_count());
    assert_eq!(summary.ins_chunks as usize, sim.ins().len());
    assert_eq!(summary.pps_edges as usize, sim.pps().len());
    let reader = seafuse_log::LogReader::open(&summary.file).unwrap();
    let mut per_sensor = std::collections::BTreeMap::<String, (u64, u64)>::new();
    let mut last = i64::MIN;
    for msg in reader {
        let msg = msg.unwrap();
        let seafuse_log::Decoded::Raw(raw) = msg.decode().unwrap() else { panic!("not raw") };
        assert!(raw.rx_utc_ns >= last);
        last = raw.rx_utc_ns;
        assert!(raw.rx_mono_ns.is_some());
        let e = per_sensor.entry(raw.sensor).or_default();
        e.0 += 1;
        e.1 += raw.bytes.len() as u64;
    }
    assert_eq!(per_sensor["sonar"].0, summary.sonar_chunks);
    assert_eq!(per_sensor["ins"].0, summary.ins_chunks + 1);
    assert_eq!(per_sensor["pps"].0, summary.pps_edges);
    assert_eq!(per_sensor.values().map(|v| v.1).sum::<u64>(), summary.bytes);
}

#[test]
fn recorded_s7k_and_nmea_files_decode() {
    let dir = tempfile::tempdir().unwrap();
    let sim = Simulation::new(common::short(2.0)).unwrap();
    let files = seafuse_sim::files::write_recorded(&sim, dir.path()).unwrap();
    let bytes = std::fs::read(&files.s7k).unwrap();
    let summary = seafuse_drivers::s7k::decode_file_summary(&bytes);
    assert_eq!(summary.skipped_bytes, 0, "{summary:?}");
    assert_eq!(summary.errors_total, 0, "{summary:?}");
    let n = |k: &str| summary.records.get(k).copied().unwrap_or(0);
    assert_eq!(n("7200"), 1);
    assert_eq!(n("7027"), sim.ping_count() as u64);
    assert_eq!(n("7000"), sim.ping_count() as u64);
    assert_eq!(n("1015"), sim.ins().len() as u64);
    assert_eq!(n("1016"), sim.ins().len() as u64);
    let nmea = std::fs::read(&files.nmea).unwrap();
    let s = seafuse_drivers::nmea::decode_nmea_summary(&nmea);
    assert_eq!(s.records.get("GGA").copied(), Some(sim.ins().len() as u64));
    assert_eq!(s.skipped_bytes, 0);
}
