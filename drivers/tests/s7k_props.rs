//! Property tests: round trips of every record type through the encoder and
//! the streaming decoder, garbage between records, truncation, chunking,
//! network reassembly, ping assembly.

use proptest::collection::vec;
use proptest::prelude::*;
use seafuse_drivers::s7k::*;

fn le32(v: u32) -> [u8; 4] {
    v.to_le_bytes()
}

/// Random but self-consistent record bodies, one strategy per type. For
/// fixed layouts the body is random bytes, so decode → encode must give the
/// same bytes back (floats included, NaNs and all).
fn body_strategy() -> impl Strategy<Value = (u32, Vec<u8>)> {
    let fixed = |t: u32, n: usize| vec(any::<u8>(), n).prop_map(move |b| (t, b));
    prop_oneof![
        fixed(7000, 156),
        fixed(1003, 37),
        fixed(1012, 12),
        fixed(1013, 4),
        fixed(1015, 41),
        (0usize..40, any::<bool>(), any::<u64>()).prop_flat_map(|(n, tx, id)| {
            vec(any::<u8>(), n * if tx && n > 0 { 20 } else { 16 }).prop_map(move |rd| {
                let mut b = id.to_le_bytes().to_vec();
                b.extend_from_slice(&le32(n as u32));
                b.extend_from_slice(&rd);
                (7004, b)
            })
        }),
        (0usize..40, any::<bool>(), vec(any::<u8>(), 24)).prop_flat_map(|(n, gates, rth)| {
            vec(any::<u8>(), n * if gates && n > 0 { 17 } else { 9 }).prop_map(move |rd| {
                let mut b = rth.clone();
                b[14..18].copy_from_slice(&le32(n as u32));
                b.extend_from_slice(&rd);
                (7006, b)
            })
        }),
        (0usize..64, 34usize..40, vec(any::<u8>(), 99)).prop_flat_map(|(n, s, rth)| {
            vec(any::<u8>(), n * s).prop_map(move |rd| {
                let mut b = rth.clone();
                b[14..18].copy_from_slice(&le32(n as u32));
                b[18..22].copy_from_slice(&le32(s as u32));
                b.extend_from_slice(&rd);
                (7027, b)
            })
        }),
        (0usize..6, vec(any::<u8>(), 14)).prop_flat_map(|(n, rth)| {
            vec(any::<u8>(), n * 48).prop_map(move |rd| {
                let mut b = rth.clone();
                b[6..10].copy_from_slice(&le32(n as u32));
                b.extend_from_slice(&rd);
                (7300, b)
            })
        }),
        (0usize..10).prop_flat_map(|n| vec(any::<u8>(), n * 18).prop_map(move |rd| {
            let mut b = vec![n as u8];
            b.extend_from_slice(&rd);
            (1016, b)
        })),
        (
            any::<u32>().prop_filter("unknown type", |t| {
                ![7000, 7001, 7004, 7006, 7027, 7200, 7300, 1003, 1012, 1013, 1015, 1016]
                    .contains(t)
            }),
            vec(any::<u8>(), 0..200)
        ),
    ]
}

/// Typed records whose layouts hold strings (7001, 7200), built as values.
fn string_record_strategy() -> impl Strategy<Value = Record> {
    let text =
        |n: usize| proptest::string::string_regex(&format!("[a-zA-Z0-9 _.<>/]{{0,{n}}}")).unwrap();
    let device = (any::<u32>(), text(60), any::<u32>(), any::<u64>(), vec(any::<u8>(), 0..50))
        .prop_map(|(identifier, description, alphadata_card, serial_number, info)| DeviceInfo {
            identifier,
            description,
            alphadata_card,
            serial_number,
            info,
        });
    prop_oneof![
        (any::<u64>(), vec(device, 0..4)).prop_map(
            |(sonar_serial, devices)| Record::Configuration(Configuration {
                sonar_serial,
                devices
            })
        ),
        (
            (any::<[u8; 16]>(), any::<u16>(), any::<u16>(), any::<[u8; 16]>(), any::<u32>()),
            (text(64), text(16), text(64), text(128)),
            vec((any::<u32>(), any::<u16>()), 0..5)
        )
            .prop_map(
                |(
                    (file_id, version, reserved, session_id, record_data_size),
                    (a, b, c, d),
                    devices,
                )| {
                    Record::FileHeader(FileHeader {
                        file_id,
                        version,
                        reserved,
                        session_id,
                        record_data_size,
                        recording_name: a,
                        recording_program_version: b,
                        user_defined_name: c,
                        notes: d,
                        devices,
                    })
                }
            ),
    ]
}

