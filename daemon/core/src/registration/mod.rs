//! Registration of soundings against the photogrammetry (PG) model: no
//! initial alignment, no tuning, deterministic.
//!
//! [`register`] finds a transform from nothing, [`refine`] warm-starts from
//! a previous answer (the on-board loop). Both are below, a few calls each:
//! prepare the soundings, propose and verify coarse candidates (cold only),
//! run ICP down the model's levels, measure the fit before answering.
//! Models are prepared once ([`PreparedModel::new`]). Every parameter
//! follows from one number, the model's working resolution (`voxel`),
//! itself derived from the model's point spacing and extent.
//!
//! The stages, in the order the data flows:
//! - `params`: the overrides ([`Params`]) and the errors;
//! - `model`: the [`PreparedModel`], its levels and height map;
//! - `soundings`: the soundings, shifted, ordered and thinned per level;
//! - `candidates`: the coarse stage, the prior and the two searches'
//!   hypotheses;
//! - `verify`: every hypothesis judged the same way, and the winner;
//! - `fine`: ICP down the levels, the polish on every sounding, the settle;
//! - `report`: the fit measured and judged, the [`Registration`].
//!
//! Their building blocks, one page per concern:
//! - [`voxel`]: voxel grid with moments (downsampling, coarser levels, spacing);
//! - [`normals`]: normals from the moments of each voxel's neighbourhood;
//! - [`kdtree`]: the nearest-neighbour index;
//! - [`coarse`]: gravity-aligned 4-DOF search, a full yaw sweep of
//!   height-map cross-correlations;
//! - [`features`], [`global`]: 6-DOF search for models that are not z-up,
//!   FPFH correspondences and RANSAC;
//! - [`icp`]: robust point-to-plane ICP with degeneracy-aware updates;
//! - [`metrics`]: fitness, inlier RMSE and the cloud-to-cloud measures.

pub mod coarse;
pub mod features;
mod fft;
pub mod global;
pub mod icp;
pub mod kdtree;
pub mod metrics;
pub mod normals;
pub mod par;
pub mod voxel;

mod candidates;
mod fine;
mod model;
mod params;
mod report;
mod soundings;
mod verify;

pub use model::{ModelLevel, PrepareSeconds, PreparedModel};
pub use params::{CoarseMethod, Params, RegistrationError};
pub use report::{CandidateReport, Proposer, Registration, Seconds};

use crate::cloud::PointCloud;
use candidates::coarse_stage;
use fine::{from_absolute, multires, warm_descent};
use nalgebra::Matrix3;
use report::finish;
use soundings::{PreparedSoundings, SORT_BLOCK_VOXELS, prepare_soundings, stride_cap};
use std::time::Instant;
use verify::best_of;

/// Registers soundings to the model with no initial alignment.
///
/// The coarse stage follows `params.coarse`. In `Auto`, the model counts as
/// z-up when its seabed plane and the soundings' lie within
/// `max_tilt_deg`; then the gravity-aligned 4-DOF search runs, and the
/// 6-DOF global search only if none of its candidates is confident (most
/// soundings over the model fit it). A model that is not z-up goes straight
/// to the global search. Every candidate, whichever search proposed it, is
/// verified the same way and the one most soundings fit wins.
pub fn register(
    model: &PreparedModel,
    soundings: &PointCloud,
    params: &Params,
) -> Result<Registration, RegistrationError> {
    if soundings.len() < 10 {
        return Err(RegistrationError::EmptySoundings(soundings.len()));
    }
    let mut seconds = Seconds { prepare_model: model.seconds, ..Default::default() };
    let t = Instant::now();
    let (sound, sound_up) = prepare_soundings(model, soundings, params.max_icp_points);
    seconds.prepare_soundings = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let coarse = coarse_stage(model, &sound, sound_up, params, &mut seconds);
    let Some(pose) = best_of(&coarse.verified).map(|b| b.pose) else {
        return Err(RegistrationError::NoCandidate);
    };
    let reports: Vec<CandidateReport> = coarse.verified.iter().map(|v| v.report).collect();
    seconds.coarse = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let top = model.levels.len() - 1;
    let start = top.saturating_sub(1);
    let first = model.levels.get(start).map(|l| 3.0 * l.voxel).unwrap_or(model.coarse_cell);
    let fine = multires(model, &sound, pose, start, first, params);
    seconds.fine = t.elapsed().as_secs_f64();
    finish(model, &sound, fine, reports, (coarse.method, coarse.tilt_deg), seconds, params)
}

/// Soundings per pass of the warm start before the last polish on all of them.
const WARM_SUBSET: usize = 5_000;

/// Re-registers from a previous answer (`initial`: absolute 4×4, row-major,
/// soundings → model frame): the on-board loop's update.
///
/// Uses only what [`PreparedModel`] holds (no per-call preparation of the
/// model) and touches the soundings as little as it can: a thinned subset
/// settles at the second level and then the finest, and every sounding
/// (up to `max_icp_points`) takes part only in the last iterations, from an
/// answer already within a fraction of a voxel.
pub fn refine(
    model: &PreparedModel,
    soundings: &PointCloud,
    initial: &[[f64; 4]; 4],
    params: &Params,
) -> Result<Registration, RegistrationError> {
    if soundings.len() < 10 {
        return Err(RegistrationError::EmptySoundings(soundings.len()));
    }
    let mut seconds = Seconds { prepare_model: model.seconds, ..Default::default() };
    let t = Instant::now();
    let origin = soundings.centre();
    let mut all = soundings.local_f32(origin);
    voxel::spatial_order(&mut all, SORT_BLOCK_VOXELS * model.voxel as f32);
    let capped = stride_cap(all.clone(), params.max_icp_points);
    let subset = stride_cap(capped.clone(), WARM_SUBSET);
    seconds.prepare_soundings = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let pose = from_absolute(initial, model.origin, origin);
    let Some(fine) = warm_descent(model, &subset, &capped, pose, params) else {
        return Err(RegistrationError::EmptyModel(0));
    };
    seconds.fine = t.elapsed().as_secs_f64();
    let sound = PreparedSoundings { origin, all, levels: Vec::new(), fine: Vec::new() };
    finish(model, &sound, fine, Vec::new(), (CoarseMethod::Auto, f64::NAN), seconds, params)
}

/// Applies a 4×4 row-major transform to an absolute point (the one rule,
/// [`crate::transform::apply`]).
pub use crate::transform::apply as transform_point;

/// Rotation angle (degrees) between the rotation parts of two transforms.
pub fn rotation_error_deg(a: &[[f64; 4]; 4], b: &[[f64; 4]; 4]) -> f64 {
    let ra = Matrix3::from_fn(|i, j| a[i][j]);
    let rb = Matrix3::from_fn(|i, j| b[i][j]);
    let sa = ra.determinant().abs().cbrt().max(1e-12);
    let sb = rb.determinant().abs().cbrt().max(1e-12);
    let d = (ra / sa) * (rb / sb).transpose();
    ((d.trace() - 1.0) * 0.5).clamp(-1.0, 1.0).acos().to_degrees()
}
