//! The live view of the real `seafused`: a Foxglove WebSocket viewer
//! connects while the simulator feeds the service, subscribes, and receives
//! the swaths the log holds, byte for byte, while another viewer that
//! subscribed to everything never reads; the service still logs every byte
//! it is sent while that viewer loses its own messages, a viewer past the
//! bound is told why, and the same server serves a replay, where a viewer
//! that joins late still gets the model logged once at start; a view whose
//! address is taken leaves the service running, and logging, without it.

use seafuse_log::{LogReader, SWATH_TOPIC};
use seafuse_sim::{Scenario, SensorId, Simulation};
use seafuse_tests::feed;
use seafuse_tests::viewer::{Incoming, Viewer};
use std::io::Write;
use std::net::TcpListener;
use std::path::Path;
use std::process::Child;
use std::time::{Duration, Instant};

/// Watchdog on every read: a view that hangs fails the test instead of hanging it.
const WATCHDOG: Duration = Duration::from_secs(30);

fn free_port() -> String {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().to_string()
}

fn view_config(addr: &str, max_clients: usize) -> String {
    format!(
        "[view]\nenabled = true\nlisten = \"{addr}\"\nmax_clients = {max_clients}\nclient_queue_messages = 16\n"
    )
}

fn connect(addr: &str) -> Viewer {
    let t = Instant::now();
    loop {
        match Viewer::connect(addr, WATCHDOG) {
            Ok(v) => return v,
            Err(e) if t.elapsed() > Duration::from_secs(10) => panic!("live view at {addr}: {e}"),
            Err(_) => std::thread::sleep(Duration::from_millis(50)),
        }
    }
}

