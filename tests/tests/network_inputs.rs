//! The real `seafused` with a UDP navigation listener under a flood, from a
//! sender not on its `allow` list and from one that is, while the sonar
//! streams over TCP: no sonar byte may be lost, the stranger's datagrams
//! must be rejected and counted (never logged), and the listed sender's
//! excess dropped and counted at its own queue, never the sonar's.
//! Figures are printed, never asserted against the clock.

use seafuse_sim::live::{self, Pace};
use seafuse_tests::feed;
use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The listed sender's datagrams and the stranger's differ in length, so
/// the logged byte count tells whose were logged.
const LISTED: &[u8; 64] = b"$GPZDA,201530.00,04,07,2002,00,00*60\r\n$HEHDT,274.07,T*03\r\n......";
const STRANGER: &[u8; 100] = &[b'X'; 100];

/// Sends `payload` from `from` to `to` as fast as it can until `stop`.
fn flood(
    from: UdpSocket,
    to: std::net::SocketAddr,
    payload: &'static [u8],
    stop: Arc<AtomicBool>,
) -> u64 {
    let mut sent = 0;
    while !stop.load(Ordering::Relaxed) {
        for _ in 0..256 {
            if from.send_to(payload, to).is_ok() {
                sent += 1;
            }
        }
    }
    sent
}

fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// The UDP listener's datagrams received, dropped at its queue and rejected.
fn nav_counters(socket: &std::path::Path) -> [u64; 3] {
    let a = feed::ask(socket, b"{\"request\":\"sensors\"}\n");
    let nav = a["sensors"]
        .as_array()
        .and_then(|s| s.iter().find(|s| s["name"] == "nav_udp").cloned())
        .unwrap_or_else(|| panic!("no nav_udp in {a}"));
    let count = |k: &str| nav[k].as_u64().unwrap_or_else(|| panic!("no {k} in {nav}"));
    [count("messages"), count("dropped_chunks"), count("rejected_datagrams")]
}

#[test]
fn a_udp_flood_costs_the_sonar_nothing_and_strangers_are_counted_not_logged() {
    let dir = tempfile::tempdir().unwrap();
    let sim = Arc::new(feed::simulation(30.0, 15.0, 1));
    let feed_handle = live::start(
        sim,
        "127.0.0.1:0".parse().unwrap(),
        Pace::Speed(10.0),
        Some(Duration::from_secs(15)),
    )
    .unwrap();
    let ep = feed_handle.endpoints.clone();
    let listed = UdpSocket::bind("127.0.0.1:0").unwrap();
    let stranger = UdpSocket::bind("127.0.0.1:0").unwrap();
    let nav: std::net::SocketAddr = format!("127.0.0.1:{}", free_udp_port()).parse().unwrap();
    let extra = format!(
        "[[sensors.udp]]\nname = \"nav_udp\"\nbind = \"{nav}\"\nformat = \"nmea\"\nallow = [\"{}\"]\n",
        listed.local_addr().unwrap()
    );
    let cfg = feed::config(dir.path(), &ep.sonar.to_string(), &ep.ins, &extra);
    let socket = dir.path().join("health.sock");
    let mut child = feed::spawn_seafused(&cfg);
    let t = Instant::now();
    while feed::try_status(&socket).is_none() {
        assert!(t.elapsed() < Duration::from_secs(20), "health socket never answered");
        std::thread::sleep(Duration::from_millis(20));
    }

    let stop = Arc::new(AtomicBool::new(false));
    let floods: Vec<_> = [(listed, &LISTED[..]), (stranger, &STRANGER[..])]
        .into_iter()
        .map(|(from, payload)| {
            let stop = stop.clone();
            std::thread::spawn(move || flood(from, nav, payload, stop))
        })
        .collect();
    let report = feed_handle.join();
    stop.store(true, Ordering::Relaxed);
    let mut sent = floods.into_iter().map(|f| f.join().unwrap());
    let (listed_sent, stranger_sent) = (sent.next().unwrap(), sent.next().unwrap());
    assert_eq!(report.pings_unsent, 0, "the service was connected throughout: {report:?}");

    // Counters settle once the socket's buffer is read out.
    let mut last = nav_counters(&socket);
    let t = Instant::now();
    loop {
        std::thread::sleep(Duration::from_millis(2500));
        let now = nav_counters(&socket);
        if now == last {
            break;
        }
        assert!(t.elapsed() < Duration::from_secs(60), "nav counters never settled: {now:?}");
        last = now;
    }
    let [received, dropped, rejected] = last;

    // SAFETY: signalling our own child process.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let t = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(t.elapsed() < Duration::from_secs(30), "seafused did not exit");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status:?}");
    let (raw, files) = feed::raw_bytes_in(&dir.path().join("log"));
    assert!(files.iter().all(|(_, finished)| *finished), "{files:?}");
    let nav_logged = raw.get("nav_udp").copied().unwrap_or(0);
    eprintln!(
        "udp flood: listed sent {listed_sent}, received {received}, dropped at its queue \
         {dropped}, logged {} ({nav_logged} B); stranger sent {stranger_sent}, rejected \
         {rejected}; sonar {} B sent, {} B logged; {} pings",
        nav_logged / LISTED.len() as u64,
        report.sonar_bytes,
        raw.get("sonar").copied().unwrap_or(0),
        report.pings_sent,
    );
    assert_eq!(raw.get("sonar").copied(), Some(report.sonar_bytes), "every sonar byte logged raw");
    assert_eq!(raw.get("ins").copied(), Some(report.ins_bytes), "every INS byte logged raw");
    // The kernel may drop some of either flood before the service reads it.
    assert!(rejected > 0 && rejected <= stranger_sent, "{rejected} of {stranger_sent}");
    assert!(received > 0 && received <= listed_sent, "{received} of {listed_sent}");
    // Exactly the listed sender's delivered datagrams are in the log: none
    // of the stranger's, none of the dropped ones.
    assert_eq!(nav_logged, (received - dropped) * LISTED.len() as u64);
}
