//! `export`, `report` and `recover` on logs built to lie about their
//! sizes: each ends with a message naming the file and the byte offset
//! (recover: a finished file and a report of the damage), in bounded
//! memory. Peak memory is asserted; wall time is printed for the notes
//! (`cargo test --profile checked -p seafuse-tests --test hostile_logs -- --nocapture`).

use seafuse_tests::{binary, run_measured};
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// What any hostile input may cost a command: the bound.
const MAX_RSS: u64 = 100_000_000;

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

/// A zstd frame of one raw block, written by hand (content under 256
/// bytes): magic, a single-segment header with a 1-byte content size,
/// the last-block header, the bytes.
fn zstd_raw_frame(content: &[u8]) -> Vec<u8> {
    let n = u8::try_from(content.len()).unwrap();
    let mut f = vec![0x28, 0xb5, 0x2f, 0xfd, 0x20, n];
    let block = 1u32 | (u32::from(n) << 3);
    f.extend_from_slice(&block.to_le_bytes()[..3]);
    f.extend_from_slice(content);
    f
}

/// Magic, header, one zstd chunk holding a channel and a message but
/// claiming `claimed` bytes uncompressed, then data end, footer, magic.
fn crafted(claimed: u64) -> Vec<u8> {
    let ids = [1u16.to_le_bytes(), 0u16.to_le_bytes()].concat();
    let channel =
        rec(0x04, &[ids, string("/x"), string("json"), 0u32.to_le_bytes().to_vec()].concat());
    let mut msg = 1u16.to_le_bytes().to_vec();
    msg.extend_from_slice(&[0u8; 20]);
    msg.extend_from_slice(b"{}");
    let content = [channel, rec(0x05, &msg)].concat();
    let data = zstd_raw_frame(&content);
    let mut chunk = Vec::new();
    for v in [0u64, 0, claimed] {
        chunk.extend_from_slice(&v.to_le_bytes());
    }
    chunk.extend_from_slice(&0u32.to_le_bytes());
    chunk.extend_from_slice(&string("zstd"));
    chunk.extend_from_slice(&(data.len() as u64).to_le_bytes());
    chunk.extend_from_slice(&data);
    [
        MAGIC.to_vec(),
        rec(0x01, &[string(""), string("")].concat()),
        rec(0x06, &chunk),
        rec(0x0f, &0u32.to_le_bytes()),
        rec(0x02, &[0u8; 20]),
        MAGIC.to_vec(),
    ]
    .concat()
}

/// Runs `seafuse`, failing if it hangs (a hang must not stall CI) or
/// takes more than [`MAX_RSS`]; exit success, stdout, stderr.
fn seafuse(args: &[&str]) -> (bool, String, String) {
    let m = run_measured(Command::new(binary("seafuse")).args(args), Duration::from_secs(30));
    println!(
        "seafuse {}: exit {:?}, {:.3} s, peak RSS {:.1} MB",
        args.first().copied().unwrap_or(""),
        m.code,
        m.elapsed.as_secs_f64(),
        m.max_rss_mb()
    );
    assert!(!m.hung, "seafuse {args:?} did not finish");
    assert!(m.signal.is_none(), "seafuse {args:?}: {m:?}");
    assert!(m.max_rss <= MAX_RSS, "seafuse {args:?} took {:.1} MB", m.max_rss_mb());
    (m.code == Some(0), m.stdout, m.stderr)
}

fn check_all_commands(dir: &Path, name: &str, bytes: &[u8], expect: &[&str]) {
    let log = dir.join(name);
    std::fs::write(&log, bytes).unwrap();
    let log_s = log.to_str().unwrap();
    let named = |text: &str| {
        assert!(text.contains(log_s), "names the file: {text}");
        for e in expect {
            assert!(text.contains(e), "{e:?} in: {text}");
        }
    };
    let ply = dir.join(format!("{name}.ply"));
    let (ok, _, err) =
        seafuse(&["export", log_s, "--out", ply.to_str().unwrap(), "--source", "multibeam"]);
    assert!(!ok, "export fails");
    named(&err);
    let html = dir.join(format!("{name}.html"));
    let (ok, _, err) = seafuse(&["report", log_s, "--out", html.to_str().unwrap()]);
    assert!(!ok, "report fails");
    named(&err);
    let out = dir.join(format!("{name}.recovered.mcap"));
    // Its summary is for a person: on stderr, stdout left for data.
    let (ok, stdout, err) = seafuse(&["recover", log_s, "--out", out.to_str().unwrap()]);
    assert!(ok, "recover reports the damage: {err}");
    assert!(err.contains("input stopped:") && stdout.is_empty(), "{err}");
    named(&err);
    assert!(std::fs::read(&out).unwrap().ends_with(MAGIC), "a finished file");
}

#[test]
fn a_chunk_claiming_a_gibibyte_ends_every_command_promptly() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = crafted(1 << 30);
    assert!(bytes.len() < 256, "{}", bytes.len());
    check_all_commands(dir.path(), "bomb.mcap", &bytes, &["at byte 25", "claims 1073741824 bytes"]);
}

#[test]
fn a_chunk_shorter_than_it_claims_ends_every_command_promptly() {
    let dir = tempfile::tempdir().unwrap();
    let honest = crafted(0);
    // The content's size, from the honest file's raw block.
    let n = u64::from(honest[25 + 9 + 44 + 5]);
    check_all_commands(dir.path(), "short.mcap", &crafted(n + 1000), &["at byte 25", "holds"]);
}

#[test]
fn a_record_longer_than_the_file_ends_every_command_promptly() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = [MAGIC.to_vec(), rec(0x01, &[string(""), string("")].concat())].concat();
    bytes.push(0x06);
    bytes.extend_from_slice(&(1u64 << 40).to_le_bytes());
    bytes.extend_from_slice(&[0u8; 64]);
    check_all_commands(dir.path(), "long.mcap", &bytes, &["at byte 25", "but only 64 follow"]);
}
