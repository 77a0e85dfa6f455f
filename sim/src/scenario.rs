//! The scenario file: site, wreck, mission, sensors, clocks, faults.
//!
//! Every table rejects unknown keys and every field has a default, so a
//! scenario only states what differs from a nominal JU88-like survey off
//! Malta. [`Scenario::validate`] reports every problem at once, each with
//! its dotted key.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use crate::SimError;

/// A whole simulated survey.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    pub name: String,
    /// Every random draw derives from this.
    pub seed: u64,
    /// UTC of mission time zero, `YYYY-MM-DDTHH:MM:SSZ`.
    pub start_utc: String,
    /// Stop the simulation here even if the mission has more lines, seconds.
    pub max_duration_s: Option<f64>,
    pub origin: OriginConfig,
    pub seabed: SeabedConfig,
    pub wreck: WreckConfig,
    pub mission: MissionConfig,
    pub sonar: SonarConfig,
    pub ins: InsConfig,
    pub dvl: DvlConfig,
    pub pps: PpsConfig,
    pub clocks: ClocksConfig,
    pub photogrammetry: PhotogrammetryConfig,
    pub faults: Vec<Fault>,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            name: "unnamed".into(),
            seed: 1,
            start_utc: "2024-06-12T09:00:00Z".into(),
            max_duration_s: None,
            origin: OriginConfig::default(),
            seabed: SeabedConfig::default(),
            wreck: WreckConfig::default(),
            mission: MissionConfig::default(),
            sonar: SonarConfig::default(),
            ins: InsConfig::default(),
            dvl: DvlConfig::default(),
            pps: PpsConfig::default(),
            clocks: ClocksConfig::default(),
            photogrammetry: PhotogrammetryConfig::default(),
            faults: Vec::new(),
        }
    }
}

/// Mission origin: the local frame's (0, 0) and the UTM zone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OriginConfig {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// UTM zone; 0 takes the standard zone of `lon_deg`.
    pub utm_zone: u8,
}

impl Default for OriginConfig {
    fn default() -> Self {
        // Off the south-east coast of Malta, WGS84 / UTM 33N.
        Self { lat_deg: 35.8210, lon_deg: 14.5750, utm_zone: 33 }
    }
}

/// Seabed: a sloping plane with sand ripples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SeabedConfig {
    /// Depth of the seabed under the wreck centre, metres, positive down.
    pub depth_m: f64,
    pub slope_deg: f64,
    /// Direction the seabed descends towards, degrees clockwise from north.
    pub downslope_heading_deg: f64,
    /// Ripple crest-to-trough half height, metres.
    pub ripple_amplitude_m: f64,
    pub ripple_wavelength_m: f64,
    /// Direction the crests run along, degrees clockwise from north.
    pub ripple_crest_heading_deg: f64,
}

impl Default for SeabedConfig {
    fn default() -> Self {
        Self {
            depth_m: 57.0,
            slope_deg: 1.5,
            downslope_heading_deg: 120.0,
            ripple_amplitude_m: 0.04,
            ripple_wavelength_m: 0.9,
            ripple_crest_heading_deg: 20.0,
        }
    }
}

/// Where the wreck comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WreckKind {
    /// A procedural twin-engined aircraft: fuselage, wings, two engines,
    /// a tail section broken off and lying beside it.
    Aircraft,
    /// A point cloud (local frame, z up, seabed near z = 0) rasterised into
    /// a height grid on top of the seabed.
    Cloud,
    /// Bare seabed (for degenerate-registration tests).
    None,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WreckConfig {
    pub kind: WreckKind,
    /// Wreck centre east of the mission origin, metres.
    pub east_m: f64,
    /// Wreck centre north of the mission origin, metres.
    pub north_m: f64,
    /// Direction the nose points, degrees clockwise from north.
    pub heading_deg: f64,
    /// List of the wreck, degrees, starboard wing down positive.
    pub roll_deg: f64,
    /// How deep the lowest part of the fuselage sits in the sediment, metres.
    pub burial_m: f64,
    /// Scale of the procedural aircraft (1.0: JU88-sized, 14.4 m long, 20 m span).
    pub scale: f64,
    /// Point cloud file for `kind = "cloud"` (ASCII `x y z [...]` per line).
    pub cloud_path: Option<PathBuf>,
    /// Height-grid cell for `kind = "cloud"`, metres.
    pub cloud_cell_m: f64,
}

