//! Every sample onto UTC: the clock model as the pipeline drives it.
//!
//! Two stages, each a [`crate::clock`] fit:
//! * **host → UTC**: PPS edges, kernel-stamped on the host and carried to
//!   host monotonic time, paired with the UTC second the next ZDA/RMC/GGA
//!   names ([`PpsPairer`]), fit the host's monotonic clock to UTC
//!   ([`SensorClock`]). Monotonic, because the realtime clock may be stepped
//!   under us by NTP; the edge's realtime stamp is moved onto it with the
//!   fetch's own (realtime, monotonic) pair, microseconds apart.
//! * **sensor → host**: each sensor's time stamps (7k record time, NMEA
//!   time, PD0/PD6 time) against the host's receive times minus the
//!   sensor's configured latency ([`ReceiveClock`]).
//!
//! A sample's UTC is `host_to_utc(sensor_to_host(stamp))`. Without a PPS
//! fit the host's realtime clock stands in for UTC, at
//! [`TimeQuality::HostLatency`]; a sample whose sensor clock has no fit yet
//! (or one that a clock step has just invalidated) takes its own receive
//! time minus the latency, at the same lower quality. With
//! `time.trust_sensor_clocks`, or for bytes without receive times (a
//! recorded file), the sensor's stamp is UTC as it stands
//! ([`TimeQuality::SensorTime`]).
//!
//! Everything is driven by the receive times the log keeps, so a replay
//! maps every sample exactly as the live run did.

use crate::clock::{
    ClockCounters, ClockState, LabelOrder, PpsOutcome, PpsPairer, ReceiveClock, SensorClock,
    TimeQuality, UtcTime,
};
use seafuse_config::TimeConfig;
use seafuse_drivers::RxTime;
use seafuse_drivers::pps::PpsEdge;
use serde::Serialize;

/// gpsd's pairing window: the label follows its edge within 0.95 s.
const LABEL_MAX_SEPARATION_S: f64 = 0.95;

/// Per-sensor tallies of how its samples were put on UTC.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct QualityCounts {
    pub pps: u64,
    pub pps_locking: u64,
    pub pps_holdover: u64,
    pub host_latency: u64,
    pub sensor_time: u64,
}

impl QualityCounts {
    pub(crate) fn add(&mut self, q: TimeQuality) {
        match q {
            TimeQuality::Pps => self.pps += 1,
            TimeQuality::PpsLocking => self.pps_locking += 1,
            TimeQuality::PpsHoldover => self.pps_holdover += 1,
            TimeQuality::HostLatency => self.host_latency += 1,
            TimeQuality::SensorTime => self.sensor_time += 1,
        }
    }
}

/// One sensor's clock as health reports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensorClockSnapshot {
    pub sensor: String,
    /// State of the sensor → host fit at its latest sample.
    pub state: &'static str,
    /// Quality of its latest sample's UTC.
    pub quality: &'static str,
    /// UTC minus the sensor's time stamp at its latest sample, seconds.
    pub offset_s: Option<f64>,
    /// Rate error of the sensor clock, ppm (positive: runs fast), against the host.
    pub drift_ppm: Option<f64>,
    /// 1-sigma uncertainty of its latest sample's UTC, seconds.
    pub uncertainty_s: Option<f64>,
    pub latency_s: f64,
    pub fit_points: usize,
    pub counters: ClockCountersView,
    pub samples: QualityCounts,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct ClockCountersView {
    pub accepted: u64,
    pub outliers: u64,
    pub wrong_labels: u64,
    pub steps: u64,
}

impl From<ClockCounters> for ClockCountersView {
    fn from(c: ClockCounters) -> Self {
        Self {
            accepted: c.accepted,
            outliers: c.outliers,
            wrong_labels: c.wrong_labels,
            steps: c.steps,
        }
    }
}

/// The host clock against PPS, as health reports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PpsSnapshot {
    /// `no_pps` when PPS is disabled or no edge ever arrived, else the
    /// host fit's state now.
    pub state: &'static str,
    pub edges: u64,
    /// Edges paired with a UTC label.
    pub pairs: u64,
    /// UTC minus host realtime now, seconds (how far the host clock is off).
    pub host_offset_s: Option<f64>,
    /// Host monotonic clock rate error against UTC, ppm.
    pub drift_ppm: Option<f64>,
    /// 1-sigma uncertainty of the host → UTC mapping now, seconds.
    pub uncertainty_s: Option<f64>,
    pub counters: ClockCountersView,
}

