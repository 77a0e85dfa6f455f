//! The gridded surface: a depth estimate per cell of a square grid on the
//! UTM grid, with its uncertainty, sounding count, S-44 TVU and, where a
//! photogrammetry model is given, the signed difference to it.
//!
//! Incremental: soundings go in one at a time ([`SurfaceGrid::add`], or a
//! swath with [`SurfaceGrid::add_swath`]; the inputs of `seafuse grid` with
//! [`feed`]) in any order, and nothing of a sounding is kept but its share
//! in its cell's running sums ([`node`]). Memory is fixed by the cells the survey touches, not by its
//! length: cells are allocated in blocks of [`BLOCK`] × [`BLOCK`] where the
//! first sounding lands, so a long line over a large site holds only the
//! blocks under its swath. Cell `(i, j)` covers eastings `[i·c, (i+1)·c)`
//! and northings `[j·c, (j+1)·c)` for cell size `c`: grids of the same
//! cell size from different surveys line up.

pub mod feed;
pub mod node;
pub mod raster;
pub mod s44;

use crate::sounding::Swath;
use node::{Estimate, Node};
use std::collections::HashMap;

/// Cells per block side.
pub const BLOCK: i64 = 64;
const BLOCK_CELLS: usize = (BLOCK * BLOCK) as usize;

/// Finest and coarsest cell sizes, m.
pub const MIN_CELL_M: f64 = 0.01;
pub const MAX_CELL_M: f64 = 1000.0;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GridError {
    #[error("cell size {0} m is outside {MIN_CELL_M}..={MAX_CELL_M} m")]
    CellSize(f64),
}

/// The cells a grid has soundings in: `[i0, i1] × [j0, j1]`, inclusive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellExtent {
    pub i0: i64,
    pub j0: i64,
    pub i1: i64,
    pub j1: i64,
}

impl CellExtent {
    pub fn columns(&self) -> u64 {
        (self.i1 - self.i0 + 1) as u64
    }

    pub fn rows(&self) -> u64 {
        (self.j1 - self.j0 + 1) as u64
    }

    fn include(&mut self, i: i64, j: i64) {
        self.i0 = self.i0.min(i);
        self.i1 = self.i1.max(i);
        self.j0 = self.j0.min(j);
        self.j1 = self.j1.max(j);
    }
}

/// A sparse layer of per-cell values in blocks.
#[derive(Debug, Clone)]
struct Blocks<T> {
    cell: f64,
    blocks: HashMap<(i64, i64), Box<[T]>>,
    extent: Option<CellExtent>,
}

impl<T: Copy + Default> Blocks<T> {
    fn new(cell: f64) -> Self {
        Blocks { cell, blocks: HashMap::new(), extent: None }
    }

    /// The cell a position falls in; none off any sane grid (NaN, ±∞).
    fn cell_of(&self, easting: f64, northing: f64) -> Option<(i64, i64)> {
        let (i, j) = ((easting / self.cell).floor(), (northing / self.cell).floor());
        let ok = |v: f64| v.is_finite() && v.abs() < 1e15;
        (ok(i) && ok(j)).then_some((i as i64, j as i64))
    }

    fn at_mut(&mut self, i: i64, j: i64) -> Option<&mut T> {
        let key = (i.div_euclid(BLOCK), j.div_euclid(BLOCK));
        let k = (j.rem_euclid(BLOCK) * BLOCK + i.rem_euclid(BLOCK)) as usize;
        match &mut self.extent {
            Some(e) => e.include(i, j),
            None => self.extent = Some(CellExtent { i0: i, j0: j, i1: i, j1: j }),
        }
        self.blocks
            .entry(key)
            .or_insert_with(|| vec![T::default(); BLOCK_CELLS].into_boxed_slice())
            .get_mut(k)
    }

    fn at(&self, i: i64, j: i64) -> Option<&T> {
        let key = (i.div_euclid(BLOCK), j.div_euclid(BLOCK));
        let k = (j.rem_euclid(BLOCK) * BLOCK + i.rem_euclid(BLOCK)) as usize;
        self.blocks.get(&key)?.get(k)
    }

