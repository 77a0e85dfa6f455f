//! Records built byte by byte from the layout document
//! (`shared/reference/7k-and-pd0-layouts.md`), independent of the encoder,
//! and checked field by field after decoding.

use seafuse_drivers::s7k::*;

/// Little-endian byte builder for hand-made records.
#[derive(Default)]
struct B(Vec<u8>);
impl B {
    fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    fn u16(&mut self, v: u16) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u64(&mut self, v: u64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f32(&mut self, v: f32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn raw(&mut self, v: &[u8]) -> &mut Self {
        self.0.extend_from_slice(v);
        self
    }
}

/// Writes `v` at byte `off` of `body`, growing it as needed.
fn at(body: &mut Vec<u8>, off: usize, v: &[u8]) {
    if body.len() < off + v.len() {
        body.resize(off + v.len(), 0);
    }
    body[off..off + v.len()].copy_from_slice(v);
}

/// A DRF by hand: 64-byte header, body, u32 sum of all preceding bytes.
/// `size_field` lets the BlueView test write its own size semantics.
fn drf_with(record_type: u32, body: &[u8], flags: u16, size_field: Option<u32>) -> Vec<u8> {
    let size = (64 + body.len() + 4) as u32;
    let mut b = B::default();
    b.u16(5).u16(60).u32(0x0000_FFFF).u32(size_field.unwrap_or(size)).u32(0).u32(0);
    b.u16(2026).u16(346).f32(12.5).u8(8).u8(3); // 7KTIME at byte 20
    b.u16(1).u32(record_type).u32(7125).u16(0).u16(2).u32(9).u16(flags).u16(0).u32(0).u32(0).u32(0);
    assert_eq!(b.0.len(), 64);
    b.raw(body);
    let sum: u32 = b.0.iter().map(|&x| u32::from(x)).sum();
    b.u32(sum);
    b.0
}

fn drf(record_type: u32, body: &[u8]) -> Vec<u8> {
    drf_with(record_type, body, 1, None)
}

/// Decodes exactly one record out of `bytes` with a fresh decoder.
fn one(bytes: &[u8]) -> (RecordHeader, Record) {
    let mut out = Vec::new();
    let mut dec = S7kDecoder::new(Flavour::Reson);
    let mut sink = |d: Decoded<'_>| match d {
        Decoded::Record { frame, .. } => out.push((frame.header, frame.record().unwrap())),
        Decoded::Bad { offset, error } => panic!("bad at {offset}: {error}"),
    };
    dec.push(bytes, &mut sink);
    dec.finish(&mut sink);
    assert_eq!(dec.summary().skipped_bytes, 0);
    assert_eq!(out.len(), 1);
    out.pop().unwrap()
}

#[test]
fn drf_header_fields() {
    let bytes = drf(7400, &[1, 2, 3]);
    let (h, r) = one(&bytes);
    assert_eq!(h.protocol_version, 5);
    assert_eq!(h.offset, 60);
    assert_eq!(h.sync_pattern, 0xFFFF);
    assert_eq!(h.size as usize, bytes.len());
    assert_eq!(h.time, SevenKTime { year: 2026, day: 346, seconds: 12.5, hour: 8, minute: 3 });
    assert_eq!(h.record_version, 1);
    assert_eq!(h.record_type, 7400);
    assert_eq!(h.device_id, 7125);
    assert_eq!(h.system_enumerator, 2);
    assert_eq!(h.record_count, 9);
    assert_eq!(h.flags, 1);
    assert_eq!(r, Record::Raw { record_type: 7400, bytes: vec![1, 2, 3] });
    // The encoder reproduces the hand-made frame exactly.
    assert_eq!(encode_record(&r, &h, None, Flavour::Reson), bytes);
}

#[test]
fn checksum_verified_only_when_flagged() {
    let mut bytes = drf(7400, &[1, 2, 3]);
    let n = bytes.len();
    bytes[n - 1] ^= 0x55;
    let s = decode_file_summary(&bytes);
    assert_eq!(s.bad_checksum, 1);
    assert_eq!(s.errors[0].offset, 0);
    assert_eq!(s.skipped_bytes, n as u64);
    // Same corruption without flags bit 0: accepted, checksum not verified.
    let mut bytes = drf_with(7400, &[1, 2, 3], 0, None);
    bytes[n - 1] ^= 0x55;
    let mut verified = None;
    let mut dec = S7kDecoder::new(Flavour::Reson);
    let mut sink = |d: Decoded<'_>| {
        if let Decoded::Record { frame, .. } = d {
            verified = Some(frame.checksum_verified)
        }
    };
    dec.push(&bytes, &mut sink);
    dec.finish(&mut sink);
    assert_eq!(verified, Some(false));
}

