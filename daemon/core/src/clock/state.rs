//! What a clock reports: its state, a time mapped onto UTC and how it was
//! obtained, what became of a pair, and its errors and counters.

pub(super) const NS_PER_S: f64 = 1e9;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ClockState {
    Unlocked,
    Locking,
    Locked,
    Holdover,
}

/// How a UTC time was obtained, best first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum TimeQuality {
    /// PPS-disciplined, locked.
    Pps,
    /// PPS fit still locking (few pairs or noisy).
    PpsLocking,
    /// PPS lost; last fit carried on.
    PpsHoldover,
    /// Host receive time minus a configured latency: no PPS, or a sample
    /// whose sensor clock has no fit yet (or disagrees with it).
    HostLatency,
    /// The sensor's own time stamp taken as UTC unchanged
    /// (`time.trust_sensor_clocks`, or a recorded file without receive times).
    SensorTime,
}

impl TimeQuality {
    pub fn name(self) -> &'static str {
        match self {
            TimeQuality::Pps => "pps",
            TimeQuality::PpsLocking => "pps_locking",
            TimeQuality::PpsHoldover => "pps_holdover",
            TimeQuality::HostLatency => "host_latency",
            TimeQuality::SensorTime => "sensor_time",
        }
    }
}

impl ClockState {
    pub fn name(self) -> &'static str {
        match self {
            ClockState::Unlocked => "unlocked",
            ClockState::Locking => "locking",
            ClockState::Locked => "locked",
            ClockState::Holdover => "holdover",
        }
    }
}

/// A sensor time mapped onto UTC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UtcTime {
    /// Nanoseconds since the Unix epoch.
    pub utc_ns: i64,
    /// 1-sigma uncertainty, seconds.
    pub sigma_s: f64,
    pub quality: TimeQuality,
}

/// What became of one PPS pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PpsOutcome {
    /// Used in the fit.
    Accepted,
    /// Kept out of the fit: its residual against the model, seconds.
    Outlier { residual_s: f64 },
    /// Kept out of the fit: the label looks off by this many whole seconds.
    WrongLabel { seconds: i64 },
    /// Confirmed clock step: the fit restarted; the offset changed by this
    /// much, seconds.
    Step { offset_change_s: f64 },
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClockError {
    #[error("clock is unlocked: no PPS fit to map sensor time onto UTC")]
    Unlocked,
    #[error("UTC label {0} s is out of range")]
    Label(i64),
    #[error("sensor time {0} ns cannot be mapped without overflow")]
    Overflow(i64),
}

/// Counters for health reporting.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ClockCounters {
    pub accepted: u64,
    pub outliers: u64,
    pub wrong_labels: u64,
    pub steps: u64,
}