/// The whole clock model as health reports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimeSnapshot {
    pub pps: PpsSnapshot,
    pub sensors: Vec<SensorClockSnapshot>,
}

#[derive(Debug, Clone)]
struct SensorTime {
    name: String,
    latency_ns: i64,
    /// `time.offset_s` of this sensor, for stamps taken as UTC.
    trusted_offset_ns: i64,
    clock: ReceiveClock,
    last: Option<(i64, UtcTime)>,
    samples: QualityCounts,
}

/// The clock model for all inputs of one processor.
#[derive(Debug, Clone)]
pub struct TimeModel {
    cfg: TimeConfig,
    host: Option<SensorClock>,
    pairer: PpsPairer,
    /// Host realtime minus monotonic at the latest chunk with both.
    realtime_minus_mono_ns: Option<i64>,
    now_mono_ns: i64,
    edges: u64,
    pairs: u64,
    sensors: Vec<SensorTime>,
}

impl TimeModel {
    pub fn new(cfg: &TimeConfig) -> Self {
        Self {
            cfg: cfg.clone(),
            host: cfg.use_pps.then(|| SensorClock::new(cfg)),
            pairer: PpsPairer::new(LabelOrder::MessageFollowsEdge, LABEL_MAX_SEPARATION_S),
            realtime_minus_mono_ns: None,
            now_mono_ns: 0,
            edges: 0,
            pairs: 0,
            sensors: Vec::new(),
        }
    }

    /// Registers input `index` named `name` (indices as the processor's).
    pub fn add_sensor(&mut self, index: usize, name: &str) {
        while self.sensors.len() <= index {
            self.sensors.push(SensorTime {
                name: String::new(),
                latency_ns: 0,
                trusted_offset_ns: 0,
                clock: ReceiveClock::new(&self.cfg),
                last: None,
                samples: QualityCounts::default(),
            });
        }
        if let Some(s) = self.sensors.get_mut(index) {
            s.name = name.to_string();
            s.latency_ns = (self.cfg.latency_of(name) * 1e9).round() as i64;
            let offset = self.cfg.offset_s.get(name).copied().unwrap_or(0.0);
            s.trusted_offset_ns = (offset * 1e9).round() as i64;
        }
    }

    /// Every chunk's receive time, before its bytes are decoded.
    pub fn on_receive(&mut self, rx: RxTime) {
        if let Ok(mono) = i64::try_from(rx.mono_ns)
            && mono > 0
        {
            self.now_mono_ns = self.now_mono_ns.max(mono);
            self.realtime_minus_mono_ns = rx.utc_ns.checked_sub(mono);
        }
    }

    /// A PPS edge from the PPS input; it is paired (and fitted) when the
    /// label naming its second arrives ([`Self::label`]).
    pub fn pps_edge(&mut self, edge: &PpsEdge) {
        self.edges += 1;
        let Ok(mono) = i64::try_from(edge.received.mono_ns) else { return };
        if mono == 0 {
            return;
        }
        // The fetch returned microseconds after the assert; its realtime
        // and monotonic stamps were taken together.
        let Some(edge_mono) = edge
            .received
            .utc_ns
            .checked_sub(edge.host_utc_ns)
            .and_then(|latency| mono.checked_sub(latency))
        else {
            return;
        };
        self.pairer.push_edge(edge_mono);
    }

    /// A time message (ZDA/RMC/GGA) naming UTC `message_utc_ns`, received at
    /// `rx`: pairs it with the PPS edge before it, if any.
    pub fn label(&mut self, message_utc_ns: i64, rx: RxTime) -> Option<PpsOutcome> {
        let mono = i64::try_from(rx.mono_ns).ok().filter(|&m| m > 0)?;
        let (edge, second) = self.pairer.push_label(message_utc_ns, mono)?;
        let host = self.host.as_mut()?;
        self.pairs += 1;
        host.add_pps(edge, second).ok()
    }

    fn trusted(&self, rx: RxTime) -> bool {
        self.cfg.trust_sensor_clocks || rx.mono_ns == 0
    }