#[test]
fn optional_data_section() {
    // 7200 with the catalog pointer in its optional data.
    let mut body = vec![0u8; 316];
    at(&mut body, 40, &0u32.to_le_bytes());
    let mut opt = B::default();
    opt.u32(4096).u64(123_456_789);
    let mut b = B::default();
    let size = (64 + body.len() + opt.0.len() + 4) as u32;
    b.u16(5).u16(60).u32(0xFFFF).u32(size).u32((64 + body.len()) as u32).u32(7300);
    b.u16(2026).u16(1).f32(0.0).u8(0).u8(0);
    b.u16(1).u32(7200).u32(1).u16(0).u16(0).u32(0).u16(1).u16(0).u32(0).u32(0).u32(0);
    b.raw(&body).raw(&opt.0);
    let sum: u32 = b.0.iter().map(|&x| u32::from(x)).sum();
    b.u32(sum);
    let mut got = None;
    let mut dec = S7kDecoder::new(Flavour::Reson);
    dec.push(&b.0, &mut |d| {
        if let Decoded::Record { frame, .. } = d {
            assert_eq!(frame.body.len(), 316);
            got = frame.optional.and_then(FileHeader::catalog_pointer);
        }
    });
    assert_eq!(got, Some((4096, 123_456_789)));
}

#[test]
fn record_7000_sonar_settings() {
    let mut body = vec![0u8; 156];
    at(&mut body, 0, &0x0102_0304_0506_0708u64.to_le_bytes());
    at(&mut body, 8, &4242u32.to_le_bytes());
    at(&mut body, 12, &3u16.to_le_bytes());
    at(&mut body, 14, &2.25e6f32.to_le_bytes());
    at(&mut body, 18, &34_000f32.to_le_bytes());
    at(&mut body, 22, &1.0e5f32.to_le_bytes());
    at(&mut body, 26, &20e-6f32.to_le_bytes());
    at(&mut body, 42, &7u16.to_le_bytes());
    at(&mut body, 50, &(1.0f32 / 30.0).to_le_bytes());
    at(&mut body, 54, &10.0f32.to_le_bytes());
    at(&mut body, 66, &(1u32 << 26).to_le_bytes());
    at(&mut body, 122, &0.0175f32.to_le_bytes());
    at(&mut body, 142, &600.0f32.to_le_bytes());
    at(&mut body, 146, &1497.5f32.to_le_bytes());
    at(&mut body, 150, &30.0f32.to_le_bytes());
    at(&mut body, 154, &0xBEEFu16.to_le_bytes());
    let (_, r) = one(&drf(7000, &body));
    let Record::SonarSettings(s) = r else { panic!("{r:?}") };
    assert_eq!(s.sonar_id, 0x0102_0304_0506_0708);
    assert_eq!((s.ping_number, s.multi_ping), (4242, 3));
    assert_eq!(s.frequency_hz, 2.25e6);
    assert_eq!(s.sample_rate_hz, 34_000.0);
    assert_eq!(s.receiver_bandwidth_hz, 1.0e5);
    assert_eq!(s.tx_pulse_width_s, 20e-6);
    assert_eq!(s.tx_pulse_mode, 7);
    assert_eq!(s.ping_period_s, 1.0 / 30.0);
    assert_eq!(s.range_m, 10.0);
    assert_eq!(s.control_flags, 1 << 26);
    assert_eq!(s.rx_beamwidth_rad, 0.0175);
    assert_eq!(s.absorption_db_km, 600.0);
    assert_eq!(s.sound_velocity_mps, 1497.5);
    assert_eq!(s.spreading_db, 30.0);
    assert_eq!(s.reserved1, 0xBEEF);
    assert_eq!(Record::SonarSettings(s).encode_body(), body);
}

