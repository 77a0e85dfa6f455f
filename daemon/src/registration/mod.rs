//! Registration of soundings against the photogrammetry (PG) model: no
//! initial alignment, no tuning, deterministic.
//!
//! One page per concern, in the order the data flows:
//! - [`voxel`]: voxel grid with moments (downsampling, coarser levels, spacing);
//! - [`normals`]: normals from the moments of each voxel's neighbourhood;
//! - [`kdtree`]: the nearest-neighbour index;
//! - [`coarse`]: gravity-aligned 4-DOF search, a full yaw sweep of
//!   height-map cross-correlations;
//! - [`features`], [`global`]: 6-DOF search for models that are not z-up,
//!   FPFH correspondences and RANSAC;
//! - [`icp`]: robust point-to-plane ICP with degeneracy-aware updates;
//! - [`metrics`]: fitness, inlier RMSE and the cloud-to-cloud measures.
//!
//! Every parameter follows from one number, the model's working resolution
//! (`voxel`), itself derived from the model's point spacing and extent.
//! Models are prepared once ([`PreparedModel::new`]); [`register`] finds a
//! transform from nothing, [`refine`] warm-starts from a previous answer
//! (the on-board loop).

pub mod coarse;
pub mod features;
mod fft;
pub mod global;
pub mod icp;
pub mod kdtree;
pub mod metrics;
pub mod normals;
pub(crate) mod par;
pub mod testscene;
pub mod voxel;

use crate::cloud::PointCloud;
use coarse::HeightMap;
use icp::{Dof, IcpParams, Pose, Schedule, Target};
use kdtree::{ColumnIndex, Tree};
use metrics::Metrics;
use nalgebra::{Matrix3, Vector3};
use serde::Serialize;
use std::sync::OnceLock;
use std::time::Instant;
use voxel::VoxelGrid;

/// Which coarse search runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CoarseMethod {
    /// Gravity-aligned 4-DOF search when the model looks z-up; the 6-DOF
    /// global search when it does not, or when the 4-DOF answer is not confident.
    #[default]
    Auto,
    /// Only the gravity-aligned 4-DOF search (x, y, z, yaw).
    Gravity,
    /// Only the 6-DOF global search (FPFH + RANSAC).
    Global,
}

impl std::str::FromStr for CoarseMethod {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "auto" => Ok(CoarseMethod::Auto),
            "gravity" => Ok(CoarseMethod::Gravity),
            "global" => Ok(CoarseMethod::Global),
            other => Err(format!("{other:?}: expected auto, gravity or global")),
        }
    }
}

/// Overrides; `Default` derives everything from the data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Fine working resolution, metres (default: 2 × model spacing, at least diagonal / 500).
    pub voxel: Option<f64>,
    /// Coarse search height-map cell, metres (default: model diagonal / 48, at least 4 voxels).
    pub coarse_cell: Option<f64>,
    /// Yaw sweep step, degrees (default: what the cell size resolves at the model's radius).
    pub yaw_step_deg: Option<f64>,
    /// Coarse hypotheses verified by ICP.
    pub candidates: usize,
    /// Estimate a scale factor (PG models of uncertain scale).
    pub estimate_scale: bool,
    /// Least fraction of soundings over the model that lie within one voxel of its surface.
    pub min_fitness: f64,
    /// Least number of soundings over the model.
    pub min_overlap: usize,
    /// Soundings used per ICP level (a fixed-stride subset of the voxel centroids).
    pub max_icp_points: usize,
    /// Hessian eigenvalue ratio below which a direction is reported unconstrained.
    pub degenerate_ratio: f64,
    /// Which coarse search runs.
    pub coarse: CoarseMethod,
    /// Difference between the seabed's inclination in the model and in the
    /// soundings above which the model is taken as not z-up (Auto goes
    /// straight to the global search).
    pub max_tilt_deg: f64,
    /// Global search voxel, metres (default: model horizontal diagonal / 100, at least 2 fine voxels).
    pub global_voxel: Option<f64>,
    /// RANSAC triples drawn by the global search.
    pub global_iterations: usize,
    /// Seed of the global search's sampler.
    pub seed: u64,
    /// An approximate answer (absolute 4×4 row-major, soundings → model),
    /// e.g. from the model's configured placement: verified beside the
    /// search's own candidates, so a wrong one costs nothing.
    pub prior: Option<[[f64; 4]; 4]>,
}

