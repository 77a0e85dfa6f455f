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
    let seafused = seafuse_tests::binary("seafused");
    let text = text.replace("/usr/local/bin/seafused", &seafused.display().to_string());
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
    let level = exposure_level(&text);
    eprintln!("systemd-analyze security exposure: {level}");
    assert!(level <= 2.5, "exposure {level} too high:\n{text}");
}

/// `deploy/install.sh` staged into a temporary root (`DESTDIR`): binaries,
/// config and unit land where the unit expects them, a second run keeps an
/// edited config, and the installed unit verifies clean against that root.
#[test]
fn install_script_stages_a_tree_whose_unit_verifies() {
    use std::os::unix::fs::PermissionsExt;
    let root = tempfile::tempdir().unwrap();
    let seafused = seafuse_tests::binary("seafused");
    // install.sh installs both binaries from here.
    seafuse_tests::binary("seafuse");
    let bin_dir = seafused.parent().unwrap();
    let install = |prefix: &str| {
        let out = Command::new("bash")
            .arg(repo_root().join("deploy/install.sh"))
            .env("DESTDIR", root.path())
            .env("PREFIX", prefix)
            .env("BIN_DIR", bin_dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "install.sh: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    };
    install("/usr/local");
    let at = |p: &str| root.path().join(p.trim_start_matches('/'));
    let mode = |p: &str| std::fs::metadata(at(p)).unwrap().permissions().mode() & 0o7777;
    for bin in ["/usr/local/bin/seafused", "/usr/local/bin/seafuse"] {
        assert_eq!(mode(bin), 0o755, "{bin}");
    }
    assert_eq!(
        std::fs::read(at("/usr/local/bin/seafused")).unwrap(),
        std::fs::read(&seafused).unwrap()
    );
    let config = "/etc/seafuse/seafused.toml";
    assert_eq!(mode(config), 0o640);
    assert_eq!(
        std::fs::read_to_string(at(config)).unwrap(),
        std::fs::read_to_string(repo_root().join("deploy/seafused.toml")).unwrap()
    );
    let unit_path = "/etc/systemd/system/seafused.service";
    assert_eq!(mode(unit_path), 0o644);
    assert_eq!(mode("/var/lib/seafuse/log"), 0o750);
    let unit = std::fs::read_to_string(at(unit_path)).unwrap();
    assert!(unit.contains("ExecStart=/usr/local/bin/seafused --config /etc/seafuse/seafused.toml"));

    // An integrator's edit survives a reinstall; another prefix moves the unit's commands.
    let edited = std::fs::read_to_string(at(config)).unwrap().replace("gavia", "gavia2");
    std::fs::write(at(config), &edited).unwrap();
    install("/opt/seafuse");
    assert_eq!(std::fs::read_to_string(at(config)).unwrap(), edited);
    let unit = std::fs::read_to_string(at(unit_path)).unwrap();
    assert!(unit.contains("ExecStart=/opt/seafuse/bin/seafused "), "{unit}");
    assert!(at("/opt/seafuse/bin/seafused").exists());
    install("/usr/local");

    if !analyze_available() {
        return;
    }
    // verify resolves the unit's dependencies (sysinit.target, ...) under
    // the root too: give it the host's stock units.
    let units = at("/usr/lib/systemd");
    std::fs::create_dir_all(&units).unwrap();
    let cp =
        Command::new("cp").args(["-a", "/usr/lib/systemd/system"]).arg(&units).status().unwrap();
    assert!(cp.success());
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .arg(format!("--root={}", root.path().display()))
        .arg(unit_path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && stderr.trim().is_empty(), "{stderr}");
    let out = Command::new("systemd-analyze")
        .args(["security", "--offline=true", "--no-pager"])
        .arg(format!("--root={}", root.path().display()))
        .arg(unit_path)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let level = exposure_level(&text);
    eprintln!("installed unit: systemd-analyze security exposure {level}");
    assert!(level <= 2.5, "{text}");
}

/// The overall exposure level `systemd-analyze security` gives the unit.
fn exposure_level(text: &str) -> f64 {
    text.lines()
        .find_map(|l| l.split("Overall exposure level for seafused.service:").nth(1))
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|n| n.parse::<f64>().ok())
        .unwrap_or_else(|| panic!("no exposure level in:\n{text}"))
}
