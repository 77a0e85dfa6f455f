//! The PPS ioctl wrapper's error paths (no PPS device on this machine; none
//! is faked) and the fetch thread's behaviour without a device.

use seafuse_config::PpsConfig;
use seafuse_drivers::pps::{PpsDevice, PpsError, PpsSource};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};

#[test]
fn a_missing_device_is_an_open_error_naming_it() {
    let e = PpsDevice::open(Path::new("/dev/pps-seafuse-missing")).unwrap_err();
    assert!(matches!(e, PpsError::Open { .. }));
    let text = e.to_string();
    assert!(text.contains("/dev/pps-seafuse-missing") && text.contains("cannot open"), "{text}");
}

#[test]
fn fetch_on_something_that_is_not_a_pps_device_fails_clearly() {
    // /dev/null opens fine but knows no PPS ioctl: the real ioctl runs and
    // the kernel answers ENOTTY.
    let device = PpsDevice::open(Path::new("/dev/null")).unwrap();
    let e = device.fetch(Duration::from_millis(10)).unwrap_err();
    let text = e.to_string();
    assert!(matches!(e, PpsError::Fetch { .. }), "{text}");
    assert!(text.contains("/dev/null") && text.contains("is this a PPS device?"), "{text}");

    let file = tempfile::NamedTempFile::new().unwrap();
    let device = PpsDevice::open(file.path()).unwrap();
    let text = device.fetch(Duration::from_millis(10)).unwrap_err().to_string();
    assert!(
        text.contains(&file.path().display().to_string()) && text.contains("PPS_FETCH"),
        "{text}"
    );
}

#[test]
fn the_fetch_thread_reports_a_missing_device_and_stops_on_shutdown() {
    let config =
        PpsConfig { name: "pps".into(), device: PathBuf::from("/dev/pps-seafuse-missing") };
    let source = PpsSource::new(&config);
    let stats = source.stats();
    let (tx, mut rx) = mpsc::channel(4);
    let (stop_tx, stop) = watch::channel(false);
    let thread = source.spawn(tx, stop).unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    while stats.snapshot_now().open_failures == 0 {
        assert!(Instant::now() < deadline, "no open attempt recorded");
        std::thread::sleep(Duration::from_millis(5));
    }
    let snap = stats.snapshot_now();
    assert!(!snap.connected);
    assert_eq!(snap.last_rx_age_s, None);
    assert!(snap.last_error.unwrap().contains("/dev/pps-seafuse-missing"));
    stop_tx.send(true).unwrap();
    let counts = thread.join().unwrap();
    assert_eq!(counts.accepted, 0);
    assert!(rx.try_recv().is_err());
}

#[test]
fn a_device_that_fails_fetch_is_closed_counted_and_retried() {
    let config = PpsConfig { name: "pps".into(), device: PathBuf::from("/dev/null") };
    let source = PpsSource::new(&config);
    let stats = source.stats();
    let (tx, _rx) = mpsc::channel(4);
    let (stop_tx, stop) = watch::channel(false);
    let thread = source.spawn(tx, stop).unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    while stats.snapshot_now().io_errors == 0 {
        assert!(Instant::now() < deadline, "no fetch error recorded");
        std::thread::sleep(Duration::from_millis(5));
    }
    let snap = stats.snapshot_now();
    assert!(snap.connects >= 1);
    assert!(snap.last_error.unwrap().contains("PPS_FETCH"));
    stop_tx.send(true).unwrap();
    thread.join().unwrap();
}

#[test]
fn the_raw_stream_variant_reports_retries_as_events() {
    use seafuse_drivers::transport::{SourceEvent, SourceMessage};
    let config = PpsConfig { name: "pps".into(), device: PathBuf::from("/dev/null") };
    let source = PpsSource::new(&config);
    let (tx, mut rx) = mpsc::channel(16);
    let (stop_tx, stop) = watch::channel(false);
    let thread = source.spawn_raw(tx, stop).unwrap();
    let mut events = Vec::new();
    while events.len() < 3 {
        match rx.blocking_recv() {
            Some(SourceMessage::Event(e)) => {
                assert_eq!(&*e.sensor, "pps");
                events.push(e.event);
            }
            other => panic!("unexpected {other:?}"),
        }
    }
    assert_eq!(events[0], SourceEvent::Connected { peer: "/dev/null".into() });
    assert!(
        matches!(&events[1], SourceEvent::Disconnected { reason } if reason.contains("PPS_FETCH"))
    );
    assert!(matches!(&events[2], SourceEvent::Reconnecting { attempt: 1, delay_ms: 500, .. }));
    stop_tx.send(true).unwrap();
    drop(rx);
    thread.join().unwrap();
}