impl Params {
    /// The settings of a `[registration]` config section.
    pub fn from_config(c: &seafuse_config::RegistrationConfig) -> Self {
        Params {
            voxel: c.voxel_m,
            coarse_cell: c.coarse_cell_m,
            yaw_step_deg: c.yaw_step_deg,
            estimate_scale: c.estimate_scale,
            min_fitness: c.min_fitness,
            min_overlap: c.min_overlap,
            degenerate_ratio: c.degenerate_ratio,
            coarse: match c.coarse {
                seafuse_config::CoarseSearch::Auto => CoarseMethod::Auto,
                seafuse_config::CoarseSearch::Gravity => CoarseMethod::Gravity,
                seafuse_config::CoarseSearch::Global => CoarseMethod::Global,
            },
            max_tilt_deg: c.max_tilt_deg,
            global_voxel: c.global_voxel_m,
            global_iterations: c.global_iterations,
            seed: c.seed,
            prior: c.placement.map(|p| p.world_to_model()),
            ..Params::default()
        }
    }
}

impl Default for Params {
    fn default() -> Self {
        Params {
            voxel: None,
            coarse_cell: None,
            yaw_step_deg: None,
            candidates: 6,
            estimate_scale: false,
            min_fitness: 0.7,
            min_overlap: 200,
            max_icp_points: 30_000,
            degenerate_ratio: 1e-4,
            coarse: CoarseMethod::Auto,
            max_tilt_deg: 5.0,
            global_voxel: None,
            global_iterations: 60_000,
            seed: 0x05EA_F05E,
            prior: None,
        }
    }
}

#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum RegistrationError {
    #[error("the model has too few points ({0})")]
    EmptyModel(usize),
    #[error("too few soundings ({0})")]
    EmptySoundings(usize),
    #[error("the coarse search found no placement where soundings and model overlap")]
    NoCandidate,
    #[error(
        "soundings do not match the model: {overlapping} soundings over the model, {matched} of them within {threshold:.3} m (need {min_overlap} over it and a fraction of {min_fitness})"
    )]
    NoOverlap {
        overlapping: usize,
        matched: usize,
        threshold: f64,
        min_overlap: usize,
        min_fitness: f64,
    },
}

/// One resolution of the model: centroids, normals, tree.
#[derive(Debug)]
pub struct ModelLevel {
    pub voxel: f64,
    pub points: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
    pub tree: Tree,
    pub columns: ColumnIndex,
}

impl ModelLevel {
    fn target<'a>(&'a self, footprint: &'a HeightMap) -> Target<'a> {
        Target {
            points: &self.points,
            normals: &self.normals,
            tree: &self.tree,
            columns: Some(&self.columns),
            footprint: Some(footprint),
        }
    }
}

/// The model, prepared once: local origin, levels fine to coarse, height map.
#[derive(Debug)]
pub struct PreparedModel {
    /// Absolute coordinates of the local origin.
    pub origin: [f64; 3],
    pub points: usize,
    /// Estimated spacing of the model's points, metres.
    pub spacing: f64,
    /// Fine working resolution, metres.
    pub voxel: f64,
    /// `levels[0]` is the finest (voxel), each next twice as coarse.
    pub levels: Vec<ModelLevel>,
    pub heights: HeightMap,
    pub coarse_cell: f64,
    /// Radius of the model's horizontal footprint about its centre, metres.
    pub radius: f64,
    /// Normal of the model's seabed plane, on the side the wreck stands
    /// proud of (model frame); `[0, 0, 1]` for a z-up model.
    pub up: [f64; 3],
    /// Voxel of the global search, metres.
    pub global_voxel: f64,
    pub seconds: f64,
    /// Of `seconds`, per stage.
    pub stages: PrepareSeconds,
    /// Descriptors for the global search, computed the first time it runs.
    features: OnceLock<features::FeatureCloud>,
    /// The same with normals turned the other way, for a model whose `up`
    /// came out flipped (nothing stands proud of its seabed).
    features_flipped: OnceLock<features::FeatureCloud>,
}

