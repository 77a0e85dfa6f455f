//! `seafuse decode` on the real fixtures and on simulated 7k files, and
//! `seafuse process` from recorded files to soundings checked against truth.

use seafuse_fixtures::fixture;
use seafuse_sim::{Scenario, Simulation};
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
        // External navigation is on the INS clock, the sonar 0.35 s off it:
        // its offset is stated, as an integrator would (embedded navigation
        // is stamped on the sonar's own clock and needs none).
        let first = sim.ping(0).unwrap().0.stamp;
        let config = dir.path().join("offset.toml");
        let offset = (first.utc_ns - first.sensor_ns) as f64 / 1e9;
        std::fs::write(&config, format!("[time.offset_s]\nsonar = {offset}\n")).unwrap();
        let config = config.to_str().unwrap().to_string();
        if let Some(p) = &nav_path {
            args.extend(["--nav", p.as_str(), "--config", config.as_str()]);
        }
        let (status, stdout, stderr) = seafuse(&args);
        assert!(status.success(), "{stderr}");
        let summary: Value = serde_json::from_str(&stdout).unwrap();
        assert_eq!(summary["pings"].as_u64(), Some(pings), "{summary}");
        assert!(summary["no_nav_pings"].as_u64().unwrap() < pings / 50, "{summary}");

        // Accepted soundings sit on the true seabed within the navigation's drift.
        let cloud = seafuse_core::cloud::read_cloud(&out).unwrap();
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

/// Median distance of the accepted soundings of `out` to the simulator's truth.
fn median_error(out: &Path, sim: &Simulation) -> f64 {
    let cloud = seafuse_core::cloud::read_cloud(out).unwrap();
    let ping = &cloud.attribute("ping").unwrap().values;
    let beam = &cloud.attribute("beam").unwrap().values;
    let flags = &cloud.attribute("flags").unwrap().values;
    let truth: std::collections::BTreeMap<u32, _> =
        (0..sim.ping_count()).filter_map(|i| sim.ping(i)).map(|(_, t)| (t.ping, t)).collect();
    let mut errors: Vec<f64> = (0..cloud.len())
        .filter(|&i| flags[i] == 0.0)
        .filter_map(|i| {
            let b = truth.get(&(ping[i] as u32))?.beam(beam[i] as u16)?;
            let p = cloud.positions[i];
            Some(
                ((p[0] - b.point_utm[0]).powi(2)
                    + (p[1] - b.point_utm[1]).powi(2)
                    + (p[2] + b.point_utm[2]).powi(2))
                .sqrt(),
            )
        })
        .collect();
    errors.sort_by(f64::total_cmp);
    errors[errors.len() / 2]
}

#[test]
fn process_with_nmea_and_pd0_nav_a_known_sonar_clock_offset_and_every_format() {
    let dir = tempfile::tempdir().unwrap();
    let sim = recorded(dir.path());
    let s7k = dir.path().join("sonar.s7k");
    let nmea = dir.path().join("ins.nmea");
    let pd0 = dir.path().join("dvl.pd0");
    let bytes: Vec<u8> = sim.dvl().iter().flat_map(seafuse_sim::wire::dvl).collect();
    std::fs::write(&pd0, bytes).unwrap();
    let locked = sim.dvl().iter().filter(|d| d.altitude.is_some()).count() as u64;
    let run = |out: &Path, extra: &[&str]| -> Value {
        let mut args = vec!["process", "--sonar", s7k.to_str().unwrap()];
        args.extend(["--out", out.to_str().unwrap(), "--json"]);
        args.extend(extra);
        let (status, stdout, stderr) = seafuse(&args);
        assert!(status.success(), "{stderr}");
        serde_json::from_str(&stdout).unwrap()
    };

    // The sonar's clock runs 0.35 s fast: files carry no receive times to
    // find that, so the surveyor states it, as desktop software asks.
    let ply = dir.path().join("raw_time.ply");
    let plain = run(&ply, &["--nav", nmea.to_str().unwrap(), pd0.to_str().unwrap()]);
    let first = sim.ping(0).unwrap().0.stamp;
    let offset = (first.utc_ns - first.sensor_ns) as f64 / 1e9;
    let config = dir.path().join("offset.toml");
    std::fs::write(&config, format!("[time.offset_s]\nsonar = {offset}\n")).unwrap();
    let cfg = config.to_str().unwrap();
    let corrected_ply = dir.path().join("corrected.ply");
    let corrected = run(
        &corrected_ply,
        &["--config", cfg, "--nav", nmea.to_str().unwrap(), pd0.to_str().unwrap()],
    );
    let nmea_only = run(&dir.path().join("nmea_only.ply"), &["--nav", nmea.to_str().unwrap()]);
    // The PD0 ensembles with bottom lock are navigation (altitude) samples too.
    assert_eq!(
        plain["nav_samples"].as_u64().unwrap(),
        nmea_only["nav_samples"].as_u64().unwrap() + locked,
        "{plain} {nmea_only}"
    );
    let (before, after) = (median_error(&ply, &sim), median_error(&corrected_ply, &sim));
    println!(
        "process: median to truth {before:.3} m with the sonar clock as is, {after:.3} m with its offset"
    );
    assert!(after < before - 0.05, "{before} -> {after}");
    for key in ["pings", "soundings", "accepted", "no_nav_pings", "first_ping_utc_ns", "span_s"] {
        assert!(!corrected[key].is_null(), "{key}: {corrected}");
    }
    assert!(corrected["span_s"].as_f64().unwrap() > 10.0, "{corrected}");

    // The same soundings as xyz (z negative down) and LAS with the attributes.
    let soundings = corrected["soundings"].as_u64().unwrap() as usize;
    let ply_cloud = seafuse_core::cloud::read_cloud(&corrected_ply).unwrap();
    for ext in ["xyz", "las"] {
        let out = dir.path().join(format!("corrected.{ext}"));
        run(&out, &["--config", cfg, "--nav", nmea.to_str().unwrap()]);
        let cloud = seafuse_core::cloud::read_cloud(&out).unwrap();
        assert_eq!(cloud.len(), soundings, "{ext}");
        let z: Vec<f64> = cloud.positions.iter().map(|p| p[2]).filter(|z| *z != 0.0).collect();
        assert!(z.iter().all(|z| *z < 0.0), "{ext}: z must be negative down");
        let d = (cloud.positions[soundings / 2][0] - ply_cloud.positions[soundings / 2][0]).abs();
        assert!(d < 0.01, "{ext}: {d}");
        if ext == "las" {
            for a in ["ping", "beam", "flags", "uncertainty"] {
                assert!(cloud.attribute(a).is_some(), "LAS lacks {a}");
            }
            let flags = &cloud.attribute("flags").unwrap().values;
            let accepted = flags.iter().filter(|f| **f == 0.0).count() as u64;
            assert_eq!(accepted, corrected["accepted"].as_u64().unwrap());
        }
    }
    for a in ["ping", "beam", "flags", "uncertainty"] {
        assert!(ply_cloud.attribute(a).is_some(), "PLY lacks {a}");
    }
}

