//! The sonar TCP client against a real loopback listener.

use seafuse_config::SonarTcpConfig;
use seafuse_drivers::transport::{
    SourceEvent, SourceEventRecord, SourceExit, SourceMessage, TcpSource,
};
use std::time::Duration;
use tokio::io::AsyncWriteExt;
use tokio::net::TcpListener;
use tokio::sync::{mpsc, watch};

/// Guards against a hang; never an assertion about speed.
const HANG: Duration = Duration::from_secs(10);

fn config(address: String) -> SonarTcpConfig {
    SonarTcpConfig {
        name: "sonar".into(),
        address,
        reconnect_initial_s: 0.01,
        reconnect_max_s: 0.04,
    }
}

fn pattern(len: usize, seed: u8) -> Vec<u8> {
    (0..len).map(|i| (i as u8).wrapping_mul(31).wrapping_add(seed)).collect()
}

async fn next(rx: &mut mpsc::Receiver<SourceMessage>) -> SourceMessage {
    tokio::time::timeout(HANG, rx.recv()).await.expect("source hung").expect("source ended")
}

/// Collects chunk bytes until the next event, returning both.
/// `base` is the stream offset the first chunk must carry.
async fn bytes_until_event(
    rx: &mut mpsc::Receiver<SourceMessage>,
    base: u64,
) -> (Vec<u8>, SourceEvent) {
    let mut bytes = Vec::new();
    loop {
        match next(rx).await {
            SourceMessage::Chunk(c) => {
                assert_eq!(&*c.sensor, "sonar");
                assert_eq!(c.offset, base + bytes.len() as u64);
                bytes.extend_from_slice(&c.bytes);
            }
            SourceMessage::Event(e) => return (bytes, e.event),
        }
    }
}

