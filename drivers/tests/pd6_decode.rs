//! PD6 decoding, encoding and resynchronisation.

use proptest::prelude::*;
use seafuse_drivers::RxTime;
use seafuse_drivers::pd6::*;

const SAMPLE: &[u8] = b":SA, +2.50, -1.25,123.45\r\n\
:TS,14080112304567,35.0,+12.5, 10.3,1500.2,000\r\n\
:WI,+00100,-00200,+00010,+00003,A\r\n\
:BI,-32768,-32768,-32768,-32768,V\r\n\
:WS,+00120,+00230,-00010,A\r\n\
:BS,+00512,-01024,+00005,A\r\n\
:WE,+00001,+00002,+00003,A\r\n\
:BE,+00300,+00400,-00020,A\r\n\
:WD,+00000000.00,+00000000.00,+00000000.00,0000.00,000.00\r\n\
:BD,+00000012.34,-00000056.78,+00000000.90,0006.12,000.20\r\n";

#[test]
fn decodes_every_group() {
    let (recs, s) = decode_pd6(SAMPLE, RxTime::default());
    assert_eq!(recs.len(), 10, "{:?}", s.errors);
    assert_eq!(s.format, "pd6");
    assert_eq!(s.errors_total, 0);
    assert_eq!(
        recs[0].group,
        Pd6::Attitude { pitch_deg: 2.5, roll_deg: -1.25, heading_deg: 123.45 }
    );
    assert_eq!(recs[1].group.sensor_time_ns(), Some(1_406_896_245_670_000_000)); // 2014-08-01T12:30:45.67Z
    assert!(matches!(
        recs[3].group,
        Pd6::Instrument { reference: Reference::Bottom, x: BAD_VELOCITY, valid: false, .. }
    ));
    assert!(matches!(
        recs[5].group,
        Pd6::Ship {
            reference: Reference::Bottom,
            transverse: 512,
            longitudinal: -1024,
            normal: 5,
            valid: true
        }
    ));
    assert!(matches!(
        recs[7].group,
        Pd6::Earth { reference: Reference::Bottom, east: 300, north: 400, up: -20, valid: true }
    ));
    let Pd6::Distance {
        reference: Reference::Bottom,
        east_m,
        north_m,
        range_to_bottom_m,
        time_since_good_s,
        ..
    } = recs[9].group
    else {
        panic!()
    };
    assert_eq!((east_m, north_m, range_to_bottom_m, time_since_good_s), (12.34, -56.78, 6.12, 0.2));
    for k in ["SA", "TS", "WI", "BI", "WS", "BS", "WE", "BE", "WD", "BD"] {
        assert_eq!(s.records.get(k), Some(&1), "{k}");
    }
    assert_eq!(decode_pd6_summary(SAMPLE), s);
}

#[test]
fn bad_lines_are_reported_and_skipped() {
    let text = b"\x00\x01junk:BE,+00300,+00400,-00020,A\r\n:BE,+00x00,+00400,-00020,A\r\n:ZZ,1\r\n:BD,1,2\r\n:SA,1,2,3\r\n";
    let (recs, s) = decode_pd6(text, RxTime::default());
    assert_eq!(recs.len(), 2);
    assert_eq!(s.errors_total, 4, "{:?}", s.errors);
    assert!(s.errors.iter().any(|e| e.reason.contains(":BE field 1")));
    assert!(s.errors.iter().any(|e| e.reason.contains("unknown PD6 group \"ZZ\"")));
    assert!(s.errors.iter().any(|e| e.reason.contains(":BD needs 5 fields, has 2")));
    assert_eq!(recs[0].offset, 6);
}

fn group() -> impl Strategy<Value = Pd6> {
    let mm = || -32768i32..=32767;
    let reference = || prop_oneof![Just(Reference::Water), Just(Reference::Bottom)];
    let c = |lo: i64, hi: i64, scale: f64| (lo..=hi).prop_map(move |k| k as f64 / scale);
    prop_oneof![
        (c(-9000, 9000, 100.0), c(-18000, 18000, 100.0), c(0, 35999, 100.0)).prop_map(
            |(pitch_deg, roll_deg, heading_deg)| Pd6::Attitude { pitch_deg, roll_deg, heading_deg }
        ),
        (
            any::<[u8; 7]>().prop_map(|s| s.map(|v| v % 100)),
            c(0, 450, 10.0),
            c(-50, 400, 10.0),
            c(0, 99999, 10.0),
            c(13000, 17000, 10.0),
            0u32..1000
        )
            .prop_map(
                |(
                    stamp,
                    salinity_ppt,
                    temperature_c,
                    transducer_depth_m,
                    sound_speed_m_s,
                    bit_result,
                )| Pd6::Timing {
                    stamp,
                    salinity_ppt,
                    temperature_c,
                    transducer_depth_m,
                    sound_speed_m_s,
                    bit_result
                }
            ),
        (reference(), mm(), mm(), mm(), mm(), any::<bool>()).prop_map(
            |(reference, x, y, z, error, valid)| Pd6::Instrument {
                reference,
                x,
                y,
                z,
                error,
                valid
            }
        ),
        (reference(), mm(), mm(), mm(), any::<bool>()).prop_map(
            |(reference, transverse, longitudinal, normal, valid)| Pd6::Ship {
                reference,
                transverse,
                longitudinal,
                normal,
                valid
            }
        ),
        (reference(), mm(), mm(), mm(), any::<bool>()).prop_map(
            |(reference, east, north, up, valid)| Pd6::Earth { reference, east, north, up, valid }
        ),
        (
            reference(),
            c(-99_999_999, 99_999_999, 100.0),
            c(-99_999_999, 99_999_999, 100.0),
            c(-99_999_999, 99_999_999, 100.0),
            c(0, 999_999, 100.0),
            c(0, 99_999, 100.0)
        )
            .prop_map(
                |(reference, east_m, north_m, up_m, range_to_bottom_m, time_since_good_s)| {
                    Pd6::Distance {
                        reference,
                        east_m,
                        north_m,
                        up_m,
                        range_to_bottom_m,
                        time_since_good_s,
                    }
                }
            ),
    ]
}

proptest! {
    #[test]
    fn groups_round_trip(g in group()) {
        let line = encode(&g);
        prop_assert_eq!(parse_line(line.as_bytes()), Ok(g));
    }

    #[test]
    fn garbage_between_lines_loses_nothing(
        items in proptest::collection::vec((group(), proptest::collection::vec(any::<u8>().prop_filter("no group start", |b| *b != b':'), 0..60)), 1..20),
        cut in 1usize..50,
    ) {
        let mut stream = Vec::new();
        let mut wanted = Vec::new();
        for (g, garbage) in &items {
            stream.extend_from_slice(garbage);
            stream.extend_from_slice(b"\r\n");
            wanted.push((stream.len() as u64, g.clone()));
            stream.extend_from_slice(encode(g).as_bytes());
        }
        let mut dec = Pd6Decoder::new();
        let mut out = Vec::new();
        for c in stream.chunks(cut) { dec.feed(c, RxTime::default(), &mut out); }
        dec.finish(&mut out);
        for (offset, g) in &wanted {
            prop_assert!(out.iter().any(|r| r.offset == *offset && r.group == *g), "lost {g:?} at {offset}");
        }
    }
}
