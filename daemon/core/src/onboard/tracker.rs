//! The drift tracker: swaths in, navigation corrections out.
//!
//! `searching` → (enough of the map over the model, cold registration
//! passes the gates) → `tracking` (warm-started refinement at `rate_hz` of
//! data time) → `lost` (no accepted update for `lost_after_s`, or
//! `lost_after_rejections` rejections in a row) → `tracking` again when a
//! refinement from the held correction, or failing that a cold
//! registration, passes the gates. A prediction whose uncertainty has
//! outgrown the refinement's reach (the navigation alone, or a correction
//! held through a long loss) is not trusted to say where the refinement
//! settles: the answer must then be the only one within the prediction's
//! 3σ, agree with a cold search made without it, or be found again by the
//! next attempt.
//!
//! A correction `C` maps raw georeferenced soundings (easting, northing,
//! z up) to corrected ones: `C = P · T`, with `T` the registration (raw →
//! model frame) and `P` the model's placement (model frame → UTM). Every
//! update is judged against the last accepted correction as a 6-vector
//! (translation of the model centre, then the rotation about it), so the
//! gates and the covariance are in metres and radians where the wreck is
//! (`gate.rs`). Every way an answer fails is one rejection, counted
//! and reported by one path ([`Tracker::rejected`]).
//!
//! The navigation drifts at a nearly constant rate, so each update fits the
//! translation and that rate together over the map (`drift.rs`, a
//! constant-velocity state with a random-walk prior on the rate), the map
//! is deskewed with the rate, and a sounding is corrected with the latest
//! accepted correction carried forward to its own ping time
//! ([`Tracker::correction_at`], [`carried_forward`]). How an attempt
//! registers (warm or cold, trusted or not) is in `tracker/attempt.rs`.

use super::drift::{self, clamp_rate, deskewed, seconds_between};
use super::gate::{
    Information, Pending, Rejection, constrain, flat36, information, kalman, process_noise,
    quality_problem,
};
use super::map::VoxelMap;
use super::score::thinned;
use super::timeline::{carried_forward, extrapolation_s};
use super::update::{AXES, TrackState, TrackerCounts, Update, UpdateKind};
use crate::cloud::PointCloud;
use crate::registration::{self, Params, PreparedModel};
use crate::sounding::Swath;
use crate::transform::{
    IDENTITY, Mat4, apply_matrix as apply, from_matrix, inverse_or_identity as inverse, to_matrix,
};
use nalgebra::{Matrix4, Matrix6, Vector3};
use seafuse_config::OnboardConfig;

mod attempt;

#[derive(Debug, Clone)]
struct Accepted {
    time_ns: i64,
    correction: Matrix4<f64>,
    covariance: Matrix6<f64>,
    /// Drift rate estimated with this update, m/s.
    rate: Vector3<f64>,
    /// Its variance per horizontal axis, (m/s)².
    rate_var: f64,
}

/// The pure tracker. Feed it every filtered swath in ping order.
pub struct Tracker {
    config: OnboardConfig,
    params: Params,
    model: PreparedModel,
    /// Model frame → UTM (`None` until the first acquisition anchors it).
    placement: Option<Matrix4<f64>>,
    /// The model's centre in UTM (known once placed).
    centre: Option<Vector3<f64>>,
    map: VoxelMap,
    state: TrackState,
    last: Option<Accepted>,
    /// Displacement of the model centre by each accepted correction, for the drift rate.
    history: Vec<(i64, Vector3<f64>)>,
    last_attempt_ns: Option<i64>,
    consecutive_rejections: usize,
    counts: TrackerCounts,
    last_update: Option<Update>,
    /// Data time of the first swath (the navigation prior's start).
    first_ns: Option<i64>,
    /// The placement came from the first acquisition (no prior to gate against).
    anchored: bool,
    /// The last unconfirmed acquisition's answer, awaiting the next attempt.
    pending: Option<Pending>,
    /// Data time of the attempt before the one running: a pending answer
    /// confirms only if it came from there.
    previous_attempt_ns: Option<i64>,
    /// The map deskewed for the update running (see [`Deskewed`]).
    deskewed: Deskewed,
}

