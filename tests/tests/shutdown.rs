//! The model off the ping path, and a stop that systemd does not have to
//! kill: the real `seafused` live, its model a FIFO that is never written
//! (a model read that does not end: a dying SD card, a stalled mount). The
//! sonar must be logged and processed meanwhile, the registration queue
//! fills, and SIGTERM must still give a finished log and exit 0 well inside
//! the unit's `TimeoutStopSec`.

use seafuse_sim::{Scenario, SensorId, Simulation};
use seafuse_tests::feed;
use std::io::Write;
use std::net::TcpListener;
use std::os::unix::ffi::OsStrExt;
use std::path::Path;
use std::time::{Duration, Instant};

/// The unit's `TimeoutStopSec`, in seconds.
fn timeout_stop_s() -> f64 {
    let unit = std::fs::read_to_string(seafuse_tests::repo_root().join("deploy/seafused.service"))
        .unwrap();
    unit.lines()
        .find_map(|l| l.strip_prefix("TimeoutStopSec="))
        .and_then(|v| v.trim().parse().ok())
        .expect("the unit sets TimeoutStopSec in seconds")
}

fn mkfifo(path: &Path) {
    let c = std::ffi::CString::new(path.as_os_str().as_bytes()).unwrap();
    // SAFETY: a valid NUL-terminated path; mkfifo touches no memory of ours.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
}

#[test]
fn sigterm_with_a_full_registration_queue_finishes_the_log_in_time() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("model.xyz");
    mkfifo(&model);
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let (mut master, slave) = serialport::TTYPort::pair().unwrap();
    let ins_path = serialport::SerialPort::name(&slave).unwrap();
    let extra = format!(
        "[registration]\nmodel = \"{}\"\n[registration.onboard]\nenabled = true\nqueue_swaths = 8\n",
        model.display()
    );
    let cfg = feed::config(dir.path(), &addr, Path::new(&ins_path), &extra);
    let mut child = feed::spawn_seafused(&cfg);
    let (mut sonar, _) = listener.accept().unwrap();

    let scenario = Scenario::from_toml(feed::NOMINAL, "nominal.toml").unwrap();
    let chunks = feed::chunks(&Simulation::new(scenario).unwrap(), 10.0);
    let mut sonar_bytes = 0u64;
    for (sensor, bytes) in &chunks {
        if *sensor == SensorId::Sonar {
            sonar.write_all(bytes).unwrap();
            sonar_bytes += bytes.len() as u64;
        } else {
            master.write_all(bytes).unwrap();
            std::thread::sleep(Duration::from_micros(300));
        }
    }
    master.flush().unwrap();

    // The model never arrives, yet pings become swaths and the tracker's
    // queue overflows (counted as dropped).
    let socket = dir.path().join("health.sock");
    let t = Instant::now();
    let (registration, coverage) = loop {
        let reg = feed::try_status(&socket).map(|_| {
            let a = feed::ask(&socket, b"{\"request\":\"registration\"}\n");
            let c = feed::ask(&socket, b"{\"request\":\"coverage\"}\n");
            (a["registration"].clone(), c["coverage"].clone())
        });
        if let Some((r, c)) = reg
            && r["dropped_swaths"].as_u64().unwrap_or(0) > 0
        {
            break (r, c);
        }
        assert!(t.elapsed() < Duration::from_secs(60), "the registration queue never filled");
        std::thread::sleep(Duration::from_millis(200));
    };
    eprintln!("before the stop: registration {registration}, coverage state {}", coverage["state"]);
    assert_eq!(registration["state"], "starting");
    assert_eq!(coverage["state"], "loading");

    let pid = child.id() as libc::pid_t;
    let stopped = Instant::now();
    // SAFETY: kill(2) with our own child's pid.
    unsafe { libc::kill(pid, libc::SIGTERM) };
    let limit = Duration::from_secs_f64(timeout_stop_s());
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if stopped.elapsed() > limit {
            let _ = child.kill();
            panic!("seafused still running {limit:?} after SIGTERM: systemd would kill it");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    eprintln!("SIGTERM to exit: {:.2} s", stopped.elapsed().as_secs_f64());
    assert!(status.success(), "{status}");
    assert!(!socket.exists() || std::os::unix::net::UnixStream::connect(&socket).is_err());

    let (raw, files) = feed::raw_bytes_in(&dir.path().join("log"));
    assert!(files.iter().all(|(_, finished)| *finished), "{files:?}");
    assert_eq!(raw.get("sonar").copied(), Some(sonar_bytes), "every sonar byte logged");
}
