//! Voxel grid: downsampling to one centroid per occupied voxel, keeping the
//! first and second moments so that normals and coarser levels come from the
//! raw points without a second pass over them.

use super::par;
use std::collections::{HashMap, HashSet};
use std::hash::{BuildHasherDefault, Hasher};

/// Integer voxel coordinates packed into one key.
pub type VoxelKey = u64;

/// A multiplicative hasher for voxel keys: the keys are already well spread
/// integers, and SipHash would cost more than the rest of the downsampling.
/// Maps are only looked up, never iterated, so the hash has no effect on output.
#[derive(Default, Clone, Copy)]
pub struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = (self.0 ^ *b as u64).wrapping_mul(0x100_0000_01b3);
        }
    }
    fn write_u64(&mut self, k: u64) {
        self.0 = (k ^ (k >> 29)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

pub type KeyBuild = BuildHasherDefault<KeyHasher>;
pub type KeyMap<V> = HashMap<VoxelKey, V, KeyBuild>;

const BIAS: i64 = 1 << 20;

/// Packs voxel coordinates (each within ±2^20 voxels of the local origin).
pub fn pack(ijk: [i32; 3]) -> VoxelKey {
    let f = |v: i32| ((v as i64 + BIAS).clamp(0, (1 << 21) - 1)) as u64;
    f(ijk[0]) | (f(ijk[1]) << 21) | (f(ijk[2]) << 42)
}

pub fn voxel_of(p: [f32; 3], size: f32) -> [i32; 3] {
    [0, 1, 2].map(|k| (p[k] / size).floor() as i32)
}

/// Moments of the points in one voxel, in f64 so sums over a million points stay exact enough.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Moments {
    pub count: u32,
    pub sum: [f64; 3],
    /// xx, xy, xz, yy, yz, zz
    pub sq: [f64; 6],
}

impl Moments {
    #[inline]
    pub fn add_point(&mut self, p: [f32; 3]) {
        let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
        self.count += 1;
        self.sum[0] += x;
        self.sum[1] += y;
        self.sum[2] += z;
        self.sq[0] += x * x;
        self.sq[1] += x * y;
        self.sq[2] += x * z;
        self.sq[3] += y * y;
        self.sq[4] += y * z;
        self.sq[5] += z * z;
    }

    #[inline]
    pub fn merge(&mut self, o: &Moments) {
        self.count += o.count;
        for k in 0..3 {
            self.sum[k] += o.sum[k];
        }
        for k in 0..6 {
            self.sq[k] += o.sq[k];
        }
    }

    pub fn centroid(&self) -> [f32; 3] {
        let n = self.count.max(1) as f64;
        self.sum.map(|s| (s / n) as f32)
    }

    /// Covariance (xx, xy, xz, yy, yz, zz) about the centroid.
    pub fn covariance(&self) -> [f64; 6] {
        let n = self.count.max(1) as f64;
        let m = self.sum.map(|s| s / n);
        [
            self.sq[0] / n - m[0] * m[0],
            self.sq[1] / n - m[0] * m[1],
            self.sq[2] / n - m[0] * m[2],
            self.sq[3] / n - m[1] * m[1],
            self.sq[4] / n - m[1] * m[2],
            self.sq[5] / n - m[2] * m[2],
        ]
    }
}

/// Points binned per chunk by [`VoxelGrid::from_points`].
pub const BIN_CHUNK: usize = 1 << 16;

/// One centroid per occupied voxel, in order of first occupation (deterministic).
#[derive(Debug, Clone, Default)]
pub struct VoxelGrid {
    pub size: f32,
    pub ijk: Vec<[i32; 3]>,
    pub moments: Vec<Moments>,
    pub index: KeyMap<u32>,
}

impl VoxelGrid {
    /// Bins `points` into voxels of `size` metres.
    ///
    /// Runs of [`BIN_CHUNK`] points are binned on their own (in parallel),
    /// then merged in order: the voxels keep the order in which the whole
    /// list first occupies them, and each voxel's moments are summed chunk
    /// by chunk, which depends on the chunk length only, not on the threads.
    pub fn from_points(points: &[[f32; 3]], size: f32) -> Self {
        let parts = par::map_chunks(points, BIN_CHUNK, |c| Self::bin(c, size));
        let mut parts = parts.into_iter();
        let Some(mut g) = parts.next() else { return VoxelGrid { size, ..Default::default() } };
        for part in parts {
            g.index.reserve(part.len());
            for (ijk, m) in part.ijk.iter().zip(&part.moments) {
                let slot = g.slot(*ijk);
                if let Some(gm) = g.moments.get_mut(slot) {
                    gm.merge(m);
                }
            }
        }
        g
    }

    fn bin(points: &[[f32; 3]], size: f32) -> Self {
        let mut g = VoxelGrid { size, ..Default::default() };
        g.index.reserve(points.len() / 4);
        for &p in points {
            let ijk = voxel_of(p, size);
            let slot = g.slot(ijk);
            if let Some(m) = g.moments.get_mut(slot) {
                m.add_point(p);
            }
        }
        g
    }

    fn slot(&mut self, ijk: [i32; 3]) -> usize {
        let next = self.ijk.len() as u32;
        let slot = *self.index.entry(pack(ijk)).or_insert(next);
        if slot == next {
            self.ijk.push(ijk);
            self.moments.push(Moments::default());
        }
        slot as usize
    }

    /// The grid at twice the voxel size, merged from this one's moments
    /// (exact: every voxel lies wholly inside one parent).
    pub fn coarsen(&self) -> Self {
        let mut g = VoxelGrid { size: self.size * 2.0, ..Default::default() };
        for (ijk, m) in self.ijk.iter().zip(&self.moments) {
            let parent = ijk.map(|v| v.div_euclid(2));
            let slot = g.slot(parent);
            if let Some(pm) = g.moments.get_mut(slot) {
                pm.merge(m);
            }
        }
        g
    }

    pub fn len(&self) -> usize {
        self.ijk.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ijk.is_empty()
    }

    pub fn centroids(&self) -> Vec<[f32; 3]> {
        self.moments.iter().map(Moments::centroid).collect()
    }

    pub fn get(&self, ijk: [i32; 3]) -> Option<&Moments> {
        self.index.get(&pack(ijk)).and_then(|&i| self.moments.get(i as usize))
    }
}

/// Mean spacing between neighbouring points of a surface sampled by `points`:
/// the occupied area (voxels at a coarse size × their face area) shared among
/// the points. Cheap, needs no tree, and independent of point order.
pub fn surface_spacing(points: &[[f32; 3]]) -> f32 {
    if points.len() < 2 {
        return 0.0;
    }
    let (lo, hi) = bounds(points);
    let diag = ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2) + (hi[2] - lo[2]).powi(2)).sqrt();
    let mut size = (diag / 100.0).max(1e-3);
    // Coarse voxels each holding many points: the occupied count estimates area.
    let mut spacing = 0.0;
    for _ in 0..4 {
        let area = occupied(points, size) as f32 * size * size;
        spacing = (area / points.len() as f32).sqrt();
        if spacing * 4.0 < size {
            break;
        }
        size *= 2.0;
    }
    spacing
}