/// The map's soundings deskewed once per update, in map order: both
/// selections over the model (under the prediction, then under each
/// candidate) deskew with the same rate to the same time, and walking the
/// map for each cost as much as the selection itself. Kept between updates
/// so its buffer is allocated once.
#[derive(Debug, Default)]
struct Deskewed {
    /// The update's time and drift rate the soundings were deskewed with
    /// (`None`: stale, the map has changed since).
    at: Option<(i64, Vector3<f64>)>,
    soundings: Vec<([f64; 3], f64)>,
}

/// What one update attempt registers: the soundings over the model (and
/// their ages), from the prediction, deskewed at `rate` to `now`.
struct Attempt<'a> {
    cloud: &'a PointCloud,
    ages: &'a [f64],
    predicted: Matrix4<f64>,
    rate: Vector3<f64>,
    now: i64,
    /// Enough soundings over the model for a search (a refinement from a
    /// trusted prediction may run on fewer: [`Tracker::min_overlap`]).
    searchable: bool,
}

/// An answer that passed the gates: what [`Tracker::accept`] applies.
struct Passed {
    applied: Matrix4<f64>,
    covariance: Matrix6<f64>,
    /// The candidate's fitted drift rate and its variance (`None`: from the history).
    rate: Option<(Vector3<f64>, f64)>,
    /// The model centre the answer was judged at.
    centre: Vector3<f64>,
}

/// A registration outcome before the gates.
struct Candidate {
    kind: UpdateKind,
    correction: Matrix4<f64>,
    metrics: registration::metrics::Metrics,
    /// Drift rate fitted with the correction (see `drift::refit`), m/s, and its variance.
    rate: Option<(Vector3<f64>, f64)>,
    /// The normal equations at the correction, when the drift fit needed them already.
    information: Option<Information>,
    /// An acquisition from an untrusted prediction that nothing in this
    /// attempt confirmed: applied only if the next attempt finds it again.
    unconfirmed: bool,
}

impl Tracker {
    /// The placement (model frame → UTM) is the inverse of `params.prior`
    /// (`registration.placement`); `None` anchors on the first acquisition. The model is prepared by the caller (once).
    /// The library's own acceptance (`params.min_fitness`) is lowered to
    /// the tracker's quality gate, which judges every answer itself.
    pub fn new(model: PreparedModel, params: Params, config: OnboardConfig) -> Self {
        let params = Params { min_fitness: params.min_fitness.min(config.min_fitness), ..params };
        let placement = params.prior.map(|m| inverse(&to_matrix(&m)));
        let centre = placement.map(|p| apply(&p, &Vector3::from(model.origin)));
        let map = VoxelMap::new(
            config.map_voxel_m,
            config.map_points_per_voxel,
            config.map_max_voxels,
            config.map_max_age_s,
        );
        Tracker {
            config,
            params,
            model,
            placement,
            centre,
            map,
            state: TrackState::Searching,
            last: None,
            history: Vec::new(),
            last_attempt_ns: None,
            consecutive_rejections: 0,
            counts: TrackerCounts::default(),
            last_update: None,
            first_ns: None,
            anchored: false,
            pending: None,
            previous_attempt_ns: None,
            deskewed: Deskewed::default(),
        }
    }

    pub fn state(&self) -> TrackState {
        self.state
    }

    pub fn counts(&self) -> TrackerCounts {
        self.counts
    }

    pub fn map(&self) -> &VoxelMap {
        &self.map
    }

    pub fn model(&self) -> &PreparedModel {
        &self.model
    }

    pub fn placement(&self) -> Option<Mat4> {
        self.placement.as_ref().map(from_matrix)
    }

    pub fn last_update(&self) -> Option<&Update> {
        self.last_update.as_ref()
    }

    /// The correction in force (the latest accepted), with its time.
    pub fn correction(&self) -> Option<(i64, Mat4)> {
        self.last.as_ref().map(|a| (a.time_ns, from_matrix(&a.correction)))
    }

    /// The correction for a sounding pinged at `time_utc_ns`: the latest
    /// accepted one carried forward at its drift rate (a held correction
    /// lags a drifting navigation by the drift since the update).
    pub fn correction_at(&self, time_utc_ns: i64) -> Option<Mat4> {
        let a = self.last.as_ref()?;
        let dt = self.extrapolation_s(time_utc_ns.saturating_sub(a.time_ns));
        Some(carried_forward(&from_matrix(&a.correction), &a.rate.into(), dt))
    }

