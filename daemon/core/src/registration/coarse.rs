//! Coarse 4-DOF search (x, y, z, yaw) for gravity-aligned clouds: both are
//! rasterised to height maps, high-passed so slope and depth offset vanish
//! and the wreck stands out, then for every yaw of a full-circle sweep the
//! rotated sounding map is cross-correlated with the model map by FFT. The
//! sweep visits every yaw at a step fine enough for the map's cell size, so
//! no starting heading (180° included) can trap it.

use super::fft::{Complex, Fft};
use nalgebra::Vector3;

/// Highest point per cell (what a downward-looking sonar sees), and its high-pass.
#[derive(Debug, Clone)]
pub struct HeightMap {
    pub cell: f64,
    /// Lower-left corner of cell (0, 0).
    pub origin: [f64; 2],
    pub nx: usize,
    pub ny: usize,
    /// NaN where empty.
    pub z: Vec<f32>,
    /// z minus the mean of its occupied neighbourhood; 0 where empty.
    pub hp: Vec<f32>,
}

impl HeightMap {
    pub fn new(points: &[[f32; 3]], cell: f64, hp_radius_m: f64) -> Self {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in points {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k] as f64);
                hi[k] = hi[k].max(p[k] as f64);
            }
        }
        if points.is_empty() {
            lo = [0.0; 2];
            hi = [0.0; 2];
        }
        let nx = (((hi[0] - lo[0]) / cell).floor() as usize + 1).min(4096);
        let ny = (((hi[1] - lo[1]) / cell).floor() as usize + 1).min(4096);
        let mut z = vec![f32::NAN; nx * ny];
        for p in points {
            let ix = (((p[0] as f64 - lo[0]) / cell) as usize).min(nx - 1);
            let iy = (((p[1] as f64 - lo[1]) / cell) as usize).min(ny - 1);
            if let Some(c) = z.get_mut(iy * nx + ix)
                && (c.is_nan() || p[2] > *c)
            {
                *c = p[2];
            }
        }
        let mut m = HeightMap { cell, origin: lo, nx, ny, z, hp: Vec::new() };
        m.hp = m.high_pass(((hp_radius_m / cell).round() as usize).max(1));
        m
    }

    /// Subtracts the mean of occupied cells within a square window, via
    /// summed-area tables (so any radius costs the same).
    fn high_pass(&self, r: usize) -> Vec<f32> {
        let (nx, ny) = (self.nx, self.ny);
        let w = nx + 1;
        let mut sum = vec![0.0f64; w * (ny + 1)];
        let mut cnt = vec![0.0f64; w * (ny + 1)];
        for y in 0..ny {
            for x in 0..nx {
                let v = self.z[y * nx + x];
                let (a, b) = if v.is_nan() { (0.0, 0.0) } else { (v as f64, 1.0) };
                let i = (y + 1) * w + x + 1;
                sum[i] = a + sum[i - 1] + sum[i - w] - sum[i - w - 1];
                cnt[i] = b + cnt[i - 1] + cnt[i - w] - cnt[i - w - 1];
            }
        }
        let mut hp = vec![0.0f32; nx * ny];
        for y in 0..ny {
            for x in 0..nx {
                let v = self.z[y * nx + x];
                if v.is_nan() {
                    continue;
                }
                let (x0, x1) = (x.saturating_sub(r), (x + r + 1).min(nx));
                let (y0, y1) = (y.saturating_sub(r), (y + r + 1).min(ny));
                let rect =
                    |t: &[f64]| t[y1 * w + x1] - t[y0 * w + x1] - t[y1 * w + x0] + t[y0 * w + x0];
                let n = rect(&cnt);
                if n > 0.0 {
                    hp[y * nx + x] = (v as f64 - rect(&sum) / n) as f32;
                }
            }
        }
        hp
    }

    pub fn at(&self, x: f64, y: f64) -> Option<f32> {
        let fx = (x - self.origin[0]) / self.cell;
        let fy = (y - self.origin[1]) / self.cell;
        if fx < 0.0 || fy < 0.0 {
            return None;
        }
        let (ix, iy) = (fx as usize, fy as usize);
        if ix >= self.nx || iy >= self.ny {
            return None;
        }
        self.z.get(iy * self.nx + ix).copied().filter(|v| !v.is_nan())
    }

    /// Whether the cell under (x, y) or one of its eight neighbours is occupied:
    /// a cheap test that spares far-off points a tree search.
    pub fn near(&self, x: f64, y: f64) -> bool {
        let fx = ((x - self.origin[0]) / self.cell).floor();
        let fy = ((y - self.origin[1]) / self.cell).floor();
        if fx < -1.0 || fy < -1.0 || fx > self.nx as f64 || fy > self.ny as f64 {
            return false;
        }
        let (ix, iy) = (fx as i64, fy as i64);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let (cx, cy) = (ix + dx, iy + dy);
                if cx >= 0
                    && cy >= 0
                    && (cx as usize) < self.nx
                    && (cy as usize) < self.ny
                    && let Some(z) = self.z.get(cy as usize * self.nx + cx as usize)
                    && !z.is_nan()
                {
                    return true;
                }
            }
        }
        false
    }

    /// Occupied cells as (centre x, centre y, z, hp).
    fn cells(&self) -> Vec<[f64; 4]> {
        let mut out = Vec::new();
        for y in 0..self.ny {
            for x in 0..self.nx {
                let i = y * self.nx + x;
                let z = self.z[i];
                if !z.is_nan() {
                    out.push([
                        self.origin[0] + (x as f64 + 0.5) * self.cell,
                        self.origin[1] + (y as f64 + 0.5) * self.cell,
                        z as f64,
                        self.hp[i] as f64,
                    ]);
                }
            }
        }
        out
    }
}