    /// A message of input `sensor` stamped `sensor_ns` by the sensor and
    /// received at `rx`: one pair for that sensor's clock fit.
    pub fn observe(&mut self, sensor: usize, sensor_ns: i64, rx: RxTime) {
        if self.trusted(rx) {
            return;
        }
        let Ok(mono) = i64::try_from(rx.mono_ns) else { return };
        let Some(s) = self.sensors.get_mut(sensor) else { return };
        let reference = mono.saturating_sub(s.latency_ns);
        s.clock.observe(sensor_ns, reference);
    }

    /// UTC of host monotonic time `mono_ns`.
    fn host_to_utc(&self, mono_ns: i64) -> UtcTime {
        if let Some(t) = self.host.as_ref().and_then(|h| h.to_utc(mono_ns).ok()) {
            return t;
        }
        UtcTime {
            utc_ns: mono_ns.saturating_add(self.realtime_minus_mono_ns.unwrap_or(0)),
            sigma_s: self.cfg.host_latency_sigma_s,
            quality: TimeQuality::HostLatency,
        }
    }

    fn record(&mut self, sensor: usize, sensor_ns: i64, t: UtcTime) -> UtcTime {
        if let Some(s) = self.sensors.get_mut(sensor) {
            s.samples.add(t.quality);
            if s.last.is_none_or(|(l, _)| sensor_ns >= l) {
                s.last = Some((sensor_ns, t));
            }
        }
        t
    }

    /// UTC of a sample of input `sensor` stamped `sensor_ns` by the sensor;
    /// `rx` is the receive time of the bytes it came in.
    pub fn sensor_to_utc(&mut self, sensor: usize, sensor_ns: i64, rx: RxTime) -> UtcTime {
        if self.trusted(rx) {
            let offset = self.sensors.get(sensor).map_or(0, |s| s.trusted_offset_ns);
            let utc_ns = sensor_ns.saturating_add(offset);
            let t = UtcTime { utc_ns, sigma_s: 0.0, quality: TimeQuality::SensorTime };
            return self.record(sensor, sensor_ns, t);
        }
        let sigma = self.cfg.host_latency_sigma_s;
        let on_host = self
            .sensors
            .get(sensor)
            .and_then(|s| s.clock.to_reference(sensor_ns, sigma))
            .unwrap_or_else(|| {
                let latency = self.sensors.get(sensor).map_or(0, |s| s.latency_ns);
                let mono = i64::try_from(rx.mono_ns).unwrap_or(0).saturating_sub(latency);
                UtcTime { utc_ns: mono, sigma_s: sigma, quality: TimeQuality::HostLatency }
            });
        let utc = self.host_to_utc(on_host.utc_ns);
        let t = UtcTime {
            utc_ns: utc.utc_ns,
            sigma_s: on_host.sigma_s.hypot(utc.sigma_s),
            quality: on_host.quality.max(utc.quality),
        };
        self.record(sensor, sensor_ns, t)
    }

    /// UTC of a sample of input `sensor` that carries no time of its own:
    /// its receive time minus the sensor's latency.
    pub fn receive_to_utc(&mut self, sensor: usize, rx: RxTime) -> UtcTime {
        let latency = self.sensors.get(sensor).map_or(0, |s| s.latency_ns);
        if rx.mono_ns == 0 {
            let t = UtcTime {
                utc_ns: rx.utc_ns.saturating_sub(latency),
                sigma_s: self.cfg.host_latency_sigma_s,
                quality: TimeQuality::HostLatency,
            };
            return self.record_receive(sensor, t);
        }
        let mono = i64::try_from(rx.mono_ns).unwrap_or(0).saturating_sub(latency);
        let utc = self.host_to_utc(mono);
        let t = UtcTime {
            utc_ns: utc.utc_ns,
            sigma_s: utc.sigma_s.hypot(self.cfg.host_latency_sigma_s),
            quality: TimeQuality::HostLatency,
        };
        self.record_receive(sensor, t)
    }

    fn record_receive(&mut self, sensor: usize, t: UtcTime) -> UtcTime {
        if let Some(s) = self.sensors.get_mut(sensor) {
            s.samples.add(t.quality);
        }
        t
    }

    /// The host → UTC fit (None when PPS is disabled).
    pub fn host_clock(&self) -> Option<&SensorClock> {
        self.host.as_ref()
    }

    /// Input `sensor`'s sensor → host fit.
    pub fn sensor_clock(&self, sensor: usize) -> Option<&ReceiveClock> {
        self.sensors.get(sensor).map(|s| &s.clock)
    }

