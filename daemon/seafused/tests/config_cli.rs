//! `seafused --check-config` on the example config and on broken ones.

use seafuse_fixtures::repo_root;
use std::path::Path;
use std::process::{Command, Output};

/// `seafused --check-config <path>`, logging into a fresh directory (the
/// check also proves `log.dir` takes a file; the example's is the vehicle's).
fn check_config(path: &Path) -> Output {
    let log = tempfile::tempdir().unwrap();
    Command::new(env!("CARGO_BIN_EXE_seafused"))
        .arg("--check-config")
        .arg(path)
        .arg("--log-dir")
        .arg(log.path())
        .output()
        .unwrap()
}

#[test]
fn the_example_config_checks_clean() {
    let out = check_config(&repo_root().join("deploy/seafused.toml"));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn a_bad_config_is_refused_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, "[log]\nflush_period_s = 60.0\n[health]\nsokcet = \"/tmp/x\"\n").unwrap();
    let out = check_config(&path);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml") && err.contains("sokcet"), "{err}");

    std::fs::write(&path, "[log]\nflush_period_s = 60.0\n").unwrap();
    let out = check_config(&path);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("log.flush_period_s") && err.contains("60"), "{err}");
}

#[test]
fn the_retired_placement_keys_are_refused_naming_registration_placement() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("old.toml");
    std::fs::write(
        &path,
        "[coverage]\nmodel_to_utm = [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]\n\
         [registration.onboard]\nmodel_to_utm = [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]\n",
    )
    .unwrap();
    let out = check_config(&path);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    for key in ["coverage.model_to_utm", "registration.onboard.model_to_utm"] {
        assert!(err.contains(key), "{key}: {err}");
    }
    assert!(err.contains("registration.placement"), "{err}");

    // The example's commented placement, switched on, checks clean in both forms.
    let example = std::fs::read_to_string(repo_root().join("deploy/seafused.toml")).unwrap();
    for uncomment in [
        &["# [registration.placement]", "# matrix = "][..],
        &["# [registration.placement]", "# origin = "],
    ] {
        let mut text = example.clone();
        for line in uncomment {
            text = text.replace(line, &line[2..]);
        }
        std::fs::write(&path, text).unwrap();
        let out = check_config(&path);
        assert!(out.status.success(), "{uncomment:?}: {}", String::from_utf8_lossy(&out.stderr));
    }
}
