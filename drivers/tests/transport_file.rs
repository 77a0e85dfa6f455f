//! File readers feeding recordings through the same message stream.

use seafuse_drivers::transport::{FileSource, Pacing, SourceEvent, SourceExit, SourceMessage};
use std::io::Write;
use tokio::sync::{mpsc, watch};

fn file_with(len: usize) -> (tempfile::NamedTempFile, Vec<u8>) {
    let bytes: Vec<u8> = (0..len).map(|i| (i * 7 % 256) as u8).collect();
    let mut f = tempfile::NamedTempFile::new().unwrap();
    f.write_all(&bytes).unwrap();
    f.flush().unwrap();
    (f, bytes)
}

async fn drain(mut rx: mpsc::Receiver<SourceMessage>) -> (Vec<usize>, Vec<u8>, Vec<SourceEvent>) {
    let (mut sizes, mut bytes, mut events) = (Vec::new(), Vec::new(), Vec::new());
    while let Some(m) = rx.recv().await {
        match m {
            SourceMessage::Chunk(c) => {
                assert_eq!(c.offset, bytes.len() as u64);
                sizes.push(c.bytes.len());
                bytes.extend_from_slice(&c.bytes);
            }
            SourceMessage::Event(e) => events.push(e.event),
        }
    }
    (sizes, bytes, events)
}

#[tokio::test]
async fn a_file_arrives_whole_in_chunks_then_end_of_stream() {
    let (file, want) = file_with(10_000);
    let source = FileSource::new("replay", file.path()).with_chunk_size(4096);
    let stats = source.stats();
    let (tx, rx) = mpsc::channel(2);
    let (_stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(source.run(tx, stop));
    let (sizes, got, events) = drain(rx).await;
    assert_eq!(task.await.unwrap().unwrap(), SourceExit::EndOfStream);
    assert_eq!(sizes, vec![4096, 4096, 1808]);
    assert!(got == want);
    assert!(
        matches!(events.as_slice(), [SourceEvent::Connected { .. }, SourceEvent::EndOfStream]),
        "{events:?}"
    );
    assert_eq!(stats.snapshot_now().bytes, 10_000);
}

#[tokio::test(start_paused = true)]
async fn paced_replay_follows_the_byte_rate() {
    let (file, want) = file_with(3000);
    let source = FileSource::new("replay", file.path())
        .with_chunk_size(1000)
        .with_pacing(Pacing::BytesPerSecond(1000.0));
    let (tx, rx) = mpsc::channel(8);
    let (_stop_tx, stop) = watch::channel(false);
    let start = tokio::time::Instant::now();
    let task = tokio::spawn(source.run(tx, stop));
    let (sizes, got, _) = drain(rx).await;
    task.await.unwrap().unwrap();
    assert!(got == want);
    assert_eq!(sizes, vec![1000, 1000, 1000]);
    // Virtual clock: the third chunk is due 2 s after the first.
    assert!(start.elapsed() >= std::time::Duration::from_secs(2), "{:?}", start.elapsed());
}

#[tokio::test]
async fn a_missing_file_is_an_error_naming_it() {
    let (tx, _rx) = mpsc::channel(1);
    let (_stop_tx, stop) = watch::channel(false);
    let e = FileSource::new("replay", "/nonexistent/dive-042.s7k").run(tx, stop).await.unwrap_err();
    assert!(e.to_string().contains("/nonexistent/dive-042.s7k"), "{e}");
}

#[tokio::test]
async fn shutdown_stops_a_paced_replay() {
    let (file, _) = file_with(100_000);
    let source = FileSource::new("replay", file.path())
        .with_chunk_size(10)
        .with_pacing(Pacing::BytesPerSecond(10.0));
    let (tx, mut rx) = mpsc::channel(8);
    let (stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(source.run(tx, stop));
    // First chunk is due at once.
    while let Some(m) = rx.recv().await {
        if matches!(m, SourceMessage::Chunk(_)) {
            break;
        }
    }
    stop_tx.send(true).unwrap();
    let exit = tokio::time::timeout(std::time::Duration::from_secs(10), task).await.unwrap();
    assert_eq!(exit.unwrap().unwrap(), SourceExit::Shutdown);
}

#[tokio::test]
async fn one_byte_chunks_are_not_mistaken_for_end_of_file() {
    let (file, want) = file_with(37);
    let source = FileSource::new("replay", file.path()).with_chunk_size(1);
    let (tx, rx) = mpsc::channel(4);
    let (_stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(source.run(tx, stop));
    let (sizes, got, _) = drain(rx).await;
    task.await.unwrap().unwrap();
    assert_eq!(sizes, vec![1; 37]);
    assert!(got == want);
}