    /// Seconds the held correction is carried forward: never backwards, and
    /// no further than `max_extrapolation_s`.
    pub fn extrapolation_s(&self, since_update_ns: i64) -> f64 {
        extrapolation_s(since_update_ns, self.config.max_extrapolation_s)
    }

    /// Adds a swath's accepted soundings and, when an update is due at this
    /// ping's time, runs it.
    pub fn push(&mut self, swath: &Swath) -> Option<Update> {
        self.counts.swaths += 1;
        self.deskewed.at = None;
        self.first_ns.get_or_insert(swath.time_utc_ns);
        for s in swath.accepted() {
            if s.depth.is_finite() {
                self.map.insert([s.easting, s.northing, -s.depth], swath.time_utc_ns);
                self.counts.soundings += 1;
            }
        }
        let now = swath.time_utc_ns;
        let period = (1e9 / self.config.rate_hz) as i64;
        if self.last_attempt_ns.is_some_and(|t| now.saturating_sub(t) < period) {
            return None;
        }
        self.previous_attempt_ns = self.last_attempt_ns.replace(now);
        let u = self.update(now);
        self.last_update = Some(u.clone());
        Some(u)
    }

    fn update(&mut self, now: i64) -> Update {
        self.map.prune(now);
        if self.state == TrackState::Tracking
            && let Some(a) = &self.last
            && seconds_between(now, a.time_ns) > self.config.lost_after_s
        {
            self.lose();
        }
        let rate = self.drift_rate();
        let predicted = self.predicted(now, &rate);
        self.deskewed.soundings.clear();
        self.deskewed
            .soundings
            .extend(self.map.points().map(|mp| deskewed(&mp.position, mp.time_utc_ns, &rate, now)));
        self.deskewed.at = Some((now, rate));
        let over = match &self.placement {
            Some(p) => self.over_model(p, &predicted, &rate, now),
            // Unplaced: nothing tells where the model is until it is found.
            None => self.deskewed.soundings.clone(),
        };
        let overlap = if self.placement.is_some() { over.len() } else { 0 };
        let base = self.base_update(now, overlap);
        let needed = self.min_overlap(now);
        if over.len() < needed {
            return Update {
                reason: Some(format!(
                    "not attempted: {} map soundings over the model (need {needed})",
                    over.len(),
                )),
                ..base
            };
        }
        self.counts.attempts += 1;
        let searchable = over.len() >= self.config.min_overlap_soundings;
        let picked = thinned(over, self.config.max_update_soundings);
        let ages: Vec<f64> = picked.iter().map(|p| p.1).collect();
        let cloud = PointCloud::from_positions(picked.into_iter().map(|p| p.0).collect());
        let start = std::time::Instant::now();
        let trusted = self.prediction_trusted(now);
        let candidate = self.register(
            &Attempt { cloud: &cloud, ages: &ages, predicted, rate, now, searchable },
            trusted,
        );
        let seconds = start.elapsed().as_secs_f64();
        let base = Update { seconds, ..base };
        let c = match candidate {
            Ok(c) => c,
            Err(e) => {
                let kind =
                    if self.last.is_some() { UpdateKind::Refine } else { UpdateKind::Acquire };
                return self.rejected(Update { kind, ..base }, e.into());
            }
        };
        self.judge(now, c, &cloud, &predicted, base)
    }

    fn base_update(&self, now: i64, overlap: usize) -> Update {
        let (transform, covariance) = match &self.last {
            Some(a) => (from_matrix(&a.correction), flat36(&a.covariance)),
            None => (IDENTITY, vec![0.0; 36]),
        };
        Update {
            time_utc_ns: now,
            state: self.state,
            accepted: false,
            reason: None,
            transform,
            covariance,
            fitness: 0.0,
            inlier_rmse: 0.0,
            correspondences: 0,
            degenerate: Vec::new(),
            soundings_in_map: self.map.len(),
            overlap,
            seconds: 0.0,
            kind: UpdateKind::None,
            jump_sigma: None,
            centre_utm: self.centre.map_or([0.0; 3], |c| c.into()),
            drift_mps: self.last.as_ref().map_or([0.0; 3], |a| a.rate.into()),
            max_extrapolation_s: self.config.max_extrapolation_s,
        }
    }