#[test]
fn record_7001_configuration() {
    let mut b = B::default();
    b.u64(99).u32(2);
    let mut desc = b"MB2250 sonar head".to_vec();
    desc.resize(60, 0);
    b.u32(0xABCD).raw(&desc).u32(0x0800).u64(555).u32(11).raw(b"<xml>a</xml>"[..11].as_ref());
    let mut desc2 = b"INS".to_vec();
    desc2.resize(60, 0);
    b.u32(7).raw(&desc2).u32(0).u64(1).u32(0);
    let (_, r) = one(&drf(7001, &b.0));
    let Record::Configuration(c) = r.clone() else { panic!("{r:?}") };
    assert_eq!(c.sonar_serial, 99);
    assert_eq!(c.devices.len(), 2);
    assert_eq!(c.devices[0].identifier, 0xABCD);
    assert_eq!(c.devices[0].description, "MB2250 sonar head");
    assert_eq!(c.devices[0].alphadata_card, 0x0800);
    assert_eq!(c.devices[0].serial_number, 555);
    assert_eq!(c.devices[0].info_text(), "<xml>a</xml");
    assert_eq!(c.devices[1].description, "INS");
    assert!(c.devices[1].info.is_empty());
    assert_eq!(r.encode_body(), b.0);
}

#[test]
fn record_7004_beam_geometry() {
    let mut b = B::default();
    b.u64(5).u32(3);
    for v in [0.0f32, 0.0, 0.0, -1.0, 0.0, 1.0, 0.017, 0.017, 0.017, 0.018, 0.019, 0.020] {
        b.f32(v);
    }
    let (_, r) = one(&drf(7004, &b.0));
    let Record::BeamGeometry(g) = r.clone() else { panic!() };
    assert_eq!(g.sonar_id, 5);
    assert_eq!(g.beam_count(), 3);
    assert_eq!(g.across_track_angle_rad, vec![-1.0, 0.0, 1.0]);
    assert_eq!(g.beamwidth_across_rad, vec![0.018, 0.019, 0.020]);
    assert_eq!(g.tx_delay_samples, None);
    assert_eq!(r.encode_body(), b.0);
    // A fifth array (HydroSweep Tx delay) is recognised from the size.
    b.f32(1.0).f32(2.0).f32(3.0);
    let (_, r) = one(&drf(7004, &b.0));
    let Record::BeamGeometry(g) = r else { panic!() };
    assert_eq!(g.tx_delay_samples, Some(vec![1.0, 2.0, 3.0]));
}

#[test]
fn record_7006_bathymetry() {
    let mut body = vec![0u8; 24];
    at(&mut body, 0, &11u64.to_le_bytes());
    at(&mut body, 8, &77u32.to_le_bytes());
    at(&mut body, 12, &1u16.to_le_bytes());
    at(&mut body, 14, &2u32.to_le_bytes());
    body[18] = 0b10;
    body[19] = 1;
    at(&mut body, 20, &1500.0f32.to_le_bytes());
    let mut b = B::default();
    b.raw(&body).f32(0.008).f32(0.009).u8(0x0F).u8(0x03).f32(40.0).f32(41.0);
    let (_, r) = one(&drf(7006, &b.0));
    let Record::Bathymetry(x) = r.clone() else { panic!() };
    assert_eq!((x.sonar_id, x.ping_number, x.multi_ping), (11, 77, 1));
    assert_eq!((x.flags, x.sound_velocity_flag, x.sound_velocity_mps), (2, 1, 1500.0));
    assert_eq!(x.range_twtt_s, vec![0.008, 0.009]);
    assert_eq!(x.quality, vec![0x0F, 0x03]);
    assert_eq!(x.intensity, vec![40.0, 41.0]);
    assert_eq!(x.depth_gates_s, None);
    assert_eq!(r.encode_body(), b.0);
}