    /// UTC minus the sensor's own stamp for input `sensor`, as the model
    /// maps it now at sensor time `sensor_ns` (seconds), without counting
    /// a sample.
    pub fn offset_s(&self, sensor: usize, sensor_ns: i64) -> Option<f64> {
        let s = self.sensors.get(sensor)?;
        let on_host = s.clock.clock().to_utc(sensor_ns).ok()?;
        let utc = self.host_to_utc(on_host.utc_ns);
        Some(utc.utc_ns.saturating_sub(sensor_ns) as f64 / 1e9)
    }

    /// Health view at the latest receive time.
    pub fn snapshot(&self) -> TimeSnapshot {
        let now = self.now_mono_ns;
        let host = self.host.as_ref();
        let host_state = match host {
            Some(h) if self.edges > 0 => h.state(now).name(),
            _ => "no_pps",
        };
        let host_now = host.and_then(|h| h.to_utc(now).ok());
        let pps = PpsSnapshot {
            state: host_state,
            edges: self.edges,
            pairs: self.pairs,
            host_offset_s: host_now
                .zip(self.realtime_minus_mono_ns)
                .map(|(u, d)| u.utc_ns.saturating_sub(now.saturating_add(d)) as f64 / 1e9),
            drift_ppm: host.and_then(SensorClock::drift).map(|d| d * 1e6),
            uncertainty_s: host_now.map(|u| u.sigma_s),
            counters: host.map(|h| h.counters().into()).unwrap_or_default(),
        };
        let sensors = self
            .sensors
            .iter()
            .filter(|s| !s.name.is_empty())
            .map(|s| {
                let clock = s.clock.clock();
                let state = match s.last {
                    Some((t, _)) => clock.state(t),
                    None => ClockState::Unlocked,
                };
                SensorClockSnapshot {
                    sensor: s.name.clone(),
                    state: if self.cfg.trust_sensor_clocks { "trusted" } else { state.name() },
                    quality: s.last.map_or("none", |(_, u)| u.quality.name()),
                    offset_s: s.last.map(|(t, u)| u.utc_ns.saturating_sub(t) as f64 / 1e9),
                    // Against the host, plus the host against UTC.
                    drift_ppm: clock
                        .drift()
                        .map(|d| (d + host.and_then(SensorClock::drift).unwrap_or(0.0)) * 1e6),
                    uncertainty_s: s.last.map(|(_, u)| u.sigma_s),
                    latency_s: s.latency_ns as f64 / 1e9,
                    fit_points: clock.pairs(),
                    counters: clock.counters().into(),
                    samples: s.samples,
                }
            })
            .collect();
        TimeSnapshot { pps, sensors }
    }
}

impl TimeSnapshot {
    /// The health socket's `time` answer: PPS `absent` (none configured or
    /// none seen), `ok` (host fit locking or locked) or `lost` (holdover or
    /// unlocked after edges were seen); a `host` clock line for the host
    /// against PPS, then one per sensor clock.
    pub fn health(&self) -> crate::health::TimeHealth {
        use crate::health::{ClockHealth, TimeHealth};
        let pps_state = match self.pps.state {
            "no_pps" => "absent",
            "locked" | "locking" => "ok",
            _ => "lost",
        };
        let host = ClockHealth {
            sensor: "host".into(),
            state: self.pps.state.into(),
            offset_s: self.pps.host_offset_s.unwrap_or(0.0),
            drift_ppm: self.pps.drift_ppm.unwrap_or(0.0),
            uncertainty_s: self.pps.uncertainty_s.unwrap_or(0.0),
            quality: if self.pps.state == "no_pps" { "host_latency" } else { "pps" }.into(),
        };
        let sensors = self.sensors.iter().filter(|s| s.quality != "none").map(|s| ClockHealth {
            sensor: s.sensor.clone(),
            state: s.state.into(),
            offset_s: s.offset_s.unwrap_or(0.0),
            drift_ppm: s.drift_ppm.unwrap_or(0.0),
            uncertainty_s: s.uncertainty_s.unwrap_or(0.0),
            quality: s.quality.into(),
        });
        TimeHealth {
            pps_state: pps_state.into(),
            pps_edges: self.pps.edges,
            clocks: std::iter::once(host).chain(sensors).collect(),
        }
    }
}