/// A recording whose navigation file holds more fixes than the live
/// service's buffer keeps (an INS at 400 Hz over the whole dive): every
/// ping still finds its fixes, the first ones too, since the navigation
/// goes in whole before the sonar.
#[test]
fn process_keeps_a_long_recordings_first_fixes() {
    let dir = tempfile::tempdir().unwrap();
    let mut scenario = Scenario::builtin("nominal").unwrap();
    scenario.mission.lines_per_direction = 1;
    scenario.sonar.ping_period_s = 0.25;
    scenario.ins.rate_hz = 400.0;
    let sim = Simulation::new(scenario).unwrap();
    seafuse_sim::files::write_recorded(&sim, dir.path()).unwrap();
    let fixes = sim.duration() * 400.0;
    assert!(fixes > 1.5 * seafuse_core::pose::MAX_SAMPLES as f64, "{fixes} fixes");
    let (s7k, nmea) = (dir.path().join("sonar.s7k"), dir.path().join("ins.nmea"));
    let out = dir.path().join("soundings.ply");
    let first = sim.ping(0).unwrap().0.stamp;
    let config = dir.path().join("offset.toml");
    let offset = (first.utc_ns - first.sensor_ns) as f64 / 1e9;
    std::fs::write(&config, format!("[time.offset_s]\nsonar = {offset}\n")).unwrap();
    let (status, stdout, stderr) = seafuse(&[
        "process",
        "--sonar",
        s7k.to_str().unwrap(),
        "--nav",
        nmea.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(status.success(), "{stderr}");
    let summary: Value = serde_json::from_str(&stdout).unwrap();
    let pings = sim.ping_count() as u64;
    assert_eq!(summary["pings"].as_u64(), Some(pings), "{summary}");
    assert!(summary["no_nav_pings"].as_u64().unwrap() < pings / 50, "{summary}");
    assert!(median_error(&out, &sim) < 0.5);

    // Streamed from disk in two passes, the file is byte for byte what the
    // whole recording processed in memory and written at once gives.
    let config = seafuse_config::Config::load(&config).unwrap();
    let (sonar, nav) = (std::fs::read(&s7k).unwrap(), std::fs::read(&nmea).unwrap());
    let files = [seafuse_core::pipeline::NavFile::at(&nmea, &nav)];
    let (swaths, _) = seafuse_core::pipeline::process_recorded(&config, &sonar, &files).unwrap();
    let whole = dir.path().join("whole.ply");
    let cloud = seafuse_core::sounding::soundings_cloud(&swaths, false);
    let epsg = swaths.first().and_then(|s| seafuse_core::sounding::utm_epsg(s.utm_zone));
    seafuse_core::cloud::write_cloud(&whole, &cloud, epsg).unwrap();
    assert!(std::fs::read(&whole).unwrap() == std::fs::read(&out).unwrap());
}
