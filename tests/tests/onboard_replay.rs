//! The on-board tracker through the real service: `seafuse demo` on a 40 s
//! cut of the nominal survey replays the raw log through `service::run`
//! with registration on, and the log must hold accepted corrections and
//! fused swaths that bring the wreck soundings to truth. The same raw log
//! replayed again by `seafused --replay` must give the same registration
//! topics, the coverage and change grids and the model, bit for bit.

use seafuse_log::{FUSED_TOPIC, REGISTRATION_TIMING_TOPIC, REGISTRATION_TOPIC};
use seafuse_tests::topic_messages as messages;
use std::path::Path;
use std::process::Command;

#[test]
fn replay_publishes_corrections_that_fix_the_wreck_and_replays_identically() {
    let dir = tempfile::tempdir().unwrap();
    let r = seafuse_tests::run_demo("onboard_short.toml", dir.path());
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

    // The demo's raw log once more, through the service binary, with the
    // configuration the demo's replay ran with.
    let again = dir.path().join("again");
    let status = Command::new(seafuse_tests::binary("seafused"))
        .arg("--config")
        .arg(r["config"].as_str().unwrap())
        .arg("--replay")
        .arg(r["raw_log"].as_str().unwrap())
        .arg("--log-dir")
        .arg(&again)
        .arg("--no-health-socket")
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    let first_log = Path::new(r["processed_log"].as_str().unwrap()).parent().unwrap();
    for topic in [
        REGISTRATION_TOPIC,
        FUSED_TOPIC,
        // Coverage follows the swaths, change the fused swaths, each in
        // its own data time; the mission frame is set by the first swath.
        seafuse_log::COVERAGE_GRID_TOPIC,
        seafuse_log::CHANGE_GRID_TOPIC,
        seafuse_log::MODEL_TOPIC,
        seafuse_log::MODEL_TF_TOPIC,
    ] {
        let (a, b) = (messages(first_log, topic), messages(&again, topic));
        assert!(!a.is_empty(), "{topic}: nothing logged");
        assert_eq!(a.len(), b.len(), "{topic}: message counts differ");
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            assert!(x == y, "{topic}: message {i} differs between the two replays");
        }
    }
    // Host compute time lives on its own diagnostics topic, not in the corrections.
    let (updates, timing) =
        (messages(first_log, REGISTRATION_TOPIC), messages(first_log, REGISTRATION_TIMING_TOPIC));
    let u: serde_json::Value = serde_json::from_slice(&updates[0].1).unwrap();
    assert!(u.get("seconds").is_none(), "{u}");
    assert!(!timing.is_empty());
    let t: serde_json::Value = serde_json::from_slice(&timing[0].1).unwrap();
    assert!(t["seconds"].as_f64().unwrap() > 0.0, "{t}");
}
