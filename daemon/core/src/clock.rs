//! One clock: every sensor time base mapped onto UTC with PPS.
//!
//! A [`SensorClock`] is fed *PPS pairs*: the time of a PPS edge in the
//! sensor's own time base, paired with the UTC second that edge marks (the
//! label comes from the ZDA/RMC/GGA sentence or CAN time tag that follows
//! the edge, as gpsd and chrony pair them: the edge carries the precision,
//! the message only names the second). From a sliding window of pairs it
//! fits `utc - sensor = offset + drift × (sensor - t_ref)` robustly
//! (Theil-Sen slope, median intercept, MAD sigma) and maps any sensor time
//! onto UTC with an uncertainty.
//!
//! Everything is driven by the timestamps passed in; nothing reads the
//! system clock, so a replay gives bit-identical results.
//!
//! # States and thresholds (all from [`TimeConfig`])
//! * [`ClockState::Unlocked`]: no usable fit (fewer than two pairs), or
//!   holdover lasted longer than `max_holdover_s`, or the fit never locked
//!   before PPS was lost. Conversions fail; callers fall back on the host
//!   receive time ([`HostLatency`]) at lower quality.
//! * [`ClockState::Locking`]: a fit exists but has fewer than
//!   `lock_min_pairs` pairs or a residual sigma above `lock_max_sigma_s`.
//! * [`ClockState::Locked`]: enough pairs, residual sigma within
//!   `lock_max_sigma_s`, last PPS no older than `pps_timeout_s`.
//! * [`ClockState::Holdover`]: was locked, last PPS older than
//!   `pps_timeout_s` but no older than `max_holdover_s`. The last fit is
//!   extrapolated; the uncertainty grows by `holdover_drift_ppm` × elapsed
//!   plus the fitted drift's own sigma × elapsed.
//!
//! # Pairs that disagree with the fit
//! A pair whose residual exceeds `outlier_threshold_s` (widened by the
//! holdover uncertainty after a PPS gap) is kept out of the fit. If its
//! residual is within that threshold of a whole non-zero number of seconds
//! it is reported as a wrong second label, otherwise as an outlier. Such
//! pairs are held as step candidates: `step_confirm_pairs` consecutive ones
//! that agree with each other mean the sensor clock really stepped (a
//! reboot, a re-set clock, a persistent label shift) and the fit restarts
//! from them, so no fit ever straddles a step.

use seafuse_config::TimeConfig;
use std::collections::VecDeque;

const NS_PER_S: f64 = 1e9;
/// The most pairs kept in a window, whatever the PPS rate: bounds the
/// O(n²) Theil-Sen fit to well under a millisecond.
const MAX_PAIRS: usize = 128;
/// Largest plausible oscillator drift when comparing pairs with no fit yet.
const MAX_DRIFT: f64 = 200e-6;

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

#[derive(Debug, Clone, Copy, PartialEq)]
struct Pair {
    sensor_ns: i64,
    /// `utc - sensor`, nanoseconds.
    offset_ns: i64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Fit {
    ref_sensor_ns: i64,
    ref_offset_ns: i64,
    /// Offset at the reference, seconds relative to `ref_offset_ns`.
    intercept_s: f64,
    /// d(offset)/d(sensor time), dimensionless (1e-6 = 1 ppm).
    drift: f64,
    /// Robust residual sigma, seconds.
    sigma_s: f64,
    /// Sigma of the fitted drift, dimensionless.
    drift_sigma: f64,
    /// Mean of the pairs' sensor times relative to the reference, seconds.
    x_mean_s: f64,
    n: usize,
}

impl Fit {
    fn offset_s_rel(&self, sensor_ns: i64) -> f64 {
        let x = (sensor_ns.saturating_sub(self.ref_sensor_ns)) as f64 / NS_PER_S;
        self.intercept_s + self.drift * x
    }

    /// Predicted `utc - sensor`, nanoseconds (as f64 relative to
    /// `ref_offset_ns` to keep precision).
    fn residual_s(&self, pair: &Pair) -> f64 {
        let rel = (pair.offset_ns.saturating_sub(self.ref_offset_ns)) as f64 / NS_PER_S;
        rel - self.offset_s_rel(pair.sensor_ns)
    }

