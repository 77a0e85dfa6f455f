//! `seafused --check-config` on the example config and on broken ones.

use seafuse_tests::repo_root;
use std::process::Command;

#[test]
fn the_example_config_checks_clean() {
    let out = Command::new(env!("CARGO_BIN_EXE_seafused"))
        .arg("--check-config")
        .arg(repo_root().join("deploy/seafused.toml"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn a_bad_config_is_refused_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, "[log]\nflush_period_s = 60.0\n[health]\nsokcet = \"/tmp/x\"\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_seafused"))
        .arg("--check-config")
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml") && err.contains("sokcet"), "{err}");

    std::fs::write(&path, "[log]\nflush_period_s = 60.0\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_seafused"))
        .arg("--check-config")
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("log.flush_period_s") && err.contains("60"), "{err}");
}