fn record_strategy() -> impl Strategy<Value = Record> {
    prop_oneof![
        4 => body_strategy().prop_map(|(t, b)| Record::decode(t, &b).unwrap()),
        1 => string_record_strategy(),
    ]
}

fn header_strategy() -> impl Strategy<Value = RecordHeader> {
    (any::<u32>(), 0i64..4_000_000_000_000_000_000, any::<u16>(), any::<u32>(), any::<bool>())
        .prop_map(|(device, ns, en, count, recorded)| {
            let mut h = RecordHeader::new(0, device, SevenKTime::from_unix_ns(ns));
            h.system_enumerator = en;
            h.record_count = count;
            if recorded {
                h.flags |= FLAG_RECORDED;
            }
            h
        })
}

type Decodes = (Vec<(u64, RecordHeader, Vec<u8>)>, Vec<(u64, String)>, S7kDecoder);

/// Decodes `stream` cut at `cuts`, returning (offset, header, body, record) of each record.
fn decode_chunked(stream: &[u8], cuts: &[usize], mode: StreamMode, flavour: Flavour) -> Decodes {
    let mut dec = S7kDecoder::with_mode(flavour, mode);
    let mut recs = Vec::new();
    let mut bad = Vec::new();
    let mut sink = |d: Decoded<'_>| match d {
        Decoded::Record { offset, frame } => {
            recs.push((offset, frame.header, frame.bytes.to_vec()))
        }
        Decoded::Bad { offset, error } => bad.push((offset, error.to_string())),
    };
    let mut cuts: Vec<usize> = cuts.iter().map(|c| c % (stream.len() + 1)).collect();
    cuts.sort_unstable();
    let mut prev = 0;
    for c in cuts.into_iter().chain([stream.len()]) {
        dec.push(&stream[prev..c], &mut sink);
        prev = c;
    }
    dec.finish(&mut sink);
    (recs, bad, dec)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Body bytes → typed record → body bytes is the identity.
    #[test]
    fn body_round_trip((t, body) in body_strategy()) {
        let r = Record::decode(t, &body).unwrap();
        prop_assert_eq!(r.record_type(), t);
        prop_assert_eq!(r.encode_body(), body);
    }

    /// Typed → encoded stream (any chunking) → typed, for every record type, both flavours.
    #[test]
    fn stream_round_trip(
        items in vec((record_strategy(), header_strategy()), 1..8),
        cuts in vec(any::<usize>(), 0..6),
        blueview in any::<bool>(),
    ) {
        let flavour = if blueview { Flavour::BlueView } else { Flavour::Reson };
        let encoded: Vec<Vec<u8>> = items.iter().map(|(r, h)| encode_record(r, h, None, flavour)).collect();
        let stream = encoded.concat();
        let (recs, bad, dec) = decode_chunked(&stream, &cuts, StreamMode::File, Flavour::Auto);
        prop_assert!(bad.is_empty(), "{:?}", bad);
        prop_assert_eq!(dec.summary().skipped_bytes, 0);
        prop_assert_eq!(recs.len(), items.len());
        let mut offset = 0u64;
        for ((r, h), (off, got_h, bytes)) in items.iter().zip(&recs) {
            prop_assert_eq!(*off, offset);
            offset += bytes.len() as u64;
            prop_assert_eq!(got_h.device_id, h.device_id);
            prop_assert_eq!(got_h.time.to_bytes(), h.time.to_bytes());
            let frame_body = &bytes[64..bytes.len() - 4];
            let back = Record::decode(got_h.record_type, frame_body).unwrap();
            prop_assert_eq!(back.encode_body(), r.encode_body());
            // Re-encoding the decoded record reproduces the frame exactly.
            prop_assert_eq!(&encode_record(&back, got_h, None, flavour), bytes);
        }
    }

    /// Garbage between valid records never loses a record, and exactly the
    /// garbage is counted as skipped.
    #[test]
    fn garbage_between_records(
        items in vec((record_strategy(), header_strategy(), vec(any::<u8>(), 0..300)), 1..8),
        lead in vec(any::<u8>(), 0..300),
        cuts in vec(any::<usize>(), 0..6),
    ) {
        let no_sync = |g: &[u8]| !g.windows(4).any(|w| w == [0xFF, 0xFF, 0, 0]);
        prop_assume!(no_sync(&lead) && items.iter().all(|(_, _, g)| no_sync(g)));
        let mut stream = lead.clone();
        let mut expected = Vec::new();
        let mut garbage = lead.len();
        for (r, h, g) in &items {
            let e = encode_record(r, h, None, Flavour::Reson);
            expected.push((stream.len() as u64, e.clone()));
            stream.extend_from_slice(&e);
            stream.extend_from_slice(g);
            garbage += g.len();
        }
        let (recs, _bad, dec) = decode_chunked(&stream, &cuts, StreamMode::File, Flavour::Auto);
        let got: Vec<(u64, Vec<u8>)> = recs.into_iter().map(|(o, _, b)| (o, b)).collect();
        prop_assert_eq!(got, expected);
        prop_assert_eq!(dec.summary().skipped_bytes, garbage as u64);
        prop_assert_eq!(dec.summary().bytes, stream.len() as u64);
    }

    /// Same through network frames, records split into small packets.
    #[test]
    fn network_round_trip_with_garbage(
        items in vec((record_strategy(), header_strategy(), vec(any::<u8>(), 0..100)), 1..6),
        max_packet in 40usize..400,
        cuts in vec(any::<usize>(), 0..6),
    ) {
        let no_nf = |g: &[u8]| !g.windows(4).any(|w| w == [5, 0, 36, 0]);
        prop_assume!(items.iter().all(|(_, _, g)| no_nf(g)));
        let mut enc = NetworkEncoder::new(max_packet, NetworkAddress::default());
        let mut stream = Vec::new();
        let mut expected = Vec::new();
        let mut garbage = 0;
        for (r, h, g) in &items {
            let e = encode_record(r, h, None, Flavour::Reson);
            enc.encode_into(&e, 1, &mut stream);
            expected.push(e);
            stream.extend_from_slice(g);
            garbage += g.len();
        }
        let (recs, bad, dec) = decode_chunked(&stream, &cuts, StreamMode::Network, Flavour::Auto);
        prop_assert!(bad.is_empty(), "{:?}", bad);
        let got: Vec<Vec<u8>> = recs.into_iter().map(|(_, _, b)| b).collect();
        prop_assert_eq!(got, expected);
        prop_assert_eq!(dec.summary().skipped_bytes, garbage as u64);
    }
}

