//! The map of recent soundings: a voxel grid that keeps the first few
//! soundings of each voxel (as KISS-ICP does), so repeated passes do not pile
//! up, bounded twice: soundings leave after `max_age` of data time, and past
//! `max_voxels` the voxels touched longest ago go first.
//!
//! Every voxel owns a fixed slot of `points_per_voxel` soundings in one flat
//! array, so an update inserts 20,000 soundings and prunes the map without
//! allocating or walking a tree (the `BTreeMap` of one `Vec` per voxel it
//! replaced took a quarter of an update's time). A hash index finds a
//! voxel's slot and is never iterated: the soundings come out in slot order,
//! which depends on the data alone, so every output keeps one fixed order.

use std::collections::HashMap;
use std::collections::hash_map::Entry;
use std::hash::{BuildHasherDefault, Hasher};

/// A multiply-rotate hash of the voxel index: SipHash's resistance to chosen
/// keys buys nothing for soundings, and it was half the map's time.
#[derive(Default)]
struct VoxelHasher(u64);

impl Hasher for VoxelHasher {
    fn write(&mut self, bytes: &[u8]) {
        for c in bytes.chunks(8) {
            let mut w = [0u8; 8];
            if let Some(w) = w.get_mut(..c.len()) {
                w.copy_from_slice(c);
            }
            self.write_u64(u64::from_le_bytes(w));
        }
    }

    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(26) ^ x).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }

    fn write_usize(&mut self, x: usize) {
        self.write_u64(x as u64);
    }

    fn finish(&self) -> u64 {
        // The table takes its buckets from the low bits and its tags from the
        // top seven: fold the well-mixed high half into both.
        self.0 ^ (self.0 >> 29)
    }
}

/// One sounding in the map: raw georeferenced position (easting, northing,
/// z up) and its ping time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapPoint {
    pub position: [f64; 3],
    pub time_utc_ns: i64,
}

#[derive(Debug, Clone, Copy)]
struct Slot {
    key: [i64; 3],
    /// Soundings held (0: the slot is free).
    len: usize,
    newest_ns: i64,
}