    /// The prediction's covariance at `now`: the held correction's grown
    /// by the process noise since its update (or, before the first, the
    /// navigation's since the dive began).
    fn held_covariance(&self, now: i64) -> Matrix6<f64> {
        let since = self.last.as_ref().map_or(self.first_ns.unwrap_or(now), |a| a.time_ns);
        let held_rate_var = self.last.as_ref().map(|a| a.rate_var);
        let growth =
            process_noise(&self.config, held_rate_var, seconds_between(now, since).max(0.0));
        self.last.as_ref().map_or(growth, |a| a.covariance + growth)
    }

    /// Map soundings over the model an attempt needs. A search (no
    /// correction held, or one too uncertain to start from) needs
    /// `min_overlap_soundings`: a small patch of the model can fit in the
    /// wrong place. A refinement from a trusted prediction is blended with
    /// it and gated against it, so it needs only the count at which the
    /// quality gate can pass at its least fitness (and never falls back to
    /// a search on them, [`Tracker::register`]): back over the model after
    /// a turn, the soundings pinged before the first update carry the held
    /// correction, and at the model's edge the count grows slowly (about
    /// 700 a second).
    fn min_overlap(&self, now: i64) -> usize {
        let c = &self.config;
        if self.last.is_none() || !self.prediction_trusted(now) {
            return c.min_overlap_soundings;
        }
        let gate = if c.min_fitness > 0.0 {
            (c.min_correspondences as f64 / c.min_fitness).ceil() as usize
        } else {
            c.min_correspondences
        };
        gate.max(1).min(c.min_overlap_soundings)
    }

    fn passes_quality(&self, m: &registration::metrics::Metrics) -> bool {
        quality_problem(&self.config, m).is_none()
    }

    /// The gates, in order: quality, the Kalman update and its jump gate,
    /// and for an untrusted acquisition the confirmation by the attempt
    /// before; the first that fails rejects the answer ([`Self::rejected`]).
    fn judge(
        &mut self,
        now: i64,
        c: Candidate,
        cloud: &PointCloud,
        predicted: &Matrix4<f64>,
        base: Update,
    ) -> Update {
        let m = &c.metrics;
        let mut u = Update {
            kind: c.kind,
            transform: from_matrix(&c.correction),
            fitness: m.fitness,
            inlier_rmse: m.inlier_rmse,
            correspondences: m.correspondences,
            ..base
        };
        match self.gates(now, c, cloud, predicted, &mut u) {
            Ok(accepted) => self.accept(now, accepted, u),
            Err(why) => self.rejected(u, why),
        }
    }

    /// Runs the gates on `c`, filling in `u` as each is passed; the
    /// correction to apply, its covariance and its drift rate.
    fn gates(
        &mut self,
        now: i64,
        c: Candidate,
        cloud: &PointCloud,
        predicted: &Matrix4<f64>,
        u: &mut Update,
    ) -> Result<Passed, Rejection> {
        let centre = self.centre.unwrap_or_else(|| Vector3::from(cloud.centre()));
        let m = &c.metrics;
        if let Some(why) = quality_problem(&self.config, m) {
            return Err(why);
        }
        let Some(placement) = self.placement else { return Err(Rejection::NotPlaced) };
        let fit = match c.information {
            Some(f) => f,
            None => {
                information(&self.model, &placement, &c.correction, cloud, centre, m.inlier_rmse)
            }
        };
        let k = constrain(&fit, self.config.estimate_rotation, self.config.degenerate_ratio);
        u.degenerate = k.degenerate.iter().map(|&i| AXES[i].to_string()).collect();
        // The ICP covariance ignores correlated residuals and model error:
        // inflated, it is the measurement noise of a Kalman update of the
        // held correction within the constrained directions.
        let measured_cov = fit.covariance(&k.basis) * self.config.measurement_inflation;
        let held = self.held_covariance(now);
        let gated = self.last.is_some() || !self.anchored;
        let kalman = kalman(&k, &measured_cov, &held, &c.correction, predicted, &centre, gated)
            .ok_or(Rejection::SingularInnovation)?;
        u.covariance = flat36(&kalman.covariance);
        u.transform = from_matrix(&kalman.applied);
        let gate = self.config.jump_gate_sigma;
        if gated {
            let sigma = kalman.sigma;
            u.jump_sigma = Some(sigma);
            if sigma.is_nan() || sigma > gate {
                return Err(Rejection::Jump { sigma, gate });
            }
        }
        // An answer from an untrusted prediction is applied only when
        // the attempt before it found the same correction: one answer at the
        // edge of the model can verify best in the wrong place, and once
        // applied every refinement after it starts there.
        if c.unconfirmed {
            let rate = c.rate.unwrap_or((Vector3::zeros(), self.config.drift_mps.powi(2)));
            let confirmed = self.pending.take().and_then(|p| {
                if self.previous_attempt_ns != Some(p.time_ns) {
                    return None;
                }
                let dt = seconds_between(now, p.time_ns);
                p.sigma_to(&k, &c.correction, &measured_cov, &centre, dt)
            });
            if !confirmed.is_some_and(|x| x <= gate) {
                self.pending = Some(Pending {
                    time_ns: now,
                    correction: c.correction,
                    covariance: measured_cov,
                    rate: clamp_rate(rate.0, self.config.drift_mps),
                    rate_var: rate.1,
                });
                return Err(match confirmed {
                    Some(sigma) => Rejection::Inconsistent { sigma, gate },
                    None => Rejection::Unconfirmed,
                });
            }
        }
        self.pending = None;
        Ok(Passed { applied: kalman.applied, covariance: kalman.covariance, rate: c.rate, centre })
    }

