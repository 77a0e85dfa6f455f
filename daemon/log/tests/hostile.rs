//! Files built by hand to lie: every length, count and size a record
//! claims beyond what the file holds ends in a clear error naming the file
//! and byte offset, promptly, after everything before it.

use proptest::prelude::*;
use seafuse_log::{
    Damage, LogReadError, LogReader, LogWriter, MAX_CHUNK_BYTES, read_totals, recover, recover_to,
};
use std::io::Cursor;
use std::path::Path;
use std::sync::mpsc;
use std::time::Duration;

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn rec(opcode: u8, body: &[u8]) -> Vec<u8> {
    let mut r = vec![opcode];
    r.extend_from_slice(&(body.len() as u64).to_le_bytes());
    r.extend_from_slice(body);
    r
}

fn string(s: &str) -> Vec<u8> {
    let mut b = (s.len() as u32).to_le_bytes().to_vec();
    b.extend_from_slice(s.as_bytes());
    b
}

fn header() -> Vec<u8> {
    rec(0x01, &[string(""), string("")].concat())
}

/// Channel 1, no schema, topic `/x`, JSON, no metadata.
fn channel() -> Vec<u8> {
    let ids = [1u16.to_le_bytes(), 0u16.to_le_bytes()].concat();
    rec(0x04, &[ids, string("/x"), string("json"), 0u32.to_le_bytes().to_vec()].concat())
}

fn message(seq: u32) -> Vec<u8> {
    let mut b = 1u16.to_le_bytes().to_vec();
    b.extend_from_slice(&seq.to_le_bytes());
    b.extend_from_slice(&(1_000 + u64::from(seq)).to_le_bytes());
    b.extend_from_slice(&(1_000 + u64::from(seq)).to_le_bytes());
    b.extend_from_slice(br#"{"n":1}"#);
    rec(0x05, &b)
}

/// A chunk record around `content`, zstd-compressed, claiming `claimed`
/// bytes uncompressed and `crc` (0: none).
fn zstd_chunk(content: &[u8], claimed: u64, crc: u32) -> Vec<u8> {
    let data = zstd::bulk::compress(content, 3).unwrap();
    let mut b = Vec::new();
    for v in [0u64, 0, claimed] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.extend_from_slice(&crc.to_le_bytes());
    b.extend_from_slice(&string("zstd"));
    b.extend_from_slice(&(data.len() as u64).to_le_bytes());
    b.extend_from_slice(&data);
    rec(0x06, &b)
}

fn footer_and_magic() -> Vec<u8> {
    let mut f = rec(0x0f, &0u32.to_le_bytes());
    f.extend(rec(0x02, &[0u8; 20]));
    f.extend_from_slice(MAGIC);
    f
}

/// One zstd chunk claiming 1 GiB, and the rest of the file in order, so
/// that nothing but the claim can stop a reader.
fn bomb() -> Vec<u8> {
    let content = [channel(), message(0)].concat();
    let crc = crc32fast::hash(&content);
    [MAGIC.to_vec(), header(), zstd_chunk(&content, 1 << 30, crc), footer_and_magic()].concat()
}

/// Reads all of `bytes` on a thread: the messages and the error, or a
/// failure if it does not end within a generous time (no hang in CI).
fn read_all(bytes: Vec<u8>, len: u64) -> (usize, Option<LogReadError>) {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut n = 0;
        let mut err = None;
        for m in LogReader::from_reader(Cursor::new(bytes), "crafted.mcap", len) {
            match m {
                Ok(_) => n += 1,
                Err(e) => err = Some(e),
            }
        }
        let _ = tx.send((n, err));
    });
    rx.recv_timeout(Duration::from_secs(30)).expect("the reader hangs")
}

fn damage(bytes: Vec<u8>) -> (u64, Damage, String) {
    let len = bytes.len() as u64;
    match read_all(bytes, len) {
        (_, Some(e @ LogReadError::Truncated { .. })) => {
            let text = e.to_string();
            let LogReadError::Truncated { offset, reason, .. } = e else { unreachable!() };
            (offset, reason, text)
        }
        other => panic!("expected damage, got {other:?}"),
    }
}

