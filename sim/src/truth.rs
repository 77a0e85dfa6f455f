//! Ground truth: what really happened, for tests and for scoring the daemon.
//!
//! Files (in a truth directory, all little endian / UTF-8):
//! - `trajectory.csv`: `time_utc_ns,easting,northing,depth,roll_deg,pitch_deg,heading_deg,
//!   drift_east,drift_north,line` every [`TRAJECTORY_EVERY`] trajectory steps. `drift` is the
//!   INS error (navigated minus true), `line` the flown-order line index or -1 in a turn.
//! - `nav_error.csv`: `time_utc_ns,error_east,error_north,error_depth,error_heading_deg`, one
//!   row per INS sample: the error of exactly what the INS reported.
//! - `soundings.bin`: the 8-byte magic `SFSIMTS1`, then one 40-byte record per ping and beam:
//!   `ping u32, beam u16, surface u8 (0 seabed, 1+part wreck, 255 no hit), outlier u8
//!   (0 none, 1 spike, 2 water column, 3 nadir), easting f64, northing f64, depth f64 (true
//!   point hit by the beam centre, UTM, depth positive down), true_range f32, measured_range
//!   f32` (NaN where there is no detection).
//! - `outliers.csv`: `ping,beam,kind,true_range,measured_range` for every injected outlier.
//! - `summary.json`: counts, zone, origin, fault list, the photogrammetry transform.

use std::io::{BufWriter, Read, Write};
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::SimError;
use crate::world::Surface;

/// Trajectory rows are written every this many trajectory steps (0.1 s).
pub const TRAJECTORY_EVERY: usize = 10;

pub const SOUNDINGS_MAGIC: &[u8; 8] = b"SFSIMTS1";
pub const SOUNDING_RECORD_LEN: usize = 40;

/// Why a detection is wrong, when it was made wrong on purpose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outlier {
    None,
    /// Range off by 0.3..1.5 m, either way.
    Spike,
    /// A return from the water column between the sonar and the bottom.
    WaterColumn,
    /// A short detection near nadir (specular return).
    Nadir,
}

impl Outlier {
    pub fn code(self) -> u8 {
        match self {
            Outlier::None => 0,
            Outlier::Spike => 1,
            Outlier::WaterColumn => 2,
            Outlier::Nadir => 3,
        }
    }

    pub fn from_code(c: u8) -> Option<Self> {
        Some(match c {
            0 => Outlier::None,
            1 => Outlier::Spike,
            2 => Outlier::WaterColumn,
            3 => Outlier::Nadir,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Outlier::None => "none",
            Outlier::Spike => "spike",
            Outlier::WaterColumn => "water_column",
            Outlier::Nadir => "nadir",
        }
    }
}

/// Truth of one beam.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeamTruth {
    pub beam: u16,
    /// What the beam centre hit within the sonar's range window (`None`: nothing).
    pub surface: Option<Surface>,
    /// The true point hit: UTM easting, northing, depth positive down.
    pub point_utm: [f64; 3],
    pub true_range: f64,
    /// The range the sonar reported (NaN: no detection).
    pub measured_range: f64,
    pub outlier: Outlier,
}

/// Truth of one ping.
#[derive(Debug, Clone, PartialEq)]
pub struct PingTruth {
    pub ping: u32,
    pub utc_ns: i64,
    /// True sonar position: UTM easting, northing, depth.
    pub sonar_utm: [f64; 3],
    pub beams: Vec<BeamTruth>,
}

impl PingTruth {
    /// The truth of beam number `beam`. Beams are stored in beam order, so
    /// this is an index, with a search only if a ping was built otherwise.
    pub fn beam(&self, beam: u16) -> Option<&BeamTruth> {
        match self.beams.get(usize::from(beam)) {
            Some(b) if b.beam == beam => Some(b),
            _ => self.beams.iter().find(|b| b.beam == beam),
        }
    }
}

/// INS error at one of its outputs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InsTruth {
    pub utc_ns: i64,
    pub error_east: f64,
    pub error_north: f64,
    pub error_depth: f64,
    /// Radians.
    pub error_heading: f64,
}

/// One record of `soundings.bin`, as read back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrueSounding {
    pub ping: u32,
    pub beam: u16,
    /// 0 seabed, 1 + part for the wreck, 255 no hit.
    pub surface: u8,
    pub outlier: Outlier,
    pub easting: f64,
    pub northing: f64,
    pub depth: f64,
    pub true_range: f32,
    pub measured_range: f32,
}

/// Streams `soundings.bin` and `outliers.csv`.
pub struct SoundingsWriter {
    bin: BufWriter<std::fs::File>,
    outliers: BufWriter<std::fs::File>,
    path: std::path::PathBuf,
}

impl SoundingsWriter {
    pub fn create(dir: &Path) -> Result<Self, SimError> {
        let path = dir.join("soundings.bin");
        let io = |p: &Path| {
            let p = p.to_path_buf();
            move |source| SimError::Write { path: p.clone(), source }
        };
        let mut bin = BufWriter::new(std::fs::File::create(&path).map_err(io(&path))?);
        bin.write_all(SOUNDINGS_MAGIC).map_err(io(&path))?;
        let opath = dir.join("outliers.csv");
        let mut outliers = BufWriter::new(std::fs::File::create(&opath).map_err(io(&opath))?);
        writeln!(outliers, "ping,beam,kind,true_range,measured_range").map_err(io(&opath))?;
        Ok(Self { bin, outliers, path })
    }

