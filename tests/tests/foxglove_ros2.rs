//! The demo's log read by other tools: every message of every topic of a
//! `seafuse demo` log decodes by the schema its channel declares (Python's
//! protobuf, jsonschema and mcap, not seafuse's reader), no point cloud
//! places points by FLOAT64 or at UTM magnitudes, and `/tf` connects every
//! frame any message names (`tests/py/check_foxglove.py`); the coverage
//! and change grids' cells agree with their summaries. Then `seafuse
//! convert --ros2` of each processed file reads back with `rosbags`,
//! message by message against the source (`tests/py/check_ros2.py`).

use std::path::{Path, PathBuf};
use std::process::Command;

/// Whether python3 has the readers these checks need; with
/// `SEAFUSE_REQUIRE_PYTHON_MCAP` set (CI) a missing one fails the test.
fn python_readers() -> bool {
    let modules = "import mcap, zstandard, jsonschema, numpy, google.protobuf, rosbags";
    let ok = Command::new("python3").args(["-c", modules]).status().is_ok_and(|s| s.success());
    if !ok {
        assert!(
            std::env::var_os("SEAFUSE_REQUIRE_PYTHON_MCAP").is_none(),
            "SEAFUSE_REQUIRE_PYTHON_MCAP is set but python3 cannot `{modules}` (deploy/dev-setup.sh)"
        );
        eprintln!("SKIPPING the Foxglove/ROS 2 checks: run deploy/dev-setup.sh");
    }
    ok
}

fn python(script: &str, args: &[&Path]) -> serde_json::Value {
    let path = seafuse_fixtures::repo_root().join("tests/py").join(script);
    let out = Command::new("python3").arg(path).args(args).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{script}: {stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("{script}: {e}: {stdout}"))
}

