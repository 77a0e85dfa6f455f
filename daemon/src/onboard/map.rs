//! The map of recent soundings: a voxel grid that keeps the first few
//! soundings of each voxel (as KISS-ICP does), so repeated passes do not pile
//! up, bounded twice: soundings leave after `max_age` of data time, and past
//! `max_voxels` the voxels touched longest ago go first.
//!
//! A `BTreeMap` keyed by voxel index keeps every output in one fixed order.

use std::collections::BTreeMap;

/// One sounding in the map: raw georeferenced position (easting, northing,
/// z up) and its ping time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapPoint {
    pub position: [f64; 3],
    pub time_utc_ns: i64,
}

#[derive(Debug, Clone)]
struct Voxel {
    points: Vec<MapPoint>,
    newest_ns: i64,
}

#[derive(Debug, Clone)]
pub struct VoxelMap {
    voxel: f64,
    points_per_voxel: usize,
    max_voxels: usize,
    max_age_ns: i64,
    voxels: BTreeMap<[i64; 3], Voxel>,
    points: usize,
    /// Soundings refused because their voxel was full.
    pub skipped_full: u64,
    /// Soundings and voxels that aged out or were evicted.
    pub aged_out: u64,
    pub evicted_voxels: u64,
}

impl VoxelMap {
    pub fn new(voxel: f64, points_per_voxel: usize, max_voxels: usize, max_age_s: f64) -> Self {
        VoxelMap {
            voxel: voxel.max(1e-3),
            points_per_voxel: points_per_voxel.max(1),
            max_voxels: max_voxels.max(1),
            max_age_ns: (max_age_s * 1e9) as i64,
            voxels: BTreeMap::new(),
            points: 0,
            skipped_full: 0,
            aged_out: 0,
            evicted_voxels: 0,
        }
    }

    fn key(&self, p: &[f64; 3]) -> Option<[i64; 3]> {
        let k = p.map(|x| (x / self.voxel).floor());
        // Absurd coordinates (NaN, far beyond the Earth) never reach the map.
        k.iter().all(|x| x.is_finite() && x.abs() < 1e15).then(|| k.map(|x| x as i64))
    }

    /// Adds one sounding; a full voxel keeps what it has.
    pub fn insert(&mut self, position: [f64; 3], time_utc_ns: i64) {
        let Some(key) = self.key(&position) else { return };
        let cap = self.points_per_voxel;
        let v = self
            .voxels
            .entry(key)
            .or_insert_with(|| Voxel { points: Vec::new(), newest_ns: i64::MIN });
        if v.points.len() >= cap {
            self.skipped_full += 1;
            return;
        }
        v.points.push(MapPoint { position, time_utc_ns });
        v.newest_ns = v.newest_ns.max(time_utc_ns);
        self.points += 1;
    }

    /// Drops soundings older than the age limit at data time `now_ns`, then
    /// the voxels touched longest ago until the voxel cap holds.
    pub fn prune(&mut self, now_ns: i64) {
        let oldest = now_ns.saturating_sub(self.max_age_ns);
        let mut removed = 0u64;
        self.voxels.retain(|_, v| {
            let before = v.points.len();
            v.points.retain(|p| p.time_utc_ns >= oldest);
            removed += (before - v.points.len()) as u64;
            !v.points.is_empty()
        });
        self.points -= removed as usize;
        self.aged_out += removed;
        if self.voxels.len() > self.max_voxels {
            let mut by_age: Vec<(i64, [i64; 3])> =
                self.voxels.iter().map(|(k, v)| (v.newest_ns, *k)).collect();
            by_age.sort_unstable();
            let excess = self.voxels.len() - self.max_voxels;
            for (_, k) in by_age.into_iter().take(excess) {
                if let Some(v) = self.voxels.remove(&k) {
                    self.points -= v.points.len();
                    self.evicted_voxels += 1;
                }
            }
        }
    }

    /// Every sounding, in voxel order.
    pub fn points(&self) -> impl Iterator<Item = &MapPoint> {
        self.voxels.values().flat_map(|v| v.points.iter())
    }

    pub fn len(&self) -> usize {
        self.points
    }

    pub fn is_empty(&self) -> bool {
        self.points == 0
    }

    pub fn voxels(&self) -> usize {
        self.voxels.len()
    }

    /// Approximate heap bytes held (for the memory figures).
    pub fn heap_bytes(&self) -> usize {
        let per_voxel = std::mem::size_of::<[i64; 3]>() + std::mem::size_of::<Voxel>() + 16;
        self.voxels.len() * per_voxel
            + self.voxels.values().map(|v| v.points.capacity()).sum::<usize>()
                * std::mem::size_of::<MapPoint>()
    }

    pub fn clear(&mut self) {
        self.voxels.clear();
        self.points = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_a_few_per_voxel_and_ages_out() {
        let mut m = VoxelMap::new(0.1, 2, 1000, 1.0);
        for i in 0..5 {
            m.insert([0.01 * i as f64, 0.0, 0.0], i);
        }
        assert_eq!(m.len(), 2);
        assert_eq!(m.skipped_full, 3);
        m.insert([5.0, 5.0, 5.0], 2_000_000_000);
        m.prune(2_000_000_000);
        assert_eq!(m.len(), 1, "the first two are over a second old");
        assert_eq!(m.aged_out, 2);
    }

    #[test]
    fn the_voxel_cap_evicts_the_oldest() {
        let mut m = VoxelMap::new(1.0, 1, 1000, 1e3);
        for i in 0..1500i64 {
            m.insert([i as f64, 0.0, 0.0], i);
        }
        m.prune(1500);
        assert_eq!(m.voxels(), 1000);
        assert!(m.points().all(|p| p.time_utc_ns >= 500));
        assert_eq!(m.evicted_voxels, 500);
    }

    #[test]
    fn nan_never_enters() {
        let mut m = VoxelMap::new(0.1, 2, 1000, 1.0);
        m.insert([f64::NAN, 0.0, 0.0], 0);
        m.insert([1e300, 0.0, 0.0], 0);
        assert!(m.is_empty());
    }
}
