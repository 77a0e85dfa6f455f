//! `seafuse register` as a process on files written from seeded scenes:
//! every JSON field, the transform against truth, the output files, the
//! global search on a tilted model, no overlap, and bad input files.

use seafuse_core::cloud::{self, PointCloud};
use seafuse_sim::testscene::{self, Scene, SceneParams, Site};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus};

fn seafuse(args: &[&str]) -> (ExitStatus, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_seafuse")).args(args).output().unwrap();
    (
        out.status,
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `seafuse register --model <model> --soundings <soundings>` and `more`.
fn register(model: &Path, soundings: &Path, more: &[&str]) -> (ExitStatus, String, String) {
    let (model, soundings) = (model.to_str().unwrap(), soundings.to_str().unwrap());
    seafuse(&[&["register", "--model", model, "--soundings", soundings], more].concat())
}

/// [`register`] with `--json`, its stdout parsed.
fn register_json(model: &Path, soundings: &Path, more: &[&str]) -> (ExitStatus, Value, String) {
    let (status, stdout, stderr) = register(model, soundings, &[&["--json"], more].concat());
    let v = serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("{e}: {stdout} {stderr}"));
    (status, v, stderr)
}

fn scene(seed: u64, site: Site) -> Scene {
    let mut p = SceneParams::small(seed);
    p.model_spacing = 0.09;
    p.beams = 80;
    p.ping_spacing = 0.25;
    p.site = site;
    testscene::generate(&p)
}

/// Model as binary PLY, soundings as `.xyz` (easting northing z), as surveyors hand them over.
fn write(dir: &Path, scene: &Scene) -> (PathBuf, PathBuf) {
    let model = dir.join("wreck.ply");
    let soundings = dir.join("mbes.xyz");
    cloud::write_cloud(&model, &scene.model, None).unwrap();
    let bare = PointCloud::from_positions(scene.soundings.positions.clone());
    cloud::write_cloud(&soundings, &bare, None).unwrap();
    (model, soundings)
}

fn matrix(v: &Value) -> [[f64; 4]; 4] {
    let mut m = [[0.0; 4]; 4];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = v[i][j].as_f64().unwrap();
        }
    }
    m
}

#[test]
fn json_has_every_field_and_the_right_transform() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene(2, Site::Wreck);
    let (model, soundings) = write(dir.path(), &scene);
    let out_t = dir.path().join("t.txt");
    let out_c = dir.path().join("moved.ply");
    let (status, v, stderr) = register_json(
        &model,
        &soundings,
        &["--out-transform", out_t.to_str().unwrap(), "--out-cloud", out_c.to_str().unwrap()],
    );
    assert!(status.success(), "{stderr}");
    assert_eq!(v["ok"], true);
    for key in [
        "fitness",
        "inlier_rmse",
        "rmse",
        "mean_distance",
        "std_distance",
        "scale",
        "model_tilt_deg",
    ] {
        assert!(v[key].as_f64().is_some_and(f64::is_finite), "{key}: {}", v[key]);
    }
    assert!(v["correspondences"].as_u64().unwrap() > 10_000);
    assert!(v["converged"].is_boolean());
    assert_eq!(v["degenerate"], serde_json::json!([]));
    assert_eq!(v["coarse_method"], "gravity");
    for stage in
        ["load", "prepare_model", "prepare_soundings", "coarse", "coarse_gravity", "fine", "total"]
    {
        assert!(v["seconds"][stage].as_f64().is_some(), "seconds.{stage}");
    }
    let fitness = v["fitness"].as_f64().unwrap();
    assert!(fitness > 0.5 && fitness <= 1.0, "{fitness}");
    assert!(v["inlier_rmse"].as_f64().unwrap() < 0.05);

    // The transform maps soundings into the model frame, row-major, like the truth.
    let m = matrix(&v["transform"]);
    assert_eq!(m[3], [0.0, 0.0, 0.0, 1.0]);
    let (rot, trans) = testscene::errors(&scene, &m);
    assert!(rot < 0.02 && trans < 0.01, "{rot} deg {trans} m");

    // --out-transform holds the same matrix; --out-cloud the moved soundings.
    let text = std::fs::read_to_string(&out_t).unwrap();
    let numbers: Vec<f64> = text.split_whitespace().map(|w| w.parse().unwrap()).collect();
    assert_eq!(numbers.len(), 16);
    for (k, x) in numbers.iter().enumerate() {
        assert!((x - m[k / 4][k % 4]).abs() < 1e-9 * x.abs().max(1.0));
    }
    let moved = cloud::read_cloud(&out_c).unwrap();
    assert_eq!(moved.len(), scene.soundings.len());
    let p = scene.soundings.positions[100];
    let q = seafuse_core::registration::transform_point(&m, p);
    assert!(moved.positions[100].iter().zip(q).all(|(a, b)| (a - b).abs() < 1e-3));

    // The readable summary names the same quantities.
    let (status, stdout, _) = register(&model, &soundings, &["--initial", out_t.to_str().unwrap()]);
    assert!(status.success());
    for word in ["fitness", "inlier_rmse", "rmse", "degenerate", "seconds"] {
        assert!(stdout.contains(word), "{word} missing from {stdout}");
    }
}

