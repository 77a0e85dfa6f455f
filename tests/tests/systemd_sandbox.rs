//! The sandbox of `deploy/seafused.service` against what the service really
//! does on a dive: the real `seafused`, live (sonar over TCP, INS over a
//! pseudo-terminal, on-board registration against a photogrammetry model,
//! the health socket asked, then SIGTERM), run under `strace -f`, and every
//! system call, written path and socket family it used checked against the
//! unit's own settings:
//!
//! - `SystemCallFilter=` lines parsed from the unit, groups expanded by
//!   `systemd-analyze syscall-filter` (see `seafuse_tests::unit_filter`). A
//!   call the filter denies without an errno would kill the service with
//!   SIGSYS: the test fails. A call denied *with* an errno
//!   (`SystemCallErrorNumber=`, `name:errno`) is allowed only if listed in
//!   [`REFUSALS_HANDLED`] with the code that carries on after the refusal.
//! - Paths changed (opened for writing, created, removed, renamed,
//!   re-permissioned, Unix sockets bound) only under the configured log
//!   directory and the health socket's directory, which stand for the
//!   unit's `StateDirectory=`/`ReadWritePaths=` and `RuntimeDirectory=`
//!   under `ProtectSystem=strict`; devices opened only those configured or
//!   the pseudo devices `DevicePolicy=closed` keeps.
//! - Socket families only those in `RestrictAddressFamilies=`; no mapping
//!   `MemoryDenyWriteExecute=` refuses; no namespace `RestrictNamespaces=`
//!   refuses.
//!
//! What strace cannot show (user, capabilities, the device cgroup) stays
//! with `systemd-analyze verify`/`security` in `systemd_unit.rs`. CI
//! installs strace and systemd; elsewhere a missing tool skips the test.

use seafuse_sim::{Scenario, SensorId, Simulation};
use seafuse_tests::unit_filter::{SyscallFilter, Verdict, address_families, unit_settings};
use seafuse_tests::{feed, repo_root, strace};
use std::collections::BTreeSet;
use std::io::Write;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Calls the unit refuses with an errno, each with the code path that
/// tolerates the refusal (reviewed by hand: add one only with that code).
const REFUSALS_HANDLED: &[(&str, &str)] = &[];

/// Seconds of the nominal survey fed: long enough to pass over the wreck.
const FEED_S: f64 = 30.0;

/// Pseudo devices `DevicePolicy=closed` leaves open.
const PSEUDO_DEVICES: [&str; 5] =
    ["/dev/null", "/dev/zero", "/dev/full", "/dev/random", "/dev/urandom"];

fn tools_available() -> bool {
    let missing = ["strace", "systemd-analyze"]
        .iter()
        .filter(|t| Command::new(t).arg("--version").output().is_err())
        .map(|t| t.to_string())
        .collect::<Vec<_>>();
    if !missing.is_empty() {
        assert!(std::env::var_os("CI").is_none(), "CI must install {missing:?}");
        eprintln!("skipped: {missing:?} not installed");
    }
    missing.is_empty()
}

/// The first `seconds` of the sonar's and the INS's bytes with the host
/// time each arrives at, in arrival order.
fn paced_chunks(sim: &Simulation, seconds: f64) -> Vec<(SensorId, i64, Vec<u8>)> {
    let mut wire = seafuse_sim::wire::Wire::new();
    let end = sim.start_utc_ns + (seconds * 1e9) as i64;
    let mut out = Vec::new();
    for sample in sim.samples() {
        let Some(chunk) = wire.encode(&sample) else { continue };
        if chunk.host_ns > end {
            break;
        }
        if matches!(chunk.sensor, SensorId::Sonar | SensorId::Ins) {
            out.push((chunk.sensor, chunk.host_ns, chunk.bytes));
        }
    }
    out
}

/// The nominal survey's photogrammetry model written to `dir`, and the
/// `[registration]` configuration that tracks against it early.
fn registration_config(sim: &Simulation, dir: &Path) -> String {
    let pg = seafuse_sim::photogrammetry::generate(&sim.scenario, &sim.world, &sim.grid);
    let model = dir.join("models/wreck.ply");
    std::fs::create_dir_all(model.parent().unwrap()).unwrap();
    pg.write_ply(&model).unwrap();
    let m: Vec<String> =
        pg.local_to_utm_rows().iter().flatten().map(|v| format!("{v:?}")).collect();
    format!(
        "[registration]\nmodel = \"{}\"\n[registration.placement]\nmatrix = [{}]\n\
         [registration.onboard]\nmin_overlap_soundings = 1500\nmin_correspondences = 500\n",
        model.display(),
        m.join(", ")
    )
}

