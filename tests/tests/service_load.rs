//! The real `seafused` fed at ten times the MB2250's top rate (512 beams at
//! 30 pings/s, fed at 300 pings/s by the simulator's live feed over
//! loopback TCP and a pty) while operator clients, malformed, oversized,
//! slow, hung and flooding ones, and a crowd of hundreds beyond the
//! service's client limit use the health socket. No raw byte may be lost, every ping must be processed, and the
//! clients must get their answers. Rates and latencies are printed, never
//! asserted against the clock (`cargo bench -p seafuse-tests --bench
//! service_load` measures them over 30 s).

use seafuse_tests::feed;

use seafuse_sim::live::{self, Pace};
use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Steady clients; with the hung, malformed, flooding, slow and oversized
/// ones they stay within the service's 16 clients.
const STEADY_CLIENTS: usize = 6;
const HUNG_CLIENTS: usize = 4;
/// One-shot clients at once, far past the limit: each is answered or told
/// "too many clients", none waits.
const CROWD: usize = 300;

#[derive(Default)]
struct Tally {
    ok: AtomicU64,
    refused: AtomicU64,
    other: AtomicU64,
}

/// A client that asks `status` every 200 ms on one connection, and
/// reconnects when the service ends it (connections live at most a minute).
fn steady(socket: PathBuf, stop: Arc<AtomicBool>, tally: Arc<Tally>) {
    while !stop.load(Ordering::Relaxed) {
        let s = UnixStream::connect(&socket).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
        let mut w = s.try_clone().unwrap();
        let mut r = BufReader::new(s);
        let mut line = String::new();
        while !stop.load(Ordering::Relaxed) {
            line.clear();
            if w.write_all(b"{\"request\":\"status\"}\n").is_err()
                || r.read_line(&mut line).unwrap() == 0
            {
                break;
            }
            let v: serde_json::Value = serde_json::from_str(&line).unwrap();
            if v["ok"] == true {
                tally.ok.fetch_add(1, Ordering::Relaxed);
            } else if v["error"] == "too many clients" {
                tally.refused.fetch_add(1, Ordering::Relaxed);
                return;
            } else {
                tally.other.fetch_add(1, Ordering::Relaxed);
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

/// One connection, one request: `true` if answered, `false` if told the
/// service is full; anything else fails the test.
fn one_shot(socket: &Path) -> bool {
    let mut s = UnixStream::connect(socket).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let _ = s.write_all(b"{\"request\":\"status\"}\n");
    let mut line = String::new();
    BufReader::new(s).read_line(&mut line).unwrap();
    let v: serde_json::Value = serde_json::from_str(&line).unwrap();
    assert!(v["ok"] == true || v["error"] == "too many clients", "{line}");
    v["ok"] == true
}

/// Garbage lines, each of which must get an error answer.
fn malformed(socket: PathBuf, stop: Arc<AtomicBool>) -> u64 {
    let s = UnixStream::connect(&socket).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let mut w = s.try_clone().unwrap();
    let mut r = BufReader::new(s);
    let bad: [&[u8]; 4] =
        [b"not json\n", b"{\"request\":\"reboot\"}\n", b"[1,2,3]\n", b"{\"request\":5}\n"];
    let mut errors = 0;
    let mut line = String::new();
    for b in bad.iter().cycle() {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        w.write_all(b).unwrap();
        line.clear();
        r.read_line(&mut line).unwrap();
        let v: serde_json::Value = serde_json::from_str(&line).unwrap();
        assert_eq!(v["ok"], false, "{line}");
        errors += 1;
        std::thread::sleep(Duration::from_millis(20));
    }
    errors
}

/// Writes requests as fast as it can and never reads an answer.
fn flood(socket: PathBuf, stop: Arc<AtomicBool>) -> u64 {
    let mut s = UnixStream::connect(&socket).unwrap();
    s.set_nonblocking(true).unwrap();
    let mut written = 0u64;
    while !stop.load(Ordering::Relaxed) {
        match s.write(b"{\"request\":\"sensors\"}\n{\"request\":\"log\"}\n") {
            Ok(n) => written += n as u64,
            Err(_) => std::thread::sleep(Duration::from_millis(1)),
        }
    }
    written
}

/// One request, a byte every 10 ms.
fn slow(socket: &Path) -> serde_json::Value {
    let s = UnixStream::connect(socket).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let mut w = s.try_clone().unwrap();
    for b in b"{\"request\":\"filters\"}\n" {
        w.write_all(&[*b]).unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut line = String::new();
    BufReader::new(s).read_line(&mut line).unwrap();
    serde_json::from_str(&line).unwrap()
}

/// 1 MiB without a newline: an error answer, then the server hangs up.
fn oversized(socket: &Path) -> String {
    let mut s = UnixStream::connect(socket).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let big = vec![b'x'; 1 << 20];
    // The server stops reading after its limit; the rest may be refused.
    let _ = s.write_all(&big);
    let mut reply = String::new();
    let _ = s.read_to_string(&mut reply);
    reply
}

#[test]
fn ten_times_the_sonar_rate_loses_no_raw_byte_while_hundreds_of_clients_ask() {
    let dir = tempfile::tempdir().unwrap();
    // 30 pings/s of 512 beams; two 15 m lines each way: ~40 s of survey.
    let sim = Arc::new(feed::simulation(30.0, 15.0, 1));
    let feed_handle = live::start(
        sim,
        "127.0.0.1:0".parse().unwrap(),
        Pace::Speed(10.0),
        Some(Duration::from_secs(30)),
    )
    .unwrap();
    let ep = feed_handle.endpoints.clone();
    let cfg = feed::config(dir.path(), &ep.sonar.to_string(), &ep.ins, "");
    let socket = dir.path().join("health.sock");
    let mut child = feed::spawn_seafused(&cfg);
    let t = Instant::now();
    while feed::try_status(&socket).is_none() {
        assert!(t.elapsed() < Duration::from_secs(20), "health socket never answered");
        std::thread::sleep(Duration::from_millis(20));
    }
    // The feed starts once the service has connected to the sonar port.
    let t_feed = Instant::now();

    let stop = Arc::new(AtomicBool::new(false));
    let tally = Arc::new(Tally::default());
    let steady: Vec<_> = (0..STEADY_CLIENTS)
        .map(|_| {
            let (s, st, ta) = (socket.clone(), stop.clone(), tally.clone());
            std::thread::spawn(move || steady(s, st, ta))
        })
        .collect();
    let malformed = {
        let (s, st) = (socket.clone(), stop.clone());
        std::thread::spawn(move || malformed(s, st))
    };
    let flood = {
        let (s, st) = (socket.clone(), stop.clone());
        std::thread::spawn(move || flood(s, st))
    };
    let hung: Vec<UnixStream> =
        (0..HUNG_CLIENTS).map(|_| UnixStream::connect(&socket).unwrap()).collect();

    // While the feed runs: a slow and an oversized client, and the
    // service's own counters sampled.
    let slow_answer = slow(&socket);
    assert_eq!(slow_answer["ok"], true, "{slow_answer}");
    let big = oversized(&socket);
    assert!(big.contains("\"ok\":false") && big.contains("longer than"), "{big}");
    let crowd: Vec<_> = (0..CROWD)
        .map(|_| {
            let s = socket.clone();
            std::thread::spawn(move || one_shot(&s))
        })
        .collect();
    let crowd_answered = crowd.into_iter().map(|c| c.join().unwrap()).filter(|a| *a).count();

    let report = feed_handle.join();
    let feed_s = t_feed.elapsed().as_secs_f64();
    let at_feed_end = feed::ask(&socket, b"{\"request\":\"status\"}\n");
    let processed_at_end = at_feed_end["pipeline"]["pings"].as_u64().unwrap();
    assert_eq!(report.pings_unsent, 0, "the service was connected throughout: {report:?}");
    assert!(report.pings_sent > 500, "{report:?}");

    // Every ping fed is processed (the service catches up within moments).
    let t = Instant::now();
    let mut last = serde_json::Value::Null;
    while t.elapsed() < Duration::from_secs(60) {
        last = feed::ask(&socket, b"{\"request\":\"status\"}\n");
        if last["pipeline"]["pings"].as_u64() >= Some(report.pings_sent) {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let pipeline = &last["pipeline"];
    assert_eq!(pipeline["pings"].as_u64(), Some(report.pings_sent), "{last}");
    stop.store(true, Ordering::Relaxed);
    for s in steady {
        s.join().unwrap();
    }
    let malformed_errors = malformed.join().unwrap();
    let flooded = flood.join().unwrap();
    drop(hung);
    let answered = tally.ok.load(Ordering::Relaxed);
    eprintln!(
        "load: {} pings ({} MB sonar) fed in {feed_s:.1} s = {:.0} pings/s; processed {processed_at_end} \
         by the feed's end; latency p50 {} ms p99 {} ms; dropped processed {}; \
         health: {answered} answers to {STEADY_CLIENTS} clients, {} refused, {malformed_errors} \
         malformed answered, {flooded} B flooded, {crowd_answered} of a crowd of {CROWD} answered",
        report.pings_sent,
        report.sonar_bytes / 1_000_000,
        report.pings_sent as f64 / feed_s,
        pipeline["latency_p50_ms"],
        pipeline["latency_p99_ms"],
        pipeline["dropped_processed"],
        tally.refused.load(Ordering::Relaxed),
    );
    // Keeping pace: by the time the feed ended, the pipeline (by its own
    // count) had processed most of what was fed, not a growing backlog.
    assert!(
        processed_at_end * 2 >= report.pings_sent,
        "backlog: {processed_at_end} of {} pings processed when the feed ended",
        report.pings_sent
    );
    assert_eq!(tally.other.load(Ordering::Relaxed), 0);
    assert_eq!(tally.refused.load(Ordering::Relaxed), 0, "the steady clients are within the limit");
    assert!(answered >= STEADY_CLIENTS as u64, "every client answered at least once");
    assert!(malformed_errors > 0);

    // SIGTERM: a finished file holding every raw byte the feed delivered.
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
    assert_eq!(raw.get("sonar").copied(), Some(report.sonar_bytes), "every sonar byte logged raw");
    assert_eq!(raw.get("ins").copied(), Some(report.ins_bytes), "every INS byte logged raw");
}