#[tokio::test]
async fn reconnect_delivers_every_byte_before_the_disconnect_event() {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let source =
        TcpSource::new(&config(listener.local_addr().unwrap().to_string())).with_read_size(97); // odd size: records get cut across chunks
    let stats = source.stats();
    // A small channel so the source also has to wait on its consumer.
    let (tx, mut rx) = mpsc::channel(2);
    let (stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(source.run(tx, stop));

    let first = pattern(50_000, 1);
    let second = pattern(30_000, 2);

    let (mut sonar, _) = listener.accept().await.unwrap();
    assert!(
        matches!(next(&mut rx).await, SourceMessage::Event(e) if matches!(e.event, SourceEvent::Connected { .. }))
    );
    sonar.write_all(&first).await.unwrap();
    // The sonar drops the connection right after its last byte: those bytes
    // are in flight and must still all arrive, ahead of the event.
    drop(sonar);
    let (got, event) = bytes_until_event(&mut rx, 0).await;
    assert_eq!(got.len(), first.len());
    assert!(got == first, "bytes before the disconnect differ");
    assert_eq!(event, SourceEvent::Disconnected { reason: "end of stream".into() });
    match next(&mut rx).await {
        SourceMessage::Event(e) => {
            assert_eq!(
                e.event,
                SourceEvent::Reconnecting {
                    attempt: 1,
                    delay_ms: 10,
                    reason: "end of stream".into()
                }
            )
        }
        other => panic!("expected Reconnecting, got {other:?}"),
    }

    let (mut sonar, _) = listener.accept().await.unwrap();
    sonar.write_all(&second).await.unwrap();
    let (nothing, event) = bytes_until_event(&mut rx, first.len() as u64).await;
    assert!(nothing.is_empty());
    assert!(matches!(event, SourceEvent::Connected { .. }), "{event:?}");
    // Read until all of the second connection's bytes are in.
    let mut got = Vec::new();
    while got.len() < second.len() {
        match next(&mut rx).await {
            SourceMessage::Chunk(c) => {
                // Offsets run on across the reconnect.
                assert_eq!(c.offset, (first.len() + got.len()) as u64);
                got.extend_from_slice(&c.bytes);
            }
            other => panic!("unexpected {other:?}"),
        }
    }
    assert!(got == second);

    let snap = stats.snapshot_now();
    assert_eq!(snap.bytes, (first.len() + second.len()) as u64);
    assert_eq!((snap.connects, snap.reconnects, snap.connected), (2, 1, true));
    assert!(snap.last_rx_age_s.is_some());

    stop_tx.send(true).unwrap();
    // Drain so the shutdown path is not waiting on us.
    let drain = tokio::spawn(async move { while rx.recv().await.is_some() {} });
    assert_eq!(tokio::time::timeout(HANG, task).await.unwrap().unwrap(), SourceExit::Shutdown);
    drain.await.unwrap();
}

#[tokio::test]
async fn refused_connections_back_off_deterministically_until_the_sonar_is_back() {
    // Take a free port, then close it: connects are refused.
    let port = TcpListener::bind("127.0.0.1:0").await.unwrap().local_addr().unwrap().port();
    let address = format!("127.0.0.1:{port}");
    let source = TcpSource::new(&config(address.clone()));
    let stats = source.stats();
    let (tx, mut rx) = mpsc::channel(16);
    let (stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(source.run(tx, stop));

    let mut delays = Vec::new();
    while delays.len() < 4 {
        match next(&mut rx).await {
            SourceMessage::Event(e) => match e.event {
                SourceEvent::Reconnecting { attempt, delay_ms, reason } => {
                    assert_eq!(attempt as usize, delays.len() + 1);
                    assert!(reason.contains(&address), "{reason}");
                    delays.push(delay_ms);
                }
                other => panic!("unexpected {other:?}"),
            },
            other => panic!("unexpected {other:?}"),
        }
    }
    assert_eq!(delays, vec![10, 20, 40, 40]);
    assert!(stats.snapshot_now().open_failures >= 4);
    assert!(!stats.snapshot_now().connected);

    let listener = TcpListener::bind(&address).await.unwrap();
    let (mut sonar, _) = tokio::time::timeout(HANG, listener.accept()).await.unwrap().unwrap();
    sonar.write_all(b"7k").await.unwrap();
    loop {
        match next(&mut rx).await {
            SourceMessage::Event(e) if matches!(e.event, SourceEvent::Connected { .. }) => break,
            SourceMessage::Event(_) => continue,
            other => panic!("unexpected {other:?}"),
        }
    }
    match next(&mut rx).await {
        SourceMessage::Chunk(c) => assert_eq!(&c.bytes[..], b"7k"),
        other => panic!("unexpected {other:?}"),
    }
    // Connections after failures only (no earlier success) are not reconnects.
    assert_eq!(stats.snapshot_now().reconnects, 0);
    stop_tx.send(true).unwrap();
    assert_eq!(tokio::time::timeout(HANG, task).await.unwrap().unwrap(), SourceExit::Shutdown);
}

#[tokio::test]
async fn a_stalled_sonar_shows_a_growing_age_and_shutdown_still_works() {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let source = TcpSource::new(&config(listener.local_addr().unwrap().to_string()));
    let stats = source.stats();
    let (tx, mut rx) = mpsc::channel(16);
    let (stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(source.run(tx, stop));
    let (mut sonar, _) = listener.accept().await.unwrap();
    sonar.write_all(b"ping").await.unwrap();
    loop {
        if let SourceMessage::Chunk(_) = next(&mut rx).await {
            break;
        }
    }
    // The sonar keeps the connection open but sends nothing.
    tokio::time::sleep(Duration::from_millis(60)).await;
    let snap = stats.snapshot_now();
    assert!(snap.connected);
    assert!(snap.last_rx_age_s.unwrap() >= 0.06, "{snap:?}");
    stop_tx.send(true).unwrap();
    assert_eq!(tokio::time::timeout(HANG, task).await.unwrap().unwrap(), SourceExit::Shutdown);
    // The decoder is told the stream was cut.
    let mut saw_disconnect = false;
    while let Some(m) = rx.recv().await {
        if let SourceMessage::Event(e) = m {
            saw_disconnect |= e.event == SourceEvent::Disconnected { reason: "shutdown".into() };
        }
    }
    assert!(saw_disconnect);
    drop(sonar);
}

#[tokio::test]
async fn a_dropped_receiver_ends_the_source() {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let source = TcpSource::new(&config(listener.local_addr().unwrap().to_string()));
    let (tx, rx) = mpsc::channel(1);
    let (_stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(source.run(tx, stop));
    let (mut sonar, _) = listener.accept().await.unwrap();
    drop(rx);
    let _ = sonar.write_all(&pattern(10_000, 3)).await;
    assert_eq!(
        tokio::time::timeout(HANG, task).await.unwrap().unwrap(),
        SourceExit::ReceiverClosed
    );
}

/// One thread, two sources: a sonar whose consumer never reads (its
/// channel full) must not hold up the navigation datagrams.
#[tokio::test(flavor = "current_thread")]
async fn a_blocked_consumer_does_not_stall_another_source() {
    use seafuse_config::{StreamFormat, UdpSensorConfig};
    use seafuse_drivers::transport::UdpSource;

    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let sonar_source =
        TcpSource::new(&config(listener.local_addr().unwrap().to_string())).with_read_size(512);
    let sonar_stats = sonar_source.stats();
    let (sonar_tx, _sonar_rx_never_read) = mpsc::channel(1);
    let (stop_tx, stop) = watch::channel(false);
    let sonar_task = tokio::spawn(sonar_source.run(sonar_tx, stop.clone()));
    let (mut sonar, _) = listener.accept().await.unwrap();
    let flood = tokio::spawn(async move {
        let data = pattern(4 << 20, 9);
        let _ = sonar.write_all(&data).await;
        sonar
    });

    let udp_cfg = UdpSensorConfig {
        name: "nav_udp".into(),
        bind: "127.0.0.1:0".into(),
        format: StreamFormat::Nmea,
        allow: None,
    };
    let nav = UdpSource::bind(&udp_cfg).await.unwrap();
    let nav_addr = nav.local_addr().unwrap();
    let (nav_tx, mut nav_rx) = mpsc::channel(64);
    let nav_task = tokio::spawn(nav.run(nav_tx, stop));
    let ins = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let mut received = 0;
    for i in 0..20u8 {
        ins.send_to(&[b'$', i], nav_addr).await.unwrap();
        loop {
            match next(&mut nav_rx).await {
                SourceMessage::Chunk(c) => {
                    assert_eq!(&c.bytes[..], &[b'$', i]);
                    received += 1;
                    break;
                }
                SourceMessage::Event(_) => continue,
            }
        }
    }
    assert_eq!(received, 20);
    // The sonar source is parked on its full channel, not reading: its
    // byte count is stuck far below what the sonar tried to send.
    assert!(sonar_stats.snapshot_now().bytes < 4 << 20);
    stop_tx.send(true).unwrap();
    assert_eq!(tokio::time::timeout(HANG, nav_task).await.unwrap().unwrap(), SourceExit::Shutdown);
    // Blocked on a full channel at shutdown: gives up after the grace period.
    assert_eq!(
        tokio::time::timeout(HANG, sonar_task).await.unwrap().unwrap(),
        SourceExit::Shutdown
    );
    assert!(sonar_stats.snapshot_now().dropped_chunks <= 1);
    flood.abort();
}

#[tokio::test]
async fn a_reset_connection_is_a_counted_read_error_and_reconnects() {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let source = TcpSource::new(&config(listener.local_addr().unwrap().to_string()));
    let stats = source.stats();
    let (tx, mut rx) = mpsc::channel(16);
    let (stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(source.run(tx, stop));
    let (sonar, _) = listener.accept().await.unwrap();
    assert!(matches!(next(&mut rx).await, SourceMessage::Event(_)));
    // Zero linger: close sends RST, the read fails with ECONNRESET.
    sonar.set_zero_linger().unwrap();
    drop(sonar);
    let reason = match next(&mut rx).await {
        SourceMessage::Event(SourceEventRecord {
            event: SourceEvent::Disconnected { reason },
            ..
        }) => reason,
        other => panic!("expected Disconnected, got {other:?}"),
    };
    assert!(reason.starts_with("read error"), "{reason}");
    let (_sonar, _) = tokio::time::timeout(HANG, listener.accept()).await.unwrap().unwrap();
    loop {
        if let SourceMessage::Event(e) = next(&mut rx).await
            && matches!(e.event, SourceEvent::Connected { .. })
        {
            break;
        }
    }
    let snap = stats.snapshot_now();
    assert_eq!((snap.io_errors, snap.reconnects), (1, 1));
    assert!(snap.last_error.unwrap().contains("read error"));
    stop_tx.send(true).unwrap();
    assert_eq!(tokio::time::timeout(HANG, task).await.unwrap().unwrap(), SourceExit::Shutdown);
}
