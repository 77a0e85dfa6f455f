//! Coverage of the photogrammetry model's footprint by accepted soundings:
//! what the operator needs to know before recovering the vehicle.
//!
//! The footprint is the set of horizontal grid cells (default 0.25 m) that
//! hold at least one model point. Each accepted sounding adds one to the
//! count of the cell it falls in; cells outside the footprint are ignored.
//! A footprint cell is covered when it holds at least `min_soundings`.
//! The largest uncovered patch is the biggest 4-connected set of uncovered
//! footprint cells (its area and the centre of its cells), which is where
//! the next line should go.
//!
//! Coordinates are the model's frame (x, y horizontal, metres); the caller
//! brings soundings into it (the registration correction, or the model's
//! placement on the UTM grid). Pure and deterministic: cells are visited in
//! row order, components are numbered in that order.

use crate::sounding::Swath;
use serde::Serialize;

/// Grid cell size and the soundings a cell needs to count as covered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoverageParams {
    pub cell_m: f64,
    pub min_soundings: u32,
}

impl Default for CoverageParams {
    fn default() -> Self {
        CoverageParams { cell_m: 0.25, min_soundings: 5 }
    }
}

#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum CoverageError {
    #[error("coverage.cell_m = {0}: must be a positive number of metres")]
    BadCell(f64),
    #[error("the model footprint would need {0} cells of this size (at most 16 M)")]
    TooManyCells(u64),
    #[error("the model has no points to take a footprint from")]
    EmptyModel,
}

/// Cells that hold model points.
#[derive(Debug, Clone, PartialEq)]
pub struct Footprint {
    /// Lower-left corner of cell (0, 0), model frame, metres.
    pub origin: [f64; 2],
    pub cell_m: f64,
    pub nx: usize,
    pub ny: usize,
    /// Row-major (`j * nx + i`), true where the model has points.
    pub inside: Vec<bool>,
    pub cells: usize,
}

const MAX_CELLS: u64 = 16 << 20;

impl Footprint {
    /// The footprint of `points` (x, y of the model points).
    pub fn from_points(points: &[[f64; 2]], cell_m: f64) -> Result<Self, CoverageError> {
        if !(cell_m.is_finite() && cell_m > 0.0) {
            return Err(CoverageError::BadCell(cell_m));
        }
        let finite = || points.iter().filter(|p| p[0].is_finite() && p[1].is_finite());
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for p in finite() {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if lo[0] > hi[0] {
            return Err(CoverageError::EmptyModel);
        }
        let origin = lo.map(|v| (v / cell_m).floor() * cell_m);
        let nx = ((hi[0] - origin[0]) / cell_m).floor() as u64 + 1;
        let ny = ((hi[1] - origin[1]) / cell_m).floor() as u64 + 1;
        if nx.saturating_mul(ny) > MAX_CELLS {
            return Err(CoverageError::TooManyCells(nx.saturating_mul(ny)));
        }
        let (nx, ny) = (nx as usize, ny as usize);
        let mut f = Footprint { origin, cell_m, nx, ny, inside: vec![false; nx * ny], cells: 0 };
        for p in finite() {
            if let Some(k) = f.index(p[0], p[1])
                && let Some(c) = f.inside.get_mut(k)
                && !*c
            {
                *c = true;
                f.cells += 1;
            }
        }
        Ok(f)
    }

    /// Row-major index of the cell holding (x, y), if on the grid.
    pub fn index(&self, x: f64, y: f64) -> Option<usize> {
        let i = ((x - self.origin[0]) / self.cell_m).floor();
        let j = ((y - self.origin[1]) / self.cell_m).floor();
        if !(i >= 0.0 && j >= 0.0 && (i as usize) < self.nx && (j as usize) < self.ny) {
            return None;
        }
        Some(j as usize * self.nx + i as usize)
    }

    /// Centre of cell (i, j), model frame.
    pub fn centre(&self, i: usize, j: usize) -> [f64; 2] {
        [
            self.origin[0] + (i as f64 + 0.5) * self.cell_m,
            self.origin[1] + (j as f64 + 0.5) * self.cell_m,
        ]
    }

    pub fn is_inside(&self, k: usize) -> bool {
        self.inside.get(k).copied().unwrap_or(false)
    }
}

/// An uncovered patch of the footprint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Gap {
    pub cells: usize,
    pub area_m2: f64,
    /// Mean of its cells' centres, model frame, metres.
    pub centre: [f64; 2],
    /// Bounding box of its cells, model frame: [x_min, y_min, x_max, y_max].
    pub bounds: [f64; 4],
}

