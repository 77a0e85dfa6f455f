//! One attempt's registration, before the gates: a warm refinement from
//! the prediction when it can be trusted, else a cold search of the model
//! (and, from an untrusted prediction, the checks that tell the two apart),
//! each answer refitted with the drift rate (`drift.rs`) and
//! scored on the soundings it puts over the model
//! (`score.rs`).

use super::{Attempt, Candidate, Tracker};
use crate::cloud::PointCloud;
use crate::onboard::drift::{self, DriftPrior, Over, deskewed, seconds_between};
use crate::onboard::gate::quality_problem;
use crate::onboard::score::{rescored, thinned};
use crate::onboard::update::{TrackState, UpdateKind};
use crate::registration::{self, Params, RegistrationError};
use crate::transform::{
    apply_matrix as apply, from_matrix, inverse_or_identity as inverse, to_matrix,
};
use nalgebra::{Matrix4, Vector3};

impl Tracker {
    /// The map's soundings, deskewed to `now` at `rate`, that `correction`
    /// puts over the model's footprint, each with its age (seconds, negative).
    pub(super) fn over_model(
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
        if self.model.levels.is_empty() {
            return *registered;
        }
        let over = thinned(
            self.over_model(placement, correction, rate, now),
            self.config.max_update_soundings,
        );
        rescored(&self.model, &over, placement, correction, registered)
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
    pub(super) fn register(
        &mut self,
        at: &Attempt,
        trusted: bool,
    ) -> Result<Candidate, RegistrationError> {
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
                        kind: UpdateKind::Refine,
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
            let p = inverse(&to_matrix(&reg.transform));
            self.centre = Some(apply(&p, &Vector3::from(self.model.origin)));
            self.placement = Some(p);
            self.anchored = true;
        }
        let correction = to_corrected(&reg, &self.placement);
        let c = Candidate {
            kind: UpdateKind::Acquire,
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
        let corrected = |reg: &registration::Registration, kind: UpdateKind| {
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
        let warm = refine_from(predicted).map(|r| corrected(&r, UpdateKind::Refine));
        // The prior puts the answer within 3σ of the prediction: when
        // refinements started at that distance either side, east and north,
        // all settle where the one from the prediction did, the data have
        // one answer there, whatever the start.
        if let Ok(w) = &warm
            && quality_problem(&self.config, &w.metrics).is_none()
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
        let cold = registration::register(&self.model, cloud, &params)
            .map(|r| corrected(&r, UpdateKind::Acquire));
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
            if quality_problem(&self.config, &c.metrics).is_none() {
                c.metrics.fitness
            } else {
                -1.0
            }
        };
        Ok(if score(&warm) >= score(&cold) { warm } else { cold })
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
    pub(super) fn prediction_trusted(&self, now: i64) -> bool {
        let reach = self.model.levels.get(1).or(self.model.levels.first()).map_or(0.0, |l| l.voxel);
        3.0 * self.prediction_sigma(now) <= 3.0 * reach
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
        let over = Over {
            model: &self.model,
            placement,
            cloud,
            ages,
            centre,
            inlier_rmse: c.metrics.inlier_rmse,
        };
        match drift::refit(&over, start, rate, &prior, self.config.degenerate_ratio) {
            Some(r) => Candidate {
                correction: r.correction,
                rate: Some(r.rate),
                information: Some(r.information),
                ..c
            },
            None => c,
        }
    }
}
