//! The service under faults it must survive, run in-process through
//! `service::run_with` so the log storage and the CAN socket can be
//! swapped for ones that fail on cue; everything else is real: the sonar
//! over loopback TCP, the health socket, systemd's notification socket.
//!
//! - A log disk that stalls (a hung USB or NFS disk): raw data is never
//!   dropped, so the core waits on the log thread and the watchdog must
//!   stop while STATUS goes on; once the disk moves again, so do the pings.
//! - A disk that fills up (ENOSPC through the real writer): logging stops
//!   with a loud health error, the pipeline keeps processing, and logging
//!   resumes into a new file once space is back.
//! - A CAN bus (a `SOCK_SEQPACKET` socketpair carrying `can_frame`s, as
//!   this machine has no CAN): every frame logged raw, the bus in health.

use seafuse_tests::feed;

use seafuse_config::{CanConfig, Config, SonarTcpConfig};
use seafuse_core::health::HealthShared;
use seafuse_log::{DirStorage, NewFile, Storage};
use seafuse_service::notify::Notifier;
use seafuse_service::{Extensions, Mode, run_with};
use seafuse_sim::SensorId;
use std::io::{self, Write};
use std::net::TcpListener;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// Sonar pings from the simulator, as 7k network frames.
fn pings() -> Vec<Vec<u8>> {
    let sim = feed::simulation(20.0, 40.0, 4);
    feed::chunks(&sim, 6.0)
        .into_iter()
        .filter(|(s, _)| *s == SensorId::Sonar)
        .map(|(_, b)| b)
        .collect()
}

/// A sonar that streams `pings` round and round to whoever connects.
struct Sonar {
    addr: String,
    stop: Arc<AtomicBool>,
    sent: Arc<AtomicU64>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Sonar {
    fn start(pings: Vec<Vec<u8>>, period: Duration) -> Sonar {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap().to_string();
        let stop = Arc::new(AtomicBool::new(false));
        let sent = Arc::new(AtomicU64::new(0));
        let (stop2, sent2) = (stop.clone(), sent.clone());
        let thread = std::thread::spawn(move || {
            let (mut s, _) = listener.accept().unwrap();
            s.set_write_timeout(Some(Duration::from_millis(100))).unwrap();
            for ping in pings.iter().cycle() {
                // Stops between pings only, so `sent` counts every byte written.
                if stop2.load(Ordering::Relaxed) {
                    break;
                }
                let mut rest = &ping[..];
                while !rest.is_empty() {
                    match s.write(rest) {
                        Ok(n) => rest = &rest[n..],
                        Err(e)
                            if matches!(
                                e.kind(),
                                io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                            ) => {}
                        Err(e) => panic!("sonar write: {e}"),
                    }
                }
                sent2.fetch_add(1, Ordering::Relaxed);
                std::thread::sleep(period);
            }
            let _ = s.shutdown(std::net::Shutdown::Both);
        });
        Sonar { addr, stop, sent, thread: Some(thread) }
    }

    fn stop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.join().unwrap();
        }
    }
}

fn config(dir: &Path, sonar: &str) -> Config {
    let mut c = Config::default();
    c.vehicle.name = "test".into();
    c.log.dir = dir.join("log");
    c.log.flush_period_s = 0.1;
    c.log.chunk_size_kib = 64;
    c.log.min_free_mib = 0;
    c.log.queue_kib = 256;
    c.log.retry_period_s = 0.2;
    c.health.socket = dir.join("health.sock");
    c.georef.utm_zone = 33;
    c.sensors.sonar =
        Some(SonarTcpConfig { name: "sonar".into(), address: sonar.into(), ..Default::default() });
    c
}

struct Running {
    runtime: tokio::runtime::Runtime,
    stop: tokio::sync::watch::Sender<bool>,
    task:
        tokio::task::JoinHandle<Result<seafuse_service::RunReport, seafuse_service::ServiceError>>,
    socket: PathBuf,
}

