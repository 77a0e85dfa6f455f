//! `[health]`: the operator's Unix socket.

use crate::Validator;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HealthConfig {
    /// Path of the Unix domain socket answering line-delimited JSON.
    pub socket: PathBuf,
    /// Largest request line accepted, in bytes.
    pub max_request_bytes: usize,
    /// Period of health snapshots written to the log, seconds.
    pub snapshot_period_s: f64,
}

impl Default for HealthConfig {
    fn default() -> Self {
        Self {
            socket: PathBuf::from("/run/seafuse/health.sock"),
            max_request_bytes: 4096,
            snapshot_period_s: 1.0,
        }
    }
}

impl HealthConfig {
    pub(crate) fn validate(&self, v: &mut Validator) {
        v.check(!self.socket.as_os_str().is_empty(), "health.socket", "\"\"", "must be a path");
        v.int_range("health.max_request_bytes", self.max_request_bytes, 64, 1 << 20);
        v.range("health.snapshot_period_s", self.snapshot_period_s, 0.1, 3600.0);
    }
}
