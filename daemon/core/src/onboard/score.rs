//! Scoring an answer on the soundings it puts over the model: the
//! point-to-plane residual every figure here is measured with
//! ([`plane_utm`]), the one thinning rule ([`thinned`]), and the
//! registration's figures again under a candidate ([`rescored`]).

use crate::registration::{self, PreparedModel, metrics::Metrics};
use crate::transform::{apply_matrix as apply, inverse_or_identity as inverse};
use nalgebra::{Matrix3, Matrix4, Vector3};

/// Point `i` of a model level and its unit normal on the UTM grid
/// (`rot`: the placement's rotation, `origin`: the model's local origin):
/// the plane every point-to-plane residual here is measured against.
pub(super) fn plane_utm(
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

/// At most `cap` of `over`, evenly spread over it: the one thinning rule for
/// the cloud registered and the one rescored under a candidate.
pub(super) fn thinned(over: Vec<([f64; 3], f64)>, cap: usize) -> Vec<([f64; 3], f64)> {
    let cap = cap.max(1);
    if over.len() <= cap {
        return over;
    }
    let step = over.len() as f64 / cap as f64;
    (0..cap).filter_map(|i| over.get((i as f64 * step) as usize).copied()).collect()
}

/// The registration's figures again, on the soundings `over` (with their
/// ages) that `correction` puts over the model, with the registration's own
/// correspondence distance (so rescoring a rescored answer gives the same
/// figures).
pub(super) fn rescored(
    model: &PreparedModel,
    over: &[([f64; 3], f64)],
    placement: &Matrix4<f64>,
    correction: &Matrix4<f64>,
    registered: &Metrics,
) -> Metrics {
    let Some(level) = model.levels.first() else { return *registered };
    let to_model = inverse(placement);
    let rot = placement.fixed_view::<3, 3>(0, 0).into_owned();
    let o = Vector3::from(model.origin);
    let threshold = if registered.threshold.is_finite() && registered.threshold > 0.0 {
        registered.threshold
    } else {
        (3.0 * registered.inlier_rmse).max(level.voxel)
    };
    let footprint2 = (4.0 * level.voxel).powi(2) as f32;
    let (mut soundings, mut matched, mut ssr) = (0usize, 0usize, 0.0);
    let (mut overlapping, mut within_voxel, mut sum, mut sum2) = (0usize, 0usize, 0.0, 0.0);
    for (q, _) in over {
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
    Metrics {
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
