//! Shared by the service tests and the load bench: simulator streams, the
//! health socket client, and a `seafused` configuration for a live feed.

use seafuse_sim::wire::Wire;
use seafuse_sim::{Scenario, SensorId, Simulation};
use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::time::Duration;

pub const NOMINAL: &str = include_str!("../../sim/scenarios/nominal.toml");

/// The nominal survey with the MB2250 at `ping_hz` and a mission of
/// `lines_per_direction` lines of `line_length_m` each way.
pub fn simulation(ping_hz: f64, line_length_m: f64, lines_per_direction: u32) -> Simulation {
    let text = NOMINAL
        .replace("ping_period_s = 0.05", &format!("ping_period_s = {}", 1.0 / ping_hz))
        .replace("line_length_m = 40.0", &format!("line_length_m = {line_length_m:.1}"))
        .replace(
            "lines_per_direction = 4",
            &format!("lines_per_direction = {lines_per_direction}"),
        );
    let scenario = Scenario::from_toml(&text, "load.toml").unwrap();
    Simulation::new(scenario).unwrap()
}

/// The first `seconds` of the sonar's and the INS's bytes, in arrival order.
pub fn chunks(sim: &Simulation, seconds: f64) -> Vec<(SensorId, Vec<u8>)> {
    let mut wire = Wire::new();
    let end = sim.start_utc_ns + (seconds * 1e9) as i64;
    let mut out = Vec::new();
    for sample in sim.samples() {
        let Some(chunk) = wire.encode(&sample) else { continue };
        if chunk.host_ns > end {
            break;
        }
        if matches!(chunk.sensor, SensorId::Sonar | SensorId::Ins) {
            out.push((chunk.sensor, chunk.bytes));
        }
    }
    out
}

/// One request, one answer line.
pub fn ask(socket: &Path, line: &[u8]) -> serde_json::Value {
    let mut s = UnixStream::connect(socket).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    s.write_all(line).unwrap();
    let mut reply = String::new();
    BufReader::new(s).read_line(&mut reply).unwrap();
    serde_json::from_str(&reply).unwrap_or_else(|e| panic!("{e}: {reply:?}"))
}

/// `status` answer, or None if the service is not answering (yet).
pub fn try_status(socket: &Path) -> Option<serde_json::Value> {
    let mut s = UnixStream::connect(socket).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(10))).ok()?;
    s.write_all(b"{\"request\":\"status\"}\n").ok()?;
    let mut reply = String::new();
    BufReader::new(s).read_line(&mut reply).ok()?;
    serde_json::from_str(&reply).ok()
}

/// A `seafused` configuration reading the sonar at `sonar` (TCP) and the
/// INS at `ins` (a pty path), logging into `dir/log`, `extra` appended.
pub fn config(dir: &Path, sonar: &str, ins: &Path, extra: &str) -> PathBuf {
    let text = format!(
        r#"
[vehicle]
name = "test"
[log]
dir = "{log}"
flush_period_s = 0.5
{extra}
[health]
socket = "{sock}"
[georef]
utm_zone = 33
[georef.sonar]
lever_arm_m = [0.6, 0.0, 0.25]
[georef.ins]
lever_arm_m = [0.0, 0.0, 0.0]
[sensors.sonar]
name = "sonar"
address = "{sonar}"
[[sensors.serial]]
name = "ins"
path = "{ins}"
baud = 115200
format = "nmea"
"#,
        log = dir.join("log").display(),
        sock = dir.join("health.sock").display(),
        ins = ins.display(),
    );
    let path = dir.join("seafused.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// `seafused --config <config>`, its log on this test's stderr.
pub fn spawn_seafused(config: &Path) -> std::process::Child {
    std::process::Command::new(crate::binary("seafused"))
        .arg("--config")
        .arg(config)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::inherit())
        .spawn()
        .unwrap()
}

/// Raw bytes per sensor in every MCAP file of `dir`, and whether each file
/// is finished (has its summary).
pub fn raw_bytes_in(dir: &Path) -> (std::collections::BTreeMap<String, u64>, Vec<(PathBuf, bool)>) {
    let files = seafuse_log::log_files_in(dir).unwrap();
    let mut raw = std::collections::BTreeMap::new();
    let mut finished = Vec::new();
    for f in files {
        let Ok(mut reader) = seafuse_log::LogReader::open(&f) else {
            finished.push((f, false));
            continue;
        };
        for m in reader.by_ref() {
            let Ok(m) = m else { break };
            if let Ok(seafuse_log::Decoded::Raw(r)) = m.decode() {
                *raw.entry(r.sensor).or_insert(0) += r.bytes.len() as u64;
            }
        }
        finished.push((f, reader.finished()));
    }
    (raw, finished)
}
