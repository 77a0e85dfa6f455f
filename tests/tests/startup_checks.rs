//! Start-up fails loudly or not at all: `seafused` that cannot make or
//! write its log directory exits non-zero naming it (systemd restarts it)
//! instead of running the dive without a log, and `--check-config` (the
//! unit's `ExecStartPre=`) refuses a missing or lying model and a log
//! directory that takes no file with exit 2, naming the key.
//!
//! The tests may run as root, which permission bits do not stop. A log
//! directory that cannot be created is a path under a regular file (ENOTDIR
//! for anyone); a directory that takes no file is, for root, `/proc/self`
//! (procfs refuses new files to root too), otherwise a mode 0555 directory.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn config(dir: &Path, log_dir: &Path, extra: &str) -> PathBuf {
    let path = dir.join("seafused.toml");
    let text = format!(
        "[log]\ndir = \"{}\"\n[health]\nsocket = \"{}\"\n{extra}",
        log_dir.display(),
        dir.join("health.sock").display()
    );
    std::fs::write(&path, text).unwrap();
    path
}

/// A directory this process cannot create a file in, whoever it runs as.
fn unwritable_dir(dir: &Path) -> PathBuf {
    // SAFETY: getuid has no preconditions.
    if unsafe { libc::getuid() } == 0 {
        return PathBuf::from("/proc/self");
    }
    use std::os::unix::fs::PermissionsExt;
    let ro = dir.join("read-only");
    std::fs::create_dir(&ro).unwrap();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    ro
}

/// A log directory that cannot be created: its parent is a regular file.
fn uncreatable_dir(dir: &Path) -> PathBuf {
    let file = dir.join("file");
    std::fs::write(&file, b"not a directory").unwrap();
    file.join("log")
}

/// `seafused --config`, run until it exits (a watchdog, not a measurement).
fn run_service(config: &Path) -> Output {
    let mut child = Command::new(seafuse_tests::binary("seafused"))
        .arg("--config")
        .arg(config)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            panic!("seafused kept running without a usable log directory");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    child.wait_with_output().unwrap()
}

fn check_config(config: &Path) -> Output {
    Command::new(seafuse_tests::binary("seafused"))
        .arg("--check-config")
        .arg(config)
        .output()
        .unwrap()
}

#[test]
fn a_log_directory_that_cannot_be_made_stops_the_service() {
    let dir = tempfile::tempdir().unwrap();
    for log_dir in [uncreatable_dir(dir.path()), unwritable_dir(dir.path())] {
        let out = run_service(&config(dir.path(), &log_dir, ""));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{}: {err}", log_dir.display());
        assert!(err.contains(&log_dir.display().to_string()), "{}: {err}", log_dir.display());
    }
}

fn model(dir: &Path) -> PathBuf {
    let path = dir.join("wreck.ply");
    let cloud = seafuse_core::cloud::PointCloud::from_positions(
        (0..100).map(|i| [f64::from(i % 10), f64::from(i / 10), 0.5]).collect(),
    );
    seafuse_core::cloud::write_cloud(&path, &cloud, None).unwrap();
    path
}

#[test]
fn check_config_opens_the_model_and_proves_the_log_directory() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("log");
    std::fs::create_dir(&log).unwrap();
    let good = model(dir.path());
    let with_model = |m: &Path| format!("[registration]\nmodel = \"{}\"\n", m.display());

    let out = check_config(&config(dir.path(), &log, &with_model(&good)));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(std::fs::read_dir(&log).unwrap().count(), 0, "the probe file is removed");

    let lying = dir.path().join("lying.ply");
    let mut bytes = std::fs::read(&good).unwrap();
    bytes.truncate(bytes.len() - 100);
    std::fs::write(&lying, bytes).unwrap();
    let cases = [
        (
            with_model(&dir.path().join("missing.ply")),
            log.clone(),
            "registration.model",
            "missing.ply",
        ),
        (with_model(&lying), log.clone(), "registration.model", "lying.ply"),
        (String::new(), uncreatable_dir(dir.path()), "log.dir", "file/log"),
        (String::new(), unwritable_dir(dir.path()), "log.dir", ""),
    ];
    for (extra, log_dir, key, names) in cases {
        let out = check_config(&config(dir.path(), &log_dir, &extra));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{key} {names}: {err}");
        assert!(err.contains(key) && err.contains(names), "{key} {names}: {err}");
        assert!(err.contains(&log_dir.display().to_string()) || key != "log.dir", "{err}");
    }
}