    pub fn write(&mut self, t: &PingTruth) -> Result<(), SimError> {
        let err = |source| SimError::Write { path: self.path.clone(), source };
        let mut rec = [0u8; SOUNDING_RECORD_LEN];
        for b in &t.beams {
            rec[0..4].copy_from_slice(&t.ping.to_le_bytes());
            rec[4..6].copy_from_slice(&b.beam.to_le_bytes());
            rec[6] = b.surface.map_or(255, Surface::code);
            rec[7] = b.outlier.code();
            rec[8..16].copy_from_slice(&b.point_utm[0].to_le_bytes());
            rec[16..24].copy_from_slice(&b.point_utm[1].to_le_bytes());
            rec[24..32].copy_from_slice(&b.point_utm[2].to_le_bytes());
            rec[32..36].copy_from_slice(&(b.true_range as f32).to_le_bytes());
            rec[36..40].copy_from_slice(&(b.measured_range as f32).to_le_bytes());
            self.bin.write_all(&rec).map_err(err)?;
            if b.outlier != Outlier::None {
                writeln!(
                    self.outliers,
                    "{},{},{},{:.4},{:.4}",
                    t.ping,
                    b.beam,
                    b.outlier.name(),
                    b.true_range,
                    b.measured_range
                )
                .map_err(err)?;
            }
        }
        Ok(())
    }

    pub fn finish(mut self) -> Result<(), SimError> {
        let err = |source| SimError::Write { path: self.path.clone(), source };
        self.bin.flush().map_err(err)?;
        self.outliers.flush().map_err(err)?;
        Ok(())
    }
}

/// Reads `soundings.bin` whole.
pub fn read_true_soundings(path: &Path) -> Result<Vec<TrueSounding>, SimError> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|source| SimError::Read { path: path.to_path_buf(), source })?;
    let bad = |offset: usize, reason: &str| SimError::Truth {
        path: path.to_path_buf(),
        offset,
        reason: reason.to_string(),
    };
    let body = bytes
        .strip_prefix(SOUNDINGS_MAGIC.as_slice())
        .ok_or_else(|| bad(0, "missing SFSIMTS1 magic"))?;
    if body.len() % SOUNDING_RECORD_LEN != 0 {
        return Err(bad(bytes.len(), "truncated record"));
    }
    let mut out = Vec::with_capacity(body.len() / SOUNDING_RECORD_LEN);
    for (i, rec) in body.chunks_exact(SOUNDING_RECORD_LEN).enumerate() {
        let f64_at = |o: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&rec[o..o + 8]);
            f64::from_le_bytes(b)
        };
        let f32_at = |o: usize| {
            let mut b = [0u8; 4];
            b.copy_from_slice(&rec[o..o + 4]);
            f32::from_le_bytes(b)
        };
        let outlier = Outlier::from_code(rec[7])
            .ok_or_else(|| bad(8 + i * SOUNDING_RECORD_LEN + 7, "unknown outlier code"))?;
        out.push(TrueSounding {
            ping: u32::from_le_bytes([rec[0], rec[1], rec[2], rec[3]]),
            beam: u16::from_le_bytes([rec[4], rec[5]]),
            surface: rec[6],
            outlier,
            easting: f64_at(8),
            northing: f64_at(16),
            depth: f64_at(24),
            true_range: f32_at(32),
            measured_range: f32_at(36),
        });
    }
    Ok(out)
}

/// Counts written to `summary.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Counts {
    pub pings: u64,
    /// Pings made while the sonar was dropped out or disconnected (not delivered).
    pub pings_lost: u64,
    pub beams: u64,
    pub detections: u64,
    pub wreck_detections: u64,
    /// Beams that hit something (eligible for outliers).
    pub hits: u64,
    /// Hits within the nadir half angle (eligible for nadir artefacts).
    pub nadir_hits: u64,
    pub spikes: u64,
    pub water_column: u64,
    pub nadir: u64,
    pub ins_samples: u64,
    pub dvl_samples: u64,
    pub pps_edges: u64,
    pub garbage_bytes: u64,
}

impl Counts {
    pub fn add_ping(&mut self, t: &PingTruth, nadir_half_angle: f64, angles: &[f64]) {
        self.pings += 1;
        for b in &t.beams {
            self.beams += 1;
            if let Some(s) = b.surface {
                self.hits += 1;
                self.detections += 1;
                if s != Surface::Seabed {
                    self.wreck_detections += 1;
                }
                if angles.get(usize::from(b.beam)).is_some_and(|a| a.abs() <= nadir_half_angle) {
                    self.nadir_hits += 1;
                }
            }
            match b.outlier {
                Outlier::None => {}
                Outlier::Spike => self.spikes += 1,
                Outlier::WaterColumn => self.water_column += 1,
                Outlier::Nadir => self.nadir += 1,
            }
        }
    }
}
