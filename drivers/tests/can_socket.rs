//! The CAN source over `socketpair(AF_UNIX, SOCK_SEQPACKET)` carrying real
//! 16-byte `struct can_frame`s (this machine has no CAN kernel support).

use seafuse_config::{CanConfig, CanSignalConfig, Endianness};
use seafuse_drivers::can::{
    CAN_EFF_FLAG, CanDecoder, CanFrame, CanFrameSocket, CanSignalTable, CanSource, CandumpReader,
};
use seafuse_drivers::transport::{SourceEvent, SourceExit, SourceMessage};
use std::collections::VecDeque;
use std::io::Write;
use std::os::fd::{FromRawFd, OwnedFd};
use std::time::Duration;
use tokio::sync::{mpsc, watch};

const HANG: Duration = Duration::from_secs(10);

fn seqpacket_pair() -> (OwnedFd, OwnedFd) {
    let mut fds = [0i32; 2];
    // SAFETY: `fds` has room for the two descriptors socketpair writes.
    let rc = unsafe {
        libc::socketpair(
            libc::AF_UNIX,
            libc::SOCK_SEQPACKET | libc::SOCK_CLOEXEC,
            0,
            fds.as_mut_ptr(),
        )
    };
    assert_eq!(rc, 0, "socketpair: {}", std::io::Error::last_os_error());
    // SAFETY: both fds were just created and are owned by nobody else.
    unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) }
}

/// The vehicle computer's side: writes records as the CAN driver would.
fn send_record(fd: &OwnedFd, bytes: &[u8]) {
    // A dup, so dropping the File leaves `fd` open.
    let mut f = std::fs::File::from(fd.try_clone().unwrap());
    f.write_all(bytes).unwrap(); // one write = one SEQPACKET record
}

fn signal(name: &str, id: u32, start: u8, length: u8, scale: f64, unit: &str) -> CanSignalConfig {
    CanSignalConfig {
        name: name.into(),
        id,
        extended: false,
        start_byte: start,
        length,
        scale,
        offset: 0.0,
        unit: unit.into(),
        signed: false,
        endianness: Endianness::Little,
    }
}

fn vehicle_config() -> CanConfig {
    let mut heave = signal("heave", 0x1A2B3C4, 0, 2, 0.001, "m");
    heave.extended = true;
    heave.signed = true;
    CanConfig {
        name: "can".into(),
        interface: "can0".into(),
        signals: vec![
            signal("depth", 0x120, 0, 4, 0.001, "m"),
            signal("altitude", 0x120, 4, 2, 0.01, "m"),
            signal("state", 0x121, 0, 1, 1.0, ""),
            heave,
        ],
        reopen_initial_s: 0.01,
        reopen_max_s: 0.05,
    }
}

async fn next(rx: &mut mpsc::Receiver<SourceMessage>) -> SourceMessage {
    tokio::time::timeout(HANG, rx.recv()).await.expect("source hung").expect("source ended")
}

