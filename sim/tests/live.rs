//! The live feed: a TCP sonar and a pseudo-terminal INS, as a daemon sees them.

mod common;

use std::io::Read;
use std::sync::Arc;
use std::time::Duration;

use seafuse_drivers::RxTime;
use seafuse_drivers::nmea::{NmeaDecoder, Sentence};
use seafuse_drivers::s7k::{Decoded, Flavour, S7kDecoder, StreamMode};
use seafuse_sim::live::{Pace, start};
use seafuse_sim::{Fault, Simulation};

#[test]
fn a_client_receives_every_ping_and_fix_and_sees_the_disconnect() {
    let mut s = common::short(2.0);
    s.faults.push(Fault::SonarDisconnect { at_s: 1.0, duration_s: 0.3 });
    let sim = Arc::new(Simulation::new(s).unwrap());
    let feed = start(
        Arc::clone(&sim),
        "127.0.0.1:0".parse().unwrap(),
        Pace::Speed(4.0),
        Some(Duration::from_secs(10)),
    )
    .unwrap();
    let ep = feed.endpoints.clone();
    let mut serial = serialport::new(ep.ins.to_string_lossy(), 115_200)
        .timeout(Duration::from_millis(50))
        .open_native()
        .unwrap();
    let serial_thread = std::thread::spawn(move || {
        let mut bytes = Vec::new();
        let mut buf = [0u8; 4096];
        let mut idle = 0;
        while idle < 40 {
            match serial.read(&mut buf) {
                Ok(n) if n > 0 => {
                    bytes.extend_from_slice(&buf[..n]);
                    idle = 0;
                }
                _ => idle += 1,
            }
        }
        bytes
    });
    // Connect, read until the sonar hangs up, reconnect, read to the end.
    let mut sonar = Vec::new();
    let mut connections = 0;
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    while std::time::Instant::now() < deadline && connections < 2 {
        let Ok(mut c) = std::net::TcpStream::connect(ep.sonar) else {
            std::thread::sleep(Duration::from_millis(20));
            continue;
        };
        c.set_read_timeout(Some(Duration::from_millis(1500))).unwrap();
        let mut got = 0;
        let mut buf = [0u8; 65536];
        loop {
            match c.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    got += n;
                    sonar.extend_from_slice(&buf[..n]);
                }
            }
        }
        if got > 0 {
            connections += 1;
        }
    }
    let report = feed.join();
    let ins = serial_thread.join().unwrap();

    let mut dec = S7kDecoder::with_mode(Flavour::Auto, StreamMode::Network);
    let mut records = 0u64;
    let mut sink = |d: Decoded<'_>| {
        if let Decoded::Record { .. } = d {
            records += 1;
        }
    };
    dec.push(&sonar, &mut sink);
    dec.finish(&mut sink);
    assert_eq!(records, 3 * report.pings_sent, "{report:?}");
    assert_eq!(report.sonar_connections, 2, "{report:?}");
    // 0.3 s of disconnect = 6 pings the sonar made and nobody got (truth
    // counts them lost); every other ping reached the client.
    assert_eq!(sim.pings_lost(), 6);
    // A ping made between the hang-up and the client's reconnect is lost too.
    assert!(report.pings_unsent <= 2, "{report:?}");
    assert_eq!(report.pings_sent + report.pings_unsent, sim.ping_count() as u64, "{report:?}");

    let mut nd = NmeaDecoder::new();
    let mut recs = Vec::new();
    nd.feed(&ins, RxTime { mono_ns: 0, utc_ns: 0 }, &mut recs);
    nd.finish(&mut recs);
    let gga = recs.iter().filter(|r| matches!(r.sentence, Sentence::Gga(_))).count();
    assert_eq!(gga, sim.ins().len());
    assert_eq!(report.ins_bytes_lost, 0);
    assert_eq!(ins.len() as u64, report.ins_bytes);
}
