//! What a caller can set: every override of what [`PreparedModel`](super::PreparedModel)
//! and [`register`](super::register) derive from the data, and the errors they report.

use serde::Serialize;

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