const LEVELS: usize = 3;

type Points = Vec<[f32; 3]>;

/// Where [`PreparedModel::new`] spends its time, seconds.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct PrepareSeconds {
    /// Shifting to the local origin, to f32.
    pub local: f64,
    /// Point spacing and extent (what every parameter follows from).
    pub spacing: f64,
    /// Binning into the fine voxels and merging into the coarser levels.
    pub voxel: f64,
    /// Normals, all levels.
    pub normals: f64,
    /// k-d trees and column indexes, all levels.
    pub index: f64,
    /// The coarse search's height map.
    pub heights: f64,
    /// The seabed's up direction.
    pub up: f64,
}

impl PreparedModel {
    pub fn new(cloud: &PointCloud, params: &Params) -> Result<Self, RegistrationError> {
        let start = Instant::now();
        let mut stages = PrepareSeconds::default();
        let lap = |t: &mut Instant| {
            let s = t.elapsed().as_secs_f64();
            *t = Instant::now();
            s
        };
        let mut t = Instant::now();
        if cloud.len() < 10 {
            return Err(RegistrationError::EmptyModel(cloud.len()));
        }
        let origin = cloud.centre();
        let local = cloud.local_f32(origin);
        stages.local = lap(&mut t);
        let spacing = voxel::surface_spacing(&local) as f64;
        let (lo, hi) = voxel::bounds(&local);
        let diag = ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2) + (hi[2] - lo[2]).powi(2))
            .sqrt() as f64;
        let diag_xy = ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2)).sqrt() as f64;
        let v = params.voxel.unwrap_or((2.0 * spacing).max(diag / 500.0)).max(1e-3);
        stages.spacing = lap(&mut t);
        let mut grid = VoxelGrid::from_points(&local, v as f32);
        stages.voxel = lap(&mut t);
        // Centroids and normals per level, fine to coarse.
        let mut raw: Vec<(f64, Points, Points)> = Vec::with_capacity(LEVELS);
        for l in 0..LEVELS {
            if l > 0 {
                grid = grid.coarsen();
                stages.voxel += lap(&mut t);
            }
            let n = normals::estimate(&grid);
            stages.normals += lap(&mut t);
            raw.push((grid.size as f64, grid.centroids(), n.normals));
        }
        let coarse_cell = params.coarse_cell.unwrap_or((diag_xy / 48.0).max(4.0 * v));
        // The k-d trees are built on a thread of their own while this one
        // builds the column indexes, the height map and the up direction:
        // each is a serial pass, and none needs another.
        let (trees, columns, heights, up, (t_heights, t_up)) = std::thread::scope(|s| {
            let trees = s.spawn(|| raw.iter().map(|(_, p, _)| Tree::new(p)).collect::<Vec<_>>());
            let columns: Vec<ColumnIndex> =
                raw.iter().map(|(size, p, _)| ColumnIndex::new(p, *size as f32)).collect();
            let mut t = Instant::now();
            let fine = raw.first().map(|l| l.1.as_slice()).unwrap_or(&[]);
            let heights = HeightMap::new(fine, coarse_cell, 4.0 * coarse_cell);
            let t_heights = lap(&mut t);
            let up = raw
                .get(1)
                .or(raw.first())
                .and_then(|(_, points, normals)| {
                    let (hint, _) = features::up_from_shape(points)?;
                    features::up_from_normals(normals, hint)
                })
                .unwrap_or(Vector3::z());
            let t_up = lap(&mut t);
            let trees = trees.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            (trees, columns, heights, up, (t_heights, t_up))
        });
        stages.heights = t_heights;
        stages.up = t_up;
        stages.index = lap(&mut t) - t_heights - t_up;
        let levels: Vec<ModelLevel> = raw
            .into_iter()
            .zip(trees)
            .zip(columns)
            .map(|(((voxel, points, normals), tree), columns)| ModelLevel {
                voxel,
                points,
                normals,
                tree,
                columns,
            })
            .collect();
        let global_voxel = params.global_voxel.unwrap_or((diag_xy / 100.0).max(2.0 * v));
        Ok(PreparedModel {
            origin,
            points: cloud.len(),
            spacing,
            voxel: v,
            levels,
            heights,
            coarse_cell,
            radius: 0.5 * diag_xy,
            up: up.into(),
            global_voxel,
            seconds: start.elapsed().as_secs_f64(),
            stages,
            features: OnceLock::new(),
            features_flipped: OnceLock::new(),
        })
    }

    /// The model's global-search descriptors (computed once, then shared).
    pub fn features(&self) -> &features::FeatureCloud {
        self.features.get_or_init(|| self.describe(Vector3::from(self.up)))
    }

    /// The descriptors with the model's up taken the other way.
    pub fn features_flipped(&self) -> &features::FeatureCloud {
        self.features_flipped.get_or_init(|| self.describe(-Vector3::from(self.up)))
    }

    fn describe(&self, up: Vector3<f64>) -> features::FeatureCloud {
        let fine = self.levels.first().map(|l| l.points.as_slice()).unwrap_or(&[]);
        features::FeatureCloud::new(
            fine,
            self.global_voxel,
            FEATURE_RADIUS * self.global_voxel,
            up,
            MAX_KEYPOINTS,
        )
    }
}

