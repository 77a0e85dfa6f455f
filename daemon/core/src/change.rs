//! Change since the photogrammetry survey: signed distances of corrected
//! soundings to the model surface (see [`crate::fusion`]), summarised per
//! horizontal cell, and the cells where the wreck differs from the model
//! by more than the two surveys' combined uncertainty.
//!
//! Per cell: mean and standard deviation of the signed distances, and the
//! combined uncertainty `u = sqrt(mean(tpu²) + mean(model_sigma²))`, with
//! `tpu` the soundings' total propagated uncertainty (1 sigma) and
//! `model_sigma` the model's scatter about its local plane. The TPU is not
//! divided by √n: most of it is navigation and sound speed, which all the
//! soundings of a cell share, so it does not average out. A cell with at
//! least `min_soundings` is judged; it has changed when
//! `|mean| > k · u` (default k = 2, about 95 %). Positive = the seabed or
//! wreck is now above the model (growth, sediment, debris); negative =
//! below (collapse, scour).

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChangeParams {
    pub cell_m: f64,
    /// Soundings a cell needs before it is judged.
    pub min_soundings: u32,
    /// Coverage factor on the combined uncertainty.
    pub k: f64,
}

impl Default for ChangeParams {
    fn default() -> Self {
        ChangeParams { cell_m: 0.5, min_soundings: 10, k: 2.0 }
    }
}

#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum ChangeError {
    #[error("change.cell_m = {0}: must be a positive number of metres")]
    BadCell(f64),
    #[error("change.k = {0}: must be positive")]
    BadK(f64),
}

#[derive(Debug, Clone, Copy, Default)]
struct Acc {
    n: u32,
    sum: f64,
    sq: f64,
    tpu2: f64,
    model2: f64,
}

/// One judged cell.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ChangeCell {
    /// Cell indices (x, y) on the grid `floor(coordinate / cell_m)`.
    pub ij: [i64; 2],
    /// Cell centre, same frame as the soundings given.
    pub centre: [f64; 2],
    pub soundings: u32,
    pub mean_m: f64,
    pub std_m: f64,
    /// Combined 1-sigma uncertainty of the two surveys at this cell.
    pub uncertainty_m: f64,
    pub changed: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChangeSummary {
    pub cell_m: f64,
    pub k: f64,
    /// Cells with enough soundings to judge.
    pub cells: usize,
    pub changed_cells: usize,
    pub changed_area_m2: f64,
    /// Changed cells where the soundings are above / below the model.
    pub changed_above: usize,
    pub changed_below: usize,
    /// Largest |mean| among changed cells (signed), metres.
    pub largest_change_m: Option<f64>,
    pub largest_change_at: Option<[f64; 2]>,
}

/// What the health socket and the modem say of change while the survey runs.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ChangeView {
    /// Fused soundings counted (accepted, with a signed distance).
    pub soundings: u64,
    /// Mean signed distance of those soundings to the model, metres.
    pub mean_distance_m: Option<f64>,
    /// Per-cell judgement (`None` before the first fused sounding).
    pub summary: Option<ChangeSummary>,
}

/// Signed distances per cell, in a sparse map ordered by cell (deterministic).
#[derive(Debug, Clone)]
pub struct ChangeGrid {
    params: ChangeParams,
    cells: std::collections::BTreeMap<(i64, i64), Acc>,
}

impl ChangeGrid {
    pub fn new(params: ChangeParams) -> Result<Self, ChangeError> {
        if !(params.cell_m.is_finite() && params.cell_m > 0.0) {
            return Err(ChangeError::BadCell(params.cell_m));
        }
        if !(params.k.is_finite() && params.k > 0.0) {
            return Err(ChangeError::BadK(params.k));
        }
        Ok(ChangeGrid { params, cells: Default::default() })
    }

    pub fn params(&self) -> ChangeParams {
        self.params
    }

    /// One fused sounding at (x, y): signed distance, its TPU, the model's sigma there.
    pub fn add(&mut self, x: f64, y: f64, distance: f64, tpu: f64, model_sigma: f64) {
        if ![x, y, distance, tpu, model_sigma].iter().all(|v| v.is_finite()) {
            return;
        }
        let c = self.params.cell_m;
        let key = ((x / c).floor() as i64, (y / c).floor() as i64);
        let a = self.cells.entry(key).or_default();
        a.n += 1;
        a.sum += distance;
        a.sq += distance * distance;
        a.tpu2 += tpu * tpu;
        a.model2 += model_sigma * model_sigma;
    }

