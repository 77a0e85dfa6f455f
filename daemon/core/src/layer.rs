//! Coverage and change as regular grids of `f32` cells, for the log to
//! draw them (`foxglove.Grid`) where the soundings are. Pure.
//!
//! [`Layers`] is fed the swaths the on-board registration corrected and
//! fused, one at a time, in their order: each costs a cell update per
//! sounding. The whole-grid work (copying cells out, encoding) happens only
//! when a grid is due ([`Layers::due`], every [`LAYERS_PERIOD_NS`] of
//! fused data time), and the service does it on the log thread, off the
//! ping path. Both grids depend on the fused swaths alone, so a replay
//! gives them bit for bit.
//!
//! Cells are row-major from the lower-left corner (column = model x, row =
//! model y), so a cell's index is `row * columns + column`. A cell with no
//! value (outside the footprint, or not judged) is NaN, which Foxglove leaves
//! uncoloured.

use crate::change::{ChangeGrid, ChangeParams};
use crate::coverage::Footprint;
use crate::onboard::FusedSwath;
use crate::transform::Mat4;

/// Cells a layer may have. A footprint with more is drawn with coarser
/// cells (whole multiples of `coverage.cell_m`), and so is a change grid
/// spread over a long line: the message stays a few MB, and copying it
/// out stays milliseconds.
pub const MAX_LAYER_CELLS: usize = 1 << 20;

/// Data time between two logged grids, ns.
pub const LAYERS_PERIOD_NS: i64 = 10_000_000_000;

