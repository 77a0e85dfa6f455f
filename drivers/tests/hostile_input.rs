//! Crafted input built to cost far more than its length, to grow memory
//! with every new key, or hid the valid records after it. Each case checks the
//! work done (by counting it, not timing it), the caps, and that what
//! follows the hostile bytes still decodes.

use seafuse_drivers::RxTime;
use seafuse_drivers::nmea::{checksum as nmea_checksum, decode_nmea_summary};
use seafuse_drivers::pd0::{Ensemble, FixedLeader, Pd0Decoder, VariableLeader, encode_ensemble};
use seafuse_drivers::s7k::*;
use seafuse_drivers::summary::{
    MAX_KEPT_ISSUES, MAX_RECORD_KINDS, OTHER_KIND, Summarise, summarise_reader,
};

const HOSTILE_LEN: usize = 16 << 20;
const CLAIMED: u32 = 1 << 20;

fn time() -> SevenKTime {
    SevenKTime::from_unix_ns(1_765_000_000_000_000_000)
}

/// Back-to-back DRF headers, each claiming a `CLAIMED`-byte record with a
/// checksum: every one is complete, and wrong, once the bytes after it arrive.
fn hostile_7k() -> Vec<u8> {
    let mut h = RecordHeader::new(7000, 7125, time());
    h.size = CLAIMED;
    let header = h.to_bytes();
    header.iter().copied().cycle().take(HOSTILE_LEN).collect()
}

fn heading_record() -> Vec<u8> {
    let r = Record::Heading(Heading { heading_rad: 1.0 });
    encode_record(&r, &RecordHeader::new(0, 7125, time()), None, Flavour::Reson)
}

/// Headers whose claimed record fits in a stream of `len` bytes.
fn complete_candidates(len: usize, period: usize, claimed: usize) -> u64 {
    let last_start = (len - claimed).min(HOSTILE_LEN - 1);
    (last_start / period + 1) as u64
}

fn decode_chunked(dec: &mut S7kDecoder, stream: &[u8]) -> Vec<(u64, u32)> {
    let mut found = Vec::new();
    let mut sink = |d: Decoded<'_>| {
        if let Decoded::Record { offset, frame } = d {
            found.push((offset, frame.header.record_type));
        }
    };
    for chunk in stream.chunks(1 << 20) {
        dec.push(chunk, &mut sink);
    }
    dec.finish(&mut sink);
    found
}

#[test]
fn hostile_7k_headers_cost_linear_work_and_hide_nothing() {
    let mut stream = hostile_7k();
    stream.extend_from_slice(&heading_record());
    for flavour in [Flavour::Reson, Flavour::Auto] {
        let mut dec = S7kDecoder::new(flavour);
        let found = decode_chunked(&mut dec, &stream);
        assert_eq!(found, vec![(HOSTILE_LEN as u64, 1013)], "{flavour:?}");
        let s = dec.summary();
        let expected = complete_candidates(stream.len(), 64, CLAIMED as usize);
        assert_eq!(s.bad_checksum, expected, "{flavour:?}");
        assert_eq!(s.skipped_bytes, HOSTILE_LEN as u64);
        assert_eq!(s.errors.len(), MAX_KEPT_ISSUES);
        assert_eq!(s.errors_total, (HOSTILE_LEN / 64) as u64);
        // Summing each candidate directly would read ~2^20 bytes per
        // candidate; the running sums read each byte once plus two short
        // runs per length reading tried.
        assert!(dec.checksum_work() < 8 * stream.len() as u64, "{}", dec.checksum_work());
    }
}

#[test]
fn hostile_7k_headers_through_the_recording_summariser() {
    let mut stream = hostile_7k();
    stream.extend_from_slice(&heading_record());
    let s = summarise_reader(S7kSummariser::recording(), stream.as_slice(), 1 << 20).unwrap();
    assert_eq!(s.records.get("1013"), Some(&1));
    assert_eq!(s.bad_checksum, complete_candidates(stream.len(), 64, CLAIMED as usize));
    assert_eq!(s, decode_recording_summary(&stream));
}