    fn accept(&mut self, now: i64, p: Passed, mut u: Update) -> Update {
        if self.state != TrackState::Tracking {
            self.counts.acquisitions += 1;
        }
        self.counts.accepted += 1;
        self.consecutive_rejections = 0;
        self.state = TrackState::Tracking;
        self.history.push((now, apply(&p.applied, &p.centre) - p.centre));
        let keep_from = now.saturating_sub(60_000_000_000);
        self.history.retain(|(t, _)| *t >= keep_from);
        let (rate, rate_var) = match p.rate {
            Some((v, var)) => (clamp_rate(v, self.config.drift_mps), var),
            None => (self.history_rate(), self.config.drift_mps.powi(2)),
        };
        let (correction, covariance) = (p.applied, p.covariance);
        self.last = Some(Accepted { time_ns: now, correction, covariance, rate, rate_var });
        u.drift_mps = rate.into();
        u.state = self.state;
        u.accepted = true;
        u
    }

    /// The one rejection path: counted, a rejection towards a loss, and
    /// the reason given.
    fn rejected(&mut self, mut u: Update, why: Rejection) -> Update {
        why.count(&mut self.counts);
        self.reject();
        u.state = self.state;
        u.reason = Some(why.to_string());
        u
    }

    fn reject(&mut self) {
        self.consecutive_rejections += 1;
        if self.state == TrackState::Tracking
            && self.consecutive_rejections >= self.config.lost_after_rejections
        {
            self.lose();
        }
    }

    fn lose(&mut self) {
        self.state = TrackState::Lost;
        self.counts.losses += 1;
        self.consecutive_rejections = 0;
    }

    /// The drift rate in force: the latest accepted update's.
    fn drift_rate(&self) -> Vector3<f64> {
        match &self.last {
            Some(a) if self.config.deskew => a.rate,
            _ => Vector3::zeros(),
        }
    }

    /// The drift rate from the recent accepted updates (the rate when it
    /// is not fitted with each update).
    fn history_rate(&self) -> Vector3<f64> {
        if !self.config.deskew {
            return Vector3::zeros();
        }
        drift::history_rate(&self.history, self.config.drift_mps)
    }

    /// The last accepted correction carried forward at the drift rate, no
    /// further than `max_extrapolation_s` (the rule soundings are corrected
    /// by, [`Tracker::correction_at`]): a rate held through a long loss
    /// would otherwise carry the prediction off the site.
    fn predicted(&self, now: i64, rate: &Vector3<f64>) -> Matrix4<f64> {
        match &self.last {
            Some(a) => {
                let dt = self.extrapolation_s(now.saturating_sub(a.time_ns));
                let mut shift = Matrix4::identity();
                shift.fixed_view_mut::<3, 1>(0, 3).copy_from(&(rate * dt));
                shift * a.correction
            }
            None => Matrix4::identity(),
        }
    }
}
