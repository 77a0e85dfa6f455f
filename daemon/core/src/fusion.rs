//! Fusion of soundings with the photogrammetry (PG) model: per sounding,
//! the model's colour where the two meet, the signed distance to the model
//! surface, and which model point it was compared with.
//!
//! The model is prepared once ([`FusionModel::new`]): points shifted to a
//! local origin (f32 work, see [`crate::cloud`]), a k-d tree, and one
//! surface normal per point. Normals come from the file when it has them
//! (photogrammetry software writes outward normals); otherwise from the
//! covariance of the points in the point's voxel and its 26 neighbours
//! (voxel = 4 × point spacing, so the plane sees a few hundred points and
//! the model's own noise averages out).
//!
//! Sign: the distance is `n · (p − q)`, with `q` the nearest model point
//! and `n` its normal, so it is positive when the sounding lies above or
//! outside the model surface. Estimated normals point up; where the surface
//! is steep (a hull side, |n_z| < 0.3) up means little, so they point away
//! from the centroid of the model within about a metre and a quarter (5 × 5
//! × 5 cells of 0.5 m), which lies inside the hull the points enclose.
//!
//! Pure: no I/O, deterministic (the tree and the voxel order depend only
//! on the input order).

use crate::cloud::PointCloud;
use crate::registration::kdtree::Tree;
use crate::registration::normals::normal_of;
use crate::registration::par;
use crate::registration::voxel::{self, Moments, VoxelGrid};

/// How far a sounding may be from the model and still be fused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionParams {
    /// Soundings whose nearest model point is within this distance take its
    /// colour, metres.
    pub colour_distance: f64,
    /// Soundings whose nearest model point is within this distance get a
    /// signed distance (they are "over the model"); beyond it they are
    /// unmatched. Wider than `colour_distance` so that a changed wreck
    /// (a collapsed plate, new sediment) still yields a distance.
    pub max_distance: f64,
}

impl Default for FusionParams {
    fn default() -> Self {
        FusionParams { colour_distance: 0.1, max_distance: 1.0 }
    }
}

#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum FusionError {
    #[error("the model has too few points ({0}, need 10)")]
    EmptyModel(usize),
    #[error("fusion.{field} = {value}: must be a positive number of metres")]
    BadParam { field: &'static str, value: f64 },
}

/// One sounding's match against the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fused {
    /// Index of the nearest model point in the model cloud as given.
    pub index: u32,
    /// Straight-line distance to that point, metres.
    pub nearest: f32,
    /// Signed distance to the model surface along its normal, metres
    /// (positive = above / outside the model).
    pub distance: f32,
    /// The model point's colour, when within `colour_distance` and the model has colours.
    pub colour: Option<[u8; 3]>,
    /// Scatter of the model's points about the local plane (1 sigma, metres):
    /// the model's own uncertainty at this place.
    pub model_sigma: f32,
}

/// The PG model prepared for fusion.
#[derive(Debug)]
pub struct FusionModel {
    /// Absolute coordinates of the local origin.
    pub origin: [f64; 3],
    points: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    sigma: Vec<f32>,
    colours: Option<Vec<[u8; 3]>>,
    tree: Tree,
    /// Cells of `max_distance` holding model points, with the box their
    /// points span. The distance from a sounding to the nearest box among
    /// its 27 neighbouring cells is a lower bound on its distance to the
    /// model; beyond `max_distance` the tree is not asked. That matters: a
    /// nearest-point query a metre off a dense surface (2 cm spacing) visits
    /// thousands of points, and most soundings near the model's edge are
    /// such queries.
    occupied: voxel::KeyMap<[[f32; 3]; 2]>,
    /// Estimated spacing of the model's points, metres.
    pub spacing: f64,
    params: FusionParams,
}

/// Steeper than this (|n_z| below it), a normal is oriented outwards rather than up.
const STEEP_NZ: f32 = 0.3;
/// Cell of the coarse grid that says where the inside of a steep face is, metres.
const COARSE_CELL: f32 = 0.5;

