//! Serial sources on real pseudo-terminal pairs, opened by path as the
//! daemon opens a port.

use seafuse_config::{Parity, SerialSensorConfig, StreamFormat};
use seafuse_drivers::transport::{SerialSource, SourceEvent, SourceExit, SourceMessage};
use serialport::{SerialPort, TTYPort};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;
use tokio::sync::{mpsc, watch};

const HANG: Duration = Duration::from_secs(10);

fn config(path: &Path) -> SerialSensorConfig {
    SerialSensorConfig {
        name: "ins".into(),
        path: path.to_path_buf(),
        baud: 115_200,
        parity: Parity::None,
        data_bits: 8,
        stop_bits: 1,
        format: StreamFormat::Nmea,
        reopen_initial_s: 0.01,
        reopen_max_s: 0.05,
    }
}

async fn next(rx: &mut mpsc::Receiver<SourceMessage>) -> SourceMessage {
    tokio::time::timeout(HANG, rx.recv()).await.expect("source hung").expect("source ended")
}

/// Reads until `want` bytes of chunks arrived; events on the way are returned.
async fn read_bytes(
    rx: &mut mpsc::Receiver<SourceMessage>,
    want: usize,
) -> (Vec<u8>, Vec<SourceEvent>) {
    let mut bytes = Vec::new();
    let mut events = Vec::new();
    while bytes.len() < want {
        match next(rx).await {
            SourceMessage::Chunk(c) => bytes.extend_from_slice(&c.bytes),
            SourceMessage::Event(e) => events.push(e.event),
        }
    }
    (bytes, events)
}

fn pty() -> (TTYPort, TTYPort, PathBuf) {
    let (master, slave) = TTYPort::pair().expect("pseudo-terminal pair");
    let path = PathBuf::from(slave.name().expect("slave has a path"));
    (master, slave, path)
}

const GGA: &[u8] = b"$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n";
const HDT: &[u8] = b"$HEHDT,274.07,T*03\r\n";