fn sample_stream() -> Vec<Vec<u8>> {
    let t = SevenKTime::from_unix_ns(1_765_000_000_000_000_000);
    let h = RecordHeader::new(0, 7125, t);
    let det = RawDetection {
        ping_number: 9,
        sample_rate_hz: 34_000.0,
        detections: (0..16)
            .map(|i| Detection {
                beam: i,
                detection_point: 300.0 + f32::from(i),
                ..Default::default()
            })
            .collect(),
        ..Default::default()
    };
    vec![
        encode_record(
            &Record::SonarSettings(SonarSettings { ping_number: 9, ..Default::default() }),
            &h,
            None,
            Flavour::Reson,
        ),
        encode_record(&Record::RawDetection(det), &h, None, Flavour::Reson),
        encode_record(&Record::Heading(Heading { heading_rad: 1.0 }), &h, None, Flavour::Reson),
    ]
}

#[test]
fn truncation_at_every_byte_is_reported_never_panics() {
    let recs = sample_stream();
    let (a, b, c) = (&recs[0], &recs[1], &recs[2]);
    for k in 0..b.len() {
        // Live stream, no end in sight: the record after the cut one comes
        // out without waiting for the cut one's claimed size.
        let live = [a.as_slice(), &b[..k], c, &a[..10]].concat();
        let mut dec = S7kDecoder::new(Flavour::Reson);
        let mut seen = Vec::new();
        dec.push(&live, &mut |d| {
            if let Decoded::Record { offset, .. } = d {
                seen.push(offset)
            }
        });
        assert_eq!(seen, vec![0, (a.len() + k) as u64], "cut at {k}");
        assert_eq!(dec.summary().skipped_bytes, k as u64, "cut at {k}");
        // Cut record in the middle of the stream: its neighbours survive.
        // Fed in pieces, as a live stream cut by a reconnect would be.
        let stream = [a.as_slice(), &b[..k], c].concat();
        let cuts = [a.len() + k / 2, a.len() + k + 3, a.len() + k + 100];
        let (got, bad, dec) = decode_chunked(&stream, &cuts, StreamMode::File, Flavour::Reson);
        let got: Vec<&Vec<u8>> = got.iter().map(|(_, _, x)| x).collect();
        assert_eq!(got, vec![a, c], "cut at {k}");
        assert_eq!(dec.summary().skipped_bytes, k as u64, "cut at {k}");
        if k >= 8 {
            assert_eq!(bad.first().map(|x| x.0), Some(a.len() as u64), "cut at {k}: {bad:?}");
        }
        // Cut at the end of the stream: reported as truncated at its offset.
        let stream = [a.as_slice(), &b[..k]].concat();
        let (got, bad, dec) =
            decode_chunked(&stream, &[a.len() + k / 2], StreamMode::File, Flavour::Auto);
        assert_eq!(got.len(), 1);
        assert_eq!(dec.summary().skipped_bytes, k as u64);
        if k >= 8 {
            assert_eq!(bad[0].0, a.len() as u64, "cut at {k}");
            assert!(bad[0].1.contains("truncated"), "{}", bad[0].1);
        }
    }
}

