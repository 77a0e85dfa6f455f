//! Local shape descriptors for the 6-DOF global search: Fast Point Feature
//! Histograms (Rusu et al. 2009, as Open3D computes them) on a voxelised
//! copy of each cloud, and their matching.
//!
//! Normals are oriented towards an "up" supplied by the caller (gravity for
//! soundings, the seabed side the wreck stands proud of for a model in an
//! arbitrary frame): FPFH angles change sign with the normals, so both
//! clouds must agree on which side of the surface is outside.

use super::normals;
use super::voxel::VoxelGrid;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use std::collections::HashMap;

pub const BINS: usize = 33;
pub type Fpfh = [f32; BINS];

/// A cloud downsampled for the global search, with oriented normals and descriptors.
#[derive(Debug, Clone, Default)]
pub struct FeatureCloud {
    pub voxel: f64,
    pub points: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
    /// Points worth matching (indices into `points`): the most curved,
    /// where descriptors are distinctive.
    pub keypoints: Vec<u32>,
    /// One descriptor per keypoint.
    pub features: Vec<Fpfh>,
}

impl FeatureCloud {
    /// Voxelises `points` at `voxel`, orients normals towards `up`, and
    /// describes each voxel's neighbourhood within `radius`.
    pub fn new(
        points: &[[f32; 3]],
        voxel: f64,
        radius: f64,
        up: Vector3<f64>,
        max_keypoints: usize,
    ) -> Self {
        let grid = VoxelGrid::from_points(points, voxel as f32);
        let n = normals::estimate(&grid);
        let centroids = grid.centroids();
        let normals: Vec<[f32; 3]> = n
            .normals
            .iter()
            .map(|v| {
                let d = v[0] as f64 * up.x + v[1] as f64 * up.y + v[2] as f64 * up.z;
                if d < 0.0 { v.map(|x| -x) } else { *v }
            })
            .collect();
        // Flat seabed looks the same everywhere and only dilutes the matches:
        // keep the more curved half, at most `max_keypoints`.
        let mut order: Vec<u32> = (0..centroids.len() as u32).collect();
        order.sort_by(|&a, &b| {
            let ca = n.curvature.get(a as usize).copied().unwrap_or(0.0);
            let cb = n.curvature.get(b as usize).copied().unwrap_or(0.0);
            cb.total_cmp(&ca).then(a.cmp(&b))
        });
        order.truncate((centroids.len() / 2).max(centroids.len().min(64)).min(max_keypoints));
        order.sort_unstable();
        let features = fpfh(&centroids, &normals, radius, &order);
        FeatureCloud { voxel, points: centroids, normals, features, keypoints: order }
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// The dominant plane through `points`: its unit normal, signed so that what
/// stands proud of the plane (a wreck on its seabed) is on the positive side,
/// and the angle's worth of confidence as the skewness of the heights.
/// `None` for fewer than ten points.
pub fn up_from_shape(points: &[[f32; 3]]) -> Option<(Vector3<f64>, f64)> {
    if points.len() < 10 {
        return None;
    }
    let n = points.len() as f64;
    let mut c = Vector3::zeros();
    for p in points {
        c += Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
    }
    c /= n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) - c;
        cov += d * d.transpose();
    }
    let eig = SymmetricEigen::new(cov / n);
    let mut imin = 0;
    for i in 1..3 {
        if eig.eigenvalues[i] < eig.eigenvalues[imin] {
            imin = i;
        }
    }
    let mut normal: Vector3<f64> = eig.eigenvectors.column(imin).into_owned();
    // Heights above the plane: a wreck on a seabed skews them positive.
    let (mut m2, mut m3) = (0.0, 0.0);
    for p in points {
        let h = normal.dot(&(Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) - c));
        m2 += h * h;
        m3 += h * h * h;
    }
    let (m2, m3) = (m2 / n, m3 / n);
    let skew = if m2 > 0.0 { m3 / m2.powf(1.5) } else { 0.0 };
    if skew < 0.0 {
        normal = -normal;
    }
    Some((normal, skew.abs()))
}

/// The mean surface normal, each normal first turned to the side of
/// `hint`: for a seabed survey, the direction the seabed faces. Less biased
/// by a tall wreck than the plane through all points, since the wreck's
/// sides cancel and its top faces up too.
pub fn up_from_normals(normals: &[[f32; 3]], hint: Vector3<f64>) -> Option<Vector3<f64>> {
    let mut sum = Vector3::zeros();
    for n in normals {
        let v = v3(n);
        sum += if v.dot(&hint) < 0.0 { -v } else { v };
    }
    let norm = sum.norm();
    (norm > 0.0).then(|| sum / norm)
}

