//! [`ReceiveClock`]: a sensor's own clock fitted to the host's receive
//! times, bin by bin.

use super::sensor::SensorClock;
use super::state::{NS_PER_S, PpsOutcome, TimeQuality, UtcTime};
use seafuse_config::TimeConfig;
use std::collections::VecDeque;

/// Receive-time pairs kept for looking up a sample's own receive time.
const RECENT_PAIRS: usize = 64;
/// Receive-time pairs gathered into one bin at most (a stream far faster
/// than any sensor here is thinned rather than grown without bound).
const MAX_BIN_PAIRS: usize = 4096;

/// A sensor's own clock (7k time, NMEA time, DVL time) fitted to the host's
/// receive times.
///
/// Each message gives a pair: the sensor's time stamp and the host time its
/// first byte arrived, minus the sensor's configured transport latency. One
/// pair carries the transport jitter (hundreds of microseconds on a serial
/// line or TCP); the median of a bin of them (`time.receive_bin_s` of
/// sensor time) is one point of a robust offset + drift fit (the same
/// Theil-Sen fit, states, outlier and step rules as [`SensorClock`], with
/// the `time.receive_*` thresholds). So a sensor time maps onto host time to
/// the jitter divided by the square root of the pairs in the window, and
/// the host clock maps onto UTC with PPS.
///
/// A sensor clock step (a reboot) shows in the very first sample after it:
/// [`ReceiveClock::to_reference`] then uses that sample's own receive time
/// until the fit has re-locked on the new offset, rather than the old fit.
#[derive(Debug, Clone)]
pub struct ReceiveClock {
    clock: SensorClock,
    bin_ns: i64,
    outlier_ns: i64,
    bin_index: Option<i64>,
    /// `(sensor_ns, reference - sensor)` of the open bin.
    bin: Vec<(i64, i64)>,
    /// The latest pairs `(sensor_ns, reference_ns)`.
    recent: VecDeque<(i64, i64)>,
    last_outcome: Option<PpsOutcome>,
}

impl ReceiveClock {
    pub fn new(cfg: &TimeConfig) -> Self {
        Self {
            clock: SensorClock::for_receive_times(cfg),
            bin_ns: ((cfg.receive_bin_s * NS_PER_S) as i64).max(1),
            outlier_ns: (cfg.receive_outlier_s * NS_PER_S) as i64,
            bin_index: None,
            bin: Vec::new(),
            recent: VecDeque::new(),
            last_outcome: None,
        }
    }

    pub fn clock(&self) -> &SensorClock {
        &self.clock
    }

    /// What became of the last closed bin.
    pub fn last_outcome(&self) -> Option<PpsOutcome> {
        self.last_outcome
    }

    /// A message stamped `sensor_ns` by the sensor whose latency-corrected
    /// receive time is `reference_ns`. Returns the fit's verdict on a bin
    /// when this pair closes one.
    pub fn observe(&mut self, sensor_ns: i64, reference_ns: i64) -> Option<PpsOutcome> {
        let offset = reference_ns.checked_sub(sensor_ns)?;
        if self.recent.len() >= RECENT_PAIRS {
            self.recent.pop_front();
        }
        self.recent.push_back((sensor_ns, reference_ns));
        let index = sensor_ns.div_euclid(self.bin_ns);
        let mut outcome = None;
        if self.bin_index != Some(index) {
            outcome = self.close_bin();
            self.bin_index = Some(index);
        }
        if self.bin.len() < MAX_BIN_PAIRS {
            self.bin.push((sensor_ns, offset));
        }
        outcome
    }

    fn close_bin(&mut self) -> Option<PpsOutcome> {
        if self.bin.is_empty() {
            return None;
        }
        let mut sensor: Vec<i64> = self.bin.iter().map(|p| p.0).collect();
        let mut offset: Vec<i64> = self.bin.iter().map(|p| p.1).collect();
        self.bin.clear();
        sensor.sort_unstable();
        offset.sort_unstable();
        let mid = |v: &[i64]| v.get(v.len() / 2).copied();
        let (s, o) = (mid(&sensor)?, mid(&offset)?);
        let outcome = self.clock.add_pair(s, s.checked_add(o)?).ok();
        self.last_outcome = outcome;
        outcome
    }

    /// The host reference time of sensor time `sensor_ns`: from the fit,
    /// unless this very sample's receive time (when it was observed)
    /// disagrees with the fit by more than `time.receive_outlier_s` (a
    /// clock step not yet confirmed), or there is no usable fit; then
    /// from its receive time at [`TimeQuality::HostLatency`] with
    /// `host_sigma_s`. `None` when neither is known.
    pub fn to_reference(&self, sensor_ns: i64, host_sigma_s: f64) -> Option<UtcTime> {
        let own = self.recent.iter().rev().find(|p| p.0 == sensor_ns).map(|p| p.1);
        let fitted = self.clock.to_utc(sensor_ns).ok();
        let per_sample = own.map(|r| UtcTime {
            utc_ns: r,
            sigma_s: host_sigma_s,
            quality: TimeQuality::HostLatency,
        });
        match (fitted, own) {
            (Some(f), Some(r)) if r.saturating_sub(f.utc_ns).abs() > self.outlier_ns => per_sample,
            (Some(f), _) => Some(f),
            (None, _) => per_sample,
        }
    }
}
