//! `log.ros2`: a writer cut off after a flush (as by a crash, the writer
//! never finished) leaves a ROS 2 file beside its log file that, like the
//! log file, holds every flushed message and that `recover` finishes.

use seafuse_config::LogConfig;
use seafuse_log::{LogLevel, LogReader, LogWriter, recover};

#[test]
fn a_cut_off_ros2_file_holds_what_was_flushed_and_recovers() {
    let dir = tempfile::tempdir().unwrap();
    let config = LogConfig { dir: dir.path().join("log"), min_free_mib: 0, ..Default::default() };
    let mut w =
        LogWriter::create(&config, "gavia").unwrap().with_converter(seafuse_log::ros2_live());
    let t0 = 1_718_182_800_000_000_000i64;
    for i in 0..10 {
        let t = t0 + i * 100_000_000;
        w.write_log(t, LogLevel::Warning, "sonar", &format!("reconnect {i}")).unwrap();
        w.write_raw("sonar", t, &[i as u8; 100]).unwrap();
    }
    w.flush().unwrap();
    // Cut off: neither file gets its summary or footer.
    std::mem::forget(w);
    let files = seafuse_log::log_files_in(&config.dir).unwrap();
    assert_eq!(files.len(), 1, "the ROS 2 file is not a log file: {files:?}");
    let stem = files[0].file_stem().unwrap().to_string_lossy().into_owned();
    let ros2 = config.dir.join(format!("{stem}.ros2.mcap"));
    let out = dir.path().join("recovered.mcap");
    let report = recover(&ros2, &out).unwrap();
    assert!(!report.input_finished, "{report:?}");
    assert_eq!(report.topics.get("/log"), Some(&10), "{report:?}");
    assert_eq!(report.topics.get("/raw/sonar"), Some(&10), "{report:?}");
    let mut n = 0;
    for m in LogReader::open(&out).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.channel.message_encoding, "cdr");
        assert_eq!(m.channel.schema_encoding, "ros2msg");
        n += 1;
    }
    assert_eq!(n, 20);
}