impl Default for WreckConfig {
    fn default() -> Self {
        Self {
            kind: WreckKind::Aircraft,
            east_m: 0.0,
            north_m: 0.0,
            heading_deg: 35.0,
            roll_deg: 4.0,
            burial_m: 0.4,
            scale: 1.0,
            cloud_path: None,
            cloud_cell_m: 0.05,
        }
    }
}

/// Crosshatch lawnmower over the wreck.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MissionConfig {
    /// Pattern centre, relative to the wreck centre, metres east / north.
    pub centre_offset_east_m: f64,
    pub centre_offset_north_m: f64,
    /// Heading of the first set of lines, degrees clockwise from north.
    pub line_heading_deg: f64,
    pub line_length_m: f64,
    pub line_spacing_m: f64,
    /// Lines in each direction.
    pub lines_per_direction: u32,
    /// Fly a second set of lines at right angles to the first.
    pub crosshatch: bool,
    /// Indices (in flown order, from 0) of lines left out of the mission.
    pub skip_lines: Vec<u32>,
    /// Commanded altitude above the seabed, metres.
    pub altitude_m: f64,
    pub speed_mps: f64,
    /// Extra altitude oscillation near the wreck (the ±3 m seen in practice), metres.
    pub wobble_amplitude_m: f64,
    pub wobble_period_s: f64,
    /// The depth controller's lag following the DVL altitude, seconds.
    pub follow_time_constant_s: f64,
    /// Run-in before and run-out after each line, metres.
    pub run_in_m: f64,
}

impl Default for MissionConfig {
    fn default() -> Self {
        Self {
            centre_offset_east_m: 0.0,
            centre_offset_north_m: 0.0,
            line_heading_deg: 0.0,
            line_length_m: 40.0,
            line_spacing_m: 4.0,
            lines_per_direction: 4,
            crosshatch: true,
            skip_lines: Vec::new(),
            altitude_m: 6.0,
            speed_mps: 1.5,
            wobble_amplitude_m: 1.0,
            wobble_period_s: 9.0,
            follow_time_constant_s: 2.5,
            run_in_m: 2.0,
        }
    }
}

/// BlueView MB2250 multibeam.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SonarConfig {
    pub ping_period_s: f64,
    pub beams: u16,
    pub swath_deg: f64,
    pub beam_width_deg: f64,
    pub min_range_m: f64,
    pub max_range_m: f64,
    /// Sample rate of the detection samples, Hz.
    pub sample_rate_hz: f64,
    /// Sound speed in the water, and what the sonar is told it is.
    pub sound_speed_mps: f64,
    pub reported_sound_speed_mps: Option<f64>,
    /// Range noise (1 sigma) at nadir, metres.
    pub range_noise_nadir_m: f64,
    /// Range noise (1 sigma) at the outermost beam, metres; quadratic in angle between.
    pub range_noise_outer_m: f64,
    /// Per-beam probability of a spike (range off by 0.3..1.5 m either way).
    pub spike_rate: f64,
    /// Per-beam probability of a water-column return (fish, bubbles).
    pub water_column_rate: f64,
    /// Per-beam probability of a nadir artefact for beams within `nadir_half_angle_deg`.
    pub nadir_rate: f64,
    pub nadir_half_angle_deg: f64,
    /// Probability that the sonar marks an injected outlier poor.
    pub outlier_flagged_rate: f64,
    /// Probability that the sonar marks a good detection poor.
    pub good_flagged_rate: f64,
    /// Sonar position in the vehicle frame (x fwd, y stbd, z down), metres.
    pub lever_arm_m: [f64; 3],
    /// Sonar mounting roll, pitch, yaw relative to the vehicle, degrees.
    pub mount_rpy_deg: [f64; 3],
}

