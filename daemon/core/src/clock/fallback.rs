//! [`Clock`]: the PPS fit when it can map a sensor time, the host receive
//! time otherwise.

use super::host::HostLatency;
use super::sensor::SensorClock;
use super::state::{ClockError, ClockState, PpsOutcome, UtcTime};
use seafuse_config::TimeConfig;

/// A sensor's clock as the pipeline uses it: the PPS fit when it can map
/// the time, otherwise the host receive time.
#[derive(Debug, Clone)]
pub struct Clock {
    pps: Option<SensorClock>,
    host: HostLatency,
}

impl Clock {
    /// With `cfg.use_pps` false the PPS fit is never used.
    pub fn new(cfg: &TimeConfig) -> Self {
        Self { pps: cfg.use_pps.then(|| SensorClock::new(cfg)), host: HostLatency::new(cfg) }
    }

    /// Feeds a PPS pair; `None` when PPS is disabled.
    pub fn add_pps(
        &mut self,
        edge_sensor_ns: i64,
        utc_second: i64,
    ) -> Option<Result<PpsOutcome, ClockError>> {
        self.pps.as_mut().map(|c| c.add_pps(edge_sensor_ns, utc_second))
    }

    pub fn sensor_clock(&self) -> Option<&SensorClock> {
        self.pps.as_ref()
    }

    /// State of the PPS fit at sensor time `sensor_ns` (`Unlocked` when PPS
    /// is disabled), for health reporting.
    pub fn state(&self, sensor_ns: i64) -> ClockState {
        self.pps.as_ref().map_or(ClockState::Unlocked, |c| c.state(sensor_ns))
    }

    /// UTC of a sample stamped `sensor_ns` by the sensor and received by
    /// the host at `host_receive_utc_ns`.
    pub fn to_utc(&self, sensor_ns: i64, host_receive_utc_ns: i64) -> UtcTime {
        self.pps
            .as_ref()
            .and_then(|c| c.to_utc(sensor_ns).ok())
            .unwrap_or_else(|| self.host.to_utc(host_receive_utc_ns))
    }
}
