//! Every coarse hypothesis, whichever search proposed it, is judged the
//! same way: a rigid ICP at the coarsest level, then the soundings that fit
//! one level finer. The one most soundings fit wins.

use super::icp::{self, IcpParams, Pose};
use super::metrics;
use super::model::PreparedModel;
use super::par;
use super::soundings::PreparedSoundings;
use super::{CandidateReport, Params, Proposer};
use nalgebra::Vector3;

/// A coarse hypothesis after its ICP at the coarse level, judged one level finer.
pub(super) struct Verified {
    pub(super) pose: Pose,
    pub(super) report: CandidateReport,
}

impl Verified {
    /// The model area the fitting soundings cover, in soundings at scale
    /// one: their count times the scale squared. With a free scale, a
    /// shrunken placement crowds more soundings onto the model and finds
    /// some surface for them (the seabed fits anything); counted by the
    /// area they explain, it gains nothing. Equal to the count when rigid.
    fn support(&self) -> f64 {
        self.report.inliers as f64 * self.pose.scale * self.pose.scale
    }
}

/// The candidate with the most support, the first of equals.
pub(super) fn best_of(verified: &[Verified]) -> Option<&Verified> {
    let mut best: Option<&Verified> = None;
    for v in verified {
        if best.is_none_or(|b| v.support() > b.support()) {
            best = Some(v);
        }
    }
    best
}

pub(super) fn verify(
    model: &PreparedModel,
    sound: &PreparedSoundings,
    start: Pose,
    method: Proposer,
    correlation: f64,
    params: &Params,
) -> Option<Verified> {
    let top = model.levels.len() - 1;
    let (level, src) = (model.levels.get(top)?, sound.levels.get(top)?);
    let p = IcpParams {
        max_iterations: 20,
        max_distance: 2.0 * model.coarse_cell,
        min_distance: level.voxel,
        // Rigid here: with a free scale, a wrong placement can shrink until
        // it fits somewhere. Scale is estimated from the winner on.
        estimate_scale: false,
        degenerate_ratio: params.degenerate_ratio,
    };
    let out = icp::icp(src, &level.target(&model.heights), start, &p);
    // Judged one level finer, where a wrong yaw no longer hides in the voxel size.
    let (judge, judge_src) = match (model.levels.get(top - 1), sound.levels.get(top - 1)) {
        (Some(l), Some(s)) if top > 0 => (l, s),
        _ => (level, src),
    };
    let m = metrics::evaluate(
        judge_src,
        &judge.target(&model.heights),
        &out.pose,
        judge.voxel,
        4.0 * judge.voxel,
        judge.voxel,
    );
    let r = &start.rotation;
    Some(Verified {
        pose: out.pose,
        report: CandidateReport {
            method,
            yaw_deg: r[(1, 0)].atan2(r[(0, 0)]).to_degrees(),
            tilt_deg: r[(2, 2)].clamp(-1.0, 1.0).acos().to_degrees(),
            translation: start.translation.into(),
            correlation,
            inliers: m.correspondences,
            overlapping: m.overlapping,
            flipped_up: false,
        },
    })
}

/// Whether the best of the verified candidates is a confident answer:
/// enough soundings lie over the model, most of those fit it, and every
/// candidate that converged somewhere else fits clearly fewer (a seabed
/// fits almost any placement; only the wreck tells them apart).
pub(super) fn confident(verified: &[Verified], sound: &PreparedSoundings, params: &Params) -> bool {
    let Some(best) = best_of(verified) else { return false };
    let n = sound.levels.get(sound.levels.len().saturating_sub(2)).map_or(0, Vec::len);
    let r = &best.report;
    let fits =
        r.overlapping * 5 >= n && (r.inliers as f64) >= params.min_fitness * r.overlapping as f64;
    let centre = sound
        .fine
        .iter()
        .fold(Vector3::zeros(), |a, p| a + Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        / sound.fine.len().max(1) as f64;
    let at = |p: &Pose| p.rotation * centre * p.scale + p.translation;
    let unambiguous = verified.iter().all(|v| {
        let moved = (at(&v.pose) - at(&best.pose)).norm();
        let turned = (v.pose.rotation * best.pose.rotation.transpose()).trace();
        let same = moved < 0.5 && turned > 1.0 + 2.0 * 1f64.to_radians().cos();
        same || v.support() * AMBIGUITY_MARGIN <= best.support()
    });
    fits && unambiguous
}

/// The best candidate must fit this many times more soundings than any
/// that converged elsewhere to skip the global search.
const AMBIGUITY_MARGIN: f64 = 1.03;

/// [`verify`] on each start (pose, correlation), one candidate per task: each
/// check is small enough to run on one thread, and they are independent, so
/// the result is the serial one whatever the number of cores.
pub(super) fn verify_all(
    model: &PreparedModel,
    sound: &PreparedSoundings,
    starts: &[(Pose, f64)],
    method: Proposer,
    params: &Params,
) -> Vec<Verified> {
    par::map_chunks(starts, 1, |run| {
        run.iter()
            .filter_map(|(pose, score)| verify(model, sound, *pose, method, *score, params))
            .collect::<Vec<_>>()
    })
    .into_iter()
    .flatten()
    .collect()
}