    fn bytes(&self) -> usize {
        self.blocks.len() * BLOCK_CELLS * std::mem::size_of::<T>()
    }
}

/// The surface being built.
#[derive(Debug, Clone)]
pub struct SurfaceGrid {
    nodes: Blocks<Node>,
    /// Highest photogrammetry point per cell (NaN: none).
    model_top: Blocks<ModelCell>,
    soundings: u64,
    skipped: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct ModelCell(f32);

impl Default for ModelCell {
    fn default() -> Self {
        ModelCell(f32::NAN)
    }
}

/// Everything a product needs of one cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellValues {
    pub estimate: Estimate,
    /// Depth, m, positive down (−elevation).
    pub depth: f64,
    /// S-44 TVU at 95 %, m.
    pub tvu: f64,
    /// Index into [`s44::ORDERS`] of the strictest order met.
    pub order: Option<usize>,
    /// Estimate minus the model's top in the cell, m (positive: the
    /// soundings are above the model); none without model points there.
    pub model_difference: Option<f64>,
}

impl SurfaceGrid {
    pub fn new(cell_m: f64) -> Result<Self, GridError> {
        if !(MIN_CELL_M..=MAX_CELL_M).contains(&cell_m) {
            return Err(GridError::CellSize(cell_m));
        }
        Ok(SurfaceGrid {
            nodes: Blocks::new(cell_m),
            model_top: Blocks::new(cell_m),
            soundings: 0,
            skipped: 0,
        })
    }

    pub fn cell_m(&self) -> f64 {
        self.nodes.cell
    }

    /// Adds one sounding: position on the UTM grid, height (m, positive up)
    /// and vertical TPU (1 σ, m). A sounding without a finite position or a
    /// positive finite TPU is counted as skipped.
    pub fn add(&mut self, easting: f64, northing: f64, elevation: f64, sigma: f64) {
        let ok = elevation.is_finite() && sigma.is_finite() && sigma > 0.0;
        match self.nodes.cell_of(easting, northing).filter(|_| ok) {
            Some((i, j)) => {
                if let Some(n) = self.nodes.at_mut(i, j) {
                    n.add(elevation, sigma);
                    self.soundings += 1;
                }
            }
            None => self.skipped += 1,
        }
    }

    /// Adds a swath's accepted soundings, each moved by `correct` (raw
    /// position → the position to grid, on the UTM grid; identity for none).
    pub fn add_swath(&mut self, swath: &Swath, correct: impl Fn([f64; 3]) -> [f64; 3]) {
        for s in swath.soundings.iter().filter(|s| s.flags.accepted()) {
            let p = correct([s.easting, s.northing, -s.depth]);
            self.add(p[0], p[1], p[2], f64::from(s.uncertainty));
        }
    }

    /// Adds one photogrammetry model point (on the UTM grid): the cell keeps
    /// the highest, the surface a sonar sees from above.
    pub fn add_model_point(&mut self, p: [f64; 3]) {
        if !p[2].is_finite() {
            return;
        }
        if let Some((i, j)) = self.model_top.cell_of(p[0], p[1])
            && let Some(c) = self.model_top.at_mut(i, j)
        {
            let z = p[2] as f32;
            if c.0.is_nan() || z > c.0 {
                c.0 = z;
            }
        }
    }

    pub fn has_model(&self) -> bool {
        !self.model_top.blocks.is_empty()
    }

    /// Soundings gridded, and those skipped as unusable.
    pub fn soundings(&self) -> (u64, u64) {
        (self.soundings, self.skipped)
    }

    /// The cells with soundings.
    pub fn extent(&self) -> Option<CellExtent> {
        self.nodes.extent
    }

    /// Bytes held by the cells (the grid's memory, fixed by the site).
    pub fn bytes(&self) -> usize {
        self.nodes.bytes() + self.model_top.bytes()
    }

    /// The cell's values; none where it has no sounding.
    pub fn cell(&self, i: i64, j: i64) -> Option<CellValues> {
        let estimate = self.nodes.at(i, j).filter(|n| !n.is_empty())?.estimate()?;
        let depth = -estimate.elevation;
        let tvu = s44::tvu95(estimate.uncertainty);
        let top = self.model_top.at(i, j).map(|c| c.0).filter(|z| !z.is_nan());
        Some(CellValues {
            estimate,
            depth,
            tvu,
            order: s44::best_order(depth, tvu),
            model_difference: top.map(|z| estimate.elevation - f64::from(z)),
        })
    }