#[test]
fn record_7027_raw_detection() {
    let mut rth = vec![0u8; 99];
    at(&mut rth, 0, &0x7027u64.to_le_bytes());
    at(&mut rth, 8, &1234u32.to_le_bytes());
    at(&mut rth, 12, &0u16.to_le_bytes());
    at(&mut rth, 14, &2u32.to_le_bytes());
    at(&mut rth, 18, &36u32.to_le_bytes()); // 2 bytes beyond v3's 34
    rth[22] = 1;
    at(&mut rth, 23, &0x0000_0003u32.to_le_bytes());
    at(&mut rth, 27, &34_000.0f32.to_le_bytes());
    at(&mut rth, 31, &0.01f32.to_le_bytes());
    at(&mut rth, 35, &(-0.02f32).to_le_bytes());
    at(&mut rth, 39 + 14 * 4, &0xFFu32.to_le_bytes());
    let mut rd = Vec::new();
    for (i, point) in [(10u16, 400.5f32), (11, 401.25)] {
        let mut d = vec![0u8; 36];
        at(&mut d, 0, &i.to_le_bytes());
        at(&mut d, 2, &point.to_le_bytes());
        at(&mut d, 6, &(-0.5f32 + f32::from(i) * 0.01).to_le_bytes());
        at(&mut d, 10, &0b1_0000_0101u32.to_le_bytes());
        at(&mut d, 14, &3u32.to_le_bytes());
        at(&mut d, 18, &0.05f32.to_le_bytes());
        at(&mut d, 22, &1000.0f32.to_le_bytes());
        at(&mut d, 26, &300.0f32.to_le_bytes());
        at(&mut d, 30, &500.0f32.to_le_bytes());
        at(&mut d, 34, &[0xAA, i as u8]);
        rd.extend_from_slice(&d);
    }
    let body = [rth, rd].concat();
    let (h, r) = one(&drf(7027, &body));
    let Record::RawDetection(x) = r.clone() else { panic!() };
    assert_eq!((x.sonar_id, x.ping_number, x.multi_ping), (0x7027, 1234, 0));
    assert_eq!((x.data_field_size, x.detection_algorithm, x.flags), (36, 1, 3));
    assert_eq!((x.sample_rate_hz, x.tx_angle_rad, x.applied_roll_rad), (34_000.0, 0.01, -0.02));
    assert_eq!(x.reserved[14], 0xFF);
    assert_eq!(x.detections.len(), 2);
    let d = x.detections[1];
    assert_eq!((d.beam, d.detection_point, d.rx_angle_rad), (11, 401.25, -0.5 + 11.0 * 0.01));
    assert_eq!((d.flags, d.quality, d.uncertainty, d.intensity), (0b1_0000_0101, 3, 0.05, 1000.0));
    assert_eq!((d.min_limit, d.max_limit), (300.0, 500.0));
    assert_eq!(x.detection_extra, vec![0xAA, 10, 0xAA, 11]);
    // range = sample / rate * c / 2
    assert!((d.range_m(34_000.0, 1500.0) - 401.25 / 34_000.0 * 750.0).abs() < 1e-9);
    assert_eq!(encode_record(&r, &h, None, Flavour::Reson), drf(7027, &body));
}

#[test]
fn record_7200_file_header() {
    let mut body = vec![0u8; 316];
    at(&mut body, 0, &[7u8; 16]);
    at(&mut body, 16, &2u16.to_le_bytes());
    at(&mut body, 20, &[9u8; 16]);
    at(&mut body, 36, &12u32.to_le_bytes());
    at(&mut body, 40, &2u32.to_le_bytes());
    at(&mut body, 44, b"wreck_line_07");
    at(&mut body, 108, b"seafuse 0.1");
    at(&mut body, 124, b"gavia");
    at(&mut body, 188, b"crosshatch 4 m");
    let mut b = B::default();
    b.raw(&body).u32(7125).u16(0).u32(1003).u16(1);
    let (_, r) = one(&drf(7200, &b.0));
    let Record::FileHeader(f) = r.clone() else { panic!() };
    assert_eq!(f.file_id, [7; 16]);
    assert_eq!(f.version, 2);
    assert_eq!(f.session_id, [9; 16]);
    assert_eq!(f.record_data_size, 12);
    assert_eq!(f.recording_name, "wreck_line_07");
    assert_eq!(f.recording_program_version, "seafuse 0.1");
    assert_eq!(f.user_defined_name, "gavia");
    assert_eq!(f.notes, "crosshatch 4 m");
    assert_eq!(f.devices, vec![(7125, 0), (1003, 1)]);
    assert_eq!(r.encode_body(), b.0);
}

