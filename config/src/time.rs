//! `[time]`: putting every sensor on one clock.

use crate::Validator;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimeConfig {
    /// Use PPS edges when a PPS source is configured.
    pub use_pps: bool,
    /// Without PPS: assumed delay between a sensor's measurement and the
    /// host receiving its first byte, seconds.
    pub default_latency_s: f64,
    /// Sliding window of PPS pairs used to fit offset and drift, seconds.
    pub window_s: f64,
}

impl Default for TimeConfig {
    fn default() -> Self {
        Self { use_pps: true, default_latency_s: 0.0, window_s: 60.0 }
    }
}

impl TimeConfig {
    pub(crate) fn validate(&self, v: &mut Validator) {
        v.range("time.default_latency_s", self.default_latency_s, -1.0, 1.0);
        v.range("time.window_s", self.window_s, 2.0, 3600.0);
    }
}