#[test]
fn cut_network_packet_loses_only_itself() {
    let recs = sample_stream();
    let mut enc = NetworkEncoder::default();
    let p: Vec<Vec<u8>> = recs.iter().map(|r| enc.encode(r)).collect();
    for k in (0..p[1].len()).step_by(7) {
        let stream = [p[0].as_slice(), &p[1][..k], &p[2]].concat();
        let (got, _bad, _) =
            decode_chunked(&stream, &[p[0].len() + k + 5], StreamMode::Network, Flavour::Auto);
        let got: Vec<&Vec<u8>> = got.iter().map(|(_, _, x)| x).collect();
        assert_eq!(got, vec![&recs[0], &recs[2]], "cut at {k}");
    }
}

#[test]
fn record_without_checksum_needs_the_next_record_or_the_end() {
    let t = SevenKTime::from_unix_ns(0);
    let mut h = RecordHeader::new(0, 1, t);
    h.flags = 0;
    let r = encode_record(&Record::Heading(Heading { heading_rad: 2.0 }), &h, None, Flavour::Reson);
    let stream = [r.clone(), r.clone()].concat();
    let (got, bad, _) = decode_chunked(&stream, &[70, 140], StreamMode::File, Flavour::Auto);
    assert_eq!(got.len(), 2);
    assert!(bad.is_empty());
    // Followed by garbage, the size cannot be confirmed: reported, not trusted.
    let stream = [r.clone(), vec![1u8; 20]].concat();
    let (got, bad, dec) = decode_chunked(&stream, &[], StreamMode::File, Flavour::Reson);
    assert!(got.is_empty());
    assert_eq!(bad[0].0, 0);
    assert_eq!(dec.summary().skipped_bytes, stream.len() as u64);
}

#[test]
fn large_record_split_into_60000_byte_packets() {
    let t = SevenKTime::from_unix_ns(1_765_000_000_000_000_000);
    let big =
        Record::Raw { record_type: 7008, bytes: (0..200_000u32).map(|i| (i * 7) as u8).collect() };
    let rec = encode_record(&big, &RecordHeader::new(0, 7125, t), None, Flavour::Reson);
    let mut enc = NetworkEncoder::default();
    let stream = enc.encode(&rec);
    // Packets: 36-byte NF + ≤ 59964 bytes of payload.
    let mut pos = 0;
    let mut seqs = Vec::new();
    while pos < stream.len() {
        let nf = NetworkFrame::parse(&stream[pos..]).unwrap();
        assert!(nf.packet_size as usize <= 60_000);
        assert_eq!(nf.total_size as usize, rec.len());
        seqs.push(nf.sequence_number);
        pos += nf.packet_size as usize;
    }
    assert_eq!(seqs, vec![0, 1, 2, 3]);
    let (got, bad, _) =
        decode_chunked(&stream, &[1, 59_999, 60_001, 150_000], StreamMode::Network, Flavour::Auto);
    assert!(bad.is_empty());
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].2, rec);

    // Packets out of order (as UDP may deliver them) still reassemble.
    let mut packets = Vec::new();
    let mut pos = 0;
    while pos < stream.len() {
        let nf = NetworkFrame::parse(&stream[pos..]).unwrap();
        packets.push(stream[pos..pos + nf.packet_size as usize].to_vec());
        pos += nf.packet_size as usize;
    }
    packets.swap(0, 2);
    let (got, bad, _) = decode_chunked(&packets.concat(), &[], StreamMode::Network, Flavour::Auto);
    assert!(bad.is_empty(), "{bad:?}");
    assert_eq!(got[0].2, rec);

    // A lost packet: reported as an incomplete transmission, nothing invented.
    packets.remove(1);
    let (got, bad, dec) =
        decode_chunked(&packets.concat(), &[], StreamMode::Network, Flavour::Auto);
    assert!(got.is_empty());
    assert!(bad[0].1.contains("incomplete"), "{bad:?}");
    assert!(dec.summary().skipped_bytes > 0);
}

