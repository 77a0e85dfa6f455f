//! What an operator reads: seafused's stderr without colour codes when it
//! is not a terminal, with syslog priorities when it is the journal's
//! stream, and its warnings on the MCAP `/log` topic too. The warning is
//! a real one: the sonar's address refuses the connection.

use seafuse_log::{Decoded, LogLevel, LogReader, log_files_in};
use std::os::unix::fs::MetadataExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A loopback port nobody listens on.
fn refused_address() -> String {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    drop(listener);
    addr.to_string()
}

/// Runs seafused live until its stderr has three reconnect warnings, stops it
/// with SIGTERM; returns its stderr. `journal`: `JOURNAL_STREAM` names the
/// stderr file, as systemd sets it.
fn run(dir: &Path, journal: bool) -> String {
    let config = dir.join("seafused.toml");
    let text = format!(
        "[vehicle]\nname = \"test\"\n[log]\ndir = \"{}\"\nmin_free_mib = 0\n[sensors.sonar]\nname = \"sonar\"\naddress = \"{}\"\n",
        dir.join("log").display(),
        refused_address()
    );
    std::fs::write(&config, text).unwrap();
    let stderr_path = dir.join("stderr");
    let stderr = std::fs::File::create(&stderr_path).unwrap();
    let meta = stderr.metadata().unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_seafused"));
    cmd.arg("--config").arg(&config).arg("--no-health-socket").env_remove("RUST_LOG");
    cmd.env_remove("JOURNAL_STREAM");
    if journal {
        cmd.env("JOURNAL_STREAM", format!("{}:{}", meta.dev(), meta.ino()));
    }
    let mut child = cmd.stdout(Stdio::null()).stderr(stderr).spawn().unwrap();
    // Watchdog against a hang, not a timed assertion.
    let deadline = Instant::now() + Duration::from_secs(60);
    // The third attempt (0.1 s, 0.2 s, 0.4 s apart): the first can come
    // before the log is open, and only warnings after that reach `/log`.
    while std::fs::read_to_string(&stderr_path).unwrap().matches("reconnecting").count() < 3 {
        assert!(Instant::now() < deadline, "no reconnect warning");
        std::thread::sleep(Duration::from_millis(50));
    }
    let killed = Command::new("kill").arg("-TERM").arg(child.id().to_string()).status().unwrap();
    assert!(killed.success());
    assert!(child.wait().unwrap().success());
    std::fs::read_to_string(&stderr_path).unwrap()
}

fn warnings_on_log_topic(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    for f in log_files_in(&dir.join("log")).unwrap() {
        for m in LogReader::open(&f).unwrap().flatten() {
            if m.topic() == seafuse_log::LOG_TOPIC
                && let Ok(Decoded::Log(l)) = m.decode()
                && l.level == LogLevel::Warning
            {
                out.push(l.message);
            }
        }
    }
    out
}

#[test]
fn plain_stderr_has_no_colour_and_the_warning_reaches_the_log_topic() {
    let dir = tempfile::tempdir().unwrap();
    let stderr = run(dir.path(), false);
    assert!(!stderr.contains("\x1b["), "colour codes in a file: {stderr}");
    assert!(!stderr.contains("<4>"), "priority prefixes outside the journal: {stderr}");
    let warnings = warnings_on_log_topic(dir.path());
    assert!(
        warnings.iter().any(|w| w.contains("reconnecting") && w.contains("sonar")),
        "{warnings:?}"
    );
}

#[test]
fn the_journal_stream_gets_syslog_priorities() {
    let dir = tempfile::tempdir().unwrap();
    let stderr = run(dir.path(), true);
    assert!(!stderr.contains("\x1b["), "{stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert!(lines.iter().all(|l| l.starts_with('<')), "a line without its priority: {stderr}");
    assert!(lines.iter().any(|l| l.starts_with("<4>") && l.contains("reconnecting")), "{stderr}");
    assert!(lines.iter().any(|l| l.starts_with("<6>")), "{stderr}");
}
