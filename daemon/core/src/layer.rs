//! Coverage and change as regular grids of `f32` cells, for the log to
//! draw them (`foxglove.Grid`) where the soundings are. Pure.
//!
//! [`Layers`] is fed on the service's core task, where the swaths arrive:
//! every swath's accepted soundings where the navigation put them
//! (coverage: a cell is far coarser than the registration's corrections,
//! so the grid needs no correction and counts every swath from the first
//! ping), and every fused swath's judged soundings (change: it needs the
//! model's distances). Each costs a cell update per sounding. When a grid
//! is due (every [`LAYERS_PERIOD_NS`] of data time: coverage on the
//! swaths', change on the fused swaths') the caller takes a snapshot (a
//! copy of the counts, or the judged cells) and hands it to the log thread,
//! which makes the cells and encodes them. So the grids depend on the data
//! alone, in the order it came, and never on what a log queue dropped.
//!
//! Cells are row-major from the lower-left corner (column = model x, row =
//! model y), so a cell's index is `row * columns + column`. A cell with no
//! value (outside the footprint, or not judged) is NaN, which Foxglove leaves
//! uncoloured.

use crate::change::{ChangeCell, ChangeGrid, ChangeParams};
use crate::coverage::Footprint;
use crate::onboard::FusedSwath;
use crate::sounding::Swath;
use crate::transform::Mat4;
use std::sync::Arc;

/// Cells a layer may have. A footprint with more is drawn with coarser
/// cells (whole multiples of `coverage.cell_m`), and so is a change grid
/// spread over a long line: the message stays a few MB, and copying it
/// out stays milliseconds.
pub const MAX_LAYER_CELLS: usize = 1 << 20;

/// Data time between two logged grids, ns.
pub const LAYERS_PERIOD_NS: i64 = 10_000_000_000;

/// Navigated positions kept while the footprint is not there yet, at most
/// (the same bound as the modem's coverage keeps).
pub const MAX_WAITING_POSITIONS: usize = crate::onsite::MAX_WAITING_SOUNDINGS;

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

/// The smallest whole factor that brings a `w` × `h` grid to at most
/// [`MAX_LAYER_CELLS`] cells of `factor` × factor. The cell count only
/// falls as the factor grows, so a bisection between a lower bound
/// (`sqrt(w h / MAX)`, and the longer side over MAX) and the longer side
/// (one cell) finds it in a few dozen steps however large the grid.
fn coarsening(w: usize, h: usize) -> usize {
    let fits = |f: usize| w.div_ceil(f).saturating_mul(h.div_ceil(f)) <= MAX_LAYER_CELLS;
    let area = (w as f64 * h as f64 / MAX_LAYER_CELLS as f64).sqrt() as usize;
    // Below `lo` nothing fits (the f64 root is floored, so it stays a bound).
    let mut lo = area.max(w.max(h) / MAX_LAYER_CELLS).max(1);
    let mut hi = w.max(h).max(1);
    if fits(lo) {
        return lo;
    }
    // Invariant: `lo` does not fit, `hi` does.
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if fits(mid) { hi = mid } else { lo = mid }
    }
    hi
}

/// The model's footprint at the layer's resolution: `factor` × factor
/// footprint cells make one layer cell, so that it has at most
/// [`MAX_LAYER_CELLS`].
#[derive(Debug, Clone, PartialEq)]
pub struct LayerFootprint {
    pub origin: [f64; 2],
    pub cell_m: f64,
    pub nx: usize,
    pub ny: usize,
    pub factor: usize,
    inside: Vec<bool>,
}

impl LayerFootprint {
    /// `f` coarsened to fit [`MAX_LAYER_CELLS`]; a layer cell is in the
    /// footprint when any of its footprint cells is.
    pub fn new(f: &Footprint) -> Self {
        let factor = coarsening(f.nx, f.ny);
        let (nx, ny) = (f.nx.div_ceil(factor), f.ny.div_ceil(factor));
        let mut inside = vec![false; nx * ny];
        for k in (0..f.inside.len()).filter(|&k| f.is_inside(k)) {
            let (i, j) = ((k % f.nx) / factor, (k / f.nx) / factor);
            if let Some(c) = inside.get_mut(j * nx + i) {
                *c = true;
            }
        }
        LayerFootprint {
            origin: f.origin,
            cell_m: f.cell_m * factor as f64,
            nx,
            ny,
            factor,
            inside,
        }
    }

