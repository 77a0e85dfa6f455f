//! The real `seafused` process fed live by the simulator's raw streams: the
//! sonar over a loopback TCP socket, the INS over a pseudo-terminal opened
//! by path. SIGTERM must give a finished MCAP holding every byte sent, and
//! a replay of that log must reproduce its processed outputs exactly;
//! SIGKILL must leave a file a standard reader and `seafuse recover` can use.

use seafuse_log::{Decoded, LogReader, POSE_TOPIC, RAW_PREFIX, SWATH_TOPIC};
use seafuse_sim::{Scenario, SensorId, Simulation};
use std::collections::BTreeMap;
use std::io::Write;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use seafuse_tests::feed;

/// Seconds of the nominal survey fed to the service.
const FEED_S: f64 = 20.0;

/// The sonar's and the INS's chunks, in arrival order.
type Feed = Vec<(SensorId, Vec<u8>)>;

fn nominal_feed() -> Feed {
    let scenario = Scenario::from_toml(feed::NOMINAL, "nominal.toml").unwrap();
    feed::chunks(&Simulation::new(scenario).unwrap(), FEED_S)
}

fn sonar_chunks(f: &Feed) -> usize {
    f.iter().filter(|(sensor, _)| *sensor == SensorId::Sonar).count()
}

struct Live {
    child: Child,
    _slave: serialport::TTYPort,
    master: serialport::TTYPort,
    sonar: std::net::TcpStream,
}

fn start(dir: &Path) -> Live {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let (master, slave) = serialport::TTYPort::pair().unwrap();
    let ins_path = serialport::SerialPort::name(&slave).unwrap();
    let cfg = feed::config(dir, &addr, Path::new(&ins_path), "");
    let child = feed::spawn_seafused(&cfg);
    listener.set_nonblocking(false).unwrap();
    let (sonar, _) = listener.accept().unwrap();
    Live { child, _slave: slave, master, sonar }
}

fn send(live: &mut Live, f: &Feed) -> (usize, usize) {
    let (mut sonar_bytes, mut ins_bytes) = (0, 0);
    for (sensor, bytes) in f {
        if *sensor == SensorId::Sonar {
            live.sonar.write_all(bytes).unwrap();
            sonar_bytes += bytes.len();
        } else {
            live.master.write_all(bytes).unwrap();
            ins_bytes += bytes.len();
            // A real INS line is paced by its baud rate; give the pty's
            // small buffer time to drain into the service.
            std::thread::sleep(Duration::from_micros(300));
        }
    }
    live.master.flush().unwrap();
    (sonar_bytes, ins_bytes)
}

