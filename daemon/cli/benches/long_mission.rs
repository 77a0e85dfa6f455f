//! The offline commands on a long dive: wall time, soundings per second and
//! peak memory of `seafuse export`
//! (multibeam to PLY, to LAZ; with the model to PLY + LAZ) and `seafuse
//! report`, each run as its own process the way a surveyor runs it. Peak
//! memory is the child's `VmHWM` (sampled every 10 ms), CPU time its
//! `getrusage` share.
//!
//! `cargo bench -p seafuse-cli --bench long_mission` flies the nominal
//! survey as repeated crosshatch passes (lines 0.5 m apart, as
//! `mission_memory` does) for `--minutes 30` of data at the MB2250's full
//! ping rate (`--ping-hz 20`, 512 beams), writes the raw log with the
//! simulator and replays it through the service pipeline into a processed
//! log (`--onboard` also runs the on-board tracker, at `--rate-hz 0.5`, so
//! the log has corrections: slower), then times the commands on it.
//! `-- --log DIR --model PG --model-to-utm M.txt` times them on an
//! existing log instead (the demo's: `out/demo/log`,
//! `out/demo/photogrammetry.ply`, `out/demo/model_to_utm.txt`), for the
//! figures side by side. `--keep DIR` generates into DIR and keeps it.
//! A dive generated here ends each file with its totals (`seafuse.totals`),
//! so export reads it in one pass; a log written before them (or
//! recovered after a crash) takes the passes of a log without totals.
//! `seafuse process` runs on the same mission's recorded files
//! (`sonar.s7k`, `ins.nmea`, written beside the log as `files/`; with
//! `--log`, give them as `--sonar S7K --nav NMEA`), `seafuse recover` on
//! each file of the log. `--files-only DIR` writes only those recorded
//! files of the mission into DIR (for a dive generated before they were).
//! Run the built bench binary under `taskset -c 0` for one-core figures
//! (the CPU column is the work whatever the cores).
//! Not a test: it asserts nothing, it prints figures.

use seafuse_log::{Decoded, LogReader, SWATH_TOPIC};
use seafuse_service::Mode;
use seafuse_sim::{Scenario, Simulation};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const NOMINAL: &str = include_str!("../../../sim/scenarios/nominal.toml");

struct Dive {
    log: PathBuf,
    model: PathBuf,
    model_to_utm: PathBuf,
    /// The recorded sonar and navigation files, for `process`.
    files: Option<(PathBuf, PathBuf)>,
}

/// The mission flown: repeated crosshatch passes for `minutes` of data.
fn mission(minutes: f64, ping_hz: f64) -> (Simulation, u32) {
    let mission = |lines: u32| {
        let text = NOMINAL
            .replace("ping_period_s = 0.05", &format!("ping_period_s = {}", 1.0 / ping_hz))
            .replace("line_spacing_m = 4.0", "line_spacing_m = 0.5")
            .replace("lines_per_direction = 4", &format!("lines_per_direction = {lines}"));
        Simulation::new(Scenario::from_toml(&text, "long_mission.toml").unwrap()).unwrap()
    };
    // A line with its run-in, run-out and turn takes about half a minute.
    let mut lines = ((minutes * 60.0 / 40.0 / 2.0).ceil() as u32).max(1);
    let mut sim = mission(lines);
    while sim.duration() < minutes * 60.0 {
        lines += ((minutes * 60.0 - sim.duration()) / 30.0 / 2.0).ceil().max(1.0) as u32;
        sim = mission(lines);
    }
    (sim, lines)
}