/// FPFH radius in global voxels (Open3D's recipe: 5).
const FEATURE_RADIUS: f64 = 5.0;
/// Descriptors matched per cloud (matching costs their product).
const MAX_KEYPOINTS: usize = 2500;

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

/// Soundings shifted to their own origin and downsampled per level.
struct PreparedSoundings {
    origin: [f64; 3],
    /// Every sounding, local.
    all: Vec<[f32; 3]>,
    /// Capped voxel centroids per model level (same voxel sizes).
    levels: Vec<Vec<[f32; 3]>>,
    /// Uncapped centroids at the second level's voxel (for the height map
    /// and the descriptors).
    fine: Vec<[f32; 3]>,
}

fn stride_cap(points: Vec<[f32; 3]>, cap: usize) -> Vec<[f32; 3]> {
    if points.len() <= cap || cap == 0 {
        return points;
    }
    let step = points.len() as f64 / cap as f64;
    (0..cap).filter_map(|i| points.get((i as f64 * step) as usize).copied()).collect()
}

/// Block of the soundings' spatial order, in voxels: a block's share of the
/// model's column index is a few kilobytes, so it stays in cache.
const SORT_BLOCK_VOXELS: f32 = 8.0;

/// The soundings for [`register`], and their seabed's up direction (from
/// the normals of the second level, on the same footing as the model's).
fn prepare_soundings(
    model: &PreparedModel,
    soundings: &PointCloud,
    cap: usize,
) -> (PreparedSoundings, Vector3<f64>) {
    let origin = soundings.centre();
    let mut all = soundings.local_f32(origin);
    voxel::spatial_order(&mut all, SORT_BLOCK_VOXELS * model.voxel as f32);
    // The finest level matches raw soundings: centroids of noisy soundings
    // in voxels smaller than the noise are biased towards the voxel
    // centres, raw soundings are not. So binning starts at the second
    // level (a quarter of the voxels to hash, and what the searches and
    // the up direction need).
    let mut levels = Vec::with_capacity(model.levels.len());
    levels.push(stride_cap(all.clone(), cap));
    let mut grid = VoxelGrid::from_points(&all, (2.0 * model.voxel) as f32);
    let fine = grid.centroids();
    let up = features::up_from_normals(&normals::estimate(&grid).normals, Vector3::z())
        .unwrap_or(Vector3::z());
    for l in 1..model.levels.len() {
        if l > 1 {
            grid = grid.coarsen();
        }
        levels.push(stride_cap(grid.centroids(), cap));
    }
    (PreparedSoundings { origin, all, levels, fine }, up)
}