/// Points binned in cubes of the search radius, for fixed-radius neighbours
/// in a fixed order (cell by cell, insertion order within a cell).
struct Buckets {
    cell: f64,
    map: HashMap<[i32; 3], Vec<u32>>,
}

impl Buckets {
    fn new(points: &[[f32; 3]], cell: f64) -> Self {
        let mut map: HashMap<[i32; 3], Vec<u32>> = HashMap::new();
        for (i, p) in points.iter().enumerate() {
            map.entry(Self::key(p, cell)).or_default().push(i as u32);
        }
        Buckets { cell, map }
    }

    fn key(p: &[f32; 3], cell: f64) -> [i32; 3] {
        p.map(|v| (v as f64 / cell).floor() as i32)
    }

    /// Indices and squared distances of points within `radius` of `points[i]`, itself excluded.
    fn within(&self, points: &[[f32; 3]], i: usize, out: &mut Vec<(u32, f32)>) {
        out.clear();
        let Some(p) = points.get(i) else { return };
        let k = Self::key(p, self.cell);
        let r2 = (self.cell * self.cell) as f32;
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let Some(list) = self.map.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) else {
                        continue;
                    };
                    for &j in list {
                        if j as usize == i {
                            continue;
                        }
                        let Some(q) = points.get(j as usize) else { continue };
                        let d2 =
                            (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2);
                        if d2 <= r2 && d2 > 0.0 {
                            out.push((j, d2));
                        }
                    }
                }
            }
        }
    }
}

/// The three angles and distance of a point pair in its Darboux frame, as
/// Open3D's `ComputePairFeatures` (the distance is unused by FPFH).
fn pair_features(
    p1: Vector3<f64>,
    n1: Vector3<f64>,
    p2: Vector3<f64>,
    n2: Vector3<f64>,
) -> [f64; 3] {
    let mut dp = p2 - p1;
    let f4 = dp.norm();
    if f4 == 0.0 {
        return [0.0; 3];
    }
    let (mut n1, mut n2) = (n1, n2);
    let a1 = n1.dot(&dp) / f4;
    let a2 = n2.dot(&dp) / f4;
    // acos is decreasing: the larger |cos| is the smaller angle.
    let f3 = if a1.abs() < a2.abs() {
        std::mem::swap(&mut n1, &mut n2);
        dp = -dp;
        -a2
    } else {
        a1
    };
    let v = dp.cross(&n1);
    let vn = v.norm();
    if vn == 0.0 {
        return [0.0; 3];
    }
    let v = v / vn;
    let w = n1.cross(&v);
    let f2 = v.dot(&n2);
    let f1 = w.dot(&n2).atan2(n1.dot(&n2));
    [f1, f2, f3]
}

fn bin(x: f64, lo: f64, hi: f64) -> usize {
    let b = (11.0 * (x - lo) / (hi - lo)).floor();
    if b.is_nan() { 0 } else { (b.max(0.0) as usize).min(10) }
}