    fn index(&self, x: f64, y: f64) -> Option<usize> {
        let i = ((x - self.origin[0]) / self.cell_m).floor();
        let j = ((y - self.origin[1]) / self.cell_m).floor();
        if !(i >= 0.0 && j >= 0.0 && (i as usize) < self.nx && (j as usize) < self.ny) {
            return None;
        }
        let k = j as usize * self.nx + i as usize;
        self.inside.get(k).copied().unwrap_or(false).then_some(k)
    }
}

/// Sounding counts over the layer footprint.
#[derive(Debug, Clone)]
struct Coverage {
    /// Shared with the snapshots, which only read it.
    footprint: Arc<LayerFootprint>,
    counts: Vec<u32>,
    soundings: u64,
    /// A layer cell's soundings to count as covered: `coverage.min_soundings`
    /// per footprint cell it is made of.
    min_soundings: u32,
}

impl Coverage {
    fn add(&mut self, x: f64, y: f64) {
        if let Some(k) = self.footprint.index(x, y)
            && let Some(c) = self.counts.get_mut(k)
        {
            *c = c.saturating_add(1);
            self.soundings += 1;
        }
    }
}

/// The coverage counts at one time, for the log thread to draw.
#[derive(Debug, Clone)]
pub struct CoverageSnapshot {
    footprint: Arc<LayerFootprint>,
    counts: Vec<u32>,
    soundings: u64,
    min_soundings: u32,
}

/// The judged change cells at one time, for the log thread to draw.
#[derive(Debug, Clone)]
pub struct ChangeSnapshot {
    cells: Vec<ChangeCell>,
    params: ChangeParams,
}

/// The next due time of a grid on its own data time.
#[derive(Debug, Default)]
struct Due(Option<i64>);

impl Due {
    /// Due at the first time seen, then every [`LAYERS_PERIOD_NS`].
    fn at(&mut self, time_utc_ns: i64) -> bool {
        let due = self.0.is_none_or(|d| time_utc_ns >= d);
        if due {
            self.0 = Some(time_utc_ns.saturating_add(LAYERS_PERIOD_NS));
        }
        due
    }
}

/// The grids the log draws: coverage from the swaths, change from the
/// fused swaths.
#[derive(Debug)]
pub struct Layers {
    coverage: Option<Coverage>,
    /// Navigated positions (model frame x, y) waiting for the footprint.
    waiting: Vec<[f64; 2]>,
    /// Positions past [`MAX_WAITING_POSITIONS`], left out of coverage.
    missed: u64,
    change: Option<ChangeGrid>,
    utm_to_model: Option<Mat4>,
    model_to_utm: Option<Mat4>,
    coverage_due: Due,
    change_due: Due,
}

impl Layers {
    /// `model_to_utm`: `registration.placement`, `None` for a model on the
    /// UTM grid. Change is only drawn with a placement: its soundings are
    /// binned on the registration tracker's own anchor otherwise, which
    /// this does not know.
    /// `utm_to_model`: its inverse.
    pub fn new(model_to_utm: Option<Mat4>, utm_to_model: Option<Mat4>) -> Self {
        let change = model_to_utm.and_then(|_| ChangeGrid::new(ChangeParams::default()).ok());
        Layers {
            coverage: None,
            waiting: Vec::new(),
            missed: 0,
            change,
            utm_to_model,
            model_to_utm,
            coverage_due: Due::default(),
            change_due: Due::default(),
        }
    }

    /// The model's footprint (once read); counts what waited for it.
    pub fn install(&mut self, footprint: LayerFootprint, min_soundings: u32) {
        let per_cell = u32::try_from(footprint.factor.saturating_mul(footprint.factor));
        let n = footprint.nx * footprint.ny;
        let mut c = Coverage {
            footprint: Arc::new(footprint),
            counts: vec![0; n],
            soundings: 0,
            min_soundings: min_soundings.saturating_mul(per_cell.unwrap_or(u32::MAX)),
        };
        for p in std::mem::take(&mut self.waiting) {
            c.add(p[0], p[1]);
        }
        self.coverage = Some(c);
    }

    /// Positions that came before the footprint and did not fit.
    pub fn missed(&self) -> u64 {
        self.missed
    }

