//! NMEA decoding of the real recordings in `../shared/fixtures/nmea`, checked
//! against the counts in the fixtures README and gpsd's own decoded output.

use seafuse_drivers::RxTime;
use seafuse_drivers::nmea::{
    Checksum, NmeaRecord, Psxn, SensorTime, Sentence, decode_nmea, decode_nmea_summary,
    parse_sentence,
};
use seafuse_fixtures::fixture;
use std::collections::BTreeMap;

fn load(rel: &str) -> Vec<u8> {
    let path = fixture(rel);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Valid-checksum sentences by type must equal the independent scanner's
/// counts exactly; nothing is rejected for a bad checksum.
fn check_counts(rel: &str, valid: u64, by_type: &[(&str, u64)]) -> Vec<NmeaRecord> {
    let bytes = load(rel);
    let (records, summary) = decode_nmea(&bytes, RxTime::default());
    let mut checked: BTreeMap<String, u64> = BTreeMap::new();
    for r in records.iter().filter(|r| r.checksum == Checksum::Valid) {
        *checked.entry(r.sentence.kind().to_string()).or_default() += 1;
    }
    let expected: BTreeMap<String, u64> =
        by_type.iter().map(|(k, n)| (k.to_string(), *n)).collect();
    assert_eq!(checked, expected, "{rel}: valid sentences by type");
    assert_eq!(checked.values().sum::<u64>(), valid, "{rel}: valid total");
    assert_eq!(summary.bad_checksum, 0, "{rel}");
    assert_eq!(summary.format, "nmea");
    assert_eq!(summary.bytes, bytes.len() as u64);
    for (kind, n) in by_type {
        assert!(summary.records.get(*kind).copied().unwrap_or(0) >= *n, "{rel}: {kind}");
    }
    // The summary helper used by `seafuse decode` sees the same thing.
    assert_eq!(decode_nmea_summary(&bytes), summary, "{rel}: summary helper");
    records
}

#[test]
fn gpsd_logs_have_the_readme_counts() {
    check_counts(
        "nmea/gpsd/hemi.log",
        753,
        &[("GGA", 215), ("HDT", 215), ("VTG", 215), ("ZDA", 108)],
    );
    check_counts(
        "nmea/gpsd/humminbird-M37.log",
        98,
        &[("DPT", 33), ("GGA", 8), ("GLL", 8), ("MTW", 16), ("RMC", 17), ("VTG", 8), ("ZDA", 8)],
    );
    check_counts(
        "nmea/gpsd/isync.log",
        134,
        &[
            ("GBS", 11),
            ("GGA", 12),
            ("GSA", 12),
            ("GST", 11),
            ("GSV", 41),
            ("PTNTA", 12),
            ("RMC", 12),
            ("VTG", 12),
            ("ZDA", 11),
        ],
    );
    check_counts(
        "nmea/gpsd/rst39.log",
        152,
        &[("GGA", 40), ("HDT", 4), ("PASHR", 100), ("RMC", 4), ("ZDA", 4)],
    );
    check_counts(
        "nmea/gpsd/saab-r4.log",
        122,
        &[
            ("DTM", 12),
            ("GGA", 12),
            ("GLL", 12),
            ("HDT", 12),
            ("PFEC", 12),
            ("RMC", 12),
            ("ROT", 12),
            ("VDM", 2),
            ("VDO", 12),
            ("VTG", 12),
            ("ZDA", 12),
        ],
    );
}

#[test]
fn openrvdas_logs_have_the_readme_counts_and_host_stamps() {
    let files: [(&str, &[(&str, u64)]); 4] = [
        ("nmea/openrvdas/NBP1406_gyr1-2014-08-01", &[("HDT", 5000)]),
        ("nmea/openrvdas/NBP1406_mbdp-2014-08-01", &[("DPT", 5000)]),
        (
            "nmea/openrvdas/NBP1406_s330-2014-08-01",
            &[("GGA", 625), ("HDT", 625), ("PSXN", 1875), ("RMC", 625), ("VTG", 625), ("ZDA", 625)],
        ),
        (
            "nmea/openrvdas/NBP1406_seap-2014-08-01",
            &[("GGA", 715), ("HDT", 714), ("PSXN", 2142), ("VTG", 714), ("ZDA", 715)],
        ),
    ];
    let day = 1_406_851_200_000_000_000i64; // 2014-08-01T00:00:00Z
    for (rel, by_type) in files {
        let records = check_counts(rel, 5000, by_type);
        for r in &records {
            let t = r
                .host_time_ns
                .unwrap_or_else(|| panic!("{rel}: no host stamp at offset {}", r.offset));
            assert!((day..day + 86_400_000_000_000).contains(&t), "{rel}: host stamp {t}");
        }
    }
}

#[test]
fn openrvdas_values() {
    let (gyro, _) = decode_nmea(&load("nmea/openrvdas/NBP1406_gyr1-2014-08-01"), RxTime::default());
    assert_eq!(gyro[0].host_time_ns, Some(1_406_851_200_183_000_000));
    assert_eq!(gyro[0].talker_str(), "HE");
    assert!(matches!(gyro[0].sentence, Sentence::Hdt(ref h) if h.heading_deg == Some(218.53)));

    let (depth, _) =
        decode_nmea(&load("nmea/openrvdas/NBP1406_mbdp-2014-08-01"), RxTime::default());
    let Sentence::Dpt(d) = &depth[0].sentence else { panic!("{:?}", depth[0]) };
    assert_eq!((d.depth_m, d.offset_m, d.max_range_m), (Some(4674.70), Some(8.62), Some(12000.0)));

    let (ins, _) = decode_nmea(&load("nmea/openrvdas/NBP1406_s330-2014-08-01"), RxTime::default());
    // First cycle: ZDA, GGA, VTG, RMC, HDT, PSXN 20/22/23.
    let Sentence::Zda(z) = &ins[0].sentence else { panic!() };
    assert_eq!(ins[0].sensor_time(), Some(SensorTime::Utc(1_406_851_200_170_000_000)));
    assert_eq!((z.day, z.month, z.year, z.zone_hours), (Some(1), Some(8), Some(2014), None));
    let Sentence::Gga(g) = &ins[1].sentence else { panic!() };
    assert!((g.lat.unwrap() - -(22.0 + 0.110899 / 60.0)).abs() < 1e-12);
    assert!((g.lon.unwrap() - -(17.0 + 56.359432 / 60.0)).abs() < 1e-12);
    assert_eq!(
        (g.quality, g.satellites, g.hdop, g.altitude_m),
        (Some(1), Some(12), Some(0.7), Some(-2.76))
    );
    let Sentence::Rmc(r) = &ins[3].sentence else { panic!() };
    assert_eq!(r.magnetic_variation_deg, Some(-24.7));
    assert_eq!(ins[3].sensor_time(), Some(SensorTime::Utc(1_406_851_200_160_000_000)));
    assert!(matches!(
        ins[5].sentence,
        Sentence::Psxn(Psxn::Quality { horizontal: Some(1), roll_pitch: Some(0), .. })
    ));
    assert!(matches!(
        ins[6].sentence,
        Sentence::Psxn(Psxn::Gyro { calibration_deg: Some(0.03), offset_deg: Some(-0.80) })
    ));
    assert_eq!(
        ins[7].sentence,
        Sentence::Psxn(Psxn::Attitude {
            roll_deg: Some(0.35),
            pitch_deg: Some(-1.74),
            heading_deg: Some(218.26),
            heave_m: Some(0.58)
        })
    );
    // The README: host stamps are ~115 ms after the sentences' own time tags.
    let mut lags = Vec::new();
    for r in &ins {
        if let (Some(SensorTime::Utc(t)), Some(h), Sentence::Zda(_)) =
            (r.sensor_time(), r.host_time_ns, &r.sentence)
        {
            lags.push(h - t);
        }
    }
    assert_eq!(lags.len(), 625);
    lags.sort();
    let median_ms = lags[lags.len() / 2] as f64 / 1e6;
    assert!((100.0..130.0).contains(&median_ms), "median host lag {median_ms} ms");
}

/// Time of day in ns from gpsd's `"time":"2033-10-05T20:41:32.200Z"`. Only the
/// time of day is compared: gpsd adds 1024 weeks to some old logs' dates.
fn gpsd_time_of_day(t: &str) -> u64 {
    let hms = &t[11..t.len() - 1];
    let h: u64 = hms[0..2].parse().unwrap();
    let m: u64 = hms[3..5].parse().unwrap();
    let s: f64 = hms[6..].parse().unwrap();
    (h * 3600 + m * 60) * 1_000_000_000 + (s * 1e9).round() as u64
}

/// gpsd writes a TPV report after the sentence that completes a fix and an ATT
/// report after a heading sentence; compare our values with those reports.
fn compare_with_gpsd(rel: &str) -> (usize, usize) {
    let text = String::from_utf8(load(&format!("{rel}.chk"))).unwrap();
    let mut last: Option<Sentence> = None;
    let (mut fixes, mut headings) = (0, 0);
    for line in text.lines() {
        if line.starts_with('$') || line.starts_with('!') {
            last = parse_sentence(line.as_bytes()).ok().map(|p| p.sentence);
            continue;
        }
        if !line.starts_with('{') {
            continue;
        }
        let report: serde_json::Value = serde_json::from_str(line).unwrap();
        match (report["class"].as_str(), &last) {
            (Some("TPV"), Some(s)) => {
                let (lat, lon, time) = match s {
                    Sentence::Gga(g) => (g.lat, g.lon, g.time),
                    Sentence::Rmc(r) => (r.lat, r.lon, r.time),
                    Sentence::Gll(g) => (g.lat, g.lon, g.time),
                    _ => continue,
                };
                let (Some(lat), Some(lon), Some(jlat), Some(jlon)) =
                    (lat, lon, report["lat"].as_f64(), report["lon"].as_f64())
                else {
                    continue;
                };
                assert!(
                    (lat - jlat).abs() < 1e-8 && (lon - jlon).abs() < 1e-8,
                    "{rel}: {s:?} vs {line}"
                );
                if let (Some(t), Some(jt)) = (time, report["time"].as_str()) {
                    assert_eq!(t.nanos, gpsd_time_of_day(jt), "{rel}: {s:?} vs {line}");
                }
                fixes += 1;
            }
            (Some("ATT"), Some(Sentence::Hdt(h))) => {
                let jh = report["heading"].as_f64().unwrap();
                assert!((h.heading_deg.unwrap() - jh).abs() < 1e-9, "{rel}: {h:?} vs {line}");
                headings += 1;
            }
            _ => {}
        }
    }
    (fixes, headings)
}

#[test]
fn gpsd_reports_agree() {
    let hemi = compare_with_gpsd("nmea/gpsd/hemi.log");
    let humminbird = compare_with_gpsd("nmea/gpsd/humminbird-M37.log");
    let isync = compare_with_gpsd("nmea/gpsd/isync.log");
    let rst39 = compare_with_gpsd("nmea/gpsd/rst39.log");
    let saab = compare_with_gpsd("nmea/gpsd/saab-r4.log");
    eprintln!("fixes/headings compared: {hemi:?} {humminbird:?} {isync:?} {rst39:?} {saab:?}");
    for (fixes, _) in [hemi, humminbird, isync, rst39, saab] {
        assert!(fixes >= 2);
    }
    assert!(hemi.0 + humminbird.0 + isync.0 + rst39.0 + saab.0 >= 80);
    assert!(hemi.1 >= 3 && rst39.1 >= 3);
}

#[test]
fn humminbird_depth_and_temperature() {
    let (recs, _) = decode_nmea(&load("nmea/gpsd/humminbird-M37.log"), RxTime::default());
    let depths: Vec<f64> = recs
        .iter()
        .filter_map(|r| match &r.sentence {
            Sentence::Dpt(d) => d.depth_m,
            _ => None,
        })
        .collect();
    assert_eq!(depths.len(), 33);
    assert!(depths.iter().all(|d| (0.5..30.0).contains(d)), "{depths:?}");
    assert!(
        recs.iter()
            .any(|r| matches!(&r.sentence, Sentence::Mtw(m) if m.temperature_c == Some(17.9)))
    );
}

#[test]
fn rst39_attitude() {
    let (recs, _) = decode_nmea(&load("nmea/gpsd/rst39.log"), RxTime::default());
    let Some(Sentence::Pashr(p)) =
        recs.iter().map(|r| &r.sentence).find(|s| matches!(s, Sentence::Pashr(_)))
    else {
        panic!()
    };
    // $PASHR,204132.000,010.51,T,+00.39,-00.79,-00.84,0.151,0.075,0.555,1,0*03
    assert_eq!(p.time.map(|t| t.nanos), Some((20 * 3600 + 41 * 60 + 32) * 1_000_000_000));
    assert_eq!(
        (p.heading_deg, p.heading_true, p.roll_deg, p.pitch_deg),
        (Some(10.51), Some(true), Some(0.39), Some(-0.79))
    );
    assert_eq!(
        (p.heave_m, p.heading_sd_deg, p.aiding, p.imu_status),
        (Some(-0.84), Some(0.555), Some(1), Some(0))
    );
}
