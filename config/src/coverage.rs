//! `[coverage]`: the coverage grid over the photogrammetry model's
//! footprint kept while the survey runs, and the compact status summary
//! for the acoustic modem. The model is `registration.model`.

use crate::Validator;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CoverageConfig {
    /// Keep the grid (needs `registration.model`).
    pub enabled: bool,
    /// Grid cell, metres.
    pub cell_m: f64,
    /// Accepted soundings a cell needs to count as covered.
    pub min_soundings: u32,
    /// Width of the character map in the health answer, characters.
    pub map_width: usize,
    /// Retired: the placement is `registration.placement` (validation says so).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_to_utm: Option<crate::registration::Moved>,
    /// Period of the modem status summary (`/health/modem`), seconds of survey data.
    pub modem_period_s: f64,
}

impl Default for CoverageConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            cell_m: 0.25,
            min_soundings: 5,
            map_width: 60,
            model_to_utm: None,
            modem_period_s: 60.0,
        }
    }
}

impl CoverageConfig {
    pub(crate) fn validate(&self, v: &mut Validator) {
        v.range("coverage.cell_m", self.cell_m, 0.01, 10.0);
        v.int_range("coverage.min_soundings", self.min_soundings, 1, 10_000);
        v.int_range("coverage.map_width", self.map_width, 8, 400);
        crate::registration::moved_to_placement(v, "coverage.model_to_utm", self.model_to_utm);
        v.range("coverage.modem_period_s", self.modem_period_s, 1.0, 3600.0);
    }
}

#[cfg(test)]
mod tests {
    use crate::Config;

    #[test]
    fn bad_values_are_named() {
        let text = "[coverage]\ncell_m = 0.0\nmin_soundings = 0\nmodel_to_utm = [1.0, 2.0]\n";
        let all = Config::from_toml_str(text, "c.toml").unwrap_err().to_string();
        for key in ["coverage.cell_m", "coverage.min_soundings", "coverage.model_to_utm"] {
            assert!(all.contains(key), "{key} missing from {all}");
        }
        // The retired placement key says where the placement went.
        assert!(all.contains("registration.placement"), "{all}");
    }
}
