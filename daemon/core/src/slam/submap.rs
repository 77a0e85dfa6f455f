//! Submaps: consecutive filtered swaths grouped by along-track distance,
//! thinned to one centroid per voxel with its normal, and capped, so a
//! survey of hours holds a bounded amount per submap.

use super::params::SlamParams;
use crate::registration::normals;
use crate::registration::voxel::VoxelGrid;
use crate::sounding::Swath;

/// A short stretch of the survey as the navigation placed it.
#[derive(Debug, Clone, PartialEq)]
pub struct Submap {
    /// Position in the survey, from 0.
    pub index: u32,
    /// Navigated centroid of its soundings: easting, northing, elevation (z up).
    pub origin: [f64; 3],
    pub start_ns: i64,
    pub end_ns: i64,
    /// The time its pose stands for: the middle of its pings.
    pub centre_ns: i64,
    /// Voxel centroids, relative to `origin`.
    pub points: Vec<[f32; 3]>,
    /// Unit normals of `points`, from each voxel's neighbourhood.
    pub normals: Vec<[f32; 3]>,
    /// Coarse footprint: the absolute cells (of `footprint_cell_m`) it
    /// covers, sorted, to find overlapping submaps without their points.
    pub footprint: Vec<(i32, i32)>,
    /// How far the track turned across it, degrees: the largest turn
    /// between the chords of its quarters.
    pub turn_deg: f64,
}

impl Submap {
    /// Bytes it holds: what the memory bound counts.
    pub fn bytes(&self) -> usize {
        std::mem::size_of::<Submap>()
            + (self.points.capacity() + self.normals.capacity()) * 12
            + self.footprint.capacity() * 8
    }
}

/// Gathers swaths until the vehicle has gone `submap_length_m`.
#[derive(Debug, Default)]
pub struct SubmapBuilder {
    soundings: Vec<[f64; 3]>,
    start_ns: Option<i64>,
    last_ns: i64,
    last_xy: Option<[f64; 2]>,
    /// The vehicle's position at each swath, for the turn.
    track: Vec<[f64; 2]>,
    travelled: f64,
    next_index: u32,
}

impl SubmapBuilder {
    /// Adds one swath's accepted soundings; returns the submap it completes,
    /// if any. A gap in time closes the previous submap first, and the swath
    /// starts the next.
    pub fn push(&mut self, swath: &Swath, params: &SlamParams) -> Option<Submap> {
        let mut done = None;
        let gap = swath.time_utc_ns.saturating_sub(self.last_ns) as f64 * 1e-9;
        if self.start_ns.is_some() && (gap > params.max_gap_s || swath.time_utc_ns < self.last_ns) {
            done = self.finish(params);
        }
        let xy = [swath.pose.easting, swath.pose.northing];
        if let Some([x, y]) = self.last_xy {
            let step = ((xy[0] - x).powi(2) + (xy[1] - y).powi(2)).sqrt();
            if step.is_finite() {
                self.travelled += step;
            }
        }
        self.last_xy = Some(xy);
        if xy.iter().all(|v| v.is_finite()) {
            self.track.push(xy);
        }
        self.start_ns.get_or_insert(swath.time_utc_ns);
        self.last_ns = swath.time_utc_ns;
        for s in swath.accepted() {
            let p = [s.easting, s.northing, -s.depth];
            if p.iter().all(|v| v.is_finite()) {
                self.soundings.push(p);
            }
        }
        if done.is_none() && self.travelled >= params.submap_length_m {
            done = self.finish(params);
        }
        done
    }

    /// Closes the submap being built (the end of the survey); `None` if it
    /// holds too few soundings to register.
    pub fn finish(&mut self, params: &SlamParams) -> Option<Submap> {
        let soundings = std::mem::take(&mut self.soundings);
        let track = std::mem::take(&mut self.track);
        let start = self.start_ns.take();
        self.travelled = 0.0;
        self.last_xy = None;
        let start = start?;
        let mut submap = build(self.next_index, &soundings, start, self.last_ns, params)?;
        submap.turn_deg = turn_deg(&track);
        self.next_index += 1;
        Some(submap)
    }
}

/// Fewer soundings than this make no surface to register to.
const MIN_SOUNDINGS: usize = 100;