    /// One swath: its accepted soundings where the navigation put them.
    /// O(soundings). Returns the coverage snapshot when one is due at the
    /// swath's data time (the first swath, then every
    /// [`LAYERS_PERIOD_NS`]); due times run whether or not the footprint
    /// is there yet, so a dive and its replay log grids at the same times.
    pub fn add_swath(&mut self, swath: &Swath) -> Option<CoverageSnapshot> {
        for s in swath.accepted() {
            let p = [s.easting, s.northing, -s.depth];
            let q = match &self.utm_to_model {
                Some(m) => crate::transform::apply(m, p),
                None => p,
            };
            match self.coverage.as_mut() {
                Some(c) => c.add(q[0], q[1]),
                None if self.waiting.len() < MAX_WAITING_POSITIONS => {
                    self.waiting.push([q[0], q[1]]);
                }
                None => self.missed += 1,
            }
        }
        if !self.coverage_due.at(swath.time_utc_ns) {
            return None;
        }
        let c = self.coverage.as_ref()?;
        Some(CoverageSnapshot {
            footprint: Arc::clone(&c.footprint),
            counts: c.counts.clone(),
            soundings: c.soundings,
            min_soundings: c.min_soundings,
        })
    }

    /// One fused swath: the signed distances of its accepted soundings.
    /// O(soundings). Returns the change snapshot when one is due at the
    /// fused swath's data time (the first, then every [`LAYERS_PERIOD_NS`]).
    pub fn add_fused(&mut self, f: &FusedSwath) -> Option<ChangeSnapshot> {
        let change = self.change.as_mut()?;
        // Binned where fusion measured the distance, as the modem's change is.
        for ((s, m), fu) in f.swath.soundings.iter().zip(&f.in_model).zip(&f.fused) {
            let Some(fu) = fu else { continue };
            if !s.flags.accepted() || !fu.distance.is_finite() {
                continue;
            }
            let sigma = f64::from(fu.model_sigma);
            change.add(m[0], m[1], f64::from(fu.distance), f64::from(s.uncertainty), sigma);
        }
        if !self.change_due.at(f.swath.time_utc_ns) {
            return None;
        }
        Some(ChangeSnapshot { cells: change.cells(), params: change.params() })
    }

    /// Model frame → UTM; `None`: the model is on the UTM grid.
    pub fn model_to_utm(&self) -> Option<&Mat4> {
        self.model_to_utm.as_ref()
    }
}

impl CoverageSnapshot {
    /// Bytes it holds (the counts), for the log queue's bound.
    pub fn bytes(&self) -> usize {
        self.counts.len() * std::mem::size_of::<u32>()
    }

    /// Sounding counts per layer cell (field `soundings`), with the
    /// figures its cells give exactly: footprint cells (the non-NaN ones),
    /// covered cells (at least `min_soundings`) and soundings (their sum).
    pub fn layer(&self) -> (CellLayer, serde_json::Value) {
        let f = &self.footprint;
        let (mut cells, mut covered) = (0usize, 0usize);
        let values = (0..f.nx * f.ny)
            .map(|k| match (f.inside.get(k), self.counts.get(k)) {
                (Some(true), Some(&n)) => {
                    cells += 1;
                    covered += usize::from(n >= self.min_soundings);
                    n as f32
                }
                _ => f32::NAN,
            })
            .collect();
        let summary = serde_json::json!({
            "cell_m": f.cell_m,
            "footprint_cell_m": f.cell_m / f.factor as f64,
            "min_soundings": self.min_soundings,
            "footprint_cells": cells,
            "covered_cells": covered,
            "soundings": self.soundings,
        });
        let layer = CellLayer {
            origin: f.origin,
            cell_m: f.cell_m,
            columns: f.nx,
            rows: f.ny,
            fields: &["soundings"],
            values,
        };
        (layer, summary)
    }
}

impl ChangeSnapshot {
    /// Bytes it holds (the cells), for the log queue's bound.
    pub fn bytes(&self) -> usize {
        self.cells.len() * std::mem::size_of::<ChangeCell>()
    }

