//! The coarse stage: hypotheses from the configured placement (the prior),
//! the gravity-aligned 4-DOF sweep of height-map correlations and the 6-DOF
//! global search of feature matches and RANSAC (whose hypotheses must beat
//! what chance alone finds), each verified.

use super::coarse::{self, HeightMap};
use super::fine::from_absolute;
use super::icp::Pose;
use super::model::{FEATURE_RADIUS, MAX_KEYPOINTS, PreparedModel};
use super::soundings::PreparedSoundings;
use super::verify::{Verified, confident, verify, verify_all};
use super::{CoarseMethod, Params, Proposer, Seconds, features, global};
use nalgebra::Vector3;
use std::time::Instant;

/// What the coarse stage found: every verified candidate, the search(es)
/// that ran, and the model's tilt against the soundings (degrees).
pub(super) struct CoarseStage {
    pub(super) verified: Vec<Verified>,
    pub(super) method: CoarseMethod,
    pub(super) tilt_deg: f64,
}

/// The coarse stage of [`register`](super::register): the prior, then the
/// searches `params.coarse` and the model's tilt call for, each candidate
/// verified. Adds the searches' own times to `seconds`.
pub(super) fn coarse_stage(
    model: &PreparedModel,
    sound: &PreparedSoundings,
    sound_up: Vector3<f64>,
    params: &Params,
    seconds: &mut Seconds,
) -> CoarseStage {
    // A yaw keeps each plane's angle to z, so a z-up model has the same
    // seabed inclination as the soundings; any other rotation shows here
    // (bar the rare tilt that happens to keep it, which the confidence test catches).
    let z = Vector3::z();
    let tilt = (plane_angle_deg(Vector3::from(model.up), z) - plane_angle_deg(sound_up, z)).abs();
    let z_up = tilt <= params.max_tilt_deg;
    let mut verified = Vec::new();
    if let Some(prior) = &params.prior {
        let pose = from_absolute(prior, model.origin, sound.origin);
        verified.extend(verify(model, sound, pose, Proposer::Prior, 1.0, params));
    }
    let mut ran = (false, false);
    if params.coarse == CoarseMethod::Gravity || (params.coarse == CoarseMethod::Auto && z_up) {
        let tg = Instant::now();
        verified.extend(gravity_candidates(model, sound, params));
        ran.0 = true;
        seconds.coarse_gravity = tg.elapsed().as_secs_f64();
    }
    let settled = confident(&verified, sound, params);
    if params.coarse == CoarseMethod::Global || (params.coarse == CoarseMethod::Auto && !settled) {
        let tg = Instant::now();
        let source = sounding_features(model, sound);
        verified.extend(global_candidates(model, sound, &source, model.features(), params));
        // The model's up comes from its shape (the side a wreck stands
        // proud of); with nothing proud of the seabed it can come out
        // flipped, and then no descriptor matches. The other sign costs one
        // more search, paid only when the first found nothing confident.
        if !confident(&verified, sound, params) {
            let flipped = model.features_flipped();
            verified.extend(
                global_candidates(model, sound, &source, flipped, params).into_iter().map(
                    |mut v| {
                        v.report.flipped_up = true;
                        v
                    },
                ),
            );
        }
        ran.1 = true;
        seconds.coarse_global = tg.elapsed().as_secs_f64();
    }
    let method = match ran {
        (true, true) => CoarseMethod::Auto,
        (false, true) => CoarseMethod::Global,
        _ => CoarseMethod::Gravity,
    };
    CoarseStage { verified, method, tilt_deg: tilt }
}

/// Angle (degrees) between two unit vectors taken as unsigned plane normals.
fn plane_angle_deg(a: Vector3<f64>, b: Vector3<f64>) -> f64 {
    a.dot(&b).abs().clamp(-1.0, 1.0).acos().to_degrees()
}

fn gravity_candidates(
    model: &PreparedModel,
    sound: &PreparedSoundings,
    params: &Params,
) -> Vec<Verified> {
    let c = model.coarse_cell;
    let sound_map = HeightMap::new(&sound.fine, 0.5 * c, 4.0 * c);
    let yaw_step = params
        .yaw_step_deg
        .map(f64::to_radians)
        .unwrap_or((0.7 * c / model.radius.max(c)).clamp(0.25f64.to_radians(), 5f64.to_radians()));
    let found = coarse::search(
        &model.heights,
        &sound_map,
        &coarse::SearchParams {
            yaw_step,
            candidates: params.candidates.max(1),
            yaw_separation: 4.0 * yaw_step,
        },
    );
    let starts: Vec<(Pose, f64)> =
        found.iter().map(|c| (Pose::from_yaw(c.yaw, c.translation), c.score)).collect();
    verify_all(model, sound, &starts, Proposer::Gravity, params)
}

/// The soundings' global-search descriptors. Soundings are georeferenced:
/// their up is gravity.
fn sounding_features(model: &PreparedModel, sound: &PreparedSoundings) -> features::FeatureCloud {
    let g = model.global_voxel;
    features::FeatureCloud::new(&sound.fine, g, FEATURE_RADIUS * g, Vector3::z(), MAX_KEYPOINTS)
}

