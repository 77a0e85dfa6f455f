//! One grid node's depth estimate: a few competing hypotheses, each an
//! uncertainty-weighted mean of the soundings that agree with it, and the
//! one with the most soundings wins (CUBE's "number of samples"
//! disambiguation, without its propagation to neighbouring nodes).
//!
//! A sounding joins the hypothesis it lies closest to, in units of the
//! combined standard deviation (its own TPU, the hypothesis' uncertainty and
//! its scatter, which a slope across the cell widens), when that is within
//! [`GATE_SIGMA`]; else it
//! starts a hypothesis of its own. So a spike the filters missed forms a
//! weak hypothesis beside the seabed's and does not pull the estimate, where
//! a plain mean would. A node holds at most [`HYPOTHESES`] (memory is fixed
//! per node); when they are all taken, a sounding that fits none replaces a
//! hypothesis of a single sounding, or is counted as rejected.
//!
//! Uncertainty of the winner (1 σ): the greater of its soundings' own TPU
//! (their harmonic mean, `sqrt(n / Σ 1/σ²)`) and their scatter about the
//! estimate (weighted standard deviation). Not the standard error of the
//! mean: neighbouring soundings share the navigation and attitude errors
//! that dominate their TPU, so averaging n of them does not divide it by
//! √n. This is the "greater of TPU and standard deviation" rule of the
//! common hydrographic gridding packages.

/// How far, in combined standard deviations, a sounding may be from a
/// hypothesis and still join it.
pub const GATE_SIGMA: f64 = 3.0;
/// Hypotheses a node keeps.
pub const HYPOTHESES: usize = 3;

/// Running sums of one hypothesis: weights are 1/σ².
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Hypothesis {
    n: u32,
    sum_w: f64,
    sum_wz: f64,
    sum_wzz: f64,
}

impl Hypothesis {
    fn mean(&self) -> f64 {
        self.sum_wz / self.sum_w
    }

    /// Variance of the weighted mean (the posterior variance).
    fn variance_of_mean(&self) -> f64 {
        1.0 / self.sum_w
    }

    fn scatter(&self) -> f64 {
        let m = self.mean();
        (self.sum_wzz / self.sum_w - m * m).max(0.0).sqrt()
    }

    fn add(&mut self, z: f64, w: f64) {
        self.n += 1;
        self.sum_w += w;
        self.sum_wz += w * z;
        self.sum_wzz += w * z * z;
    }
}

/// A node's estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Height of the seabed (m, positive up, as the soundings are).
    pub elevation: f64,
    /// 1 σ, m (module doc).
    pub uncertainty: f64,
    /// Soundings in the winning hypothesis.
    pub count: u32,
    /// Soundings that fell in the node, winner or not.
    pub soundings: u32,
    /// Hypotheses the node holds.
    pub hypotheses: u8,
}

/// One node's hypotheses.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Node {
    hypotheses: [Hypothesis; HYPOTHESES],
    /// Every sounding added, kept or not.
    total: u32,
}

impl Node {
    /// Adds one sounding: its height `z` (m) and its vertical TPU `sigma`
    /// (1 σ, m, > 0; the caller has checked it).
    pub fn add(&mut self, z: f64, sigma: f64) {
        self.total = self.total.saturating_add(1);
        let var = sigma * sigma;
        let w = 1.0 / var;
        let mut best: Option<(usize, f64)> = None;
        for (i, h) in self.hypotheses.iter().enumerate().filter(|(_, h)| h.n > 0) {
            let spread = h.scatter();
            let d = (z - h.mean()).abs() / (var + h.variance_of_mean() + spread * spread).sqrt();
            if d <= GATE_SIGMA && best.is_none_or(|(_, b)| d < b) {
                best = Some((i, d));
            }
        }
        let slot = match best {
            Some((i, _)) => Some(i),
            None => self
                .hypotheses
                .iter()
                .position(|h| h.n == 0)
                .or_else(|| self.hypotheses.iter().position(|h| h.n == 1)),
        };
        // No slot: every hypothesis has two or more soundings, and this one
        // is counted in `total` only.
        if let Some(h) = slot.and_then(|i| self.hypotheses.get_mut(i)) {
            if best.is_none() {
                *h = Hypothesis::default();
            }
            h.add(z, w);
        }
    }

    pub fn is_empty(&self) -> bool {
        self.hypotheses.iter().all(|h| h.n == 0)
    }

    /// The winning hypothesis: most soundings, then the smaller variance.
    pub fn estimate(&self) -> Option<Estimate> {
        let live = self.hypotheses.iter().filter(|h| h.n > 0);
        let winner = live.clone().max_by(|a, b| {
            a.n.cmp(&b.n).then(b.variance_of_mean().total_cmp(&a.variance_of_mean()))
        })?;
        let tpu = (f64::from(winner.n) / winner.sum_w).sqrt();
        Some(Estimate {
            elevation: winner.mean(),
            uncertainty: tpu.max(winner.scatter()),
            count: winner.n,
            soundings: self.total,
            hypotheses: live.count() as u8,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weighted_mean_favours_the_certain_sounding() {
        let mut n = Node::default();
        n.add(-10.0, 0.1);
        n.add(-10.2, 0.2);
        let e = n.estimate().unwrap();
        // Weights 100 and 25: (−1000 − 255) / 125.
        assert!((e.elevation - (-10.04)).abs() < 1e-9, "{e:?}");
        assert_eq!((e.count, e.hypotheses), (2, 1));
        // TPU part: sqrt(2 / 125) = 0.126; scatter 0.08.
        assert!((e.uncertainty - (2.0f64 / 125.0).sqrt()).abs() < 1e-9, "{e:?}");
    }

    #[test]
    fn a_spike_starts_its_own_hypothesis_and_loses() {
        let mut n = Node::default();
        for i in 0..8 {
            n.add(-57.0 + 0.01 * f64::from(i % 3), 0.05);
        }
        n.add(-52.0, 0.05);
        n.add(-52.1, 0.05);
        let e = n.estimate().unwrap();
        assert!((e.elevation + 56.99).abs() < 0.01, "{e:?}");
        assert_eq!((e.count, e.soundings, e.hypotheses), (8, 10, 2));
    }

    #[test]
    fn a_full_node_replaces_single_sounding_hypotheses() {
        let mut n = Node::default();
        n.add(-1.0, 0.01);
        n.add(-1.0, 0.01);
        n.add(-2.0, 0.01);
        n.add(-3.0, 0.01);
        n.add(-4.0, 0.01); // replaces the −2 hypothesis
        n.add(-4.0, 0.01);
        n.add(-5.0, 0.01); // replaces −3
        n.add(-6.0, 0.01); // replaces −5, the only single left
        n.add(-1.0, 0.01);
        let e = n.estimate().unwrap();
        assert_eq!((e.elevation, e.count, e.soundings, e.hypotheses), (-1.0, 3, 9, 3));
    }
}