impl Default for SonarConfig {
    fn default() -> Self {
        Self {
            ping_period_s: 0.05,
            beams: 512,
            swath_deg: 120.0,
            beam_width_deg: 1.0,
            min_range_m: 0.5,
            max_range_m: 10.0,
            sample_rate_hz: 250_000.0,
            sound_speed_mps: 1510.0,
            reported_sound_speed_mps: None,
            range_noise_nadir_m: 0.006,
            range_noise_outer_m: 0.03,
            spike_rate: 0.002,
            water_column_rate: 0.001,
            nadir_rate: 0.15,
            nadir_half_angle_deg: 3.0,
            outlier_flagged_rate: 0.3,
            good_flagged_rate: 0.001,
            lever_arm_m: [0.6, 0.0, 0.25],
            mount_rpy_deg: [0.0, 0.0, 0.0],
        }
    }
}

/// DVL-aided INS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InsConfig {
    pub rate_hz: f64,
    /// Horizontal position random walk, metres per sqrt(second), per axis.
    pub position_random_walk: f64,
    /// Drift of the navigated position caused by the current, metres per second east, north.
    pub current_bias_mps: [f64; 2],
    /// White noise on each output position, metres.
    pub position_noise_m: f64,
    pub depth_noise_m: f64,
    pub roll_pitch_noise_deg: f64,
    pub heading_noise_deg: f64,
    /// Constant heading error, degrees.
    pub heading_bias_deg: f64,
    /// Water current the vehicle crabs into, metres per second east, north.
    pub water_current_mps: [f64; 2],
}

impl Default for InsConfig {
    fn default() -> Self {
        Self {
            rate_hz: 20.0,
            position_random_walk: 0.005,
            current_bias_mps: [0.002, -0.001],
            position_noise_m: 0.003,
            depth_noise_m: 0.01,
            roll_pitch_noise_deg: 0.01,
            heading_noise_deg: 0.02,
            heading_bias_deg: 0.0,
            water_current_mps: [0.1, 0.05],
        }
    }
}

/// Bottom-tracking DVL (four Janus beams).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DvlConfig {
    pub rate_hz: f64,
    /// Beam angle from the vertical, degrees.
    pub beam_angle_deg: f64,
    pub max_range_m: f64,
    pub range_noise_m: f64,
    pub velocity_noise_mps: f64,
}