/// A PD0 header claiming a 60000-byte ensemble (fixed leader first, as
/// the decoder demands), repeated every 16 bytes.
fn hostile_pd0() -> Vec<u8> {
    let nbytes: u16 = 60_000;
    let [lo, hi] = nbytes.to_le_bytes();
    let period = [0x7f, 0x7f, lo, hi, 0, 1, 8, 0, 0, 0, 0x11, 0x11, 0x11, 0x11, 0x11, 0x11];
    period.iter().copied().cycle().take(HOSTILE_LEN).collect()
}

fn valid_ensemble() -> Vec<u8> {
    let e = Ensemble {
        fixed_leader: Some(FixedLeader { beams: 4, cells: 0, ..FixedLeader::default() }),
        variable_leader: Some(VariableLeader::default()),
        ..Ensemble::default()
    };
    encode_ensemble(&e).unwrap()
}

#[test]
fn hostile_pd0_headers_cost_linear_work_and_hide_nothing() {
    let mut stream = hostile_pd0();
    let valid = valid_ensemble();
    stream.extend_from_slice(&valid);
    let mut dec = Pd0Decoder::new();
    let mut out = Vec::new();
    let mut offsets = Vec::new();
    for chunk in stream.chunks(1 << 20) {
        dec.feed(chunk, RxTime::default(), &mut out);
        offsets.extend(out.drain(..).map(|e| e.offset));
    }
    dec.finish(&mut out);
    offsets.extend(out.drain(..).map(|e| e.offset));
    assert_eq!(offsets, vec![HOSTILE_LEN as u64]);
    let s = dec.summary();
    assert_eq!(s.bad_checksum, complete_candidates(stream.len(), 16, 60_002));
    assert_eq!(s.skipped_bytes, HOSTILE_LEN as u64);
    assert_eq!(s.errors.len(), MAX_KEPT_ISSUES);
    assert!(dec.checksum_work() < 8 * stream.len() as u64, "{}", dec.checksum_work());
}

fn nf(id: u16, total_packets: u32, total_size: u32, seq: u32, payload_len: usize) -> NetworkFrame {
    NetworkFrame {
        version: 5,
        offset: NF_LEN as u16,
        total_packets,
        total_records: 1,
        transmission_id: id,
        packet_size: (NF_LEN + payload_len) as u32,
        total_size,
        sequence_number: seq,
        ..NetworkFrame::default()
    }
}

fn packet(frame: &NetworkFrame, payload: &[u8]) -> Vec<u8> {
    let mut out = frame.to_bytes().to_vec();
    out.extend_from_slice(payload);
    out
}

/// Record types decoded, reasons packets were rejected, problems counted.
fn decode_network(stream: &[u8]) -> (Vec<u32>, Vec<String>, u64) {
    let mut dec = S7kDecoder::with_mode(Flavour::Auto, StreamMode::Network);
    let mut records = Vec::new();
    let mut rejected = Vec::new();
    let mut sink = |d: Decoded<'_>| match d {
        Decoded::Record { frame, .. } => records.push(frame.header.record_type),
        Decoded::Bad { error: FrameError::PacketRejected { reason, .. }, .. } => {
            rejected.push(reason.to_string())
        }
        Decoded::Bad { .. } => {}
    };
    for chunk in stream.chunks(1500) {
        dec.push(chunk, &mut sink);
    }
    dec.finish(&mut sink);
    (records, rejected, dec.summary().errors_total)
}

#[test]
fn empty_and_too_many_packets_are_rejected_and_what_follows_reassembles() {
    let record = heading_record();
    let mut stream = Vec::new();
    // An empty packet of a two-packet transmission.
    stream.extend(packet(&nf(7, 2, 100, 0, 0), &[]));
    // A packet of a transmission claiming more packets than any record needs.
    let many = MAX_PACKETS_PER_TRANSMISSION + 1;
    stream.extend(packet(&nf(8, many, 32 << 20, 0, 40), &record[..40]));
    // A valid record split into 40-byte payloads.
    let mut enc = NetworkEncoder::new(NF_LEN + 40, NetworkAddress::default());
    enc.encode_into(&record, 1, &mut stream);
    let (records, rejected, errors_total) = decode_network(&stream);
    assert_eq!(records, vec![1013]);
    assert_eq!(
        rejected,
        vec!["empty payload".to_string(), "more packets than the largest record needs".into()]
    );
    assert_eq!(errors_total, 2);
}

