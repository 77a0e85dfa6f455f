//! The README's first command end to end: `seafuse demo` simulates the
//! nominal survey, replays it through the pipeline with the on-board
//! tracker and must stay within its bounds against the simulator's truth.

use std::process::Command;

#[test]
fn demo_runs_within_bounds() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_seafuse"))
        .args(["demo", "--json", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert!(r["failures"].as_array().unwrap().is_empty(), "{r}");
    assert!(r["outlier_recall"].as_f64().unwrap() >= 0.95, "{r}");
    assert!(r["good_flagged_fraction"].as_f64().unwrap() <= 0.03, "{r}");
    assert!(r["soundings"].as_u64().unwrap() > 1_000_000, "{r}");
    let g = &r["registration"];
    assert!(
        g["wreck_error_median_m"].as_f64().unwrap() < g["wreck_drift_median_m"].as_f64().unwrap()
    );
    // The sonar clock runs 0.35 s fast and 20 ppm off: the clock model must
    // have found it, with most pings on PPS-disciplined time.
    let c = &r["clock"];
    assert_eq!(c["pps_state"], "locked", "{c}");
    assert!(c["sonar_offset_error_us"].as_f64().unwrap().abs() < 100.0, "{c}");
    assert!((c["sonar_offset_truth_s"].as_f64().unwrap() + 0.35).abs() < 0.01, "{c}");
    assert!(
        c["ping_time"]["pps"].as_u64().unwrap() as f64 > 0.9 * r["pings"].as_f64().unwrap(),
        "{c}"
    );
    // The on-board tracker runs by default and is scored against truth.
    let o = &r["onboard"];
    assert!(o["accepted"].as_u64().unwrap() > 0, "{o}");
    assert!(
        o["wreck_error_median_m"].as_f64().unwrap() < o["wreck_raw_median_m"].as_f64().unwrap(),
        "{o}"
    );
    for f in ["raw_log", "processed_log", "fused_cloud", "config"] {
        assert!(std::path::Path::new(r[f].as_str().unwrap()).is_file(), "{f}: {r}");
    }
}
