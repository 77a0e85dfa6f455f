//! The 7k decoder reads what follows held bytes in place: it copies in
//! only what a held record lacks, scans that as part of the read, and
//! decodes the rest of the read from the caller's slice. That must be
//! invisible: for any stream and any cutting into reads, every record, bad
//! record, offset, error and count equals the decoder that copies every
//! read in after what it holds.

use proptest::prelude::*;
use seafuse_drivers::s7k::*;

/// One piece of a test stream.
#[derive(Debug, Clone)]
enum Piece {
    /// A valid record with a body of this many bytes (seeded contents).
    Record { body: usize, seed: u8, checksum: bool },
    /// A header claiming `size` bytes whose checksum cannot match.
    Claim { size: u32, checksum: bool },
    /// The first `keep` bytes of a valid record.
    Cut { body: usize, keep: usize },
    /// A valid record whose body holds a valid record `at` bytes in.
    Nested { at: usize, inner: usize, after: usize },
    /// Bytes that are no record.
    Garbage(Vec<u8>),
    /// Sync patterns with one byte between each.
    Syncs(u8),
}

fn record(body: usize, seed: u8, checksum: bool, flavour: Flavour) -> Vec<u8> {
    let mut h = RecordHeader::new(7000 + u32::from(seed % 3), 7125, SevenKTime::from_unix_ns(0));
    if !checksum {
        h.flags = 0;
    }
    let b: Vec<u8> = (0..body).map(|i| (i as u8).wrapping_mul(31).wrapping_add(seed)).collect();
    encode_frame(&h, &b, None, flavour)
}

fn piece() -> impl Strategy<Value = Piece> {
    prop_oneof![
        4 => (0usize..3000, any::<u8>(), prop::bool::weighted(0.8))
            .prop_map(|(body, seed, checksum)| Piece::Record { body, seed, checksum }),
        1 => (0usize..20_000, any::<u8>(), any::<bool>())
            .prop_map(|(body, seed, checksum)| Piece::Record { body, seed, checksum }),
        1 => (68u32..60_000, prop::bool::weighted(0.7))
            .prop_map(|(size, checksum)| Piece::Claim { size, checksum }),
        1 => (0usize..2000, 0usize..2068).prop_map(|(body, keep)| Piece::Cut { body, keep }),
        1 => (0usize..100, 0usize..500, 0usize..6000)
            .prop_map(|(at, inner, after)| Piece::Nested { at, inner, after }),
        1 => prop::collection::vec(any::<u8>(), 0..300).prop_map(Piece::Garbage),
        1 => (1u8..50).prop_map(Piece::Syncs),
    ]
}

fn stream(pieces: &[Piece], flavour: Flavour) -> Vec<u8> {
    let mut s = Vec::new();
    for p in pieces {
        match p {
            Piece::Record { body, seed, checksum } => {
                s.extend(record(*body, *seed, *checksum, flavour))
            }
            Piece::Claim { size, checksum } => {
                let mut h = RecordHeader::new(7000, 7125, SevenKTime::from_unix_ns(0));
                h.size = *size;
                if !checksum {
                    h.flags = 0;
                }
                s.extend(h.to_bytes());
            }
            Piece::Cut { body, keep } => {
                let r = record(*body, 1, true, flavour);
                s.extend(&r[..(*keep).min(r.len())]);
            }
            Piece::Nested { at, inner, after } => {
                let mut body = vec![0u8; *at];
                body.extend(record(*inner, 2, true, flavour));
                body.extend(vec![1u8; *after]);
                let h = RecordHeader::new(7001, 7125, SevenKTime::from_unix_ns(0));
                s.extend(encode_frame(&h, &body, None, flavour));
            }
            Piece::Garbage(g) => s.extend(g),
            Piece::Syncs(n) => {
                for i in 0..*n {
                    s.extend([5u8, 0, 60, 0, 0xFF, 0xFF, 0, 0, i]);
                }
            }
        }
    }
    s
}