/// The first `key` holding a number anywhere in `v`.
fn number(v: &serde_json::Value, key: &str) -> Option<u64> {
    match v {
        serde_json::Value::Object(m) => m
            .get(key)
            .and_then(serde_json::Value::as_u64)
            .or_else(|| m.values().find_map(|v| number(v, key))),
        serde_json::Value::Array(a) => a.iter().find_map(|v| number(v, key)),
        _ => None,
    }
}

fn wait_exit(child: &mut Child, within: Duration) -> std::process::ExitStatus {
    let t = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        assert!(t.elapsed() < within, "seafused did not exit within {within:?}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn accept(listener: &TcpListener, child: &mut Child) -> std::net::TcpStream {
    listener.set_nonblocking(true).unwrap();
    let t = Instant::now();
    loop {
        match listener.accept() {
            Ok((s, _)) => {
                s.set_nonblocking(false).unwrap();
                return s;
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
            Err(e) => panic!("accept: {e}"),
        }
        assert!(child.try_wait().unwrap().is_none(), "seafused exited before connecting");
        assert!(t.elapsed() < Duration::from_secs(60), "seafused never connected to the sonar");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// strace and the service it runs, both killed if the test panics: a
/// killed strace alone would leave the service running detached.
struct Tracing {
    strace: Child,
    trace: PathBuf,
}

impl Tracing {
    /// The service's pid: strace's first line is its execve.
    fn service_pid(&self) -> Option<i32> {
        let trace = std::fs::read_to_string(&self.trace).ok()?;
        trace.split_whitespace().next()?.parse().ok()
    }
}

impl Drop for Tracing {
    fn drop(&mut self) {
        if let (Ok(None), Some(pid)) = (self.strace.try_wait(), self.service_pid()) {
            // SAFETY: signalling the service this test started.
            unsafe { libc::kill(pid, libc::SIGKILL) };
        }
        let _ = self.strace.kill();
        let _ = self.strace.wait();
    }
}

/// What a traced dive did.
struct Traced {
    trace: String,
    cwd: PathBuf,
    writable: Vec<PathBuf>,
    devices: Vec<PathBuf>,
}

fn traced_dive(dir: &Path) -> Traced {
    let scenario = Scenario::from_toml(feed::NOMINAL, "nominal.toml").unwrap();
    let sim = Simulation::new(scenario).unwrap();
    let chunks = paced_chunks(&sim, FEED_S);
    let extra = registration_config(&sim, dir);

    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let (mut master, slave) = serialport::TTYPort::pair().unwrap();
    let ins = PathBuf::from(serialport::SerialPort::name(&slave).unwrap());
    let cfg = feed::config(dir, &addr, &ins, &extra);
    let socket = dir.join("run/health.sock");
    // An empty working directory: a relative path written would land here
    // and be caught (systemd starts the service in `/`, read-only).
    let cwd = dir.join("cwd");
    std::fs::create_dir_all(&cwd).unwrap();
    let trace_path = dir.join("strace.out");
    let strace = Command::new("strace")
        .args(["-f", "-qq", "-y", "-s", "4096", "-o"])
        .arg(&trace_path)
        .arg(seafuse_tests::binary("seafused"))
        .arg("--config")
        .arg(&cfg)
        .arg("--socket")
        .arg(&socket)
        .current_dir(&cwd)
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let mut tracing = Tracing { strace, trace: trace_path.clone() };
    let mut sonar = accept(&listener, &mut tracing.strace);
    eprintln!("sonar connected; feeding {FEED_S} s of data at its own pace");
    // At the data's own pace: the service stamps with host receive times,
    // so a burst would put every ping at one instant and nowhere near the model.
    let start = Instant::now();
    let first = chunks.first().map_or(0, |c| c.1);
    for (sensor, host_ns, bytes) in &chunks {
        let due = Duration::from_nanos(u64::try_from(host_ns - first).unwrap_or(0));
        if let Some(wait) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
        if *sensor == SensorId::Sonar {
            sonar.write_all(bytes).unwrap();
        } else {
            master.write_all(bytes).unwrap();
        }
    }
    master.flush().unwrap();
    eprintln!("fed; waiting for a registration attempt");
    // strace slows every call: give the pipeline and the tracker time.
    let t = Instant::now();
    let registration = loop {
        let r = feed::try_status(&socket)
            .map(|_| feed::ask(&socket, b"{\"request\":\"registration\"}\n"));
        let attempted = ["accepted_updates", "rejected_updates", "correspondences"]
            .iter()
            .any(|k| r.as_ref().and_then(|r| number(r, k)).is_some_and(|n| n > 0));
        if attempted {
            break r.unwrap_or_default();
        }
        assert!(t.elapsed() < Duration::from_secs(180), "no registration attempt: {r:?}");
        std::thread::sleep(Duration::from_millis(500));
    };
    eprintln!("registration: {registration}");
    let status = feed::ask(&socket, b"{\"request\":\"status\"}\n");
    assert_eq!(status["ok"], true, "{status}");

    let pid = tracing.service_pid().unwrap();
    let peak = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let peak = peak.lines().find(|l| l.starts_with("VmHWM")).unwrap_or("VmHWM unknown");
    eprintln!("seafused peak memory under strace: {peak}");
    // SAFETY: signalling the service this test started.
    unsafe { libc::kill(pid, libc::SIGTERM) };
    let exit = wait_exit(&mut tracing.strace, Duration::from_secs(120));
    assert!(exit.success(), "seafused under strace: {exit:?}");
    drop(slave);
    let trace = std::fs::read_to_string(&trace_path).unwrap();
    Traced { trace, cwd, writable: vec![dir.join("log"), dir.join("run")], devices: vec![ins] }
}

#[test]
fn a_live_dive_stays_inside_the_units_sandbox() {
    if !tools_available() {
        return;
    }
    let unit = std::fs::read_to_string(repo_root().join("deploy/seafused.service")).unwrap();
    let settings = unit_settings(&unit);
    let filter = SyscallFilter::from_unit(&settings);
    let dir = tempfile::tempdir().unwrap();
    let run = traced_dive(dir.path());
    let calls = strace::calls(&run.trace);
    assert!(calls.len() > 1000, "a dive makes more calls than {}", calls.len());
    let mut problems = Vec::new();

    let names: BTreeSet<&str> = calls.iter().map(|c| c.name.as_str()).collect();
    eprintln!("{} distinct system calls: {names:?}", names.len());
    for name in &names {
        let first =
            calls.iter().find(|c| c.name == *name).map(strace::Call::line).unwrap_or_default();
        match filter.verdict(name) {
            Verdict::Allowed => {}
            Verdict::Killed => problems.push(format!("{name}: SystemCallFilter= kills with SIGSYS; first: {first}")),
            Verdict::Refused(errno) => match REFUSALS_HANDLED.iter().find(|(n, _)| n == name) {
                Some((_, how)) => eprintln!("refused with {errno}, handled: {name} ({how})"),
                None => problems.push(format!(
                    "{name}: refused with {errno}; no handling recorded in REFUSALS_HANDLED; first: {first}"
                )),
            },
        }
    }

    // The checks below see what they check: the worker's setpriority
    // (issue 23), the log file and the socket made, the sonar's TCP socket.
    assert!(names.contains("setpriority"), "the registration worker never ran");
    let changed = strace::changed_paths(&calls, &run.cwd);
    let made =
        |call: &str, under: &Path| changed.iter().any(|(c, p)| c == call && p.starts_with(under));
    assert!(made("openat", &run.writable[0]) && made("bind", &run.writable[1]), "{changed:?}");
    let families: BTreeSet<String> =
        strace::socket_families(&calls).into_iter().map(|f| f.0).collect();
    assert!(families.contains("AF_INET") && families.contains("AF_UNIX"), "{families:?}");

    let inside = |p: &Path| {
        run.writable.iter().any(|w| p.starts_with(w)) || run.devices.iter().any(|d| p == d)
    };
    for (call, path) in changed {
        if !inside(&path) {
            problems.push(format!(
                "{call} {}: outside the unit's writable directories",
                path.display()
            ));
        }
    }
    for (call, path) in strace::opened_paths(&calls, &run.cwd) {
        let pseudo = PSEUDO_DEVICES.iter().any(|d| path == Path::new(d));
        if path.starts_with("/dev") && !pseudo && !run.devices.contains(&path) {
            problems.push(format!("{call} {}: a device the unit does not allow", path.display()));
        }
    }
    if let Some((allow, families)) = address_families(&settings) {
        for (family, line) in strace::socket_families(&calls) {
            if families.contains(&family) != allow {
                problems.push(format!("RestrictAddressFamilies= refuses {family}: {line}"));
            }
        }
    }
    let mdwe = settings.iter().any(|(k, v)| k == "MemoryDenyWriteExecute" && v == "yes");
    if mdwe {
        problems.extend(
            strace::write_execute_mappings(&calls)
                .into_iter()
                .map(|l| format!("MemoryDenyWriteExecute= refuses: {l}")),
        );
    }
    let no_ns = settings.iter().any(|(k, v)| k == "RestrictNamespaces" && v == "yes");
    if no_ns {
        problems.extend(
            strace::new_namespaces(&calls)
                .into_iter()
                .map(|l| format!("RestrictNamespaces= refuses: {l}")),
        );
    }
    assert!(
        problems.is_empty(),
        "deploy/seafused.service would break the dive:\n{}",
        problems.join("\n")
    );
}
