//! Fused products run the way a surveyor would. On the nominal demo (what
//! the README's `seafuse demo` writes): `seafuse export` to PLY, LAS and
//! LAZ in one pass, read back by independent readers (Python `laspy` +
//! `lazrs`, `plyfile`) with the right counts per source, the attributes and
//! the CRS. On `sim/scenarios/gap.toml` (three parallel lines, the middle
//! one over the wreck skipped): `seafuse report` gives numbers that must
//! equal `seafuse register --json` on the exported soundings, and a
//! coverage whose covered fraction and largest gap match both the
//! simulator's beam hits and the planned track's geometry; the service,
//! replaying it with the on-board registration, reports coverage and change
//! on the modem.

use seafuse_core::cloud::read_cloud;
use seafuse_core::coverage::{CoverageGrid, CoverageParams, Footprint};
use seafuse_log::{Decoded, LogReader, SWATH_TOPIC};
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
    import pyproj
    out["version"] = str(las.header.version)
    out["point_format"] = int(las.header.point_format.id)
    out["wkt_bit"] = bool(las.header.global_encoding.wkt)
    out["gps_standard"] = las.header.global_encoding.gps_time_type == laspy.header.GpsTimeType.STANDARD
    crs = las.header.parse_crs()
    assert crs is not None and crs.is_compound, crs
    out["epsg"] = crs.sub_crs_list[0].to_epsg()
    out["vertical_epsg"] = crs.sub_crs_list[1].to_epsg()
    out["projected"] = crs.sub_crs_list[0].is_projected
    dist = np.asarray(las["distance"]); flags = np.asarray(las["flags"])
    cls = np.asarray(las.classification)
    out["classes"] = {str(int(c)): int((cls == c).sum()) for c in np.unique(cls)}
    assert ((cls == 40) == ((src == 1) & (flags == 0))).all()
    assert ((cls == 7) == ((src == 1) & (flags != 0))).all()
    assert ((cls == 64) == (src == 2)).all()
    # Adjusted standard GPS time from the ping's UTC (GPS - UTC = 18 s in 2024).
    t = np.asarray(las["time"]); gps = np.asarray(las.gps_time)
    mbt = src == 1
    assert np.abs(gps[mbt] - (t[mbt] - 315964800.0 + 18.0 - 1e9)).max() < 1e-4
    assert (gps[~mbt] == 0).all()
    pings = np.unique(gps[mbt])
    out["gps_pings"] = int(pings.size)
    out["gps_first"] = float(pings.min()); out["gps_last"] = float(pings.max())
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