impl Default for DvlConfig {
    fn default() -> Self {
        Self {
            rate_hz: 5.0,
            beam_angle_deg: 30.0,
            max_range_m: 40.0,
            range_noise_m: 0.01,
            velocity_noise_mps: 0.003,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpsConfig {
    pub enabled: bool,
    /// Host timestamping jitter of the assert edge (1 sigma), seconds.
    pub jitter_s: f64,
}

impl Default for PpsConfig {
    fn default() -> Self {
        Self { enabled: true, jitter_s: 2e-6 }
    }
}

/// One sensor's clock relative to true UTC, and its transport latency.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClockConfig {
    /// Sensor clock minus UTC at mission time zero, seconds.
    pub offset_s: f64,
    /// Rate error, parts per million (positive: the clock runs fast).
    pub drift_ppm: f64,
    /// Time from measurement to the host receiving the first byte, seconds.
    pub latency_s: f64,
    /// Latency jitter (1 sigma, never negative overall), seconds.
    pub latency_jitter_s: f64,
}

impl Default for ClockConfig {
    fn default() -> Self {
        Self { offset_s: 0.0, drift_ppm: 0.0, latency_s: 0.002, latency_jitter_s: 0.0002 }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClocksConfig {
    pub sonar: ClockConfig,
    pub ins: ClockConfig,
    pub dvl: ClockConfig,
    /// The host's own clock (its latency fields are unused).
    pub host: ClockConfig,
}

impl Default for ClocksConfig {
    fn default() -> Self {
        Self {
            // A free-running sonar clock far off UTC: without the clock
            // model its pings would be posed 0.35 s (half a metre) late.
            sonar: ClockConfig {
                offset_s: 0.35,
                drift_ppm: 20.0,
                latency_s: 0.004,
                latency_jitter_s: 0.0005,
            },
            ins: ClockConfig {
                offset_s: -0.0031,
                drift_ppm: -2.0,
                latency_s: 0.003,
                latency_jitter_s: 0.0003,
            },
            dvl: ClockConfig {
                offset_s: 0.0472,
                drift_ppm: 30.0,
                latency_s: 0.006,
                latency_jitter_s: 0.0005,
            },
            // The host's realtime clock, NTP-set to a few milliseconds.
            host: ClockConfig {
                offset_s: 0.0021,
                drift_ppm: 8.0,
                latency_s: 0.0,
                latency_jitter_s: 0.0,
            },
        }
    }
}

/// The divers' photogrammetry model of the wreck.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhotogrammetryConfig {
    /// Approximate point spacing on surfaces, metres.
    pub spacing_m: f64,
    /// Seabed around the wreck's footprint included in the model, metres.
    pub margin_m: f64,
    /// Point noise (1 sigma per axis), metres.
    pub noise_m: f64,
    /// Local frame origin relative to the wreck centre, metres east, north, up.
    pub origin_offset_m: [f64; 3],
    /// Rotation of the local frame about the vertical, degrees,
    /// counter-clockwise seen from above: local x points this far
    /// anticlockwise from east (180: west). See [`crate::photogrammetry`].
    pub yaw_deg: f64,
    /// Scale error of the model (1.0: true scale).
    pub scale: f64,
}

impl Default for PhotogrammetryConfig {
    fn default() -> Self {
        Self {
            spacing_m: 0.02,
            margin_m: 2.0,
            noise_m: 0.005,
            origin_offset_m: [1.3, -0.7, 0.0],
            yaw_deg: 0.0,
            scale: 1.0,
        }
    }
}

/// A sensor whose stream a fault can hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorId {
    Sonar,
    Ins,
    Dvl,
    Pps,
}

impl SensorId {
    pub const fn name(self) -> &'static str {
        match self {
            SensorId::Sonar => "sonar",
            SensorId::Ins => "ins",
            SensorId::Dvl => "dvl",
            SensorId::Pps => "pps",
        }
    }
}

/// Something going wrong during the mission, at mission time `*_s`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Fault {
    /// The sensor sends nothing for a while.
    Dropout { sensor: SensorId, start_s: f64, duration_s: f64 },
    /// Random bytes on the sensor's line between two messages.
    Garbage { sensor: SensorId, at_s: f64, bytes: usize },
    /// The sensor's clock jumps (reboot, wrong second label).
    ClockStep { sensor: SensorId, at_s: f64, step_s: f64 },
    /// No PPS edges for a while.
    PpsLoss { start_s: f64, duration_s: f64 },
    /// The sonar's TCP connection drops; pings made while it is down are lost.
    SonarDisconnect { at_s: f64, duration_s: f64 },
}

/// The shipped scenarios, built in so `seafuse demo` needs no files.
pub const BUILTIN: [(&str, &str); 3] = [
    ("nominal", include_str!("../scenarios/nominal.toml")),
    ("hard", include_str!("../scenarios/hard.toml")),
    ("faults", include_str!("../scenarios/faults.toml")),
];

impl Scenario {
    /// A shipped scenario by name (`nominal`, `hard`, `faults`).
    pub fn builtin(name: &str) -> Result<Self, SimError> {
        let (_, text) =
            BUILTIN.iter().find(|(n, _)| *n == name).ok_or_else(|| SimError::Parse {
                file: name.to_string(),
                message: format!(
                    "no built-in scenario {name:?} (have: {})",
                    BUILTIN.map(|(n, _)| n).join(", ")
                ),
            })?;
        Self::from_toml(text, &format!("sim/scenarios/{name}.toml"))
    }

