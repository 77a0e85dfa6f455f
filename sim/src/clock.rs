//! Sensor clocks: how far each sensor's time stamps are from true UTC.

use crate::scenario::ClockConfig;

/// A free-running clock: offset, rate error and steps.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorClock {
    offset_s: f64,
    drift: f64,
    /// (mission time, step) in mission-time order.
    steps: Vec<(f64, f64)>,
    pub latency_s: f64,
    pub latency_jitter_s: f64,
}

impl SensorClock {
    pub fn new(cfg: &ClockConfig, mut steps: Vec<(f64, f64)>) -> Self {
        steps.sort_by(|a, b| a.0.total_cmp(&b.0));
        Self {
            offset_s: cfg.offset_s,
            drift: cfg.drift_ppm * 1e-6,
            steps,
            latency_s: cfg.latency_s,
            latency_jitter_s: cfg.latency_jitter_s,
        }
    }

    /// Clock reading minus true time at mission time `t`, seconds.
    pub fn error(&self, t: f64) -> f64 {
        let stepped: f64 = self.steps.iter().filter(|(at, _)| t >= *at).map(|(_, s)| s).sum();
        self.offset_s + self.drift * t + stepped
    }

    /// The clock's reading, ns since the Unix epoch, at mission time `t`.
    pub fn read_ns(&self, start_utc_ns: i64, t: f64) -> i64 {
        start_utc_ns + ((t + self.error(t)) * 1e9).round() as i64
    }
}

/// The host's monotonic clock at mission time zero: the host booted ten
/// minutes before the mission started.
pub const MONO_AT_START_NS: u64 = 600_000_000_000;

impl SensorClock {
    /// A monotonic reading of this clock at mission time `t`: it runs at the
    /// clock's rate but never steps (what `CLOCK_MONOTONIC` does on the host).
    pub fn read_mono_ns(&self, t: f64) -> u64 {
        let ns = (t * (1.0 + self.drift) * 1e9).round();
        MONO_AT_START_NS.saturating_add_signed(ns as i64)
    }
}

/// True UTC (ns) of mission time `t`.
pub fn utc_ns(start_utc_ns: i64, t: f64) -> i64 {
    start_utc_ns + (t * 1e9).round() as i64
}