/// Starts the read-back of one file; the readers run side by side.
fn read_back(path: &Path, kind: &str, epsg: u64) -> std::process::Child {
    Command::new("python3")
        .args(["-c", READ_BACK, s(path), kind, &epsg.to_string()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

fn read_back_result(path: &Path, child: std::process::Child) -> Value {
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}: {}", path.display(), String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Soundings on `/mbes/swath` over every file of a log directory.
fn swath_soundings(log_dir: &Path) -> u64 {
    seafuse_log::log_files_in(log_dir)
        .unwrap()
        .iter()
        .flat_map(|f| LogReader::open(f).unwrap().with_topics([SWATH_TOPIC]))
        .map(|m| match m.unwrap().decode().unwrap() {
            Decoded::Swath(s) => s.soundings.len() as u64,
            _ => 0,
        })
        .sum()
}

/// The UTC times (ns) of the swaths with soundings, in order.
fn ping_times(log_dir: &Path) -> Vec<i64> {
    let mut t: Vec<i64> = seafuse_log::log_files_in(log_dir)
        .unwrap()
        .iter()
        .flat_map(|f| LogReader::open(f).unwrap().with_topics([SWATH_TOPIC]))
        .filter_map(|m| match m.unwrap().decode().unwrap() {
            Decoded::Swath(s) if !s.soundings.is_empty() => Some(s.time_utc_ns),
            _ => None,
        })
        .collect();
    t.sort_unstable();
    t.dedup();
    t
}

struct Run {
    _dir: tempfile::TempDir,
    out: PathBuf,
    log: PathBuf,
    raw: PathBuf,
    sim: Simulation,
}

/// `seafuse demo` on a scenario (`None`: the nominal survey, the README's command).
fn survey(scenario: Option<&str>) -> Run {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let scenario =
        seafuse_fixtures::repo_root().join(scenario.unwrap_or("sim/scenarios/nominal.toml"));
    let mut args = vec!["demo", "--json", "--out", s(&out)];
    if !scenario.ends_with("nominal.toml") {
        // Coverage needs no corrections; the service run below tracks on its own.
        args.extend_from_slice(&["--no-onboard", "--scenario", s(&scenario)]);
    }
    let demo = Command::new(env!("CARGO_BIN_EXE_seafuse")).args(&args).output().unwrap();
    // The demo's own bounds (recall, registration) are not this test's business; its files are.
    let r: Value = serde_json::from_slice(&demo.stdout)
        .unwrap_or_else(|_| panic!("{}", String::from_utf8_lossy(&demo.stderr)));
    // The replay's log directory: export and report take all of its files.
    let log = PathBuf::from(r["processed_log"].as_str().unwrap()).parent().unwrap().to_path_buf();
    let raw = PathBuf::from(r["raw_log"].as_str().unwrap());
    let sim = Simulation::new(Scenario::from_file(&scenario).unwrap()).unwrap();
    Run { _dir: dir, out, log, raw, sim }
}

#[test]
fn export_of_the_nominal_demo_reads_back_in_independent_readers() {
    let run = survey(None);
    let model = run.out.join("photogrammetry.ply");
    let place = run.out.join("model_to_utm.txt");
    let model_points = read_cloud(&model).unwrap().len() as u64;
    let swath_soundings = swath_soundings(&run.log);
    let pings = ping_times(&run.log);
    // One pass over the log writes all three formats.
    let files: Vec<PathBuf> =
        ["ply", "las", "laz"].iter().map(|e| run.out.join(format!("fused.{e}"))).collect();
    let mut args = vec!["export", s(&run.log), "--json", "--model", s(&model), "--model-to-utm"];
    args.push(s(&place));
    for f in &files {
        args.extend_from_slice(&["--out", s(f)]);
    }
    let summary = seafuse(&args);
    eprintln!("{summary}");
    assert_eq!(summary["multibeam"].as_u64(), Some(swath_soundings), "{summary}");
    assert_eq!(summary["photogrammetry"].as_u64(), Some(model_points), "{summary}");
    assert_eq!(summary["epsg"].as_u64(), Some(32633), "{summary}");
    // The demo's replay runs the on-board tracker: from its first accepted
    // update on, the soundings are exported corrected.
    let corrected = summary["corrected"].as_u64().unwrap();
    assert!(corrected > swath_soundings / 2, "{corrected} corrected: {summary}");
    let matched = summary["matched"].as_u64().unwrap();
    assert!(matched > 200_000, "soundings over the model: {summary}");
    if !python_has("laspy, lazrs, plyfile, numpy, pyproj") {
        return;
    }
    let children: Vec<_> = files
        .iter()
        .map(|f| read_back(f, if f.extension().unwrap() == "ply" { "ply" } else { "las" }, 32633))
        .collect();
    for (file, child) in files.iter().zip(children) {
        let back = read_back_result(file, child);
        let ext = file.extension().unwrap().to_str().unwrap();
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
            assert_eq!(back["projected"], true, "projected CRS: {back}");
            assert_eq!(back["vertical_epsg"].as_u64(), Some(5829), "water level: {back}");
            assert_eq!(back["version"], "1.4", "{back}");
            assert_eq!(back["point_format"].as_u64(), Some(7), "{back}");
            assert_eq!(
                (back["wkt_bit"].as_bool(), back["gps_standard"].as_bool()),
                (Some(true), Some(true))
            );
            let classes = &back["classes"];
            assert_eq!(classes["64"].as_u64(), Some(model_points), "{back}");
            assert_eq!(
                classes["40"].as_u64().unwrap() + classes["7"].as_u64().unwrap(),
                swath_soundings
            );
            assert_eq!(classes["7"].as_u64(), back["flagged"].as_u64(), "{back}");
            // One GPS time per ping, from the first ping to the last.
            let gps = |ns: i64| ns as f64 * 1e-9 - 315_964_800.0 + 18.0 - 1e9;
            assert_eq!(back["gps_pings"].as_u64(), Some(pings.len() as u64), "{back}");
            let (first, last) = (gps(pings[0]), gps(*pings.last().unwrap()));
            assert!(
                (back["gps_first"].as_f64().unwrap() - first).abs() < 1e-4,
                "{back} vs {first}"
            );
            assert!((back["gps_last"].as_f64().unwrap() - last).abs() < 1e-4, "{back} vs {last}");
        }
    }
}

#[test]
fn report_and_coverage_on_a_survey_with_a_skipped_line() {
    let run = survey(Some("sim/scenarios/gap.toml"));
    let model = run.out.join("photogrammetry.ply");
    let place = run.out.join("model_to_utm.txt");
    let common = ["--model", s(&model), "--model-to-utm", s(&place)];

    // 1. The report's registration numbers are `seafuse register`'s on the exported soundings.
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
    // What the vehicle said live: the demo's replay has no on-board correction.
    assert!(html.contains("on board, last modem summary"), "live summary row");
    assert!(html.contains("change unknown (no on-board correction yet)"), "live change row");
    assert!(!html.contains("src=\"http") && !html.contains("href=\"http"), "self-contained");
    let spike =
        report["flagged_fraction"].as_array().unwrap().iter().find(|f| f[0] == "spike").unwrap();
    assert!(spike[1].as_f64().unwrap() > 0.001, "{spike}");

    // 2. Coverage against the simulator's beam hits and the planned track.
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
    // Truth: where the simulated beams truly hit the seabed or the wreck
    // (good detections only), counted per footprint cell like the soundings.
    let utm_to_model =
        nalgebra::Matrix4::from_fn(|i, j| pg.local_to_utm_rows()[i][j]).try_inverse().unwrap();
    let mut hits = vec![0u32; footprint.inside.len()];
    for i in 0..run.sim.ping_count() {
        let Some((_, truth)) = run.sim.ping(i) else { continue };
        for b in &truth.beams {
            if b.outlier != seafuse_sim::truth::Outlier::None || !b.measured_range.is_finite() {
                continue;
            }
            let p = utm_to_model
                * nalgebra::Vector4::new(b.point_utm[0], b.point_utm[1], -b.point_utm[2], 1.0);
            if let Some(k) = footprint.index(p.x, p.y) {
                hits[k] += 1;
            }
        }
    }
    let min = cov["min_soundings"].as_u64().unwrap() as u32;
    let (mut truth_covered, mut missing) = (0usize, Vec::new());
    for j in 0..footprint.ny {
        for i in 0..footprint.nx {
            let k = j * footprint.nx + i;
            if !footprint.is_inside(k) {
                continue;
            }
            if hits[k] >= min {
                truth_covered += 1;
            } else {
                let c = footprint.centre(i, j);
                let m = pg.to_mission(&seafuse_sim::world::Vec3::new(c[0], c[1], 0.0));
                missing.push([m.x, m.y]);
            }
        }
    }
    let truth_fraction = truth_covered as f64 / footprint.cells as f64;
    let got = cov["covered_fraction"].as_f64().unwrap();
    eprintln!("coverage {got:.4}, simulator truth {truth_fraction:.4}; {cov}");
    assert!(
        truth_fraction < 0.95 && truth_fraction > 0.2,
        "the scenario must leave a real gap: {truth_fraction}"
    );
    assert!((got - truth_fraction).abs() < 0.03, "covered {got:.4} vs truth {truth_fraction:.4}");
    // The largest gap lies in the skipped line's strip (nearer it than the flown lines).
    let gap = &cov["largest_gap"];
    let centre = [gap["centre"][0].as_f64().unwrap(), gap["centre"][1].as_f64().unwrap()];
    let m = pg.to_mission(&seafuse_sim::world::Vec3::new(centre[0], centre[1], 0.0));
    let l = skipped[0];
    let d = [l.end[0] - l.start[0], l.end[1] - l.start[1]];
    let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
    let off = ((m.x - l.start[0]) * d[1] - (m.y - l.start[1]) * d[0]).abs() / len;
    // Checked after every figure is printed.
    let spacing = run.sim.scenario.mission.line_spacing_m;
    let mut checks = vec![(
        off < 0.5 * spacing,
        format!("largest gap centre {off:.2} m from the skipped line ({gap})"),
    )];
    let area = gap["area_m2"].as_f64().unwrap();
    checks.push((area >= 5.0, format!("largest gap {area:.1} m²")));
    let b: Vec<f64> =
        gap["bounds"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let truth_missing_m2 = missing.len() as f64 * cell * cell;
    eprintln!(
        "largest gap {area:.1} m² ({off:.2} m from the skipped line); truth leaves {truth_missing_m2:.1} m² uncovered"
    );

    // The planned track's geometry (no beams, no ray casting): a footprint
    // cell is covered when a swath of the planned lines or of the turns
    // between them reaches the model's top surface there, the vehicle
    // flying the planned altitude above the model (or above the seabed,
    // taken as the model's 5th percentile height, off it).
    let to_mission = |p: [f64; 3]| pg.to_mission(&seafuse_sim::world::Vec3::new(p[0], p[1], p[2]));
    let mut top = vec![f64::NEG_INFINITY; footprint.inside.len()];
    let mut foot = vec![f64::INFINITY; footprint.inside.len()];
    let mut ground = std::collections::HashMap::new();
    let mut heights = Vec::with_capacity(pg.points.len());
    for p in &pg.points {
        let p = p.map(f64::from);
        if let Some(k) = footprint.index(p[0], p[1]) {
            top[k] = top[k].max(p[2]);
            foot[k] = foot[k].min(p[2]);
        }
        let m = to_mission(p);
        let key = ((m.x / cell).floor() as i64, (m.y / cell).floor() as i64);
        let g = ground.entry(key).or_insert(f64::NEG_INFINITY);
        *g = m.z.max(*g);
        heights.push(m.z);
    }
    heights.sort_by(f64::total_cmp);
    let seabed = heights[heights.len() / 20];
    let planned = seafuse_sim::planned::PlannedSwaths::new(&run.sim.scenario, |x, y| {
        let key = ((x / cell).floor() as i64, (y / cell).floor() as i64);
        ground.get(&key).copied().unwrap_or(seabed)
    });
    // Cells within this of a planned swath's edge are not judged.
    const EDGE: f64 = 0.5;
    let mut swept = vec![false; footprint.inside.len()];
    let mut edge = vec![false; footprint.inside.len()];
    let mut predicted =
        CoverageGrid::new(footprint.clone(), CoverageParams { cell_m: cell, min_soundings: min });
    for j in 0..footprint.ny {
        for i in 0..footprint.nx {
            let k = j * footprint.nx + i;
            if !footprint.is_inside(k) {
                continue;
            }
            let c = footprint.centre(i, j);
            // A cell is reached when its top or its foot is (a hull side in
            // the cell may be sounded low down where its top is out of reach).
            let (t, f) = (to_mission([c[0], c[1], top[k]]), to_mission([c[0], c[1], foot[k]]));
            let reached = |margin: f64| {
                planned.reaches(t.x, t.y, t.z, margin) || planned.reaches(f.x, f.y, f.z, margin)
            };
            swept[k] = reached(0.0);
            edge[k] = reached(EDGE) && !reached(-EDGE);
            if swept[k] {
                for _ in 0..min {
                    predicted.add(c[0], c[1]);
                }
            }
        }
    }
    // The accepted soundings per cell, as the report counts them.
    let mut sounded =
        CoverageGrid::new(footprint.clone(), CoverageParams { cell_m: cell, min_soundings: min });
    for p in &read_cloud(&accepted).unwrap().positions {
        let q = utm_to_model * nalgebra::Vector4::new(p[0], p[1], p[2], 1.0);
        sounded.add(q.x, q.y);
    }
    assert_eq!(Some(sounded.summary().covered_cells as u64), cov["covered_cells"].as_u64());
    let (mut bare, mut bare_unsounded, mut lost, mut lost_unhit) = (0usize, 0usize, 0usize, 0usize);
    let mut bare_offsets = Vec::new();
    for j in 0..footprint.ny {
        for i in 0..footprint.nx {
            let k = j * footprint.nx + i;
            if !footprint.is_inside(k) {
                continue;
            }
            let is_sounded = sounded.count(i, j).unwrap() >= min;
            if edge[k] {
                continue;
            }
            if !swept[k] {
                bare += 1;
                bare_unsounded += usize::from(!is_sounded);
                let c = footprint.centre(i, j);
                let m = to_mission([c[0], c[1], top[k]]);
                bare_offsets
                    .push(((m.x - l.start[0]) * d[1] - (m.y - l.start[1]) * d[0]).abs() / len);
            } else if !is_sounded {
                lost += 1;
                lost_unhit += usize::from(hits[k] < min);
            }
        }
    }
    let plan = predicted.summary();
    let edges = edge.iter().filter(|e| **e).count();
    eprintln!(
        "planned track: coverage {:.4} ({edges} cells within {EDGE} m of a swath edge; {bare} cells bare, {bare_unsounded} of them unsounded); \
         {lost} swept cells unsounded, {lost_unhit} of them never hit by a good beam either; largest planned gap {:?}",
        plan.covered_fraction, plan.largest_gap
    );
    // The largest gap is the one the plan leaves.
    let plan_gap = plan.largest_gap.unwrap();
    let apart = ((plan_gap.centre[0] - centre[0]).powi(2)
        + (plan_gap.centre[1] - centre[1]).powi(2))
    .sqrt();
    eprintln!("largest gap {apart:.2} m from the planned one ({:.1} m² planned)", plan_gap.area_m2);
    checks.push((
        apart < 2.0,
        format!("largest gap at {centre:?}, the plan's at {:?}", plan_gap.centre),
    ));
    let pb = plan_gap.bounds;
    let overlap = b[0] < pb[2] && pb[0] < b[2] && b[1] < pb[3] && pb[1] < b[3];
    checks.push((overlap, format!("largest gap {b:?} does not overlap the plan's {pb:?}")));
    for (ok, what) in checks {
        assert!(ok, "{what}");
    }
    // The survey cannot cover more than its swaths reach.
    assert!(
        got <= plan.covered_fraction + 0.005,
        "covered {got:.4} > planned {:.4}",
        plan.covered_fraction
    );
    // The plan leaves a real hole, on the skipped line's strip (between
    // the flown lines either side of it), and the survey finds it:
    // most of the cells the plan leaves bare have no soundings (39 of 51
    // when written; the rest are sounded by swaths reaching more than
    // 0.5 m past the plan's edge, which the flat-seabed reach does not model).
    assert!(bare as f64 * cell * cell >= 0.5, "{bare} bare cells");
    assert!(
        bare_unsounded as f64 >= 0.7 * bare as f64,
        "{bare_unsounded} of {bare} bare cells unsounded"
    );
    assert!(
        bare_offsets.iter().all(|&o| o < spacing),
        "bare cells off the skipped line: {bare_offsets:?}"
    );
    // Where the plan's swaths reach and the survey still has no soundings,
    // mostly no good beam landed either (296 of 382 when written): the
    // wreck's acoustic shadows, which a plan of lines cannot know; the rest
    // had good beams the filters flagged or too few to count.
    assert!(lost_unhit as f64 >= 0.7 * lost as f64, "{lost_unhit} of {lost} shadowed");

    // 3. The service keeps the same coverage while the survey runs, and says so on the modem.
    let mut config = seafuse_cli::demo::config_for(&run.sim);
    config.log.dir = run.out.join("service");
    config.registration.model = Some(model.clone());
    config.registration.placement =
        Some(seafuse_config::ModelPlacement::from_matrix(pg.local_to_utm_rows()));
    config.coverage.modem_period_s = 1.0;
    // The on-board registration corrects and fuses (placed by the same key), so change is live too.
    // One update every 4 s of data: enough to track, and a short replay.
    config.registration.onboard.rate_hz = 0.25;
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    let (_stop, stop_rx) = tokio::sync::watch::channel(false);
    let mode = seafuse_service::Mode::Replay { path: run.raw.clone(), speed: None };
    let done = runtime.block_on(seafuse_service::run(config, mode, stop_rx, false)).unwrap();
    assert!(done.log_error.is_none(), "{:?}", done.log_error);
    // The replay may rotate into several files: read them in the order written.
    let service_logs = seafuse_log::log_files_in(&run.out.join("service")).unwrap();
    let modem: Vec<seafuse_core::modem::ModemStatus> = service_logs
        .iter()
        .flat_map(|f| LogReader::open(f).unwrap().with_topics([seafuse_core::onsite::MODEM_TOPIC]))
        .map(|m| match m.unwrap().decode().unwrap() {
            Decoded::Json(v) => {
                let hex = v["hex"].as_str().unwrap();
                let bytes: Vec<u8> = (0..hex.len())
                    .step_by(2)
                    .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
                    .collect();
                seafuse_core::modem::ModemStatus::decode(&bytes).unwrap()
            }
            other => panic!("{other:?}"),
        })
        .collect();
    let seconds = run.sim.duration();
    assert!(modem.len() as f64 >= seconds * 0.8, "{} summaries in {seconds:.0} s", modem.len());
    let last = modem.last().unwrap();
    let covered = f64::from(last.covered_permille) / 1000.0;
    assert!((covered - got).abs() < 0.02, "modem says {covered}, report {got}");
    assert!(
        modem.windows(2).all(|w| w[0].covered_permille <= w[1].covered_permille),
        "coverage only grows"
    );
    assert_eq!(modem.first().unwrap().pings, 1);
    // Change: unknown until the first accepted correction, then known; the
    // wreck has not changed since the simulated photogrammetry survey.
    let first = modem.first().unwrap();
    assert_eq!(first.mean_distance_mm, seafuse_core::modem::I16_UNKNOWN);
    assert_eq!(first.changed_cells, seafuse_core::modem::U16_UNKNOWN);
    eprintln!("last modem summary: {last:?}");
    assert_eq!(last.registration_state, 2, "tracking at the end: {last:?}");
    assert_ne!(last.mean_distance_mm, seafuse_core::modem::I16_UNKNOWN, "{last:?}");
    assert_ne!(last.changed_cells, seafuse_core::modem::U16_UNKNOWN, "{last:?}");
    assert!(last.mean_distance_mm.abs() < 50, "mean distance {} mm", last.mean_distance_mm);
    // Fewer than a tenth of the model's 0.5 m cells flagged on an unchanged wreck.
    let cells_05 = cov["footprint_area_m2"].as_f64().unwrap() / 0.25;
    assert!(f64::from(last.changed_cells) < 0.1 * cells_05, "{} changed cells", last.changed_cells);
}

/// The contract with the on-board registration: a sounding with ping time t
/// is moved by the *accepted* `/registration/correction` updates (the latest
/// within the look-ahead after t carried back to it, the latest carried
/// forward after the last), and by none before the first; rejected updates
/// are never applied.
#[test]
fn export_applies_the_latest_accepted_correction() {
    use seafuse_core::sounding::{Flags, Sounding, Swath, VehiclePose};
    let dir = tempfile::tempdir().unwrap();
    let (e0, n0) = (461_600.0, 3_964_170.0);
    let swaths: Vec<Swath> = (0..20u32)
        .map(|ping| Swath {
            ping,
            time_utc_ns: 1_700_000_000_000_000_000 + i64::from(ping) * 1_000_000_000,
            pose: VehiclePose { easting: e0, northing: n0, depth: 50.0, ..Default::default() },
            utm_zone: 33,
            soundings: (0..10u16)
                .map(|beam| Sounding {
                    ping,
                    beam,
                    easting: e0 + f64::from(beam) * 0.2,
                    northing: n0 + f64::from(ping) * 0.2,
                    depth: 57.5,
                    angle: 0.0,
                    range: 7.5,
                    across: 0.0,
                    along: 0.0,
                    below_sonar: 7.5,
                    quality: 3,
                    uncertainty: 0.05,
                    flags: if beam == 9 { Flags::SPIKE } else { Flags::default() },
                })
                .collect(),
        })
        .collect();
    let shift = [1.0, -2.0, 0.5];
    let at = |ping: i64| 1_700_000_000_000_000_000 + ping * 1_000_000_000;
    let correction = |t: i64, accepted: bool, m: [f64; 3]| {
        serde_json::json!({"time_utc_ns": t, "state": "tracking", "accepted": accepted, "reason": null,
            "transform": [1.0, 0.0, 0.0, m[0], 0.0, 1.0, 0.0, m[1], 0.0, 0.0, 1.0, m[2], 0.0, 0.0, 0.0, 1.0],
            "covariance": vec![0.0; 36], "fitness": 0.9, "inlier_rmse": 0.02, "correspondences": 500,
            "degenerate": [], "soundings_in_map": 1000, "seconds": 0.1})
    };
    let config = seafuse_config::LogConfig { dir: dir.path().join("log"), ..Default::default() };
    let mut w = seafuse_log::LogWriter::create(&config, "test").unwrap();
    for s in &swaths {
        if s.ping == 10 {
            w.write_json("/registration/correction", at(10), &correction(at(10), true, shift))
                .unwrap();
        }
        if s.ping == 15 {
            w.write_json("/registration/correction", at(15), &correction(at(15), false, [9.0; 3]))
                .unwrap();
        }
        w.write_swath(s).unwrap();
    }
    w.finish().unwrap();
    let log = seafuse_cli::demo::newest_mcap(&config.dir).unwrap().unwrap();
    // A georeferenced flat model where the corrected seabed is (z = -57.5 + 0.5).
    let mut model = String::new();
    for i in 0..80 {
        for j in 0..80 {
            let (x, y) = (e0 - 4.0 + f64::from(i) * 0.1, n0 - 4.0 + f64::from(j) * 0.1);
            model.push_str(&format!("{x:.3} {y:.3} -57.0 200 100 50\n"));
        }
    }
    let model_path = dir.path().join("model.xyz");
    std::fs::write(&model_path, model).unwrap();
    let out = dir.path().join("corrected.ply");
    let summary = seafuse(&[
        "export",
        s(&log),
        "--out",
        s(&out),
        "--model",
        s(&model_path),
        "--source",
        "multibeam",
        "--accepted-only",
        "--json",
    ]);
    assert_eq!(summary["corrections_accepted"].as_u64(), Some(1), "{summary}");
    assert_eq!(summary["corrected"].as_u64(), Some(10 * 9), "{summary}");
    let cloud = read_cloud(&out).unwrap();
    assert_eq!(cloud.len(), 20 * 9);
    let ping = cloud.attribute("ping").unwrap();
    let corrected = cloud.attribute("corrected").unwrap();
    let distance = cloud.attribute("distance").unwrap();
    let beams = cloud.attribute("beam").unwrap();
    for (k, p) in cloud.positions.iter().enumerate() {
        let ping = ping.values[k] as u32;
        let beam = beams.values[k];
        let after = ping >= 10;
        let want = if after {
            [e0 + beam * 0.2 + shift[0], n0 + f64::from(ping) * 0.2 + shift[1], -57.5 + shift[2]]
        } else {
            [e0 + beam * 0.2, n0 + f64::from(ping) * 0.2, -57.5]
        };
        for i in 0..3 {
            assert!((p[i] - want[i]).abs() < 1e-9, "ping {ping}: {p:?} vs {want:?}");
        }
        assert_eq!(corrected.values[k], f64::from(u8::from(after)));
        let d = distance.values[k];
        if after {
            assert!(d.abs() < 1e-3, "corrected sounding on the model: {d}");
        } else if d.is_finite() {
            assert!((d + 0.5).abs() < 1e-3, "raw sounding 0.5 m below the model: {d}");
        }
    }
    assert_eq!(cloud.colours.as_ref().unwrap()[cloud.len() - 1], [200, 100, 50]);

    // The same model in a local frame with its placement: corrections are
    // UTM to UTM (the tracker's `C = P · T`), so nothing moves.
    let o = [e0 - 100.0, n0 - 200.0, -50.0];
    let mut local = String::new();
    for i in 0..80 {
        for j in 0..80 {
            let (x, y) = (96.0 + f64::from(i) * 0.1, 196.0 + f64::from(j) * 0.1);
            local.push_str(&format!("{x:.3} {y:.3} -7.0 200 100 50\n"));
        }
    }
    let local_path = dir.path().join("local.xyz");
    std::fs::write(&local_path, local).unwrap();
    let place = dir.path().join("place.txt");
    std::fs::write(&place, format!("1 0 0 {} 0 1 0 {} 0 0 1 {} 0 0 0 1", o[0], o[1], o[2]))
        .unwrap();
    let placed = dir.path().join("placed.ply");
    seafuse(&[
        "export",
        s(&log),
        "--out",
        s(&placed),
        "--model",
        s(&local_path),
        "--model-to-utm",
        s(&place),
        "--source",
        "multibeam",
        "--accepted-only",
        "--json",
    ]);
    let again = read_cloud(&placed).unwrap();
    let d2 = again.attribute("distance").unwrap();
    for (k, (a, b)) in cloud.positions.iter().zip(&again.positions).enumerate() {
        assert!((0..3).all(|i| (a[i] - b[i]).abs() < 1e-6), "{a:?} vs {b:?}");
        let (x, y) = (distance.values[k], d2.values[k]);
        assert!(x.is_nan() && y.is_nan() || (x - y).abs() < 1e-4, "distance {x} vs {y}");
    }
}