fn v3(p: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

/// FPFH descriptors (33 bins, each 11-bin block summing to 100, twice:
/// own plus distance-weighted neighbours) of the points listed in `at`.
pub fn fpfh(points: &[[f32; 3]], normals: &[[f32; 3]], radius: f64, at: &[u32]) -> Vec<Fpfh> {
    let buckets = Buckets::new(points, radius);
    let mut scratch = Vec::new();
    let mut spfh = vec![[0.0f32; BINS]; points.len()];
    let pi = std::f64::consts::PI;
    for (i, h) in spfh.iter_mut().enumerate() {
        buckets.within(points, i, &mut scratch);
        let (Some(p), Some(n)) = (points.get(i), normals.get(i)) else { continue };
        if scratch.is_empty() {
            continue;
        }
        let inc = 100.0 / scratch.len() as f32;
        for &(j, _) in &scratch {
            let (Some(q), Some(m)) = (points.get(j as usize), normals.get(j as usize)) else {
                continue;
            };
            let f = pair_features(v3(p), v3(n), v3(q), v3(m));
            h[bin(f[0], -pi, pi)] += inc;
            h[11 + bin(f[1], -1.0, 1.0)] += inc;
            h[22 + bin(f[2], -1.0, 1.0)] += inc;
        }
    }
    let mut out = Vec::with_capacity(at.len());
    for &i in at {
        let i = i as usize;
        buckets.within(points, i, &mut scratch);
        let mut acc = [0.0f64; BINS];
        let mut sums = [0.0f64; 3];
        for &(j, d2) in &scratch {
            let Some(s) = spfh.get(j as usize) else { continue };
            let w = 1.0 / d2 as f64;
            for (k, v) in s.iter().enumerate() {
                let val = *v as f64 * w;
                acc[k] += val;
                sums[k / 11] += val;
            }
        }
        let own = spfh.get(i).copied().unwrap_or([0.0; BINS]);
        let mut o = [0.0f32; BINS];
        for k in 0..BINS {
            let s = sums[k / 11];
            let nb = if s > 0.0 { acc[k] * 100.0 / s } else { 0.0 };
            o[k] = (nb + own[k] as f64) as f32;
        }
        out.push(o);
    }
    out
}

/// Squared distance of two descriptors, in eight lanes so it vectorises
/// (the lane order is fixed, so the sum is the same on every run).
#[inline]
fn dist2(a: &Fpfh, b: &Fpfh) -> f32 {
    let mut acc = [0.0f32; 8];
    for k in 0..4 {
        for (l, slot) in acc.iter_mut().enumerate() {
            let d = a[k * 8 + l] - b[k * 8 + l];
            *slot += d * d;
        }
    }
    let d = a[32] - b[32];
    acc.iter().sum::<f32>() + d * d
}

/// Feature-space correspondences (source index, target index): mutual
/// nearest neighbours, or one-way nearest when too few are mutual.
///
/// Exhaustive: in 33 dimensions a k-d tree prunes almost nothing, and one
/// pass over all pairs gives both directions at once.
pub fn correspond(source: &[Fpfh], target: &[Fpfh], min_mutual: usize) -> Vec<(u32, u32)> {
    if source.is_empty() || target.is_empty() {
        return Vec::new();
    }
    let mut forward = vec![(f32::INFINITY, 0u32); source.len()];
    let mut backward = vec![(f32::INFINITY, 0u32); target.len()];
    for (i, f) in source.iter().enumerate() {
        let mut best = (f32::INFINITY, 0u32);
        for ((j, g), back) in target.iter().enumerate().zip(backward.iter_mut()) {
            let d = dist2(f, g);
            if d < best.0 {
                best = (d, j as u32);
            }
            if d < back.0 {
                *back = (d, i as u32);
            }
        }
        if let Some(slot) = forward.get_mut(i) {
            *slot = best;
        }
    }
    let mutual: Vec<(u32, u32)> = forward
        .iter()
        .enumerate()
        .filter(|&(i, &(_, j))| backward.get(j as usize).map(|b| b.1) == Some(i as u32))
        .map(|(i, &(_, j))| (i as u32, j))
        .collect();
    if mutual.len() >= min_mutual {
        mutual
    } else {
        forward.iter().enumerate().map(|(i, &(_, j))| (i as u32, j)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bumpy(n: usize) -> Vec<[f32; 3]> {
        let mut out = Vec::new();
        for iy in 0..n {
            for ix in 0..n {
                let (x, y) = (ix as f32 * 0.1, iy as f32 * 0.1);
                let z = 0.3 * (x * 1.3).sin() * (y * 0.9).cos()
                    + if (x - 2.0).abs() < 0.5 && (y - 2.0).abs() < 0.5 { 0.6 } else { 0.0 };
                out.push([x, y, z]);
            }
        }
        out
    }

    #[test]
    fn descriptors_do_not_change_under_rotation() {
        let pts = bumpy(50);
        let up = Vector3::z();
        let a = FeatureCloud::new(&pts, 0.2, 1.0, up, usize::MAX);
        // 90° about z, then a shift of whole voxels (float rounding may still move a few points).
        let rot: Vec<[f32; 3]> = pts.iter().map(|p| [-p[1] + 10.0, p[0], p[2]]).collect();
        let b = FeatureCloud::new(&rot, 0.2, 1.0, up, usize::MAX);
        // Match every descriptor of a to its nearest in b: most land on the same voxel.
        let pairs = correspond(&a.features, &b.features, 0);
        let good = pairs
            .iter()
            .filter(|&&(i, j)| {
                let p = a.points[a.keypoints[i as usize] as usize];
                let q = b.points[b.keypoints[j as usize] as usize];
                ((-p[1] + 10.0 - q[0]).powi(2) + (p[0] - q[1]).powi(2)).sqrt() < 0.3
            })
            .count();
        assert!(good * 2 > pairs.len(), "{good} of {}", pairs.len());
        for f in &a.features {
            let s: f32 = f[..11].iter().sum();
            assert!(s == 0.0 || (s - 200.0).abs() < 0.1 || (s - 100.0).abs() < 0.1, "{s}");
        }
    }

    #[test]
    fn up_points_to_the_side_the_wreck_stands_on() {
        let pts = bumpy(60);
        let (up, _) = up_from_shape(&pts).unwrap();
        assert!(up.z > 0.9, "{up:?}");
        let flipped: Vec<[f32; 3]> = pts.iter().map(|p| [p[0], -p[1], -p[2]]).collect();
        let (down, _) = up_from_shape(&flipped).unwrap();
        assert!(down.z < -0.9, "{down:?}");
    }
}
