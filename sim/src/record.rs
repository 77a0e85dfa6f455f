//! A simulated mission as the daemon's MCAP log would hold its raw
//! channels: every sensor's bytes on `/raw/<sensor>` with their host
//! receive times (realtime as log time, monotonic alongside), written by
//! `seafuse_log::LogWriter` itself so the file has the live log's shape.
//!
//! Sensors: `sonar` (7k network transmissions), `ins` (NMEA), `dvl` (PD0).
//! PPS edges go on `/raw/pps` exactly as the live `PpsSource` logs them:
//! one 16-byte [`seafuse_drivers::pps::PpsEdge::to_record`] per message,
//! received (log time) when the fetch returned.

use std::path::{Path, PathBuf};

use seafuse_config::LogConfig;
use seafuse_log::{LogError, LogWriter};

use crate::sim::{Sample, Simulation};
use crate::wire::Wire;

/// Sensor names used as `/raw/<name>` (the config's defaults).
pub fn sensor_name(s: crate::SensorId) -> &'static str {
    s.name()
}

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("MCAP log: {0}")]
    Log(#[from] LogError),
    #[error("MCAP log: no file was written in {}", .0.display())]
    NoFile(PathBuf),
}

/// What went into the file.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct RecordSummary {
    pub file: PathBuf,
    pub sonar_chunks: u64,
    pub ins_chunks: u64,
    pub pps_edges: u64,
    pub garbage_chunks: u64,
    pub bytes: u64,
}

/// Writes the raw channels of a whole simulated mission into `dir` and
/// returns the file (rotation is disabled by the settings used here).
pub fn write_mcap(
    sim: &Simulation,
    dir: &Path,
    vehicle: &str,
) -> Result<RecordSummary, RecordError> {
    let cfg = LogConfig {
        dir: dir.to_path_buf(),
        // Simulated data arrive faster than real time: chunks by size only.
        flush_period_s: 3600.0,
        rotate_size_mib: 1 << 20,
        rotate_duration_s: 1e7,
        min_free_mib: 0,
        fsync: seafuse_config::FsyncPolicy::None,
        ..LogConfig::default()
    };
    let mut log = LogWriter::create(&cfg, vehicle)?;
    let mut wire = Wire::new();
    let mut summary = RecordSummary::default();
    for sample in sim.samples() {
        if let Sample::Pps(e) = &sample {
            let edge = crate::wire::pps_edge(e);
            let record = edge.to_record();
            let rx = edge.received;
            log.write_raw_rx(
                sensor_name(crate::SensorId::Pps),
                rx.utc_ns,
                Some(rx.mono_ns),
                &record,
            )?;
            summary.pps_edges += 1;
            summary.bytes += record.len() as u64;
            continue;
        }
        let Some(chunk) = wire.encode(&sample) else { continue };
        log.write_raw_rx(
            sensor_name(chunk.sensor),
            chunk.host_ns,
            Some(chunk.host_mono_ns),
            &chunk.bytes,
        )?;
        summary.bytes += chunk.bytes.len() as u64;
        match &sample {
            Sample::Sonar(..) => summary.sonar_chunks += 1,
            Sample::Ins(..) => summary.ins_chunks += 1,
            _ => summary.garbage_chunks += 1,
        }
    }
    let file = log.current_file().map(Path::to_path_buf);
    log.finish()?;
    summary.file = file.ok_or_else(|| RecordError::NoFile(dir.to_path_buf()))?;
    Ok(summary)
}
