//! Simulated Gavia surveys over a wreck: sensor samples with ground truth,
//! and (through the drivers' encoders) raw bytes in the real formats.
//!
//! ```text
//! Scenario (TOML) ─► World (seabed + wreck, ray casting)
//!                 ─► Trajectory (plan, true track, INS drift, depth control)
//!                 ─► Simulation::samples(): SonarPing / InsSample / DvlSample /
//!                    PpsEdge / StreamEvent in host-receive order, each ping with
//!                    its PingTruth
//!                 ─► truth files, photogrammetry PLY
//! ```
//!
//! # Frames and signs
//! - Mission frame: local east-north-up, metres, origin at the scenario's
//!   mission origin on the sea surface; UTM = origin UTM + (x, y); depth = −z.
//! - Vehicle frame: x forward, y starboard, z down. Roll: starboard down
//!   positive; pitch: bow up positive; heading: clockwise from true north.
//!   Vehicle to north-east-down is Rz(heading)·Ry(pitch)·Rx(roll).
//! - Sonar frame: x forward, y starboard, z down; rotated from the vehicle
//!   by `sonar.mount_rpy_deg` (same z-y-x order) at `sonar.lever_arm_m`. A
//!   beam at across-track angle θ (positive to starboard) points along
//!   (0, sin θ, cos θ). Range = twtt × c / 2; detection sample = range × 2 /
//!   c × sample rate, with c the sound speed the sonar reports.
//! - DVL: at the vehicle reference point; four Janus beams at
//!   `dvl.beam_angle_deg` from vertical, azimuths 45°, 135°, 225°, 315°
//!   clockwise from forward; ranges are vertical (slant × cos beam angle).
//! - INS: at the vehicle reference point; navigated = true + drift + noise.
//! - Photogrammetry: see [`photogrammetry`].

pub mod clock;
pub mod files;
pub mod geo;
pub mod live;
pub mod mission;
pub mod photogrammetry;
pub mod photos;
pub mod planned;
pub mod record;
pub mod samples;
pub mod scenario;
pub mod score;
pub mod sensors;
pub mod sim;
pub mod sites;
pub mod testscene;
pub mod truth;
pub mod wire;
pub mod world;

pub use samples::{DvlSample, InsSample, PpsEdge, SonarBeam, SonarPing, Stamp, StreamEvent};
pub use scenario::{Fault, Scenario, SensorId};
pub use sim::{Sample, Simulation};
pub use truth::{Outlier, PingTruth, TrueSounding};

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Everything that can go wrong in the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("cannot read {}: {source}", path.display())]
    Read { path: PathBuf, source: std::io::Error },
    #[error("cannot write {}: {source}", path.display())]
    Write { path: PathBuf, source: std::io::Error },
    #[error("scenario {file}: {message}")]
    Parse { file: String, message: String },
    #[error("scenario {file} is invalid:\n  {}", problems.join("\n  "))]
    Invalid { file: String, problems: Vec<String> },
    #[error("point cloud {}: line {line}: {reason}", path.display())]
    Cloud { path: PathBuf, line: usize, reason: String },
    #[error("truth file {}: byte {offset}: {reason}", path.display())]
    Truth { path: PathBuf, offset: usize, reason: String },
}

/// SplitMix64 step: spreads seeds so nearby seeds give unrelated streams.
pub fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A seed for one purpose (sensor, stage) derived from the scenario seed.
pub fn derive_seed(seed: u64, purpose: &str) -> u64 {
    // FNV-1a of the purpose: stable across runs and platforms.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in purpose.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    splitmix64(seed ^ h)
}

/// Reads an ASCII point cloud, `x y z [anything]` per line (spaces, tabs or
/// commas; `#` comments and blank lines skipped). The hook until
/// `seafuse_core::cloud` reads PLY/LAS for the simulator too.
pub fn load_cloud_xyz(path: &Path) -> Result<Vec<world::Vec3>, SimError> {
    let text = std::fs::read_to_string(path)
        .map_err(|source| SimError::Read { path: path.to_path_buf(), source })?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut it = line.split(|c: char| c == ',' || c.is_whitespace()).filter(|s| !s.is_empty());
        let mut xyz = [0.0; 3];
        for v in &mut xyz {
            let field = it.next().ok_or_else(|| SimError::Cloud {
                path: path.to_path_buf(),
                line: i + 1,
                reason: "expected three coordinates".into(),
            })?;
            *v = field.parse().map_err(|_| SimError::Cloud {
                path: path.to_path_buf(),
                line: i + 1,
                reason: format!("not a number: {field:?}"),
            })?;
        }
        out.push(world::Vec3::from(xyz));
    }
    Ok(out)
}

/// What [`write_run`] wrote.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunSummary {
    pub scenario: String,
    pub seed: u64,
    pub utm_zone: u8,
    pub origin_utm: [f64; 2],
    pub start_utc_ns: i64,
    pub duration_s: f64,
    pub lines_flown: Vec<u32>,
    pub counts: truth::Counts,
    pub pg_points: usize,
    /// Photogrammetry local frame to (easting, northing, z up), row-major.
    pub pg_local_to_utm: [[f64; 4]; 4],
    pub faults: Vec<Fault>,
}