    /// Every cell with at least `min_soundings`, in cell order (x index, then y).
    pub fn cells(&self) -> Vec<ChangeCell> {
        let c = self.params.cell_m;
        self.cells
            .iter()
            .filter(|(_, a)| a.n >= self.params.min_soundings.max(1))
            .map(|(&(i, j), a)| {
                let n = f64::from(a.n);
                let mean = a.sum / n;
                let std = (a.sq / n - mean * mean).max(0.0).sqrt();
                let u = (a.tpu2 / n + a.model2 / n).sqrt();
                ChangeCell {
                    ij: [i, j],
                    centre: [(i as f64 + 0.5) * c, (j as f64 + 0.5) * c],
                    soundings: a.n,
                    mean_m: mean,
                    std_m: std,
                    uncertainty_m: u,
                    changed: mean.abs() > self.params.k * u,
                }
            })
            .collect()
    }

    /// Soundings added and their mean signed distance (all cells, judged or
    /// not), summed in cell order so the result does not depend on arrival.
    pub fn mean_distance(&self) -> (u64, Option<f64>) {
        let (n, sum) =
            self.cells.values().fold((0u64, 0.0), |(n, s), a| (n + u64::from(a.n), s + a.sum));
        (n, (n > 0).then(|| sum / n as f64))
    }

    pub fn view(&self) -> ChangeView {
        let (soundings, mean_distance_m) = self.mean_distance();
        ChangeView { soundings, mean_distance_m, summary: (soundings > 0).then(|| self.summary()) }
    }

    pub fn summary(&self) -> ChangeSummary {
        let cells = self.cells();
        let changed: Vec<&ChangeCell> = cells.iter().filter(|c| c.changed).collect();
        let largest = changed.iter().copied().fold(None::<&ChangeCell>, |best, c| match best {
            Some(b) if b.mean_m.abs() >= c.mean_m.abs() => Some(b),
            _ => Some(c),
        });
        ChangeSummary {
            cell_m: self.params.cell_m,
            k: self.params.k,
            cells: cells.len(),
            changed_cells: changed.len(),
            changed_area_m2: changed.len() as f64 * self.params.cell_m * self.params.cell_m,
            changed_above: changed.iter().filter(|c| c.mean_m > 0.0).count(),
            changed_below: changed.iter().filter(|c| c.mean_m < 0.0).count(),
            largest_change_m: largest.map(|c| c.mean_m),
            largest_change_at: largest.map(|c| c.centre),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_raised_patch_is_flagged_and_noise_is_not() {
        let mut g = ChangeGrid::new(ChangeParams::default()).unwrap();
        // 4 m x 4 m of soundings 2 cm from the model (noise), TPU 5 cm,
        // except a 1 m square raised 30 cm (new debris).
        for i in 0..80 {
            for j in 0..80 {
                let (x, y) = (i as f64 * 0.05, j as f64 * 0.05);
                let d = if (1.0..2.0).contains(&x) && (1.0..2.0).contains(&y) { 0.3 } else { 0.0 };
                let noise = if (i + j) % 2 == 0 { 0.02 } else { -0.02 };
                g.add(x, y, d + noise, 0.05, 0.01);
            }
        }
        let s = g.summary();
        assert_eq!(s.cells, 64);
        assert_eq!(s.changed_cells, 4, "{s:?}");
        assert_eq!((s.changed_above, s.changed_below), (4, 0));
        assert!((s.largest_change_m.unwrap() - 0.3).abs() < 1e-9);
        assert!((s.changed_area_m2 - 1.0).abs() < 1e-9);
        let cell = g.cells().into_iter().find(|c| c.changed).unwrap();
        assert!((cell.uncertainty_m - (0.05f64.powi(2) + 0.01f64.powi(2)).sqrt()).abs() < 1e-9);
        assert!((cell.std_m - 0.02).abs() < 1e-9);
    }

    #[test]
    fn sparse_cells_are_not_judged() {
        let mut g = ChangeGrid::new(ChangeParams::default()).unwrap();
        for _ in 0..9 {
            g.add(0.1, 0.1, 5.0, 0.01, 0.0);
        }
        g.add(0.1, f64::NAN, 5.0, 0.01, 0.0);
        assert_eq!(g.summary().cells, 0);
        g.add(0.2, 0.2, 5.0, 0.01, 0.0);
        assert_eq!(g.summary().changed_cells, 1);
        assert!(ChangeGrid::new(ChangeParams { cell_m: 0.0, ..Default::default() }).is_err());
        assert!(ChangeGrid::new(ChangeParams { k: f64::NAN, ..Default::default() }).is_err());
    }
}
