//! [`HostLatency`]: a sample's UTC from the host's receive time when there
//! is no PPS fit.

use super::state::{NS_PER_S, TimeQuality, UtcTime};
use seafuse_config::TimeConfig;

/// No PPS: a sample's UTC is the host's receive time (host realtime clock,
/// sampled by the caller when the first byte arrived) minus the configured
/// latency, flagged [`TimeQuality::HostLatency`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HostLatency {
    pub latency_ns: i64,
    pub sigma_s: f64,
}

impl HostLatency {
    pub fn new(cfg: &TimeConfig) -> Self {
        Self {
            latency_ns: (cfg.default_latency_s * NS_PER_S).round() as i64,
            sigma_s: cfg.host_latency_sigma_s,
        }
    }

    pub fn to_utc(&self, host_receive_utc_ns: i64) -> UtcTime {
        UtcTime {
            utc_ns: host_receive_utc_ns.saturating_sub(self.latency_ns),
            sigma_s: self.sigma_s,
            quality: TimeQuality::HostLatency,
        }
    }
}