/// Runs a whole simulation and writes the truth directory (see [`truth`]),
/// `photogrammetry.ply`, and the navigation samples as JSON lines
/// (`ins.jsonl`, `dvl.jsonl`, `pps.jsonl`, `events.jsonl`). Returns the summary
/// also written to `summary.json`.
pub fn write_run(sim: &Simulation, dir: &Path) -> Result<RunSummary, SimError> {
    let werr = |p: &Path| {
        let p = p.to_path_buf();
        move |source| SimError::Write { path: p.clone(), source }
    };
    std::fs::create_dir_all(dir).map_err(werr(dir))?;
    let mut counts = truth::Counts::default();
    let nadir = sim.scenario.sonar.nadir_half_angle_deg.to_radians();
    let mut soundings = truth::SoundingsWriter::create(dir)?;
    for i in 0..sim.ping_count() {
        if let Some((_, t)) = sim.ping(i) {
            counts.add_ping(&t, nadir, sim.multibeam.angles());
            soundings.write(&t)?;
        }
    }
    soundings.finish()?;
    sim.fill_nav_counts(&mut counts);

    let path = dir.join("trajectory.csv");
    let mut w = BufWriter::new(std::fs::File::create(&path).map_err(werr(&path))?);
    let e = werr(&path);
    writeln!(
        w,
        "time_utc_ns,easting,northing,depth,roll_deg,pitch_deg,heading_deg,drift_east,drift_north,line"
    )
    .map_err(&e)?;
    for st in sim.trajectory.states().iter().step_by(truth::TRAJECTORY_EVERY) {
        writeln!(
            w,
            "{},{:.4},{:.4},{:.4},{:.5},{:.5},{:.5},{:.5},{:.5},{}",
            clock::utc_ns(sim.start_utc_ns, st.t),
            sim.grid.to_utm(st.pos.x, st.pos.y)[0],
            sim.grid.to_utm(st.pos.x, st.pos.y)[1],
            -st.pos.z,
            st.roll.to_degrees(),
            st.pitch.to_degrees(),
            mission::wrap_2pi(st.heading).to_degrees(),
            st.drift[0],
            st.drift[1],
            st.line.map_or(-1, i64::from)
        )
        .map_err(&e)?;
    }
    w.flush().map_err(&e)?;

    let path = dir.join("nav_error.csv");
    let mut w = BufWriter::new(std::fs::File::create(&path).map_err(werr(&path))?);
    let e = werr(&path);
    writeln!(w, "time_utc_ns,error_east,error_north,error_depth,error_heading_deg").map_err(&e)?;
    for (_, t) in sim.ins() {
        writeln!(
            w,
            "{},{:.5},{:.5},{:.5},{:.5}",
            t.utc_ns,
            t.error_east,
            t.error_north,
            t.error_depth,
            t.error_heading.to_degrees()
        )
        .map_err(&e)?;
    }
    w.flush().map_err(&e)?;

    fn jsonl<T: serde::Serialize>(
        path: &Path,
        items: impl Iterator<Item = T>,
    ) -> Result<(), SimError> {
        let e = |source| SimError::Write { path: path.to_path_buf(), source };
        let mut w = BufWriter::new(std::fs::File::create(path).map_err(e)?);
        for it in items {
            serde_json::to_writer(&mut w, &it).map_err(|x| e(x.into()))?;
            w.write_all(b"\n").map_err(e)?;
        }
        w.flush().map_err(e)
    }
    jsonl(&dir.join("ins.jsonl"), sim.ins().iter().map(|(s, _)| s))?;
    jsonl(&dir.join("dvl.jsonl"), sim.dvl().iter())?;
    jsonl(&dir.join("pps.jsonl"), sim.pps().iter())?;
    jsonl(&dir.join("events.jsonl"), sim.events().iter())?;

    let pg = photogrammetry::generate(&sim.scenario, &sim.world, &sim.grid);
    pg.write_ply(&dir.join("photogrammetry.ply"))?;

    let summary = RunSummary {
        scenario: sim.scenario.name.clone(),
        seed: sim.scenario.seed,
        utm_zone: sim.utm_zone,
        origin_utm: sim.origin_utm,
        start_utc_ns: sim.start_utc_ns,
        duration_s: sim.duration(),
        lines_flown: sim.flown_lines().into_iter().collect(),
        counts,
        pg_points: pg.points.len(),
        pg_local_to_utm: pg.local_to_utm_rows(),
        faults: sim.scenario.faults.clone(),
    };
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(&summary)
        .map_err(|x| SimError::Write { path: path.clone(), source: x.into() })?;
    std::fs::write(&path, text + "\n").map_err(werr(&path))?;
    Ok(summary)
}
