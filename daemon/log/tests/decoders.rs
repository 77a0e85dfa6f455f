//! The message decoders on bytes from outside: any bytes end in a value or
//! a typed error naming the field, never a panic; what the writer wrote
//! comes back.

use proptest::prelude::*;
use seafuse_log::{
    DecodeError, Decoded, LogReader, LogWriter, POINT_STRIDE, RawError, decode_correction,
    decode_fix, decode_log, decode_pose, decode_raw, decode_swath,
};

fn varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// `seafuse.RawBytes` as any protobuf encoder writes it.
fn raw_message(bytes: &[u8], mono: Option<u64>) -> Vec<u8> {
    let mut m = vec![0x0a];
    varint(bytes.len() as u64, &mut m);
    m.extend_from_slice(bytes);
    if let Some(t) = mono {
        m.push(0x10);
        varint(t, &mut m);
    }
    m
}

/// A swath message as the writer makes it, its bytes.
fn written_swath() -> Vec<u8> {
    static WRITTEN: std::sync::LazyLock<Vec<u8>> = std::sync::LazyLock::new(write_swath);
    WRITTEN.clone()
}

fn write_swath() -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let config = seafuse_config::LogConfig {
        dir: dir.path().to_path_buf(),
        min_free_mib: 0,
        ..Default::default()
    };
    let mut w = LogWriter::create(&config, "gavia").unwrap();
    let pose = seafuse_core::sounding::VehiclePose {
        easting: 450_000.0,
        northing: 3_960_000.0,
        depth: 10.0,
        altitude: 20.0,
        roll: 0.0,
        pitch: 0.0,
        heading: 1.0,
    };
    let soundings = (0..3)
        .map(|beam| seafuse_core::sounding::Sounding {
            ping: 7,
            beam,
            easting: 450_001.0 + f64::from(beam),
            northing: 3_960_001.0,
            depth: 30.0,
            angle: 0.1,
            range: 20.0,
            across: 1.0,
            along: 0.0,
            below_sonar: 20.0,
            uncertainty: 0.05,
            quality: 3,
            flags: seafuse_core::sounding::Flags(0),
        })
        .collect();
    let swath = seafuse_core::sounding::Swath {
        ping: 7,
        time_utc_ns: 1_700_000_000_000_000_000,
        pose,
        utm_zone: 31,
        soundings,
    };
    w.write_swath(&swath).unwrap();
    let file = w.current_file().unwrap().to_path_buf();
    w.finish().unwrap();
    let m = LogReader::open(&file).unwrap().next().unwrap().unwrap();
    assert!(matches!(m.decode().unwrap(), Decoded::Swath(s) if s == swath));
    m.data
}

#[test]
fn a_raw_length_past_the_message_names_the_field() {
    let mut m = vec![0x0a];
    varint(1 << 60, &mut m);
    m.extend_from_slice(b"short");
    let e = decode_raw(&m).unwrap_err();
    assert_eq!(e, RawError::DataPastEnd { at: 0, len: 1 << 60, remaining: 5 });
    assert!(e.to_string().contains("field 1 (data) claims 1152921504606846976 bytes"), "{e}");
    // An unknown length-delimited field, likewise.
    let mut m = vec![0x1a];
    varint(u64::MAX, &mut m);
    assert!(matches!(decode_raw(&m), Err(RawError::FieldPastEnd { field: 3, .. })));
}

#[test]
fn a_swath_whose_points_do_not_fill_the_data_is_refused_by_length() {
    let good = String::from_utf8(written_swath()).unwrap();
    let v: serde_json::Value = serde_json::from_str(&good).unwrap();
    let data = v["data"].as_str().unwrap();
    assert_eq!(data.len(), (3 * POINT_STRIDE).div_ceil(3) * 4);
    // One point less one byte.
    let mut short = v.clone();
    short["data"] = "A".repeat((POINT_STRIDE - 1).div_ceil(3) * 4).into();
    let e = decode_swath(&serde_json::to_vec(&short).unwrap()).unwrap_err();
    assert!(matches!(e, DecodeError::PointDataLength { .. }), "{e}");
    // A stride claiming more than any message holds.
    let mut wide = v.clone();
    wide["point_stride"] = u32::MAX.into();
    let e = decode_swath(&serde_json::to_vec(&wide).unwrap()).unwrap_err();
    assert!(matches!(e, DecodeError::PointStride { stride: u32::MAX, .. }), "{e}");
    let mut bad = v.clone();
    bad["data"] = format!("*{}", &data[1..]).into();
    assert!(matches!(
        decode_swath(&serde_json::to_vec(&bad).unwrap()),
        Err(DecodeError::PointData(_))
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn any_bytes_decode_or_fail_without_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        let _ = decode_raw(&bytes);
        let _ = decode_swath(&bytes);
        let _ = decode_pose(&bytes);
        let _ = decode_fix(&bytes);
        let _ = decode_log(&bytes);
        let _ = decode_correction(&bytes);
    }

    /// A written swath with bytes changed: a swath or an error.
    #[test]
    fn damaged_swaths_never_panic(edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6)) {
        let mut m = written_swath();
        for (i, b) in edits {
            let i = i.index(m.len());
            m[i] = b;
        }
        let _ = decode_swath(&m);
    }

    #[test]
    fn raw_round_trips(bytes in proptest::collection::vec(any::<u8>(), 0..600), mono in proptest::option::of(1u64..)) {
        let m = raw_message(&bytes, mono);
        let (back, t) = decode_raw(&m).unwrap();
        prop_assert_eq!(back, &bytes[..]);
        prop_assert_eq!(t, mono);
        // Cut anywhere inside: an error, never a panic or a wrong value.
        for cut in 1..m.len() {
            if let Ok((b, _)) = decode_raw(&m[..cut]) {
                prop_assert!(b.len() == bytes.len() && cut > bytes.len());
            }
        }
    }
}
