//! `deploy/seafused.service` passes `systemd-analyze verify` and its
//! exposure stays low. CI installs systemd (for `systemd-analyze` only);
//! elsewhere the test says it was skipped.

use seafuse_tests::repo_root;
use std::process::Command;

fn analyze_available() -> bool {
    let found = Command::new("systemd-analyze").arg("--version").output().is_ok();
    if !found {
        assert!(std::env::var_os("CI").is_none(), "CI must install systemd-analyze");
        eprintln!("skipped: systemd-analyze not installed");
    }
    found
}

/// The unit as installed, with ExecStart pointing at the binary under test
/// (verify checks that the executable exists).
fn unit_under_test(dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(repo_root().join("deploy/seafused.service")).unwrap();
    let text = text.replace("/usr/local/bin/seafused", env!("CARGO_BIN_EXE_seafused"));
    let path = dir.join("seafused.service");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn unit_verifies_clean() {
    if !analyze_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let unit = unit_under_test(dir.path());
    let out = Command::new("systemd-analyze").arg("verify").arg(&unit).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && stderr.trim().is_empty(), "{stderr}");
}

#[test]
fn unit_exposure_is_low() {
    if !analyze_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let unit = unit_under_test(dir.path());
    let out = Command::new("systemd-analyze")
        .args(["security", "--offline=true", "--no-pager"])
        .arg(&unit)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let level = text
        .lines()
        .find_map(|l| l.split("Overall exposure level for seafused.service:").nth(1))
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|n| n.parse::<f64>().ok())
        .unwrap_or_else(|| panic!("no exposure level in:\n{text}"));
    eprintln!("systemd-analyze security exposure: {level}");
    assert!(level <= 2.5, "exposure {level} too high:\n{text}");
}