#[test]
fn demo_log_decodes_by_its_schemas_and_converts_to_ros2() {
    if !python_readers() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let r = seafuse_tests::run_demo("onboard_short.toml", dir.path());
    let processed_dir = Path::new(r["processed_log"].as_str().unwrap()).parent().unwrap();
    let processed: Vec<PathBuf> = seafuse_log::log_files_in(processed_dir).unwrap();
    assert!(!processed.is_empty());
    let args: Vec<&Path> = processed.iter().map(PathBuf::as_path).collect();
    let f = python("check_foxglove.py", &args);
    eprintln!("{f}");
    let counts = &f["messages"];
    for topic in ["/mbes/swath", "/mbes/fused", "/nav/pose", "/nav/fix", "/tf", "/nav/track"] {
        assert!(counts[topic].as_u64().unwrap_or(0) > 0, "{topic} missing: {f}");
    }
    assert_eq!(counts["/tf"], counts["/nav/pose"], "a frame tree with every pose: {f}");
    // Coverage and change as grids, each checked against its own summary
    // (the script fails on any mismatch).
    for (topic, checked) in [("/coverage/grid", "coverage_grids"), ("/change/grid", "change_grids")]
    {
        assert!(counts[topic].as_u64().unwrap_or(0) > 0, "{topic} missing: {f}");
        assert_eq!(counts[topic], f[checked], "every {topic} message checked: {f}");
    }
    // The PG model once, in its own frame placed by /model/tf, every point.
    assert_eq!(counts["/model/points"], 1, "{f}");
    assert_eq!(counts["/model/tf"], 1, "{f}");
    let config = seafuse_config::Config::load(Path::new(r["config"].as_str().unwrap())).unwrap();
    let model =
        seafuse_core::cloud::read_cloud(config.registration.model.as_ref().unwrap()).unwrap();
    assert_eq!(f["points"]["/model/points"], model.positions.len(), "{f}");
    assert!(f["covered_cells"].as_u64().unwrap_or(0) > 0, "nothing covered: {f}");
    let frames: Vec<&str> =
        f["frames"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    for frame in ["mission", "vehicle", "sonar", "model"] {
        assert!(frames.contains(&frame), "{frame} not in the tree: {f}");
    }
    assert!(frames.iter().any(|f| f.starts_with("utm_")), "{f}");
    for file in &processed {
        let ros =
            dir.path().join(format!("{}.ros2.mcap", file.file_stem().unwrap().to_string_lossy()));
        let out = Command::new(seafuse_tests::binary("seafuse"))
            .arg("convert")
            .arg(file)
            .args(["--ros2", "--json", "--out"])
            .arg(&ros)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let back = python("check_ros2.py", &[file, &ros]);
        eprintln!("{back}");
        assert_eq!(back["messages"], report["messages"], "{back}\n{report}");
        assert_eq!(back["checked"], back["messages"], "every message compared: {back}");
        assert_eq!(back["types"]["/mbes/swath"], "sensor_msgs/msg/PointCloud2");
        assert_eq!(back["types"]["/nav/fix"], "sensor_msgs/msg/NavSatFix");
        assert_eq!(back["types"]["/tf"], "tf2_msgs/msg/TFMessage");
        // Converting again refuses to overwrite.
        let again = Command::new(seafuse_tests::binary("seafuse"))
            .arg("convert")
            .arg(file)
            .args(["--ros2", "--out"])
            .arg(&ros)
            .output()
            .unwrap();
        assert!(!again.status.success());
    }
}

/// What the demo does not log: the service's `/log` lines and `/health`
/// snapshots, written as the service writes them, through the same checks.
#[test]
fn log_lines_and_health_decode_and_convert_to_ros2() {
    if !python_readers() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let config = seafuse_config::LogConfig {
        dir: dir.path().join("log"),
        min_free_mib: 0,
        ..Default::default()
    };
    let mut w = seafuse_log::LogWriter::create(&config, "gavia").unwrap().with_recorded(
        seafuse_log::SonarMount::default(),
        Some("[vehicle]\nname = \"gavia\"\n".into()),
    );
    let t0 = 1_718_182_800_000_000_000i64;
    let mut health = seafuse_core::health::HealthSnapshot { time_utc_ns: t0, ..Default::default() };
    health.pipeline.pings = 1234;
    health.pipeline.soundings = 567_890;
    health.sensors.push(seafuse_core::health::SensorHealth {
        name: "sonar".into(),
        kind: "s7k_tcp".into(),
        connected: false,
        ..Default::default()
    });
    for i in 0..5 {
        let t = t0 + i * 1_000_000_000;
        // The pose graph's part only once SLAM has begun, null before.
        health.registration.graph = (i > 1).then(|| seafuse_core::slam::GraphHealth {
            submaps: 12,
            closures_accepted: 3,
            closures_rejected: 1,
            last_solve_iterations: 4,
            last_solve_converged: true,
            last_update_ms: 2.5,
            bytes: 1 << 20,
            ..Default::default()
        });
        w.write_log(t, seafuse_log::LogLevel::Warning, "sonar", &format!("reconnect {i}")).unwrap();
        health.time_utc_ns = t;
        w.write_json("/health", t, &serde_json::to_value(&health).unwrap()).unwrap();
    }
    w.finish().unwrap();
    let file = seafuse_log::log_files_in(&config.dir).unwrap().remove(0);
    let f = python("check_foxglove.py", &[&file]);
    assert_eq!(f["messages"]["/health"], 5, "{f}");
    assert_eq!(f["messages"]["/log"], 5, "{f}");
    let ros = dir.path().join("ros2.mcap");
    let out = Command::new(seafuse_tests::binary("seafuse"))
        .arg("convert")
        .arg(&file)
        .args(["--ros2", "--out"])
        .arg(&ros)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let back = python("check_ros2.py", &[&file, &ros]);
    assert_eq!(back["checked"]["/health"], 5, "{back}");
    assert_eq!(back["checked"]["/log"], 5, "{back}");
    assert_eq!(back["types"]["/health"], "diagnostic_msgs/msg/DiagnosticArray");
    assert_eq!(back["types"]["/log"], "rcl_interfaces/msg/Log");
}

/// `log.ros2`: the service writes each log file a second time as it goes,
/// as a rosbag2 MCAP beside it, rotating with it. Each ROS 2 file reads
/// back with `rosbags` against its log file, value for value, and holds
/// exactly what `seafuse convert --ros2` makes of that file.
#[test]
fn the_service_writes_its_log_as_ros2_too() {
    if !python_readers() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let demo = seafuse_tests::run_demo("onboard_short.toml", &dir.path().join("demo"));
    let mut config =
        seafuse_config::Config::load(Path::new(demo["config"].as_str().unwrap())).unwrap();
    config.log.ros2 = true;
    // Several files, so the ROS 2 files must rotate with them.
    config.log.rotate_duration_s = 10.0;
    let cfg = dir.path().join("ros2.toml");
    std::fs::write(&cfg, config.to_toml_string().unwrap()).unwrap();
    let log_dir = dir.path().join("log");
    let out = Command::new(seafuse_tests::binary("seafused"))
        .arg("--config")
        .arg(&cfg)
        .arg("--replay")
        .arg(demo["raw_log"].as_str().unwrap())
        .arg("--log-dir")
        .arg(&log_dir)
        .arg("--no-health-socket")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let files = seafuse_log::log_files_in(&log_dir).unwrap();
    assert!(files.len() >= 3, "rotated: {files:?}");
    let mut topics = std::collections::BTreeSet::new();
    for file in &files {
        let stem = file.file_stem().unwrap().to_string_lossy();
        let live = log_dir.join(format!("{stem}.ros2.mcap"));
        assert!(live.exists(), "no {}", live.display());
        let back = python("check_ros2.py", &[file, &live]);
        assert_eq!(back["checked"], back["messages"], "every message compared: {back}");
        let converted = dir.path().join(format!("{stem}.converted.mcap"));
        let c = Command::new(seafuse_tests::binary("seafuse"))
            .arg("convert")
            .arg(file)
            .args(["--ros2", "--out"])
            .arg(&converted)
            .output()
            .unwrap();
        assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
        let same = python("same_messages.py", &[&live, &converted]);
        assert_eq!(same["profile"], "ros2", "{same}");
        assert_eq!(same["messages"], back["messages"], "{same}\n{back}");
        topics.extend(same["messages"].as_object().unwrap().keys().cloned());
    }
    for topic in ["/mbes/swath", "/mbes/fused", "/nav/pose", "/tf"] {
        assert!(topics.contains(topic), "{topic} not in the ROS 2 files: {topics:?}");
    }
}