/// One hypothesis: rotate soundings by `yaw` about z, then translate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    pub yaw: f64,
    pub translation: Vector3<f64>,
    /// Correlation peak, relative to the best candidate's.
    pub score: f64,
}

#[derive(Debug, Clone, Copy)]
pub struct SearchParams {
    pub yaw_step: f64,
    pub candidates: usize,
    /// Peaks closer than this in yaw are one hypothesis.
    pub yaw_separation: f64,
}

/// Sweeps yaw over the full circle; returns the best distinct candidates, best first.
pub fn search(model: &HeightMap, soundings: &HeightMap, params: &SearchParams) -> Vec<Candidate> {
    let c = model.cell;
    let cells = soundings.cells();
    if cells.is_empty() || model.nx * model.ny == 0 {
        return Vec::new();
    }
    let centre = [
        soundings.origin[0] + soundings.nx as f64 * soundings.cell * 0.5,
        soundings.origin[1] + soundings.ny as f64 * soundings.cell * 0.5,
    ];
    let radius = cells
        .iter()
        .map(|q| ((q[0] - centre[0]).powi(2) + (q[1] - centre[1]).powi(2)).sqrt())
        .fold(0.0f64, f64::max);
    let span = (2.0 * radius / c).ceil() as usize + 2;
    let n = (model.nx.max(model.ny) + span).next_power_of_two().clamp(16, 1024);
    let fft = Fft::new(n);
    let mut column = Vec::new();

    let mut fa = vec![Complex::default(); n * n];
    for y in 0..model.ny.min(n) {
        for x in 0..model.nx.min(n) {
            fa[y * n + x] = Complex::new(model.hp[y * model.nx + x] as f64, 0.0);
        }
    }
    fft.run_2d(&mut fa, false, &mut column);

    let steps = ((2.0 * std::f64::consts::PI / params.yaw_step).ceil() as usize).max(2);
    let steps = steps + steps % 2;
    let yaws: Vec<f64> =
        (0..steps).map(|i| i as f64 * 2.0 * std::f64::consts::PI / steps as f64).collect();
    // (peak value, sub-cell shift x, y) per yaw. Each yaw's correlation is
    // independent of the others: runs of yaws go to the cores, each with its
    // own buffers, and come back in yaw order (bit-identical on any core count).
    let peaks: Vec<(f64, f64, f64)> = super::par::map_chunks(&yaws, YAWS_PER_TASK, |run| {
        let mut peaks = Vec::with_capacity(run.len());
        let mut column = Vec::new();
        let mut grid = vec![Complex::default(); n * n];
        let mut weight = vec![[0.0f64; 2]; n * n];
        for pair in run.chunks(2) {
            correlate_pair(
                pair,
                &cells,
                centre,
                c,
                n,
                &fft,
                &fa,
                &mut grid,
                &mut weight,
                &mut column,
                &mut peaks,
            );
        }
        peaks
    })
    .into_iter()
    .flatten()
    .collect();

    let mut order: Vec<usize> = (0..peaks.len()).collect();
    order.sort_by(|&a, &b| peaks[b].0.total_cmp(&peaks[a].0).then(a.cmp(&b)));
    let mut chosen: Vec<usize> = Vec::new();
    for &i in &order {
        if chosen.len() >= params.candidates {
            break;
        }
        let far = chosen.iter().all(|&j| {
            let d = (yaws[i] - yaws[j]).rem_euclid(2.0 * std::f64::consts::PI);
            d.min(2.0 * std::f64::consts::PI - d) > params.yaw_separation
        });
        if far {
            chosen.push(i);
        }
    }
    let top = chosen.first().map(|&i| peaks[i].0).unwrap_or(1.0).max(1e-12);
    chosen
        .iter()
        .filter_map(|&i| {
            let (v, kx, ky) = peaks[i];
            let yaw = yaws[i];
            let (s, co) = yaw.sin_cos();
            // Rotated sounding cell j sits on model cell j + k: the model
            // point = R (p - centre) + model origin + k·c.
            let tx = model.origin[0] + kx * c - (co * centre[0] - s * centre[1]);
            let ty = model.origin[1] + ky * c - (s * centre[0] + co * centre[1]);
            let dz = vertical_offset(model, &cells, yaw, tx, ty)?;
            Some(Candidate { yaw, translation: Vector3::new(tx, ty, dz), score: v / top })
        })
        .collect()
}