    /// The S-44 tally over every cell with an estimate.
    pub fn orders(&self) -> s44::OrderTally {
        let mut tally = s44::OrderTally::default();
        // Over the blocks that exist, not the extent: one stray sounding
        // far off the site must not make this a walk over empty cells.
        // Sorted, so that the tally is the same whatever the map's order.
        let mut keys: Vec<(i64, i64)> = self.nodes.blocks.keys().copied().collect();
        keys.sort_unstable();
        for (bi, bj) in keys {
            for k in 0..BLOCK * BLOCK {
                if let Some(c) = self.cell(bi * BLOCK + k % BLOCK, bj * BLOCK + k / BLOCK) {
                    tally.add(c.depth, c.tvu);
                }
            }
        }
        tally
    }

    /// Easting and northing of cell `(i, j)`'s lower-left corner.
    pub fn corner(&self, i: i64, j: i64) -> [f64; 2] {
        [i as f64 * self.nodes.cell, j as f64 * self.nodes.cell]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One sounding kilometres off the site: the S-44 tally stays a walk
    /// over the blocks that exist, and the GeoTIFF is refused before a
    /// byte is written, not compressed tile by empty tile.
    #[test]
    fn a_stray_sounding_far_off_the_site_is_refused_not_walked() {
        use crate::geotiff::GeoTiffError;
        for stray in [[1.0e9, 3_987_000.0], [556_000.0, 4_087_000.0]] {
            let mut g = SurfaceGrid::new(0.25).unwrap();
            g.add(456_000.0, 3_987_000.0, -40.0, 0.05);
            g.add(stray[0], stray[1], -40.0, 0.05);
            assert_eq!(g.orders().cells, 2, "{stray:?}");
            let mut out = std::io::Cursor::new(Vec::new());
            let r = raster::write_geotiff(&mut out, &g, 32633);
            assert!(matches!(r, Err(GeoTiffError::TooLarge)), "{stray:?}: {r:?}");
            assert!(out.get_ref().is_empty(), "{stray:?}");
        }
    }

    #[test]
    fn soundings_land_in_their_cells_and_memory_follows_the_touched_blocks() {
        let mut g = SurfaceGrid::new(0.5).unwrap();
        g.add(100.2, 200.7, -10.0, 0.05);
        g.add(100.4, 200.6, -10.1, 0.05);
        g.add(-0.1, -0.1, -3.0, 0.05);
        g.add(f64::NAN, 0.0, -3.0, 0.05);
        g.add(0.0, 0.0, -3.0, 0.0);
        assert_eq!(g.soundings(), (3, 2));
        let e = g.extent().unwrap();
        assert_eq!((e.i0, e.j0, e.i1, e.j1), (-1, -1, 200, 401));
        let c = g.cell(200, 401).unwrap();
        assert_eq!(c.estimate.count, 2);
        assert!((c.depth - 10.05).abs() < 1e-9);
        assert!(g.cell(-1, -1).is_some() && g.cell(0, 0).is_none());
        // Two blocks, not the 202 × 403 cells of the extent.
        assert_eq!(g.bytes(), 2 * BLOCK_CELLS * std::mem::size_of::<Node>());
        assert_eq!(g.corner(200, 401), [100.0, 200.5]);
        g.add_model_point([100.3, 200.6, -10.5]);
        g.add_model_point([100.3, 200.6, -10.3]);
        let d = g.cell(200, 401).unwrap().model_difference.unwrap();
        assert!((d - 0.25).abs() < 1e-6, "{d}");
        assert_eq!(g.orders().cells, 2);
    }

    #[test]
    fn cell_sizes_are_checked() {
        assert_eq!(SurfaceGrid::new(0.0).unwrap_err(), GridError::CellSize(0.0));
        assert!(SurfaceGrid::new(f64::NAN).is_err());
    }
}
