//! The fine stage: ICP down the model's levels from a coarse answer (a cold
//! registration) or from the previous one (the on-board warm start), then a
//! polish on every sounding; and the pose's conversions to and from the
//! absolute transform callers see.

use super::Params;
use super::icp::{self, IcpOutcome, IcpParams, Pose, Schedule};
use super::model::PreparedModel;
use super::soundings::PreparedSoundings;
use nalgebra::{Matrix3, Vector3};

/// Runs ICP down the levels from `start_level` to the finest, then
/// polishes on every sounding.
pub(super) fn multires(
    model: &PreparedModel,
    sound: &PreparedSoundings,
    mut pose: Pose,
    start_level: usize,
    first_distance: f64,
    params: &Params,
) -> IcpOutcome {
    let mut last: Option<IcpOutcome> = None;
    let mut iterations = 0;
    for l in (0..=start_level.min(model.levels.len() - 1)).rev() {
        let (Some(level), Some(src)) = (model.levels.get(l), sound.levels.get(l)) else { continue };
        let max_distance = if l == start_level { first_distance } else { 3.0 * level.voxel };
        let p = IcpParams {
            max_iterations: if l == 0 { 20 } else { 12 },
            max_distance,
            min_distance: level.voxel,
            estimate_scale: params.estimate_scale,
            degenerate_ratio: params.degenerate_ratio,
        };
        let schedule = if l == 0 { Schedule::FINAL } else { Schedule::PASS };
        let out = icp::icp_scheduled(src, &level.target(&model.heights), pose, &p, &schedule);
        pose = out.pose;
        iterations += out.iterations;
        last = Some(out);
    }
    if let Some(out) = last.take() {
        let polished = polish(model, &sound.all, out, params, POLISH_FLOOR_VOXELS, 8);
        last = Some(settle(model, &sound.all, polished, params));
    }
    let mut out = last.unwrap_or(IcpOutcome {
        pose,
        iterations: 0,
        converged: false,
        max_distance: first_distance,
        sigma: f64::NAN,
        correspondences: 0,
        degenerate: Vec::new(),
        eigen_ratios: [0.0; 6],
    });
    out.iterations += iterations;
    out
}

/// The polish's correspondence distance floor, in voxels (see [`Schedule::POLISH`]).
const POLISH_FLOOR_VOXELS: f64 = 2.0;

/// The last few iterations on every sounding, from an answer converged on a
/// subset of them: the subset finds the basin cheaply, every sounding then
/// brings the full statistical weight of the survey (the rotation error
/// falls with the square root of the soundings used). Nothing is done
/// after a descent that did not run or found too few correspondences.
/// The returned `iterations` counts the polish only.
fn polish(
    model: &PreparedModel,
    all: &[[f32; 3]],
    from: IcpOutcome,
    params: &Params,
    floor_voxels: f64,
    max_iterations: usize,
) -> IcpOutcome {
    let Some(level) = model.levels.first() else { return from };
    if from.iterations == 0 || from.correspondences < 12 {
        return IcpOutcome { iterations: 0, ..from };
    }
    let p = IcpParams {
        max_iterations,
        max_distance: from.max_distance.max(floor_voxels * level.voxel),
        min_distance: floor_voxels * level.voxel,
        estimate_scale: params.estimate_scale,
        degenerate_ratio: params.degenerate_ratio,
    };
    let schedule = Schedule { prior_sigma: from.sigma, ..Schedule::POLISH };
    icp::icp_scheduled(all, &level.target(&model.heights), from.pose, &p, &schedule)
}

/// Iterations the settle may take to come to rest at [`Schedule::SETTLE`]'s
/// tight step; the on-board refine never settles.
const SETTLE_ITERATIONS: usize = 20;

/// A cold registration's last step (offline, or an on-board acquisition;
/// the warm refine stops at its polish): the translation alone at a tight kernel
/// on every sounding ([`Schedule::SETTLE`]), from the polished answer whose
/// rotation, degeneracy and eigenvalues it keeps.
fn settle(
    model: &PreparedModel,
    all: &[[f32; 3]],
    from: IcpOutcome,
    params: &Params,
) -> IcpOutcome {
    let Some(level) = model.levels.first() else { return from };
    if from.correspondences < 12 || !from.sigma.is_finite() {
        return from;
    }
    let p = IcpParams {
        max_iterations: SETTLE_ITERATIONS,
        max_distance: POLISH_FLOOR_VOXELS * level.voxel,
        min_distance: POLISH_FLOOR_VOXELS * level.voxel,
        estimate_scale: false,
        degenerate_ratio: params.degenerate_ratio,
    };
    let schedule = Schedule { prior_sigma: from.sigma, ..Schedule::SETTLE };
    let out = icp::icp_scheduled(all, &level.target(&model.heights), from.pose, &p, &schedule);
    // A settle that does not come to rest is no refinement (soundings a
    // rigid transform cannot fit, e.g. a survey bent by drift): keep the polish.
    if out.correspondences < 12 || !out.converged {
        return from;
    }
    IcpOutcome {
        iterations: from.iterations + out.iterations,
        degenerate: from.degenerate,
        eigen_ratios: from.eigen_ratios,
        ..out
    }
}

