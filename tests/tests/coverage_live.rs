//! The coverage grid live and in replay: the real `seafused`, configured
//! as `seafuse demo` configures it (the model, on-board registration),
//! fed the demo's survey live over TCP and a pty, with a log queue small
//! enough that processed entries are dropped. Coverage counts the swaths
//! where they arrive on the core task, not in the log's entries, so every
//! coverage grid the dive logged must be, byte for byte, the grid its
//! replay logs at the same time (the live run may miss the first ones,
//! due before it had read the model; a replay reads it first).

use seafuse_sim::{Scenario, SensorId, Simulation};
use seafuse_tests::feed;
use seafuse_tests::topic_messages as messages;
use std::io::Write;
use std::net::TcpListener;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

#[test]
fn a_dive_logs_the_coverage_grids_its_replay_does() {
    let dir = tempfile::tempdir().unwrap();
    let demo = seafuse_tests::run_demo("onboard_short.toml", &dir.path().join("demo"));
    let demo_config = std::fs::read_to_string(demo["config"].as_str().unwrap()).unwrap();
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let (mut master, slave) = serialport::TTYPort::pair().unwrap();
    let ins = serialport::SerialPort::name(&slave).unwrap();
    let live_log = dir.path().join("live");
    // The demo's configuration, fed live, with a 64 KiB log queue.
    let sensors = format!(
        "[sensors]\nudp = []\n[sensors.sonar]\nname = \"sonar\"\naddress = \"{addr}\"\n\
         [[sensors.serial]]\nname = \"ins\"\npath = \"{ins}\"\nbaud = 115200\nformat = \"nmea\"\n"
    );
    let mut config = demo_config.replacen("[sensors]\nserial = []\nudp = []\n", &sensors, 1);
    assert_ne!(config, demo_config, "the demo's configuration changed shape");
    let log_dir = demo["processed_log"].as_str().and_then(|p| Path::new(p).parent()).unwrap();
    config = config.replacen(
        &format!("dir = \"{}\"", log_dir.display()),
        &format!("dir = \"{}\"", live_log.display()),
        1,
    );
    config = config.replacen("queue_kib = ", "queue_kib = 64\n# was ", 1);
    // The feed runs faster than real time: the sensors' own clocks give
    // the 40 s of data time (and so the grids' 10 s cadence) the demo has.
    config = config.replacen("trust_sensor_clocks = false", "trust_sensor_clocks = true", 1);
    let socket = dir.path().join("health.sock");
    config = config.replacen(
        "socket = \"/nonexistent/demo.sock\"",
        &format!("socket = \"{}\"", socket.display()),
        1,
    );
    let cfg = dir.path().join("live.toml");
    std::fs::write(&cfg, &config).unwrap();
    let mut child = feed::spawn_seafused(&cfg);
    // Not a blocking accept: a service that fails to start fails the test.
    listener.set_nonblocking(true).unwrap();
    let t = Instant::now();
    let mut sonar = loop {
        match listener.accept() {
            Ok((s, _)) => break s,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                assert!(child.try_wait().unwrap().is_none(), "seafused exited");
                assert!(t.elapsed() < Duration::from_secs(30), "seafused did not connect");
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(e) => panic!("{e}"),
        }
    };
    sonar.set_nonblocking(false).unwrap();

    let text = std::fs::read_to_string(
        seafuse_fixtures::repo_root().join("sim/scenarios/onboard_short.toml"),
    )
    .unwrap();
    let sim = Simulation::new(Scenario::from_toml(&text, "onboard_short.toml").unwrap()).unwrap();
    for (sensor, bytes) in feed::chunks(&sim, 40.0) {
        if sensor == SensorId::Sonar {
            sonar.write_all(&bytes).unwrap();
        } else {
            master.write_all(&bytes).unwrap();
            // The pty's buffer is small: give it time to drain.
            std::thread::sleep(Duration::from_micros(300));
        }
    }
    master.flush().unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: signalling our own child process.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let t = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(t.elapsed() < Duration::from_secs(30), "seafused did not stop");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status:?}");

    let mut files = seafuse_log::log_files_in(&live_log).unwrap();
    assert_eq!(files.len(), 1, "{files:?}");
    let raw = files.remove(0);
    let again = dir.path().join("again");
    let out = Command::new(seafuse_tests::binary("seafused"))
        .arg("--config")
        .arg(&cfg)
        .arg("--replay")
        .arg(&raw)
        .arg("--log-dir")
        .arg(&again)
        .arg("--no-health-socket")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let topic = seafuse_log::COVERAGE_GRID_TOPIC;
    let (live, replayed) = (messages(&live_log, topic), messages(&again, topic));
    assert!(live.len() >= 3 && replayed.len() >= 4, "{} live, {}", live.len(), replayed.len());
    for (t, grid) in &live {
        let same = replayed.iter().find(|(u, _)| u == t);
        assert!(same.is_some_and(|(_, g)| g == grid), "the live grid at {t} is not the replay's");
    }
    // The small queue made the live log drop swaths: the grids did not
    // depend on them (this run: about 220 of 790 logged).
    let swaths = |d: &Path| messages(d, seafuse_log::SWATH_TOPIC).len();
    let (a, b) = (swaths(&live_log), swaths(&again));
    assert!(a < b, "the live log dropped no swath ({a} of {b}): the test proves nothing");
    // The last ones, after the model was read live, must all be there.
    assert_eq!(live.last().map(|m| m.0), replayed.last().map(|m| m.0));
}