/// What the operator is told.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CoverageSummary {
    pub cell_m: f64,
    pub min_soundings: u32,
    pub footprint_cells: usize,
    pub footprint_area_m2: f64,
    pub covered_cells: usize,
    /// Covered footprint cells / footprint cells (0 for an empty footprint).
    pub covered_fraction: f64,
    /// Accepted soundings that fell in the footprint.
    pub soundings: u64,
    pub gaps: usize,
    pub largest_gap: Option<Gap>,
}

/// Soundings per footprint cell, kept while the survey runs.
#[derive(Debug, Clone)]
pub struct CoverageGrid {
    pub footprint: Footprint,
    pub params: CoverageParams,
    counts: Vec<u32>,
    soundings: u64,
}

impl CoverageGrid {
    pub fn new(footprint: Footprint, params: CoverageParams) -> Self {
        let n = footprint.inside.len();
        CoverageGrid { footprint, params, counts: vec![0; n], soundings: 0 }
    }

    /// A grid over the footprint of `model_xy` with `params.cell_m` cells.
    pub fn from_model(
        model_xy: &[[f64; 2]],
        params: CoverageParams,
    ) -> Result<Self, CoverageError> {
        Ok(Self::new(Footprint::from_points(model_xy, params.cell_m)?, params))
    }

    /// Counts one accepted sounding at (x, y), model frame. Returns whether it hit the footprint.
    pub fn add(&mut self, x: f64, y: f64) -> bool {
        let Some(k) = self.footprint.index(x, y).filter(|&k| self.footprint.is_inside(k)) else {
            return false;
        };
        if let Some(c) = self.counts.get_mut(k) {
            *c = c.saturating_add(1);
            self.soundings += 1;
        }
        true
    }

    /// Counts the accepted soundings of a swath; `to_model` maps the raw
    /// sounding (easting, northing, z up) into the model frame (row-major
    /// 4×4; `None` = the model is on the UTM grid already).
    pub fn add_swath(&mut self, swath: &Swath, to_model: Option<&[[f64; 4]; 4]>) {
        for s in swath.accepted() {
            let p = [s.easting, s.northing, -s.depth];
            let q = match to_model {
                Some(m) => crate::transform::apply(m, p),
                None => p,
            };
            self.add(q[0], q[1]);
        }
    }

    pub fn count(&self, i: usize, j: usize) -> Option<u32> {
        if i >= self.footprint.nx || j >= self.footprint.ny {
            return None;
        }
        self.counts.get(j * self.footprint.nx + i).copied()
    }

    fn covered(&self, k: usize) -> bool {
        self.counts.get(k).is_some_and(|&c| c >= self.params.min_soundings)
    }

    /// Uncovered footprint patches, largest first (ties: first in row order).
    pub fn gaps(&self) -> Vec<Gap> {
        let f = &self.footprint;
        let mut seen = vec![false; f.inside.len()];
        let mut gaps = Vec::new();
        let mut stack = Vec::new();
        for start in 0..f.inside.len() {
            if seen[start] || !f.is_inside(start) || self.covered(start) {
                continue;
            }
            seen[start] = true;
            stack.push(start);
            let (mut n, mut sx, mut sy) = (0usize, 0.0, 0.0);
            let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
            while let Some(k) = stack.pop() {
                let (i, j) = (k % f.nx, k / f.nx);
                let c = f.centre(i, j);
                n += 1;
                sx += c[0];
                sy += c[1];
                b = [b[0].min(c[0]), b[1].min(c[1]), b[2].max(c[0]), b[3].max(c[1])];
                let mut next = |k2: usize| {
                    if !seen[k2] && f.is_inside(k2) && !self.covered(k2) {
                        seen[k2] = true;
                        stack.push(k2);
                    }
                };
                if i > 0 {
                    next(k - 1);
                }
                if i + 1 < f.nx {
                    next(k + 1);
                }
                if j > 0 {
                    next(k - f.nx);
                }
                if j + 1 < f.ny {
                    next(k + f.nx);
                }
            }
            let h = 0.5 * f.cell_m;
            gaps.push(Gap {
                cells: n,
                area_m2: n as f64 * f.cell_m * f.cell_m,
                centre: [sx / n as f64, sy / n as f64],
                bounds: [b[0] - h, b[1] - h, b[2] + h, b[3] + h],
            });
        }
        // Stable: equal sizes keep row order.
        gaps.sort_by_key(|g| std::cmp::Reverse(g.cells));
        gaps
    }

