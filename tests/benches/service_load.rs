//! Load bench: the real `seafused` fed by the simulator at 10× the MB2250's
//! top rate (512 beams, 30 pings/s → 300 pings/s) over loopback TCP and a
//! pty, for the whole nominal survey (~31 s at that rate), once with the
//! on-board registration off and once with it on (the simulated wreck's
//! photogrammetry model and its placement), in the same conditions. Prints
//! per-ping latency p50/p99 (receive to filtered swath, from the service's
//! own window of the last 4096 pings, sampled every second), CPU use and
//! peak RSS of the service process, the tracker's updates and their compute
//! time (`/registration/timing`), the swaths its queue dropped (sampled
//! live from health), and checks no raw byte was lost.
//!
//! `cargo build --release --bins && cargo bench -p seafuse-tests --bench service_load` (`-- --lines N` for
//! a shorter survey, default 4 each way; `-- --speed F` for another rate
//! factor, default 10; `-- --fsync none|data|full` for another sync policy;
//! `-- --registration off|on|both`, default both; `-- --extra TOML` appends
//! to the service's config, `\n` for new lines; `-- --viewers N` turns the
//! live view on and connects N Foxglove WebSocket viewers that subscribe to
//! every topic and read all they are sent, default 0: the ping path's p99
//! with viewers against without).

use seafuse_sim::score::percentile;
use seafuse_tests::feed;
use seafuse_tests::viewer::{Incoming, Viewer};

use seafuse_sim::live::{self, Pace};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn proc_cpu_s(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the `(comm)`: state is field 3, utime 14, stime 15.
    let rest = stat.rsplit_once(") ")?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    // SAFETY: sysconf has no preconditions.
    let tck = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    Some((utime + stime) / tck)
}

fn proc_status_kib(pid: u32, key: &str) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines().find_map(|l| l.strip_prefix(key)?.trim().strip_suffix("kB")?.trim().parse().ok())
}

struct Figures {
    p50: f64,
    p99: f64,
    /// p99 of the service's window at the last sample: the last 4096 pings,
    /// well after start-up (model loading) in a full-length run.
    p99_last: f64,
    worst_p99: f64,
    cpu_percent: f64,
    peak_rss_mib: f64,
    pings: u64,
    dropped_processed: u64,
    /// Registration: attempted updates, accepted, compute seconds (median, max, total).
    updates: usize,
    accepted: usize,
    update_s: (f64, f64, f64),
    /// Swaths the tracker's queue dropped: samples taken while the feed ran, and at the end.
    dropped_live: Vec<u64>,
    dropped_swaths: u64,
}

/// The registration's updates as the log holds them: (accepted, compute seconds).
fn timings(dir: &std::path::Path) -> Vec<(bool, f64)> {
    let mut out = Vec::new();
    for f in seafuse_log::log_files_in(dir).unwrap_or_default() {
        let Ok(reader) = seafuse_log::LogReader::open(&f) else { continue };
        for m in reader.with_topics([seafuse_log::REGISTRATION_TIMING_TOPIC]).flatten() {
            if let Ok(seafuse_log::Decoded::Json(v)) = m.decode() {
                out.push((v["accepted"] == true, v["seconds"].as_f64().unwrap_or(f64::NAN)));
            }
        }
    }
    out
}

/// The simulated wreck's photogrammetry model and its placement, as config.
fn registration_config(dir: &std::path::Path, sim: &seafuse_sim::Simulation) -> String {
    let pg = seafuse_sim::photogrammetry::generate(&sim.scenario, &sim.world, &sim.grid);
    let model = dir.join("model.ply");
    pg.write_ply(&model).unwrap();
    let m = pg.local_to_utm_rows();
    let matrix: Vec<String> = m.iter().flatten().map(|v| format!("{v:?}")).collect();
    format!(
        "[registration]\nmodel = \"{}\"\n[registration.placement]\nmatrix = [{}]\n",
        model.display(),
        matrix.join(", ")
    )
}

