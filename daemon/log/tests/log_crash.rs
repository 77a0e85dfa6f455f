//! A log cut off by SIGKILL: a real child process writes, the test kills
//! it mid-stream, and standard readers (the Rust `mcap` crate and Python's
//! `mcap` `StreamReader`) must find every message older than the flush
//! period; `recover` must turn the file into a finished one.
//!
//! The child is this same test binary running the ignored `crash_child`
//! entry with `SEAFUSE_LOG_CRASH_DIR` set.

use seafuse_config::LogConfig;
use seafuse_log::{Decoded, LogLevel, LogReader, LogWriter, recover};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const FLUSH_S: f64 = 0.2;
const ENV_DIR: &str = "SEAFUSE_LOG_CRASH_DIR";

fn utc_ns() -> i64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos() as i64
}

/// Deterministic sonar-sized payload for message `i`.
fn sonar_payload(i: u64) -> Vec<u8> {
    let mut x = i.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut v = i.to_le_bytes().to_vec();
    v.extend((0..40_000).map(|_| {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 56) as u8
    }));
    v
}

/// The child: nav at ~200 Hz and sonar at ~30 Hz until killed, reporting
/// each completed write on stdout as `<topic> <seq> <log_time>`.
#[test]
#[ignore = "helper process for sigkill_leaves_every_flushed_message_readable"]
fn crash_child() {
    let Ok(dir) = std::env::var(ENV_DIR) else {
        // Not a test on its own: `cargo test -- --ignored` runs for other
        // suites must not fail here.
        eprintln!(
            "crash_child only runs as the child of sigkill_leaves_every_flushed_message_readable"
        );
        return;
    };
    let cfg = LogConfig {
        dir: dir.into(),
        flush_period_s: FLUSH_S,
        min_free_mib: 0,
        ..LogConfig::default()
    };
    let mut w = LogWriter::create(&cfg, "gavia").unwrap();
    let mut out = std::io::stdout().lock();
    // The test harness has printed "test crash_child ... " without a newline.
    writeln!(out).unwrap();
    let start = Instant::now();
    let (mut nav, mut sonar) = (0u64, 0u64);
    while start.elapsed() < Duration::from_secs(30) {
        let t = utc_ns();
        w.write_raw("nav", t, format!("$GPGGA,{nav}").as_bytes()).unwrap();
        writeln!(out, "/raw/nav {nav} {t}").unwrap();
        nav += 1;
        if nav.is_multiple_of(7) {
            let t = utc_ns();
            w.write_raw("sonar", t, &sonar_payload(sonar)).unwrap();
            writeln!(out, "/raw/sonar {sonar} {t}").unwrap();
            sonar += 1;
        }
        if nav.is_multiple_of(50) {
            w.write_log(utc_ns(), LogLevel::Info, "child", "alive").unwrap();
        }
        if nav == 1 {
            writeln!(out, "file {}", w.current_file().unwrap().display()).unwrap();
        }
        out.flush().unwrap();
        w.tick();
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Messages per topic as the Rust `mcap` crate's own streaming reader sees
/// them, stopping at the first error (the cut).
fn rust_mcap_counts(bytes: &[u8]) -> BTreeMap<String, u64> {
    let mut counts = BTreeMap::new();
    let stream =
        mcap::MessageStream::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
            .unwrap();
    for m in stream {
        let Ok(m) = m else { break };
        *counts.entry(m.channel.topic.clone()).or_insert(0) += 1;
    }
    counts
}

const PY_STREAM: &str = r#"
import json, sys
from mcap.stream_reader import StreamReader
from mcap.records import Channel, Message
from mcap.records import Schema
try:  # optional: decode raw channels with Google's protobuf, from the file's own schema
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
except ImportError:
    descriptor_pb2 = None
topics, schemas, classes, counts, err, decoded = {}, {}, {}, {}, None, None
try:
    with open(sys.argv[1], "rb") as f:
        for r in StreamReader(f, validate_crcs=True).records:
            if isinstance(r, Schema):
                schemas[r.id] = r
            elif isinstance(r, Channel):
                topics[r.id] = r.topic
                s = schemas.get(r.schema_id)
                if descriptor_pb2 and s is not None and s.encoding == "protobuf":
                    pool = descriptor_pool.DescriptorPool()
                    for fd in descriptor_pb2.FileDescriptorSet.FromString(s.data).file:
                        pool.Add(fd)
                    classes[r.id] = message_factory.GetMessageClass(pool.FindMessageTypeByName(s.name))
            elif isinstance(r, Message):
                t = topics[r.channel_id]
                counts[t] = counts.get(t, 0) + 1
                if r.channel_id in classes:
                    m = classes[r.channel_id].FromString(r.data)
                    decoded = decoded or {}
                    decoded[t] = decoded.get(t, 0) + len(m.data)
except Exception as e:
    err = type(e).__name__ + ": " + str(e)
print(json.dumps({"counts": counts, "error": err, "protobuf_data_bytes": decoded}))
"#;

const PY_INDEXED: &str = r#"
import json, sys
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    r = make_reader(f)
    counts = {}
    for _schema, channel, _message in r.iter_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
    stats = r.get_summary().statistics
print(json.dumps({"counts": counts, "message_count": stats.message_count}))
"#;

fn python_mcap() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import mcap, zstandard"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        assert!(
            std::env::var_os("SEAFUSE_REQUIRE_PYTHON_MCAP").is_none(),
            "SEAFUSE_REQUIRE_PYTHON_MCAP is set but python3 cannot import mcap and zstandard"
        );
        eprintln!(
            "SKIPPING the Python cross-check: python3 cannot import `mcap` and `zstandard` \
             (pip install mcap zstandard; deploy/dev-setup.sh does)"
        );
    }
    ok
}

