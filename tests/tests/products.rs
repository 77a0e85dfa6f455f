//! Fused products on a simulated survey (`sim/scenarios/gap.toml`: three
//! parallel lines, the middle one over the wreck skipped), run the way a
//! surveyor would: `seafuse demo` writes the logs, the model and its
//! placement; `seafuse export` writes PLY / LAS / LAZ, read back by
//! independent readers (Python `laspy` + `lazrs`, `plyfile`); `seafuse
//! report` gives numbers that must equal `seafuse register --json` on the
//! exported soundings, and a coverage whose gap is where the skipped line
//! would have been, with the covered fraction the planned lines predict.

use seafuse::cloud::read_cloud;
use seafuse::coverage::Footprint;
use seafuse::log::{Decoded, LogReader, SWATH_TOPIC};
use seafuse_sim::{Scenario, Simulation};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn seafuse(args: &[&str]) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_seafuse")).args(args).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "seafuse {args:?}: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(stdout.lines().last().unwrap_or("null")).unwrap_or(Value::Null)
}

/// Whether python3 has `modules`; with SEAFUSE_REQUIRE_PYTHON_MCAP set (CI) a
/// missing module fails the test instead of skipping the cross-check.
fn python_has(modules: &str) -> bool {
    let ok = Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        assert!(
            std::env::var_os("SEAFUSE_REQUIRE_PYTHON_MCAP").is_none(),
            "SEAFUSE_REQUIRE_PYTHON_MCAP is set but python3 cannot import {modules}"
        );
        eprintln!(
            "SKIPPING the Python cross-check: python3 cannot import {modules} (bash deploy/dev-setup.sh)"
        );
    }
    ok
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

const READ_BACK: &str = r#"
import sys, json, numpy as np
path, kind, epsg = sys.argv[1], sys.argv[2], int(sys.argv[3])
names = ["ping", "beam", "flags", "uncertainty", "time", "corrected", "distance", "model_index", "model_sigma", "source"]
out = {}
if kind == "las":
    import laspy
    las = laspy.read(path)
    extra = list(las.point_format.extra_dimension_names)
    assert all(n in extra for n in names), extra
    src = np.asarray(las.point_source_id)
    assert (np.asarray(las["source"]) == src).all()
    keys = [v for v in las.header.vlrs if type(v).__name__ == "GeoKeyDirectoryVlr"]
    assert keys, [type(v).__name__ for v in las.header.vlrs]
    geo = {k.id: k.value_offset for k in keys[0].geo_keys}
    out["epsg"] = geo.get(3072)
    out["model_type"] = geo.get(1024)
    dist = np.asarray(las["distance"]); flags = np.asarray(las["flags"])
    x = np.asarray(las.x)
    out["header_points"] = int(las.header.point_count)
    rgb = np.stack([np.asarray(las.red), np.asarray(las.green), np.asarray(las.blue)], 1)
else:
    import plyfile
    ply = plyfile.PlyData.read(path)
    v = ply["vertex"]
    props = [p.name for p in v.properties]
    assert all(n in props for n in names + ["x", "y", "z", "red", "green", "blue"]), props
    crs = [c for c in ply.comments if c.startswith("crs EPSG:")]
    out["epsg"] = int(crs[0].split(":")[1]) if crs else None
    src = np.asarray(v["source"]); dist = np.asarray(v["distance"]); flags = np.asarray(v["flags"])
    x = np.asarray(v["x"])
    rgb = np.stack([np.asarray(v["red"]), np.asarray(v["green"]), np.asarray(v["blue"])], 1)
mb = src == 1
out["multibeam"] = int(mb.sum())
out["photogrammetry"] = int((src == 2).sum())
out["matched"] = int(np.isfinite(dist[mb]).sum())
out["pg_distance_finite"] = int(np.isfinite(dist[~mb]).sum())
out["flagged"] = int((flags[mb] != 0).sum())
out["coloured"] = int((rgb[mb].sum(1) > 0).sum())
out["easting_min"] = float(x.min())
print(json.dumps(out))
"#;