#[test]
fn record_7300_file_catalog() {
    let mut b = B::default();
    b.u32(14).u16(1).u32(1).u32(0);
    let mut e = vec![0u8; 48];
    at(&mut e, 0, &1000u32.to_le_bytes());
    at(&mut e, 4, &0x1_0000_0000u64.to_le_bytes());
    at(&mut e, 12, &7027u16.to_le_bytes());
    at(&mut e, 14, &7125u16.to_le_bytes());
    at(&mut e, 16, &3u16.to_le_bytes());
    at(&mut e, 18, &2026u16.to_le_bytes());
    at(&mut e, 20, &100u16.to_le_bytes());
    at(&mut e, 22, &1.5f32.to_le_bytes());
    e[26] = 23;
    e[27] = 59;
    at(&mut e, 28, &5u32.to_le_bytes());
    at(&mut e, 46, &0x1234u16.to_le_bytes());
    b.raw(&e);
    let (_, r) = one(&drf(7300, &b.0));
    let Record::FileCatalog(c) = r.clone() else { panic!() };
    assert_eq!((c.rth_size, c.version, c.entries.len()), (14, 1, 1));
    let x = c.entries[0];
    assert_eq!(
        (x.size, x.offset, x.record_type, x.device_id, x.system_enumerator),
        (1000, 1 << 32, 7027, 7125, 3)
    );
    assert_eq!(x.time, SevenKTime { year: 2026, day: 100, seconds: 1.5, hour: 23, minute: 59 });
    assert_eq!(x.record_count, 5);
    assert_eq!(x.reserved[7], 0x1234);
    assert_eq!(r.encode_body(), b.0);
}

#[test]
fn records_1003_1012_1013_1015_1016_navigation() {
    let mut p = vec![0u8; 37];
    at(&mut p, 0, &0u32.to_le_bytes());
    at(&mut p, 4, &0.02f32.to_le_bytes());
    at(&mut p, 8, &0.7f64.to_le_bytes());
    at(&mut p, 16, &(-0.1f64).to_le_bytes());
    at(&mut p, 24, &12.5f64.to_le_bytes());
    p[32] = 0;
    p[33] = 31;
    p[34] = 1;
    p[35] = 15;
    p[36] = 12;
    let (_, r) = one(&drf(1003, &p));
    let Record::Position(x) = r.clone() else { panic!() };
    assert_eq!(
        (x.datum, x.latency_s, x.lat_or_northing, x.lon_or_easting, x.height_m),
        (0, 0.02, 0.7, -0.1, 12.5)
    );
    assert_eq!(
        (x.position_type, x.utm_zone, x.quality, x.method, x.satellites),
        (0, 31, 1, 15, 12)
    );
    assert_eq!(r.encode_body(), p);

    let mut b = B::default();
    b.f32(0.01).f32(-0.02).f32(0.3);
    let (_, r) = one(&drf(1012, &b.0));
    assert_eq!(
        r,
        Record::RollPitchHeave(RollPitchHeave { roll_rad: 0.01, pitch_rad: -0.02, heave_m: 0.3 })
    );

    let (_, r) = one(&drf(1013, &1.5f32.to_le_bytes()));
    assert_eq!(r, Record::Heading(Heading { heading_rad: 1.5 }));

    let mut n = vec![0u8; 41];
    n[0] = 2;
    at(&mut n, 1, &0.75f64.to_le_bytes());
    at(&mut n, 9, &0.25f64.to_le_bytes());
    at(&mut n, 17, &0.5f32.to_le_bytes());
    at(&mut n, 21, &(-30.0f32).to_le_bytes());
    at(&mut n, 25, &0.8f32.to_le_bytes());
    at(&mut n, 29, &1.5f32.to_le_bytes());
    at(&mut n, 33, &3.0f32.to_le_bytes());
    at(&mut n, 37, &3.1f32.to_le_bytes());
    let (_, r) = one(&drf(1015, &n));
    let Record::Navigation(x) = r.clone() else { panic!() };
    assert_eq!((x.vertical_reference, x.latitude_rad, x.longitude_rad), (2, 0.75, 0.25));
    assert_eq!((x.horizontal_accuracy_m, x.height_m, x.vertical_accuracy_m), (0.5, -30.0, 0.8));
    assert_eq!((x.speed_over_ground_mps, x.course_over_ground_rad, x.heading_rad), (1.5, 3.0, 3.1));
    assert_eq!(r.encode_body(), n);

    let mut b = B::default();
    b.u8(2).u16(0).f32(0.1).f32(0.2).f32(0.3).f32(0.4).u16(10).f32(1.1).f32(1.2).f32(1.3).f32(1.4);
    let (_, r) = one(&drf(1016, &b.0));
    let Record::Attitude(a) = r.clone() else { panic!() };
    assert_eq!(a.samples.len(), 2);
    assert_eq!(
        a.samples[1],
        AttitudeSample { dt_ms: 10, roll_rad: 1.1, pitch_rad: 1.2, heave_m: 1.3, heading_rad: 1.4 }
    );
    assert_eq!(r.encode_body(), b.0);
}

