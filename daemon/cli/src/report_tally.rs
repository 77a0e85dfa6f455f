//! What `seafuse report` gathers from the fused soundings as they stream
//! past, batch by batch, in memory fixed by the site (grids, counts) and
//! not by the dive; the signed distances go to a file ([`Spill`]) for
//! their exact median.

use crate::spill::Spill;
use seafuse_core::change::ChangeGrid;
use seafuse_core::cloud::PointCloud;
use seafuse_core::coverage::CoverageGrid;
use seafuse_core::grid::SurfaceGrid;
use seafuse_core::registration::transform_point;
use seafuse_core::sounding::Flags;

/// The filters' flag bits, in the order the report lists them.
pub const FLAG_NAMES: [(&str, Flags); 9] = [
    ("no_detection", Flags::NO_DETECTION),
    ("quality", Flags::QUALITY),
    ("box", Flags::BOX),
    ("nadir", Flags::NADIR),
    ("outer", Flags::OUTER),
    ("height", Flags::HEIGHT),
    ("slope", Flags::SLOPE),
    ("spike", Flags::SPIKE),
    ("density", Flags::DENSITY),
];

/// Mean of a value per pixel over a fixed extent, at most 560 px on the
/// long side.
pub struct MeanGrid {
    pub extent: [f64; 4],
    pub nx: usize,
    pub ny: usize,
    pub cell: f64,
    sum: Vec<f64>,
    cnt: Vec<u32>,
}

impl MeanGrid {
    pub fn new(extent: [f64; 4]) -> Self {
        let (w, h) = (extent[2] - extent[0], extent[3] - extent[1]);
        let cell = (w.max(h) / 560.0).max(0.05);
        let nx = ((w / cell).ceil() as usize).max(1);
        let ny = ((h / cell).ceil() as usize).max(1);
        MeanGrid { extent, nx, ny, cell, sum: vec![0.0; nx * ny], cnt: vec![0; nx * ny] }
    }

    #[inline]
    pub fn add(&mut self, p: [f64; 2], v: f64) {
        if !v.is_finite() {
            return;
        }
        let i = ((p[0] - self.extent[0]) / self.cell).floor();
        let j = ((p[1] - self.extent[1]) / self.cell).floor();
        if i >= 0.0 && j >= 0.0 && (i as usize) < self.nx && (j as usize) < self.ny {
            let k = j as usize * self.nx + i as usize;
            if let (Some(s), Some(c)) = (self.sum.get_mut(k), self.cnt.get_mut(k)) {
                *s += v;
                *c += 1;
            }
        }
    }

    /// Per pixel, row by row from the south; NaN where empty.
    pub fn mean(&self) -> Vec<f64> {
        self.sum
            .iter()
            .zip(&self.cnt)
            .map(|(s, &c)| if c > 0 { s / f64::from(c) } else { f64::NAN })
            .collect()
    }
}

/// The extent of points, whole metres outwards; a unit square when none.
pub fn extent_of(points: impl Iterator<Item = [f64; 2]>) -> [f64; 4] {
    let mut e = Extent::default();
    points.for_each(|p| e.add(p));
    e.rounded()
}

/// A growing plan-view extent.
#[derive(Debug, Clone, Copy)]
pub struct Extent([f64; 4]);

impl Default for Extent {
    fn default() -> Self {
        Extent([f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY])
    }
}

impl Extent {
    #[inline]
    pub fn add(&mut self, p: [f64; 2]) {
        let e = self.0;
        self.0 = [e[0].min(p[0]), e[1].min(p[1]), e[2].max(p[0]), e[3].max(p[1])];
    }

    pub fn rounded(&self) -> [f64; 4] {
        let e = self.0;
        if e[0] > e[2] {
            return [0.0, 0.0, 1.0, 1.0];
        }
        [e[0].floor(), e[1].floor(), e[2].ceil(), e[3].ceil()]
    }
}

/// Distance histogram bins: −0.5 m to 0.5 m in 100.
pub const HISTOGRAM: (f64, f64, usize) = (-0.5, 0.5, 100);

/// Everything the report counts and grids over the fused soundings.
pub struct Tally {
    pub soundings: usize,
    pub accepted: usize,
    pub corrected: usize,
    pub flagged: [usize; 9],
    pub coloured: usize,
    pub coverage: CoverageGrid,
    pub change: ChangeGrid,
    pub signed: Spill,
    pub bins: Vec<usize>,
    pub outside: usize,
    /// Depth of accepted soundings over their extent (UTM).
    pub depth: MeanGrid,
    /// Signed distance of accepted soundings over the model's extent (UTM).
    pub distance: MeanGrid,
    pub from_utm: [[f64; 4]; 4],
    /// The gridded surface of accepted soundings (`report_grid.rs`).
    pub surface: SurfaceGrid,
}

impl Tally {
    /// A batch of fused soundings (`survey::fuse_swaths`), in log order.
    pub fn add(&mut self, fused: &PointCloud) -> anyhow::Result<()> {
        let attr = |name: &str| fused.attribute(name).map(|a| a.values.as_slice()).unwrap_or(&[]);
        let (flags, distance, sigma, tpu, corrected) = (
            attr("flags"),
            attr("distance"),
            attr("model_sigma"),
            attr("uncertainty"),
            attr("corrected"),
        );
        self.soundings += fused.len();
        self.corrected += corrected.iter().filter(|v| **v > 0.0).count();
        for (k, (_, f)) in FLAG_NAMES.iter().enumerate() {
            let n = flags.iter().filter(|v| Flags(**v as u16).contains(*f)).count();
            if let Some(c) = self.flagged.get_mut(k) {
                *c += n;
            }
        }
        let (lo, hi, bins) = HISTOGRAM;
        let w = (hi - lo) / bins as f64;
        for (i, p) in fused.positions.iter().enumerate() {
            if flags.get(i) != Some(&0.0) {
                continue;
            }
            self.accepted += 1;
            let d = distance.get(i).copied().unwrap_or(f64::NAN);
            self.depth.add([p[0], p[1]], -p[2]);
            if let Some(sigma) = tpu.get(i) {
                self.surface.add(p[0], p[1], p[2], *sigma);
            }
            self.distance.add([p[0], p[1]], d);
            let q = transform_point(&self.from_utm, *p);
            self.coverage.add(q[0], q[1]);
            if d.is_finite() {
                // The fusion's distances are f32: exact in the spill.
                self.signed.push(d as f32)?;
                let k = ((d - lo) / w).floor();
                if k >= 0.0
                    && let Some(b) = self.bins.get_mut(k as usize)
                {
                    *b += 1;
                }
                if d < lo || d >= hi {
                    self.outside += 1;
                }
                self.change.add(
                    q[0],
                    q[1],
                    d,
                    tpu.get(i).copied().unwrap_or(0.0),
                    sigma.get(i).copied().unwrap_or(0.0),
                );
                if fused.colours.as_ref().and_then(|c| c.get(i)).is_some_and(|c| *c != [0, 0, 0]) {
                    self.coloured += 1;
                }
            }
        }
        Ok(())
    }
}