/// Everything a decoder tells of `data` read in pieces cut at `cuts`.
fn decode(dec: S7kDecoder, data: &[u8], cuts: &[usize]) -> (Vec<String>, String) {
    let mut dec = dec;
    let mut lines = Vec::new();
    let mut sink = |d: Decoded<'_>| {
        lines.push(match d {
            Decoded::Record { offset, frame } => {
                format!("R {offset} {} {:?} {:?}", frame.bytes.len(), frame.flavour, frame.body)
            }
            Decoded::Bad { offset, error } => format!("B {offset} {error}"),
        })
    };
    let mut cuts: Vec<usize> = cuts.iter().map(|c| c % (data.len() + 1)).collect();
    cuts.sort_unstable();
    let mut prev = 0;
    for c in cuts.into_iter().chain([data.len()]) {
        dec.push(&data[prev..c], &mut sink);
        prev = c;
    }
    dec.finish(&mut sink);
    let s = dec.summary();
    let tally = format!(
        "skipped {} errors {} bad {} records {:?} kept {:?} flavour {:?}",
        s.skipped_bytes,
        s.errors_total,
        s.bad_checksum,
        s.records,
        s.errors,
        dec.flavour()
    );
    (lines, tally)
}

fn same_as_copying(data: &[u8], cuts: &[usize], mode: StreamMode, flavour: Flavour) {
    let new = || S7kDecoder::with_mode(flavour, mode).with_max_record_len(1 << 20);
    let in_place = decode(new(), data, cuts);
    let copying = decode(new().copying_every_read(), data, cuts);
    assert_eq!(in_place, copying);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn reading_in_place_is_invisible(
        pieces in prop::collection::vec(piece(), 1..24),
        reads in prop::collection::vec(1usize..20_000, 1..40),
        blueview in any::<bool>(),
        auto in any::<bool>(),
        network in any::<bool>(),
        packet in 200usize..9000,
    ) {
        let written = if blueview { Flavour::BlueView } else { Flavour::Reson };
        let read = if auto { Flavour::Auto } else { written };
        let data = stream(&pieces, written);
        let (mode, data) = if network {
            (StreamMode::Network, NetworkEncoder::new(packet, NetworkAddress::default()).encode(&data))
        } else {
            (StreamMode::File, data)
        };
        let mut cuts = Vec::new();
        let mut at = 0;
        for r in reads.iter().cycle().take(200) {
            at += r;
            if at >= data.len() {
                break;
            }
            cuts.push(at);
        }
        same_as_copying(&data, &cuts, mode, read);
    }
}

/// A read that completes a held record may hold, 4 KiB or more on, the
/// rest of a long record with a valid record nested in its first bytes:
/// the long record is still decoded whole, not cut short at the nested one.
#[test]
fn a_record_nested_in_a_long_one_does_not_cut_it_short() {
    let first = record(132, 0, true, Flavour::Reson);
    let mut body = vec![0u8; 100];
    body.extend(record(32, 1, true, Flavour::Reson));
    body.extend(vec![1u8; 8000]);
    let h = RecordHeader::new(7001, 7125, SevenKTime::from_unix_ns(0));
    let mut data = first.clone();
    data.extend(encode_frame(&h, &body, None, Flavour::Reson));
    let cut = first.len() - 10;
    same_as_copying(&data, &[cut], StreamMode::File, Flavour::Reson);
    let (lines, _) = decode(S7kDecoder::new(Flavour::Reson), &data, &[cut]);
    assert_eq!(lines.len(), 2, "{lines:?}");
    assert!(lines[1].starts_with(&format!("R {} 8268 ", first.len())), "{}", lines[1]);
}

/// A header claiming more than the part of a read scanned first is judged
/// on its own bytes (a bad checksum), not taken for a record cut short.
#[test]
fn a_long_claim_after_held_bytes_is_judged_on_its_bytes() {
    let first = record(132, 0, true, Flavour::Reson);
    let mut h = RecordHeader::new(7000, 7125, SevenKTime::from_unix_ns(0));
    h.size = 20_000;
    let mut data = first.clone();
    data.extend(h.to_bytes());
    for i in 0..300u32 {
        data.extend(record(32, i as u8, true, Flavour::Reson));
    }
    let cut = first.len() - 10;
    same_as_copying(&data, &[cut], StreamMode::File, Flavour::Reson);
    let mut dec = S7kDecoder::new(Flavour::Reson);
    let mut n = 0;
    let mut first_bad = None;
    for part in [&data[..cut], &data[cut..]] {
        dec.push(part, &mut |d| match d {
            Decoded::Record { .. } => n += 1,
            Decoded::Bad { error, .. } => {
                first_bad.get_or_insert(error);
            }
        });
    }
    dec.finish(&mut |_| {});
    assert_eq!(n, 301);
    assert!(matches!(first_bad, Some(FrameError::BadChecksum { .. })), "{first_bad:?}");
    assert_eq!(dec.summary().bad_checksum, 1);
}