    /// Reads and validates a scenario file.
    pub fn from_file(path: &Path) -> Result<Self, SimError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| SimError::Read { path: path.to_path_buf(), source })?;
        let mut scenario = Self::from_toml(&text, &path.display().to_string())?;
        // A relative cloud path is relative to the scenario file.
        if let (Some(cloud), Some(dir)) = (&scenario.wreck.cloud_path, path.parent())
            && cloud.is_relative()
        {
            scenario.wreck.cloud_path = Some(dir.join(cloud));
        }
        Ok(scenario)
    }

    /// Parses and validates scenario text; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, SimError> {
        let scenario: Scenario = toml::from_str(text)
            .map_err(|e| SimError::Parse { file: origin.to_string(), message: e.to_string() })?;
        let problems = scenario.validate();
        if problems.is_empty() {
            Ok(scenario)
        } else {
            Err(SimError::Invalid { file: origin.to_string(), problems })
        }
    }

    /// Every problem, as `key = value: reason`.
    pub fn validate(&self) -> Vec<String> {
        let mut p = Vec::new();
        let mut range = |key: &str, v: f64, lo: f64, hi: f64| {
            if !(v >= lo && v <= hi) {
                p.push(format!("{key} = {v}: must be between {lo} and {hi}"));
            }
        };
        range("origin.lat_deg", self.origin.lat_deg, -80.0, 84.0);
        range("origin.lon_deg", self.origin.lon_deg, -180.0, 180.0);
        range("origin.utm_zone", f64::from(self.origin.utm_zone), 0.0, 60.0);
        range("seabed.depth_m", self.seabed.depth_m, 5.0, 6000.0);
        range("seabed.slope_deg", self.seabed.slope_deg, 0.0, 30.0);
        range("seabed.ripple_amplitude_m", self.seabed.ripple_amplitude_m, 0.0, 0.5);
        range("seabed.ripple_wavelength_m", self.seabed.ripple_wavelength_m, 0.1, 100.0);
        range("wreck.roll_deg", self.wreck.roll_deg, -45.0, 45.0);
        range("wreck.burial_m", self.wreck.burial_m, 0.0, 1.5);
        range("wreck.scale", self.wreck.scale, 0.1, 10.0);
        range("wreck.cloud_cell_m", self.wreck.cloud_cell_m, 0.005, 1.0);
        let m = &self.mission;
        range("mission.line_length_m", m.line_length_m, 1.0, 10_000.0);
        range("mission.line_spacing_m", m.line_spacing_m, 0.5, 1000.0);
        range("mission.lines_per_direction", f64::from(m.lines_per_direction), 1.0, 1000.0);
        range("mission.altitude_m", m.altitude_m, 1.0, 50.0);
        range("mission.speed_mps", m.speed_mps, 0.2, 5.0);
        range("mission.wobble_amplitude_m", m.wobble_amplitude_m, 0.0, 5.0);
        range("mission.wobble_period_s", m.wobble_period_s, 1.0, 600.0);
        range("mission.follow_time_constant_s", m.follow_time_constant_s, 0.0, 60.0);
        range("mission.run_in_m", m.run_in_m, 0.0, 100.0);
        let s = &self.sonar;
        range("sonar.ping_period_s", s.ping_period_s, 1.0 / 60.0, 10.0);
        range("sonar.beams", f64::from(s.beams), 1.0, 1024.0);
        range("sonar.swath_deg", s.swath_deg, 1.0, 170.0);
        range("sonar.beam_width_deg", s.beam_width_deg, 0.1, 10.0);
        range("sonar.min_range_m", s.min_range_m, 0.0, s.max_range_m);
        range("sonar.max_range_m", s.max_range_m, 0.5, 200.0);
        range("sonar.sample_rate_hz", s.sample_rate_hz, 1000.0, 1e8);
        range("sonar.sound_speed_mps", s.sound_speed_mps, 1400.0, 1600.0);
        if let Some(c) = s.reported_sound_speed_mps {
            range("sonar.reported_sound_speed_mps", c, 1400.0, 1600.0);
        }
        range("sonar.range_noise_nadir_m", s.range_noise_nadir_m, 0.0, 1.0);
        range("sonar.range_noise_outer_m", s.range_noise_outer_m, 0.0, 1.0);
        for (key, v) in [
            ("sonar.spike_rate", s.spike_rate),
            ("sonar.water_column_rate", s.water_column_rate),
            ("sonar.nadir_rate", s.nadir_rate),
            ("sonar.outlier_flagged_rate", s.outlier_flagged_rate),
            ("sonar.good_flagged_rate", s.good_flagged_rate),
        ] {
            range(key, v, 0.0, 1.0);
        }
        range("sonar.nadir_half_angle_deg", s.nadir_half_angle_deg, 0.0, 30.0);
        range("ins.rate_hz", self.ins.rate_hz, 0.1, 1000.0);
        range("ins.position_random_walk", self.ins.position_random_walk, 0.0, 10.0);
        range("ins.position_noise_m", self.ins.position_noise_m, 0.0, 10.0);
        range("dvl.rate_hz", self.dvl.rate_hz, 0.1, 100.0);
        range("dvl.beam_angle_deg", self.dvl.beam_angle_deg, 0.0, 45.0);
        range("dvl.max_range_m", self.dvl.max_range_m, 1.0, 500.0);
        range("photogrammetry.spacing_m", self.photogrammetry.spacing_m, 0.002, 1.0);
        range("photogrammetry.margin_m", self.photogrammetry.margin_m, 0.0, 50.0);
        range("photogrammetry.noise_m", self.photogrammetry.noise_m, 0.0, 1.0);
        range("photogrammetry.scale", self.photogrammetry.scale, 0.5, 2.0);
        for (name, c) in [
            ("sonar", &self.clocks.sonar),
            ("ins", &self.clocks.ins),
            ("dvl", &self.clocks.dvl),
            ("host", &self.clocks.host),
        ] {
            range(&format!("clocks.{name}.offset_s"), c.offset_s, -1e6, 1e6);
            range(&format!("clocks.{name}.drift_ppm"), c.drift_ppm, -1000.0, 1000.0);
            range(&format!("clocks.{name}.latency_s"), c.latency_s, 0.0, 10.0);
            range(&format!("clocks.{name}.latency_jitter_s"), c.latency_jitter_s, 0.0, 1.0);
        }
        if let Some(d) = self.max_duration_s {
            range("max_duration_s", d, 0.0, 1e6);
        }
        if self.wreck.kind == WreckKind::Cloud && self.wreck.cloud_path.is_none() {
            p.push("wreck.cloud_path = (none): required when wreck.kind = \"cloud\"".into());
        }
        if crate::geo::parse_utc(&self.start_utc).is_none() {
            p.push(format!("start_utc = {:?}: expected YYYY-MM-DDTHH:MM:SSZ", self.start_utc));
        }
        for (i, f) in self.faults.iter().enumerate() {
            let (t, d) = match f {
                Fault::Dropout { start_s, duration_s, .. }
                | Fault::PpsLoss { start_s, duration_s }
                | Fault::SonarDisconnect { at_s: start_s, duration_s } => (*start_s, *duration_s),
                Fault::Garbage { at_s, bytes, .. } => {
                    if *bytes > 1 << 20 {
                        p.push(format!("faults[{i}].bytes = {bytes}: at most 1048576"));
                    }
                    (*at_s, 0.0)
                }
                Fault::ClockStep { at_s, step_s, .. } => {
                    if !step_s.is_finite() {
                        p.push(format!("faults[{i}].step_s = {step_s}: must be finite"));
                    }
                    (*at_s, 0.0)
                }
            };
            if !(t >= 0.0 && t.is_finite()) {
                p.push(format!("faults[{i}] time = {t}: must be >= 0"));
            }
            if !(d >= 0.0 && d.is_finite()) {
                p.push(format!("faults[{i}].duration_s = {d}: must be >= 0"));
            }
        }
        p
    }

    /// UTM zone of the mission.
    pub fn utm_zone(&self) -> u8 {
        if self.origin.utm_zone == 0 {
            crate::geo::standard_zone(self.origin.lon_deg)
        } else {
            self.origin.utm_zone
        }
    }
}
