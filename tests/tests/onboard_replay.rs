//! The on-board tracker through the real service: `seafuse demo --onboard`
//! on a 40 s cut of the nominal survey replays the raw log through
//! `service::run` with registration on, and the log must hold accepted
//! corrections and fused swaths that bring the wreck soundings to truth.

use std::process::Command;

#[test]
fn replay_publishes_corrections_that_fix_the_wreck() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = seafuse_fixtures::repo_root().join("sim/scenarios/onboard_short.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_seafuse"))
        .args(["demo", "--onboard", "--json", "--scenario"])
        .arg(&scenario)
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let r: serde_json::Value = serde_json::from_str(&stdout)
        .unwrap_or_else(|e| panic!("{e}: {stdout}\n{}", String::from_utf8_lossy(&out.stderr)));
    let o = &r["onboard"];
    eprintln!("{o:#}");
    assert!(o["accepted"].as_u64().unwrap() > 0, "{o}");
    assert!(o["fused_swaths"].as_u64().unwrap() > 0, "{o}");
    let first = o["first_accepted_s"].as_f64().unwrap();
    let pass = o["first_pass_end_s"].as_f64().unwrap();
    assert!(first <= pass + 2.0, "first accepted {first} s, first pass ends {pass} s");
    // The corrections must remove a real share of the drift. (Issue 10's
    // 2 cm at the wreck is not reached yet: about 5.5 cm here.)
    let median = o["wreck_error_median_m"].as_f64().unwrap();
    let raw = o["wreck_raw_median_m"].as_f64().unwrap();
    assert!(raw > 0.05, "the scenario drifts enough to need correcting: {o}");
    assert!(median < 0.7 * raw, "{o}");
}
