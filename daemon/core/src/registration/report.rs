//! What a registration answers, and the last check before it does: how
//! many soundings over the model fit it.

use super::fine::to_absolute;
use super::icp::{Dof, IcpOutcome};
use super::metrics::{self, Metrics};
use super::model::PreparedModel;
use super::soundings::PreparedSoundings;
use super::{CoarseMethod, Params, RegistrationError};
use serde::Serialize;
use std::time::Instant;

/// Where a coarse hypothesis came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Proposer {
    Gravity,
    Global,
    /// `Params::prior` (the model's configured placement).
    Prior,
}

/// A coarse hypothesis and how it verified.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct CandidateReport {
    /// Which search proposed it.
    pub method: Proposer,
    pub yaw_deg: f64,
    /// Angle of the hypothesis' rotation away from a pure yaw (0 for the gravity search).
    pub tilt_deg: f64,
    pub translation: [f64; 3],
    /// Gravity: correlation peak relative to the best; global: share of feature matches that agree.
    pub correlation: f64,
    /// Soundings (one level finer than the coarsest) that fit after the coarse ICP.
    pub inliers: usize,
    /// Of those soundings, how many lie over the model.
    pub overlapping: usize,
    /// Proposed by the global search's retry with the model's up turned
    /// over (its first search had found nothing confident).
    pub flipped_up: bool,
}

#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Seconds {
    pub prepare_model: f64,
    pub prepare_soundings: f64,
    /// Both coarse searches and the verification of their candidates.
    pub coarse: f64,
    /// Of `coarse`: the gravity-aligned search, the global search (features + RANSAC).
    pub coarse_gravity: f64,
    pub coarse_global: f64,
    pub fine: f64,
    pub metrics: f64,
    pub total: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Registration {
    /// 4×4 row-major, maps absolute sounding coordinates into the model frame.
    pub transform: [[f64; 4]; 4],
    pub scale: f64,
    #[serde(flatten)]
    pub metrics: Metrics,
    pub converged: bool,
    /// Directions the geometry could not constrain (left at the coarse or initial value).
    pub degenerate: Vec<Dof>,
    /// Hessian eigenvalues over the largest, ascending.
    pub eigen_ratios: [f64; 6],
    pub iterations: usize,
    pub voxel: f64,
    /// The coarse search(es) that ran: `gravity`, `global`, or `auto` when both did.
    pub coarse_method: CoarseMethod,
    /// Difference between the seabed's inclination in the model frame and in
    /// the soundings', degrees (large: the model is not z-up).
    pub model_tilt_deg: f64,
    pub candidates: Vec<CandidateReport>,
    pub seconds: Seconds,
}

pub(super) fn finish(
    model: &PreparedModel,
    sound: &PreparedSoundings,
    fine: IcpOutcome,
    candidates: Vec<CandidateReport>,
    coarse: (CoarseMethod, f64),
    mut seconds: Seconds,
    params: &Params,
) -> Result<Registration, RegistrationError> {
    let t = Instant::now();
    let Some(level) = model.levels.first() else {
        return Err(RegistrationError::EmptyModel(0));
    };
    let sigma = if fine.sigma.is_finite() { fine.sigma } else { level.voxel };
    let threshold = (3.0 * sigma).max(level.voxel);
    let footprint = 4.0 * level.voxel;
    let metrics = metrics::evaluate(
        &sound.all,
        &level.target(&model.heights),
        &fine.pose,
        threshold,
        footprint,
        level.voxel,
    );
    seconds.metrics = t.elapsed().as_secs_f64();
    let min_overlap = params.min_overlap.min(sound.all.len() / 4).max(10);
    if metrics.overlapping < min_overlap
        || (metrics.within_voxel as f64) < params.min_fitness * metrics.overlapping as f64
    {
        // Judged at one voxel, not at the adaptive threshold, which widens as a bad fit gets worse.
        return Err(RegistrationError::NoOverlap {
            overlapping: metrics.overlapping,
            matched: metrics.within_voxel,
            threshold: level.voxel,
            min_overlap,
            min_fitness: params.min_fitness,
        });
    }
    seconds.total = seconds.prepare_soundings + seconds.coarse + seconds.fine + seconds.metrics;
    Ok(Registration {
        transform: to_absolute(&fine.pose, model.origin, sound.origin),
        scale: fine.pose.scale,
        metrics,
        converged: fine.converged,
        degenerate: fine.degenerate,
        eigen_ratios: fine.eigen_ratios,
        iterations: fine.iterations,
        voxel: model.voxel,
        coarse_method: coarse.0,
        model_tilt_deg: coarse.1,
        candidates,
        seconds,
    })
}