#[test]
fn reassembler_counts_packet_overhead_and_stays_within_its_bound() {
    let mut r = Reassembler::new();
    let mut dropped = Vec::new();
    let bound = 64 << 10;
    // Transmissions of many one-byte packets that never complete.
    for id in 0..20u16 {
        for seq in 0..2000 {
            let f = nf(id, MAX_PACKETS_PER_TRANSMISSION, 1 << 20, seq, 1);
            assert_eq!(r.add(&f, &[5], 0, bound, &mut dropped), Reassembled::Waiting);
            assert!(r.held_bytes() <= bound);
        }
    }
    assert!(r.pending() <= MAX_PENDING_TRANSMISSIONS);
    assert!(!dropped.is_empty());
    // Empty payloads store nothing.
    let before = (r.pending(), r.held_bytes());
    let f = nf(999, 2, 10, 0, 0);
    assert_eq!(r.add(&f, &[], 0, bound, &mut dropped), Reassembled::Rejected("empty payload"));
    assert_eq!((r.pending(), r.held_bytes()), before);
    // A valid transmission still completes.
    let mut dropped = Vec::new();
    let a = nf(1000, 2, 4, 0, 2);
    let b = nf(1000, 2, 4, 1, 2);
    assert_eq!(r.add(&a, &[1, 2], 10, bound, &mut dropped), Reassembled::Waiting);
    assert_eq!(
        r.add(&b, &[3, 4], 20, bound, &mut dropped),
        Reassembled::Complete { payload: vec![1, 2, 3, 4], offset: 10 }
    );
}

#[test]
fn ever_new_record_types_are_counted_under_other() {
    let mut stream = Vec::new();
    let n = 500u32;
    for i in 0..n {
        let h = RecordHeader::new(100_000 + i, 7125, time());
        stream.extend(encode_frame(&h, &[0u8; 8], None, Flavour::Reson));
    }
    let s = decode_recording_summary(&stream);
    assert_eq!(s.records.len(), MAX_RECORD_KINDS + 1);
    assert_eq!(s.records.get(OTHER_KIND), Some(&u64::from(n - MAX_RECORD_KINDS as u32)));
    assert_eq!(s.total_records(), u64::from(n));
}

#[test]
fn ever_new_nmea_sentences_are_counted_under_other() {
    let mut log = String::new();
    for i in 0..300u16 {
        let name: String =
            [i / 26 % 26, i % 26].iter().map(|&c| char::from(b'A' + c as u8)).collect();
        let body = format!("GPQ{name},1");
        log.push_str(&format!("${body}*{:02X}\r\n", nmea_checksum(body.as_bytes())));
    }
    let s = decode_nmea_summary(log.as_bytes());
    assert!(s.records.len() <= MAX_RECORD_KINDS + 1, "{}", s.records.len());
    assert_eq!(s.total_records(), 300);
}

#[test]
fn ever_new_device_ids_do_not_grow_the_geometry_table() {
    let mut asm = PingAssembler::new(4);
    let mut out = Vec::new();
    let geometry = BeamGeometry {
        sonar_id: 2250,
        along_track_angle_rad: vec![0.0; 4],
        across_track_angle_rad: vec![0.1; 4],
        beamwidth_along_rad: vec![0.01; 4],
        beamwidth_across_rad: vec![0.01; 4],
        tx_delay_samples: None,
    };
    for device in 0..10_000u32 {
        let h = RecordHeader::new(7004, device, time());
        asm.push(&h, Record::BeamGeometry(geometry.clone()), &mut out);
        assert!(asm.geometry_devices() <= MAX_GEOMETRY_DEVICES);
    }
    assert_eq!(asm.geometry_devices(), MAX_GEOMETRY_DEVICES);
    // The most recent head still has its geometry on its pings.
    let device = 9_999;
    let settings = SonarSettings { ping_number: 1, ..Default::default() };
    let raw = RawDetection { ping_number: 1, ..Default::default() };
    asm.push(&RecordHeader::new(7000, device, time()), Record::SonarSettings(settings), &mut out);
    asm.push(&RecordHeader::new(7027, device, time()), Record::RawDetection(raw), &mut out);
    asm.flush(&mut out);
    assert_eq!(out.len(), 1);
    assert!(out[0].beam_geometry.is_some());
}

