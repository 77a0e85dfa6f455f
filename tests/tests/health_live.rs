//! The real `seafused` answering the operator: every request kind over its
//! Unix socket, bad and many clients, `seafuse health` exit codes, and the
//! systemd notifications on a real datagram socket.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::{UnixDatagram, UnixStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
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

/// The configuration `start` runs with: log in `dir/log`, socket `dir/health.sock`.
fn write_config(dir: &Path, extra: &str) -> (PathBuf, PathBuf) {
    let socket = dir.join("health.sock");
    let cfg = dir.join("seafused.toml");
    let text = format!(
        "[log]\ndir = \"{}\"\n[health]\nsocket = \"{}\"\n{extra}",
        dir.join("log").display(),
        socket.display()
    );
    std::fs::write(&cfg, text).unwrap();
    (cfg, socket)
}

/// Starts the service with `extra` config; `notify` sets NOTIFY_SOCKET.
fn start(dir: &Path, extra: &str, notify: Option<&Path>) -> Service {
    let (cfg, socket) = write_config(dir, extra);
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
    let a = ask(&svc.socket, b"{\"request\":\"status\"}\n");
    assert_eq!(a["ok"], true);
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
    assert_eq!(health_exit(&dir.path().join("nobody-here.sock")), Some(5));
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

/// `seafused args`, which must exit by itself within a minute: its status
/// and what it said on stderr.
fn run_to_exit(args: &[&std::ffi::OsStr], dir: &Path) -> (std::process::ExitStatus, String) {
    let err_path = dir.join(format!("stderr-{}.txt", std::process::id()));
    let err = std::fs::File::create(&err_path).unwrap();
    let mut child = Command::new(seafuse_tests::binary("seafused"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::from(err))
        .spawn()
        .unwrap();
    let status = wait_exit(&mut child, Duration::from_secs(60));
    (status, std::fs::read_to_string(&err_path).unwrap())
}

fn wait_exit(child: &mut Child, within: Duration) -> std::process::ExitStatus {
    let t = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if t.elapsed() > within {
            let _ = child.kill();
            panic!("seafused did not exit within {within:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn is_socket(path: &Path) -> bool {
    use std::os::unix::fs::FileTypeExt;
    std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_socket())
}

fn open_fds(pid: u32) -> usize {
    std::fs::read_dir(format!("/proc/{pid}/fd")).unwrap().count()
}

#[test]
fn a_socket_left_by_a_killed_service_is_replaced_and_a_file_is_not() {
    let dir = tempfile::tempdir().unwrap();
    let mut first = start(dir.path(), "", None);
    first.child.kill().unwrap();
    first.child.wait().unwrap();
    assert!(is_socket(&first.socket), "SIGKILL leaves the socket file behind");
    let second = start(dir.path(), "", None);
    assert_eq!(ask(&second.socket, b"{\"request\":\"status\"}\n")["ok"], true);
    drop(second);

    let dir = tempfile::tempdir().unwrap();
    let (cfg, socket) = write_config(dir.path(), "");
    std::fs::write(&socket, b"the surveyor's notes").unwrap();
    let (status, err) = run_to_exit(&["--config".as_ref(), cfg.as_os_str()], dir.path());
    assert!(!status.success(), "{err}");
    assert!(err.contains(&socket.display().to_string()) && err.contains("not a socket"), "{err}");
    assert_eq!(std::fs::read(&socket).unwrap(), b"the surveyor's notes");
}

#[test]
fn a_live_service_keeps_its_socket_from_a_second_service_and_a_replay() {
    let dir = tempfile::tempdir().unwrap();
    let svc = start(dir.path(), "", None);
    let (cfg, socket) = write_config(dir.path(), "");
    let elsewhere = dir.path().join("second");
    let (status, err) = run_to_exit(
        &["--config".as_ref(), cfg.as_os_str(), "--log-dir".as_ref(), elsewhere.as_os_str()],
        dir.path(),
    );
    assert!(!status.success(), "{err}");
    assert!(
        err.contains(&socket.display().to_string()) && err.contains("another running service"),
        "{err}"
    );
    // A replay asked to serve the socket fails the same way, before it
    // reads anything (the live log is still being written).
    let live_log = seafuse_log::log_files_in(&dir.path().join("log")).unwrap();
    let recording = live_log.first().cloned().unwrap_or_else(|| dir.path().join("none.mcap"));
    let (status, err) = run_to_exit(
        &[
            "--config".as_ref(),
            cfg.as_os_str(),
            "--replay".as_ref(),
            recording.as_os_str(),
            "--health-socket".as_ref(),
            "--log-dir".as_ref(),
            elsewhere.as_os_str(),
        ],
        dir.path(),
    );
    assert!(!status.success(), "{err}");
    assert!(err.contains("another running service"), "{err}");
    assert_eq!(ask(&svc.socket, b"{\"request\":\"status\"}\n")["ok"], true);
}

#[test]
fn sigterm_removes_the_socket_and_a_replay_serves_none_by_default() {
    let dir = tempfile::tempdir().unwrap();
    let mut svc = start(dir.path(), "", None);
    // SAFETY: signalling our own child process.
    unsafe { libc::kill(svc.child.id() as i32, libc::SIGTERM) };
    let status = wait_exit(&mut svc.child, Duration::from_secs(30));
    assert!(status.success(), "{status:?}");
    assert!(std::fs::symlink_metadata(&svc.socket).is_err(), "socket left after SIGTERM");

    let recording = seafuse_log::log_files_in(&dir.path().join("log")).unwrap();
    let recording = recording.first().expect("the service wrote a log");
    let (cfg, socket) = write_config(dir.path(), "");
    let again = dir.path().join("replayed");
    let (status, err) = run_to_exit(
        &[
            "--config".as_ref(),
            cfg.as_os_str(),
            "--replay".as_ref(),
            recording.as_os_str(),
            "--log-dir".as_ref(),
            again.as_os_str(),
        ],
        dir.path(),
    );
    assert!(status.success(), "{err}");
    assert!(!err.contains("health socket"), "{err}");
    assert!(std::fs::symlink_metadata(&socket).is_err(), "a replay made a socket");
}

#[test]
fn a_client_that_never_reads_is_dropped_and_others_are_answered() {
    let dir = tempfile::tempdir().unwrap();
    let svc = start(dir.path(), "", None);
    let mut hog = UnixStream::connect(&svc.socket).unwrap();
    let (done_tx, done) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let requests = b"{\"request\":\"sensors\"}\n".repeat(64);
        let mut sent = 0u64;
        // Until the service hangs up; its replies are never read.
        while hog.write_all(&requests).is_ok() {
            sent += 64;
        }
        let _ = done_tx.send(sent);
    });
    for _ in 0..5 {
        assert_eq!(ask(&svc.socket, b"{\"request\":\"status\"}\n")["ok"], true);
        std::thread::sleep(Duration::from_millis(200));
    }
    // Watchdog far beyond the 5 s write timeout.
    let sent = done.recv_timeout(Duration::from_secs(60)).expect("the hog was never dropped");
    eprintln!("health: a client that never read was dropped after {sent} requests");
    assert!(sent > 0);
    assert_eq!(ask(&svc.socket, b"{\"request\":\"status\"}\n")["ok"], true);
}

#[derive(Debug, Default)]
struct Outcomes {
    answered: usize,
    too_many: usize,
    closed: usize,
    hung: usize,
}

/// One connection attempt: a request, then whatever comes back.
fn attempt(socket: &Path) -> &'static str {
    let Ok(mut s) = UnixStream::connect(socket) else { return "closed" };
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    s.set_write_timeout(Some(Duration::from_secs(30))).unwrap();
    let _ = s.write_all(b"{\"request\":\"status\"}\n");
    let mut reply = String::new();
    match BufReader::new(s).read_line(&mut reply) {
        Err(e)
            if matches!(
                e.kind(),
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
            ) =>
        {
            "hung"
        }
        _ if reply.contains("too many clients") => "too_many",
        _ if reply.contains("\"ok\":true") => "answered",
        _ => "closed",
    }
}