fn receive_buffer(socket: &std::net::TcpStream, size: libc::c_int) {
    use std::os::fd::AsRawFd;
    // SAFETY: a valid socket and an int option of the size given.
    let rc = unsafe {
        libc::setsockopt(
            socket.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            (&raw const size).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    assert_eq!(rc, 0, "SO_RCVBUF: {}", std::io::Error::last_os_error());
}

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Logged swaths (log time, bytes) in the order the log holds them. Not
/// keyed by time: pings of one sonar cycle can share a timestamp.
fn logged_swaths(dir: &Path) -> Vec<(u64, Vec<u8>)> {
    let mut out = Vec::new();
    for f in seafuse_log::log_files_in(dir).unwrap() {
        for m in LogReader::open(&f).unwrap().with_topics([SWATH_TOPIC]) {
            let m = m.unwrap();
            out.push((m.log_time, m.data));
        }
    }
    out
}

/// Whether every swath received is one the log holds, in the log's order
/// (a viewer joins late, and may lose messages when slow, but never sees
/// one twice, out of order, or different from the file).
fn in_log_order(received: &[(u64, Vec<u8>)], logged: &[(u64, Vec<u8>)]) -> Result<(), String> {
    let mut rest = logged.iter();
    for (i, r) in received.iter().enumerate() {
        if !rest.any(|l| l == r) {
            return Err(format!("received swath {i} at {} is not next in the log", r.0));
        }
    }
    Ok(())
}

/// Reads swaths (subscription 0) until the viewer has `n` or the stream ends.
fn read_swaths(v: &mut Viewer, n: usize) -> Vec<(u64, Vec<u8>)> {
    let mut got = Vec::new();
    while got.len() < n {
        match v.read() {
            Ok(Incoming::Data { subscription, log_time_ns, payload }) => {
                assert_eq!(v.subscriptions[&subscription], SWATH_TOPIC);
                got.push((log_time_ns, payload));
            }
            Ok(Incoming::Text(t)) => assert_ne!(t["op"], "status", "{t}"),
            Err(_) => break,
        }
    }
    got
}

#[test]
fn a_viewer_watches_swaths_live_while_a_stalled_one_holds_nobody_up() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = Scenario::from_toml(feed::NOMINAL, "nominal.toml").unwrap();
    let chunks = feed::chunks(&Simulation::new(scenario).unwrap(), 20.0);
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let sonar_addr = listener.local_addr().unwrap().to_string();
    let (mut master, slave) = serialport::TTYPort::pair().unwrap();
    let ins_path = serialport::SerialPort::name(&slave).unwrap();
    let view = free_port();
    let cfg = feed::config(dir.path(), &sonar_addr, Path::new(&ins_path), &view_config(&view, 2));
    let mut child = Killed(feed::spawn_seafused(&cfg));
    let (mut sonar, _) = listener.accept().unwrap();

    // Connected before the first byte: channels are advertised as they appear.
    let mut stalled = connect(&view);
    // A small receive buffer, so what it does not read backs up to the
    // server within the feed instead of vanishing into loopback's megabytes
    // (not below a few of loopback's 64 KiB segments, or reading it at the
    // end crawls at the zero-window probe's pace).
    receive_buffer(stalled.socket(), 256 * 1024);
    assert_eq!(stalled.server_info["op"], "serverInfo");
    assert_eq!(stalled.server_info["capabilities"], serde_json::json!([]), "read-only");
    let mut watcher = connect(&view);
    // A third viewer is past `max_clients`: told so (its first message is
    // that status, not `serverInfo`), then closed.
    let mut third = connect(&view);
    let refused = &third.server_info;
    assert!(refused["op"] == "status" && refused["level"] == 2, "{refused}");
    assert!(third.read().is_err(), "the third viewer is closed");

    let feeder = std::thread::spawn(move || {
        let mut sonar_bytes = 0;
        for (sensor, bytes) in &chunks {
            if *sensor == SensorId::Sonar {
                sonar.write_all(bytes).unwrap();
                sonar_bytes += bytes.len();
            } else {
                master.write_all(bytes).unwrap();
                // Paced like a real INS line; the pty's buffer is small.
                std::thread::sleep(Duration::from_micros(300));
            }
        }
        master.flush().unwrap();
        (sonar_bytes, sonar, master, slave)
    });

    // The stalled viewer asks for everything, the raw sonar too, and then
    // never reads again: its socket buffers fill within the feed.
    stalled.subscribe(&["/raw/sonar", SWATH_TOPIC], WATCHDOG).unwrap();
    stalled.subscribe_all().unwrap();
    watcher.subscribe(&[SWATH_TOPIC], WATCHDOG).unwrap();
    let swath_channel = &watcher.channels[SWATH_TOPIC];
    assert_eq!(swath_channel["schemaName"], "foxglove.PointCloud");
    assert_eq!(swath_channel["encoding"], "json");
    let schema: serde_json::Value =
        serde_json::from_str(swath_channel["schema"].as_str().unwrap()).unwrap();
    assert!(schema["properties"]["point_stride"].is_object(), "{schema}");
    let received = read_swaths(&mut watcher, 100);
    // The view's counters in the health answer, published every second:
    // a loaded machine may take a few periods to show both viewers.
    let ask = || feed::ask(&dir.path().join("health.sock"), b"{\"request\":\"view\"}\n");
    let mut health = ask();
    for _ in 0..20 {
        let v = &health["view"];
        if v["clients"].as_u64() == Some(2) && v["sent"].as_u64().unwrap_or(0) >= 100 {
            break;
        }
        std::thread::sleep(Duration::from_millis(500));
        health = ask();
    }
    let counts = &health["view"];
    assert_eq!((counts["clients"].as_u64(), counts["max_clients"].as_u64()), (Some(2), Some(2)));
    assert!(counts["sent"].as_u64().unwrap_or(0) >= 100, "{health}");

    // The feed went through at its pace although one viewer reads nothing.
    let (sonar_bytes, _sonar, _master, _slave) = feeder.join().unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: signalling our own child process.
    unsafe { libc::kill(child.0.id() as i32, libc::SIGTERM) };
    let t = Instant::now();
    let status = loop {
        if let Some(s) = child.0.try_wait().unwrap() {
            break s;
        }
        assert!(t.elapsed() < WATCHDOG, "seafused did not stop");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status:?}");
    let (raw, _) = feed::raw_bytes_in(&dir.path().join("log"));
    assert_eq!(raw.get("sonar"), Some(&(sonar_bytes as u64)), "every sonar byte logged");

    // What the viewer saw is what the log holds.
    let logged = logged_swaths(&dir.path().join("log"));
    assert_eq!(received.len(), 100, "swaths received live ({} logged)", logged.len());
    if let Err(e) = in_log_order(&received, &logged) {
        panic!("{e} ({} logged)", logged.len());
    }
    for (_, payload) in &received {
        let cloud: serde_json::Value = serde_json::from_slice(payload).unwrap();
        let frame = cloud["frame_id"].as_str().unwrap_or_default();
        assert!(frame.starts_with("utm_"), "swath in frame {frame:?}");
    }

    // The stalled viewer reads at last what the sockets held for it: fewer
    // swaths than the log (it lost its own, the service did not wait for
    // it; the raw sonar it asked for is megabytes more than the buffers
    // between), and those it has are the log's.
    let mut stalled_swaths = Vec::new();
    while let Ok(m) = stalled.read() {
        if let Incoming::Data { subscription, log_time_ns, payload } = m
            && stalled.subscriptions.get(&subscription).map(String::as_str) == Some(SWATH_TOPIC)
        {
            stalled_swaths.push((log_time_ns, payload));
        }
    }
    assert!(stalled_swaths.len() < logged.len(), "{} of {}", stalled_swaths.len(), logged.len());
    if let Err(e) = in_log_order(&stalled_swaths, &logged) {
        panic!("the stalled viewer: {e}");
    }
}

#[test]
fn the_same_view_serves_a_replay() {
    let dir = tempfile::tempdir().unwrap();
    let demo = seafuse_tests::run_demo("nominal.toml", &dir.path().join("demo"));
    let log = demo["raw_log"].as_str().map(std::path::PathBuf::from).unwrap_or_else(|| {
        panic!("no raw log in the demo's answer: {demo}");
    });
    let view = free_port();
    // The demo's own configuration, so the replay reproduces its processed log.
    let mut config =
        seafuse_config::Config::load(Path::new(demo["config"].as_str().unwrap())).unwrap();
    config.view.enabled = true;
    config.view.listen = view.clone();
    let cfg = dir.path().join("replay.toml");
    std::fs::write(&cfg, config.to_toml_string().unwrap()).unwrap();
    let child = std::process::Command::new(seafuse_tests::binary("seafused"))
        .arg("--config")
        .arg(&cfg)
        .arg("--replay")
        .arg(&log)
        .args(["--speed", "1"])
        .arg("--log-dir")
        .arg(dir.path().join("replayed"))
        .stderr(std::process::Stdio::inherit())
        .spawn()
        .unwrap();
    let _child = Killed(child);
    let mut watcher = connect(&view);
    watcher.subscribe(&[SWATH_TOPIC], WATCHDOG).unwrap();
    let received = read_swaths(&mut watcher, 20);
    assert_eq!(received.len(), 20);
    let processed = std::path::PathBuf::from(demo["processed_log"].as_str().unwrap());
    let logged = logged_swaths(processed.parent().unwrap());
    if let Err(e) = in_log_order(&received, &logged) {
        panic!("replayed: {e} ({} in the demo's processed log)", logged.len());
    }

    // A viewer that joins long after the model was logged still gets it,
    // and its frame, once each and equal to the log's: the view keeps them.
    let mut late = connect(&view);
    let kept = [seafuse_log::MODEL_TOPIC, seafuse_log::MODEL_TF_TOPIC];
    late.subscribe(&kept, WATCHDOG).unwrap();
    let mut got = std::collections::BTreeMap::new();
    while got.len() < kept.len() {
        match late.read() {
            Ok(Incoming::Data { subscription, payload, .. }) => {
                let topic = late.subscriptions[&subscription].clone();
                if kept.contains(&topic.as_str()) {
                    assert!(got.insert(topic, payload).is_none(), "sent twice");
                }
            }
            Ok(Incoming::Text(t)) => assert_ne!(t["op"], "status", "{t}"),
            Err(e) => panic!("late viewer: {e}; got {:?}", got.keys().collect::<Vec<_>>()),
        }
    }
    for topic in kept {
        let mut logged = Vec::new();
        for f in seafuse_log::log_files_in(processed.parent().unwrap()).unwrap() {
            for m in LogReader::open(&f).unwrap().with_topics([topic]) {
                logged.push(m.unwrap().data);
            }
        }
        assert_eq!(logged.len(), 1, "{topic} logged once");
        assert!(got[topic] == logged[0], "{topic}: the view's differs from the log's");
    }

    // The view's address is taken (by the replay above): a second run goes
    // on without its view rather than without its log, as a vehicle whose
    // tether is unplugged at start must.
    let second = dir.path().join("without_view");
    let out = std::process::Command::new(seafuse_tests::binary("seafused"))
        .arg("--config")
        .arg(&cfg)
        .arg("--replay")
        .arg(&log)
        .arg("--log-dir")
        .arg(&second)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("live view off") && stderr.contains(&view), "{stderr}");
    assert_eq!(logged_swaths(&second).len(), logged.len());
}
