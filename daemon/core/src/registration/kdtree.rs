//! The nearest-neighbour index: kiddo's immutable k-d tree over f32 local coordinates.

use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;

pub struct Tree {
    tree: ImmutableKdTree<f32, u32, 3, 32>,
    len: usize,
}

impl std::fmt::Debug for Tree {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Tree({} points)", self.len)
    }
}

impl Tree {
    pub fn new(points: &[[f32; 3]]) -> Self {
        Tree { tree: ImmutableKdTree::new_from_slice(points), len: points.len() }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Index and squared distance of the nearest point, `None` for an empty tree.
    #[inline]
    pub fn nearest(&self, q: &[f32; 3]) -> Option<(usize, f32)> {
        if self.len == 0 {
            return None;
        }
        let nn = self.tree.nearest_one::<SquaredEuclidean>(q);
        Some((nn.item as usize, nn.distance))
    }
}

/// One model point as a column holds it: position and index.
#[derive(Debug, Clone, Copy)]
struct Item {
    p: [f32; 3],
    index: u32,
}

/// Model points binned by horizontal column (a cell list). A query scans
/// the 3 × 3 columns around it, three contiguous runs of a few points each:
/// several times faster than a tree descent, and exact for every answer
/// within one cell of the query (all such points lie in those columns),
/// which covers every correspondence the fine stage accepts once its
/// distance has shrunk to the voxel. Beyond one cell the answer is the
/// nearest of the points within one to two cells horizontally, or none.
pub struct ColumnIndex {
    cell: f32,
    origin: [f32; 2],
    nx: usize,
    ny: usize,
    /// `start[c]..start[c + 1]` are column `c`'s items.
    start: Vec<u32>,
    items: Vec<Item>,
}

impl std::fmt::Debug for ColumnIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "ColumnIndex({}×{} cells of {} m, {} items)",
            self.nx,
            self.ny,
            self.cell,
            self.items.len()
        )
    }
}

/// Columns at most; beyond it the cell grows (a model kilometres wide).
const MAX_COLUMNS: usize = 1 << 22;

impl ColumnIndex {
    /// `cell` should be the points' own spacing (the voxel they came from).
    pub fn new(points: &[[f32; 3]], cell: f32) -> Self {
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for p in points {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if points.is_empty() || cell.is_nan() || cell <= 0.0 {
            return ColumnIndex {
                cell: 1.0,
                origin: [0.0; 2],
                nx: 0,
                ny: 0,
                start: vec![0],
                items: Vec::new(),
            };
        }
        let mut cell = cell;
        let dims = |cell: f32| {
            let n = |k: usize| ((hi[k] - lo[k]) / cell).floor() as usize + 3;
            (n(0), n(1))
        };
        let (mut nx, mut ny) = dims(cell);
        while nx.saturating_mul(ny) > MAX_COLUMNS {
            cell *= 2.0;
            (nx, ny) = dims(cell);
        }
        // One empty column of margin on each side, so every query column
        // inside the grid has its eight neighbours.
        let origin = [lo[0] - cell, lo[1] - cell];
        let column = |p: &[f32; 3]| {
            let cx = (((p[0] - origin[0]) / cell) as usize).clamp(1, nx - 2);
            let cy = (((p[1] - origin[1]) / cell) as usize).clamp(1, ny - 2);
            cy * nx + cx
        };
        // Counting sort: points keep index order within a column, so ties
        // resolve the same way every run.
        let mut start = vec![0u32; nx * ny + 1];
        for p in points {
            start[column(p) + 1] += 1;
        }
        for c in 0..nx * ny {
            start[c + 1] += start[c];
        }
        let mut fill: Vec<u32> = start[..nx * ny].to_vec();
        let mut items = vec![Item { p: [0.0; 3], index: 0 }; points.len()];
        for (i, p) in points.iter().enumerate() {
            let slot = &mut fill[column(p)];
            items[*slot as usize] = Item { p: *p, index: i as u32 };
            *slot += 1;
        }
        ColumnIndex { cell, origin, nx, ny, start, items }
    }

    /// Index and squared distance of the nearest point in the 3 × 3 columns
    /// around the query; `None` off the grid or where they are empty.
    #[inline]
    pub fn nearest(&self, q: &[f32; 3]) -> Option<(usize, f32)> {
        let fx = (q[0] - self.origin[0]) / self.cell;
        let fy = (q[1] - self.origin[1]) / self.cell;
        if !(fx >= 0.0 && fy >= 0.0) {
            return None;
        }
        let (cx, cy) = (fx as usize, fy as usize);
        if cx >= self.nx || cy >= self.ny {
            return None;
        }
        // Points sit in columns 1..n-2, so a query in the margin still has
        // all its occupied neighbours inside the grid.
        let (x0, x1) = (cx.max(1) - 1, (cx + 1).min(self.nx - 1));
        let (y0, y1) = (cy.max(1) - 1, (cy + 1).min(self.ny - 1));
        let mut best: Option<(usize, f32)> = None;
        let mut best_d2 = f32::INFINITY;
        for y in y0..=y1 {
            let row = y * self.nx;
            let (a, b) =
                (*self.start.get(row + x0)? as usize, *self.start.get(row + x1 + 1)? as usize);
            for it in self.items.get(a..b)? {
                let d = [it.p[0] - q[0], it.p[1] - q[1], it.p[2] - q[2]];
                let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                if d2 < best_d2 {
                    best_d2 = d2;
                    best = Some((it.index as usize, d2));
                }
            }
        }
        best
    }

    pub fn cell(&self) -> f32 {
        self.cell
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_agree_with_the_tree_within_one_cell() {
        let mut r = seafuse_sim::testscene::Rng::new(3);
        let pts: Vec<[f32; 3]> = (0..5000)
            .map(|_| {
                [r.range(0.0, 10.0) as f32, r.range(0.0, 8.0) as f32, r.range(0.0, 0.5) as f32]
            })
            .collect();
        let tree = Tree::new(&pts);
        let cols = ColumnIndex::new(&pts, 0.2);
        let mut exact = 0;
        for _ in 0..2000 {
            let q =
                [r.range(-1.0, 11.0) as f32, r.range(-1.0, 9.0) as f32, r.range(-0.3, 0.8) as f32];
            let (ti, td) = tree.nearest(&q).unwrap();
            match cols.nearest(&q) {
                Some((ci, cd)) => {
                    assert!(cd >= td);
                    if td <= 0.2 * 0.2 {
                        assert_eq!(cd, td, "{q:?}: {ci} vs {ti}");
                        exact += 1;
                    }
                }
                None => assert!(td > 0.2 * 0.2, "{q:?} missed a point {td} away"),
            }
        }
        assert!(exact > 100);
    }
}