    fn sigma_at(&self, sensor_ns: i64) -> f64 {
        let x = (sensor_ns.saturating_sub(self.ref_sensor_ns)) as f64 / NS_PER_S;
        let n = self.n.max(1) as f64;
        ((self.sigma_s * self.sigma_s / n) + (self.drift_sigma * (x - self.x_mean_s)).powi(2))
            .sqrt()
    }
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_unstable_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 { v[m] } else { 0.5 * (v[m - 1] + v[m]) }
}

fn fit(pairs: &VecDeque<Pair>) -> Option<Fit> {
    let first = pairs.front()?;
    if pairs.len() < 2 {
        return None;
    }
    let ref_sensor_ns = first.sensor_ns;
    let ref_offset_ns = first.offset_ns;
    let pts: Vec<(f64, f64)> = pairs
        .iter()
        .map(|p| {
            (
                p.sensor_ns.saturating_sub(ref_sensor_ns) as f64 / NS_PER_S,
                p.offset_ns.saturating_sub(ref_offset_ns) as f64 / NS_PER_S,
            )
        })
        .collect();
    let mut slopes = Vec::with_capacity(pts.len() * (pts.len() - 1) / 2);
    for (i, a) in pts.iter().enumerate() {
        for b in pts.iter().skip(i + 1) {
            let dx = b.0 - a.0;
            // Pairs closer than half a second say little about drift.
            if dx.abs() >= 0.5 {
                slopes.push((b.1 - a.1) / dx);
            }
        }
    }
    let drift = if slopes.is_empty() { 0.0 } else { median(&mut slopes) };
    let mut icpt: Vec<f64> = pts.iter().map(|(x, y)| y - drift * x).collect();
    let intercept_s = median(&mut icpt);
    let mut abs_res: Vec<f64> =
        pts.iter().map(|(x, y)| (y - intercept_s - drift * x).abs()).collect();
    // 1.4826 × MAD estimates sigma for Gaussian jitter; floored at 1 ns so
    // a perfect simulated clock still reports a finite uncertainty.
    let sigma_s = (1.4826 * median(&mut abs_res)).max(1e-9);
    let n = pts.len();
    let x_mean_s = pts.iter().map(|p| p.0).sum::<f64>() / n as f64;
    let sxx: f64 = pts.iter().map(|p| (p.0 - x_mean_s).powi(2)).sum();
    let drift_sigma = if sxx > 0.0 { sigma_s / sxx.sqrt() } else { MAX_DRIFT };
    Some(Fit {
        ref_sensor_ns,
        ref_offset_ns,
        intercept_s,
        drift,
        sigma_s,
        drift_sigma,
        x_mean_s,
        n,
    })
}

/// One sensor's time base fitted to UTC from PPS pairs.
#[derive(Debug, Clone)]
pub struct SensorClock {
    cfg: TimeConfig,
    window: VecDeque<Pair>,
    pending: Vec<Pair>,
    fit: Option<Fit>,
    last_pps_sensor_ns: Option<i64>,
    /// The current fit has been locked at least once (holdover needs it).
    was_locked: bool,
    counters: ClockCounters,
    /// Pairs name whole UTC seconds (PPS), so a residual near a whole
    /// second is a wrong label; off for receive-time fits.
    whole_second_labels: bool,
}

impl SensorClock {
    pub fn new(cfg: &TimeConfig) -> Self {
        Self {
            cfg: cfg.clone(),
            window: VecDeque::new(),
            pending: Vec::new(),
            fit: None,
            last_pps_sensor_ns: None,
            was_locked: false,
            counters: ClockCounters::default(),
            whole_second_labels: true,
        }
    }

    /// A clock fitted to arbitrary reference times (a sensor's time stamps
    /// against the host's receive times) instead of PPS seconds, with the
    /// `time.receive_*` thresholds: each pair carries transport jitter of
    /// milliseconds, not the microseconds of a PPS edge.
    pub fn for_receive_times(cfg: &TimeConfig) -> Self {
        let derived = TimeConfig {
            outlier_threshold_s: cfg.receive_outlier_s,
            lock_max_sigma_s: cfg.receive_lock_sigma_s,
            window_s: cfg.receive_window_s,
            // A point per bin: a timeout of a few bins, not of PPS seconds.
            pps_timeout_s: cfg.pps_timeout_s.max(2.5 * cfg.receive_bin_s),
            ..cfg.clone()
        };
        Self { whole_second_labels: false, ..Self::new(&derived) }
    }

