//! The real `seafused` answering the operator: every request kind over its
//! Unix socket, bad and many clients, `seafuse health` exit codes, and the
//! systemd notifications on a real datagram socket.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::{UnixDatagram, UnixStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Service {
    child: Child,
    socket: PathBuf,
}

impl Drop for Service {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts the service with `extra` config; `notify` sets NOTIFY_SOCKET.
fn start(dir: &Path, extra: &str, notify: Option<&Path>) -> Service {
    let socket = dir.join("health.sock");
    let cfg = dir.join("seafused.toml");
    let text = format!(
        "[log]\ndir = \"{}\"\n[health]\nsocket = \"{}\"\n{extra}",
        dir.join("log").display(),
        socket.display()
    );
    std::fs::write(&cfg, text).unwrap();
    let mut cmd = Command::new(seafuse_tests::binary("seafused"));
    cmd.arg("--config").arg(&cfg).stdout(Stdio::null()).stderr(Stdio::null());
    if let Some(n) = notify {
        cmd.env("NOTIFY_SOCKET", n).env("WATCHDOG_USEC", "400000");
    }
    let child = cmd.spawn().unwrap();
    let t = Instant::now();
    while UnixStream::connect(&socket).is_err() {
        assert!(t.elapsed() < Duration::from_secs(10), "health socket never appeared");
        std::thread::sleep(Duration::from_millis(20));
    }
    // The first snapshot is published within one health period.
    std::thread::sleep(Duration::from_millis(700));
    Service { child, socket }
}

fn ask(socket: &Path, line: &[u8]) -> serde_json::Value {
    let mut s = UnixStream::connect(socket).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    s.write_all(line).unwrap();
    let mut reply = String::new();
    BufReader::new(s).read_line(&mut reply).unwrap();
    serde_json::from_str(&reply).unwrap()
}

fn health_exit(socket: &Path) -> Option<i32> {
    Command::new(seafuse_tests::binary("seafuse"))
        .args(["health", "--socket"])
        .arg(socket)
        .output()
        .unwrap()
        .status
        .code()
}

#[test]
fn answers_every_request_and_survives_bad_and_many_clients() {
    let dir = tempfile::tempdir().unwrap();
    let svc = start(dir.path(), "", None);
    for r in ["status", "sensors", "time", "filters", "registration", "log"] {
        let a = ask(&svc.socket, format!("{{\"request\":\"{r}\"}}\n").as_bytes());
        assert_eq!(a["ok"], true, "{r}: {a}");
    }
    let a = ask(&svc.socket, b"{\"request\":\"selfdestruct\"}\n");
    assert_eq!(a["ok"], false);
    let a = ask(&svc.socket, b"not json\n");
    assert_eq!(a["ok"], false);
    let a = ask(&svc.socket, &[b'{'; 10_000]);
    assert_eq!(a["ok"], false);

    // A client that connects and says nothing holds nobody up.
    let _silent = UnixStream::connect(&svc.socket).unwrap();
    // Hundreds at once.
    let clients: Vec<_> = (0..300)
        .map(|_| {
            let socket = svc.socket.clone();
            std::thread::spawn(move || ask(&socket, b"{\"request\":\"status\"}\n"))
        })
        .collect();
    let mut answered = 0;
    for c in clients {
        let a = c.join().unwrap();
        answered += usize::from(a["ok"] == true);
    }
    assert_eq!(answered, 300);
}

#[test]
fn seafuse_health_exit_codes() {
    let dir = tempfile::tempdir().unwrap();
    {
        let svc = start(dir.path(), "", None);
        assert_eq!(
            health_exit(&svc.socket),
            Some(0),
            "idle service with nothing configured is healthy"
        );
    }
    let dir = tempfile::tempdir().unwrap();
    {
        // A configured navigation sensor that never sends: degraded.
        let extra = "[[sensors.udp]]\nname = \"nav\"\nbind = \"127.0.0.1:0\"\nformat = \"nmea\"\n";
        let svc = start(dir.path(), extra, None);
        assert_eq!(health_exit(&svc.socket), Some(1));
        let a = ask(&svc.socket, b"{\"request\":\"status\"}\n");
        assert_eq!(a["state"], "degraded", "{a}");
    }
    assert_eq!(health_exit(&dir.path().join("nobody-here.sock")), Some(2));
}

#[test]
fn notifies_systemd_ready_status_and_watchdog() {
    let dir = tempfile::tempdir().unwrap();
    let notify = dir.path().join("notify.sock");
    let systemd = UnixDatagram::bind(&notify).unwrap();
    systemd.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let _svc = start(dir.path(), "", Some(&notify));
    let mut seen = Vec::new();
    let t = Instant::now();
    let mut buf = [0u8; 4096];
    while t.elapsed() < Duration::from_secs(5) {
        let Ok(n) = systemd.recv(&mut buf) else { break };
        seen.push(String::from_utf8_lossy(&buf[..n]).into_owned());
        let has = |p: &str| seen.iter().any(|m| m.starts_with(p));
        if has("READY=1")
            && has("STATUS=")
            && seen.iter().filter(|m| *m == "WATCHDOG=1").count() >= 2
        {
            break;
        }
    }
    assert!(seen.iter().any(|m| m == "READY=1"), "{seen:?}");
    assert!(seen.iter().any(|m| m.starts_with("STATUS=")), "{seen:?}");
    assert!(seen.iter().filter(|m| *m == "WATCHDOG=1").count() >= 2, "{seen:?}");
}