fn start(config: Config, ext: Extensions) -> Running {
    let runtime =
        tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let (stop, stop_rx) = tokio::sync::watch::channel(false);
    let socket = config.health.socket.clone();
    let task = runtime.spawn(run_with(config, Mode::Live, stop_rx, true, ext));
    let t = Instant::now();
    while feed::try_status(&socket).is_none() {
        assert!(t.elapsed() < Duration::from_secs(10), "health socket never answered");
        std::thread::sleep(Duration::from_millis(20));
    }
    Running { runtime, stop, task, socket }
}

impl Running {
    fn finish(self) -> seafuse_service::RunReport {
        self.stop.send(true).unwrap();
        let task = self.task;
        self.runtime
            .block_on(async { tokio::time::timeout(Duration::from_secs(20), task).await })
            .expect("service did not stop within 20 s")
            .unwrap()
            .unwrap()
    }

    fn status(&self) -> serde_json::Value {
        feed::ask(&self.socket, b"{\"request\":\"status\"}\n")
    }

    fn log(&self) -> serde_json::Value {
        feed::ask(&self.socket, b"{\"request\":\"log\"}\n")["log"].clone()
    }

    fn pings(&self) -> u64 {
        self.status()["pipeline"]["pings"].as_u64().unwrap()
    }
}

