//! `[georef]`: mounting geometry, projection, navigation interpolation.

use crate::Validator;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GeorefConfig {
    /// UTM zone (1-60); 0 takes it from the first fix.
    pub utm_zone: u8,
    /// Refuse to georeference a ping further than this past the last fix, seconds.
    pub max_extrapolation_s: f64,
}

impl Default for GeorefConfig {
    fn default() -> Self {
        Self { utm_zone: 0, max_extrapolation_s: 0.2 }
    }
}

impl GeorefConfig {
    pub(crate) fn validate(&self, v: &mut Validator) {
        v.check(
            self.utm_zone <= 60,
            "georef.utm_zone",
            self.utm_zone,
            "must be 0 (auto) or 1..=60",
        );
        v.range("georef.max_extrapolation_s", self.max_extrapolation_s, 0.0, 5.0);
    }
}
