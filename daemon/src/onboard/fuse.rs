//! Fusion of corrected soundings with the photogrammetry model: the colour
//! of the nearest model point within a distance, and the signed distance to
//! the model surface along its normal (positive above / outside).
//!
//! A minimal private version until `crate::fusion` (owned by products)
//! lands; the tracker calls only [`FusionModel::fuse`].

use crate::cloud::PointCloud;
use crate::registration::PreparedModel;
use crate::registration::kdtree::Tree;

/// The raw model points with their colours, indexed once.
pub struct FusionModel {
    origin: [f64; 3],
    points: Vec<[f32; 3]>,
    colours: Option<Vec<[u8; 3]>>,
    tree: Tree,
}

/// What fusion found for one sounding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fused {
    /// Colour of the nearest model point within the distance.
    pub colour: Option<[u8; 3]>,
    /// Signed distance to the model surface, metres (NaN off the model).
    pub distance: f64,
    /// Index of the nearest model point within the distance.
    pub index: Option<usize>,
}

impl FusionModel {
    /// `origin` must be the prepared model's origin (its local frame).
    pub fn new(cloud: &PointCloud, origin: [f64; 3]) -> Self {
        let points = cloud.local_f32(origin);
        let tree = Tree::new(&points);
        FusionModel { origin, points, colours: cloud.colours.clone(), tree }
    }

    /// `p`: a corrected sounding in the model's own frame (absolute).
    pub fn fuse(&self, prepared: &PreparedModel, p: [f64; 3], max_distance: f64) -> Fused {
        let l = [
            (p[0] - self.origin[0]) as f32,
            (p[1] - self.origin[1]) as f32,
            (p[2] - self.origin[2]) as f32,
        ];
        let mut out = Fused { colour: None, distance: f64::NAN, index: None };
        if let Some((i, d2)) = self.tree.nearest(&l)
            && f64::from(d2).sqrt() <= max_distance
            && self.points.get(i).is_some()
        {
            out.index = Some(i);
            out.colour = self.colours.as_ref().and_then(|c| c.get(i).copied());
        }
        // The surface is judged at the prepared model's finest level, where normals are.
        if let Some(level) = prepared.levels.first()
            && let Some((i, d2)) = level.tree.nearest(&l)
            && f64::from(d2).sqrt() <= 4.0 * level.voxel
            && let (Some(q), Some(n)) = (level.points.get(i), level.normals.get(i))
        {
            out.distance = (0..3).map(|k| f64::from(l[k] - q[k]) * f64::from(n[k])).sum::<f64>();
        }
        out
    }
}