/// Yaws correlated per task: enough to pay for a task's buffers (the grid
/// is up to 1024² cells), few enough to share the sweep between cores.
const YAWS_PER_TASK: usize = 16;

/// Correlates two yaws at once (one as the real part, one as the imaginary)
/// with the model's spectrum `fa`; pushes each yaw's peak.
#[allow(clippy::too_many_arguments)]
fn correlate_pair(
    pair: &[f64],
    cells: &[[f64; 4]],
    centre: [f64; 2],
    c: f64,
    n: usize,
    fft: &Fft,
    fa: &[Complex],
    grid: &mut [Complex],
    weight: &mut [[f64; 2]],
    column: &mut Vec<Complex>,
    peaks: &mut Vec<(f64, f64, f64)>,
) {
    grid.iter_mut().for_each(|g| *g = Complex::default());
    weight.iter_mut().for_each(|w| *w = [0.0; 2]);
    for (slot, &yaw) in pair.iter().enumerate() {
        let (s, co) = yaw.sin_cos();
        for q in cells {
            let (dx, dy) = (q[0] - centre[0], q[1] - centre[1]);
            let xr = co * dx - s * dy;
            let yr = s * dx + co * dy;
            let ix = ((xr / c).floor() as i64).rem_euclid(n as i64) as usize;
            let iy = ((yr / c).floor() as i64).rem_euclid(n as i64) as usize;
            let i = iy * n + ix;
            if let (Some(g), Some(w)) = (grid.get_mut(i), weight.get_mut(i)) {
                if slot == 0 {
                    g.re += q[3];
                } else {
                    g.im += q[3];
                }
                w[slot] += 1.0;
            }
        }
    }
    for (g, w) in grid.iter_mut().zip(weight.iter()) {
        if w[0] > 0.0 {
            g.re /= w[0];
        }
        if w[1] > 0.0 {
            g.im /= w[1];
        }
    }
    fft.run_2d(grid, false, column);
    for (g, a) in grid.iter_mut().zip(fa) {
        *g = a.mul(g.conj());
    }
    fft.run_2d(grid, true, column);
    for slot in 0..pair.len() {
        let value = |i: usize| {
            let g = grid[i];
            if slot == 0 { g.re } else { -g.im }
        };
        let mut best = 0usize;
        let mut best_v = f64::NEG_INFINITY;
        for i in 0..n * n {
            let v = value(i);
            if v > best_v {
                best_v = v;
                best = i;
            }
        }
        let (bx, by) = (best % n, best / n);
        let at = |x: usize, y: usize| value((y % n) * n + (x % n));
        let sub = |m: f64, z: f64, p: f64| {
            let d = m - 2.0 * z + p;
            if d < 0.0 { (0.5 * (m - p) / d).clamp(-0.5, 0.5) } else { 0.0 }
        };
        let ox = sub(at(bx + n - 1, by), best_v, at(bx + 1, by));
        let oy = sub(at(bx, by + n - 1), best_v, at(bx, by + 1));
        let signed = |k: usize| if k >= n / 2 { k as f64 - n as f64 } else { k as f64 };
        peaks.push((best_v / n as f64 / n as f64, signed(bx) + ox, signed(by) + oy));
    }
}

/// Median model-minus-sounding height over overlapping cells.
fn vertical_offset(
    model: &HeightMap,
    cells: &[[f64; 4]],
    yaw: f64,
    tx: f64,
    ty: f64,
) -> Option<f64> {
    let (s, c) = yaw.sin_cos();
    let mut d: Vec<f64> = cells
        .iter()
        .filter_map(|q| {
            let x = c * q[0] - s * q[1] + tx;
            let y = s * q[0] + c * q[1] + ty;
            model.at(x, y).map(|zm| zm as f64 - q[2])
        })
        .collect();
    if d.len() < 8 {
        return None;
    }
    let mid = d.len() / 2;
    d.select_nth_unstable_by(mid, f64::total_cmp);
    d.get(mid).copied()
}
