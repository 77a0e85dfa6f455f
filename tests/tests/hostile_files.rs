//! The surveyor's commands on files whose headers lie: each ends with a
//! clear error naming the file and the place, as an exit code rather than
//! an abort, in bounded memory. Peak memory is asserted (it is the kernel's
//! count of the child, not a timing); wall time is printed for the notes
//! (`cargo test --profile checked -p seafuse-tests --test hostile_files -- --nocapture`).

use seafuse_tests::{Measured, binary, run_measured};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// What any hostile input may cost a command: the bound.
const MAX_RSS: u64 = 100_000_000;
/// Kills a run that hangs, so CI fails instead of stalling; not a bound.
const HANG: Duration = Duration::from_secs(60);

fn seafuse(args: &[&str]) -> Measured {
    run_measured(Command::new(binary("seafuse")).args(args), HANG)
}

/// A clean failure: exit code 3 (a bad file, `seafuse --help`), no
/// signal, memory in bounds, and `needles` all in the message.
fn refused(what: &str, m: &Measured, needles: &[&str]) {
    println!(
        "{what}: exit {:?}, {:.3} s, peak RSS {:.1} MB",
        m.code,
        m.elapsed.as_secs_f64(),
        m.max_rss_mb()
    );
    assert!(!m.hung, "{what} hung: {}", m.stderr);
    assert_eq!(m.code, Some(3), "{what}: {m:?}");
    assert!(m.max_rss <= MAX_RSS, "{what} took {:.1} MB", m.max_rss_mb());
    for n in needles {
        assert!(m.stderr.contains(n), "{what}: {n:?} not in {}", m.stderr);
    }
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

/// A few soundings for `register` to hold against the hostile models.
fn soundings(dir: &Path) -> PathBuf {
    let text: String = (0..50).map(|i| format!("{} {} -10.0\n", i as f64 * 0.2, i % 7)).collect();
    write(dir, "soundings.xyz", text.as_bytes())
}

fn register(model: &Path, soundings: &Path) -> Measured {
    let (m, s) = (model.to_str().unwrap(), soundings.to_str().unwrap());
    seafuse(&["register", "--model", m, "--soundings", s])
}

#[test]
fn register_refuses_lying_models_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let s = soundings(dir.path());
    let mut ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\n\
        property float x\nproperty float y\nproperty float z\nend_header\n"
        .to_vec();
    ply.resize(247, 0);
    let m = register(&write(dir.path(), "bomb.ply", &ply), &s);
    refused("PLY claiming 10^12 vertices", &m, &["bomb.ply", "line 3", "1000000000000"]);

    let empty = b"ply\nformat binary_little_endian 1.0\nelement nothing 4000000000\n\
        element vertex 1000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    let m = register(&write(dir.path(), "empty.ply", empty), &s);
    refused("PLY with 4x10^9 property-less items", &m, &["empty.ply", "byte offset"]);

    let mut las = vec![0u8; 227];
    las[..4].copy_from_slice(b"LASF");
    las[24..26].copy_from_slice(&[1, 2]);
    las[94..96].copy_from_slice(&227u16.to_le_bytes());
    las[96..100].copy_from_slice(&227u32.to_le_bytes());
    las[105..107].copy_from_slice(&20u16.to_le_bytes());
    las[107..111].copy_from_slice(&u32::MAX.to_le_bytes());
    las.resize(287, 0);
    let m = register(&write(dir.path(), "bomb.las", &las), &s);
    refused("LAS claiming 2^32-1 points", &m, &["bomb.las", "byte offset 107", "4294967295"]);
}

/// 16 MiB of 7k record headers, one every 64 bytes, each claiming an 8 MiB
/// record whose checksum is wrong: the worst case of a scan that sums each
/// candidate, and then one valid record at the end.
fn lying_s7k() -> Vec<u8> {
    let mut header = [0u8; 64];
    header[0..2].copy_from_slice(&5u16.to_le_bytes());
    header[2..4].copy_from_slice(&60u16.to_le_bytes());
    header[4..8].copy_from_slice(&0x0000_FFFFu32.to_le_bytes());
    header[8..12].copy_from_slice(&(8u32 << 20).to_le_bytes());
    header[32..36].copy_from_slice(&7000u32.to_le_bytes());
    header[48..50].copy_from_slice(&1u16.to_le_bytes());
    let mut bytes = Vec::with_capacity(16 << 20);
    while bytes.len() < 16 << 20 {
        bytes.extend_from_slice(&header);
    }
    // A valid 1013 (heading) record: 64-byte frame, 4-byte body, checksum.
    let mut record = header.to_vec();
    record[8..12].copy_from_slice(&72u32.to_le_bytes());
    record[32..36].copy_from_slice(&1013u32.to_le_bytes());
    record.extend_from_slice(&1.5f32.to_le_bytes());
    let sum = record.iter().fold(0u32, |s, &b| s.wrapping_add(u32::from(b)));
    record.extend_from_slice(&sum.to_le_bytes());
    bytes.extend_from_slice(&record);
    bytes
}

#[test]
fn decode_passes_a_lying_7k_stream_in_linear_time_and_keeps_the_record_after_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "lying.s7k", &lying_s7k());
    let m = seafuse(&["decode", "--format", "s7k", "--json", path.to_str().unwrap()]);
    println!(
        "decode of 16 MiB lying 7k: exit {:?}, {:.3} s, peak RSS {:.1} MB",
        m.code,
        m.elapsed.as_secs_f64(),
        m.max_rss_mb()
    );
    assert!(!m.hung && m.code == Some(0), "{m:?}");
    assert!(m.max_rss <= MAX_RSS, "decode took {:.1} MB", m.max_rss_mb());
    let summary: serde_json::Value = serde_json::from_str(&m.stdout).unwrap();
    assert_eq!(summary["records"]["1013"], 1, "{summary}");
    assert!(summary["bad_checksum"].as_u64().unwrap() > 0, "{summary}");
}