/// Iterations of the finest level on the subset. From a warm start it
/// converges within these or not at all: on noisy soundings a subset's
/// correspondences flicker and the steps never fall under the tolerance,
/// and more iterations there only delay the polish on every sounding,
/// which decides the answer anyway.
const WARM_FINE_ITERATIONS: usize = 10;

/// Iterations of the warm start's polish on every sounding. It starts
/// within a fraction of a voxel and either converges in a few iterations or
/// flickers between correspondences, where more iterations only lengthen
/// the slowest updates.
const WARM_POLISH_ITERATIONS: usize = 5;

/// The warm start's polish keeps the finest level's one-voxel floor. Its
/// soundings are a few seconds of one pass, still carrying the drift within
/// that span: at two voxels, soundings along the wreck's edges reach
/// centroids on the neighbouring face and pull the translation.
const WARM_POLISH_FLOOR_VOXELS: f64 = 1.0;

/// The warm start's descent from `pose`: `subset` settles at the second
/// level and then the finest, then `capped` (every sounding, up to the cap)
/// polishes from an answer already within a fraction of a voxel. `None`
/// when the model has no level to run on.
pub(super) fn warm_descent(
    model: &PreparedModel,
    subset: &[[f32; 3]],
    capped: &[[f32; 3]],
    mut pose: Pose,
    params: &Params,
) -> Option<IcpOutcome> {
    let mut iterations = 0;
    let mut last = None;
    for l in (0..model.levels.len().min(2)).rev() {
        let Some(level) = model.levels.get(l) else { continue };
        let p = IcpParams {
            max_iterations: if l == 0 { WARM_FINE_ITERATIONS } else { 12 },
            max_distance: 3.0 * level.voxel,
            min_distance: level.voxel,
            estimate_scale: params.estimate_scale,
            degenerate_ratio: params.degenerate_ratio,
        };
        let schedule = if l == 0 { Schedule::FINAL } else { Schedule::PASS };
        let out = icp::icp_scheduled(subset, &level.target(&model.heights), pose, &p, &schedule);
        pose = out.pose;
        iterations += out.iterations;
        last = Some(out);
    }
    let out = last?;
    let mut fine =
        polish(model, capped, out, params, WARM_POLISH_FLOOR_VOXELS, WARM_POLISH_ITERATIONS);
    fine.iterations += iterations;
    Some(fine)
}

/// The absolute transform (4×4 row-major, soundings → model) of a pose
/// between the two local origins.
pub(super) fn to_absolute(
    pose: &Pose,
    model_origin: [f64; 3],
    sounding_origin: [f64; 3],
) -> [[f64; 4]; 4] {
    let r = pose.rotation * pose.scale;
    let os = Vector3::from(sounding_origin);
    let t = pose.translation + Vector3::from(model_origin) - r * os;
    [
        [r[(0, 0)], r[(0, 1)], r[(0, 2)], t.x],
        [r[(1, 0)], r[(1, 1)], r[(1, 2)], t.y],
        [r[(2, 0)], r[(2, 1)], r[(2, 2)], t.z],
        [0.0, 0.0, 0.0, 1.0],
    ]
}

/// The pose between the two local origins of an absolute transform
/// ([`to_absolute`]'s inverse).
pub(super) fn from_absolute(
    m: &[[f64; 4]; 4],
    model_origin: [f64; 3],
    sounding_origin: [f64; 3],
) -> Pose {
    let r = Matrix3::from_fn(|i, j| m[i][j]);
    let scale = r.determinant().abs().cbrt().max(1e-9);
    let rotation = r / scale;
    let t = Vector3::new(m[0][3], m[1][3], m[2][3]);
    let translation = t + r * Vector3::from(sounding_origin) - Vector3::from(model_origin);
    Pose { rotation, translation, scale }
}
