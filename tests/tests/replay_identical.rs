//! Two replays of one recording by `seafused --replay` give the same log
//! files: the same names (by data time) and the same bytes, rotation
//! included. Nothing of the replaying host (its wall clock, its speed, its
//! threads' timing) may reach the processed log. (The on-board tracker is
//! left out: its `/registration/timing` is host compute time by design.)

use seafuse_sim::{Scenario, Simulation};
use std::path::{Path, PathBuf};
use std::process::Command;

/// A recording of the 40 s survey cut and a replay configuration that
/// rotates every 10 s of data, so a replay writes several files.
fn recording(dir: &Path) -> (PathBuf, PathBuf) {
    let scenario = seafuse_fixtures::repo_root().join("sim/scenarios/onboard_short.toml");
    let sim = Simulation::new(Scenario::from_file(&scenario).unwrap()).unwrap();
    let recorded = seafuse_sim::record::write_mcap(&sim, &dir.join("raw"), "demo").unwrap();
    let mut config = seafuse_cli::demo::config_for(&sim);
    config.log.rotate_duration_s = 10.0;
    let config_file = dir.join("seafused.toml");
    std::fs::write(&config_file, config.to_toml_string().unwrap()).unwrap();
    (recorded.file, config_file)
}

fn replay(raw: &Path, config: &Path, out: &Path) {
    let output = Command::new(seafuse_tests::binary("seafused"))
        .arg("--config")
        .arg(config)
        .arg("--replay")
        .arg(raw)
        .arg("--log-dir")
        .arg(out)
        .arg("--no-health-socket")
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
}

/// `(file name, bytes)` of every log file in `dir`, in the order started.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    seafuse_log::log_files_in(dir)
        .unwrap()
        .iter()
        .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read(p).unwrap()))
        .collect()
}

#[test]
fn two_replays_write_the_same_files() {
    let dir = tempfile::tempdir().unwrap();
    // `KEEP=<dir>` leaves the recording and both replays there to compare by hand.
    let keep = std::env::var_os("KEEP").map(PathBuf::from);
    let dir_path = keep.as_deref().unwrap_or(dir.path());
    let (raw, config) = recording(dir_path);
    let (a, b) = (dir_path.join("a"), dir_path.join("b"));
    replay(&raw, &config, &a);
    replay(&raw, &config, &b);
    let (a, b) = (files(&a), files(&b));
    let names = |f: &[(String, Vec<u8>)]| f.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    eprintln!("{:?}", names(&a));
    assert!(a.len() >= 2, "40 s of data in 10 s files: {:?}", names(&a));
    assert_eq!(names(&a), names(&b), "the replays named their files differently");
    // Named by the data's time (the scenario starts 2024-06-12T09:00:00Z).
    assert!(names(&a)[0].contains("20240612T0900"), "{:?}", names(&a));
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!(
            x == y,
            "{name} differs between the two replays ({} vs {} bytes)",
            x.len(),
            y.len()
        );
    }
    // Deterministic and whole: an indexed reader (Python's, through the
    // summary's channels and schemas) reads every file.
    if seafuse_tests::python_mcap() {
        for (name, _) in &a {
            let path = dir_path.join("a").join(name);
            let out = std::process::Command::new("python3")
                .args(["-c", PY_INDEXED])
                .arg(&path)
                .output()
                .unwrap();
            let stdout = String::from_utf8_lossy(&out.stdout);
            assert!(out.status.success(), "{name}: {}", String::from_utf8_lossy(&out.stderr));
            let n: u64 = stdout.trim().parse().unwrap_or(0);
            assert!(n > 0, "{name}: the indexed reader found no message: {stdout}");
        }
    }
}

/// Messages an indexed (seeking) read of the file finds, through its summary.
const PY_INDEXED: &str = r#"
import sys
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    r = make_reader(f)
    s = r.get_summary()
    assert s is not None and s.channels and s.schemas, "summary without channels or schemas"
    print(sum(1 for _ in r.iter_messages()))
"#;