fn global_candidates(
    model: &PreparedModel,
    sound: &PreparedSoundings,
    source: &features::FeatureCloud,
    target: &features::FeatureCloud,
    params: &Params,
) -> Vec<Verified> {
    let g = model.global_voxel;
    let ransac = global::RansacParams {
        iterations: params.global_iterations,
        seed: params.seed,
        inlier_distance: 1.5 * g,
        edge_ratio: 0.9,
        min_edge: 2.0 * g,
        estimate_scale: params.estimate_scale,
        max_scale: 1.25,
        hypotheses: params.candidates.max(1),
    };
    let found = global::ransac(source, target, &ransac);
    let total = source.keypoints.len().max(1) as f64;
    // A wrong placement still lands some matched pairs near their partners
    // by chance, and the best of many draws lands more: a hypothesis no
    // better than that is no evidence, and verifying it lets a short budget
    // answer wrong where it should find nothing.
    // Chance, per pair beyond the three that place it: its partner within
    // the inlier distance, out of where a wrong placement can put it, over
    // the model's surface or the soundings', the larger (one voxel face per
    // centroid). Pairs, not keypoints, are counted, and only the draws the
    // cheap tests kept: counted high, the figure refuses right answers and
    // leaves a wrong one to win.
    // A pose the wreck's own symmetry supports is no chance event; this
    // cannot catch it (the verification has to).
    let face = |points: usize, voxel: f64| points as f64 * voxel * voxel;
    let model_area = model.levels.first().map_or(0.0, |l| face(l.points.len(), l.voxel));
    let sound_area = model.levels.get(1).map_or(0.0, |l| face(sound.fine.len(), l.voxel));
    let area = model_area.max(sound_area).max(f64::MIN_POSITIVE);
    let per_pair = (std::f64::consts::PI * ransac.inlier_distance.powi(2) / area).min(1.0);
    let others = found.pairs.saturating_sub(global::SAMPLE) as f64;
    let ceiling = chance_ceiling(others * per_pair, found.scored);
    let starts: Vec<(Pose, f64)> = found
        .hypotheses
        .iter()
        .filter(|h| h.inliers >= global::SAMPLE.saturating_add(ceiling))
        .map(|h| (h.pose, h.inliers as f64 / total))
        .collect();
    verify_all(model, sound, &starts, Proposer::Global, params)
}

/// Chance that the best of `draws` random placements finds this many
/// coincidental inliers or more, at most.
const CHANCE_LEVEL: f64 = 0.01;

/// The fewest inliers, beyond a hypothesis's own sample, that the best of
/// `draws` random placements reaches with probability under
/// [`CHANCE_LEVEL`], when each reaches Poisson(`expected`) of them.
///
/// Summed from the far tail down in log space: `e^-λ` underflows past
/// λ ≈ 745 (a long, thin model or a coarse global voxel gets there), and
/// `1 − CDF` loses the small tail to cancellation long before that.
fn chance_ceiling(expected: f64, draws: usize) -> usize {
    let per_draw = CHANCE_LEVEL / draws.max(1) as f64;
    // No figure to beat is no evidence: nothing passes.
    if !expected.is_finite() {
        return usize::MAX;
    }
    let lambda = expected.max(0.0);
    if lambda == 0.0 {
        return 1;
    }
    // Beyond λ + 40√λ + 60 the Poisson tail is below e^-700 whatever λ.
    let top = (lambda + 40.0 * lambda.sqrt() + 60.0).ceil() as usize;
    let ln_lambda = lambda.ln();
    let mut ln_pmf = Vec::with_capacity(top + 1);
    let mut ln_p = -lambda;
    for m in 0..=top {
        ln_pmf.push(ln_p);
        ln_p += ln_lambda - ((m + 1) as f64).ln();
    }
    // P(X ≥ m) grows as m falls: the ceiling is the last m (coming down)
    // whose tail is still within the level.
    let mut tail = 0.0;
    for (m, lp) in ln_pmf.iter().enumerate().rev() {
        tail += lp.exp();
        if tail > per_draw {
            return m + 1;
        }
    }
    0
}

#[cfg(test)]
mod tests {
    use super::chance_ceiling;

    /// Direct `1 − CDF`, good while `e^-λ` and the tail are far from the
    /// limits of f64.
    fn direct(expected: f64, draws: usize) -> usize {
        let per_draw = super::CHANCE_LEVEL / draws as f64;
        let (mut pmf, mut tail) = ((-expected).exp(), 1.0);
        let mut m = 0;
        while tail > per_draw {
            tail -= pmf;
            m += 1;
            pmf *= expected / m as f64;
        }
        m
    }

    #[test]
    fn the_chance_ceiling_matches_the_poisson_tail_where_that_is_exact() {
        for lambda in [0.01, 0.5, 2.0, 7.5, 30.0, 100.0] {
            for draws in [1, 2_000, 60_000] {
                assert_eq!(
                    chance_ceiling(lambda, draws),
                    direct(lambda, draws),
                    "{lambda} {draws}"
                );
            }
        }
        assert_eq!(chance_ceiling(0.0, 60_000), 1);
    }

    #[test]
    fn the_chance_ceiling_rises_with_the_expected_count_and_never_overflows() {
        let mut last = 0;
        for k in 0..4_000 {
            let c = chance_ceiling(k as f64 * 0.5, 60_000);
            assert!(c >= last, "fell at λ {}: {c} < {last}", k as f64 * 0.5);
            assert!(c as f64 > k as f64 * 0.5, "at or below the mean at λ {}", k as f64 * 0.5);
            last = c;
        }
        // Past e^-λ's underflow (λ ≈ 745) it keeps rising, and stays finite.
        assert!(chance_ceiling(744.0, 60_000) > chance_ceiling(700.0, 60_000));
        assert!(chance_ceiling(1e6, 60_000) < 1_100_000);
        assert_eq!(chance_ceiling(f64::NAN, 10), usize::MAX);
    }
}