fn generate(dir: &Path, minutes: f64, ping_hz: f64, onboard: Option<f64>) -> Dive {
    let (sim, lines) = mission(minutes, ping_hz);
    let t = Instant::now();
    let raw_dir = dir.join("raw");
    std::fs::create_dir_all(&raw_dir).unwrap();
    let recorded = seafuse_sim::record::write_mcap(&sim, &raw_dir, "long").unwrap();
    eprintln!(
        "long_mission: {:.1} min of data ({lines} lines each way) simulated in {:.0} s",
        sim.duration() / 60.0,
        t.elapsed().as_secs_f64()
    );
    let mut config = seafuse_cli::demo::config_for(&sim);
    config.log.dir = dir.join("log");
    if let Some(rate_hz) = onboard {
        seafuse_cli::demo_onboard::configure(&sim, dir, &mut config).unwrap();
        config.registration.onboard.rate_hz = rate_hz;
    }
    let t = Instant::now();
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    let (_stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let run = runtime
        .block_on(seafuse_service::run(
            config,
            Mode::Replay { path: recorded.file.clone(), speed: None },
            stop_rx,
            false,
        ))
        .unwrap();
    assert!(run.log_error.is_none(), "{:?}", run.log_error);
    eprintln!("long_mission: replayed in {:.0} s", t.elapsed().as_secs_f64());
    let pg = seafuse_sim::photogrammetry::generate(&sim.scenario, &sim.world, &sim.grid);
    let model = dir.join("photogrammetry.ply");
    pg.write_ply(&model).unwrap();
    let rows = pg.local_to_utm_rows();
    let text: String =
        rows.iter().map(|r| format!("{} {} {} {}\n", r[0], r[1], r[2], r[3])).collect();
    let model_to_utm = dir.join("model_to_utm.txt");
    std::fs::write(&model_to_utm, text).unwrap();
    let files = seafuse_sim::files::write_recorded(&sim, &dir.join("files")).unwrap();
    Dive { log: dir.join("log"), model, model_to_utm, files: Some((files.s7k, files.nmea)) }
}

/// Soundings on `/mbes/swath` over every file of a log directory.
fn soundings(log_dir: &Path) -> u64 {
    seafuse_log::log_files_in(log_dir).unwrap().iter().map(|f| file_soundings(f)).sum()
}

/// Soundings on `/mbes/swath` in one log file.
fn file_soundings(file: &Path) -> u64 {
    LogReader::open(file)
        .unwrap()
        .with_topics([SWATH_TOPIC])
        .map(|m| match m.unwrap().decode().unwrap() {
            Decoded::Swath(s) => s.soundings.len() as u64,
            _ => 0,
        })
        .sum()
}

/// The high-water mark of a live process's resident memory (KiB), from
/// `/proc/PID/status` `VmHWM`: that of its own image since `exec`. The
/// child's `ru_maxrss` cannot be used: a spawned child also counts the
/// memory of the parent it was cloned from (this bench holds a simulated
/// dive), which `exec` records before replacing it.
fn hwm_kib(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines().find_map(|l| l.strip_prefix("VmHWM:")?.trim().strip_suffix("kB")?.trim().parse().ok())
}

/// Runs the command to its end: (wall seconds, CPU seconds (user + system),
/// peak RSS in KiB, sampled every 10 ms).
fn measure(args: &[String], stdout: &Path) -> (f64, f64, u64) {
    let t = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_seafuse"))
        .args(args)
        .stdout(std::fs::File::create(stdout).unwrap())
        .spawn()
        .unwrap();
    let pid = child.id();
    let mut peak = 0;
    // The child image's own mark, once it has exec'd (its name is seafuse).
    while child.try_wait().unwrap().is_none() {
        let exec_done = std::fs::read_to_string(format!("/proc/{pid}/comm"))
            .is_ok_and(|c| c.trim() == "seafuse");
        if exec_done && let Some(k) = hwm_kib(pid) {
            peak = peak.max(k);
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    // `try_wait` reaped it: its CPU time is in this process's children's usage.
    let status = child.wait().unwrap();
    assert!(status.success(), "{args:?} failed");
    (t.elapsed().as_secs_f64(), children_cpu_seconds(), peak)
}

/// CPU seconds (user + system) of every child reaped so far.
fn children_cpu_seconds() -> f64 {
    // SAFETY: a zeroed rusage is a valid value for getrusage to fill.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: the pointer is live for the call.
    unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage) };
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    secs(usage.ru_utime) + secs(usage.ru_stime)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1));
    let minutes: f64 = arg("--minutes").and_then(|v| v.parse().ok()).unwrap_or(30.0);
    let ping_hz: f64 = arg("--ping-hz").and_then(|v| v.parse().ok()).unwrap_or(20.0);
    let rate_hz: f64 = arg("--rate-hz").and_then(|v| v.parse().ok()).unwrap_or(0.5);
    let onboard = args.iter().any(|a| a == "--onboard").then_some(rate_hz);
    if let Some(dir) = arg("--files-only") {
        let (sim, _) = mission(minutes, ping_hz);
        let f = seafuse_sim::files::write_recorded(&sim, Path::new(dir)).unwrap();
        println!("long_mission: {} and {}", f.s7k.display(), f.nmea.display());
        return;
    }
    let scratch = tempfile::tempdir().unwrap();
    let dive = match arg("--log") {
        Some(log) => Dive {
            log: PathBuf::from(log),
            model: PathBuf::from(arg("--model").expect("--model with --log")),
            model_to_utm: PathBuf::from(arg("--model-to-utm").expect("--model-to-utm with --log")),
            files: arg("--sonar").map(PathBuf::from).zip(arg("--nav").map(PathBuf::from)),
        },
        None => {
            let dir = arg("--keep").map_or_else(|| scratch.path().to_path_buf(), PathBuf::from);
            generate(&dir, minutes, ping_hz, onboard)
        }
    };
    let n = soundings(&dive.log);
    let out = scratch.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    let s = |p: &Path| p.display().to_string();
    let log = s(&dive.log);
    let model = vec![
        "--model".to_string(),
        s(&dive.model),
        "--model-to-utm".to_string(),
        s(&dive.model_to_utm),
    ];
    let o = |name: &str| s(&out.join(name));
    let mut runs: Vec<(&str, Vec<String>)> = vec![
        (
            "export multibeam → PLY",
            ["export", &log, "--source", "multibeam", "--out", &o("mb.ply")]
                .map(String::from)
                .to_vec(),
        ),
        (
            "export multibeam → LAZ",
            ["export", &log, "--source", "multibeam", "--out", &o("mb.laz")]
                .map(String::from)
                .to_vec(),
        ),
    ];
    let mut with_model: Vec<String> = ["export", &log].map(String::from).to_vec();
    with_model.extend(model.clone());
    with_model.extend(["--out", &o("all.ply"), "--out", &o("all.laz")].map(String::from));
    runs.push(("export with model → PLY + LAZ", with_model));
    let mut report: Vec<String> =
        ["report", &log, "--out", &o("report")].map(String::from).to_vec();
    report.extend(model);
    runs.push(("report", report));
    // Soundings each row's rates count: the log's, but what process made
    // of the recorded files (its summary) and each recovered file's own.
    let mut counts: Vec<Option<u64>> = vec![Some(n); runs.len()];
    if let Some((sonar, nav)) = &dive.files {
        let process =
            ["process", "--sonar", &s(sonar), "--nav", &s(nav), "--out", &o("p.laz"), "--json"];
        runs.push(("process → LAZ", process.map(String::from).to_vec()));
        counts.push(None);
    }
    for (i, f) in seafuse_log::log_files_in(&dive.log).unwrap().iter().enumerate() {
        let to = o(&format!("recovered-{i}.mcap"));
        runs.push((
            "recover (one file)",
            ["recover", &s(f), "--out", &to].map(String::from).to_vec(),
        ));
        counts.push(Some(file_soundings(f)));
    }
    println!("long_mission: {log}: {n} soundings");
    println!(
        "| command | soundings | wall s | CPU s | soundings/s (wall) | per CPU second | peak RSS MB |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|");
    let mut cpu_before = children_cpu_seconds();
    let stdout = out.join("stdout.json");
    for ((name, a), count) in runs.into_iter().zip(counts) {
        let (wall, cpu_after, rss_kib) = measure(&a, &stdout);
        let cpu = cpu_after - cpu_before;
        cpu_before = cpu_after;
        let n = count.unwrap_or_else(|| {
            let summary: serde_json::Value =
                serde_json::from_slice(&std::fs::read(&stdout).unwrap()).unwrap();
            summary["soundings"].as_u64().unwrap()
        });
        println!(
            "| {name} | {n} | {wall:.1} | {cpu:.1} | {:.2} M | {:.2} M | {:.0} |",
            n as f64 / wall / 1e6,
            n as f64 / cpu / 1e6,
            rss_kib as f64 / 1024.0
        );
    }
}