#[tokio::test]
async fn frames_from_the_socket_decode_to_signals_across_a_reconnect() {
    let cfg = vehicle_config();
    let (ours_a, bus_a) = seqpacket_pair();
    let (ours_b, bus_b) = seqpacket_pair();
    let mut sockets: VecDeque<CanFrameSocket> = VecDeque::from([
        CanFrameSocket::from_fd(ours_a).unwrap(),
        CanFrameSocket::from_fd(ours_b).unwrap(),
    ]);
    let opener = Box::new(move || {
        sockets
            .pop_front()
            .map(|s| (s, "socketpair".to_string()))
            .ok_or_else(|| std::io::Error::other("no more sockets"))
    });
    let source = CanSource::with_opener("can", &cfg, opener);
    let stats = source.stats();
    let (tx, mut rx) = mpsc::channel(16);
    let (stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(source.run(tx, stop));

    // depth 12.345 m, altitude 6.10 m.
    let nav = CanFrame::data_frame(0x120, false, &[0x39, 0x30, 0, 0, 0x62, 0x02]).unwrap();
    let state = CanFrame::data_frame(0x121, false, &[3]).unwrap();
    // -0.5 m heave on an extended id; built by hand to check the flag bits.
    let mut heave = [0u8; 16];
    heave[..4].copy_from_slice(&(0x1A2B3C4u32 | CAN_EFF_FLAG).to_ne_bytes());
    heave[4] = 2;
    heave[8..10].copy_from_slice(&(-500i16).to_le_bytes());

    send_record(&bus_a, &nav.to_wire());
    send_record(&bus_a, &[0u8; 72]); // a CAN FD-sized record: skipped, counted
    send_record(&bus_a, &state.to_wire());
    drop(bus_a); // the bus side goes away: the source reconnects
    send_record(&bus_b, &heave);

    let table = CanSignalTable::from_config(&cfg).unwrap();
    let mut decoder = CanDecoder::new(table);
    let mut values = Vec::new();
    let mut events = Vec::new();
    while values.len() < 4 {
        match next(&mut rx).await {
            SourceMessage::Chunk(c) => {
                assert_eq!(c.bytes.len(), 16);
                decoder.decode_chunk(&c.bytes, &mut values);
            }
            SourceMessage::Event(e) => events.push(e.event),
        }
    }
    let got: Vec<(String, f64, String)> =
        values.iter().map(|v| (v.name.to_string(), v.value, v.unit.to_string())).collect();
    assert_eq!(got[0].0, "depth");
    assert!((got[0].1 - 12.345).abs() < 1e-9);
    assert_eq!(got[1].0, "altitude");
    assert!((got[1].1 - 6.10).abs() < 1e-9);
    assert_eq!((got[2].0.as_str(), got[2].1), ("state", 3.0));
    assert_eq!(got[3].0, "heave");
    assert!((got[3].1 - -0.5).abs() < 1e-9);
    assert!(matches!(events[0], SourceEvent::Connected { .. }), "{events:?}");
    assert!(
        events.contains(&SourceEvent::Disconnected { reason: "socket closed".into() }),
        "{events:?}"
    );
    let snap = stats.snapshot_now();
    assert_eq!((snap.chunks, snap.io_errors, snap.reconnects), (3, 1, 1));
    assert!(snap.last_error.unwrap().contains("72-byte"));

    stop_tx.send(true).unwrap();
    assert_eq!(tokio::time::timeout(HANG, task).await.unwrap().unwrap(), SourceExit::Shutdown);
    drop(bus_b);
}

#[tokio::test]
async fn a_missing_interface_is_retried_with_its_name_in_the_error() {
    let mut cfg = vehicle_config();
    cfg.interface = "seafusecan9".into();
    let source = CanSource::new(&cfg);
    let stats = source.stats();
    let (tx, mut rx) = mpsc::channel(16);
    let (stop_tx, stop) = watch::channel(false);
    let task = tokio::spawn(source.run(tx, stop));
    match next(&mut rx).await {
        SourceMessage::Event(e) => match e.event {
            SourceEvent::Reconnecting { reason, attempt: 1, .. } => {
                assert!(reason.contains("seafusecan9"), "{reason}")
            }
            other => panic!("unexpected {other:?}"),
        },
        other => panic!("unexpected {other:?}"),
    }
    assert!(stats.snapshot_now().open_failures >= 1);
    stop_tx.send(true).unwrap();
    assert_eq!(tokio::time::timeout(HANG, task).await.unwrap().unwrap(), SourceExit::Shutdown);
}

#[test]
fn a_recorded_candump_log_decodes_like_the_live_bus() {
    let log = "\
(1600000000.100000) can0 120#3930000062020000
(1600000000.110000) can0 121#03
(1600000000.120000) can0 01A2B3C4#0CFE
(1600000000.130000) can0 7DF#R
(1600000000.140000) can0 555#00
";
    let mut decoder = CanDecoder::new(CanSignalTable::from_config(&vehicle_config()).unwrap());
    let mut values = Vec::new();
    let mut times = Vec::new();
    for record in CandumpReader::new(log.as_bytes()) {
        let record = record.unwrap();
        times.push(record.time_ns.unwrap());
        decoder.decode_frame(&record.frame, &mut values);
    }
    assert_eq!(times[0], 1_600_000_000_100_000_000);
    let names: Vec<&str> = values.iter().map(|v| &*v.name).collect();
    assert_eq!(names, ["depth", "altitude", "state", "heave"]);
    assert!((values[0].value - 12.345).abs() < 1e-9);
    assert!((values[3].value - -0.5).abs() < 1e-9);
    let c = decoder.counts();
    assert_eq!((c.frames, c.decoded_frames, c.remote, c.unknown_id), (5, 3, 0, 2));
}