#[test]
fn a_thousand_connections_at_once_cost_nothing_lasting() {
    let dir = tempfile::tempdir().unwrap();
    let svc = start(dir.path(), "", None);
    let pid = svc.child.id();
    let baseline = open_fds(pid);
    const N: usize = 1000;
    let start = Arc::new(std::sync::Barrier::new(N));
    let threads: Vec<_> = (0..N)
        .map(|_| {
            let (socket, start) = (svc.socket.clone(), start.clone());
            std::thread::spawn(move || {
                start.wait();
                attempt(&socket)
            })
        })
        .collect();
    let mut o = Outcomes::default();
    for t in threads {
        match t.join().unwrap() {
            "answered" => o.answered += 1,
            "too_many" => o.too_many += 1,
            "hung" => o.hung += 1,
            _ => o.closed += 1,
        }
    }
    eprintln!("health: {N} connections at once: {o:?}");
    assert_eq!(o.hung, 0, "{o:?}");
    assert!(o.answered >= 1 && o.answered + o.too_many + o.closed == N, "{o:?}");
    // Past the limit a client is told why, not just cut off.
    assert!(o.too_many > 0, "{o:?}");
    assert_eq!(ask(&svc.socket, b"{\"request\":\"status\"}\n")["ok"], true);
    let t = Instant::now();
    while open_fds(pid) > baseline {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "descriptors: {} now, {baseline} before",
            open_fds(pid)
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}
