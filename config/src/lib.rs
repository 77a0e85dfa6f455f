//! The seafuse configuration: one TOML file, one section per part of the
//! pipeline. Every struct rejects unknown keys, every field has a default
//! that is safe on a vehicle, and [`Config::validate`] reports *every*
//! problem at once, each naming the offending key and value.
//!
//! Each section lives in its own module and owns its own `validate`, so a
//! capability adds its settings without touching the others.

mod coverage;
mod filters;
mod georef;
mod health;
mod log;
mod peers;
mod registration;
mod sensors;
mod slam;
mod time;
mod validate;
mod view;

pub use coverage::*;
pub use filters::*;
pub use georef::*;
pub use health::*;
pub use log::*;
pub use peers::{UdpPeer, peer_allowed};
pub use registration::*;
pub use sensors::*;
pub use slam::SlamConfig;
pub use time::*;
pub use validate::{ConfigError, Problem, Validator};
pub use view::ViewConfig;

use serde::{Deserialize, Serialize};
use std::path::Path;

/// The whole configuration file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Vehicle identity, used in log file names and health reports.
    pub vehicle: VehicleConfig,
    /// Every sensor endpoint: sonar TCP, serial ports, UDP, PPS, CAN.
    pub sensors: SensorsConfig,
    /// Clock alignment (PPS, latencies, lock thresholds).
    pub time: TimeConfig,
    /// Mounting geometry, projection and navigation interpolation.
    pub georef: GeorefConfig,
    /// The swath filter chain.
    pub filters: FiltersConfig,
    /// Registration against the photogrammetry model.
    pub registration: RegistrationConfig,
    /// The MCAP log.
    pub log: LogConfig,
    /// The health socket.
    pub health: HealthConfig,
    /// Coverage of the model's footprint and the modem summary.
    pub coverage: CoverageConfig,
    /// The live view (Foxglove WebSocket), off by default.
    pub view: ViewConfig,
    /// Pass-to-pass registration and the pose graph, off by default.
    pub slam: SlamConfig,
}

/// Vehicle identity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleConfig {
    /// Short name, used in log file names (letters, digits, `-`, `_`).
    pub name: String,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        Self { name: "gavia".to_string() }
    }
}

impl Config {
    /// Parses TOML text; `origin` names the file in error messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let config: Config = toml::from_str(text)
            .map_err(|e| ConfigError::Parse { file: origin.to_string(), message: e.to_string() })?;
        config.validate_into_result(origin)?;
        Ok(config)
    }

    /// The configuration as TOML, which [`Config::from_toml_str`] reads back.
    pub fn to_toml_string(&self) -> Result<String, ConfigError> {
        toml::to_string(self)
            .map_err(|e| ConfigError::Parse { file: "(written)".into(), message: e.to_string() })
    }

    /// Reads, parses and validates a configuration file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::Read { file: path.display().to_string(), source: e })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Every problem in the configuration, each naming its key.
    pub fn validate(&self) -> Vec<Problem> {
        let mut v = Validator::default();
        self.vehicle.validate(&mut v);
        self.sensors.validate(&mut v);
        self.time.validate(&mut v);
        self.georef.validate(&mut v);
        self.filters.validate(&mut v);
        self.registration.validate(&mut v);
        self.log.validate(&mut v);
        self.health.validate(&mut v);
        self.coverage.validate(&mut v);
        self.view.validate(&mut v);
        self.slam.validate(&mut v);
        v.into_problems()
    }

    fn validate_into_result(&self, origin: &str) -> Result<(), ConfigError> {
        let problems = self.validate();
        if problems.is_empty() {
            Ok(())
        } else {
            Err(ConfigError::Invalid { file: origin.to_string(), problems })
        }
    }
}

impl VehicleConfig {
    fn validate(&self, v: &mut Validator) {
        let ok = !self.name.is_empty()
            && self.name.len() <= 32
            && self.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        v.check(ok, "vehicle.name", &self.name, "1-32 letters, digits, '-' or '_'");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_gives_safe_defaults() {
        let c = Config::from_toml_str("", "empty.toml").unwrap();
        assert_eq!(c, Config::default());
        assert!(c.validate().is_empty());
    }

    #[test]
    fn unknown_key_is_rejected_with_its_name() {
        let err = Config::from_toml_str("[vehicle]\nnmae = \"x\"\n", "bad.toml").unwrap_err();
        let text = err.to_string();
        assert!(text.contains("bad.toml") && text.contains("nmae"), "{text}");
    }

    #[test]
    fn bad_value_is_named() {
        let err = Config::from_toml_str("[vehicle]\nname = \"a b\"\n", "bad.toml").unwrap_err();
        let text = err.to_string();
        assert!(text.contains("vehicle.name") && text.contains("a b"), "{text}");
    }

    #[test]
    fn a_written_config_reads_back_the_same() {
        let mut c = Config::default();
        c.registration.placement = Some(ModelPlacement::from_matrix([
            [0.0, -1.0, 0.0, 461_610.5],
            [1.0, 0.0, 0.0, 3_964_177.25],
            [0.0, 0.0, 1.0, -57.0],
            [0.0, 0.0, 0.0, 1.0],
        ]));
        let text = c.to_toml_string().unwrap();
        assert_eq!(Config::from_toml_str(&text, "w.toml").unwrap(), c, "{text}");
    }

    #[test]
    fn the_example_config_is_valid() {
        let path = seafuse_fixtures::repo_root().join("deploy/seafused.toml");
        let c = Config::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert!(c.validate().is_empty());
    }
}