fn log_file(dir: &Path) -> PathBuf {
    let mut files = seafuse_log::log_files_in(&dir.join("log")).unwrap();
    assert_eq!(files.len(), 1, "{files:?}");
    files.remove(0)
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

/// Raw bytes per sensor.
type RawBytes = BTreeMap<String, usize>;
/// Processed messages' payloads per topic, in order.
type Processed = BTreeMap<String, Vec<Vec<u8>>>;

fn contents(path: &Path) -> (RawBytes, Processed) {
    let mut raw = BTreeMap::new();
    let mut processed: BTreeMap<String, Vec<Vec<u8>>> = BTreeMap::new();
    for m in LogReader::open(path).unwrap() {
        let Ok(m) = m else { break };
        let topic = m.topic().to_string();
        if topic.starts_with(RAW_PREFIX) {
            if let Ok(Decoded::Raw(r)) = m.decode() {
                *raw.entry(r.sensor).or_insert(0) += r.bytes.len();
            }
        } else if topic == SWATH_TOPIC || topic == POSE_TOPIC || topic == "/nav/fix" {
            processed.entry(topic).or_default().push(m.data.clone());
        }
    }
    (raw, processed)
}

/// Field 1 (`bytes data`) of a `seafuse.RawBytes` protobuf message.
fn protobuf_bytes_field(msg: &[u8]) -> &[u8] {
    assert_eq!(msg.first(), Some(&0x0a), "field 1, length-delimited");
    let (mut len, mut shift, mut i) = (0usize, 0, 1);
    loop {
        let b = msg[i];
        len |= usize::from(b & 0x7f) << shift;
        i += 1;
        if b & 0x80 == 0 {
            break;
        }
        shift += 7;
    }
    &msg[i..i + len]
}

/// Python `mcap` StreamReader over a cut-off file: message counts per topic
/// and raw payload bytes (field 1 of each protobuf message) until the cut.
const PY_STREAM: &str = r#"
import json, sys
from mcap.stream_reader import StreamReader
from mcap.records import Channel, Message
def field1(b):
    assert b[0] == 0x0a
    n, s, i = 0, 0, 1
    while True:
        n |= (b[i] & 0x7f) << s
        i += 1
        if b[i - 1] < 0x80:
            return n
        s += 7
topics, counts, raw, err = {}, {}, {}, None
try:
    with open(sys.argv[1], "rb") as f:
        for r in StreamReader(f, validate_crcs=True).records:
            if isinstance(r, Channel):
                topics[r.id] = r.topic
            elif isinstance(r, Message):
                t = topics[r.channel_id]
                counts[t] = counts.get(t, 0) + 1
                if t.startswith("/raw/"):
                    raw[t] = raw.get(t, 0) + field1(r.data)
except Exception as e:
    err = type(e).__name__ + ": " + str(e)
print(json.dumps({"counts": counts, "raw_bytes": raw, "error": err}))
"#;

#[test]
fn sigterm_finishes_the_log_and_replay_reproduces_it() {
    let dir = tempfile::tempdir().unwrap();
    let f = nominal_feed();
    let mut live = start(dir.path());
    let (sonar_bytes, ins_bytes) = send(&mut live, &f);
    // Let the last bytes through the pty and the pipeline.
    std::thread::sleep(Duration::from_millis(1500));
    let pid = live.child.id() as i32;
    // SAFETY: signalling our own child process.
    unsafe { libc::kill(pid, libc::SIGTERM) };
    let status = wait_exit(&mut live.child, Duration::from_secs(20));
    assert!(status.success(), "seafused exit: {status:?}");

    let path = log_file(dir.path());
    let mut reader = LogReader::open(&path).unwrap();
    for m in reader.by_ref() {
        m.unwrap();
    }
    assert!(reader.finished(), "SIGTERM must leave a finished file with its summary");
    let (raw, live_out) = contents(&path);
    assert_eq!(raw.get("sonar"), Some(&sonar_bytes), "every sonar byte sent is logged raw");
    assert_eq!(raw.get("ins"), Some(&ins_bytes), "every INS byte sent is logged raw");
    let swaths = live_out.get(SWATH_TOPIC).map_or(0, Vec::len);
    assert!(
        swaths as f64 > 0.8 * sonar_chunks(&f) as f64,
        "{swaths} swaths from {} pings",
        sonar_chunks(&f)
    );

    let replay_dir = dir.path().join("replay");
    let out = Command::new(seafuse_tests::binary("seafused"))
        .arg("--config")
        .arg(dir.path().join("seafused.toml"))
        .arg("--replay")
        .arg(&path)
        .arg("--log-dir")
        .arg(&replay_dir)
        .arg("--no-health-socket")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut replayed: Vec<PathBuf> =
        std::fs::read_dir(&replay_dir).unwrap().map(|e| e.unwrap().path()).collect();
    replayed.sort();
    let (replay_raw, replay_out) = contents(&replayed[0]);
    assert_eq!(replay_raw, raw, "replay logs the same raw bytes");
    for topic in [SWATH_TOPIC, POSE_TOPIC, "/nav/fix"] {
        let a = live_out.get(topic).map_or(&[][..], Vec::as_slice);
        let b = replay_out.get(topic).map_or(&[][..], Vec::as_slice);
        assert_eq!(a.len(), b.len(), "{topic}: message count live vs replay");
        assert!(a == b, "{topic}: replayed outputs differ from live");
    }
}

#[test]
fn sigkill_leaves_a_readable_log_and_recover_finishes_it() {
    let dir = tempfile::tempdir().unwrap();
    let f = nominal_feed();
    let mut live = start(dir.path());
    let (sonar_bytes, _) = send(&mut live, &f);
    // Longer than the flush period: everything sent is in closed chunks.
    std::thread::sleep(Duration::from_millis(2500));
    live.child.kill().unwrap();
    let _ = live.child.wait();

    let path = log_file(dir.path());
    let mut reader = LogReader::open(&path).unwrap();
    let mut sonar = 0;
    for m in reader.by_ref() {
        let Ok(m) = m else { break };
        if let Ok(Decoded::Raw(r)) = m.decode()
            && r.sensor == "sonar"
        {
            sonar += r.bytes.len();
        }
    }
    assert!(!reader.finished(), "a killed writer cannot have written the summary");
    assert_eq!(sonar, sonar_bytes, "every sonar byte older than the flush period survives");

    // The standard readers agree: the `mcap` crate's streaming reader...
    let bytes = std::fs::read(&path).unwrap();
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .unwrap();
    let mut rust_sonar = 0;
    for m in stream {
        let Ok(m) = m else { break };
        if m.channel.topic == "/raw/sonar" {
            rust_sonar += protobuf_bytes_field(&m.data).len();
        }
    }
    assert_eq!(rust_sonar, sonar_bytes, "mcap::MessageStream recovers every sonar byte");
    // ...and Python's `mcap` StreamReader (required in CI).
    if seafuse_tests::python_mcap() {
        let out = Command::new("python3").args(["-c", PY_STREAM]).arg(&path).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        eprintln!("python StreamReader: {v}");
        assert_eq!(v["raw_bytes"]["/raw/sonar"].as_u64(), Some(sonar_bytes as u64), "{v}");
        assert!(v["counts"]["/raw/ins"].as_u64().unwrap_or(0) > 0, "{v}");
        assert!(v["counts"]["/mbes/swath"].as_u64().unwrap_or(0) > 0, "{v}");
    }

    let fixed = dir.path().join("fixed.mcap");
    let out = Command::new(seafuse_tests::binary("seafuse"))
        .arg("recover")
        .arg(&path)
        .arg("--out")
        .arg(&fixed)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut reader = LogReader::open(&fixed).unwrap();
    for m in reader.by_ref() {
        m.unwrap();
    }
    assert!(reader.finished());
}
