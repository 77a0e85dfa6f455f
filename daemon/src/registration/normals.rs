//! Surface normals from voxel moments: the covariance of the raw points in
//! each voxel and its 26 neighbours, smallest eigenvector. Using the moments
//! means the normal sees every raw point, not just the centroids.

use super::voxel::{Moments, VoxelGrid};
use nalgebra::{Matrix3, SymmetricEigen};

/// One normal (unit, pointing up where it can) and a planarity score per voxel.
#[derive(Debug, Clone, Default)]
pub struct Normals {
    pub normals: Vec<[f32; 3]>,
    /// λ_min / (λ_0 + λ_1 + λ_2): 0 for a perfect plane, 1/3 for isotropic scatter.
    pub curvature: Vec<f32>,
}

pub fn estimate(grid: &VoxelGrid) -> Normals {
    let mut out = Normals {
        normals: Vec::with_capacity(grid.len()),
        curvature: Vec::with_capacity(grid.len()),
    };
    for ijk in &grid.ijk {
        let mut m = Moments::default();
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(n) = grid.get([ijk[0] + dx, ijk[1] + dy, ijk[2] + dz]) {
                        m.merge(n);
                    }
                }
            }
        }
        let (n, c) = normal_of(&m);
        out.normals.push(n);
        out.curvature.push(c);
    }
    out
}

pub fn normal_of(m: &Moments) -> ([f32; 3], f32) {
    if m.count < 3 {
        return ([0.0, 0.0, 1.0], 1.0 / 3.0);
    }
    let c = m.covariance();
    let cov = Matrix3::new(c[0], c[1], c[2], c[1], c[3], c[4], c[2], c[4], c[5]);
    let eig = SymmetricEigen::new(cov);
    let mut imin = 0;
    for i in 1..3 {
        if eig.eigenvalues[i] < eig.eigenvalues[imin] {
            imin = i;
        }
    }
    let v = eig.eigenvectors.column(imin);
    let mut n = [v[0] as f32, v[1] as f32, v[2] as f32];
    // Orient up (towards the sonar and the camera): sign matters only for display.
    if n[2] < 0.0 {
        n = n.map(|x| -x);
    }
    let trace = eig.eigenvalues.sum();
    let curv = if trace > 0.0 { (eig.eigenvalues[imin] / trace) as f32 } else { 1.0 / 3.0 };
    (n, curv)
}
