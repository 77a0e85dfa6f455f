//! Surface normals from voxel moments: the covariance of the raw points in
//! each voxel and its 26 neighbours, smallest eigenvector. Using the moments
//! means the normal sees every raw point, not just the centroids.

use super::par;
use super::voxel::{Moments, VoxelGrid, pack};
use nalgebra::{Matrix3, SymmetricEigen};

/// One normal (unit, pointing up where it can) and a planarity score per voxel.
#[derive(Debug, Clone, Default)]
pub struct Normals {
    pub normals: Vec<[f32; 3]>,
    /// λ_min / (λ_0 + λ_1 + λ_2): 0 for a perfect plane, 1/3 for isotropic scatter.
    pub curvature: Vec<f32>,
}

/// Voxels per parallel chunk (each voxel's normal is independent of the others').
const CHUNK: usize = 4096;

/// Key offsets of the nine rows (dz outer, dy inner) of a voxel's 3 × 3 × 3
/// neighbourhood; a row's three voxels are consecutive keys.
const ROWS: [i64; 9] = {
    let mut r = [0i64; 9];
    let mut i = 0;
    while i < 9 {
        let (dy, dz) = ((i % 3) as i64 - 1, (i / 3) as i64 - 1);
        r[i] = (dy << 21) + (dz << 42);
        i += 1;
    }
    r
};

/// Normals of every voxel of `grid`, in its order.
///
/// The neighbourhoods are gathered by a sweep over the voxels sorted by key
/// rather than by 27 hash lookups each: in key order, each of the nine
/// neighbouring rows starts at or after where it started for the previous
/// voxel, so nine cursors that only move forward find them all. The
/// moments merge in the same order as a dz, dy, dx loop would, so the
/// result does not depend on how they were found.
pub fn estimate(grid: &VoxelGrid) -> Normals {
    let mut order: Vec<(u64, u32)> =
        grid.ijk.iter().enumerate().map(|(i, ijk)| (pack(*ijk), i as u32)).collect();
    order.sort_unstable();
    let parts = par::map_chunks(&order, CHUNK, |chunk| sweep(grid, &order, chunk));
    let mut out = Normals {
        normals: vec![[0.0, 0.0, 1.0]; grid.len()],
        curvature: vec![1.0 / 3.0; grid.len()],
    };
    for (&(_, i), (n, c)) in order.iter().zip(parts.into_iter().flatten()) {
        if let (Some(on), Some(oc)) =
            (out.normals.get_mut(i as usize), out.curvature.get_mut(i as usize))
        {
            *on = n;
            *oc = c;
        }
    }
    out
}

/// Normal and curvature of each voxel of `chunk`, a run of `order` (all
/// voxels by key).
fn sweep(grid: &VoxelGrid, order: &[(u64, u32)], chunk: &[(u64, u32)]) -> Vec<([f32; 3], f32)> {
    let Some(&(first, _)) = chunk.first() else { return Vec::new() };
    let lower = |key: u64, row: i64| (key as i64 + row - 1).max(0) as u64;
    let mut cursor = ROWS.map(|row| order.partition_point(|&(k, _)| k < lower(first, row)));
    let mut out = Vec::with_capacity(chunk.len());
    for &(key, slot) in chunk {
        let Some(&[x, y, z]) = grid.ijk.get(slot as usize) else { continue };
        let mut m = Moments::default();
        for (r, (&row, at)) in ROWS.iter().zip(cursor.iter_mut()).enumerate() {
            let lo = lower(key, row);
            while order.get(*at).is_some_and(|&(k, _)| k < lo) {
                *at += 1;
            }
            let (ny, nz) = (y + (r % 3) as i32 - 1, z + (r / 3) as i32 - 1);
            let hi = (key as i64 + row + 1).max(0) as u64;
            for &(k, s) in order.get(*at..).unwrap_or(&[]) {
                if k > hi {
                    break;
                }
                // Keys clamp at the edge of their range; coordinates do not.
                match grid.ijk.get(s as usize) {
                    Some(&[nx, yy, zz]) if yy == ny && zz == nz && (nx - x).abs() <= 1 => {
                        if let Some(n) = grid.moments.get(s as usize) {
                            m.merge(n);
                        }
                    }
                    _ => {}
                }
            }
        }
        out.push(normal_of(&m));
    }
    out
}