#[test]
fn tilted_model_goes_to_the_global_search_and_flags_override() {
    let dir = tempfile::tempdir().unwrap();
    let mut scene = scene(4, Site::Wreck);
    // Model in an arbitrary local frame: 30° roll, -25° pitch, 70° yaw.
    let r = nalgebra::Rotation3::from_euler_angles(0.52, -0.44, 1.22);
    for p in &mut scene.model.positions {
        *p = (r * nalgebra::Vector3::from(*p)).into();
    }
    let t = nalgebra::Matrix3::from_fn(|i, j| scene.truth[i][j]);
    let tt = nalgebra::Vector3::new(scene.truth[0][3], scene.truth[1][3], scene.truth[2][3]);
    let (t2, tt2) = (r.matrix() * t, r * tt);
    for i in 0..3 {
        for j in 0..3 {
            scene.truth[i][j] = t2[(i, j)];
        }
        scene.truth[i][3] = tt2[i];
    }
    let (model, soundings) = write(dir.path(), &scene);
    let (status, v, stderr) = register_json(&model, &soundings, &[]);
    assert!(status.success(), "{stderr}");
    assert_eq!(v["coarse_method"], "global");
    let (rot, trans) = testscene::errors(&scene, &matrix(&v["transform"]));
    assert!(rot < 0.02 && trans < 0.01, "{rot} deg {trans} m");
    assert!(v["seconds"]["coarse_global"].as_f64().unwrap() > 0.0);

    // Forcing the 4-DOF search on it cannot find the tilt: no transform, exit 4.
    let (status, v, _) = register_json(&model, &soundings, &["--coarse", "gravity"]);
    if status.code() == Some(4) {
        assert_eq!(v["ok"], false);
        assert!(v.get("transform").is_none());
    } else {
        // If ICP did pull it in, it must at least be right.
        let (rot, trans) = testscene::errors(&scene, &matrix(&v["transform"]));
        assert!(rot < 0.05 && trans < 0.02, "{rot} deg {trans} m");
    }

    // Out-of-range overrides are named.
    let (status, _, stderr) = register(&model, &soundings, &["--global-iterations", "3"]);
    assert_eq!(status.code(), Some(1));
    assert!(stderr.contains("registration.global_iterations"), "{stderr}");
    let (status, _, stderr) = register(&model, &soundings, &["--placement-origin", "1,x"]);
    assert_eq!(status.code(), Some(1));
    assert!(stderr.contains("--placement-origin"), "{stderr}");
}

#[test]
fn no_overlap_gives_a_clear_failure_and_no_transform() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene(5, Site::Elsewhere);
    let (model, soundings) = write(dir.path(), &scene);
    let out_t = dir.path().join("t.txt");
    let (status, v, _) =
        register_json(&model, &soundings, &["--out-transform", out_t.to_str().unwrap()]);
    assert_eq!(status.code(), Some(4));
    assert_eq!(v["ok"], false);
    assert!(v.get("transform").is_none());
    assert!(v["error"].as_str().unwrap().contains("match"), "{}", v["error"]);
    assert!(!out_t.exists());
}

#[test]
fn bad_files_name_the_file_and_where() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.xyz");
    std::fs::write(&good, "0 0 0\n1 0 0\n0 1 0\n1 1 0.5\n").unwrap();
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("model.xyz", b"1 2 3\n4,5,6\n7 8\n".to_vec(), "line 3"),
        ("model.txt", b"1,2,3,255,0,0\n4,5,six,0,0,0\n".to_vec(), "line 2"),
        (
            "model.ply",
            b"ply\nformat binary_big_endian 1.0\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\nend_header\n\0\0\0\0\0\0\0\0".to_vec(),
            "byte offset",
        ),
        ("model.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_headr\n".to_vec(), "line"),
        ("model.las", b"LASF\x01\x02 this is not a LAS header".to_vec(), "model.las"),
        ("model.laz", vec![0u8; 400], "model.laz"),
    ];
    for (name, bytes, where_) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, &bytes).unwrap();
        let (status, _, stderr) = register(&path, &good, &[]);
        assert_eq!(status.code(), Some(3), "{name}: {stderr}");
        assert!(stderr.contains(name), "{name}: {stderr}");
        assert!(stderr.contains(where_), "{name}: expected {where_:?} in {stderr}");
    }
    let (status, _, stderr) = register(&good, &dir.path().join("missing.xyz"), &[]);
    assert_eq!(status.code(), Some(3));
    assert!(stderr.contains("missing.xyz"), "{stderr}");
}