    /// The fitted `reference - sensor` at sensor time `sensor_ns`, seconds
    /// (for reporting; conversions keep full integer precision).
    pub fn offset_s(&self, sensor_ns: i64) -> Option<f64> {
        self.fit.map(|f| f.ref_offset_ns as f64 / NS_PER_S + f.offset_s_rel(sensor_ns))
    }

    /// Pairs in the current fit.
    pub fn pairs(&self) -> usize {
        self.window.len()
    }

    pub fn counters(&self) -> ClockCounters {
        self.counters
    }

    /// Fitted rate error of the sensor clock, if there is a fit: positive
    /// when it runs fast (1e-6: gains 1 µs per second of UTC).
    pub fn drift(&self) -> Option<f64> {
        self.fit.map(|f| -f.drift / (1.0 + f.drift))
    }

    /// Robust residual sigma of the current fit, seconds.
    pub fn fit_sigma_s(&self) -> Option<f64> {
        self.fit.map(|f| f.sigma_s)
    }

    fn locked_fit(&self) -> bool {
        match self.fit {
            Some(f) => {
                f.n >= self.cfg.lock_min_pairs as usize && f.sigma_s <= self.cfg.lock_max_sigma_s
            }
            None => false,
        }
    }

    /// How far `sensor_ns` lies outside the span of PPS pairs behind the
    /// fit (first pair .. last PPS), seconds; 0 inside it. After a sensor
    /// reboot new times lie far before the old span, which makes them
    /// unlocked rather than mapped with the old fit.
    fn age_s(&self, sensor_ns: i64) -> f64 {
        let (Some(first), Some(last)) = (self.window.front(), self.last_pps_sensor_ns) else {
            return f64::INFINITY;
        };
        if sensor_ns > last {
            sensor_ns.saturating_sub(last) as f64 / NS_PER_S
        } else if sensor_ns < first.sensor_ns {
            first.sensor_ns.saturating_sub(sensor_ns) as f64 / NS_PER_S
        } else {
            0.0
        }
    }

    /// Out-of-model PPS pairs are waiting to confirm or refute a clock
    /// step; conversions until then use the old fit.
    pub fn step_suspected(&self) -> bool {
        !self.pending.is_empty()
    }

    /// The state at sensor time `now_sensor_ns`.
    pub fn state(&self, now_sensor_ns: i64) -> ClockState {
        if self.fit.is_none() {
            return ClockState::Unlocked;
        }
        let age = self.age_s(now_sensor_ns);
        if age <= self.cfg.pps_timeout_s {
            if self.locked_fit() { ClockState::Locked } else { ClockState::Locking }
        } else if self.was_locked && age <= self.cfg.max_holdover_s {
            ClockState::Holdover
        } else {
            ClockState::Unlocked
        }
    }

    /// Uncertainty added by running without PPS for `age_s`.
    fn holdover_sigma(&self, fit: &Fit, age_s: f64) -> f64 {
        let age = age_s.max(0.0);
        (self.cfg.holdover_drift_ppm * 1e-6 + fit.drift_sigma) * age
    }

    /// Adds a PPS edge stamped `edge_sensor_ns` in the sensor time base,
    /// labelled as the start of UTC second `utc_second`.
    pub fn add_pps(
        &mut self,
        edge_sensor_ns: i64,
        utc_second: i64,
    ) -> Result<PpsOutcome, ClockError> {
        let utc_ns = utc_second.checked_mul(1_000_000_000).ok_or(ClockError::Label(utc_second))?;
        self.add_pair(edge_sensor_ns, utc_ns)
    }