fn to_absolute(pose: &Pose, model_origin: [f64; 3], sounding_origin: [f64; 3]) -> [[f64; 4]; 4] {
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

fn from_absolute(m: &[[f64; 4]; 4], model_origin: [f64; 3], sounding_origin: [f64; 3]) -> Pose {
    let r = Matrix3::from_fn(|i, j| m[i][j]);
    let scale = r.determinant().abs().cbrt().max(1e-9);
    let rotation = r / scale;
    let t = Vector3::new(m[0][3], m[1][3], m[2][3]);
    let translation = t + r * Vector3::from(sounding_origin) - Vector3::from(model_origin);
    Pose { rotation, translation, scale }
}

/// Runs ICP down the levels from `start_level` to the finest, then
/// polishes on every sounding.
fn multires(
    model: &PreparedModel,
    sound: &PreparedSoundings,
    mut pose: Pose,
    start_level: usize,
    first_distance: f64,
    params: &Params,
) -> icp::IcpOutcome {
    let mut last: Option<icp::IcpOutcome> = None;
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
    let mut out = last.unwrap_or(icp::IcpOutcome {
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
/// falls with the square root of the soundings used). `used` is the size
/// of the subset; nothing is done when it was already every sounding.
/// The returned `iterations` counts the polish only.
fn polish(
    model: &PreparedModel,
    all: &[[f32; 3]],
    from: icp::IcpOutcome,
    params: &Params,
    floor_voxels: f64,
    max_iterations: usize,
) -> icp::IcpOutcome {
    let Some(level) = model.levels.first() else { return from };
    if from.iterations == 0 || from.correspondences < 12 {
        return icp::IcpOutcome { iterations: 0, ..from };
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
    from: icp::IcpOutcome,
    params: &Params,
) -> icp::IcpOutcome {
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
    icp::IcpOutcome {
        iterations: from.iterations + out.iterations,
        degenerate: from.degenerate,
        eigen_ratios: from.eigen_ratios,
        ..out
    }
}

fn finish(
    model: &PreparedModel,
    sound: &PreparedSoundings,
    fine: icp::IcpOutcome,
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

/// A coarse hypothesis after its ICP at the coarse level, judged one level finer.
struct Verified {
    pose: Pose,
    report: CandidateReport,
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
fn best_of(verified: &[Verified]) -> Option<&Verified> {
    let mut best: Option<&Verified> = None;
    for v in verified {
        if best.is_none_or(|b| v.support() > b.support()) {
            best = Some(v);
        }
    }
    best
}

fn verify(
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
fn confident(verified: &[Verified], sound: &PreparedSoundings, params: &Params) -> bool {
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

/// [`verify`] on each start (pose, correlation), one candidate per task: each
/// check is small enough to run on one thread, and they are independent, so
/// the result is the serial one whatever the number of cores.
fn verify_all(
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
    // better than that is no evidence, and verifying it let a short budget
    // answer wrong (a flipped Pit scene at 2,000 draws came out 144° off
    // from 4 of about 2,500 pairs) where it should find nothing.
    // Chance, per pair beyond the three that place it: its partner within
    // the inlier distance, out of where a wrong placement can put it, over
    // the model's surface or the soundings', the larger (one voxel face per
    // centroid). Pairs, not keypoints, are counted, and only the draws the
    // cheap tests kept: counted high, the figure refused the right answer
    // of a 2-hour mission's first acquisition, and a wrong one was taken.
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
    // A yaw keeps each plane's angle to z, so a z-up model has the same
    // seabed inclination as the soundings; any other rotation shows here
    // (bar the rare tilt that happens to keep it, which the confidence test catches).
    let z = Vector3::z();
    let tilt = (plane_angle_deg(Vector3::from(model.up), z) - plane_angle_deg(sound_up, z)).abs();
    let z_up = tilt <= params.max_tilt_deg;
    let mut verified = Vec::new();
    if let Some(prior) = &params.prior {
        let pose = from_absolute(prior, model.origin, sound.origin);
        verified.extend(verify(model, &sound, pose, Proposer::Prior, 1.0, params));
    }
    let mut ran = (false, false);
    if params.coarse == CoarseMethod::Gravity || (params.coarse == CoarseMethod::Auto && z_up) {
        let tg = Instant::now();
        verified.extend(gravity_candidates(model, &sound, params));
        ran.0 = true;
        seconds.coarse_gravity = tg.elapsed().as_secs_f64();
    }
    let settled = confident(&verified, &sound, params);
    if params.coarse == CoarseMethod::Global || (params.coarse == CoarseMethod::Auto && !settled) {
        let tg = Instant::now();
        let source = sounding_features(model, &sound);
        verified.extend(global_candidates(model, &sound, &source, model.features(), params));
        // The model's up comes from its shape (the side a wreck stands
        // proud of); with nothing proud of the seabed it can come out
        // flipped, and then no descriptor matches. The other sign costs one
        // more search, paid only when the first found nothing confident.
        if !confident(&verified, &sound, params) {
            let flipped = model.features_flipped();
            verified.extend(
                global_candidates(model, &sound, &source, flipped, params).into_iter().map(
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
    let Some(pose) = best_of(&verified).map(|b| b.pose) else {
        return Err(RegistrationError::NoCandidate);
    };
    let reports: Vec<CandidateReport> = verified.iter().map(|v| v.report).collect();
    seconds.coarse = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let top = model.levels.len() - 1;
    let start = top.saturating_sub(1);
    let first = model.levels.get(start).map(|l| 3.0 * l.voxel).unwrap_or(model.coarse_cell);
    let fine = multires(model, &sound, pose, start, first, params);
    seconds.fine = t.elapsed().as_secs_f64();
    finish(model, &sound, fine, reports, (method, tilt), seconds, params)
}

/// Soundings per pass of the warm start before the last polish on all of them.
const WARM_SUBSET: usize = 5_000;

/// Iterations of the finest level on the subset. From a warm start it
/// converges in 5-9 or not at all: on noisy soundings a 5,000 subset's
/// correspondences flicker and the steps never fall under the tolerance, so
/// a third of the bench's updates spent 20 iterations there (their worst
/// case) for the polish on every sounding to decide the answer anyway.
const WARM_FINE_ITERATIONS: usize = 10;

/// Iterations of the warm start's polish on every sounding. It starts
/// within a fraction of a voxel and either converges in 3-6 iterations or
/// flickers between correspondences; the iterations past 5 were the worst
/// updates' last fifth of their time.
const WARM_POLISH_ITERATIONS: usize = 5;

/// The warm start's polish keeps the finest level's one-voxel floor. Its
/// soundings are a few seconds of one pass, still carrying the drift within
/// that span: at two voxels, soundings along the wreck's edges reach
/// centroids on the neighbouring face and pull the translation (on-board
/// nominal test, wreck median 5.2 cm at two voxels, 2.2 cm at one; the
/// two-voxel floor was the regression regfine's merge brought).
const WARM_POLISH_FLOOR_VOXELS: f64 = 1.0;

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
    let mut pose = from_absolute(initial, model.origin, origin);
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
        let out = icp::icp_scheduled(&subset, &level.target(&model.heights), pose, &p, &schedule);
        pose = out.pose;
        iterations += out.iterations;
        last = Some(out);
    }
    let Some(out) = last else { return Err(RegistrationError::EmptyModel(0)) };
    let mut fine =
        polish(model, &capped, out, params, WARM_POLISH_FLOOR_VOXELS, WARM_POLISH_ITERATIONS);
    fine.iterations += iterations;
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

#[cfg(test)]
mod chance_tests {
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
