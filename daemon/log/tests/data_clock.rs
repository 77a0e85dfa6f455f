//! A writer on [`ChunkClock::Data`] (a replay): chunk ends, file names and
//! so the bytes depend on the messages alone, not on the host's clock.

use seafuse_config::{FsyncPolicy, LogConfig};
use seafuse_log::{ChunkClock, LogLevel, LogReader, LogSettings, LogWriter, log_files_in};
use std::path::Path;
use std::time::Duration;

const SECOND: i64 = 1_000_000_000;
/// 2026-03-01T12:00:00Z.
const T0: i64 = 1_772_366_400 * SECOND;
/// Longer than the flush period.
const PAUSE: Duration = Duration::from_millis(250);

fn settings(clock: ChunkClock) -> LogSettings {
    let config = LogConfig { min_free_mib: 0, ..LogConfig::default() };
    let mut s = LogSettings::from_config(&config, "gavia");
    // Shorter than `[log]` allows, so the test runs in seconds.
    s.flush_period = Duration::from_millis(200);
    s.rotate_duration_ns = 2 * SECOND as u64;
    s.fsync = FsyncPolicy::None;
    s.chunk_clock = clock;
    s
}

/// 5 s of data at 20 Hz, with host pauses between some writes and a tick
/// after every one, as the log thread does.
fn write_session(dir: &Path, clock: ChunkClock, pause: Duration) {
    let storage = seafuse_log::DirStorage::new(dir).unwrap();
    let mut w = LogWriter::with_storage(settings(clock), Box::new(storage));
    for i in 0..100i64 {
        let t = T0 + i * SECOND / 20;
        w.write_raw_rx("nav", t, Some(i as u64), format!("$GPGGA,{i}\r\n").as_bytes()).unwrap();
        if i % 10 == 0 {
            w.write_log(t, LogLevel::Warning, "pipeline", &format!("ping {i}")).unwrap();
            std::thread::sleep(pause);
        }
        w.tick();
    }
    w.finish().unwrap();
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    log_files_in(dir)
        .unwrap()
        .iter()
        .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read(p).unwrap()))
        .collect()
}

fn chunks(path: &Path) -> usize {
    let bytes = std::fs::read(path).unwrap();
    mcap::read::LinearReader::new(&bytes)
        .unwrap()
        .filter(|r| matches!(r, Ok(mcap::records::Record::Chunk { .. })))
        .count()
}

#[test]
fn data_clock_gives_the_same_files_however_fast_the_host_writes() {
    let (fast, slow) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    write_session(fast.path(), ChunkClock::Data, Duration::ZERO);
    // Pauses past the flush period: a host clock would close chunks here.
    write_session(slow.path(), ChunkClock::Data, PAUSE);
    let (a, b) = (files(fast.path()), files(slow.path()));
    assert_eq!(a.len(), 3, "5 s of data in 2 s files");
    let names: Vec<_> = a.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "gavia_20260301T120000Z.mcap",
            "gavia_20260301T120002Z.mcap",
            "gavia_20260301T120004Z.mcap"
        ]
    );
    assert!(a == b, "the two sessions wrote different bytes");
    // Chunks close by data time: one once a message is 0.2 s past the
    // chunk's first, so five 50 ms messages each; not one (size) nor one
    // per host pause.
    let first = fast.path().join(names[0]);
    assert_eq!(chunks(&first), 8);
    assert_eq!(LogReader::open(&first).unwrap().filter(|m| m.is_ok()).count(), 40 + 4);
}

#[test]
fn host_clock_closes_chunks_on_the_host_pauses() {
    // The contrast that makes the test above mean something: the same
    // session on the host clock ends chunks where the host paused.
    let (fast, slow) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    write_session(fast.path(), ChunkClock::Host, Duration::ZERO);
    write_session(slow.path(), ChunkClock::Host, PAUSE);
    let (a, b) = (files(fast.path()), files(slow.path()));
    assert_eq!(
        a.iter().map(|f| &f.0).collect::<Vec<_>>(),
        b.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    assert!(a != b, "host pauses should have moved the chunk ends");
}