/// Number of voxels of `size` that hold at least one point.
fn occupied(points: &[[f32; 3]], size: f32) -> usize {
    let mut keys: HashSet<VoxelKey, KeyBuild> = HashSet::default();
    for &p in points {
        keys.insert(pack(voxel_of(p, size)));
    }
    keys.len()
}

pub fn bounds(points: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// Sorts points along a Z-order (Morton) curve of horizontal blocks of
/// `block` metres, so that points close in the list are close on the
/// ground: successive nearest-neighbour lookups then hit the same few
/// cache lines of the model instead of jumping across the swath with every
/// beam. Stable, so the result depends only on the input.
pub fn spatial_order(points: &mut [[f32; 3]], block: f32) {
    if points.len() < 2 || block.is_nan() || block <= 0.0 {
        return;
    }
    let (lo, _) = bounds(points);
    let spread = |v: u32| {
        let mut x = v as u64 & 0xFFFF_FFFF;
        x = (x | (x << 16)) & 0x0000_FFFF_0000_FFFF;
        x = (x | (x << 8)) & 0x00FF_00FF_00FF_00FF;
        x = (x | (x << 4)) & 0x0F0F_0F0F_0F0F_0F0F;
        x = (x | (x << 2)) & 0x3333_3333_3333_3333;
        (x | (x << 1)) & 0x5555_5555_5555_5555
    };
    let keys: Vec<u64> = par::map_chunks(points, BIN_CHUNK, |run| {
        run.iter()
            .map(|p| {
                let ix = ((p[0] - lo[0]) / block).max(0.0) as u32;
                let iy = ((p[1] - lo[1]) / block).max(0.0) as u32;
                spread(ix) | (spread(iy) << 1)
            })
            .collect::<Vec<_>>()
    })
    .concat();
    let sorted: Vec<[f32; 3]> = if u32::try_from(keys.len()).is_ok() {
        let order = radix_order(&keys);
        order.iter().filter_map(|&i| points.get(i as usize).copied()).collect()
    } else {
        // Past 4 billion soundings the radix sort's u32 indices would wrap:
        // the same stable order from a plain sort.
        let mut order: Vec<usize> = (0..keys.len()).collect();
        order.sort_by_key(|&i| keys.get(i).copied().unwrap_or(0));
        order.iter().filter_map(|&i| points.get(i).copied()).collect()
    };
    points.copy_from_slice(&sorted);
}

/// Indices of `keys` in ascending key order, equal keys in index order (a
/// stable LSD radix sort, 16 bits a pass; passes whose digit is the same
/// for every key are skipped, so a survey's few-thousand blocks take two).
fn radix_order(keys: &[u64]) -> Vec<u32> {
    let mut order: Vec<u32> = (0..keys.len() as u32).collect();
    let mut next = vec![0u32; keys.len()];
    let key = |i: u32| keys.get(i as usize).copied().unwrap_or(0);
    for shift in [0u32, 16, 32, 48] {
        let digit = |i: u32| ((key(i) >> shift) & 0xFFFF) as usize;
        let mut count = vec![0usize; 1 << 16];
        for &i in &order {
            count[digit(i)] += 1;
        }
        if count.contains(&keys.len()) {
            continue;
        }
        let mut at = 0;
        for c in count.iter_mut() {
            let n = *c;
            *c = at;
            at += n;
        }
        for &i in &order {
            let d = digit(i);
            next[count[d]] = i;
            count[d] += 1;
        }
        std::mem::swap(&mut order, &mut next);
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radix_order_is_a_stable_sort() {
        let mut r = seafuse_sim::testscene::Rng::new(5);
        let keys: Vec<u64> = (0..50_000)
            .map(|_| (r.range(0.0, 3000.0) as u64) << (r.range(0.0, 3.0) as u64 * 20))
            .collect();
        let mut expected: Vec<u32> = (0..keys.len() as u32).collect();
        expected.sort_by_key(|&i| keys[i as usize]);
        assert_eq!(radix_order(&keys), expected);
    }

    #[test]
    fn chunked_binning_keeps_the_serial_voxel_order_and_moments() {
        let mut r = seafuse_sim::testscene::Rng::new(2);
        let pts: Vec<[f32; 3]> = (0..3 * BIN_CHUNK + 17)
            .map(|_| {
                [r.range(-4.0, 4.0) as f32, r.range(-4.0, 4.0) as f32, r.range(0.0, 0.01) as f32]
            })
            .collect();
        let chunked = VoxelGrid::from_points(&pts, 0.2);
        let serial = VoxelGrid::bin(&pts, 0.2);
        assert_eq!(chunked.ijk, serial.ijk);
        for (a, b) in chunked.moments.iter().zip(&serial.moments) {
            assert_eq!(a.count, b.count);
            for k in 0..3 {
                assert!((a.sum[k] - b.sum[k]).abs() < 1e-9 * (1.0 + b.sum[k].abs()));
            }
        }
        // Spacing from occupied voxels: 64 m² shared among the points.
        let s = surface_spacing(&pts);
        assert!((s - (64.0 / pts.len() as f32).sqrt()).abs() < 0.1 * s, "{s}");
    }
}
