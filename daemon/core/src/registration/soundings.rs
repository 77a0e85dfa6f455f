//! The soundings, prepared per call: shifted to their own origin, put in
//! spatial order and thinned per model level.

use super::model::PreparedModel;
use super::voxel::{self, VoxelGrid};
use super::{features, normals};
use crate::cloud::PointCloud;
use nalgebra::Vector3;

/// Soundings shifted to their own origin and downsampled per level.
pub(super) struct PreparedSoundings {
    pub(super) origin: [f64; 3],
    /// Every sounding, local.
    pub(super) all: Vec<[f32; 3]>,
    /// Capped voxel centroids per model level (same voxel sizes).
    pub(super) levels: Vec<Vec<[f32; 3]>>,
    /// Uncapped centroids at the second level's voxel (for the height map
    /// and the descriptors).
    pub(super) fine: Vec<[f32; 3]>,
}

/// At most `cap` of the points, at a fixed stride (all of them when `cap`
/// is 0).
pub(super) fn stride_cap(points: Vec<[f32; 3]>, cap: usize) -> Vec<[f32; 3]> {
    if points.len() <= cap || cap == 0 {
        return points;
    }
    let step = points.len() as f64 / cap as f64;
    (0..cap).filter_map(|i| points.get((i as f64 * step) as usize).copied()).collect()
}

/// Block of the soundings' spatial order, in voxels: a block's share of the
/// model's column index is a few kilobytes, so it stays in cache.
pub(super) const SORT_BLOCK_VOXELS: f32 = 8.0;

/// The soundings for [`register`](super::register), and their seabed's up direction (from
/// the normals of the second level, on the same footing as the model's).
pub(super) fn prepare_soundings(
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