fn build(
    index: u32,
    soundings: &[[f64; 3]],
    start_ns: i64,
    end_ns: i64,
    params: &SlamParams,
) -> Option<Submap> {
    if soundings.len() < MIN_SOUNDINGS {
        return None;
    }
    let n = soundings.len() as f64;
    let mut origin = [0.0; 3];
    for p in soundings {
        for k in 0..3 {
            origin[k] += p[k] / n;
        }
    }
    let local: Vec<[f32; 3]> =
        soundings.iter().map(|p| [0, 1, 2].map(|k| (p[k] - origin[k]) as f32)).collect();
    let grid = VoxelGrid::from_points(&local, params.voxel_m as f32);
    let est = normals::estimate(&grid);
    // Voxels of one sounding are mostly outliers the filters missed, and
    // their normals come from neighbours alone.
    let keep: Vec<usize> =
        (0..grid.len()).filter(|&i| grid.moments.get(i).is_some_and(|m| m.count >= 2)).collect();
    // An even stride keeps the cap spread over the whole submap.
    let stride = keep.len().div_ceil(params.max_points.max(1)).max(1);
    let mut points = Vec::with_capacity(keep.len() / stride + 1);
    let mut normals = Vec::with_capacity(keep.len() / stride + 1);
    for &i in keep.iter().step_by(stride) {
        if let (Some(m), Some(nv)) = (grid.moments.get(i), est.normals.get(i)) {
            points.push(m.centroid());
            normals.push(*nv);
        }
    }
    let cell = params.footprint_cell_m;
    let mut footprint: Vec<(i32, i32)> = points
        .iter()
        .map(|p| {
            let x = ((origin[0] + p[0] as f64) / cell).floor() as i32;
            let y = ((origin[1] + p[1] as f64) / cell).floor() as i32;
            (x, y)
        })
        .collect();
    footprint.sort_unstable();
    footprint.dedup();
    let centre_ns = start_ns + (end_ns.saturating_sub(start_ns)) / 2;
    Some(Submap {
        index,
        origin,
        start_ns,
        end_ns,
        centre_ns,
        points,
        normals,
        footprint,
        turn_deg: 0.0,
    })
}

/// The largest angle between the chords of the four quarters of `track`,
/// degrees (0 for a track too short to tell): a turn that starts near
/// either end still shows.
fn turn_deg(track: &[[f64; 2]]) -> f64 {
    let n = track.len();
    let heading = |q: usize| {
        let (a, b) =
            (track.get(q * n / 4)?, track.get(((q + 1) * n / 4).min(n.saturating_sub(1)))?);
        let (de, dn) = (b[0] - a[0], b[1] - a[1]);
        (de.hypot(dn) > 1e-3).then(|| de.atan2(dn))
    };
    let headings: Vec<f64> = (0..4).filter_map(heading).collect();
    let mut most = 0.0f64;
    for (i, a) in headings.iter().enumerate() {
        for b in &headings[i + 1..] {
            let d = (a - b).rem_euclid(std::f64::consts::TAU);
            most = most.max(d.min(std::f64::consts::TAU - d));
        }
    }
    most.to_degrees()
}

/// Cells two sorted footprints share.
pub fn shared_cells(a: &[(i32, i32)], b: &[(i32, i32)]) -> usize {
    let (mut i, mut j, mut n) = (0, 0, 0);
    while let (Some(p), Some(q)) = (a.get(i), b.get(j)) {
        match p.cmp(q) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                n += 1;
                i += 1;
                j += 1;
            }
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    fn swath(t: f64, north: f64) -> Swath {
        Swath::across_track(t, north, |_| 50.0)
    }

    #[test]
    fn submaps_close_by_distance_and_gap_and_stay_capped() {
        let params = SlamParams { max_points: 300, ..Default::default() };
        let mut b = SubmapBuilder::default();
        let mut out = Vec::new();
        // 1.5 m/s, 20 Hz: a 5 m submap every 67 pings.
        for i in 0..200 {
            out.extend(b.push(&swath(i as f64 * 0.05, i as f64 * 0.075), &params));
        }
        assert_eq!(out.len(), 2);
        assert!(out.iter().all(|s| s.points.len() <= 300 && s.points.len() > 100));
        assert_eq!(out[1].index, 1);
        // A 10 s gap closes the open submap at once.
        let gap = b.push(&swath(20.0, 15.0), &params);
        assert!(gap.is_some_and(|s| s.index == 2 && s.end_ns < 10_000_000_000));
        assert_eq!(shared_cells(&out[0].footprint, &out[0].footprint), out[0].footprint.len());
        // Consecutive submaps share only the cells on their boundary.
        let shared = shared_cells(&out[0].footprint, &out[1].footprint);
        assert!(shared > 0 && shared * 2 < out[0].footprint.len(), "{shared}");
    }
}
