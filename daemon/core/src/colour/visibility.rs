//! What a camera sees: a depth buffer of the photogrammetry surface, coarser
//! than the image, filled by splatting the model's points (each covers the
//! disc its point spacing spans at its depth, so the surface has no holes
//! between points), each cell keeping its nearest point. A sounding is seen
//! when it is no deeper along the camera's axis than the nearest surface
//! around its cell, give or take a few centimetres; or a little deeper, up
//! to a tolerance, when that surface is its own (facing the same way: the
//! two surveys disagree by decimetres). A surface facing another way in
//! front of it hides it however close: the seabed just behind the foot of
//! the fuselage's side is hidden by the side, not within tolerance of it.

use super::camera::Intrinsics;

/// The nearest surface depth per cell of one camera's image.
#[derive(Debug, Clone)]
pub struct DepthBuffer {
    cols: u32,
    rows: u32,
    /// Image pixels per cell side.
    cell: f64,
    /// Focal length in cells, for the splat footprint.
    focal_cells: f64,
    depth: Vec<f32>,
    /// The model point whose depth the cell holds.
    point: Vec<u32>,
}

impl DepthBuffer {
    /// An empty buffer whose longer side has at most `max_cells` cells.
    pub fn new(intrinsics: &Intrinsics, max_cells: u32) -> Self {
        let long = intrinsics.width.max(intrinsics.height).max(1);
        let cell = (f64::from(long) / f64::from(max_cells.max(1))).max(1.0);
        let cols = (f64::from(intrinsics.width) / cell).ceil().max(1.0) as u32;
        let rows = (f64::from(intrinsics.height) / cell).ceil().max(1.0) as u32;
        let focal_cells = intrinsics.fx.max(intrinsics.fy) / cell;
        let n = (cols * rows) as usize;
        DepthBuffer {
            cols,
            rows,
            cell,
            focal_cells,
            depth: vec![f32::INFINITY; n],
            point: vec![u32::MAX; n],
        }
    }

    fn index(&self, u: f64, v: f64) -> Option<(i64, i64)> {
        let (c, r) = ((u / self.cell).floor(), (v / self.cell).floor());
        (c >= 0.0 && r >= 0.0 && c < f64::from(self.cols) && r < f64::from(self.rows))
            .then_some((c as i64, r as i64))
    }

    /// Marks a surface point seen at pixel `(u, v)` and `depth` (m along
    /// the axis), covering `spacing` metres of surface around it.
    pub fn splat(&mut self, u: f64, v: f64, depth: f64, spacing: f64, index: u32) {
        let Some((c, r)) = self.index(u, v) else { return };
        // Half the spacing each side closes the gaps; a little more keeps
        // them closed where the surface is seen obliquely. At most 8 cells:
        // a point nearly on the lens would otherwise blank the image.
        let radius =
            (0.75 * spacing * self.focal_cells / depth.max(1e-6)).round().clamp(0.0, 8.0) as i64;
        let d = depth as f32;
        for y in (r - radius).max(0)..=(r + radius).min(i64::from(self.rows) - 1) {
            for x in (c - radius).max(0)..=(c + radius).min(i64::from(self.cols) - 1) {
                let i = (y * i64::from(self.cols) + x) as usize;
                if let Some(cell) = self.depth.get_mut(i)
                    && d < *cell
                {
                    *cell = d;
                    if let Some(p) = self.point.get_mut(i) {
                        *p = index;
                    }
                }
            }
        }
    }

    /// The nearest surface around the cell of `(u, v)` (its 3 × 3
    /// cells, so that a silhouette hides one cell more rather than less):
    /// its depth and model point; `None` where no surface was splatted.
    pub fn front(&self, u: f64, v: f64) -> Option<(f64, u32)> {
        let (c, r) = self.index(u, v)?;
        let mut best: Option<(f64, u32)> = None;
        for y in (r - 1).max(0)..=(r + 1).min(i64::from(self.rows) - 1) {
            for x in (c - 1).max(0)..=(c + 1).min(i64::from(self.cols) - 1) {
                let i = (y * i64::from(self.cols) + x) as usize;
                if let (Some(d), Some(p)) = (self.depth.get(i), self.point.get(i))
                    && d.is_finite()
                    && best.is_none_or(|b| f64::from(*d) < b.0)
                {
                    best = Some((f64::from(*d), *p));
                }
            }
        }
        best
    }
}
