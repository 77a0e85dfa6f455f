//! [`SensorClock`]: one sensor's time base fitted to UTC from PPS pairs,
//! with its states, outlier, wrong-label and step rules.

use super::fit::{Fit, MAX_DRIFT, Pair, fit};
use super::state::{
    ClockCounters, ClockError, ClockState, NS_PER_S, PpsOutcome, TimeQuality, UtcTime,
};
use seafuse_config::TimeConfig;
use std::collections::VecDeque;

/// The most pairs kept in a window, whatever the PPS rate: bounds the cost
/// of the O(n²) Theil-Sen fit.
const MAX_PAIRS: usize = 128;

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
