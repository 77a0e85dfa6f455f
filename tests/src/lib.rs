//! Helpers for the end-to-end tests in `tests/tests/` and the load bench in
//! `tests/benches/`, which run `seafused` and `seafuse` together.
//!
//! The binaries belong to other packages, so Cargo gives these tests no
//! `CARGO_BIN_EXE_*`: [`binary`] finds them in the target directory the
//! test itself was built into. `cargo test --workspace` builds them first
//! (each binary's own package has integration tests); a run of this
//! package alone needs `cargo build --bins` (same profile) before it.

pub mod feed;
mod measure;
pub mod strace;
pub mod unit_filter;
pub mod viewer;

pub use measure::{Measured, run_measured};

pub use seafuse_fixtures::{fixture, repo_root};
use std::path::PathBuf;

/// The path of the workspace binary `name` (`seafused`, `seafuse`) built
/// with the same profile as the running test or bench.
///
/// # Panics
/// When the binary is not there, with the command that builds it: a test
/// that silently ran an older binary would prove nothing.
pub fn binary(name: &str) -> PathBuf {
    // A test runs from target/<profile>/deps/, a bench likewise; the
    // binaries sit in target/<profile>/.
    let exe = std::env::current_exe().unwrap_or_default();
    let profile_dir = exe.parent().and_then(|deps| deps.parent()).map(PathBuf::from);
    let path = profile_dir.unwrap_or_default().join(name);
    assert!(
        path.is_file(),
        "{} not built: run `cargo build --bins` with this test's profile (`--profile checked`) first, \
         or `cargo test --workspace`",
        path.display()
    );
    path
}

/// Whether python3 can import `mcap` and `zstandard`, the independent MCAP
/// reader. With `SEAFUSE_REQUIRE_PYTHON_MCAP` set (CI) a missing reader
/// fails the test instead of skipping the check.
pub fn python_mcap() -> bool {
    let ok = std::process::Command::new("python3")
        .args(["-c", "import mcap, zstandard"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        assert!(
            std::env::var_os("SEAFUSE_REQUIRE_PYTHON_MCAP").is_none(),
            "SEAFUSE_REQUIRE_PYTHON_MCAP is set but python3 cannot import mcap and zstandard"
        );
        eprintln!("SKIPPING the Python MCAP reader check: pip install mcap zstandard");
    }
    ok
}

/// Runs `seafuse demo --json` on the bundled scenario `scenario` (a file
/// name under `sim/scenarios/`) into `out`, and returns its JSON answer
/// (the paths of the logs it wrote, the figures). The exit status is left
/// to the caller's assertions on those figures.
pub fn run_demo(scenario: &str, out: &std::path::Path) -> serde_json::Value {
    let scenario = seafuse_fixtures::repo_root().join("sim/scenarios").join(scenario);
    let run = std::process::Command::new(binary("seafuse"))
        .args(["demo", "--json", "--scenario"])
        .arg(&scenario)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap_or_else(|e| panic!("cannot run seafuse demo: {e}"));
    let stdout = String::from_utf8_lossy(&run.stdout);
    serde_json::from_str(&stdout)
        .unwrap_or_else(|e| panic!("{e}: {stdout}\n{}", String::from_utf8_lossy(&run.stderr)))
}

/// `(log time, message bytes)` of `topic`, in the order written, over every
/// log file in `dir`: what two runs are compared by, message for message.
pub fn topic_messages(dir: &std::path::Path, topic: &str) -> Vec<(u64, Vec<u8>)> {
    let mut out = Vec::new();
    for f in seafuse_log::log_files_in(dir).unwrap() {
        let bytes = std::fs::read(&f).unwrap();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            if m.channel.topic == topic {
                out.push((m.log_time, m.data.into_owned()));
            }
        }
    }
    out
}
