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
//! gates and the covariance are in metres and radians where the wreck is.
//!
//! The navigation drifts at a nearly constant rate, so each update fits the
//! translation and that rate together over the map (`fit_drift`, a
//! constant-velocity state with a random-walk prior on the rate), the map
//! is deskewed with the rate, and a sounding is corrected with the latest
//! accepted correction carried forward to its own ping time
//! ([`Tracker::correction_at`], [`carried_forward`]).

use super::map::VoxelMap;
use crate::cloud::PointCloud;
use crate::registration::{self, Params, PreparedModel, RegistrationError};
use crate::sounding::Swath;
use crate::transform::{
    Mat4, apply_matrix as apply, from_matrix, inverse_or_identity as inverse, to_matrix,
};
use nalgebra::{Matrix3, Matrix4, Matrix6, Rotation3, SymmetricEigen, Vector3, Vector6};
use seafuse_config::OnboardConfig;
use serde::Serialize;

/// The contract's axis names, in covariance order.
pub const AXES: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TrackState {
    Searching,
    Tracking,
    Lost,
}

impl TrackState {
    pub fn name(self) -> &'static str {
        match self {
            TrackState::Searching => "searching",
            TrackState::Tracking => "tracking",
            TrackState::Lost => "lost",
        }
    }
}

/// One update attempt (or a periodic "not attempted"), as published on
/// `/registration/correction`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Update {
    pub time_utc_ns: i64,
    /// State after this update.
    pub state: TrackState,
    pub accepted: bool,
    /// Why it was rejected or not attempted (`None` when accepted).
    pub reason: Option<String>,
    /// Raw → corrected, written flat (16 numbers, row by row). The applied
    /// correction when accepted; the candidate when rejected; the held one
    /// when not attempted.
    #[serde(serialize_with = "crate::transform::flat::serialize")]
    pub transform: Mat4,
    /// Row-major 6×6, order tx ty tz rx ry rz (metres, radians; rotations
    /// about `centre_utm`).
    pub covariance: Vec<f64>,
    pub fitness: f64,
    pub inlier_rmse: f64,
    pub correspondences: usize,
    /// Directions left at their last value (geometry does not constrain them).
    pub degenerate: Vec<String>,
    pub soundings_in_map: usize,
    /// Map soundings over the model footprint.
    pub overlap: usize,
    /// Compute time of the registration, seconds (the only host-time value).
    pub seconds: f64,
    /// `acquire` (cold), `refine` (warm), or `none`.
    pub kind: &'static str,
    /// Mahalanobis distance of the change from the last accepted correction.
    pub jump_sigma: Option<f64>,
    /// Point the rotations and covariance refer to (easting, northing, z up).
    pub centre_utm: [f64; 3],
    /// Estimated drift of the correction, m/s (easting, northing, up): a
    /// sounding `dt` seconds after this update is corrected by `transform`
    /// shifted by `drift_mps · dt` (see [`carried_forward`]).
    pub drift_mps: [f64; 3],
    /// How far ahead `drift_mps` is carried: a sounding more than this
    /// after the update takes the correction as it stood then.
    pub max_extrapolation_s: f64,
}

/// Running counts for health.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct TrackerCounts {
    pub attempts: u64,
    pub accepted: u64,
    pub rejected_quality: u64,
    pub rejected_jump: u64,
    /// Acquisitions from an untrusted prediction held back until the next
    /// attempt finds the same answer: not applied, and not a jump.
    pub unconfirmed: u64,
    pub failed: u64,
    pub acquisitions: u64,
    pub losses: u64,
    pub swaths: u64,
    pub soundings: u64,
}

impl TrackerCounts {
    pub fn rejected(&self) -> u64 {
        self.rejected_quality + self.rejected_jump + self.unconfirmed + self.failed
    }
}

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