/// Corrected positions kept while the footprint is not there yet, at most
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
    /// `f` coarsened until it fits [`MAX_LAYER_CELLS`]; a layer cell is in
    /// the footprint when any of its footprint cells is.
    pub fn new(f: &Footprint) -> Self {
        let mut factor = 1usize;
        while f.nx.div_ceil(factor).saturating_mul(f.ny.div_ceil(factor)) > MAX_LAYER_CELLS {
            factor += 1;
        }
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
    footprint: LayerFootprint,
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

/// The grids the log draws, kept from the fused swaths.
#[derive(Debug)]
pub struct Layers {
    coverage: Option<Coverage>,
    /// Corrected positions (model frame x, y) waiting for the footprint.
    waiting: Vec<[f64; 2]>,
    /// Positions past [`MAX_WAITING_POSITIONS`], left out of coverage.
    missed: u64,
    change: Option<ChangeGrid>,
    utm_to_model: Option<Mat4>,
    model_to_utm: Option<Mat4>,
    next_ns: Option<i64>,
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
            next_ns: None,
        }
    }

    /// The model's footprint (once read); counts what waited for it.
    pub fn install(&mut self, footprint: LayerFootprint, min_soundings: u32) {
        let per_cell = u32::try_from(footprint.factor.saturating_mul(footprint.factor));
        let n = footprint.nx * footprint.ny;
        let mut c = Coverage {
            footprint,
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

    /// One fused swath: its accepted soundings where the correction put
    /// them (coverage) and their signed distances (change). O(soundings).
    pub fn add_fused(&mut self, f: &FusedSwath) {
        let accepted = f.swath.soundings.iter().map(|s| s.flags.accepted());
        for (ok, p) in accepted.clone().zip(&f.corrected) {
            if !ok {
                continue;
            }
            let q = match &self.utm_to_model {
                Some(m) => crate::transform::apply(m, *p),
                None => *p,
            };
            match self.coverage.as_mut() {
                Some(c) => c.add(q[0], q[1]),
                None if self.waiting.len() < MAX_WAITING_POSITIONS => {
                    self.waiting.push([q[0], q[1]]);
                }
                None => self.missed += 1,
            }
        }
        let Some(change) = self.change.as_mut() else { return };
        // Binned where fusion measured the distance, as the modem's change is.
        for ((s, m), fu) in f.swath.soundings.iter().zip(&f.in_model).zip(&f.fused) {
            let Some(fu) = fu else { continue };
            if !s.flags.accepted() || !fu.distance.is_finite() {
                continue;
            }
            let sigma = f64::from(fu.model_sigma);
            change.add(m[0], m[1], f64::from(fu.distance), f64::from(s.uncertainty), sigma);
        }
    }

    /// Whether the grids are due at a fused swath's data time: the first
    /// fused swath, then every [`LAYERS_PERIOD_NS`].
    pub fn due(&mut self, time_utc_ns: i64) -> bool {
        let due = self.next_ns.is_none_or(|d| time_utc_ns >= d);
        if due {
            self.next_ns = Some(time_utc_ns.saturating_add(LAYERS_PERIOD_NS));
        }
        due
    }

    /// Model frame → UTM; `None`: the model is on the UTM grid.
    pub fn model_to_utm(&self) -> Option<&Mat4> {
        self.model_to_utm.as_ref()
    }

    /// Sounding counts per layer cell (field `soundings`), with the
    /// figures its cells give exactly: footprint cells (the non-NaN ones),
    /// covered cells (at least `min_soundings`) and soundings (their sum).
    pub fn coverage(&self) -> Option<(CellLayer, serde_json::Value)> {
        let c = self.coverage.as_ref()?;
        let f = &c.footprint;
        let (mut cells, mut covered) = (0usize, 0usize);
        let values = (0..f.nx * f.ny)
            .map(|k| match (f.inside.get(k), c.counts.get(k)) {
                (Some(true), Some(&n)) => {
                    cells += 1;
                    covered += usize::from(n >= c.min_soundings);
                    n as f32
                }
                _ => f32::NAN,
            })
            .collect();
        let summary = serde_json::json!({
            "cell_m": f.cell_m,
            "footprint_cell_m": f.cell_m / f.factor as f64,
            "min_soundings": c.min_soundings,
            "footprint_cells": cells,
            "covered_cells": covered,
            "soundings": c.soundings,
        });
        let layer = CellLayer {
            origin: f.origin,
            cell_m: f.cell_m,
            columns: f.nx,
            rows: f.ny,
            fields: &["soundings"],
            values,
        };
        Some((layer, summary))
    }

    /// Judged change cells over their bounding box: mean signed distance
    /// (m) and whether the cell has changed (1) or not (0). A box past
    /// [`MAX_LAYER_CELLS`] is drawn with `factor` × factor cells in one:
    /// the mean of their means, changed if any of them is.
    pub fn change(&self) -> Option<(CellLayer, serde_json::Value)> {
        let grid = self.change.as_ref()?;
        let cells = grid.cells();
        let first = cells.first()?;
        let (mut lo, mut hi) = (first.ij, first.ij);
        for c in &cells {
            lo = [lo[0].min(c.ij[0]), lo[1].min(c.ij[1])];
            hi = [hi[0].max(c.ij[0]), hi[1].max(c.ij[1])];
        }
        let span = |a: i64, b: i64| usize::try_from(b.checked_sub(a)?.checked_add(1)?).ok();
        let (w, h) = (span(lo[0], hi[0])?, span(lo[1], hi[1])?);
        let mut factor = 1usize;
        while w.div_ceil(factor).saturating_mul(h.div_ceil(factor)) > MAX_LAYER_CELLS {
            factor += 1;
        }
        let (columns, rows) = (w.div_ceil(factor), h.div_ceil(factor));
        // Per layer cell: sum of means, cells, changed.
        let mut acc = vec![(0.0f64, 0u32, false); columns * rows];
        let mut changed = 0usize;
        for c in &cells {
            let i = usize::try_from(c.ij[0] - lo[0]).unwrap_or(0) / factor;
            let j = usize::try_from(c.ij[1] - lo[1]).unwrap_or(0) / factor;
            if let Some(a) = acc.get_mut(j * columns + i) {
                a.0 += c.mean_m;
                a.1 += 1;
                a.2 |= c.changed;
            }
            changed += usize::from(c.changed);
        }
        let mut values = Vec::with_capacity(acc.len() * 2);
        for (sum, n, ch) in acc {
            if n == 0 {
                values.extend([f32::NAN, f32::NAN]);
            } else {
                values.extend([(sum / f64::from(n)) as f32, if ch { 1.0 } else { 0.0 }]);
            }
        }
        let fine = grid.params().cell_m;
        let summary = serde_json::json!({
            "cell_m": fine * factor as f64,
            "change_cell_m": fine,
            "k": grid.params().k,
            "cells": cells.len(),
            "changed_cells": changed,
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
        let (grid, summary) = layers.coverage().unwrap();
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
        let (l, summary) = layers.change().unwrap();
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
    fn grids_are_due_on_data_time() {
        let mut layers = Layers::new(None, None);
        assert!(layers.due(0));
        assert!(!layers.due(LAYERS_PERIOD_NS - 1));
        assert!(layers.due(LAYERS_PERIOD_NS));
    }
}