#[tokio::test]
async fn reads_what_the_instrument_writes() {
    let (mut master, _slave, path) = pty();
    let source = SerialSource::new(&config(&path)).unwrap();
    let stats = source.stats();
    let (tx, mut rx) = mpsc::channel(8);
    let (stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(source.run(tx, stop));
    match next(&mut rx).await {
        SourceMessage::Event(e) => {
            assert_eq!(e.event, SourceEvent::Connected { peer: path.display().to_string() })
        }
        other => panic!("unexpected {other:?}"),
    }
    for _ in 0..20 {
        master.write_all(GGA).unwrap();
    }
    let (bytes, events) = read_bytes(&mut rx, 20 * GGA.len()).await;
    assert!(events.is_empty(), "{events:?}");
    assert_eq!(bytes, GGA.repeat(20));
    assert_eq!(stats.snapshot_now().bytes, (20 * GGA.len()) as u64);
    stop_tx.send(true).unwrap();
    assert_eq!(tokio::time::timeout(HANG, task).await.unwrap().unwrap(), SourceExit::Shutdown);
}

#[tokio::test]
async fn line_settings_reach_the_port() {
    let (_master, slave, path) = pty();
    let mut cfg = config(&path);
    cfg.baud = 9600;
    cfg.parity = Parity::Even;
    cfg.data_bits = 7;
    cfg.stop_bits = 2;
    let source = SerialSource::new(&cfg).unwrap();
    let (tx, mut rx) = mpsc::channel(8);
    let (stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(source.run(tx, stop));
    assert!(matches!(next(&mut rx).await, SourceMessage::Event(_)));
    // termios belongs to the tty, so the other handle on it sees what the
    // source set. The Linux pty driver forces CS8 and clears PARENB
    // (drivers/tty/pty.c, pty_set_termios), so only baud and stop bits are
    // observable here; parity and data bits are mapped in `serial_builder`.
    assert_eq!(slave.baud_rate().unwrap(), 9600);
    assert_eq!(slave.stop_bits().unwrap(), serialport::StopBits::Two);
    stop_tx.send(true).unwrap();
    tokio::time::timeout(HANG, task).await.unwrap().unwrap();
}

#[tokio::test]
async fn bad_line_settings_are_refused_naming_the_sensor() {
    let mut cfg = config(Path::new("/dev/null"));
    cfg.data_bits = 9;
    let e = SerialSource::new(&cfg).unwrap_err().to_string();
    assert!(e.contains("ins") && e.contains("data_bits = 9"), "{e}");
    cfg.data_bits = 8;
    cfg.stop_bits = 3;
    assert!(SerialSource::new(&cfg).unwrap_err().to_string().contains("stop_bits = 3"));
}

/// The adapter disappears (EIO) and comes back under a new tty, followed by
/// its udev-style symlink: every byte before the loss is delivered, the loss
/// is an event, the reopen is counted.
#[tokio::test]
async fn device_lost_then_back_behind_a_symlink_is_reopened_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("ins-by-id");
    let (mut master_a, slave_a, path_a) = pty();
    std::os::unix::fs::symlink(&path_a, &link).unwrap();

    let source = SerialSource::new(&config(&link)).unwrap();
    let stats = source.stats();
    let (tx, mut rx) = mpsc::channel(8);
    let (stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(source.run(tx, stop));

    master_a.write_all(GGA).unwrap();
    let (bytes, events) = read_bytes(&mut rx, GGA.len()).await;
    assert_eq!(bytes, GGA);
    assert!(matches!(events.as_slice(), [SourceEvent::Connected { .. }]), "{events:?}");

    // Unplug: the master side goes away and the slave reads fail with EIO.
    drop(master_a);
    drop(slave_a);
    let mut events = Vec::new();
    while events.len() < 3 {
        match next(&mut rx).await {
            SourceMessage::Event(e) => events.push(e.event),
            other => panic!("unexpected {other:?}"),
        }
    }
    match &events[0] {
        SourceEvent::Disconnected { reason } => assert!(!reason.is_empty()),
        other => panic!("expected Disconnected, got {other:?}"),
    }
    assert!(matches!(events[1], SourceEvent::Reconnecting { attempt: 1, .. }), "{events:?}");
    assert!(!stats.snapshot_now().connected);

    // Plug back in: a new pty, the symlink now points at it.
    let (mut master_b, _slave_b, path_b) = pty();
    let tmp = dir.path().join("tmp-link");
    std::os::unix::fs::symlink(&path_b, &tmp).unwrap();
    std::fs::rename(&tmp, &link).unwrap();
    loop {
        match next(&mut rx).await {
            SourceMessage::Event(e) if matches!(e.event, SourceEvent::Connected { .. }) => break,
            SourceMessage::Event(_) => continue,
            other => panic!("unexpected {other:?}"),
        }
    }
    master_b.write_all(HDT).unwrap();
    let (bytes, _) = read_bytes(&mut rx, HDT.len()).await;
    assert_eq!(bytes, HDT);
    let snap = stats.snapshot_now();
    assert_eq!((snap.reconnects, snap.connected), (1, true));
    assert_eq!(snap.bytes, (GGA.len() + HDT.len()) as u64);
    assert!(snap.io_errors + snap.open_failures >= 1);
    stop_tx.send(true).unwrap();
    assert_eq!(tokio::time::timeout(HANG, task).await.unwrap().unwrap(), SourceExit::Shutdown);
}

#[tokio::test]
async fn a_missing_port_keeps_retrying_without_blocking_and_stops_on_shutdown() {
    let source = SerialSource::new(&config(Path::new("/dev/seafuse-no-such-tty"))).unwrap();
    let stats = source.stats();
    let (tx, mut rx) = mpsc::channel(64);
    let (stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(source.run(tx, stop));
    match next(&mut rx).await {
        SourceMessage::Event(e) => match e.event {
            SourceEvent::Reconnecting { reason, .. } => {
                assert!(reason.contains("/dev/seafuse-no-such-tty"), "{reason}")
            }
            other => panic!("unexpected {other:?}"),
        },
        other => panic!("unexpected {other:?}"),
    }
    assert!(stats.snapshot_now().last_error.unwrap().contains("seafuse-no-such-tty"));
    stop_tx.send(true).unwrap();
    assert_eq!(tokio::time::timeout(HANG, task).await.unwrap().unwrap(), SourceExit::Shutdown);
}