/// An acquisition from an untrusted prediction waiting for the next attempt to confirm it.
#[derive(Debug, Clone)]
struct Pending {
    time_ns: i64,
    /// The candidate as measured (before blending with the held correction).
    correction: Matrix4<f64>,
    /// Its measurement covariance (the inflated ICP one).
    covariance: Matrix6<f64>,
    rate: Vector3<f64>,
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

/// A registration outcome before the gates.
struct Candidate {
    kind: &'static str,
    correction: Matrix4<f64>,
    metrics: registration::metrics::Metrics,
    /// Drift rate fitted with the correction (see [`fit_drift`]), m/s, and its variance.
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
                self.counts.failed += 1;
                self.reject();
                return Update {
                    state: self.state,
                    kind: if self.last.is_some() { "refine" } else { "acquire" },
                    reason: Some(e.to_string()),
                    ..base
                };
            }
        };
        self.judge(now, c, &cloud, &predicted, base)
    }

    /// The map's soundings, deskewed to `now` at `rate`, that `correction`
    /// puts over the model's footprint, each with its age (seconds, negative).
    fn over_model(
        &self,
        placement: &Matrix4<f64>,
        correction: &Matrix4<f64>,
        rate: &Vector3<f64>,
        now: i64,
    ) -> Vec<([f64; 3], f64)> {
        let to_model = inverse(placement) * correction;
        let o = self.model.origin;
        let over = |&(q, _): &([f64; 3], f64)| {
            let m = apply(&to_model, &Vector3::from(q));
            self.model.heights.near(m.x - o[0], m.y - o[1])
        };
        if self.deskewed.at == Some((now, *rate)) {
            return self.deskewed.soundings.iter().copied().filter(over).collect();
        }
        self.map
            .points()
            .map(|mp| deskewed(&mp.position, mp.time_utc_ns, rate, now))
            .filter(over)
            .collect()
    }

    /// The registration's figures again, on the soundings `correction`
    /// puts over the model: thinned to the same cap as the registered cloud
    /// ([`thinned`]), so counts compare with `min_correspondences` alike, and
    /// with the registration's own correspondence distance (so rescoring a
    /// rescored answer gives the same figures).
    fn metrics_under(
        &self,
        placement: &Matrix4<f64>,
        correction: &Matrix4<f64>,
        rate: &Vector3<f64>,
        now: i64,
        registered: &registration::metrics::Metrics,
    ) -> registration::metrics::Metrics {
        let Some(level) = self.model.levels.first() else { return *registered };
        let over = thinned(
            self.over_model(placement, correction, rate, now),
            self.config.max_update_soundings,
        );
        let to_model = inverse(placement);
        let rot = placement.fixed_view::<3, 3>(0, 0).into_owned();
        let o = Vector3::from(self.model.origin);
        let threshold = if registered.threshold.is_finite() && registered.threshold > 0.0 {
            registered.threshold
        } else {
            (3.0 * registered.inlier_rmse).max(level.voxel)
        };
        let footprint2 = (4.0 * level.voxel).powi(2) as f32;
        let (mut soundings, mut matched, mut ssr) = (0usize, 0usize, 0.0);
        let (mut overlapping, mut within_voxel, mut sum, mut sum2) = (0usize, 0usize, 0.0, 0.0);
        for (q, _) in &over {
            soundings += 1;
            let c = apply(correction, &Vector3::from(*q));
            let m = apply(&to_model, &c) - o;
            let Some((i, d2)) = level.columns.nearest(&[m.x as f32, m.y as f32, m.z as f32]) else {
                continue;
            };
            if d2 > footprint2 {
                continue;
            }
            let near = d2 <= (threshold * threshold) as f32;
            let Some((p_utm, n)) = plane_utm(level, i, placement, &rot, &o) else { continue };
            let r = n.dot(&(c - p_utm));
            overlapping += 1;
            sum += r.abs();
            sum2 += r * r;
            if r.abs() <= level.voxel {
                within_voxel += 1;
            }
            if near && r.abs() <= threshold {
                matched += 1;
                ssr += r * r;
            }
        }
        let per = |x: f64, n: usize| if n > 0 { x / n as f64 } else { 0.0 };
        let mean_distance = per(sum, overlapping);
        registration::metrics::Metrics {
            fitness: per(matched as f64, soundings),
            inlier_rmse: per(ssr, matched).sqrt(),
            correspondences: matched,
            threshold,
            overlapping,
            rmse: per(sum2, overlapping).sqrt(),
            mean_distance,
            std_distance: (per(sum2, overlapping) - mean_distance * mean_distance).max(0.0).sqrt(),
            within_voxel,
            soundings,
            ..*registered
        }
    }

    fn base_update(&self, now: i64, overlap: usize) -> Update {
        let (transform, covariance) = match &self.last {
            Some(a) => (from_matrix(&a.correction), flat36(&a.covariance)),
            None => (from_matrix(&Matrix4::identity()), vec![0.0; 36]),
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
            kind: "none",
            jump_sigma: None,
            centre_utm: self.centre.map_or([0.0; 3], |c| c.into()),
            drift_mps: self.last.as_ref().map_or([0.0; 3], |a| a.rate.into()),
            max_extrapolation_s: self.config.max_extrapolation_s,
        }
    }

    /// A registration's answer as [`Tracker::judge`] judges it: refitted
    /// with the drift rate, and scored on the soundings it puts over the
    /// model. On the prediction's selection, a fit that drags the edge of
    /// the swath onto the model scores better than the right answer there,
    /// which leaves part of that selection off the model.
    fn as_judged(&self, c: Candidate, at: &Attempt) -> Candidate {
        let Some(p) = self.placement else { return c };
        let c = if self.config.fit_drift_rate && self.config.deskew {
            self.with_drift_fit(c, &p, at.cloud, at.ages, &at.predicted, &at.rate)
        } else {
            c
        };
        let metrics = self.metrics_under(&p, &c.correction, &at.rate, at.now, &c.metrics);
        Candidate { metrics, ..c }
    }

    /// Warm refinement from the prediction when one exists; a cold
    /// registration when there is none or the warm one fails while lost.
    /// A prediction off by more than the refinement reaches (`trusted`
    /// false: searching or lost long enough) is no evidence for where the
    /// refinement settles, so then the cold search runs without it and a
    /// warm answer counts only where the cold one agrees.
    /// While searching or lost, the warm answer is held to the quality gate
    /// on the figures `judge` will see ([`Tracker::as_judged`]), so one that
    /// fails them falls back to the cold search instead of costing the
    /// attempt in `judge`; and one that fails its own figures but passes the
    /// rescored ones (the candidate's own selection can score the right
    /// answer higher) is kept.
    fn register(&mut self, at: &Attempt, trusted: bool) -> Result<Candidate, RegistrationError> {
        let (cloud, predicted, rate, now) = (at.cloud, &at.predicted, &at.rate, at.now);
        let to_corrected = |reg: &registration::Registration, placement: &Option<Matrix4<f64>>| {
            let t = to_matrix(&reg.transform);
            match placement {
                Some(p) => p * t,
                None => Matrix4::identity(),
            }
        };
        // A placed model gives a prior (the navigation, or the held
        // correction): refine from it first. Only while searching or lost
        // does a failed refinement fall back to the cold search.
        let tracking = self.state == TrackState::Tracking;
        if !tracking
            && !trusted
            && let Some(p) = self.placement
        {
            return self
                .register_untrusted(cloud, predicted, &p, rate, now)
                .map(|c| self.as_judged(c, at));
        }
        if let Some(p) = &self.placement {
            let initial = from_matrix(&(inverse(p) * predicted));
            let warm = registration::refine(&self.model, cloud, &initial, &self.params);
            match warm {
                Ok(reg) => {
                    let correction = to_corrected(&reg, &self.placement);
                    let c = Candidate {
                        kind: "refine",
                        correction,
                        metrics: reg.metrics,
                        rate: None,
                        information: None,
                        unconfirmed: false,
                    };
                    let c = self.as_judged(c, at);
                    // Fewer soundings than a search needs: the warm answer or nothing.
                    if tracking || !at.searchable || self.passes_quality(&c.metrics) {
                        return Ok(c);
                    }
                }
                Err(e) if tracking || !at.searchable => return Err(e),
                Err(_) => {}
            }
        }
        let reg = registration::register(&self.model, cloud, &self.params)?;
        if self.placement.is_none() {
            // Anchor: the model sits where the navigation put it at this moment.
            let t = to_matrix(&reg.transform);
            let p = inverse(&t);
            self.centre = Some(apply(&p, &Vector3::from(self.model.origin)));
            self.placement = Some(p);
            self.anchored = true;
        }
        let correction = to_corrected(&reg, &self.placement);
        let c = Candidate {
            kind: "acquire",
            correction,
            metrics: reg.metrics,
            rate: None,
            information: None,
            unconfirmed: false,
        };
        Ok(self.as_judged(c, at))
    }

    /// An acquisition from a prediction too old to trust. The cold search
    /// runs without the prior among its candidates (at the model's edge
    /// the prior, refined where it stands, can verify best in the wrong
    /// place). A warm refinement that lands where the cold search did is
    /// the same minimum found from two independent starts: taken at once.
    /// Otherwise the better of the two, each scored on the soundings it
    /// puts over the model, waits for the next attempt to find it again.
    fn register_untrusted(
        &self,
        cloud: &PointCloud,
        predicted: &Matrix4<f64>,
        placement: &Matrix4<f64>,
        rate: &Vector3<f64>,
        now: i64,
    ) -> Result<Candidate, RegistrationError> {
        let to_utm = |reg: &registration::Registration| placement * to_matrix(&reg.transform);
        let corrected = |reg: &registration::Registration, kind: &'static str| {
            let correction = to_utm(reg);
            let metrics = self.metrics_under(placement, &correction, rate, now, &reg.metrics);
            Candidate {
                kind,
                correction,
                metrics,
                rate: None,
                information: None,
                unconfirmed: true,
            }
        };
        let refine_from = |start: &Matrix4<f64>| {
            let initial = from_matrix(&(inverse(placement) * start));
            registration::refine(&self.model, cloud, &initial, &self.params)
        };
        let centre = self.centre.unwrap_or_else(|| Vector3::from(cloud.centre()));
        // Two starts that settle in the same minimum differ by far less
        // than a voxel; neighbouring minima lie voxels apart.
        let voxel = self.model.levels.first().map_or(self.model.voxel, |l| l.voxel);
        let same = |a: &Matrix4<f64>, b: &Matrix4<f64>| {
            (apply(a, &centre) - apply(b, &centre)).norm() <= voxel
        };
        let warm = refine_from(predicted).map(|r| corrected(&r, "refine"));
        // The prior puts the answer within 3σ of the prediction: when
        // refinements started at that distance either side, east and north,
        // all settle where the one from the prediction did, the data have
        // one answer there, whatever the start.
        if let Ok(w) = &warm
            && self.quality_problem(&w.metrics).is_none()
        {
            let reach = 3.0 * self.prediction_sigma(now);
            let unique = [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)].iter().all(|(e, n)| {
                let mut shift = Matrix4::identity();
                shift[(0, 3)] = e * reach;
                shift[(1, 3)] = n * reach;
                // Only where each settles matters: not rescored.
                refine_from(&(shift * predicted)).is_ok_and(|o| same(&to_utm(&o), &w.correction))
            });
            if unique {
                return warm.map(|w| Candidate { unconfirmed: false, ..w });
            }
        }
        let params = Params { prior: None, ..self.params };
        let cold =
            registration::register(&self.model, cloud, &params).map(|r| corrected(&r, "acquire"));
        let (cold, warm) = match (cold, warm) {
            (Ok(c), Ok(w)) => (c, w),
            (Ok(c), Err(_)) => return Ok(c),
            (Err(_), Ok(w)) => return Ok(w),
            (Err(e), Err(_)) => return Err(e),
        };
        if same(&warm.correction, &cold.correction) {
            return Ok(Candidate { unconfirmed: false, ..warm });
        }
        let score = |c: &Candidate| {
            if self.quality_problem(&c.metrics).is_none() { c.metrics.fitness } else { -1.0 }
        };
        Ok(if score(&warm) >= score(&cold) { warm } else { cold })
    }

    /// The prediction's covariance at `now`: the held correction's grown
    /// by the process noise since its update (or, before the first, the
    /// navigation's since the dive began).
    fn held_covariance(&self, now: i64) -> Matrix6<f64> {
        let since = self.last.as_ref().map_or(self.first_ns.unwrap_or(now), |a| a.time_ns);
        let growth = self.process_noise(seconds_between(now, since).max(0.0));
        self.last.as_ref().map_or(growth, |a| a.covariance + growth)
    }

    /// The prediction's horizontal σ at `now`, metres.
    fn prediction_sigma(&self, now: i64) -> f64 {
        let held = self.held_covariance(now);
        held[(0, 0)].max(held[(1, 1)]).max(0.0).sqrt()
    }

    /// Whether a warm refinement from the prediction can be trusted to
    /// find the right minimum: it starts on the model's second level with
    /// correspondences out to three of its voxels, so the prediction must
    /// lie within that at 3σ.
    fn prediction_trusted(&self, now: i64) -> bool {
        let reach = self.model.levels.get(1).or(self.model.levels.first()).map_or(0.0, |l| l.voxel);
        3.0 * self.prediction_sigma(now) <= 3.0 * reach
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
        self.quality_problem(m).is_none()
    }

    fn quality_problem(&self, m: &registration::metrics::Metrics) -> Option<String> {
        let c = &self.config;
        if m.fitness < c.min_fitness {
            return Some(format!("quality: fitness {:.3} < {}", m.fitness, c.min_fitness));
        }
        if m.inlier_rmse > c.max_inlier_rmse_m {
            return Some(format!(
                "quality: inlier RMSE {:.4} m > {} m",
                m.inlier_rmse, c.max_inlier_rmse_m
            ));
        }
        if m.correspondences < c.min_correspondences {
            return Some(format!(
                "quality: {} correspondences < {}",
                m.correspondences, c.min_correspondences
            ));
        }
        None
    }

    fn judge(
        &mut self,
        now: i64,
        c: Candidate,
        cloud: &PointCloud,
        predicted: &Matrix4<f64>,
        base: Update,
    ) -> Update {
        let centre = self.centre.unwrap_or_else(|| Vector3::from(cloud.centre()));
        let m = &c.metrics;
        let mut u = Update {
            kind: c.kind,
            transform: from_matrix(&c.correction),
            fitness: m.fitness,
            inlier_rmse: m.inlier_rmse,
            correspondences: m.correspondences,
            ..base
        };
        if let Some(why) = self.quality_problem(m) {
            self.counts.rejected_quality += 1;
            self.reject();
            u.state = self.state;
            u.reason = Some(why);
            return u;
        }
        let Some(placement) = self.placement else {
            self.counts.failed += 1;
            self.reject();
            u.state = self.state;
            u.reason = Some("model not placed".into());
            return u;
        };
        let fit = match c.information {
            Some(f) => f,
            None => {
                information(&self.model, &placement, &c.correction, cloud, centre, m.inlier_rmse)
            }
        };
        // Directions the geometry does not constrain keep their predicted value.
        let mut hessian = fit.hessian;
        if !self.config.estimate_rotation {
            // Translation only: the rotation stays at its held value, so
            // only the translational block informs (no rotation to trade against).
            for i in 3..6 {
                for j in 0..6 {
                    hessian[(i, j)] = 0.0;
                    hessian[(j, i)] = 0.0;
                }
            }
        }
        let (basis, mut degenerate) =
            constrained_basis(&hessian, fit.radius, self.config.degenerate_ratio);
        if !self.config.estimate_rotation {
            degenerate.retain(|&i| i < 3);
        }
        u.degenerate = degenerate.iter().map(|&i| AXES[i].to_string()).collect();
        let delta = log_about(&(c.correction * inverse(predicted)), &centre);
        let bb = &basis * basis.transpose();
        let proj = Matrix6::from_fn(|i, j| bb[(i, j)]);
        let filtered = proj * delta.vector;
        // The ICP covariance ignores correlated residuals and model error:
        // inflated, it is the measurement noise of a Kalman update of the
        // held correction within the constrained directions.
        let measured_cov = fit.covariance(&basis) * self.config.measurement_inflation;
        let held = self.held_covariance(now);
        let pb = basis.transpose() * held * &basis;
        let rb = basis.transpose() * measured_cov * &basis;
        let db = basis.transpose() * filtered;
        let innovation = &pb + &rb;
        let Some(s_inv) = innovation.clone().try_inverse() else {
            self.counts.failed += 1;
            self.reject();
            u.state = self.state;
            u.reason = Some("singular innovation covariance".into());
            return u;
        };
        let gated = self.last.is_some() || !self.anchored;
        let sigma = (db.transpose() * &s_inv * &db)[(0, 0)].max(0.0).sqrt();
        let (step, post) = if gated {
            let k = &pb * &s_inv;
            let eye = nalgebra::DMatrix::<f64>::identity(k.nrows(), k.ncols());
            (&basis * (&k * &db), &basis * ((eye - &k) * &pb) * basis.transpose())
        } else {
            // Anchored on this very answer: nothing to blend with.
            (&basis * &db, &basis * &rb * basis.transpose())
        };
        let step = Vector6::from_fn(|i, _| step[(i, 0)]);
        let applied = exp_about(&step, delta.scale, &centre) * predicted;
        // Along unconstrained directions the correction is the held one, with its uncertainty.
        let free = Matrix6::identity() - proj;
        let covariance = Matrix6::from_fn(|i, j| post[(i, j)]) + free * held * free;
        u.covariance = flat36(&covariance);
        u.transform = from_matrix(&applied);
        if gated {
            u.jump_sigma = Some(sigma);
            if sigma.is_nan() || sigma > self.config.jump_gate_sigma {
                self.counts.rejected_jump += 1;
                self.reject();
                u.state = self.state;
                u.reason = Some(format!(
                    "jump: {sigma:.1} sigma from the last accepted correction (gate {})",
                    self.config.jump_gate_sigma
                ));
                return u;
            }
        }
        // An answer from an untrusted prediction is applied only when
        // the attempt before it found the same correction: one answer at the
        // edge of the model can verify best in the wrong place, and once
        // applied every refinement after it starts there. The two are
        // compared under the constant-velocity model (the earlier one
        // carried forward at its fitted rate), within both measurements'
        // covariances and the rate's.
        if c.unconfirmed {
            let rate = c.rate.unwrap_or((Vector3::zeros(), self.config.drift_mps.powi(2)));
            let confirmed = self.pending.take().and_then(|p| {
                if self.previous_attempt_ns != Some(p.time_ns) {
                    return None;
                }
                let dt = seconds_between(now, p.time_ns);
                let mut carried = Matrix4::identity();
                carried.fixed_view_mut::<3, 1>(0, 3).copy_from(&(p.rate * dt));
                let d = log_about(&(c.correction * inverse(&(carried * p.correction))), &centre);
                let v = p.rate_var * dt * dt;
                let drift = Matrix6::from_diagonal(&Vector6::new(v, v, 0.0, 0.0, 0.0, 0.0));
                let both = basis.transpose() * (p.covariance + measured_cov + drift) * &basis;
                let db = basis.transpose() * (proj * d.vector);
                let s = both.try_inverse()?;
                Some((db.transpose() * s * &db)[(0, 0)].max(0.0).sqrt())
            });
            if !confirmed.is_some_and(|x| x <= self.config.jump_gate_sigma) {
                self.pending = Some(Pending {
                    time_ns: now,
                    correction: c.correction,
                    covariance: measured_cov,
                    rate: clamp_rate(rate.0, self.config.drift_mps),
                    rate_var: rate.1,
                });
                self.counts.unconfirmed += 1;
                self.reject();
                u.state = self.state;
                u.reason = Some(match confirmed {
                    Some(x) => format!(
                        "acquisition: {x:.1} sigma from the previous attempt's answer (gate {}); awaiting a second consistent answer",
                        self.config.jump_gate_sigma
                    ),
                    None => "acquisition: awaiting a second consistent answer".into(),
                });
                return u;
            }
        }
        self.pending = None;
        // Accepted.
        if self.state != TrackState::Tracking {
            self.counts.acquisitions += 1;
        }
        self.counts.accepted += 1;
        self.consecutive_rejections = 0;
        self.state = TrackState::Tracking;
        self.history.push((now, apply(&applied, &centre) - centre));
        let keep_from = now.saturating_sub(60_000_000_000);
        self.history.retain(|(t, _)| *t >= keep_from);
        let (rate, rate_var) = match c.rate {
            Some((v, var)) => (clamp_rate(v, self.config.drift_mps), var),
            None => (self.history_rate(), self.config.drift_mps.powi(2)),
        };
        self.last =
            Some(Accepted { time_ns: now, correction: applied, covariance, rate, rate_var });
        u.drift_mps = rate.into();
        u.state = self.state;
        u.accepted = true;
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

    fn process_noise(&self, dt: f64) -> Matrix6<f64> {
        let c = &self.config;
        // Never less than one update period of drift: the ICP covariance
        // alone ignores correlated residuals and is optimistic.
        let dt = dt.max(1.0 / c.rate_hz);
        let floor = (c.drift_mps / c.rate_hz).powi(2);
        let most = (c.drift_mps * dt).powi(2);
        // Held at a fitted rate, the correction errs by the rate's error
        // times the time carried plus the rate's random walk integrated;
        // past `max_extrapolation_s` it is held still while the drift goes
        // on, at up to `drift_mps`. Never more than `drift_mps` the whole time.
        let t = match &self.last {
            Some(a) => {
                let carried = dt.min(c.max_extrapolation_s);
                let still = dt - carried;
                let walk = c.drift_rate_sigma_mps.powi(2) * carried.powi(3) / 3.0;
                (a.rate_var * carried * carried + walk + (c.drift_mps * still).powi(2))
                    .clamp(floor, most)
            }
            None => most,
        };
        let r = (c.drift_deg_per_s.to_radians() * dt).powi(2);
        Matrix6::from_diagonal(&Vector6::new(t, t, t, r, r, r))
    }

    /// The drift rate in force: the latest accepted update's.
    fn drift_rate(&self) -> Vector3<f64> {
        match &self.last {
            Some(a) if self.config.deskew => a.rate,
            _ => Vector3::zeros(),
        }
    }

    /// Rate of change of the model-centre displacement over the recent
    /// accepted updates (least squares), clamped to the allowed drift: the
    /// rate when it is not fitted with each update.
    fn history_rate(&self) -> Vector3<f64> {
        if !self.config.deskew || self.history.len() < 3 {
            return Vector3::zeros();
        }
        let n = self.history.len() as f64;
        let t0 = self.history.first().map_or(0, |h| h.0);
        let ts: Vec<f64> = self.history.iter().map(|(t, _)| seconds_between(*t, t0)).collect();
        let tm = ts.iter().sum::<f64>() / n;
        let dm = self.history.iter().fold(Vector3::zeros(), |a, (_, d)| a + d) / n;
        let (mut stt, mut std) = (0.0, Vector3::zeros());
        for (t, (_, d)) in ts.iter().zip(&self.history) {
            stt += (t - tm).powi(2);
            std += (d - dm) * (t - tm);
        }
        if stt < 4.0 {
            return Vector3::zeros();
        }
        // Horizontal only: depth comes from a pressure sensor that does not
        // drift, and a vertical trend fed back through the deskew would
        // reinforce itself.
        clamp_rate(Vector3::new(std.x / stt, std.y / stt, 0.0), self.config.drift_mps)
    }

    /// The candidate refitted for translation and drift rate together (the
    /// rotation stays the candidate's, or the held one when rotation is not
    /// corrected).
    fn with_drift_fit(
        &self,
        c: Candidate,
        placement: &Matrix4<f64>,
        cloud: &PointCloud,
        ages: &[f64],
        predicted: &Matrix4<f64>,
        rate: &Vector3<f64>,
    ) -> Candidate {
        let centre = self.centre.unwrap_or_else(|| Vector3::from(cloud.centre()));
        let start = if self.config.estimate_rotation {
            c.correction
        } else {
            // The held rotation, moved so the model centre lands where the candidate puts it.
            let mut m = *predicted;
            let shift = apply(&c.correction, &centre) - apply(predicted, &centre);
            let t = m.fixed_view::<3, 1>(0, 3) + shift;
            m.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
            m
        };
        // A constant-velocity model: the rate's variance grows between
        // updates by the rate's own random walk; unknown before the first.
        let rate_var = match &self.last {
            Some(a) => {
                let dt = seconds_between(self.last_attempt_ns.unwrap_or(a.time_ns), a.time_ns);
                a.rate_var + self.config.drift_rate_sigma_mps.powi(2) * dt.max(0.0)
            }
            None => self.config.drift_mps.powi(2),
        };
        let prior = DriftPrior {
            rate_sigma: rate_var.sqrt(),
            inflation: self.config.measurement_inflation,
        };
        let Some(f) =
            fit_drift(&self.model, placement, &start, cloud, ages, c.metrics.inlier_rmse, &prior)
        else {
            return c;
        };
        // Only where the geometry constrains the translation does it tell
        // the rate: a flat seabed's noisy normals would otherwise invent a
        // lateral drift (the judge drops the translation there; the rate
        // must stay too).
        let fit = information(&self.model, placement, &start, cloud, centre, c.metrics.inlier_rmse);
        let mut hessian = Matrix3::from_fn(|i, j| fit.hessian[(i, j)]);
        let full = Matrix6::from_fn(|i, j| if i < 3 && j < 3 { hessian[(i, j)] } else { 0.0 });
        let (basis, free) = constrained_basis(&full, fit.radius, self.config.degenerate_ratio);
        let bb = &basis * basis.transpose();
        hessian = Matrix3::from_fn(|i, j| bb[(i, j)]);
        let shift = hessian * f.shift;
        let dv = hessian * Vector3::new(f.rate.x, f.rate.y, 0.0);
        let rate_var =
            if free.iter().any(|&i| i < 2) { prior.rate_sigma.powi(2) } else { f.rate_var };
        let mut correction = start;
        let t = correction.fixed_view::<3, 1>(0, 3) + shift;
        correction.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
        Candidate {
            correction,
            rate: Some((rate + Vector3::new(dv.x, dv.y, 0.0), rate_var)),
            // A shift this small leaves the correspondences as they were.
            information: Some(fit),
            ..c
        }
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

/// Point `i` of a model level and its unit normal on the UTM grid
/// (`rot`: the placement's rotation, `origin`: the model's local origin):
/// the plane every point-to-plane residual here is measured against.
fn plane_utm(
    level: &registration::ModelLevel,
    i: usize,
    placement: &Matrix4<f64>,
    rot: &Matrix3<f64>,
    origin: &Vector3<f64>,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let (q, nl) = (level.points.get(i)?, level.normals.get(i)?);
    let q_utm = apply(placement, &(Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64) + origin));
    let n = (rot * Vector3::new(nl[0] as f64, nl[1] as f64, nl[2] as f64)).try_normalize(1e-12)?;
    Some((q_utm, n))
}

/// A map sounding as if the whole map had been navigated with the drift at
/// `now`, with its age (seconds, negative).
fn deskewed(p: &[f64; 3], time_utc_ns: i64, rate: &Vector3<f64>, now: i64) -> ([f64; 3], f64) {
    let age = seconds_between(time_utc_ns, now);
    ([p[0] + rate.x * age, p[1] + rate.y * age, p[2] + rate.z * age], age)
}

/// `a − b` in seconds. Ping times come from the sensors: a corrupt one
/// saturates instead of overflowing.
fn seconds_between(a: i64, b: i64) -> f64 {
    a.saturating_sub(b) as f64 * 1e-9
}

/// At most `cap` of `over`, evenly spread over it: the one thinning rule for
/// the cloud registered and the one rescored under a candidate.
fn thinned(over: Vec<([f64; 3], f64)>, cap: usize) -> Vec<([f64; 3], f64)> {
    let cap = cap.max(1);
    if over.len() <= cap {
        return over;
    }
    let step = over.len() as f64 / cap as f64;
    (0..cap).filter_map(|i| over.get((i as f64 * step) as usize).copied()).collect()
}

fn clamp_rate(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    if v.norm() > max { v * (max / v.norm()) } else { v }
}

/// How much the drift rate may change between updates, and the factor on
/// the residuals' variance (correlated residuals) in [`fit_drift`].
struct DriftPrior {
    rate_sigma: f64,
    inflation: f64,
}

struct DriftFit {
    /// Added to the correction's translation, metres.
    shift: Vector3<f64>,
    /// Added to the drift rate (easting, northing), m/s.
    rate: nalgebra::Vector2<f64>,
    /// The rate's posterior variance (the larger axis), (m/s)².
    rate_var: f64,
}

/// Translation and horizontal drift rate fitted together, point to plane,
/// over the map: a sounding `age` seconds old (negative) moves by
/// `shift + rate · age`. The navigation drifts nearly at a constant rate
/// (a current the DVL does not see), so a map spanning seconds of it is
/// sheared: a translation alone fits its middle, seconds behind the
/// vehicle; the rate makes the fit hold at the newest ping. The rate is
/// weakly observed by one pass, so it has a prior (no change, with
/// `rate_sigma`), and the data's weight is divided by the inflation.
/// `None` when too few soundings match.
fn fit_drift(
    model: &PreparedModel,
    placement: &Matrix4<f64>,
    correction: &Matrix4<f64>,
    cloud: &PointCloud,
    ages: &[f64],
    inlier_rmse: f64,
    prior: &DriftPrior,
) -> Option<DriftFit> {
    type M5 = nalgebra::Matrix5<f64>;
    type V5 = nalgebra::Vector5<f64>;
    let level = model.levels.first()?;
    let to_model = placement.try_inverse()?;
    let rot = placement.fixed_view::<3, 3>(0, 0).into_owned();
    let o = Vector3::from(model.origin);
    let sigma = inlier_rmse.max(0.2 * level.voxel);
    let kappa2 = (3.0 * sigma).powi(2);
    let data_weight = 1.0 / (sigma * sigma * prior.inflation.max(1.0));
    let rate_info = 1.0 / prior.rate_sigma.max(1e-6).powi(2);
    // A weak prior on the translation (half a metre) keeps directions the
    // geometry does not constrain from wandering; the judge drops them anyway.
    let shift_info = 4.0;
    // Five parameters: 10,000 soundings are plenty, and keep this a few milliseconds.
    let stride = cloud.len().div_ceil(10_000).max(1);
    let mut x = V5::zeros();
    let mut matched = 0;
    let mut rate_var = prior.rate_sigma.powi(2);
    // From a converged refinement: the gate at two voxels catches the
    // shear of a wrong rate, then the finest level's one.
    for gate in [2.0, 1.0, 1.0, 1.0] {
        let gate2 = ((gate * level.voxel).powi(2)) as f32;
        let mut h = M5::zeros();
        let mut g = V5::zeros();
        matched = 0;
        for (p, &age) in cloud.positions.iter().zip(ages).step_by(stride) {
            let c = apply(correction, &Vector3::from(*p))
                + Vector3::new(x[0] + x[3] * age, x[1] + x[4] * age, x[2]);
            let m = apply(&to_model, &c) - o;
            let Some((i, d2)) = level.columns.nearest(&[m.x as f32, m.y as f32, m.z as f32]) else {
                continue;
            };
            if d2 > gate2 {
                continue;
            }
            let Some((q_utm, n)) = plane_utm(level, i, placement, &rot, &o) else { continue };
            let r = n.dot(&(c - q_utm));
            let w = kappa2 / (kappa2 + r * r);
            let w = w * w * data_weight;
            let j = V5::new(n.x, n.y, n.z, n.x * age, n.y * age);
            h += j * j.transpose() * w;
            g += j * (w * r);
            matched += 1;
        }
        if matched < 50 {
            return None;
        }
        // Priors pull the total (x), not the step, back to zero.
        let p = V5::new(shift_info, shift_info, shift_info, rate_info, rate_info);
        let hp = h + M5::from_diagonal(&p);
        let gp = g + p.component_mul(&x);
        let chol = hp.cholesky()?;
        let step = chol.solve(&(-gp));
        let cov = chol.inverse();
        rate_var = cov[(3, 3)].max(cov[(4, 4)]);
        x += step;
        if step.norm() < 1e-4 {
            break;
        }
    }
    (matched >= 50).then(|| DriftFit {
        shift: Vector3::new(x[0], x[1], x[2]),
        rate: nalgebra::Vector2::new(x[3], x[4]),
        rate_var,
    })
}

/// The ICP normal equations at the answer, in corrected UTM coordinates.
struct Information {
    hessian: Matrix6<f64>,
    /// Residual variance (point-to-plane), m².
    variance: f64,
    /// RMS distance of the soundings from the centre, metres (rotation scaling).
    radius: f64,
}

impl Information {
    /// `σ² H⁻¹` within the constrained subspace.
    fn covariance(&self, basis: &nalgebra::DMatrix<f64>) -> Matrix6<f64> {
        let hb = basis.transpose() * self.hessian * basis;
        match hb.try_inverse() {
            Some(inv) => {
                let c = basis * inv * basis.transpose() * self.variance;
                Matrix6::from_fn(|i, j| c[(i, j)])
            }
            None => Matrix6::zeros(),
        }
    }
}

fn information(
    model: &PreparedModel,
    placement: &Matrix4<f64>,
    correction: &Matrix4<f64>,
    cloud: &PointCloud,
    centre: Vector3<f64>,
    inlier_rmse: f64,
) -> Information {
    let mut h = Matrix6::zeros();
    let (mut ssr, mut n, mut spread) = (0.0, 0usize, 0.0);
    let Some(level) = model.levels.first() else {
        return Information { hessian: h, variance: 0.0, radius: 1.0 };
    };
    let to_model = placement.try_inverse().unwrap_or_else(Matrix4::identity);
    let rot = placement.fixed_view::<3, 3>(0, 0).into_owned();
    let o = Vector3::from(model.origin);
    let threshold = (3.0 * inlier_rmse).max(level.voxel);
    let footprint2 = (4.0 * level.voxel).powi(2) as f32;
    // About 20,000 soundings are plenty for a 6×6 and keep this a few milliseconds.
    let stride = (cloud.len() / 20_000).max(1);
    for p in cloud.positions.iter().step_by(stride) {
        let c = apply(correction, &Vector3::from(*p));
        let m = apply(&to_model, &c) - o;
        let q32 = [m.x as f32, m.y as f32, m.z as f32];
        // The column index is exact within a voxel, the residual gate here.
        let Some((i, d2)) = level.columns.nearest(&q32) else { continue };
        if d2 > footprint2 {
            continue;
        }
        let Some((q_utm, nu)) = plane_utm(level, i, placement, &rot, &o) else { continue };
        let r = nu.dot(&(c - q_utm));
        if r.abs() > threshold {
            continue;
        }
        let lever = c - centre;
        let a = lever.cross(&nu);
        let j = Vector6::new(nu.x, nu.y, nu.z, a.x, a.y, a.z);
        h += j * j.transpose();
        ssr += r * r;
        spread += lever.norm_squared();
        n += 1;
    }
    let variance = if n > 6 { ssr / (n - 6) as f64 } else { 0.0 };
    let radius = if n > 0 { (spread / n as f64).sqrt().max(1e-3) } else { 1.0 };
    Information { hessian: h, variance, radius }
}

/// Orthonormal basis (6×k) of the directions the Hessian constrains, with
/// rotations weighed at the soundings' radius; and the axes left free.
fn constrained_basis(
    h: &Matrix6<f64>,
    radius: f64,
    ratio: f64,
) -> (nalgebra::DMatrix<f64>, Vec<usize>) {
    let s = Vector6::new(1.0, 1.0, 1.0, 1.0 / radius, 1.0 / radius, 1.0 / radius);
    let hs = Matrix6::from_fn(|i, j| h[(i, j)] * s[i] * s[j]);
    let eig = SymmetricEigen::new(hs);
    let max = eig.eigenvalues.iter().fold(0.0f64, |a, &b| a.max(b));
    let mut cols = Vec::new();
    let mut scaled = Vec::new();
    for k in 0..6 {
        let v = eig.eigenvectors.column(k).into_owned();
        if max > 0.0 && eig.eigenvalues[k] >= ratio * max {
            // Back to unscaled coordinates, then re-orthonormalised below.
            cols.push(Vector6::from_fn(|i, _| v[i] * s[i]));
            scaled.push(v);
        }
    }
    // An axis is free when most of it lies outside the constrained span.
    let free: Vec<usize> =
        (0..6).filter(|&i| scaled.iter().map(|v| v[i] * v[i]).sum::<f64>() < 0.5).collect();
    let mut basis = nalgebra::DMatrix::<f64>::zeros(6, cols.len());
    for (k, c) in cols.iter().enumerate() {
        basis.set_column(k, c);
    }
    // The constrained directions in unscaled coordinates are not orthogonal;
    // an orthonormal basis of their span makes B·Bᵀ the projector.
    let basis = if cols.is_empty() { basis } else { basis.qr().q() };
    (basis, free)
}

/// A correction increment as translation of `centre` and rotation about it.
struct Log6 {
    vector: Vector6<f64>,
    scale: f64,
}

fn log_about(d: &Matrix4<f64>, centre: &Vector3<f64>) -> Log6 {
    let m = d.fixed_view::<3, 3>(0, 0).into_owned();
    let scale = m.determinant().abs().cbrt().max(1e-12);
    let r = Rotation3::from_matrix(&(m / scale));
    let t = apply(d, centre) - centre;
    let w = r.scaled_axis();
    Log6 { vector: Vector6::new(t.x, t.y, t.z, w.x, w.y, w.z), scale }
}

fn exp_about(v: &Vector6<f64>, scale: f64, centre: &Vector3<f64>) -> Matrix4<f64> {
    let r: Matrix3<f64> = *Rotation3::new(Vector3::new(v[3], v[4], v[5])).matrix() * scale;
    let t = Vector3::new(v[0], v[1], v[2]) + centre - r * centre;
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
    m
}

fn flat36(m: &Matrix6<f64>) -> Vec<f64> {
    (0..36).map(|k| m[(k / 6, k % 6)]).collect()
}

/// Seconds a correction made `since_update_ns` ago is carried forward: never
/// backwards, never beyond `max_s` (the tracker's rule, and the log readers').
pub fn extrapolation_s(since_update_ns: i64, max_s: f64) -> f64 {
    (since_update_ns as f64 * 1e-9).clamp(0.0, max_s)
}

/// A correction carried `dt` seconds forward at `drift_mps`: the rule that
/// turns an accepted update into the correction of a later sounding.
pub fn carried_forward(correction: &Mat4, drift_mps: &[f64; 3], dt: f64) -> Mat4 {
    let mut m = *correction;
    for (row, v) in m.iter_mut().zip(drift_mps) {
        row[3] += v * dt;
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_and_exp_about_a_centre_round_trip() {
        let centre = Vector3::new(450_000.0, 3_960_000.0, -57.0);
        let v = Vector6::new(0.3, -0.2, 0.05, 0.001, -0.002, 0.01);
        let m = exp_about(&v, 0.9996, &centre);
        let l = log_about(&m, &centre);
        assert!((l.vector - v).norm() < 1e-9, "{:?}", l.vector);
        assert!((l.scale - 0.9996).abs() < 1e-12);
    }

    #[test]
    fn a_flat_hessian_frees_the_lateral_directions() {
        // Normals all up, soundings spread over a plane.
        let mut h = Matrix6::zeros();
        for i in -5..=5 {
            for j in -5..=5 {
                let lever = Vector3::new(i as f64, j as f64, 0.0);
                let n = Vector3::z();
                let a = lever.cross(&n);
                let jv = Vector6::new(n.x, n.y, n.z, a.x, a.y, a.z);
                h += jv * jv.transpose();
            }
        }
        let (basis, free) = constrained_basis(&h, 4.0, 1e-3);
        assert_eq!(free.iter().map(|&i| AXES[i]).collect::<Vec<_>>(), ["x", "y", "yaw"]);
        assert_eq!(basis.ncols(), 3);
        let p = &basis * basis.transpose();
        let lateral = p * Vector6::new(1.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(lateral.norm() < 1e-9, "no lateral part survives: {lateral:?}");
    }
}