#[test]
fn short_bodies_are_errors_not_panics() {
    for t in [7000u32, 7001, 7004, 7006, 7027, 7200, 7300, 1003, 1012, 1013, 1015, 1016] {
        let e = Record::decode(t, &[1, 0, 0]).unwrap_err();
        assert!(e.to_string().contains(&t.to_string()), "{e}");
    }
    // A count the body cannot hold is refused before allocating.
    let mut b = B::default();
    b.u64(0).u32(u32::MAX);
    assert!(matches!(Record::decode(7004, &b.0), Err(S7kError::Short { .. })));
    // The frame is still valid and counted; the body error is reported with its offset.
    let s = decode_file_summary(&drf(7004, &b.0));
    assert_eq!(s.records.get("7004"), Some(&1));
    assert_eq!(s.errors_total, 1);
    assert_eq!(s.errors[0].offset, 0);
}

#[test]
fn blueview_size_semantics() {
    let body = 1.25f32.to_le_bytes();
    let blueview = drf_with(1013, &body, 1, Some(body.len() as u32));
    let reson = drf(1013, &body);
    // Only the size field differs.
    assert_eq!(blueview[..8], reson[..8]);
    assert_ne!(blueview[8..12], reson[8..12]);
    let stream = [blueview.clone(), blueview.clone()].concat();
    let mut dec = S7kDecoder::new(Flavour::Auto);
    let mut n = 0;
    dec.push(&stream, &mut |d| {
        if let Decoded::Record { frame, .. } = d {
            assert_eq!(frame.flavour, Flavour::BlueView);
            assert_eq!(frame.record().unwrap(), Record::Heading(Heading { heading_rad: 1.25 }));
            n += 1;
        }
    });
    dec.finish(&mut |_| {});
    assert_eq!(n, 2);
    assert_eq!(dec.flavour(), Some(Flavour::BlueView));
    // Forced Reson reading rejects them; forced BlueView reads them.
    assert_eq!(decode_summary(&stream, StreamMode::File, Flavour::Reson).total_records(), 0);
    assert_eq!(decode_summary(&stream, StreamMode::File, Flavour::BlueView).total_records(), 2);
    // The encoder writes the BlueView size.
    let h = RecordHeader::parse(&blueview).unwrap();
    assert_eq!(
        encode_record(&Record::Heading(Heading { heading_rad: 1.25 }), &h, None, Flavour::BlueView),
        blueview
    );
}

#[test]
fn network_frame_layout() {
    let rec = drf(1013, &2.0f32.to_le_bytes());
    let mut b = B::default();
    b.u16(5)
        .u16(36)
        .u32(1)
        .u16(1)
        .u16(77)
        .u32((36 + rec.len()) as u32)
        .u32(rec.len() as u32)
        .u32(0);
    b.u32(0xAAAA).u16(1).u16(2).u32(7125);
    assert_eq!(b.0.len(), 36);
    let nf = NetworkFrame::parse(&b.0).unwrap();
    assert_eq!((nf.total_packets, nf.total_records, nf.transmission_id), (1, 1, 77));
    assert_eq!(
        (nf.dest_device_id, nf.dest_enumerator, nf.src_enumerator, nf.src_device_id),
        (0xAAAA, 1, 2, 7125)
    );
    b.raw(&rec);
    let s = decode_network_summary(&b.0);
    assert_eq!(s.records.get("1013"), Some(&1));
    assert_eq!(s.skipped_bytes, 0);
    assert_eq!(s.errors_total, 0);
}
