//! NMEA encoder/decoder round trips and resynchronisation properties.

use proptest::prelude::*;
use seafuse_drivers::RxTime;
use seafuse_drivers::nmea::*;

fn grid(scale: f64, lo: i64, hi: i64) -> impl Strategy<Value = Option<f64>> {
    proptest::option::of((lo..=hi).prop_map(move |k| k as f64 / scale))
}
fn angle() -> impl Strategy<Value = Option<f64>> {
    grid(1000.0, -360_000, 360_000)
}
fn length() -> impl Strategy<Value = Option<f64>> {
    grid(1000.0, -100_000_000, 100_000_000)
}
fn positive() -> impl Strategy<Value = Option<f64>> {
    grid(1000.0, 0, 100_000_000)
}
fn time() -> impl Strategy<Value = Option<TimeOfDay>> {
    proptest::option::of(prop_oneof![
        (0u64..8_640_000).prop_map(|cs| TimeOfDay { nanos: cs * 10_000_000 }),
        (0u64..86_400_000).prop_map(|ms| TimeOfDay { nanos: ms * 1_000_000 }),
        (0u64..86_400_000_000).prop_map(|us| TimeOfDay { nanos: us * 1_000 }),
    ])
}
fn lat() -> impl Strategy<Value = Option<f64>> {
    proptest::option::of(-90.0f64..90.0)
}
fn lon() -> impl Strategy<Value = Option<f64>> {
    proptest::option::of(-180.0f64..180.0)
}
fn mode() -> impl Strategy<Value = Option<char>> {
    proptest::option::of(prop_oneof![Just('A'), Just('D'), Just('E'), Just('N')])
}
fn date() -> impl Strategy<Value = Option<Date>> {
    proptest::option::of((1980u16..2079, 1u8..=12, 1u8..=28).prop_map(|(year, month, day)| Date {
        year,
        month,
        day,
    }))
}