    /// Adds a pair: the sensor time `edge_sensor_ns` corresponds to the
    /// reference time `reference_ns` (UTC for PPS, host time for receive fits).
    pub fn add_pair(
        &mut self,
        edge_sensor_ns: i64,
        reference_ns: i64,
    ) -> Result<PpsOutcome, ClockError> {
        let offset_ns =
            reference_ns.checked_sub(edge_sensor_ns).ok_or(ClockError::Overflow(edge_sensor_ns))?;
        let pair = Pair { sensor_ns: edge_sensor_ns, offset_ns };
        let thr = self.cfg.outlier_threshold_s;

        let residual = match (&self.fit, self.window.back()) {
            (Some(fit), _) => {
                let age = self
                    .last_pps_sensor_ns
                    .map_or(0.0, |l| edge_sensor_ns.saturating_sub(l) as f64 / NS_PER_S);
                let r = fit.residual_s(&pair);
                let allowed = thr + 5.0 * self.holdover_sigma(fit, age - self.cfg.pps_timeout_s);
                Some((r, allowed))
            }
            (None, Some(last)) => {
                let dt = (edge_sensor_ns.saturating_sub(last.sensor_ns) as f64 / NS_PER_S).abs();
                let r = offset_ns.saturating_sub(last.offset_ns) as f64 / NS_PER_S;
                Some((r, thr + MAX_DRIFT * dt))
            }
            (None, None) => None,
        };

        let outcome = match residual {
            None => {
                self.accept(pair);
                PpsOutcome::Accepted
            }
            Some((r, allowed)) if r.abs() <= allowed && self.in_order(&pair) => {
                self.accept(pair);
                PpsOutcome::Accepted
            }
            Some((r, allowed)) => self.reject(pair, r, allowed),
        };
        self.last_pps_sensor_ns = Some(match self.last_pps_sensor_ns {
            Some(l)
                if matches!(
                    outcome,
                    PpsOutcome::Outlier { .. } | PpsOutcome::WrongLabel { .. }
                ) =>
            {
                l
            }
            _ => edge_sensor_ns,
        });
        Ok(outcome)
    }

    fn in_order(&self, pair: &Pair) -> bool {
        self.window.back().is_none_or(|b| pair.sensor_ns > b.sensor_ns)
    }

    fn accept(&mut self, pair: Pair) {
        self.pending.clear();
        self.window.push_back(pair);
        let horizon = (self.cfg.window_s * NS_PER_S) as i64;
        while let Some(front) = self.window.front() {
            let too_old = pair.sensor_ns.saturating_sub(front.sensor_ns) > horizon;
            if too_old || self.window.len() > MAX_PAIRS {
                self.window.pop_front();
            } else {
                break;
            }
        }
        self.fit = fit(&self.window);
        if self.locked_fit() {
            self.was_locked = true;
        }
        self.counters.accepted += 1;
    }

    fn reject(&mut self, pair: Pair, residual_s: f64, allowed_s: f64) -> PpsOutcome {
        let whole = residual_s.round();
        let outcome = if self.whole_second_labels
            && whole != 0.0
            && (residual_s - whole).abs() <= allowed_s
        {
            self.counters.wrong_labels += 1;
            PpsOutcome::WrongLabel { seconds: whole as i64 }
        } else {
            self.counters.outliers += 1;
            PpsOutcome::Outlier { residual_s }
        };
        let agrees = self.pending.last().is_some_and(|last| {
            let dt = (pair.sensor_ns.saturating_sub(last.sensor_ns) as f64 / NS_PER_S).abs();
            let d = pair.offset_ns.saturating_sub(last.offset_ns) as f64 / NS_PER_S;
            pair.sensor_ns > last.sensor_ns
                && d.abs() <= self.cfg.outlier_threshold_s + MAX_DRIFT * dt
        });
        if !agrees {
            self.pending.clear();
        }
        self.pending.push(pair);
        if self.pending.len() >= self.cfg.step_confirm_pairs as usize {
            let old = self.fit.map(|f| {
                let first = self.pending[0];
                f.ref_offset_ns as f64 / NS_PER_S + f.offset_s_rel(first.sensor_ns)
            });
            let new_offset = self.pending[0].offset_ns as f64 / NS_PER_S;
            self.window = self.pending.drain(..).collect();
            self.fit = fit(&self.window);
            self.was_locked = self.locked_fit();
            self.counters.steps += 1;
            // The confirming pairs are in the fit now.
            self.counters.accepted += self.window.len() as u64;
            return PpsOutcome::Step { offset_change_s: old.map_or(0.0, |o| new_offset - o) };
        }
        outcome
    }