/// A viewer that subscribes to every topic as it is advertised and reads
/// everything until the service closes it: (messages, payload bytes).
fn watch(addr: &str) -> (u64, u64) {
    let t = Instant::now();
    let mut v = loop {
        match Viewer::connect(addr, Duration::from_secs(30)) {
            Ok(v) => break v,
            Err(e) if t.elapsed() > Duration::from_secs(10) => panic!("live view: {e}"),
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    };
    let (mut messages, mut bytes) = (0, 0);
    loop {
        match v.read() {
            Ok(Incoming::Text(t)) if t["op"] == "advertise" => v.subscribe_all().unwrap(),
            Ok(Incoming::Text(_)) => {}
            Ok(Incoming::Data { payload, .. }) => {
                messages += 1;
                bytes += payload.len() as u64;
            }
            Err(_) => return (messages, bytes),
        }
    }
}

fn run_once(
    speed: f64,
    lines: u32,
    log_extra: &str,
    registration: bool,
    viewers: usize,
) -> Figures {
    let dir = tempfile::tempdir().unwrap();
    let sim = feed::simulation(30.0, 40.0, lines);
    let mut extra = if registration {
        format!("{log_extra}\n{}", registration_config(dir.path(), &sim))
    } else {
        log_extra.to_string()
    };
    let view_addr = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().to_string()
    };
    if viewers > 0 {
        extra = format!(
            "{extra}\n[view]\nenabled = true\nlisten = \"{view_addr}\"\nmax_clients = {viewers}\n"
        );
    }
    let sim = Arc::new(sim);
    let feed_handle = live::start(
        sim,
        "127.0.0.1:0".parse().unwrap(),
        Pace::Speed(speed),
        Some(Duration::from_secs(30)),
    )
    .unwrap();
    let ep = feed_handle.endpoints.clone();
    let cfg = feed::config(dir.path(), &ep.sonar.to_string(), &ep.ins, &extra);
    let socket = dir.path().join("health.sock");
    let mut child = Command::new(seafuse_tests::binary("seafused"))
        .arg("--config")
        .arg(&cfg)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let pid = child.id();
    while feed::try_status(&socket).is_none() {
        std::thread::sleep(Duration::from_millis(20));
    }
    let watchers: Vec<_> = (0..viewers)
        .map(|_| {
            let addr = view_addr.clone();
            std::thread::spawn(move || watch(&addr))
        })
        .collect();
    let t0 = Instant::now();
    let cpu0 = proc_cpu_s(pid).unwrap_or(0.0);
    let feed_thread = std::thread::spawn(move || feed_handle.join());
    let (mut p50s, mut p99s) = (Vec::new(), Vec::new());
    let mut max_p99 = 0.0f64;
    let mut last_pings = 0;
    let mut dropped_live = Vec::new();
    let mut states = Vec::new();
    let mut queued = Vec::new();
    while !feed_thread.is_finished() {
        std::thread::sleep(Duration::from_secs(1));
        if let Some(s) = feed::try_status(&socket) {
            let p = &s["pipeline"];
            let pings = p["pings"].as_u64().unwrap_or(0);
            if pings > last_pings + 10 {
                let p50 = p["latency_p50_ms"].as_f64().unwrap_or(f64::NAN);
                let p99 = p["latency_p99_ms"].as_f64().unwrap_or(f64::NAN);
                p50s.push(p50);
                p99s.push(p99);
                max_p99 = max_p99.max(p99);
            }
            last_pings = pings;
            queued.push(s["log"]["queued_kib"].as_u64().unwrap_or(0) / 1024);
            if registration {
                let r = feed::ask(&socket, b"{\"request\":\"registration\"}\n");
                if let Some(d) = r["registration"]["dropped_swaths"].as_u64() {
                    dropped_live.push(d);
                }
                states.push(
                    r["registration"]["state"]
                        .as_str()
                        .unwrap_or("?")
                        .chars()
                        .next()
                        .unwrap_or('?'),
                );
            }
        }
    }
    let report = feed_thread.join().unwrap();
    let feed_s = t0.elapsed().as_secs_f64();
    let cpu_feed = proc_cpu_s(pid).unwrap_or(0.0) - cpu0;
    // Let the pipeline finish what is queued.
    let t = Instant::now();
    let mut status = serde_json::Value::Null;
    while t.elapsed() < Duration::from_secs(60) {
        status = feed::try_status(&socket).unwrap_or_default();
        if status["pipeline"]["pings"].as_u64() >= Some(report.pings_sent) {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let catch_up_s = t.elapsed().as_secs_f64();
    let hwm = proc_status_kib(pid, "VmHWM:").unwrap_or(0);
    let answer = feed::ask(&socket, b"{\"request\":\"registration\"}\n");
    // SAFETY: signalling our own child process.
    unsafe { libc::kill(pid as i32, libc::SIGTERM) };
    let exit = child.wait().unwrap();
    let seen: Vec<(u64, u64)> = watchers.into_iter().map(|w| w.join().unwrap()).collect();
    let (raw, files) = feed::raw_bytes_in(&dir.path().join("log"));
    let sonar_ok = raw.get("sonar").copied() == Some(report.sonar_bytes);
    let ins_ok = raw.get("ins").copied() == Some(report.ins_bytes);
    let p = &status["pipeline"];
    let on = if registration { "on" } else { "off" };
    println!(
        "service_load: registration {on}, speed {speed}x of a 30 pings/s MB2250 (512 beams), {viewers} live viewer(s)"
    );
    println!(
        "  fed        {} pings, {:.1} MB sonar, {:.1} kB INS in {feed_s:.1} s = {:.0} pings/s ({} unsent, {} INS bytes lost at the pty)",
        report.pings_sent,
        report.sonar_bytes as f64 / 1e6,
        report.ins_bytes as f64 / 1e3,
        report.pings_sent as f64 / feed_s,
        report.pings_unsent,
        report.ins_bytes_lost,
    );
    println!(
        "  processed  {} pings, {} soundings, {} no-nav; caught up {catch_up_s:.1} s after the feed ended",
        p["pings"], p["soundings"], p["no_nav_pings"]
    );
    println!(
        "  p99 series {:?} ms (1 s samples)",
        p99s.iter().map(|v| v.round()).collect::<Vec<_>>()
    );
    println!("  log queue  {queued:?} MiB (per sample)");
    if registration {
        println!("  state      {:?} (registration state per sample)", states);
    }
    let p99_last = p99s.last().copied().unwrap_or(f64::NAN);
    let figures_p50 = percentile(&mut p50s, 0.5);
    let figures_p99 = percentile(&mut p99s, 0.5);
    println!(
        "  latency    p50 {figures_p50:.2} ms, p99 {figures_p99:.2} ms (median over 1 s samples of the service's window); worst p99 sample {max_p99:.2} ms",
    );
    println!(
        "  cpu        {:.0} % of one core during the feed ({cpu_feed:.1} s CPU in {feed_s:.1} s)",
        100.0 * cpu_feed / feed_s
    );
    println!("  memory     peak RSS {:.1} MiB", hwm as f64 / 1024.0);
    println!(
        "  log        {} file(s), all finished: {}; dropped processed {}; raw sonar complete: {sonar_ok}, raw INS complete: {ins_ok}",
        files.len(),
        files.iter().all(|f| f.1),
        p["dropped_processed"],
    );
    let t = timings(&dir.path().join("log"));
    let mut secs: Vec<f64> = t.iter().map(|x| x.1).collect();
    let total: f64 = secs.iter().sum();
    let update_s = (percentile(&mut secs, 0.5), secs.last().copied().unwrap_or(f64::NAN), total);
    let r = &answer["registration"];
    let dropped_swaths = r["dropped_swaths"].as_u64().unwrap_or(0);
    if registration {
        println!(
            "  tracker    state {}; {} updates attempted, {} accepted; compute per update median {:.1} ms, max {:.1} ms, total {:.1} s",
            r["state"],
            t.len(),
            t.iter().filter(|x| x.0).count(),
            update_s.0 * 1e3,
            update_s.1 * 1e3,
            update_s.2
        );
        println!(
            "  worker     swaths dropped by its queue: {dropped_swaths} at the end; live samples {:?}",
            dropped_live
        );
    }
    for (i, (messages, bytes)) in seen.iter().enumerate() {
        println!("  viewer {i}   {messages} messages, {:.1} MB received", *bytes as f64 / 1e6);
    }
    println!("  exit       {exit:?}");
    assert!(sonar_ok && ins_ok, "raw data lost: logged {raw:?}, fed {report:?}");
    Figures {
        p99_last,
        p50: figures_p50,
        p99: figures_p99,
        worst_p99: max_p99,
        cpu_percent: 100.0 * cpu_feed / feed_s,
        peak_rss_mib: hwm as f64 / 1024.0,
        pings: p["pings"].as_u64().unwrap_or(0),
        dropped_processed: p["dropped_processed"].as_u64().unwrap_or(0),
        updates: t.len(),
        accepted: t.iter().filter(|x| x.0).count(),
        update_s,
        dropped_live,
        dropped_swaths,
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1));
    let speed: f64 = arg("--speed").and_then(|v| v.parse().ok()).unwrap_or(10.0);
    let lines: u32 = arg("--lines").and_then(|v| v.parse().ok()).unwrap_or(4);
    // e.g. `--fsync none` to see what the disk's syncs cost.
    let mut log_extra = arg("--fsync").map(|f| format!("fsync = \"{f}\"")).unwrap_or_default();
    // More TOML for the service's config, e.g. `--extra "[coverage]\nenabled = false"`.
    if let Some(extra) = arg("--extra") {
        log_extra = format!("{log_extra}\n{}", extra.replace("\\n", "\n"));
    }
    let viewers: usize = arg("--viewers").and_then(|v| v.parse().ok()).unwrap_or(0);
    let modes: &[bool] = match arg("--registration").map(String::as_str) {
        Some("off") => &[false],
        Some("on") => &[true],
        _ => &[false, true],
    };
    let runs: Vec<(bool, Figures)> =
        modes.iter().map(|&r| (r, run_once(speed, lines, &log_extra, r, viewers))).collect();
    println!("service_load summary ({speed}x, {lines} lines each way, {viewers} viewer(s))");
    println!(
        "  registration | p50 ms | p99 ms | p99 last window ms | worst p99 ms | cpu % | peak RSS MiB | pings | dropped processed | updates (accepted) | compute median / max / total | tracker swaths dropped"
    );
    for (r, f) in &runs {
        println!(
            "  {:<12} | {:>6.2} | {:>6.2} | {:>18.2} | {:>12.2} | {:>5.0} | {:>12.1} | {:>5} | {:>17} | {:>7} ({:>4}) | {:.1} ms / {:.1} ms / {:.1} s | {} (live max {})",
            if *r { "on" } else { "off" },
            f.p50,
            f.p99,
            f.p99_last,
            f.worst_p99,
            f.cpu_percent,
            f.peak_rss_mib,
            f.pings,
            f.dropped_processed,
            f.updates,
            f.accepted,
            f.update_s.0 * 1e3,
            f.update_s.1 * 1e3,
            f.update_s.2,
            f.dropped_swaths,
            f.dropped_live.iter().max().copied().unwrap_or(0),
        );
    }
}