fn sentence() -> impl Strategy<Value = Sentence> {
    prop_oneof![
        (
            time(),
            lat(),
            lon(),
            proptest::option::of(0u8..9),
            proptest::option::of(0u8..40),
            grid(100.0, 0, 9999),
            length(),
            length(),
            grid(10.0, 0, 999),
            proptest::option::of(0u16..1024)
        )
            .prop_map(
                |(
                    time,
                    lat,
                    lon,
                    quality,
                    satellites,
                    hdop,
                    altitude_m,
                    geoid_separation_m,
                    dgps_age_s,
                    dgps_station,
                )| Sentence::Gga(Gga {
                    time,
                    lat,
                    lon,
                    quality,
                    satellites,
                    hdop,
                    altitude_m,
                    geoid_separation_m,
                    dgps_age_s,
                    dgps_station
                })
            ),
        (
            time(),
            proptest::option::of(any::<bool>()),
            lat(),
            lon(),
            positive(),
            angle(),
            date(),
            angle(),
            mode()
        )
            .prop_map(
                |(
                    time,
                    valid,
                    lat,
                    lon,
                    speed_knots,
                    course_deg,
                    date,
                    magnetic_variation_deg,
                    mode,
                )| Sentence::Rmc(Rmc {
                    time,
                    valid,
                    lat,
                    lon,
                    speed_knots,
                    course_deg,
                    date,
                    magnetic_variation_deg,
                    mode
                })
            ),
        (
            time(),
            proptest::option::of(1u8..=31),
            proptest::option::of(1u8..=12),
            proptest::option::of(1980u16..2100),
            proptest::option::of(-13i8..=13),
            proptest::option::of(0u8..60)
        )
            .prop_map(|(time, day, month, year, zone_hours, zone_minutes)| Sentence::Zda(
                Zda { time, day, month, year, zone_hours, zone_minutes }
            )),
        (lat(), lon(), time(), proptest::option::of(any::<bool>()), mode()).prop_map(
            |(lat, lon, time, valid, mode)| Sentence::Gll(Gll { lat, lon, time, valid, mode })
        ),
        (angle(), angle(), positive(), positive(), mode()).prop_map(
            |(course_true_deg, course_magnetic_deg, speed_knots, speed_kmh, mode)| Sentence::Vtg(
                Vtg { course_true_deg, course_magnetic_deg, speed_knots, speed_kmh, mode }
            )
        ),
        angle().prop_map(|heading_deg| Sentence::Hdt(Hdt { heading_deg })),
        (angle(), angle(), angle()).prop_map(
            |(heading_magnetic_deg, deviation_deg, variation_deg)| Sentence::Hdg(Hdg {
                heading_magnetic_deg,
                deviation_deg,
                variation_deg
            })
        ),
        (angle(), proptest::option::of(any::<bool>()))
            .prop_map(|(rate_deg_per_min, valid)| Sentence::Rot(Rot { rate_deg_per_min, valid })),
        (positive(), length(), positive()).prop_map(|(depth_m, offset_m, max_range_m)| {
            Sentence::Dpt(Dpt { depth_m, offset_m, max_range_m })
        }),
        (positive(), positive(), positive()).prop_map(|(depth_ft, depth_m, depth_fathoms)| {
            Sentence::Dbt(Dbt { depth_ft, depth_m, depth_fathoms })
        }),
        length().prop_map(|temperature_c| Sentence::Mtw(Mtw { temperature_c })),
        (
            time(),
            angle(),
            proptest::option::of(any::<bool>()),
            angle(),
            angle(),
            length(),
            (angle(), angle(), angle()),
            proptest::option::of(0u8..3),
            proptest::option::of(0u8..2)
        )
            .prop_map(
                |(
                    time,
                    heading_deg,
                    heading_true,
                    roll_deg,
                    pitch_deg,
                    heave_m,
                    (roll_sd_deg, pitch_sd_deg, heading_sd_deg),
                    aiding,
                    imu_status,
                )| Sentence::Pashr(Pashr {
                    time,
                    heading_deg,
                    heading_true,
                    roll_deg,
                    pitch_deg,
                    heave_m,
                    roll_sd_deg,
                    pitch_sd_deg,
                    heading_sd_deg,
                    aiding,
                    imu_status
                })
            ),
        (angle(), angle())
            .prop_map(|(pitch_deg, roll_deg)| Sentence::Phtro(Phtro { pitch_deg, roll_deg })),
        (
            proptest::option::of(0u8..3),
            proptest::option::of(0u8..3),
            proptest::option::of(0u8..3),
            proptest::option::of(0u8..3)
        )
            .prop_map(|(horizontal, height, heading, roll_pitch)| Sentence::Psxn(
                Psxn::Quality { horizontal, height, heading, roll_pitch }
            )),
        (angle(), angle()).prop_map(|(calibration_deg, offset_deg)| Sentence::Psxn(Psxn::Gyro {
            calibration_deg,
            offset_deg
        })),
        (angle(), angle(), angle(), length()).prop_map(
            |(roll_deg, pitch_deg, heading_deg, heave_m)| Sentence::Psxn(Psxn::Attitude {
                roll_deg,
                pitch_deg,
                heading_deg,
                heave_m
            })
        ),
        (angle(), angle(), angle(), length()).prop_map(
            |(roll_rate_dps, pitch_rate_dps, yaw_rate_dps, vertical_velocity_mps)| Sentence::Psxn(
                Psxn::Rates { roll_rate_dps, pitch_rate_dps, yaw_rate_dps, vertical_velocity_mps }
            )
        ),
    ]
}