#[test]
fn a_chunk_claiming_a_gibibyte_is_refused_before_decompressing() {
    let bytes = bomb();
    assert!(bytes.len() < 200, "{}", bytes.len());
    let (offset, reason, text) = damage(bytes);
    // Magic (8) and the header record (17) come before the chunk.
    assert_eq!(offset, 25, "{text}");
    assert!(matches!(reason, Damage::ChunkTooLarge { claimed: 1_073_741_824, .. }), "{reason:?}");
    assert!(text.starts_with("crafted.mcap: "), "{text}");
    assert!(text.contains("at byte 25") && text.contains("claims 1073741824 bytes"), "{text}");
    // Within what its (incompressible) data can expand to, but over the
    // absolute maximum.
    let mut x = 1u64;
    let content: Vec<u8> = (0..1 << 15)
        .map(|_| {
            x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (x >> 56) as u8
        })
        .collect();
    let big = [MAGIC.to_vec(), header(), zstd_chunk(&content, MAX_CHUNK_BYTES + 1, 0)].concat();
    let (_, reason, _) = damage(big);
    assert!(matches!(reason, Damage::ChunkTooLarge { max: MAX_CHUNK_BYTES, .. }), "{reason:?}");
}

#[test]
fn a_chunk_shorter_or_longer_than_it_claims_ends_promptly() {
    let content = [channel(), message(0), message(1)].concat();
    let n = content.len() as u64;
    for (claimed, crc) in [(n + 100, 0), (n + 100, crc32fast::hash(&content)), (n - 1, 0)] {
        let file =
            [MAGIC.to_vec(), header(), zstd_chunk(&content, claimed, crc), footer_and_magic()]
                .concat();
        let (offset, reason, text) = damage(file);
        assert_eq!(offset, 25, "{text}");
        let Damage::ChunkSize { claimed: c, got } = reason else { panic!("{reason:?}") };
        assert_eq!(c, claimed);
        assert_eq!(got, if claimed > n { n } else { n.min(claimed + 1) }, "{text}");
    }
    // A CRC that does not match is refused before any message is yielded.
    let file = [MAGIC.to_vec(), header(), zstd_chunk(&content, n, 1), footer_and_magic()].concat();
    let (_, reason, _) = damage(file.clone());
    assert!(matches!(reason, Damage::ChunkCrc { .. }), "{reason:?}");
    assert_eq!(read_all(file.clone(), file.len() as u64).0, 0);
}

