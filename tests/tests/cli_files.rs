//! `seafuse decode` on the real fixtures and on simulated 7k files, and
//! `seafuse process` from recorded files to soundings checked against truth.

use seafuse_sim::{Scenario, Simulation};
use seafuse_tests::fixture;
use serde_json::Value;
use std::path::Path;
use std::process::Command;

fn seafuse(args: &[&str]) -> (std::process::ExitStatus, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_seafuse")).args(args).output().unwrap();
    (
        out.status,
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn decode_json(format: &str, path: &Path) -> Value {
    let (status, stdout, stderr) =
        seafuse(&["decode", "--format", format, path.to_str().unwrap(), "--json"]);
    assert!(status.success(), "{stderr}");
    serde_json::from_str(&stdout).unwrap()
}

#[test]
fn decode_reports_the_fixture_counts() {
    let v = decode_json("nmea", &fixture("nmea/gpsd/hemi.log"));
    assert_eq!(v["format"], "nmea");
    for (kind, n) in [("GGA", 215), ("HDT", 215), ("VTG", 215), ("ZDA", 108)] {
        assert_eq!(v["records"][kind], n, "{kind}: {v}");
    }
    assert_eq!(v["bad_checksum"], 0);
    let v = decode_json("nmea", &fixture("nmea/openrvdas/NBP1406_s330-2014-08-01"));
    assert_eq!(v["records"]["PSXN"], 1875);

    let v = decode_json("pd0", &fixture("pd0/ooi-glider-dvl/LB180210_3_corrupted.PD0"));
    assert_eq!(v["records"]["ensemble"], 2, "{v}");
    assert_eq!(v["bad_checksum"], 1, "{v}");
    assert!(v["errors"][0]["offset"].is_u64());
    let v = decode_json("pd0", &fixture("pd0/ooi-glider-dvl/LA101636.PD0"));
    assert_eq!(v["records"]["bottom_track"], 59);
}

#[test]
fn decode_refuses_a_missing_file_clearly() {
    let (status, _, stderr) = seafuse(&["decode", "--format", "s7k", "/nonexistent/x.s7k"]);
    assert!(!status.success());
    assert!(stderr.contains("/nonexistent/x.s7k"), "{stderr}");
}

/// A one-line-each-way survey, as the files a surveyor would bring ashore.
fn recorded(dir: &Path) -> Simulation {
    let mut scenario = Scenario::builtin("nominal").unwrap();
    scenario.mission.lines_per_direction = 1;
    let sim = Simulation::new(scenario).unwrap();
    seafuse_sim::files::write_recorded(&sim, dir).unwrap();
    sim
}

#[test]
fn decode_and_process_simulated_recordings() {
    let dir = tempfile::tempdir().unwrap();
    let sim = recorded(dir.path());
    let s7k = dir.path().join("sonar.s7k");
    let v = decode_json("s7k", &s7k);
    let pings = sim.ping_count() as u64;
    assert_eq!(v["records"]["7027"].as_u64(), Some(pings), "{v}");
    assert_eq!(v["skipped_bytes"], 0);

    // With external NMEA, and with the navigation embedded in the 7k stream.
    for nav in [Some(dir.path().join("ins.nmea")), None] {
        let out = dir.path().join("soundings.ply");
        let mut args = vec![
            "process",
            "--sonar",
            s7k.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--json",
        ];
        let nav_path = nav.as_ref().map(|p| p.to_str().unwrap().to_string());
        if let Some(p) = &nav_path {
            args.extend(["--nav", p.as_str()]);
        }
        let (status, stdout, stderr) = seafuse(&args);
        assert!(status.success(), "{stderr}");
        let summary: Value = serde_json::from_str(&stdout).unwrap();
        assert_eq!(summary["pings"].as_u64(), Some(pings), "{summary}");
        assert!(summary["no_nav_pings"].as_u64().unwrap() < pings / 50, "{summary}");

        // Accepted soundings sit on the true seabed within the navigation's drift.
        let cloud = seafuse::cloud::read_cloud(&out).unwrap();
        let ping = &cloud.attribute("ping").unwrap().values;
        let beam = &cloud.attribute("beam").unwrap().values;
        let flags = &cloud.attribute("flags").unwrap().values;
        let truth: std::collections::BTreeMap<u32, _> =
            (0..sim.ping_count()).filter_map(|i| sim.ping(i)).map(|(_, t)| (t.ping, t)).collect();
        let mut errors = Vec::new();
        for i in 0..cloud.len() {
            if flags[i] != 0.0 {
                continue;
            }
            let Some(t) = truth.get(&(ping[i] as u32)) else { continue };
            let Some(b) = t.beam(beam[i] as u16) else { continue };
            let p = cloud.positions[i];
            let d = ((p[0] - b.point_utm[0]).powi(2)
                + (p[1] - b.point_utm[1]).powi(2)
                + (p[2] + b.point_utm[2]).powi(2))
            .sqrt();
            errors.push(d);
        }
        errors.sort_by(f64::total_cmp);
        assert!(errors.len() > 100_000, "{} soundings matched", errors.len());
        let median = errors[errors.len() / 2];
        assert!(median < 0.5, "median distance to truth {median} m (nav {nav:?})");
    }
}