/// Polls `f` every 50 ms until it holds or `within` passes.
fn wait_until(within: Duration, what: &str, mut f: impl FnMut() -> bool) {
    let t = Instant::now();
    while !f() {
        assert!(t.elapsed() < within, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

// ------------------------------------------------------------------ stall

/// A disk whose writes block while the gate is shut.
#[derive(Clone, Default)]
struct Gate(Arc<(Mutex<bool>, Condvar)>);

impl Gate {
    fn set_shut(&self, shut: bool) {
        *self.0.0.lock().unwrap() = shut;
        self.0.1.notify_all();
    }
    fn wait_open(&self) {
        let mut shut = self.0.0.lock().unwrap();
        while *shut {
            shut = self.0.1.wait(shut).unwrap();
        }
    }
}

struct StallingStorage {
    inner: DirStorage,
    gate: Gate,
}

struct GatedWriter {
    inner: Box<dyn Write + Send>,
    gate: Gate,
}

impl Write for GatedWriter {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.gate.wait_open();
        self.inner.write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.gate.wait_open();
        self.inner.flush()
    }
}

impl Storage for StallingStorage {
    fn create(&mut self, name: &str) -> io::Result<NewFile> {
        let f = self.inner.create(name)?;
        let gate = self.gate.clone();
        Ok(NewFile {
            path: f.path,
            writer: Box::new(GatedWriter { inner: f.writer, gate }),
            sync: f.sync,
        })
    }
    fn free_bytes(&self) -> Option<u64> {
        self.inner.free_bytes()
    }
}

/// Datagrams received on the notification socket during `window`.
fn notifications(systemd: &UnixDatagram, window: Duration) -> Vec<String> {
    let mut seen = Vec::new();
    let mut buf = [0u8; 4096];
    let t = Instant::now();
    while t.elapsed() < window {
        if let Ok(n) = systemd.recv(&mut buf) {
            seen.push(String::from_utf8_lossy(&buf[..n]).into_owned());
        }
    }
    seen
}

fn watchdogs(seen: &[String]) -> usize {
    seen.iter().filter(|m| *m == "WATCHDOG=1").count()
}

#[test]
fn a_stalled_log_disk_stops_the_watchdog_and_a_moving_one_feeds_it() {
    let dir = tempfile::tempdir().unwrap();
    let notify = dir.path().join("notify.sock");
    let systemd = UnixDatagram::bind(&notify).unwrap();
    systemd.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    let mut sonar = Sonar::start(pings(), Duration::from_millis(10));
    let gate = Gate::default();
    let storage = StallingStorage {
        inner: DirStorage::new(&dir.path().join("log")).unwrap(),
        gate: gate.clone(),
    };
    let ext = Extensions {
        storage: Some(Box::new(storage)),
        notifier: Some(Notifier::to_path(&notify).unwrap()),
        watchdog_period: Some(Duration::from_millis(200)),
        ..Default::default()
    };
    let svc = start(config(dir.path(), &sonar.addr), ext);

    // Healthy: READY, STATUS and a steady WATCHDOG.
    let seen = notifications(&systemd, Duration::from_millis(1500));
    assert!(seen.iter().any(|m| m == "READY=1"), "{seen:?}");
    assert!(seen.iter().any(|m| m.starts_with("STATUS=")), "{seen:?}");
    assert!(watchdogs(&seen) >= 5, "a healthy pipeline pings the watchdog: {seen:?}");
    assert!(svc.pings() > 0, "pings are flowing");

    // The disk hangs: the log thread blocks in write(), its queue fills,
    // and the core, which never drops raw data, waits.
    gate.set_shut(true);
    let _settle = notifications(&systemd, Duration::from_millis(1500));
    let pings_before = svc.pings();
    let stalled = notifications(&systemd, Duration::from_millis(1500));
    assert_eq!(
        watchdogs(&stalled),
        0,
        "a stalled pipeline must not feed the watchdog: {stalled:?}"
    );
    assert!(
        stalled.iter().any(|m| m.starts_with("STATUS=")),
        "the health task is alive and still reports: {stalled:?}"
    );
    assert_eq!(svc.pings(), pings_before, "the core is really blocked");
    let log = svc.log();
    assert!(log["queued_kib"].as_u64().unwrap() > 0, "{log}");
    assert_eq!(log["state"], "stalled", "{log}");
    let status = svc.status();
    assert_eq!(status["state"], "failed", "{status}");
    assert!(status["reasons"].to_string().contains("disk not responding"), "{status}");

    // The disk comes back: everything queued is written, pings resume.
    gate.set_shut(false);
    let resumed = notifications(&systemd, Duration::from_millis(1500));
    assert!(watchdogs(&resumed) >= 2, "{resumed:?}");
    assert!(svc.pings() > pings_before);
    assert_eq!(svc.log()["state"], "ok");

    sonar.stop();
    let sent = sonar.sent.load(Ordering::Relaxed);
    let ping_bytes: u64 = {
        let p = pings();
        p.iter().cycle().take(sent as usize).map(|b| b.len() as u64).sum()
    };
    // Stop only once the service has read all that was sent (bytes still
    // in the socket at SIGTERM were never received).
    wait_until(Duration::from_secs(20), "the service to read every byte", || {
        let s = feed::ask(&svc.socket, b"{\"request\":\"sensors\"}\n");
        s["sensors"][0]["bytes"].as_u64() == Some(ping_bytes)
    });
    let report = svc.finish();
    assert!(report.log_error.is_none(), "{:?}", report.log_error);
    let (raw, files) = feed::raw_bytes_in(&dir.path().join("log"));
    assert!(files.iter().all(|(_, finished)| *finished), "{files:?}");
    assert_eq!(
        raw.get("sonar").copied().unwrap_or(0),
        ping_bytes,
        "no raw byte lost across the stall"
    );
}

// ------------------------------------------------------------- full disk

/// A disk of `capacity` bytes: a write past it is cut short, then ENOSPC.
#[derive(Clone)]
struct Quota {
    used: Arc<AtomicU64>,
    capacity: Arc<AtomicU64>,
}

struct QuotaStorage {
    inner: DirStorage,
    quota: Quota,
}

struct QuotaWriter {
    inner: Box<dyn Write + Send>,
    quota: Quota,
}

impl Write for QuotaWriter {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let used = self.quota.used.load(Ordering::SeqCst);
        let room = self.quota.capacity.load(Ordering::SeqCst).saturating_sub(used);
        if room == 0 && !buf.is_empty() {
            return Err(io::Error::from_raw_os_error(libc::ENOSPC));
        }
        let n = self.inner.write(&buf[..buf.len().min(room as usize)])?;
        self.quota.used.fetch_add(n as u64, Ordering::SeqCst);
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

impl Storage for QuotaStorage {
    fn create(&mut self, name: &str) -> io::Result<NewFile> {
        let f = self.inner.create(name)?;
        let quota = self.quota.clone();
        Ok(NewFile {
            path: f.path,
            writer: Box::new(QuotaWriter { inner: f.writer, quota }),
            sync: f.sync,
        })
    }
    fn free_bytes(&self) -> Option<u64> {
        let q = &self.quota;
        Some(q.capacity.load(Ordering::SeqCst).saturating_sub(q.used.load(Ordering::SeqCst)))
    }
}

#[test]
fn a_full_disk_stops_logging_loudly_the_pipeline_goes_on_and_logging_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let mut sonar = Sonar::start(pings(), Duration::from_millis(5));
    let quota = Quota { used: Arc::default(), capacity: Arc::new(AtomicU64::new(1 << 20)) };
    let storage = QuotaStorage {
        inner: DirStorage::new(&dir.path().join("log")).unwrap(),
        quota: quota.clone(),
    };
    let ext = Extensions { storage: Some(Box::new(storage)), ..Default::default() };
    let svc = start(config(dir.path(), &sonar.addr), ext);

    // 1 MiB fills within a second or two of sonar data.
    wait_until(Duration::from_secs(20), "the log to fail", || svc.log()["state"] == "failed");
    let status = svc.status();
    assert_eq!(status["state"], "failed", "{status}");
    let reasons = status["reasons"].to_string();
    assert!(reasons.contains("log failed") && reasons.contains("No space left"), "{reasons}");
    let log = svc.log();
    assert!(log["failures"].as_u64().unwrap() >= 1, "{log}");

    // The rest keeps running.
    let before = svc.pings();
    wait_until(Duration::from_secs(20), "pings while the log is down", || {
        svc.pings() > before + 50
    });
    let lost = svc.log()["lost_messages"].as_u64().unwrap();
    assert!(lost > 0, "messages offered to a failed log are counted");

    // Space is freed: the writer retries and starts a new file.
    quota.capacity.store(1 << 30, Ordering::SeqCst);
    wait_until(Duration::from_secs(20), "logging to resume", || svc.log()["state"] == "ok");
    let log = svc.log();
    assert!(log["files"].as_u64().unwrap() >= 2, "{log}");
    assert!(log["last_error"].as_str().unwrap().contains("No space left"), "{log}");
    let resumed_at = svc.log()["messages"].as_u64().unwrap();
    wait_until(Duration::from_secs(20), "messages in the new file", || {
        svc.log()["messages"].as_u64().unwrap() > resumed_at + 50
    });
    assert_eq!(svc.status()["state"], "ok");

    sonar.stop();
    let report = svc.finish();
    assert!(
        report.log_error.is_none(),
        "recovered logging finishes cleanly: {:?}",
        report.log_error
    );
    assert!(report.log_last_error.unwrap().contains("No space left"));
    let (raw, files) = feed::raw_bytes_in(&dir.path().join("log"));
    assert!(files.len() >= 2, "{files:?}");
    let last = files.last().unwrap();
    assert!(last.1, "the file after the retry is finished: {files:?}");
    assert!(raw.get("sonar").copied().unwrap_or(0) > 1 << 20, "{raw:?}");
}

// -------------------------------------------------------------------- CAN

fn seqpacket_pair() -> (std::os::fd::OwnedFd, std::os::fd::OwnedFd) {
    use std::os::fd::FromRawFd;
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
    assert_eq!(rc, 0, "socketpair: {}", io::Error::last_os_error());
    // SAFETY: both fds were just created and are owned by nobody else.
    unsafe {
        (std::os::fd::OwnedFd::from_raw_fd(fds[0]), std::os::fd::OwnedFd::from_raw_fd(fds[1]))
    }
}

#[test]
fn can_frames_are_logged_raw_and_the_bus_shows_in_health() {
    use seafuse_drivers::can::{CanFrame, CanFrameSocket};
    let dir = tempfile::tempdir().unwrap();
    let mut config = config(dir.path(), "127.0.0.1:9");
    config.sensors.sonar = None;
    config.sensors.can = Some(CanConfig {
        name: "can".into(),
        interface: "can0".into(),
        signals: vec![seafuse_config::CanSignalConfig {
            name: "depth".into(),
            id: 0x120,
            extended: false,
            start_byte: 0,
            length: 4,
            scale: 0.001,
            offset: 0.0,
            unit: "m".into(),
            signed: false,
            endianness: seafuse_config::Endianness::Little,
        }],
        ..Default::default()
    });
    let (ours, bus) = seqpacket_pair();
    let ours = Arc::new(Mutex::new(Some(ours)));
    let opener: seafuse_drivers::can::CanOpener = Box::new(move || {
        let fd = ours.lock().unwrap().take().ok_or_else(|| io::Error::other("bus gone"))?;
        Ok((CanFrameSocket::from_fd(fd)?, "socketpair".to_string()))
    });
    let shared = HealthShared::default();
    shared.set("acoustic_link", serde_json::json!({"cells": 3}));
    let ext = Extensions { can_opener: Some(opener), health: shared, ..Default::default() };
    let svc = start(config, ext);
    let mut bus = std::fs::File::from(bus);
    let frames: Vec<[u8; 16]> = (0..40u32)
        .map(|i| {
            let id = if i % 4 == 3 { 0x7FF } else { 0x120 };
            CanFrame::data_frame(id, false, &(i * 1000).to_le_bytes()).unwrap().to_wire()
        })
        .collect();
    for f in &frames {
        bus.write_all(f).unwrap(); // one write, one record
    }
    wait_until(Duration::from_secs(10), "the CAN frames in health", || {
        let s = feed::ask(&svc.socket, b"{\"request\":\"sensors\"}\n");
        s["sensors"].as_array().unwrap().iter().any(|x| {
            x["name"] == "can" && x["connected"] == true && x["bytes"].as_u64() == Some(40 * 16)
        })
    });
    // A worker's own answer is a request kind of its own.
    let a = feed::ask(&svc.socket, b"{\"request\":\"acoustic_link\"}\n");
    assert_eq!(a["ok"], true, "{a}");
    assert_eq!(a["acoustic_link"]["cells"], 3);
    let report = svc.finish();
    assert!(report.log_error.is_none());
    let (raw, _) = feed::raw_bytes_in(&dir.path().join("log"));
    assert_eq!(raw.get("can"), Some(&(40 * 16)), "every CAN frame logged raw");
    // Health snapshots are in the log too, on /health.
    let (_, files) = feed::raw_bytes_in(&dir.path().join("log"));
    let mut snapshots = 0;
    for m in seafuse_log::LogReader::open(&files[0].0).unwrap() {
        let m = m.unwrap();
        if m.topic() == seafuse_service::HEALTH_TOPIC {
            let s: seafuse_core::health::HealthSnapshot = serde_json::from_slice(&m.data).unwrap();
            assert!(s.sensors.iter().any(|x| x.name == "can"));
            snapshots += 1;
        }
    }
    assert!(snapshots >= 1, "no /health snapshot in the log");
    drop(bus);
}

// ------------------------------------------------- a real full file system

/// A tmpfs mounted for the test, unmounted when dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    /// None where this process may not mount (not root, no CAP_SYS_ADMIN).
    fn mount(at: &Path, size: &str) -> Option<Tmpfs> {
        std::fs::create_dir_all(at).unwrap();
        let ok = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(at)
            .stderr(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Tmpfs(at.to_path_buf()))
    }

    fn resize(&self, size: &str) {
        let ok = std::process::Command::new("mount")
            .args(["-o", &format!("remount,size={size}")])
            .arg(&self.0)
            .status()
            .unwrap();
        assert!(ok.success());
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

/// The real `seafused` logging onto a 2 MiB tmpfs: the kernel's ENOSPC, not
/// an injected one, through the real directory storage and statvfs.
#[test]
fn a_real_full_file_system_stops_logging_and_growing_it_resumes_logging() {
    let dir = tempfile::tempdir().unwrap();
    let log_dir = dir.path().join("log");
    let Some(fs) = Tmpfs::mount(&log_dir, "2m") else {
        eprintln!("SKIPPING: cannot mount a tmpfs here (the injected-ENOSPC test covers the path)");
        return;
    };
    let mut sonar = Sonar::start(pings(), Duration::from_millis(5));
    let socket = dir.path().join("health.sock");
    let cfg = dir.path().join("seafused.toml");
    std::fs::write(
        &cfg,
        format!(
            "[log]\ndir = \"{}\"\nflush_period_s = 0.1\nchunk_size_kib = 64\nmin_free_mib = 0\n\
             retry_period_s = 0.2\n[health]\nsocket = \"{}\"\n[georef]\nutm_zone = 33\n\
             [sensors.sonar]\nname = \"sonar\"\naddress = \"{}\"\n",
            log_dir.display(),
            socket.display(),
            sonar.addr
        ),
    )
    .unwrap();
    let mut child = std::process::Command::new(seafuse_tests::binary("seafused"))
        .arg("--config")
        .arg(&cfg)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let log = || {
        feed::try_status(&socket)
            .map(|_| feed::ask(&socket, b"{\"request\":\"log\"}\n")["log"].clone())
    };
    let pings =
        || feed::try_status(&socket).and_then(|s| s["pipeline"]["pings"].as_u64()).unwrap_or(0);
    wait_until(Duration::from_secs(30), "the tmpfs to fill", || {
        log().is_some_and(|l| l["state"] == "failed")
    });
    let l = log().unwrap();
    assert!(l["error"].as_str().unwrap().contains("No space left on device"), "{l}");
    let status = feed::try_status(&socket).unwrap();
    assert_eq!(status["state"], "failed", "{status}");
    // The operator's view: loud, and a non-zero exit for scripts.
    let out = std::process::Command::new(seafuse_tests::binary("seafuse"))
        .args(["health", "--socket"])
        .arg(&socket)
        .output()
        .unwrap();
    let table = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{table}");
    assert!(table.contains("ERROR") && table.contains("No space left on device"), "{table}");
    let before = pings();
    wait_until(Duration::from_secs(20), "pings while the disk is full", || pings() > before + 50);

    fs.resize("64m");
    wait_until(Duration::from_secs(20), "logging to resume", || {
        log().is_some_and(|l| l["state"] == "ok")
    });
    let resumed = log().unwrap()["messages"].as_u64().unwrap();
    wait_until(Duration::from_secs(20), "messages after the retry", || {
        log().is_some_and(|l| l["messages"].as_u64().unwrap() > resumed + 50)
    });
    sonar.stop();
    // SAFETY: signalling our own child process.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let t = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(t.elapsed() < Duration::from_secs(20), "seafused did not exit");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "logging had recovered, so the exit is clean: {status:?}");
    let (raw, files) = feed::raw_bytes_in(&log_dir);
    assert!(files.len() >= 2, "{files:?}");
    assert!(files.last().unwrap().1, "the file after the retry is finished: {files:?}");
    assert!(raw.get("sonar").copied().unwrap_or(0) > 1 << 20, "{raw:?}");
    drop(fs);
}
