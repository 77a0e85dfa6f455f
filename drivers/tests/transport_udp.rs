//! The UDP navigation listener on loopback.

use seafuse_config::{StreamFormat, UdpSensorConfig};
use seafuse_drivers::transport::{SourceEvent, SourceExit, SourceMessage, UdpSource};
use std::time::Duration;
use tokio::net::UdpSocket;
use tokio::sync::{mpsc, watch};

const HANG: Duration = Duration::from_secs(10);

fn config(bind: &str) -> UdpSensorConfig {
    UdpSensorConfig {
        name: "nav_udp".into(),
        bind: bind.into(),
        format: StreamFormat::Nmea,
        allow: None,
    }
}

async fn next(rx: &mut mpsc::Receiver<SourceMessage>) -> SourceMessage {
    tokio::time::timeout(HANG, rx.recv()).await.expect("source hung").expect("source ended")
}

#[tokio::test]
async fn each_datagram_is_one_chunk_whole() {
    let source = UdpSource::bind(&config("127.0.0.1:0")).await.unwrap();
    let addr = source.local_addr().unwrap();
    let stats = source.stats();
    let (tx, mut rx) = mpsc::channel(8);
    let (stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(source.run(tx, stop));
    match next(&mut rx).await {
        SourceMessage::Event(e) => assert!(matches!(e.event, SourceEvent::Connected { .. })),
        other => panic!("unexpected {other:?}"),
    }

    let ins = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let big: Vec<u8> = (0..9000u32).map(|i| (i % 251) as u8).collect();
    let datagrams: Vec<Vec<u8>> = vec![
        b"$GPZDA,201530.00,04,07,2002,00,00*60\r\n".to_vec(),
        b"$HEHDT,274.07,T*03\r\n$GPVTG,054.7,T,034.4,M,005.5,N,010.2,K*48\r\n".to_vec(),
        big.clone(),
    ];
    for d in &datagrams {
        ins.send_to(d, addr).await.unwrap();
    }
    let mut offset = 0u64;
    for d in &datagrams {
        match next(&mut rx).await {
            SourceMessage::Chunk(c) => {
                assert_eq!(&c.bytes[..], &d[..]);
                assert_eq!(c.offset, offset);
                offset += d.len() as u64;
            }
            other => panic!("unexpected {other:?}"),
        }
    }
    let snap = stats.snapshot_now();
    assert_eq!((snap.chunks, snap.bytes), (3, offset));
    stop_tx.send(true).unwrap();
    assert_eq!(tokio::time::timeout(HANG, task).await.unwrap().unwrap(), SourceExit::Shutdown);
}

#[tokio::test]
async fn an_address_in_use_is_a_clear_start_up_error() {
    let taken = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let bind = taken.local_addr().unwrap().to_string();
    let e = UdpSource::bind(&config(&bind)).await.unwrap_err().to_string();
    assert!(e.contains("nav_udp") && e.contains(&bind), "{e}");
}

#[tokio::test]
async fn only_listed_senders_get_in_and_the_rest_are_counted() {
    let ins = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let stranger = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let mut cfg = config("127.0.0.1:0");
    cfg.allow = Some(vec![ins.local_addr().unwrap().to_string()]);
    let source = UdpSource::bind(&cfg).await.unwrap();
    let addr = source.local_addr().unwrap();
    let stats = source.stats();
    let (tx, mut rx) = mpsc::channel(64);
    let (stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(source.run(tx, stop));
    assert!(matches!(next(&mut rx).await, SourceMessage::Event(_)));
    for i in 0..10u8 {
        stranger.send_to(b"$GPZDA,forged*00\r\n", addr).await.unwrap();
        ins.send_to(&[b'$', i], addr).await.unwrap();
    }
    for i in 0..10u8 {
        match next(&mut rx).await {
            SourceMessage::Chunk(c) => assert_eq!(&c.bytes[..], &[b'$', i]),
            other => panic!("unexpected {other:?}"),
        }
    }
    // Loopback does not reorder: the stranger's last datagram came before
    // the listed sender's last one, so it has been judged by now.
    let snap = stats.snapshot_now();
    assert_eq!((snap.chunks, snap.rejected_datagrams), (10, 10));
    stop_tx.send(true).unwrap();
    assert_eq!(tokio::time::timeout(HANG, task).await.unwrap().unwrap(), SourceExit::Shutdown);
}

#[tokio::test]
async fn a_full_queue_drops_and_counts_datagrams_instead_of_waiting() {
    let source = UdpSource::bind(&config("127.0.0.1:0")).await.unwrap();
    let addr = source.local_addr().unwrap();
    let stats = source.stats();
    // Room for the connect event and one datagram; nobody reads until the end.
    let (tx, mut rx) = mpsc::channel(2);
    let (stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(source.run(tx, stop));
    let ins = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    for i in 0..50u8 {
        ins.send_to(&[b'$', i], addr).await.unwrap();
    }
    // Every datagram is seen (received or dropped): the source never parks.
    let t = std::time::Instant::now();
    while stats.snapshot_now().chunks < 50 {
        assert!(t.elapsed() < HANG, "source stopped reading: {:?}", stats.snapshot_now());
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert_eq!(stats.snapshot_now().dropped_chunks, 49);
    assert!(matches!(next(&mut rx).await, SourceMessage::Event(_)));
    match next(&mut rx).await {
        SourceMessage::Chunk(c) => assert_eq!(&c.bytes[..], b"$\0"),
        other => panic!("unexpected {other:?}"),
    }
    stop_tx.send(true).unwrap();
    assert_eq!(tokio::time::timeout(HANG, task).await.unwrap().unwrap(), SourceExit::Shutdown);
}
