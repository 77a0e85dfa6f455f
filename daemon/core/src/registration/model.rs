//! The model, prepared once: the levels its searches and ICP run on, all
//! following from one number, its working resolution (`voxel`), itself
//! derived from the model's point spacing and extent.

use super::coarse::HeightMap;
use super::icp::Target;
use super::kdtree::{ColumnIndex, Tree};
use super::voxel::{self, VoxelGrid};
use super::{Params, RegistrationError, features, normals};
use crate::cloud::PointCloud;
use nalgebra::Vector3;
use serde::Serialize;
use std::sync::OnceLock;
use std::time::Instant;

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
    pub(super) fn target<'a>(&'a self, footprint: &'a HeightMap) -> Target<'a> {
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
pub(super) const FEATURE_RADIUS: f64 = 5.0;
/// Descriptors matched per cloud (matching costs their product).
pub(super) const MAX_KEYPOINTS: usize = 2500;