/// Positions go through ddmm.mmmmmmm: equal to 1e-7 arc-minute.
fn same(a: &Sentence, b: &Sentence) -> bool {
    fn near(x: Option<f64>, y: Option<f64>) -> bool {
        match (x, y) {
            (Some(x), Some(y)) => (x - y).abs() < 1e-8,
            (None, None) => true,
            _ => false,
        }
    }
    match (a, b) {
        (Sentence::Gga(x), Sentence::Gga(y)) => {
            near(x.lat, y.lat)
                && near(x.lon, y.lon)
                && Gga { lat: None, lon: None, ..x.clone() }
                    == Gga { lat: None, lon: None, ..y.clone() }
        }
        (Sentence::Rmc(x), Sentence::Rmc(y)) => {
            near(x.lat, y.lat)
                && near(x.lon, y.lon)
                && Rmc { lat: None, lon: None, ..x.clone() }
                    == Rmc { lat: None, lon: None, ..y.clone() }
        }
        (Sentence::Gll(x), Sentence::Gll(y)) => {
            near(x.lat, y.lat)
                && near(x.lon, y.lon)
                && Gll { lat: None, lon: None, ..x.clone() }
                    == Gll { lat: None, lon: None, ..y.clone() }
        }
        _ => a == b,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn every_typed_sentence_round_trips(s in sentence(), talker in prop_oneof![Just(*b"GP"), Just(*b"IN"), Just(*b"HE")]) {
        let wire = encode(talker, &s);
        prop_assert!(wire.ends_with("\r\n"));
        prop_assert!(wire.len() <= MAX_SENTENCE_LEN);
        let parsed = parse_sentence(wire.as_bytes()).map_err(|e| TestCaseError::fail(format!("{wire:?}: {e}")))?;
        prop_assert_eq!(parsed.checksum, Checksum::Valid);
        prop_assert!(same(&parsed.sentence, &s), "{:?}\n{}\n{:?}", s, wire, parsed.sentence);
        if !matches!(s, Sentence::Pashr(_) | Sentence::Phtro(_) | Sentence::Psxn(_)) {
            prop_assert_eq!(parsed.talker, Some(talker));
        }
    }

    /// Random garbage between valid sentences, and arbitrary chunking, never
    /// loses a valid sentence.
    #[test]
    fn garbage_between_sentences_loses_nothing(
        items in proptest::collection::vec((sentence(), proptest::collection::vec(any::<u8>(), 0..80)), 1..20),
        cuts in proptest::collection::vec(1usize..64, 1..50),
    ) {
        let mut stream = Vec::new();
        let mut wanted = Vec::new();
        for (s, garbage) in &items {
            stream.extend_from_slice(garbage);
            // Garbage may end mid-line; a real sentence still starts on its own `$`.
            stream.extend_from_slice(b"\r\n");
            wanted.push((stream.len() as u64, s.clone()));
            stream.extend_from_slice(encode(*b"GP", s).as_bytes());
        }
        let mut dec = NmeaDecoder::new();
        let mut out = Vec::new();
        let mut at = 0;
        for (i, c) in cuts.iter().cycle().enumerate() {
            if at >= stream.len() { break; }
            let end = (at + c).min(stream.len());
            dec.feed(&stream[at..end], RxTime { mono_ns: i as u64, utc_ns: 0 }, &mut out);
            at = end;
        }
        dec.finish(&mut out);
        for (offset, s) in &wanted {
            let found = out.iter().find(|r| r.offset == *offset);
            prop_assert!(found.is_some_and(|r| r.checksum == Checksum::Valid && same(&r.sentence, s)), "lost sentence at {offset}: {s:?}");
        }
    }

    /// Chunk boundaries do not change what is decoded.
    #[test]
    fn chunking_is_invisible(cut in 1usize..200) {
        let text = b"2014-08-01T00:00:00.285000Z $INZDA,000000.17,01,08,2014,,*7E\r\n$GPHDT,12.5,T\r\n$GPHDT,1,T*00\r\n#junk\n$PSXN,23,0.35,-1.74,218.26,0.58*13\n";
        let (whole, s1) = decode_nmea(text, RxTime::default());
        let mut dec = NmeaDecoder::new();
        let mut out = Vec::new();
        for c in text.chunks(cut) { dec.feed(c, RxTime::default(), &mut out); }
        dec.finish(&mut out);
        prop_assert_eq!(&out, &whole);
        prop_assert_eq!(dec.summary(), s1);
    }
}

#[test]
fn unchecked_bad_and_unknown_sentences() {
    let good = |body: &str| format!("${body}*{:02X}\r\n", checksum(body.as_bytes()));
    let text = format!(
        "$GPHDT,12.5,T\r\n$GPHDT,12.5,T*00\r\n{}$PFEC,GPatt,1*00\r\n{}{}$GPHDT,1",
        good("GPGSV,1,1,00"),
        good("PTNTA,1"),
        good("GPGGA,abc,,,,,,,,,,,,,")
    );
    let text = text.as_bytes();
    let (recs, s) = decode_nmea(text, RxTime::default());
    assert_eq!(recs[0].checksum, Checksum::Unchecked);
    assert!(matches!(recs[0].sentence, Sentence::Hdt(Hdt { heading_deg: Some(12.5) })));
    assert_eq!(s.bad_checksum, 2, "{s:?}");
    assert_eq!(s.records.get("GSV"), Some(&1));
    assert_eq!(s.records.get("PTNTA"), Some(&1));
    assert_eq!(s.records.get("HDT"), Some(&1));
    // A malformed field keeps the sentence (raw) and names the field.
    assert_eq!(s.records.get("GGA"), Some(&1));
    assert!(s.errors.iter().any(|e| e.reason.contains("GGA field 1 (UTC time)")), "{:?}", s.errors);
    // Cut off at end of input without checksum: not accepted.
    assert_eq!(recs.len(), 4);
    assert!(s.skipped_bytes > 0);
}

#[test]
fn overlong_lines_are_bounded_and_resync() {
    let mut text = vec![b'x'; 10 * MAX_LINE_LEN];
    text.extend_from_slice(b"$GPHDT,1.5,T*");
    let sum = checksum(b"GPHDT,1.5,T");
    text.extend_from_slice(format!("{sum:02X}\r\n").as_bytes());
    let mut dec = NmeaDecoder::new();
    let mut out = Vec::new();
    for c in text.chunks(100) {
        dec.feed(c, RxTime::default(), &mut out);
    }
    assert_eq!(out.len(), 1);
    assert_eq!(dec.summary().skipped_bytes, 10 * MAX_LINE_LEN as u64);
}

#[test]
fn records_carry_the_receive_time_of_their_first_byte() {
    let a = RxTime { mono_ns: 1, utc_ns: 10 };
    let b = RxTime { mono_ns: 2, utc_ns: 20 };
    let s1 = encode(*b"GP", &Sentence::Hdt(Hdt { heading_deg: Some(1.0) }));
    let s2 = encode(*b"GP", &Sentence::Hdt(Hdt { heading_deg: Some(2.0) }));
    let text = format!("{s1}{s2}");
    // The first sentence starts in chunk a and ends in chunk b; the second starts in b.
    let cut = s1.len() - 3;
    let mut dec = NmeaDecoder::new();
    let mut out = Vec::new();
    dec.feed(&text.as_bytes()[..cut], a, &mut out);
    assert!(out.is_empty());
    dec.feed(&text.as_bytes()[cut..], b, &mut out);
    assert_eq!(out.len(), 2);
    assert_eq!((out[0].rx, out[0].offset), (a, 0));
    assert_eq!((out[1].rx, out[1].offset), (b, s1.len() as u64));
}

#[test]
fn a_sentence_starting_mid_line_gets_its_own_chunk_time() {
    let rx = |n: u64| RxTime { mono_ns: n, utc_ns: n as i64 };
    let s = encode(*b"GP", &Sentence::Hdt(Hdt { heading_deg: Some(3.0) }));
    // Junk, then the sentence, on one line arriving one byte per read.
    let text = format!("junk junk {s}");
    let mut dec = NmeaDecoder::new();
    let mut out = Vec::new();
    for (i, b) in text.as_bytes().iter().enumerate() {
        dec.feed(std::slice::from_ref(b), rx(i as u64), &mut out);
    }
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].offset, 10);
    assert_eq!(out[0].rx, rx(10));
}