    /// Judged change cells over their bounding box: mean signed distance
    /// (m) and whether the cell has changed (1) or not (0). A box past
    /// [`MAX_LAYER_CELLS`] is drawn with `factor` × factor cells in one:
    /// the mean of their means, changed if any of them is. The summary
    /// counts the cells the message holds (`cells`, `changed_cells`), and
    /// the judged cells they are made of (`judged_cells`,
    /// `judged_changed_cells`), which differ once coarsened.
    pub fn layer(&self) -> Option<(CellLayer, serde_json::Value)> {
        let cells = &self.cells;
        let first = cells.first()?;
        let (mut lo, mut hi) = (first.ij, first.ij);
        for c in cells {
            lo = [lo[0].min(c.ij[0]), lo[1].min(c.ij[1])];
            hi = [hi[0].max(c.ij[0]), hi[1].max(c.ij[1])];
        }
        let span = |a: i64, b: i64| usize::try_from(b.checked_sub(a)?.checked_add(1)?).ok();
        let (w, h) = (span(lo[0], hi[0])?, span(lo[1], hi[1])?);
        let factor = coarsening(w, h);
        let (columns, rows) = (w.div_ceil(factor), h.div_ceil(factor));
        // Per layer cell: sum of means, cells, changed.
        let mut acc = vec![(0.0f64, 0u32, false); columns * rows];
        let mut judged_changed = 0usize;
        for c in cells {
            let i = usize::try_from(c.ij[0] - lo[0]).unwrap_or(0) / factor;
            let j = usize::try_from(c.ij[1] - lo[1]).unwrap_or(0) / factor;
            if let Some(a) = acc.get_mut(j * columns + i) {
                a.0 += c.mean_m;
                a.1 += 1;
                a.2 |= c.changed;
            }
            judged_changed += usize::from(c.changed);
        }
        let (mut held, mut changed) = (0usize, 0usize);
        let mut values = Vec::with_capacity(acc.len() * 2);
        for (sum, n, ch) in acc {
            if n == 0 {
                values.extend([f32::NAN, f32::NAN]);
            } else {
                held += 1;
                changed += usize::from(ch);
                values.extend([(sum / f64::from(n)) as f32, if ch { 1.0 } else { 0.0 }]);
            }
        }
        let fine = self.params.cell_m;
        let summary = serde_json::json!({
            "cell_m": fine * factor as f64,
            "change_cell_m": fine,
            "k": self.params.k,
            "cells": held,
            "changed_cells": changed,
            "judged_cells": cells.len(),
            "judged_changed_cells": judged_changed,
        });
        let layer = CellLayer {
            origin: [lo[0] as f64 * fine, lo[1] as f64 * fine],
            cell_m: fine * factor as f64,
            columns,
            rows,
            fields: &["mean_m", "changed"],
            values,
        };
        Some((layer, summary))
    }
}

impl CellLayer {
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
    use crate::coverage::Footprint;

    fn snapshot(layers: &Layers) -> CoverageSnapshot {
        let c = layers.coverage.as_ref().unwrap();
        CoverageSnapshot {
            footprint: Arc::clone(&c.footprint),
            counts: c.counts.clone(),
            soundings: c.soundings,
            min_soundings: c.min_soundings,
        }
    }

    fn change(layers: &Layers) -> ChangeSnapshot {
        let g = layers.change.as_ref().unwrap();
        ChangeSnapshot { cells: g.cells(), params: g.params() }
    }

    #[test]
    fn the_factor_is_the_smallest_that_fits() {
        for (w, h) in [(1, 1), (1024, 1024), (1025, 1024), (2048, 1024), (3000, 7), (1 << 30, 1)] {
            let f = coarsening(w, h);
            let cells = |f: usize| w.div_ceil(f) * h.div_ceil(f);
            assert!(cells(f) <= MAX_LAYER_CELLS, "{w} x {h}: {f}");
            assert!(f == 1 || cells(f - 1) > MAX_LAYER_CELLS, "{w} x {h}: {f}");
        }
    }

    #[test]
    fn a_large_footprint_is_drawn_coarser_and_keeps_its_cells() {
        // 2048 x 1024 footprint cells: twice the bound, so 2 x 2 per layer cell.
        let f = Footprint {
            origin: [0.0, 0.0],
            cell_m: 0.25,
            nx: 2048,
            ny: 1024,
            inside: (0..2048 * 1024).map(|k| k % 2048 < 3).collect(),
            cells: 3 * 1024,
        };
        let l = LayerFootprint::new(&f);
        assert_eq!((l.factor, l.nx, l.ny, l.cell_m), (2, 1024, 512, 0.5));
        assert!(l.nx * l.ny <= MAX_LAYER_CELLS);
        let mut layers = Layers::new(None, None);
        layers.waiting.push([0.1, 0.1]);
        layers.install(l, 5);
        let c = layers.coverage.as_mut().unwrap();
        c.add(0.6, 0.1);
        c.add(600.0, 0.1);
        let (grid, summary) = snapshot(&layers).layer();
        assert_eq!((grid.columns, grid.rows), (1024, 512));
        assert_eq!(&grid.values[..2], &[1.0, 1.0]);
        assert!(grid.values[2].is_nan(), "outside the footprint");
        assert_eq!(summary["footprint_cells"], 2 * 512);
        assert_eq!(
            (summary["soundings"].as_u64(), summary["min_soundings"].as_u64()),
            (Some(2), Some(20))
        );
    }