fn python(script: &str, file: &Path) -> serde_json::Value {
    let out = Command::new("python3").args(["-c", script]).arg(file).output().unwrap();
    assert!(out.status.success(), "python failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn sigkill_leaves_every_flushed_message_readable() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--ignored", "--exact", "crash_child", "--nocapture", "--test-threads=1"])
        .env(ENV_DIR, dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        BufReader::new(stdout).lines().map_while(Result::ok).collect::<Vec<String>>()
    });
    // Let it run through several flush periods, then kill it mid-stream.
    std::thread::sleep(Duration::from_millis(1500));
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let lines = reader.join().unwrap();

    let file =
        lines.iter().find_map(|l| l.strip_prefix("file ")).expect("the child reported its file");
    let file = Path::new(file).to_path_buf();
    // What the child had finished writing, per topic: (seq, log_time).
    let mut written: BTreeMap<String, Vec<(u64, i64)>> = BTreeMap::new();
    for l in &lines {
        let parts: Vec<&str> = l.split(' ').collect();
        if let [topic, seq, t] = parts[..]
            && topic.starts_with('/')
        {
            written
                .entry(topic.to_string())
                .or_default()
                .push((seq.parse().unwrap(), t.parse().unwrap()));
        }
    }
    let last_write = written.values().flat_map(|v| v.iter().map(|w| w.1)).max().unwrap();
    // After a write returns, every message older than the flush period is
    // on disk (the writer closes an overdue chunk on each write). 20 ms
    // covers the writer's monotonic clock against these UTC stamps.
    let durable_before = last_write - (FLUSH_S * 1e9) as i64 - 20_000_000;
    assert!(
        written["/raw/nav"].len() > 100,
        "the child ran ({} nav writes)",
        written["/raw/nav"].len()
    );

    // Our reader (the mcap crate's sans-io streaming reader underneath).
    let mut got: BTreeMap<String, Vec<(u64, i64)>> = BTreeMap::new();
    let mut cut = None;
    for m in LogReader::open(&file).unwrap() {
        match m {
            Ok(m) => {
                let Decoded::Raw(r) = m.decode().unwrap() else { continue };
                if r.sensor == "sonar" {
                    assert_eq!(
                        r.bytes,
                        sonar_payload(u64::from(m.sequence)),
                        "sonar {}",
                        m.sequence
                    );
                } else {
                    assert_eq!(r.bytes, format!("$GPGGA,{}", m.sequence).as_bytes());
                }
                got.entry(m.topic().to_string())
                    .or_default()
                    .push((u64::from(m.sequence), r.rx_utc_ns));
            }
            Err(e) => cut = Some(e.to_string()),
        }
    }
    eprintln!("cut: {cut:?}");
    for (topic, w) in &written {
        let g = got.get(topic).cloned().unwrap_or_default();
        // A prefix, in order, with the times that were written.
        assert!(g.len() <= w.len() + 1, "{topic}");
        for (a, b) in g.iter().zip(w) {
            assert_eq!(a, b, "{topic}");
        }
        let must = w.iter().filter(|(_, t)| *t <= durable_before).count();
        eprintln!(
            "{topic}: {} written, {must} older than the flush period, {} read back",
            w.len(),
            g.len()
        );
        assert!(
            g.len() >= must,
            "{topic}: {} recovered, but {must} were older than the flush period at the kill",
            g.len()
        );
    }
    let ours: BTreeMap<String, u64> =
        got.iter().map(|(k, v)| (k.clone(), v.len() as u64)).collect();
    let bytes = std::fs::read(&file).unwrap();
    let theirs = rust_mcap_counts(&bytes);
    for (topic, n) in &ours {
        assert_eq!(theirs.get(topic), Some(n), "mcap::MessageStream on {topic}");
    }

    if python_mcap() {
        let py = python(PY_STREAM, &file);
        eprintln!("python StreamReader: {py}");
        for (topic, n) in &ours {
            assert_eq!(
                py["counts"][topic].as_u64(),
                Some(*n),
                "python StreamReader on {topic}: {py}"
            );
        }
        // With Google's protobuf installed, the raw channels decode through
        // the schema stored in the file, to exactly the bytes written.
        if let Some(by_topic) = py["protobuf_data_bytes"].as_object() {
            for (topic, g) in &got {
                let expect: usize = g
                    .iter()
                    .map(|(seq, _)| {
                        if topic == "/raw/sonar" {
                            sonar_payload(*seq).len()
                        } else {
                            format!("$GPGGA,{seq}").len()
                        }
                    })
                    .sum();
                assert_eq!(by_topic[topic].as_u64(), Some(expect as u64), "{topic}");
            }
        } else {
            eprintln!("(python protobuf not installed: raw schema not cross-checked)");
        }
    }

    // recover: a finished file with the same messages.
    let out = dir.path().join("recovered.mcap");
    let report = recover(&file, &out).unwrap();
    assert!(!report.input_finished);
    assert_eq!(
        report
            .topics
            .iter()
            .filter(|(t, _)| t.starts_with("/raw/"))
            .map(|(t, n)| (t.clone(), *n))
            .collect::<BTreeMap<_, _>>(),
        ours
    );
    let out_bytes = std::fs::read(&out).unwrap();
    let summary = mcap::Summary::read(&out_bytes).unwrap().expect("recovered file is finished");
    assert_eq!(summary.stats.unwrap().message_count, report.messages);
    if python_mcap() {
        let py = python(PY_INDEXED, &out);
        eprintln!("python indexed reader on the recovered file: {py}");
        assert_eq!(py["message_count"].as_u64(), Some(report.messages));
        for (topic, n) in &ours {
            assert_eq!(py["counts"][topic].as_u64(), Some(*n), "{topic}: {py}");
        }
    }
}