fn read_back(path: &Path, kind: &str, epsg: u64) -> Value {
    let out = Command::new("python3")
        .args(["-c", READ_BACK, s(path), kind, &epsg.to_string()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}: {}", path.display(), String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

struct Run {
    _dir: tempfile::TempDir,
    out: PathBuf,
    log: PathBuf,
    sim: Simulation,
}

fn gap_survey() -> Run {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let scenario = seafuse_fixtures::repo_root().join("sim/scenarios/gap.toml");
    let demo = Command::new(env!("CARGO_BIN_EXE_seafuse"))
        .args(["demo", "--json", "--scenario", s(&scenario), "--out", s(&out)])
        .output()
        .unwrap();
    // The demo's own bounds (recall, registration) are not this test's business; its files are.
    let r: Value = serde_json::from_slice(&demo.stdout)
        .unwrap_or_else(|_| panic!("{}", String::from_utf8_lossy(&demo.stderr)));
    let log = PathBuf::from(r["processed_log"].as_str().unwrap());
    let sim = Simulation::new(Scenario::from_file(&scenario).unwrap()).unwrap();
    Run { _dir: dir, out, log, sim }
}

#[test]
fn export_report_and_coverage_on_a_survey_with_a_skipped_line() {
    let run = gap_survey();
    let model = run.out.join("photogrammetry.ply");
    let place = run.out.join("model_to_utm.txt");
    let model_points = read_cloud(&model).unwrap().len() as u64;
    let swath_soundings: u64 = LogReader::open(&run.log)
        .unwrap()
        .with_topics([SWATH_TOPIC])
        .map(|m| match m.unwrap().decode().unwrap() {
            Decoded::Swath(s) => s.soundings.len() as u64,
            _ => 0,
        })
        .sum();
    let common = ["--model", s(&model), "--model-to-utm", s(&place)];

    // 1. Export to PLY, LAS and LAZ; read back independently.
    let python = python_has("laspy, lazrs, plyfile, numpy");
    for ext in ["ply", "las", "laz"] {
        let file = run.out.join(format!("fused.{ext}"));
        let mut args = vec!["export", s(&run.log), "--out", s(&file), "--json"];
        args.extend_from_slice(&common);
        let summary = seafuse(&args);
        assert_eq!(summary["multibeam"].as_u64(), Some(swath_soundings), "{summary}");
        assert_eq!(summary["photogrammetry"].as_u64(), Some(model_points), "{summary}");
        assert_eq!(summary["epsg"].as_u64(), Some(32633), "{summary}");
        assert_eq!(
            summary["corrected"].as_u64(),
            Some(0),
            "no corrections in a demo log: {summary}"
        );
        let notes = summary["notes"].to_string();
        assert!(
            notes.contains("uncorrected"),
            "the export must say the soundings are uncorrected: {notes}"
        );
        let matched = summary["matched"].as_u64().unwrap();
        assert!(matched > 50_000, "soundings over the model: {summary}");
        if !python {
            continue;
        }
        let back = read_back(&file, if ext == "ply" { "ply" } else { "las" }, 32633);
        assert_eq!(back["multibeam"].as_u64(), Some(swath_soundings), "{ext}: {back}");
        assert_eq!(back["photogrammetry"].as_u64(), Some(model_points), "{ext}: {back}");
        assert_eq!(back["epsg"].as_u64(), Some(32633), "{ext}: {back}");
        assert_eq!(back["matched"].as_u64(), Some(matched), "{ext}: {back}");
        assert_eq!(back["pg_distance_finite"].as_u64(), Some(0), "{ext}: {back}");
        assert!(back["flagged"].as_u64().unwrap() > 1000, "flags survive: {back}");
        assert!(back["coloured"].as_u64().unwrap() > 10_000, "model colours on soundings: {back}");
        // On the UTM grid, not in the model's local frame.
        assert!(back["easting_min"].as_f64().unwrap() > 400_000.0, "{back}");
        if ext != "ply" {
            assert_eq!(back["header_points"].as_u64(), Some(swath_soundings + model_points));
            assert_eq!(back["model_type"].as_u64(), Some(1), "projected CRS: {back}");
        }
    }

    // 2. The report's registration numbers are `seafuse register`'s on the exported soundings.
    let accepted = run.out.join("accepted.ply");
    seafuse(&[
        "export",
        s(&run.log),
        "--out",
        s(&accepted),
        "--source",
        "multibeam",
        "--accepted-only",
        "--soundings",
        "raw",
        "--json",
        common[0],
        common[1],
        common[2],
        common[3],
    ]);
    let reg = seafuse(&["register", "--model", s(&model), "--soundings", s(&accepted), "--json"]);
    assert_eq!(reg["ok"], Value::Bool(true), "{reg}");
    let report_dir = run.out.join("report");
    let mut args = vec!["report", s(&run.log), "--out", s(&report_dir)];
    args.extend_from_slice(&common);
    seafuse(&args);
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(report_dir.join("report.json")).unwrap())
            .unwrap();
    let html = std::fs::read_to_string(report_dir.join("report.html")).unwrap();
    let numbers = &report["registration"]["Ok"];
    for k in [
        "fitness",
        "inlier_rmse",
        "rmse",
        "mean_distance",
        "std_distance",
        "correspondences",
        "overlapping",
    ] {
        assert_eq!(numbers[k], reg[k], "{k}: report {} vs register {}", numbers[k], reg[k]);
    }
    for k in ["fitness", "inlier_rmse", "rmse", "mean_distance", "std_distance"] {
        let shown = format!("{:.4}", reg[k].as_f64().unwrap());
        assert!(html.contains(&format!(">{shown}<")), "{k} {shown} not on the page");
    }
    assert!(html.contains("data:image/png;base64,"), "pictures inline");
    assert!(!html.contains("src=\"http") && !html.contains("href=\"http"), "self-contained");
    let spike =
        report["flagged_fraction"].as_array().unwrap().iter().find(|f| f[0] == "spike").unwrap();
    assert!(spike[1].as_f64().unwrap() > 0.001, "{spike}");

    // 3. Coverage against the planned lines.
    let cov = &report["coverage"];
    let pg =
        seafuse_sim::photogrammetry::generate(&run.sim.scenario, &run.sim.world, &run.sim.grid);
    let xy: Vec<[f64; 2]> = pg.points.iter().map(|p| [f64::from(p[0]), f64::from(p[1])]).collect();
    let cell = cov["cell_m"].as_f64().unwrap();
    let footprint = Footprint::from_points(&xy, cell).unwrap();
    assert_eq!(cov["footprint_cells"].as_u64(), Some(footprint.cells as u64));
    let mut all_lines = run.sim.scenario.clone();
    all_lines.mission.skip_lines.clear();
    let planned = seafuse_sim::mission::plan_lines(&all_lines);
    let flown = seafuse_sim::mission::plan_lines(&run.sim.scenario);
    let skipped: Vec<_> = planned.iter().filter(|l| !flown.contains(l)).collect();
    assert_eq!(skipped.len(), 1);
    let half_swath = (run.sim.scenario.sonar.swath_deg / 2.0).to_radians().tan();
    let world = &run.sim.world;
    // The vehicle as it flew the plan (true positions every 10 cm along
    // track, lines and the turns between them): a cell is seen when it lies
    // across track of one of them within the swath's angle below the
    // vehicle (no shadowing).
    let on_lines: Vec<_> =
        run.sim.trajectory.states().iter().step_by(7).map(|st| (st.pos, st.heading)).collect();
    let seen = |p: [f64; 2]| {
        let top = world.top_height(p[0], p[1]);
        on_lines.iter().any(|(v, heading)| {
            let u = [heading.sin(), heading.cos()];
            let (dx, dy) = (p[0] - v.x, p[1] - v.y);
            let along = dx * u[0] + dy * u[1];
            let across = (dx * u[1] - dy * u[0]).abs();
            let h = v.z - top;
            along.abs() <= 0.06 && h > 0.0 && across <= h * half_swath
        })
    };
    let (mut truth_covered, mut missing) = (0usize, Vec::new());
    for j in 0..footprint.ny {
        for i in 0..footprint.nx {
            if !footprint.is_inside(j * footprint.nx + i) {
                continue;
            }
            let c = footprint.centre(i, j);
            let m = pg.to_mission(&seafuse_sim::world::Vec3::new(c[0], c[1], 0.0));
            if seen([m.x, m.y]) {
                truth_covered += 1;
            } else {
                missing.push([m.x, m.y]);
            }
        }
    }
    let truth_fraction = truth_covered as f64 / footprint.cells as f64;
    let got = cov["covered_fraction"].as_f64().unwrap();
    eprintln!("coverage {got:.4}, planned lines give {truth_fraction:.4}; {cov}");
    assert!(
        truth_fraction < 0.9 && truth_fraction > 0.2,
        "the scenario must leave a real gap: {truth_fraction}"
    );
    assert!((got - truth_fraction).abs() < 0.05, "covered {got:.4} vs planned {truth_fraction:.4}");
    // The largest gap lies on the skipped line and holds most of what the plan leaves out.
    let gap = &cov["largest_gap"];
    let centre = [gap["centre"][0].as_f64().unwrap(), gap["centre"][1].as_f64().unwrap()];
    let m = pg.to_mission(&seafuse_sim::world::Vec3::new(centre[0], centre[1], 0.0));
    let l = skipped[0];
    let d = [l.end[0] - l.start[0], l.end[1] - l.start[1]];
    let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
    let off = ((m.x - l.start[0]) * d[1] - (m.y - l.start[1]) * d[0]).abs() / len;
    assert!(off < 1.5, "largest gap centre {:.2} m from the skipped line ({gap})", off);
    let area = gap["area_m2"].as_f64().unwrap();
    let truth_area = missing.len() as f64 * cell * cell;
    assert!(
        area > 0.6 * truth_area,
        "largest gap {area:.1} m² of {truth_area:.1} m² left out by the plan"
    );
}