#[test]
fn body_errors_kept_are_capped_and_all_counted() {
    let mut stream = Vec::new();
    for _ in 0..1000 {
        // A 7000 needs far more than 4 bytes of body.
        let h = RecordHeader::new(7000, 7125, time());
        stream.extend(encode_frame(&h, &[0u8; 4], None, Flavour::Reson));
    }
    let s = decode_recording_summary(&stream);
    assert_eq!(s.records.get("7000"), Some(&1000));
    assert_eq!(s.errors.len(), MAX_KEPT_ISSUES);
    assert_eq!(s.errors_total, 1000);
}

#[test]
fn summarisers_agree_with_the_whole_buffer_functions_at_any_chunking() {
    let mut file = Vec::new();
    for i in 0..50u32 {
        file.extend(heading_record());
        file.extend(std::iter::repeat_n(0xAB, (i * 7) as usize));
    }
    let mut net = Vec::new();
    let mut enc = NetworkEncoder::new(NF_LEN + 30, NetworkAddress::default());
    for _ in 0..20 {
        enc.encode_into(&heading_record(), 1, &mut net);
        net.extend_from_slice(&[1, 2, 3]);
    }
    for (stream, network) in [(&file, false), (&net, true)] {
        let whole = decode_recording_summary(stream);
        assert!(whole.total_records() > 0);
        assert_eq!(whole.bytes, stream.len() as u64);
        for chunk in [1, 7, 100, 4096, 1 << 20] {
            let s = summarise_reader(S7kSummariser::recording(), stream.as_slice(), chunk).unwrap();
            assert_eq!(s, whole, "chunk {chunk}, network {network}");
        }
        if network {
            assert_eq!(whole, decode_network_summary(stream));
        } else {
            assert_eq!(whole, decode_file_summary(stream));
        }
    }
    let mut s = S7kSummariser::new(StreamMode::File, Flavour::Reson);
    s.push(&file);
    assert_eq!(s.finish(), decode_summary(&file, StreamMode::File, Flavour::Reson));
}

/// A record larger than the point where the held buffer moves to huge
/// pages, behind headers that each claim more than it: delivered whole
/// and byte for byte, at any chunking, with the record after it.
#[test]
fn a_record_held_across_many_pushes_arrives_byte_for_byte() {
    let body: Vec<u8> =
        (0..9u32 << 20).map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8).collect();
    let big = encode_frame(&RecordHeader::new(7999, 7125, time()), &body, None, Flavour::Reson);
    let mut claim = RecordHeader::new(7000, 7125, time());
    claim.size = 12 << 20;
    let mut stream: Vec<u8> = claim.to_bytes().iter().copied().cycle().take(64 * 1000).collect();
    stream.extend_from_slice(&big);
    stream.extend_from_slice(&heading_record());
    for chunk in [65_536, 777_777, 3 << 20] {
        let mut dec = S7kDecoder::new(Flavour::Auto);
        let mut found = Vec::new();
        let mut sink = |d: Decoded<'_>| {
            if let Decoded::Record { offset, frame } = d {
                found.push((offset, frame.header.record_type, frame.bytes == big.as_slice()));
            }
        };
        for c in stream.chunks(chunk) {
            dec.push(c, &mut sink);
        }
        dec.finish(&mut sink);
        let after = 64_000 + big.len() as u64;
        assert_eq!(found, vec![(64_000, 7999, true), (after, 1013, false)], "chunk {chunk}");
        assert_eq!(dec.summary().skipped_bytes, 64_000, "chunk {chunk}");
    }
}
