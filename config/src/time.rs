//! `[time]`: putting every sensor on one clock.
//!
//! Each sensor's time base (sonar 7k time, NMEA time, DVL time, host
//! monotonic) is fitted to UTC from PPS edges, each paired with the UTC
//! second it marks. The thresholds below decide when a fit is trusted
//! (locked), when it is carried on without PPS (holdover) and when a
//! disagreeing PPS pair means a clock step rather than an outlier.

use crate::Validator;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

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
    /// PPS pairs needed in the window before the fit counts as locked.
    pub lock_min_pairs: u32,
    /// Robust (MAD) residual sigma of the fit at or below which it counts
    /// as locked, seconds.
    pub lock_max_sigma_s: f64,
    /// No PPS pair for this long: the clock goes into holdover, seconds.
    pub pps_timeout_s: f64,
    /// Holdover longer than this: the clock is unlocked, seconds.
    pub max_holdover_s: f64,
    /// Assumed wander of a free-running sensor oscillator during holdover,
    /// parts per million; the reported uncertainty grows by this × elapsed.
    pub holdover_drift_ppm: f64,
    /// A PPS pair further than this from the fitted model is kept out of
    /// the fit (outlier, wrong second label, or the start of a step), seconds.
    pub outlier_threshold_s: f64,
    /// Consecutive out-of-model pairs agreeing with each other that are
    /// taken as a clock step (sensor reboot, re-set clock): the fit restarts
    /// from them instead of smearing across the step.
    pub step_confirm_pairs: u32,
    /// 1-sigma uncertainty reported for host-receive-time stamps (no PPS), seconds.
    pub host_latency_sigma_s: f64,
    /// Take every sensor's own time stamps as UTC, unchanged (sensors
    /// disciplined to UTC themselves, or recorded files that carry no host
    /// receive times). Off: each sensor's clock is fitted to the host's
    /// receive times, and the host clock to UTC with PPS.
    pub trust_sensor_clocks: bool,
    /// Per sensor (by name): the mean delay from a measurement to the host
    /// receiving its first byte, seconds; sensors not named use
    /// `default_latency_s`. Subtracted from receive times before a sensor's
    /// clock is fitted to them, so it sets that clock's offset directly.
    pub latency_s: BTreeMap<String, f64>,
    /// Per sensor (by name): a known offset of its clock, UTC minus its time
    /// stamps, seconds, applied where the stamps are taken as UTC
    /// (`trust_sensor_clocks`, or `seafuse process` on recorded files, which
    /// carry no receive times to fit the clocks to). Unnamed sensors: 0.
    pub offset_s: BTreeMap<String, f64>,
    /// Sliding window of a sensor clock's fit to receive times, seconds
    /// (at most 128 bins of it are kept).
    pub receive_window_s: f64,
    /// Receive times are gathered per this much sensor time and their
    /// median offset is one point of a sensor clock's fit, seconds.
    pub receive_bin_s: f64,
    /// A receive-time point further than this from a sensor clock's fit is
    /// kept out of it (or starts a step), seconds.
    pub receive_outlier_s: f64,
    /// A sensor clock's fit to receive times counts as locked when its
    /// residual sigma is at most this, seconds.
    pub receive_lock_sigma_s: f64,
}

impl TimeConfig {
    /// The configured transport latency of sensor `name`, seconds.
    pub fn latency_of(&self, name: &str) -> f64 {
        self.latency_s.get(name).copied().unwrap_or(self.default_latency_s)
    }
}

impl Default for TimeConfig {
    fn default() -> Self {
        Self {
            use_pps: true,
            default_latency_s: 0.0,
            window_s: 60.0,
            lock_min_pairs: 8,
            lock_max_sigma_s: 200e-6,
            pps_timeout_s: 2.5,
            max_holdover_s: 600.0,
            holdover_drift_ppm: 2.0,
            outlier_threshold_s: 1e-3,
            step_confirm_pairs: 3,
            host_latency_sigma_s: 0.01,
            trust_sensor_clocks: false,
            latency_s: BTreeMap::new(),
            offset_s: BTreeMap::new(),
            receive_window_s: 120.0,
            receive_bin_s: 1.0,
            receive_outlier_s: 0.01,
            receive_lock_sigma_s: 0.002,
        }
    }
}

impl TimeConfig {
    pub(crate) fn validate(&self, v: &mut Validator) {
        v.range("time.default_latency_s", self.default_latency_s, -1.0, 1.0);
        v.range("time.window_s", self.window_s, 2.0, 3600.0);
        v.int_range("time.lock_min_pairs", self.lock_min_pairs, 2, 128);
        v.range("time.lock_max_sigma_s", self.lock_max_sigma_s, 1e-9, 0.1);
        v.range("time.pps_timeout_s", self.pps_timeout_s, 1.0, 60.0);
        v.range("time.max_holdover_s", self.max_holdover_s, 0.0, 86400.0);
        v.range("time.holdover_drift_ppm", self.holdover_drift_ppm, 0.0, 1000.0);
        v.range("time.outlier_threshold_s", self.outlier_threshold_s, 1e-6, 0.4);
        v.int_range("time.step_confirm_pairs", self.step_confirm_pairs, 2, 60);
        v.range("time.host_latency_sigma_s", self.host_latency_sigma_s, 0.0, 10.0);
        for (name, l) in &self.latency_s {
            v.range(&format!("time.latency_s.{name}"), *l, -1.0, 1.0);
        }
        for (name, o) in &self.offset_s {
            v.range(&format!("time.offset_s.{name}"), *o, -86400.0, 86400.0);
        }
        v.range("time.receive_window_s", self.receive_window_s, 2.0, 3600.0);
        v.range("time.receive_bin_s", self.receive_bin_s, 0.05, 60.0);
        v.range("time.receive_outlier_s", self.receive_outlier_s, 1e-5, 0.4);
        v.range("time.receive_lock_sigma_s", self.receive_lock_sigma_s, 1e-7, 0.1);
    }
}
