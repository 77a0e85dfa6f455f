//! `log.ros2`: a writer cut off after a flush (as by a crash, the writer
//! never finished) leaves a ROS 2 file beside its log file that, like the
//! log file, holds every flushed message and that `recover` finishes.

use seafuse_config::LogConfig;
use seafuse_log::{LogLevel, LogReader, LogWriter, SideMode, recover};

#[test]
fn a_cut_off_ros2_file_holds_what_was_flushed_and_recovers() {
    let dir = tempfile::tempdir().unwrap();
    let config = LogConfig { dir: dir.path().join("log"), min_free_mib: 0, ..Default::default() };
    // Wait: `flush` returns once the ROS 2 file has closed its chunk too.
    let mut w = LogWriter::create(&config, "gavia")
        .unwrap()
        .with_converter(seafuse_log::ros2_live(), SideMode::Wait);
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

/// A converter stuck until told: the ROS 2 side falling behind.
struct Stuck(std::sync::mpsc::Receiver<()>);

impl seafuse_log::Converter for Stuck {
    fn format(&self) -> seafuse_log::ConvertedFormat {
        seafuse_log::ROS2_FORMAT
    }
    fn convert(
        &mut self,
        _: seafuse_log::TappedChannel<'_>,
        _: u32,
        _: u64,
        _: u64,
        data: Vec<u8>,
    ) -> Result<seafuse_log::Converted, seafuse_log::ConvertError> {
        let _ = self.0.recv();
        Ok(seafuse_log::Converted {
            format: seafuse_log::ROS2_FORMAT,
            schema_name: "std_msgs/msg/UInt8MultiArray",
            schema: "",
            data,
        })
    }
}

#[test]
fn live_a_stuck_ros2_side_drops_and_counts_and_never_holds_the_log() {
    let dir = tempfile::tempdir().unwrap();
    let config = LogConfig { dir: dir.path().join("log"), min_free_mib: 0, ..Default::default() };
    let (go, stuck) = std::sync::mpsc::channel();
    let mut w = LogWriter::create(&config, "gavia")
        .unwrap()
        .with_converter(Box::new(Stuck(stuck)), SideMode::DropWhenFull);
    let t0 = 1_718_182_800_000_000_000i64;
    // Twice the queue's bytes, while the converter converts nothing.
    let chunk = vec![7u8; 1 << 20];
    let n = 2 * (seafuse_log::SIDE_QUEUE_BYTES >> 20) as i64;
    let start = std::time::Instant::now();
    for i in 0..n {
        w.write_raw("sonar", t0 + i * 1_000_000, &chunk).unwrap();
    }
    assert!(start.elapsed() < std::time::Duration::from_secs(20), "{:?}", start.elapsed());
    let h = w.health().converted.unwrap();
    assert!(h.dropped >= n as u64 / 3, "{h:?}");
    assert_eq!(h.format, "ros2");
    // Let it go: what it kept is written, and the log is whole.
    drop(go);
    let h = w.finish().unwrap();
    let c = h.converted.unwrap();
    assert_eq!(c.messages + c.dropped, n as u64, "{c:?}");
    assert_eq!(h.messages.get("/raw/sonar"), Some(&(n as u64)));
}

/// A converter that converts nothing.
struct Refuses;

#[derive(Debug, thiserror::Error)]
#[error("no conversion for this")]
struct Nope;

impl seafuse_log::Converter for Refuses {
    fn format(&self) -> seafuse_log::ConvertedFormat {
        seafuse_log::ROS2_FORMAT
    }
    fn convert(
        &mut self,
        _: seafuse_log::TappedChannel<'_>,
        _: u32,
        _: u64,
        _: u64,
        _: Vec<u8>,
    ) -> Result<seafuse_log::Converted, seafuse_log::ConvertError> {
        Err(seafuse_log::ConvertError { kind: "nope", source: Box::new(Nope) })
    }
}

#[test]
fn messages_that_do_not_convert_are_counted_per_run_and_told_in_health() {
    let dir = tempfile::tempdir().unwrap();
    let config = LogConfig {
        dir: dir.path().join("log"),
        min_free_mib: 0,
        rotate_duration_s: 1.0,
        ..Default::default()
    };
    let mut w = LogWriter::create(&config, "gavia")
        .unwrap()
        .with_converter(Box::new(Refuses), SideMode::Wait);
    let t0 = 1_718_182_800_000_000_000i64;
    for i in 0..6 {
        w.write_raw("sonar", t0 + i * 400_000_000, &[1, 2, 3]).unwrap();
    }
    w.flush().unwrap();
    let c = w.health().converted.unwrap();
    assert_eq!((c.files, c.skipped, c.messages, c.dropped), (2, 6, 0, 0), "{c:?}");
    let e = c.last_error.unwrap();
    assert!(e.contains("/raw/sonar") && e.contains("no conversion for this"), "{e}");
    let h = w.finish().unwrap();
    assert_eq!(h.files, 2);
}