/// Normal (unit, z ≥ 0) and curvature of the points whose moments are `m`.
pub fn normal_of(m: &Moments) -> ([f32; 3], f32) {
    if m.count < 3 {
        return ([0.0, 0.0, 1.0], 1.0 / 3.0);
    }
    let c = m.covariance();
    let (v, lambda, trace) = smallest_eigen(&c).unwrap_or_else(|| by_iteration(&c));
    let mut n = v.map(|x| x as f32);
    // Orient up (towards the sonar and the camera): sign matters only for display.
    if n[2] < 0.0 {
        n = n.map(|x| -x);
    }
    let curv = if trace > 0.0 { (lambda / trace) as f32 } else { 1.0 / 3.0 };
    (n, curv)
}

/// Smallest eigenvalue of the symmetric 3 × 3 matrix `c` (xx, xy, xz, yy,
/// yz, zz) in closed form (the trigonometric solution of the
/// characteristic cubic), its eigenvector as the largest cross product of
/// two rows of `c − λI`, and the trace. A normal needs only this pair, and
/// the closed form costs a fraction of an iterative decomposition.
/// `None` where the pair is ill-conditioned (the two smallest eigenvalues
/// nearly equal, as along a line, or a diagonal matrix): the caller falls
/// back to the iterative decomposition there.
fn smallest_eigen(c: &[f64; 6]) -> Option<([f64; 3], f64, f64)> {
    let [xx, xy, xz, yy, yz, zz] = *c;
    let scale = c.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    let [a00, a01, a02, a11, a12, a22] = [xx, xy, xz, yy, yz, zz].map(|v| v / scale);
    let off = a01 * a01 + a02 * a02 + a12 * a12;
    if off < 1e-24 {
        return None;
    }
    let q = (a00 + a11 + a22) / 3.0;
    let (b00, b11, b22) = (a00 - q, a11 - q, a22 - q);
    let p = ((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * off) / 6.0).sqrt();
    if p.is_nan() || p <= 0.0 {
        return None;
    }
    let det = b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
        + a02 * (a01 * a12 - b11 * a02);
    let half = (0.5 * det / (p * p * p)).clamp(-1.0, 1.0);
    let angle = half.acos() / 3.0;
    // The three roots are q + 2p cos(angle + 2πk/3); k = 1 is the smallest.
    let lambda = q + 2.0 * p * (angle + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    let rows = [[a00 - lambda, a01, a02], [a01, a11 - lambda, a12], [a02, a12, a22 - lambda]];
    let cross = |u: &[f64; 3], v: &[f64; 3]| {
        [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
    };
    let norm2 = |v: &[f64; 3]| v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    let [r0, r1, r2] = &rows;
    let mut best = cross(r0, r1);
    for v in [cross(r0, r2), cross(r1, r2)] {
        if norm2(&v) > norm2(&best) {
            best = v;
        }
    }
    let n2 = norm2(&best);
    // Rows of norm ~p span the plane orthogonal to the eigenvector; their
    // cross product shrinks with the gap to the next eigenvalue. Below this
    // the direction is not resolved to single precision.
    if n2.is_nan() || n2 <= 1e-8 * p.powi(4) {
        return None;
    }
    let inv = n2.sqrt().recip();
    Some((best.map(|x| x * inv), lambda.max(0.0) * scale, 3.0 * q * scale))
}

/// The iterative decomposition, for the matrices [`smallest_eigen`] declines.
fn by_iteration(c: &[f64; 6]) -> ([f64; 3], f64, f64) {
    let cov = Matrix3::new(c[0], c[1], c[2], c[1], c[3], c[4], c[2], c[4], c[5]);
    let eig = SymmetricEigen::new(cov);
    let mut imin = 0;
    for i in 1..3 {
        if eig.eigenvalues[i] < eig.eigenvalues[imin] {
            imin = i;
        }
    }
    let v = eig.eigenvectors.column(imin);
    ([v[0], v[1], v[2]], eig.eigenvalues[imin], eig.eigenvalues.sum())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The plain definition: 27 lookups per voxel, merged dz, dy, dx.
    fn by_lookup(grid: &VoxelGrid) -> Vec<([f32; 3], f32)> {
        grid.ijk
            .iter()
            .map(|ijk| {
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
                normal_of(&m)
            })
            .collect()
    }

    #[test]
    fn the_closed_form_agrees_with_the_iterative_decomposition() {
        let mut r = seafuse_sim::testscene::Rng::new(5);
        let mut closed = 0;
        for i in 0..5000 {
            // Planes of every orientation and flatness, lines, blobs, and
            // a few exactly diagonal matrices.
            let mut m = Moments::default();
            let (a, b) = (r.range(0.0, 6.3), r.range(-1.6, 1.6));
            let u = [a.cos() * b.cos(), a.sin() * b.cos(), b.sin()];
            let w = [-a.sin(), a.cos(), 0.0];
            let (su, sw, sn) = match i % 4 {
                0 => (1.0, 1.0, r.range(1e-4, 0.3)),
                1 => (1.0, r.range(1e-3, 0.02), r.range(1e-3, 0.02)),
                2 => (1.0, r.range(0.3, 1.0), r.range(0.3, 1.0)),
                _ => (1.0, 0.5, 0.1),
            };
            let nrm =
                [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]];
            for _ in 0..50 {
                let (s, t, h) = (r.range(-su, su), r.range(-sw, sw), r.range(-sn, sn));
                let p: [f32; 3] = [0, 1, 2].map(|k| {
                    if i % 4 == 3 {
                        [s, t, h][k] as f32 + 3.0
                    } else {
                        (5.0 + s * u[k] + t * w[k] + h * nrm[k]) as f32
                    }
                });
                m.add_point(p);
            }
            let c = m.covariance();
            let (vi, li, ti) = by_iteration(&c);
            let Some((vc, lc, tc)) = smallest_eigen(&c) else { continue };
            closed += 1;
            let dot = (vi[0] * vc[0] + vi[1] * vc[1] + vi[2] * vc[2]).abs();
            assert!(dot > 1.0 - 1e-9, "case {i}: {vi:?} vs {vc:?}");
            assert!((li - lc).abs() <= 1e-9 * ti, "case {i}: {li} vs {lc}");
            assert!((ti - tc).abs() <= 1e-12 * ti, "case {i}: {ti} vs {tc}");
        }
        // Only lines and near-repeated roots go the iterative way.
        assert!(closed > 3500, "{closed}");
    }

    #[test]
    fn the_sweep_equals_the_lookups_bit_for_bit() {
        let mut r = seafuse_sim::testscene::Rng::new(11);
        // A rough surface with a wall, across negative and positive voxel coordinates.
        let pts: Vec<[f32; 3]> = (0..40_000)
            .map(|i| {
                let (x, y) = (r.range(-3.0, 3.0) as f32, r.range(-2.0, 2.0) as f32);
                let z = if i % 5 == 0 { r.range(-1.0, 1.0) as f32 } else { 0.1 * (x * 2.0).sin() };
                let x = if i % 5 == 0 { 0.5 } else { x };
                [x, y, z + 0.01 * r.range(-1.0, 1.0) as f32]
            })
            .collect();
        let grid = VoxelGrid::from_points(&pts, 0.05);
        assert!(grid.len() > 2 * CHUNK, "several chunks: {}", grid.len());
        let got = estimate(&grid);
        let want = by_lookup(&grid);
        assert_eq!(got.normals.len(), want.len());
        for (i, (n, c)) in want.iter().enumerate() {
            assert_eq!(got.normals[i].map(f32::to_bits), n.map(f32::to_bits), "voxel {i}");
            assert_eq!(got.curvature[i].to_bits(), c.to_bits(), "voxel {i}");
        }
    }
}
