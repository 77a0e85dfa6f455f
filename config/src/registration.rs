//! `[registration]`: registration against the photogrammetry model.
//!
//! Every numeric setting is an optional override: left out, it is derived
//! from the data (the model's point spacing and extent), which is what the
//! defaults are designed for.

use crate::Validator;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RegistrationConfig {
    /// The photogrammetry model (PLY, XYZ, LAS/LAZ); none disables registration.
    pub model: Option<PathBuf>,
    /// Fine working resolution, metres (default: from the model's spacing).
    pub voxel_m: Option<f64>,
    /// Coarse search height-map cell, metres (default: model diagonal / 48).
    pub coarse_cell_m: Option<f64>,
    /// Yaw sweep step, degrees (default: what the coarse cell resolves).
    pub yaw_step_deg: Option<f64>,
    /// Estimate a scale factor (PG models of uncertain scale).
    pub estimate_scale: bool,
    /// Least fraction of soundings over the model that must fit it (0..1).
    pub min_fitness: f64,
    /// Least number of soundings over the model before an answer is given.
    pub min_overlap: usize,
    /// Hessian eigenvalue ratio below which a direction is reported as unconstrained.
    pub degenerate_ratio: f64,
}

impl Default for RegistrationConfig {
    fn default() -> Self {
        RegistrationConfig {
            model: None,
            voxel_m: None,
            coarse_cell_m: None,
            yaw_step_deg: None,
            estimate_scale: false,
            min_fitness: 0.7,
            min_overlap: 200,
            degenerate_ratio: 1e-4,
        }
    }
}

impl RegistrationConfig {
    pub(crate) fn validate(&self, v: &mut Validator) {
        if let Some(x) = self.voxel_m {
            v.range("registration.voxel_m", x, 0.001, 10.0);
        }
        if let Some(x) = self.coarse_cell_m {
            v.range("registration.coarse_cell_m", x, 0.01, 50.0);
        }
        if let Some(x) = self.yaw_step_deg {
            v.range("registration.yaw_step_deg", x, 0.05, 30.0);
        }
        v.range("registration.min_fitness", self.min_fitness, 0.0, 1.0);
        v.range("registration.degenerate_ratio", self.degenerate_ratio, 0.0, 0.5);
        v.check(
            self.min_overlap >= 10,
            "registration.min_overlap",
            self.min_overlap,
            "must be at least 10",
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_bad_values_are_named() {
        let mut v = Validator::default();
        RegistrationConfig::default().validate(&mut v);
        assert!(v.into_problems().is_empty());
        let c = RegistrationConfig { min_fitness: 1.5, voxel_m: Some(-1.0), ..Default::default() };
        let mut v = Validator::default();
        c.validate(&mut v);
        let keys: Vec<String> = v.into_problems().into_iter().map(|p| p.key).collect();
        assert_eq!(keys, vec!["registration.voxel_m", "registration.min_fitness"]);
    }

    #[test]
    fn parses_from_toml() {
        let c: RegistrationConfig =
            toml::from_str("model = \"wreck.ply\"\nvoxel_m = 0.1\n").unwrap();
        assert_eq!(c.voxel_m, Some(0.1));
        assert!(toml::from_str::<RegistrationConfig>("voxle_m = 0.1").is_err());
    }
}
