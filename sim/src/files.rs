//! A simulated mission as recorded files, the way surveyors get them ashore
//! (input for `seafuse process` and `seafuse decode`):
//! - `sonar.s7k`: a 7200 file header, then per ping 7000 / 7004 / 7027 and,
//!   at the INS rate, 1015 (navigation: latitude, longitude, height =
//!   −depth, speed and course over ground, heading) and 1016 (attitude:
//!   roll, pitch, heading) as bare records (flags: checksum, recorded). All
//!   records are on the sonar's clock, as the sonar computer logs them.
//! - `ins.nmea`: the INS's NMEA stream as it came down the serial line.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use seafuse_drivers::s7k::{
    self, AttitudeSample, FLAG_CHECKSUM, FLAG_RECORDED, FileHeader, Flavour, Navigation, Record,
    RecordHeader, SevenKTime,
};

use crate::SimError;
use crate::samples::InsSample;
use crate::scenario::SensorId;
use crate::sim::{Sample, Simulation};
use crate::wire::{SONAR_DEVICE_ID, Wire, ping_records};

/// The files written.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct RecordedFiles {
    pub s7k: PathBuf,
    pub nmea: PathBuf,
    pub pings: u64,
    pub nav_records: u64,
}

fn drf(record: &Record, sensor_ns: i64) -> Vec<u8> {
    let mut h = RecordHeader::new(
        record.record_type(),
        SONAR_DEVICE_ID,
        SevenKTime::from_unix_ns(sensor_ns),
    );
    h.flags = FLAG_CHECKSUM | FLAG_RECORDED;
    s7k::encode_record(record, &h, None, Flavour::Reson)
}

fn nav_records(s: &InsSample) -> [Record; 2] {
    let [ve, vn, _] = s.vel_enu;
    let nav = Navigation {
        vertical_reference: 0,
        latitude_rad: s.lat_deg.to_radians(),
        longitude_rad: s.lon_deg.to_radians(),
        horizontal_accuracy_m: 0.1,
        height_m: -s.depth as f32,
        vertical_accuracy_m: 0.05,
        speed_over_ground_mps: (ve * ve + vn * vn).sqrt() as f32,
        course_over_ground_rad: crate::mission::wrap_2pi(ve.atan2(vn)) as f32,
        heading_rad: s.heading as f32,
    };
    let att = s7k::Attitude {
        samples: vec![AttitudeSample {
            dt_ms: 0,
            roll_rad: s.roll as f32,
            pitch_rad: s.pitch as f32,
            heave_m: 0.0,
            heading_rad: s.heading as f32,
        }],
    };
    [Record::Navigation(nav), Record::Attitude(att)]
}

/// Writes `sonar.s7k` and `ins.nmea` for the whole mission into `dir`.
pub fn write_recorded(sim: &Simulation, dir: &Path) -> Result<RecordedFiles, SimError> {
    let err = |p: &Path| {
        let p = p.to_path_buf();
        move |source| SimError::Write { path: p.clone(), source }
    };
    std::fs::create_dir_all(dir).map_err(err(dir))?;
    let s7k_path = dir.join("sonar.s7k");
    let nmea_path = dir.join("ins.nmea");
    let mut s7k = BufWriter::new(std::fs::File::create(&s7k_path).map_err(err(&s7k_path))?);
    let mut nmea = BufWriter::new(std::fs::File::create(&nmea_path).map_err(err(&nmea_path))?);
    let header = FileHeader {
        version: 1,
        recording_name: format!("seafuse-sim {}", sim.scenario.name),
        recording_program_version: env!("CARGO_PKG_VERSION").to_string(),
        user_defined_name: "MB2250".into(),
        notes: format!("simulated, seed {}", sim.scenario.seed),
        devices: vec![(SONAR_DEVICE_ID, 0)],
        ..FileHeader::default()
    };
    let start = sim.sensor_time_ns(SensorId::Sonar, sim.start_utc_ns);
    let se = err(&s7k_path);
    s7k.write_all(&drf(&Record::FileHeader(header), start)).map_err(&se)?;
    let mut wire = Wire::new();
    let (mut pings, mut navs) = (0, 0);
    for sample in sim.samples() {
        match &sample {
            Sample::Sonar(p, _) => {
                for r in ping_records(p) {
                    s7k.write_all(&drf(&r, p.stamp.sensor_ns)).map_err(&se)?;
                }
                pings += 1;
            }
            Sample::Ins(s, _) => {
                // The sonar computer stamps navigation on its clock at receipt.
                let t = sim.sensor_time_ns(SensorId::Sonar, s.stamp.utc_ns);
                for r in nav_records(s) {
                    s7k.write_all(&drf(&r, t)).map_err(&se)?;
                }
                navs += 2;
                nmea.write_all(wire.ins(s).as_bytes()).map_err(err(&nmea_path))?;
            }
            _ => {}
        }
    }
    s7k.flush().map_err(&se)?;
    nmea.flush().map_err(err(&nmea_path))?;
    Ok(RecordedFiles { s7k: s7k_path, nmea: nmea_path, pings, nav_records: navs })
}
