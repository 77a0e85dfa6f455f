//! Coverage and change as regular grids of `f32` cells, for the log to
//! draw them (`foxglove.Grid`) where the soundings are. Pure: the grids
//! are copied from [`crate::coverage::CoverageGrid`] and
//! [`crate::change::ChangeGrid`] as they stand.
//!
//! Cells are row-major from the lower-left corner (column = model x, row =
//! model y), so a cell's index is `row * columns + column`. A cell with no
//! value (outside the footprint, or not judged) is NaN, which Foxglove leaves
//! uncoloured.

use crate::change::ChangeGrid;
use crate::coverage::CoverageGrid;
use crate::transform::Mat4;

/// Cells a layer may have: a change grid spread over a long survey line
/// would otherwise copy an unbounded sparse map into one dense message.
pub const MAX_LAYER_CELLS: usize = 4 << 20;

/// One grid on the model frame's horizontal plane.
#[derive(Debug, Clone, PartialEq)]
pub struct CellLayer {
    /// Model-frame corner (x, y) of cell (0, 0), metres.
    pub origin: [f64; 2],
    pub cell_m: f64,
    pub columns: usize,
    pub rows: usize,
    /// Names of the values each cell holds, in order.
    pub fields: &'static [&'static str],
    /// `columns * rows * fields.len()` values, cell by cell.
    pub values: Vec<f32>,
}

/// Where a model-frame layer lies on the UTM grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LayerPlacement {
    /// UTM easting, northing, height of the layer's origin corner.
    pub origin_utm: [f64; 3],
    /// Grid heading of the model's +x axis, radians counter-clockwise from east.
    pub yaw_rad: f64,
    /// Metres on the grid per model unit.
    pub scale: f64,
}

impl CellLayer {
    /// Sounding counts per footprint cell (field `soundings`).
    pub fn coverage(grid: &CoverageGrid) -> Option<CellLayer> {
        let f = &grid.footprint;
        let n = f.nx.checked_mul(f.ny).filter(|&n| n <= MAX_LAYER_CELLS)?;
        let values = (0..n)
            .map(|k| match grid.count(k % f.nx, k / f.nx) {
                Some(c) if f.is_inside(k) => c as f32,
                _ => f32::NAN,
            })
            .collect();
        Some(CellLayer {
            origin: f.origin,
            cell_m: f.cell_m,
            columns: f.nx,
            rows: f.ny,
            fields: &["soundings"],
            values,
        })
    }

    /// Judged change cells: mean signed distance (m) and whether the cell
    /// has changed (1) or not (0), over the judged cells' bounding box.
    pub fn change(grid: &ChangeGrid) -> Option<CellLayer> {
        let cells = grid.cells();
        let first = cells.first()?;
        let (mut lo, mut hi) = (first.ij, first.ij);
        for c in &cells {
            lo = [lo[0].min(c.ij[0]), lo[1].min(c.ij[1])];
            hi = [hi[0].max(c.ij[0]), hi[1].max(c.ij[1])];
        }
        let columns = usize::try_from(hi[0].checked_sub(lo[0])?.checked_add(1)?).ok()?;
        let rows = usize::try_from(hi[1].checked_sub(lo[1])?.checked_add(1)?).ok()?;
        columns.checked_mul(rows).filter(|&n| n <= MAX_LAYER_CELLS)?;
        let mut values = vec![f32::NAN; columns * rows * 2];
        for c in &cells {
            let (i, j) = ((c.ij[0] - lo[0]) as usize, (c.ij[1] - lo[1]) as usize);
            let k = (j * columns + i) * 2;
            if let Some(v) = values.get_mut(k..k + 2) {
                v[0] = c.mean_m as f32;
                v[1] = if c.changed { 1.0 } else { 0.0 };
            }
        }
        let cell_m = grid.params().cell_m;
        Some(CellLayer {
            origin: [lo[0] as f64 * cell_m, lo[1] as f64 * cell_m],
            cell_m,
            columns,
            rows,
            fields: &["mean_m", "changed"],
            values,
        })
    }

    /// Where this layer lies under `model_to_utm` (row-major; `None`: the
    /// model frame is the UTM grid). The grid stays horizontal: a tilted
    /// placement keeps only its heading, which is how the cells were
    /// binned (on model x, y).
    pub fn placement(&self, model_to_utm: Option<&Mat4>) -> LayerPlacement {
        let p = [self.origin[0], self.origin[1], 0.0];
        match model_to_utm {
            None => LayerPlacement { origin_utm: p, yaw_rad: 0.0, scale: 1.0 },
            Some(m) => LayerPlacement {
                origin_utm: crate::transform::apply(m, p),
                yaw_rad: m[1][0].atan2(m[0][0]),
                scale: m[0][0].hypot(m[1][0]),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::change::ChangeParams;
    use crate::coverage::CoverageParams;

    #[test]
    fn coverage_cells_are_counts_inside_the_footprint_only() {
        let pts = [[0.1, 0.1], [1.9, 0.1], [0.1, 1.9]];
        let params = CoverageParams { cell_m: 1.0, min_soundings: 1 };
        let mut g = CoverageGrid::from_model(&pts, params).unwrap();
        g.add(0.5, 0.5);
        g.add(0.6, 0.5);
        g.add(0.5, 1.5);
        let l = CellLayer::coverage(&g).unwrap();
        assert_eq!((l.columns, l.rows, l.origin), (2, 2, [0.0, 0.0]));
        assert_eq!(&l.values[..3], &[2.0, 0.0, 1.0]);
        assert!(l.values[3].is_nan(), "outside the footprint");
    }

    #[test]
    fn change_cells_cover_the_judged_box() {
        let params = ChangeParams { cell_m: 0.5, min_soundings: 1, k: 2.0 };
        let mut g = ChangeGrid::new(params).unwrap();
        g.add(-0.2, 0.1, 0.3, 0.01, 0.01);
        g.add(0.7, 0.6, 0.0, 0.01, 0.01);
        let l = CellLayer::change(&g).unwrap();
        assert_eq!((l.columns, l.rows, l.origin), (3, 2, [-0.5, 0.0]));
        assert_eq!(&l.values[0..2], &[0.3, 1.0]);
        assert_eq!(&l.values[10..12], &[0.0, 0.0]);
        assert!(l.values[2].is_nan());
        let m = [
            [0.0, -2.0, 0.0, 10.0],
            [2.0, 0.0, 0.0, 20.0],
            [0.0, 0.0, 2.0, -5.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let p = l.placement(Some(&m));
        assert_eq!(p.origin_utm, [10.0, 19.0, -5.0]);
        assert!((p.yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12 && p.scale == 2.0);
    }
}