#[test]
fn pings_are_assembled_by_ping_number() {
    let t0 = 1_765_000_000_000_000_000i64;
    let mut stream = Vec::new();
    let geom = BeamGeometry {
        across_track_angle_rad: vec![-1.0, 0.0, 1.0],
        along_track_angle_rad: vec![0.0; 3],
        beamwidth_along_rad: vec![0.017; 3],
        beamwidth_across_rad: vec![0.017; 3],
        ..Default::default()
    };
    let h = |ns: i64, t: u32| RecordHeader::new(t, 7125, SevenKTime::from_unix_ns(ns));
    stream.extend(encode_record(
        &Record::BeamGeometry(geom.clone()),
        &h(t0, 0),
        None,
        Flavour::Reson,
    ));
    for p in 0..5u32 {
        let ns = t0 + i64::from(p) * 33_333_333;
        let settings =
            SonarSettings { ping_number: p, sound_velocity_mps: 1500.0, ..Default::default() };
        stream.extend(encode_record(
            &Record::SonarSettings(settings),
            &h(ns, 0),
            None,
            Flavour::Reson,
        ));
        stream.extend(encode_record(
            &Record::Heading(Heading { heading_rad: 0.5 }),
            &h(ns, 0),
            None,
            Flavour::Reson,
        ));
        // Ping 3 lost its detections.
        if p != 3 {
            let det = RawDetection {
                ping_number: p,
                detections: vec![Detection::default(); 3],
                ..Default::default()
            };
            stream.extend(encode_record(
                &Record::RawDetection(det),
                &h(ns + 1_000, 0),
                None,
                Flavour::Reson,
            ));
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("line.s7k");
    std::fs::write(&path, &stream).unwrap();
    let mut src = FilePingSource::open(&path).unwrap();
    let mut pings = Vec::new();
    while let Some(p) = src.next_ping().unwrap() {
        pings.push(p);
    }
    assert_eq!(pings.iter().map(|p| p.ping_number).collect::<Vec<_>>(), vec![0, 1, 2, 4]);
    for p in &pings {
        assert_eq!(p.beam_geometry.as_deref(), Some(&geom));
        assert_eq!(p.sound_velocity_mps(), Some(1500.0));
        assert_eq!(p.raw_detections.as_ref().unwrap().detections.len(), 3);
        // The detection's time tag is the ping's time.
        let want = t0 + i64::from(p.ping_number) * 33_333_333 + 1_000;
        assert!((p.time_unix_ns().unwrap() - want).abs() < 4_000);
    }
    assert_eq!(src.summary().skipped_bytes, 0);

    // Ping without settings: emitted when the next ping arrives, settings None.
    let mut asm = PingAssembler::new(1);
    let mut out = Vec::new();
    let det = |p| Record::RawDetection(RawDetection { ping_number: p, ..Default::default() });
    asm.push(&h(t0, 7027), det(1), &mut out);
    assert!(out.is_empty());
    asm.push(&h(t0, 7027), det(2), &mut out);
    assert_eq!(out.len(), 1);
    assert!(out[0].settings.is_none());
    asm.flush(&mut out);
    assert_eq!(out.len(), 2);
    // Settings without detections: not a ping, counted.
    asm.push(
        &h(t0, 7000),
        Record::SonarSettings(SonarSettings { ping_number: 8, ..Default::default() }),
        &mut out,
    );
    asm.flush(&mut out);
    assert_eq!((out.len(), asm.incomplete()), (2, 1));
}

#[test]
fn decode_summary_counts_by_record_id() {
    let recs = sample_stream();
    let stream = [b"junk".as_slice(), &recs.concat(), b"tail"].concat();
    let s = decode_file_summary(&stream);
    assert_eq!(s.format, "s7k");
    assert_eq!(s.bytes, stream.len() as u64);
    assert_eq!(s.skipped_bytes, 8);
    assert_eq!(s.records.get("7000"), Some(&1));
    assert_eq!(s.records.get("7027"), Some(&1));
    assert_eq!(s.records.get("1013"), Some(&1));
    assert_eq!(s.errors_total, 0);
    let (all, s2) = decode_all(&stream, StreamMode::File, Flavour::Auto);
    assert_eq!(s2.skipped_bytes, 8);
    assert_eq!(
        all.iter().map(|r| (r.offset, r.header.record_type)).collect::<Vec<_>>(),
        vec![
            (4, 7000),
            (4 + recs[0].len() as u64, 7027),
            (4 + (recs[0].len() + recs[1].len()) as u64, 1013)
        ]
    );
    assert!(matches!(all[2].record, Ok(Record::Heading(Heading { heading_rad: 1.0 }))));
    let json = serde_json::to_value(&s).unwrap();
    assert_eq!(json["records"]["7027"], 1);
}
