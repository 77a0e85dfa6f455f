//! The robust offset + drift fit of a window of pairs: Theil-Sen slope,
//! median intercept, MAD sigma.

use super::state::NS_PER_S;
use std::collections::VecDeque;

/// Largest plausible oscillator drift when comparing pairs with no fit yet.
pub(super) const MAX_DRIFT: f64 = 200e-6;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Pair {
    pub(super) sensor_ns: i64,
    /// `utc - sensor`, nanoseconds.
    pub(super) offset_ns: i64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Fit {
    pub(super) ref_sensor_ns: i64,
    pub(super) ref_offset_ns: i64,
    /// Offset at the reference, seconds relative to `ref_offset_ns`.
    pub(super) intercept_s: f64,
    /// d(offset)/d(sensor time), dimensionless (1e-6 = 1 ppm).
    pub(super) drift: f64,
    /// Robust residual sigma, seconds.
    pub(super) sigma_s: f64,
    /// Sigma of the fitted drift, dimensionless.
    pub(super) drift_sigma: f64,
    /// Mean of the pairs' sensor times relative to the reference, seconds.
    pub(super) x_mean_s: f64,
    pub(super) n: usize,
}

impl Fit {
    pub(super) fn offset_s_rel(&self, sensor_ns: i64) -> f64 {
        let x = (sensor_ns.saturating_sub(self.ref_sensor_ns)) as f64 / NS_PER_S;
        self.intercept_s + self.drift * x
    }

    /// Predicted `utc - sensor`, nanoseconds (as f64 relative to
    /// `ref_offset_ns` to keep precision).
    pub(super) fn residual_s(&self, pair: &Pair) -> f64 {
        let rel = (pair.offset_ns.saturating_sub(self.ref_offset_ns)) as f64 / NS_PER_S;
        rel - self.offset_s_rel(pair.sensor_ns)
    }

    pub(super) fn sigma_at(&self, sensor_ns: i64) -> f64 {
        let x = (sensor_ns.saturating_sub(self.ref_sensor_ns)) as f64 / NS_PER_S;
        let n = self.n.max(1) as f64;
        ((self.sigma_s * self.sigma_s / n) + (self.drift_sigma * (x - self.x_mean_s)).powi(2))
            .sqrt()
    }
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_unstable_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 { v[m] } else { 0.5 * (v[m - 1] + v[m]) }
}

pub(super) fn fit(pairs: &VecDeque<Pair>) -> Option<Fit> {
    let first = pairs.front()?;
    if pairs.len() < 2 {
        return None;
    }
    let ref_sensor_ns = first.sensor_ns;
    let ref_offset_ns = first.offset_ns;
    let pts: Vec<(f64, f64)> = pairs
        .iter()
        .map(|p| {
            (
                p.sensor_ns.saturating_sub(ref_sensor_ns) as f64 / NS_PER_S,
                p.offset_ns.saturating_sub(ref_offset_ns) as f64 / NS_PER_S,
            )
        })
        .collect();
    let mut slopes = Vec::with_capacity(pts.len() * (pts.len() - 1) / 2);
    for (i, a) in pts.iter().enumerate() {
        for b in pts.iter().skip(i + 1) {
            let dx = b.0 - a.0;
            // Pairs closer than half a second say little about drift.
            if dx.abs() >= 0.5 {
                slopes.push((b.1 - a.1) / dx);
            }
        }
    }
    let drift = if slopes.is_empty() { 0.0 } else { median(&mut slopes) };
    let mut icpt: Vec<f64> = pts.iter().map(|(x, y)| y - drift * x).collect();
    let intercept_s = median(&mut icpt);
    let mut abs_res: Vec<f64> =
        pts.iter().map(|(x, y)| (y - intercept_s - drift * x).abs()).collect();
    // 1.4826 × MAD estimates sigma for Gaussian jitter; floored at 1 ns so
    // a perfect simulated clock still reports a finite uncertainty.
    let sigma_s = (1.4826 * median(&mut abs_res)).max(1e-9);
    let n = pts.len();
    let x_mean_s = pts.iter().map(|p| p.0).sum::<f64>() / n as f64;
    let sxx: f64 = pts.iter().map(|p| (p.0 - x_mean_s).powi(2)).sum();
    let drift_sigma = if sxx > 0.0 { sigma_s / sxx.sqrt() } else { MAX_DRIFT };
    Some(Fit {
        ref_sensor_ns,
        ref_offset_ns,
        intercept_s,
        drift,
        sigma_s,
        drift_sigma,
        x_mean_s,
        n,
    })
}