#[test]
fn a_record_longer_than_the_file_is_refused_by_its_length() {
    let mut file = [MAGIC.to_vec(), header(), channel()].concat();
    let at = file.len() as u64;
    file.push(0x05);
    file.extend_from_slice(&(1u64 << 62).to_le_bytes());
    file.extend_from_slice(&[0u8; 30]);
    let (offset, reason, text) = damage(file.clone());
    assert_eq!(offset, at, "{text}");
    assert!(
        matches!(reason, Damage::RecordPastEnd { opcode: 5, len, remaining: 30 } if len == 1 << 62),
        "{reason:?}"
    );
    // Of unknown length (a pipe): the absolute maximum still holds.
    match read_all(file, u64::MAX) {
        (0, Some(LogReadError::Truncated { reason: Damage::RecordTooLong { .. }, .. })) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_record_in_a_chunk_running_past_it_is_refused() {
    let mut content = [channel(), message(0)].concat();
    content.push(0x05);
    content.extend_from_slice(&u64::MAX.to_le_bytes());
    content.extend_from_slice(b"tail");
    let n = content.len() as u64;
    let file = [MAGIC.to_vec(), header(), zstd_chunk(&content, n, 0), footer_and_magic()].concat();
    let len = file.len() as u64;
    let (count, err) = read_all(file, len);
    assert_eq!(count, 1, "the message before it is yielded");
    let Some(LogReadError::Truncated { reason, .. }) = err else { panic!("{err:?}") };
    assert!(matches!(reason, Damage::ChunkRecordPastEnd { remaining: 4, .. }), "{reason:?}");
}

#[test]
fn a_short_attachment_is_an_error_not_a_panic() {
    // log_time, create_time, name "", media_type "", data_len: no CRC.
    let body = [&[0u8; 16][..], &string(""), &string(""), &0u64.to_le_bytes()].concat();
    let file = [MAGIC.to_vec(), header(), rec(0x09, &body), footer_and_magic()].concat();
    let (_, reason, _) = damage(file);
    assert!(matches!(reason, Damage::Malformed { opcode: 0x09, .. }), "{reason:?}");
}

#[test]
fn a_string_claiming_gibibytes_is_refused_before_it_is_reserved() {
    // Found by fuzzing: the mcap crate reads strings through binrw, which
    // reserves the claimed length before reading it.
    let ids = [1u16.to_le_bytes(), 0u16.to_le_bytes()].concat();
    let topic = [u32::MAX.to_le_bytes().as_slice(), b"/x"].concat();
    let channel = rec(0x04, &[ids, topic].concat());
    let file = [MAGIC.to_vec(), header(), channel, footer_and_magic()].concat();
    let (offset, reason, text) = damage(file);
    assert_eq!(offset, 8 + header().len() as u64, "{text}");
    assert!(matches!(reason, Damage::Malformed { opcode: 0x04, .. }), "{reason:?}");
    // Inside a chunk too.
    let content = [channel_with_metadata_claiming(u32::MAX), message(0)].concat();
    let file = [MAGIC.to_vec(), header(), zstd_chunk(&content, content.len() as u64, 0)].concat();
    let (_, reason, _) = damage([file, footer_and_magic()].concat());
    assert!(matches!(reason, Damage::Malformed { opcode: 0x04, .. }), "{reason:?}");
}

fn channel_with_metadata_claiming(len: u32) -> Vec<u8> {
    let ids = [1u16.to_le_bytes(), 0u16.to_le_bytes()].concat();
    let map = [len.to_le_bytes().as_slice(), &string("k")].concat();
    rec(0x04, &[ids, string("/x"), string("json"), map].concat())
}

/// A real log from the crate's writer, cut by a "crash" after three
/// flushed chunks of 10 raw messages: its bytes.
fn cut_log(dir: &Path) -> Vec<u8> {
    let config =
        seafuse_config::LogConfig { dir: dir.to_path_buf(), min_free_mib: 0, ..Default::default() };
    let mut w = LogWriter::create(&config, "gavia").unwrap();
    for i in 0..30 {
        w.write_raw("nav", 1_000 + i, format!("line {i}").as_bytes()).unwrap();
        if i % 10 == 9 {
            w.flush().unwrap();
        }
    }
    let file = w.current_file().unwrap().to_path_buf();
    std::mem::forget(w);
    std::fs::read(file).unwrap()
}

#[test]
fn recover_keeps_every_chunk_before_a_hostile_one() {
    let dir = tempfile::tempdir().unwrap();
    let good = cut_log(dir.path());
    let content = [channel(), message(0)].concat();
    let hostile = [
        zstd_chunk(&content, 1 << 30, 0),
        zstd_chunk(&content, content.len() as u64 + 7, 0),
        [0x06].into_iter().chain((u64::MAX - 3).to_le_bytes()).collect(),
    ];
    for (k, chunk) in hostile.iter().enumerate() {
        // The hostile chunk, then a finished tail it must not reach.
        let bytes = [good.clone(), chunk.clone(), footer_and_magic()].concat();
        let input = dir.path().join(format!("hostile{k}.mcap"));
        std::fs::write(&input, &bytes).unwrap();
        let out = dir.path().join(format!("hostile{k}.recovered.mcap"));
        let (tx, rx) = mpsc::channel();
        let (i, o) = (input.clone(), out.clone());
        std::thread::spawn(move || {
            let _ = tx.send(recover(&i, &o).map_err(|e| e.to_string()));
        });
        let report = rx.recv_timeout(Duration::from_secs(30)).expect("recover hangs").unwrap();
        assert_eq!(report.messages, 30, "{report:?}");
        let why = report.stopped.as_deref().unwrap_or_default();
        let at = format!("at byte {}", good.len());
        assert!(why.contains(&input.display().to_string()) && why.contains(&at), "{why}");
        let back: Vec<_> = LogReader::open(&out).unwrap().map(Result::unwrap).collect();
        for (i, m) in back.iter().enumerate() {
            let seafuse_log::Decoded::Raw(r) = m.decode().unwrap() else { panic!() };
            assert_eq!(r.bytes, format!("line {i}").as_bytes());
        }
    }
}

#[test]
fn recover_works_from_and_to_memory() {
    let dir = tempfile::tempdir().unwrap();
    // The bomb's records, after its magic and header.
    let bytes = [cut_log(dir.path()), bomb().split_off(25)].concat();
    let len = bytes.len() as u64;
    let reader = LogReader::from_reader(Cursor::new(bytes), "mem", len);
    let (report, out) = recover_to(reader, Cursor::new(Vec::new()), "out").unwrap();
    assert_eq!(report.messages, 30, "{report:?}");
    let why = report.stopped.unwrap_or_default();
    assert!(why.starts_with("mem: ") && why.contains("claims 1073741824 bytes"), "{why}");
    let out = out.into_inner();
    let n = LogReader::from_reader(Cursor::new(&out), "out", out.len() as u64).count();
    assert_eq!(n, 30);
}

/// A file whose summary holds one metadata index naming the totals, at
/// `offset` and `length`, with its footer's summary start at `start`
/// (none: where the summary is).
fn with_totals_index(data: &[u8], offset: u64, length: u64, start: Option<u64>) -> Vec<u8> {
    let mut f = [MAGIC, &header(), data].concat();
    let at = f.len() as u64;
    let index = [offset.to_le_bytes(), length.to_le_bytes()].concat();
    f.extend(rec(0x0D, &[index, string("seafuse.totals")].concat()));
    let fields = [start.unwrap_or(at).to_le_bytes(), 0u64.to_le_bytes()].concat();
    f.extend(rec(0x02, &[fields, 0u32.to_le_bytes().to_vec()].concat()));
    f.extend_from_slice(MAGIC);
    f
}

#[test]
fn totals_an_index_misplaces_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.mcap");
    // A metadata record of another name where the index points.
    let other = rec(0x0C, &[string("seafuse"), 0u32.to_le_bytes().to_vec()].concat());
    let first = (MAGIC.len() + header().len()) as u64;
    for (offset, length) in [(first, other.len() as u64), (first, 5), (u64::MAX, 20), (0, u64::MAX)]
    {
        std::fs::write(&path, with_totals_index(&other, offset, length, None)).unwrap();
        assert!(read_totals(&path).is_err(), "{offset} {length}");
    }
    // No summary, or a footer cut off: no totals, and no error.
    std::fs::write(&path, with_totals_index(&other, first, 20, Some(0))).unwrap();
    assert!(read_totals(&path).unwrap().is_none());
    let cut = with_totals_index(&other, first, 20, None);
    std::fs::write(&path, &cut[..cut.len() - 3]).unwrap();
    assert!(read_totals(&path).unwrap().is_none());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Any claims of the footer and the totals' index: an answer, never a
    /// panic nor a buffer sized by them.
    #[test]
    fn lying_totals_indexes_never_panic(
        data in proptest::collection::vec(any::<u8>(), 0..200),
        offset: u64,
        length: u64,
        start: Option<u64>,
    ) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.mcap");
        std::fs::write(&path, with_totals_index(&data, offset, length, start)).unwrap();
        let _ = read_totals(&path);
    }

    /// Any bytes, after the magic and header or not: never a panic, and
    /// an end.
    #[test]
    fn arbitrary_bytes_never_panic(tail in proptest::collection::vec(any::<u8>(), 0..400), framed: bool) {
        let bytes = if framed { [MAGIC.to_vec(), header(), tail].concat() } else { tail };
        let len = bytes.len() as u64;
        for m in LogReader::from_reader(Cursor::new(bytes), "fuzz", len) {
            let _ = m.map(|m| m.decode());
        }
    }

    /// A real file with bytes changed: never a panic; a changed chunk is
    /// refused whole (CRC) or reads as written.
    #[test]
    fn damaged_real_files_never_panic(edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8)) {
        let content = [channel(), message(0), message(1)].concat();
        let n = content.len() as u64;
        let mut bytes = [MAGIC.to_vec(), header(), zstd_chunk(&content, n, crc32fast::hash(&content)), footer_and_magic()].concat();
        for (i, b) in edits {
            let i = i.index(bytes.len());
            bytes[i] = b;
        }
        let len = bytes.len() as u64;
        let read: Vec<_> = LogReader::from_reader(Cursor::new(bytes), "fuzz", len).collect();
        let ok = read.iter().filter(|m| m.is_ok()).count();
        prop_assert!(ok == 0 || ok == 2, "{read:?}");
    }
}

#[test]
fn the_totals_fuzz_seeds_are_what_their_names_say() {
    // The fuzzer starts from these (daemon/fuzz/seeds/totals): one must
    // reach the record's parse, or the target fuzzes only the footer.
    let seeds = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/seeds/totals");
    let read = |name: &str| {
        let bytes = std::fs::read(seeds.join(name)).unwrap();
        let len = bytes.len() as u64;
        seafuse_log::read_totals_from(Cursor::new(bytes), name, len).unwrap()
    };
    let t = read("log-with-totals").expect("a record");
    assert!(t.swaths > 0 && !t.corrections.is_empty(), "{t:?}");
    assert!(read("log-with-totals-cut").is_none());
    assert!(read("log-without-totals").is_none());
}