    pub fn summary(&self) -> CoverageSummary {
        let f = &self.footprint;
        let covered = (0..f.inside.len()).filter(|&k| f.is_inside(k) && self.covered(k)).count();
        let gaps = self.gaps();
        let a = f.cell_m * f.cell_m;
        CoverageSummary {
            cell_m: f.cell_m,
            min_soundings: self.params.min_soundings,
            footprint_cells: f.cells,
            footprint_area_m2: f.cells as f64 * a,
            covered_cells: covered,
            covered_fraction: if f.cells == 0 { 0.0 } else { covered as f64 / f.cells as f64 },
            soundings: self.soundings,
            gaps: gaps.len(),
            largest_gap: gaps.first().copied(),
        }
    }

    /// A coarse character map, north up, at most `width` characters wide:
    /// each character summarises a square block of cells. ` ` no footprint,
    /// `.` under 10 % of its footprint cells covered, `-` under 50 %, `+`
    /// under 90 %, `#` the rest.
    pub fn map(&self, width: usize) -> Vec<String> {
        let f = &self.footprint;
        let block = f.nx.div_ceil(width.max(1)).max(1);
        let cols = f.nx.div_ceil(block);
        let rows = f.ny.div_ceil(block);
        let mut out = Vec::with_capacity(rows);
        for r in (0..rows).rev() {
            let mut line = String::with_capacity(cols);
            for c in 0..cols {
                let (mut inside, mut covered) = (0usize, 0usize);
                for j in r * block..((r + 1) * block).min(f.ny) {
                    for i in c * block..((c + 1) * block).min(f.nx) {
                        let k = j * f.nx + i;
                        if f.is_inside(k) {
                            inside += 1;
                            covered += usize::from(self.covered(k));
                        }
                    }
                }
                let ch = match (covered * 10).checked_div(inside) {
                    None => ' ',
                    Some(0) => '.',
                    Some(1..=4) => '-',
                    Some(5..=8) => '+',
                    Some(_) => '#',
                };
                line.push(ch);
            }
            out.push(line.trim_end().to_string());
        }
        out
    }
}

/// What the health socket answers to `coverage`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct CoverageView {
    /// `disabled`, `no_model`, `tracking`, or why it is off.
    pub state: String,
    pub cell_m: f64,
    pub min_soundings: u32,
    pub footprint_area_m2: f64,
    pub covered_fraction: f64,
    pub soundings: u64,
    pub gaps: usize,
    pub largest_gap_area_m2: Option<f64>,
    pub largest_gap_centre: Option<[f64; 2]>,
    /// Whether soundings are brought into the model frame by a correction
    /// (`corrected`), by the configured placement (`placed`) or taken as they
    /// are on a georeferenced model (`georeferenced`).
    pub frame: String,
    pub map: Vec<String>,
    /// Change since the photogrammetry survey, from the corrected soundings
    /// the on-board registration fused (see [`crate::onsite`]).
    #[serde(default)]
    pub change: crate::change::ChangeView,
}

/// The service's coverage: the grid, the map from raw soundings into the
/// model frame, and the last view (recomputed at most once per status period).
#[derive(Debug, Clone)]
pub struct Tracker {
    grid: CoverageGrid,
    /// UTM → model frame from the configured placement (`None`: georeferenced model).
    placement: Option<[[f64; 4]; 4]>,
    /// The latest accepted registration correction (raw → model frame), when fed.
    correction: Option<[[f64; 4]; 4]>,
    map_width: usize,
}

impl Tracker {
    /// `model_xy`: the model's points (x, y, model frame); `utm_to_model`:
    /// inverse of the model's placement on the grid, `None` for a georeferenced model.
    pub fn new(
        model_xy: &[[f64; 2]],
        params: CoverageParams,
        utm_to_model: Option<[[f64; 4]; 4]>,
        map_width: usize,
    ) -> Result<Self, CoverageError> {
        Ok(Tracker {
            grid: CoverageGrid::from_model(model_xy, params)?,
            placement: utm_to_model,
            correction: None,
            map_width,
        })
    }

    /// The registration's latest accepted correction (raw UTM → model frame):
    /// later swaths are counted where it puts them.
    pub fn set_correction(&mut self, raw_to_model: Option<[[f64; 4]; 4]>) {
        self.correction = raw_to_model;
    }

    pub fn add_swath(&mut self, swath: &Swath) {
        let m = self.correction.as_ref().or(self.placement.as_ref());
        self.grid.add_swath(swath, m);
    }

    /// Accepted soundings' positions (UTM easting, northing, −depth), as
    /// [`Tracker::add_swath`] counts them.
    pub fn add_positions(&mut self, positions: &[[f64; 3]]) {
        let m = self.correction.as_ref().or(self.placement.as_ref());
        for &p in positions {
            let q = match m {
                Some(m) => crate::transform::apply(m, p),
                None => p,
            };
            self.grid.add(q[0], q[1]);
        }
    }