impl FusionModel {
    pub fn new(cloud: &PointCloud, params: FusionParams) -> Result<Self, FusionError> {
        for (field, value) in
            [("colour_distance", params.colour_distance), ("max_distance", params.max_distance)]
        {
            if !(value.is_finite() && value > 0.0) {
                return Err(FusionError::BadParam { field, value });
            }
        }
        if cloud.len() < 10 {
            return Err(FusionError::EmptyModel(cloud.len()));
        }
        let origin = cloud.centre();
        let points = cloud.local_f32(origin);
        let spacing = f64::from(voxel::surface_spacing(&points)).max(1e-3);
        let size = (4.0 * spacing) as f32;
        let grid = VoxelGrid::from_points(&points, size);
        let coarse = VoxelGrid::from_points(&points, COARSE_CELL.max(4.0 * size));
        let planes = voxel_planes(&grid, &coarse);
        let mut normals = Vec::with_capacity(points.len());
        let mut sigma = Vec::with_capacity(points.len());
        for p in &points {
            let slot = grid.index.get(&voxel::pack(voxel::voxel_of(*p, size)));
            let (n, s) = slot
                .and_then(|&i| planes.get(i as usize))
                .copied()
                .unwrap_or(([0.0, 0.0, 1.0], size));
            normals.push(n);
            sigma.push(s);
        }
        // Normals the model came with win: the photogrammetry knows which side the camera saw.
        if let Some(given) = &cloud.normals
            && given.len() == points.len()
        {
            for (n, g) in normals.iter_mut().zip(given) {
                let len = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
                if len.is_finite() && len > 1e-6 {
                    *n = g.map(|v| v / len);
                }
            }
        }
        let colours = cloud.colours.clone().filter(|c| c.len() == points.len());
        let tree = Tree::new(&points);
        let reach = params.max_distance as f32;
        let mut occupied: voxel::KeyMap<[[f32; 3]; 2]> = Default::default();
        for p in &points {
            let b = occupied.entry(voxel::pack(voxel::voxel_of(*p, reach))).or_insert([*p, *p]);
            for k in 0..3 {
                b[0][k] = b[0][k].min(p[k]);
                b[1][k] = b[1][k].max(p[k]);
            }
        }
        Ok(FusionModel { origin, points, normals, sigma, colours, tree, occupied, spacing, params })
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    pub fn params(&self) -> FusionParams {
        self.params
    }

    /// The model's scatter about its local plane at each of its points (1
    /// sigma, metres), in the order of the cloud given: what a fused
    /// sounding's `model_sigma` is, for callers that matched by index.
    pub fn model_sigmas(&self) -> &[f32] {
        &self.sigma
    }

    /// The model point's normal (unit), as used for the signed distance.
    pub fn normal(&self, index: usize) -> Option<[f32; 3]> {
        self.normals.get(index).copied()
    }

    /// Fuses one sounding given in the model's frame (absolute coordinates,
    /// z up). `None` when no model point is within `max_distance`.
    pub fn fuse(&self, p: [f64; 3]) -> Option<Fused> {
        let local = [0, 1, 2].map(|k| (p[k] - self.origin[k]) as f32);
        if !local.iter().all(|v| v.is_finite()) {
            return None;
        }
        let reach = self.params.max_distance as f32;
        let c = voxel::voxel_of(local, reach);
        let near = (-1..=1).any(|dz| {
            (-1..=1).any(|dy| {
                (-1..=1).any(|dx| {
                    self.occupied.get(&voxel::pack([c[0] + dx, c[1] + dy, c[2] + dz])).is_some_and(
                        |b| {
                            let d2: f32 = (0..3)
                                .map(|k| (b[0][k] - local[k]).max(local[k] - b[1][k]).max(0.0))
                                .map(|d| d * d)
                                .sum();
                            d2 <= reach * reach
                        },
                    )
                })
            })
        });
        if !near {
            return None;
        }
        let (i, d2) = self.tree.nearest(&local)?;
        let nearest = d2.max(0.0).sqrt();
        if f64::from(nearest) > self.params.max_distance {
            return None;
        }
        let (q, n) = (self.points.get(i)?, self.normals.get(i)?);
        let distance =
            (local[0] - q[0]) * n[0] + (local[1] - q[1]) * n[1] + (local[2] - q[2]) * n[2];
        let colour = self
            .colours
            .as_ref()
            .filter(|_| f64::from(nearest) <= self.params.colour_distance)
            .and_then(|c| c.get(i).copied());
        Some(Fused {
            index: u32::try_from(i).ok()?,
            nearest,
            distance,
            colour,
            model_sigma: self.sigma.get(i).copied().unwrap_or(0.0),
        })
    }

    /// [`FusionModel::fuse`] for every position, in order, spread over the
    /// cores in fixed runs (`registration::par`; each position on its own,
    /// so the result does not depend on how many cores there are).
    pub fn fuse_all(&self, positions: &[[f64; 3]]) -> Vec<Option<Fused>> {
        self.fuse_all_with(positions, par::threads())
    }

    fn fuse_all_with(&self, positions: &[[f64; 3]], threads: usize) -> Vec<Option<Fused>> {
        let runs = par::map_chunks_with(positions, FUSE_RUN, threads, |run| {
            run.iter().map(|p| self.fuse(*p)).collect::<Vec<_>>()
        });
        runs.into_iter().flatten().collect()
    }
}

/// Positions per run of [`FusionModel::fuse_all`]: fewer than this are
/// fused on the calling thread, where starting threads would cost more.
const FUSE_RUN: usize = 20_000;

/// Normal (oriented, see the module doc) and plane scatter per voxel.
fn block(grid: &VoxelGrid, ijk: [i32; 3], r: i32) -> Moments {
    let mut m = Moments::default();
    for dz in -r..=r {
        for dy in -r..=r {
            for dx in -r..=r {
                if let Some(n) = grid.get([ijk[0] + dx, ijk[1] + dy, ijk[2] + dz]) {
                    m.merge(n);
                }
            }
        }
    }
    m
}

fn voxel_planes(grid: &VoxelGrid, coarse: &VoxelGrid) -> Vec<([f32; 3], f32)> {
    let mut out = Vec::with_capacity(grid.len());
    for ijk in &grid.ijk {
        let near = block(grid, *ijk, 1);
        let (mut n, _) = normal_of(&near);
        let c = near.covariance();
        // Smallest eigenvalue = variance along the normal: n^T C n.
        let var = n[0] as f64 * (c[0] * n[0] as f64 + c[1] * n[1] as f64 + c[2] * n[2] as f64)
            + n[1] as f64 * (c[1] * n[0] as f64 + c[3] * n[1] as f64 + c[4] * n[2] as f64)
            + n[2] as f64 * (c[2] * n[0] as f64 + c[4] * n[1] as f64 + c[5] * n[2] as f64);
        if n[2].abs() < STEEP_NZ {
            let here = near.centroid();
            let wide = block(coarse, voxel::voxel_of(here, coarse.size), 2).centroid();
            let out_dir = [0, 1, 2].map(|k| here[k] - wide[k]);
            if out_dir[0] * n[0] + out_dir[1] * n[1] + out_dir[2] * n[2] < 0.0 {
                n = n.map(|v| -v);
            }
        }
        out.push((n, var.max(0.0).sqrt() as f32));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat coloured patch at z = 10 (UTM-like offsets) and a box standing on it.
    fn plane_model() -> PointCloud {
        let mut pts = Vec::new();
        let mut colours = Vec::new();
        for i in 0..200 {
            for j in 0..200 {
                pts.push([500_000.0 + i as f64 * 0.02, 4_000_000.0 + j as f64 * 0.02, 10.0]);
                colours.push([(i % 256) as u8, (j % 256) as u8, 7]);
            }
        }
        let mut c = PointCloud::from_positions(pts);
        c.colours = Some(colours);
        c
    }

    #[test]
    fn signed_distance_is_positive_above_a_flat_model() {
        let m = FusionModel::new(&plane_model(), FusionParams::default()).unwrap();
        let above = m.fuse([500_002.0, 4_000_002.0, 10.3]).unwrap();
        assert!((above.distance - 0.3).abs() < 1e-3, "{above:?}");
        assert!(above.colour.is_none(), "0.3 m is beyond the colour distance");
        let below = m.fuse([500_002.0, 4_000_002.0, 9.95]).unwrap();
        assert!((below.distance + 0.05).abs() < 1e-3, "{below:?}");
        assert_eq!(below.colour, Some([100, 100, 7]));
        assert_eq!(below.index, 100 * 200 + 100);
        assert!(below.model_sigma < 1e-3);
    }

    #[test]
    fn far_soundings_are_unmatched() {
        let m = FusionModel::new(&plane_model(), FusionParams::default()).unwrap();
        assert!(m.fuse([500_002.0, 4_000_002.0, 12.0]).is_none());
        assert!(m.fuse([500_020.0, 4_000_002.0, 10.0]).is_none());
        assert!(m.fuse([f64::NAN, 0.0, 0.0]).is_none());
    }

    #[test]
    fn steep_faces_point_outwards() {
        // A closed box 1 m on a side (sides, top, bottom), centred at the origin.
        let mut pts = Vec::new();
        let s = 0.02;
        let n = 51;
        for i in 0..n {
            for j in 0..n {
                let (u, v) = (-0.5 + i as f64 * s, -0.5 + j as f64 * s);
                for f in [-0.5, 0.5] {
                    pts.push([f, u, v]);
                    pts.push([u, f, v]);
                    pts.push([u, v, f]);
                }
            }
        }
        let m =
            FusionModel::new(&PointCloud::from_positions(pts), FusionParams::default()).unwrap();
        // 0.1 m outside the +x face and 0.1 m inside it.
        let out = m.fuse([0.6, 0.05, 0.05]).unwrap();
        assert!((out.distance - 0.1).abs() < 0.01, "{out:?}");
        let inside = m.fuse([0.4, 0.05, 0.05]).unwrap();
        assert!((inside.distance + 0.1).abs() < 0.01, "{inside:?}");
        let west = m.fuse([-0.6, 0.05, 0.05]).unwrap();
        assert!((west.distance - 0.1).abs() < 0.01, "{west:?}");
    }

    #[test]
    fn given_normals_are_used() {
        let mut c = plane_model();
        c.normals = Some(vec![[0.0, 0.0, -2.0]; c.len()]);
        let m = FusionModel::new(&c, FusionParams::default()).unwrap();
        let f = m.fuse([500_002.0, 4_000_002.0, 10.3]).unwrap();
        assert!((f.distance + 0.3).abs() < 1e-3, "{f:?}");
    }

    #[test]
    fn bad_input_is_an_error() {
        let c = PointCloud::from_positions(vec![[0.0; 3]; 3]);
        assert_eq!(
            FusionModel::new(&c, FusionParams::default()).unwrap_err(),
            FusionError::EmptyModel(3)
        );
        let p = FusionParams { max_distance: -1.0, ..Default::default() };
        assert!(FusionModel::new(&plane_model(), p).is_err());
    }

    #[test]
    fn deterministic() {
        let c = plane_model();
        let q: Vec<[f64; 3]> =
            (0..100).map(|i| [500_000.0 + i as f64 * 0.037, 4_000_001.0, 10.1]).collect();
        let a = FusionModel::new(&c, FusionParams::default()).unwrap().fuse_all(&q);
        let b = FusionModel::new(&c, FusionParams::default()).unwrap().fuse_all(&q);
        assert_eq!(a, b);
    }

    #[test]
    fn fuse_all_is_bit_identical_on_any_thread_count() {
        let c = plane_model();
        let model = FusionModel::new(&c, FusionParams::default()).unwrap();
        // A full run and a short last one; misses (None) among the hits.
        let q: Vec<[f64; 3]> = (0..FUSE_RUN + 777)
            .map(|i| {
                let f = i as f64;
                [
                    500_000.0 + (f * 0.37) % 2.0,
                    4_000_000.0 + (f * 0.011) % 2.0,
                    10.0 + (f % 7.0) * 0.3,
                ]
            })
            .collect();
        let one: Vec<_> = q.iter().map(|p| model.fuse(*p)).collect();
        assert!(one.iter().any(Option::is_some) && one.iter().any(Option::is_none));
        let bits = |v: &[Option<Fused>]| format!("{v:?}");
        for threads in [1, 2, 8] {
            assert_eq!(bits(&model.fuse_all_with(&q, threads)), bits(&one), "{threads} threads");
        }
    }
}