    /// Maps a sensor time onto UTC. Fails when unlocked (see module docs).
    pub fn to_utc(&self, sensor_ns: i64) -> Result<UtcTime, ClockError> {
        let state = self.state(sensor_ns);
        let fit = match (state, self.fit) {
            (ClockState::Unlocked, _) | (_, None) => return Err(ClockError::Unlocked),
            (_, Some(f)) => f,
        };
        let rel_ns = (fit.offset_s_rel(sensor_ns) * NS_PER_S).round();
        if !rel_ns.is_finite() || rel_ns.abs() > 9.0e18 {
            return Err(ClockError::Overflow(sensor_ns));
        }
        let utc_ns = sensor_ns
            .checked_add(fit.ref_offset_ns)
            .and_then(|t| t.checked_add(rel_ns as i64))
            .ok_or(ClockError::Overflow(sensor_ns))?;
        let sigma_s = fit.sigma_at(sensor_ns) + self.holdover_sigma(&fit, self.age_s(sensor_ns));
        let quality = match state {
            ClockState::Locked => TimeQuality::Pps,
            ClockState::Holdover => TimeQuality::PpsHoldover,
            _ => TimeQuality::PpsLocking,
        };
        Ok(UtcTime { utc_ns, sigma_s, quality })
    }
}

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

/// Whether a receiver's time message comes after the PPS edge it labels
/// (NMEA ZDA/RMC/GGA from most receivers: the edge starts the second the
/// message then names) or before it (messages announcing the next pulse;
/// 7k record 7400 `pulse_flag` 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LabelOrder {
    MessageFollowsEdge,
    MessagePrecedesEdge,
}

/// Pairs PPS edges with the UTC second they mark, the way gpsd does: an
/// edge and a time message received within `max_separation_ns` of each
/// other, in the configured order, with the message naming a whole second.
/// Edges and receive times must be on the same (host) clock. Each edge is
/// paired at most once; a message that names a fraction of a second (a
/// 10 Hz fix at .1, .2, ...) labels nothing.
#[derive(Debug, Clone)]
pub struct PpsPairer {
    order: LabelOrder,
    max_separation_ns: i64,
    /// Most recent unpaired edge.
    edge_ns: Option<i64>,
    /// Most recent unused label: `(utc_second, receive_ns)`.
    label: Option<(i64, i64)>,
}

/// A message time further than this from a whole second labels no edge.
const LABEL_FRACTION_NS: i64 = 20_000_000;

impl PpsPairer {
    /// `max_separation_s`: receivers send the message 50-900 ms after the
    /// edge; 0.95 s pairs those without ever reaching the next edge.
    pub fn new(order: LabelOrder, max_separation_s: f64) -> Self {
        Self {
            order,
            max_separation_ns: (max_separation_s * NS_PER_S) as i64,
            edge_ns: None,
            label: None,
        }
    }

    /// A PPS edge at `edge_ns` (host clock). Returns a pair when a
    /// preceding message labels it.
    pub fn push_edge(&mut self, edge_ns: i64) -> Option<(i64, i64)> {
        match self.order {
            LabelOrder::MessageFollowsEdge => {
                self.edge_ns = Some(edge_ns);
                None
            }
            LabelOrder::MessagePrecedesEdge => {
                let (second, rx) = self.label.take()?;
                let gap = edge_ns.saturating_sub(rx);
                (0..=self.max_separation_ns).contains(&gap).then_some((edge_ns, second))
            }
        }
    }

    /// A time message naming UTC `message_utc_ns`, received at `receive_ns`
    /// (host clock). Returns `(edge_ns, utc_second)` when it labels an edge.
    pub fn push_label(&mut self, message_utc_ns: i64, receive_ns: i64) -> Option<(i64, i64)> {
        let second = message_utc_ns.div_euclid(1_000_000_000);
        let frac = message_utc_ns.rem_euclid(1_000_000_000);
        let whole = if frac <= LABEL_FRACTION_NS {
            second
        } else if 1_000_000_000 - frac <= LABEL_FRACTION_NS {
            second + 1
        } else {
            return None;
        };
        match self.order {
            LabelOrder::MessageFollowsEdge => {
                let edge = self.edge_ns?;
                let gap = receive_ns.saturating_sub(edge);
                if (0..=self.max_separation_ns).contains(&gap) {
                    self.edge_ns = None;
                    Some((edge, whole))
                } else {
                    None
                }
            }
            LabelOrder::MessagePrecedesEdge => {
                self.label = Some((whole, receive_ns));
                None
            }
        }
    }
}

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