    #[test]
    fn coverage_counts_navigated_swaths_and_is_due_on_their_time() {
        let f = Footprint {
            origin: [0.0, 0.0],
            cell_m: 1.0,
            nx: 4,
            ny: 4,
            inside: vec![true; 16],
            cells: 16,
        };
        let mut layers = Layers::new(None, None);
        let sounding = |e: f64, n: f64| crate::sounding::Sounding {
            easting: e,
            northing: n,
            ..crate::filters::testutil::sounding(0, 0, 0.0, 1.0, 0.0)
        };
        let swath = |t: i64| Swath {
            ping: 0,
            time_utc_ns: t,
            pose: Default::default(),
            utm_zone: 33,
            soundings: vec![sounding(0.5, 0.5), sounding(2.5, 1.5), sounding(9.0, 9.0)],
        };
        // Before the footprint: due, but nothing to draw yet; counted later.
        assert!(layers.add_swath(&swath(0)).is_none());
        layers.install(LayerFootprint::new(&f), 1);
        assert!(layers.add_swath(&swath(LAYERS_PERIOD_NS - 1)).is_none(), "not due");
        let s = layers.add_swath(&swath(LAYERS_PERIOD_NS)).unwrap();
        let (grid, summary) = s.layer();
        assert_eq!((grid.values[0], grid.values[6]), (3.0, 3.0));
        assert_eq!(summary["soundings"], 6);
        assert!(s.bytes() >= 16 * 4);
    }

    #[test]
    fn change_cells_cover_the_judged_box() {
        let m = [
            [0.0, -2.0, 0.0, 10.0],
            [2.0, 0.0, 0.0, 20.0],
            [0.0, 0.0, 2.0, -5.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let mut layers = Layers::new(Some(m), None);
        let g = layers.change.as_mut().unwrap();
        let c = g.params().cell_m;
        for _ in 0..g.params().min_soundings.max(1) {
            g.add(-0.2 * c, 0.1 * c, 0.3, 0.01, 0.01);
            g.add(1.5 * c, 1.2 * c, 0.0, 0.01, 0.01);
        }
        let (l, summary) = change(&layers).layer().unwrap();
        assert_eq!((l.columns, l.rows, l.origin), (3, 2, [-c, 0.0]));
        assert_eq!(&l.values[0..2], &[0.3, 1.0]);
        assert_eq!(&l.values[10..12], &[0.0, 0.0]);
        assert!(l.values[2].is_nan());
        assert_eq!(
            (summary["cells"].as_u64(), summary["changed_cells"].as_u64()),
            (Some(2), Some(1))
        );
        let p = l.placement(Some(&m));
        assert!((p.yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12 && p.scale == 2.0);
    }

    #[test]
    fn a_wide_change_box_is_coarsened_and_counts_the_cells_it_holds() {
        let mut layers = Layers::new(Some(crate::transform::IDENTITY), None);
        let g = layers.change.as_mut().unwrap();
        let (c, n) = (g.params().cell_m, g.params().min_soundings.max(1));
        // Two judged cells side by side, and one far off: a box of
        // 3000 x 1000 fine cells, more than the bound, so 2 x 2 in one.
        let w = 3000.0;
        for _ in 0..n {
            g.add(0.5 * c, 0.5 * c, 0.4, 0.01, 0.01);
            g.add(1.5 * c, 0.5 * c, 0.0, 0.01, 0.01);
            g.add((w - 0.5) * c, 999.5 * c, 0.0, 0.01, 0.01);
        }
        assert!(w * c > 512.0, "wider than 512 m at 0.5 m cells");
        let (l, summary) = change(&layers).layer().unwrap();
        assert_eq!((l.columns, l.rows, l.cell_m), (1500, 500, 2.0 * c));
        assert!((l.values[0] - 0.2).abs() < 1e-6 && l.values[1] == 1.0, "mean of the means");
        let held = l.values.chunks(2).filter(|v| v[0].is_finite()).count();
        let changed = l.values.chunks(2).filter(|v| v[1] == 1.0).count();
        assert_eq!((held, changed), (2, 1));
        assert_eq!(
            (summary["cells"].as_u64(), summary["changed_cells"].as_u64()),
            (Some(2), Some(1))
        );
        assert_eq!(summary["judged_cells"], 3);
    }

    #[test]
    fn grids_are_due_on_data_time() {
        let mut due = Due::default();
        assert!(due.at(0));
        assert!(!due.at(LAYERS_PERIOD_NS - 1));
        assert!(due.at(LAYERS_PERIOD_NS));
    }
}