    pub fn grid(&self) -> &CoverageGrid {
        &self.grid
    }

    pub fn view(&self) -> CoverageView {
        let s = self.grid.summary();
        let frame = match (&self.correction, &self.placement) {
            (Some(_), _) => "corrected",
            (None, Some(_)) => "placed",
            (None, None) => "georeferenced",
        };
        CoverageView {
            state: "tracking".into(),
            cell_m: s.cell_m,
            min_soundings: s.min_soundings,
            footprint_area_m2: s.footprint_area_m2,
            covered_fraction: s.covered_fraction,
            soundings: s.soundings,
            gaps: s.gaps,
            largest_gap_area_m2: s.largest_gap.map(|g| g.area_m2),
            largest_gap_centre: s.largest_gap.map(|g| g.centre),
            frame: frame.into(),
            map: self.grid.map(self.map_width),
            change: Default::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(n: usize, cell: f64) -> Vec<[f64; 2]> {
        let mut pts = Vec::new();
        for i in 0..n {
            for j in 0..n {
                pts.push([(i as f64 + 0.5) * cell, (j as f64 + 0.5) * cell]);
            }
        }
        pts
    }

    #[test]
    fn footprint_counts_cells_with_model_points() {
        let f = Footprint::from_points(&square(8, 0.25), 0.25).unwrap();
        assert_eq!((f.nx, f.ny, f.cells), (8, 8, 64));
        let f = Footprint::from_points(&[[0.1, 0.1], [0.12, 0.1], [3.0, 0.1]], 0.25).unwrap();
        assert_eq!(f.cells, 2);
        assert!(Footprint::from_points(&[], 0.25).is_err());
        assert!(Footprint::from_points(&square(2, 1.0), 0.0).is_err());
        assert!(Footprint::from_points(&[[0.0, 0.0], [1e6, 1e6]], 0.01).is_err());
    }

    #[test]
    fn a_strip_left_out_is_the_largest_gap() {
        // 10 m x 10 m footprint, covered except the strip 4 <= x < 6.
        let params = CoverageParams { cell_m: 0.25, min_soundings: 3 };
        let mut g = CoverageGrid::from_model(&square(40, 0.25), params).unwrap();
        for i in 0..400 {
            for j in 0..400 {
                let (x, y) = (i as f64 * 0.025, j as f64 * 0.025);
                if !(4.0..6.0).contains(&x) {
                    g.add(x, y);
                }
            }
        }
        assert!(!g.add(20.0, 20.0));
        let s = g.summary();
        assert_eq!(s.footprint_cells, 1600);
        assert!((s.covered_fraction - 0.8).abs() < 1e-9, "{s:?}");
        assert_eq!(s.gaps, 1);
        let gap = s.largest_gap.unwrap();
        assert_eq!(gap.cells, 8 * 40);
        assert!((gap.area_m2 - 20.0).abs() < 1e-9);
        assert!((gap.centre[0] - 5.0).abs() < 1e-9 && (gap.centre[1] - 5.0).abs() < 1e-9);
        assert_eq!(gap.bounds, [4.0, 0.0, 6.0, 10.0]);
        let map = g.map(20);
        assert_eq!(map.len(), 20);
        assert!(map.iter().all(|l| l == "########....########"), "{map:?}");
    }

    #[test]
    fn too_few_soundings_are_not_coverage() {
        let params = CoverageParams { cell_m: 1.0, min_soundings: 2 };
        let mut g = CoverageGrid::from_model(&square(2, 1.0), params).unwrap();
        g.add(0.5, 0.5);
        assert_eq!(g.summary().covered_cells, 0);
        g.add(0.6, 0.5);
        let s = g.summary();
        assert_eq!((s.covered_cells, s.gaps, s.soundings), (1, 1, 2));
        assert_eq!(s.largest_gap.unwrap().cells, 3);
        assert_eq!(g.count(0, 0), Some(2));
        assert_eq!(g.count(5, 0), None);
    }

    #[test]
    fn separate_gaps_are_separate_components() {
        let params = CoverageParams { cell_m: 1.0, min_soundings: 1 };
        let mut g = CoverageGrid::from_model(&square(5, 1.0), params).unwrap();
        // Cover column 2 only: two gaps of 10 cells; then one more in row 0 of the left gap.
        for j in 0..5 {
            g.add(2.5, j as f64 + 0.5);
        }
        g.add(0.5, 0.5);
        let gaps = g.gaps();
        assert_eq!(gaps.len(), 2);
        assert_eq!((gaps[0].cells, gaps[1].cells), (10, 9));
        assert!((gaps[0].centre[0] - 4.0).abs() < 1e-9);
    }
}