#[derive(Debug, Clone)]
pub struct VoxelMap {
    voxel: f64,
    points_per_voxel: usize,
    max_voxels: usize,
    max_age_ns: i64,
    /// Voxel → its slot. Looked up only, never iterated.
    index: HashMap<[i64; 3], usize, BuildHasherDefault<VoxelHasher>>,
    slots: Vec<Slot>,
    /// `points_per_voxel` entries per slot, the first `len` of them held.
    store: Vec<MapPoint>,
    /// Slots emptied by the pruning, reused last-freed first.
    free: Vec<usize>,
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
            index: HashMap::default(),
            slots: Vec::new(),
            store: Vec::new(),
            free: Vec::new(),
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
        // One probe of the index per sounding: a new voxel's slot goes in
        // where the lookup found it missing.
        let slot = match self.index.entry(key) {
            Entry::Occupied(e) => *e.get(),
            Entry::Vacant(e) => {
                let fresh = Slot { key, len: 0, newest_ns: i64::MIN };
                let s = match self.free.pop() {
                    Some(s) => s,
                    None => {
                        self.slots.push(fresh);
                        let empty = MapPoint { position: [0.0; 3], time_utc_ns: i64::MIN };
                        self.store.resize(self.slots.len() * cap, empty);
                        self.slots.len() - 1
                    }
                };
                if let Some(v) = self.slots.get_mut(s) {
                    *v = fresh;
                }
                *e.insert(s)
            }
        };
        let Some(v) = self.slots.get_mut(slot) else { return };
        if v.len >= cap {
            self.skipped_full += 1;
            return;
        }
        if let Some(p) = self.store.get_mut(slot * cap + v.len) {
            *p = MapPoint { position, time_utc_ns };
            v.len += 1;
            v.newest_ns = v.newest_ns.max(time_utc_ns);
            self.points += 1;
        }
    }

    /// Drops soundings older than the age limit at data time `now_ns`, then
    /// the voxels touched longest ago until the voxel cap holds.
    pub fn prune(&mut self, now_ns: i64) {
        let oldest = now_ns.saturating_sub(self.max_age_ns);
        let cap = self.points_per_voxel;
        let mut removed = 0usize;
        for (s, (v, held)) in self.slots.iter_mut().zip(self.store.chunks_mut(cap)).enumerate() {
            if v.len == 0 {
                continue;
            }
            let before = v.len;
            let mut kept = 0;
            for i in 0..before {
                if let Some(&p) = held.get(i)
                    && p.time_utc_ns >= oldest
                {
                    if let Some(dst) = held.get_mut(kept) {
                        *dst = p;
                    }
                    kept += 1;
                }
            }
            v.len = kept;
            removed += before - kept;
            if kept == 0 {
                self.index.remove(&v.key);
                self.free.push(s);
            }
        }
        self.points -= removed;
        self.aged_out += removed as u64;
        let occupied = self.index.len();
        if occupied > self.max_voxels {
            let mut by_age: Vec<(i64, [i64; 3], usize)> = self
                .slots
                .iter()
                .enumerate()
                .filter(|(_, v)| v.len > 0)
                .map(|(s, v)| (v.newest_ns, v.key, s))
                .collect();
            // Only the evicted few need ordering (their order decides which
            // slot is reused first, so it must not depend on the selection's
            // internals); a full sort of every occupied voxel ran each prune
            // once the map was at its cap.
            let evict = occupied - self.max_voxels;
            if evict < by_age.len() {
                by_age.select_nth_unstable(evict);
                by_age.truncate(evict);
            }
            by_age.sort_unstable();
            for &(_, key, s) in &by_age {
                if let Some(v) = self.slots.get_mut(s) {
                    self.points -= v.len;
                    v.len = 0;
                    self.index.remove(&key);
                    self.free.push(s);
                    self.evicted_voxels += 1;
                }
            }
        }
    }

    /// Every sounding, in slot order.
    pub fn points(&self) -> impl Iterator<Item = &MapPoint> {
        let cap = self.points_per_voxel;
        self.slots
            .iter()
            .zip(self.store.chunks(cap))
            .flat_map(|(v, held)| held.get(..v.len).unwrap_or(&[]).iter())
    }

    pub fn len(&self) -> usize {
        self.points
    }

    pub fn is_empty(&self) -> bool {
        self.points == 0
    }

    pub fn voxels(&self) -> usize {
        self.index.len()
    }

    /// Approximate heap bytes held (for the memory figures).
    pub fn heap_bytes(&self) -> usize {
        let index = self.index.capacity() * (std::mem::size_of::<([i64; 3], usize)>() + 1);
        index
            + self.slots.capacity() * std::mem::size_of::<Slot>()
            + self.store.capacity() * std::mem::size_of::<MapPoint>()
            + self.free.capacity() * std::mem::size_of::<usize>()
    }

    pub fn clear(&mut self) {
        self.index.clear();
        self.slots.clear();
        self.store.clear();
        self.free.clear();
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
    fn emptied_voxels_are_reused_so_a_long_survey_holds_its_memory() {
        let mut m = VoxelMap::new(0.1, 2, 1000, 1.0);
        let mut bytes = Vec::new();
        for pass in 0..20i64 {
            let t = pass * 2_000_000_000;
            // Each pass over new ground, and two soundings per voxel.
            for i in 0..500 {
                let x = (pass * 500 + i) as f64 * 0.1 + 0.05;
                m.insert([x, 0.05, 0.0], t);
                m.insert([x, 0.06, 0.0], t);
            }
            m.prune(t);
            assert_eq!(m.len(), 1000);
            assert_eq!(m.voxels(), 500);
            bytes.push(m.heap_bytes());
        }
        // Two passes' worth of slots at most (the hash index's tombstones
        // only lower its reported capacity).
        assert!(bytes.iter().all(|&b| b <= bytes[1]), "{bytes:?}");
        assert_eq!(m.aged_out, 19 * 1000);
        let last: Vec<f64> = m.points().map(|p| p.position[0]).collect();
        assert!(last.iter().all(|&x| x > 19.0 * 50.0), "only the last pass is held");
    }

    #[test]
    fn nan_never_enters() {
        let mut m = VoxelMap::new(0.1, 2, 1000, 1.0);
        m.insert([f64::NAN, 0.0, 0.0], 0);
        m.insert([1e300, 0.0, 0.0], 0);
        assert!(m.is_empty());
    }
}
