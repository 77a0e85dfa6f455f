//! The pose graph: one node per submap, holding the navigation's error at
//! the submap's centre time (the correction to add, east, north, up) and
//! the drift's rate (east, north); odometry factors from the INS's drift
//! model between consecutive nodes, loop closures between registered
//! submaps, and a prior that anchors the first.
//!
//! Solver: sparse Gauss-Newton on `nalgebra`, not the `factrs` crate.
//! factrs 0.3 builds on stable edition 2024 but brings nalgebra 0.34 (the
//! workspace is on 0.33, so two copies), faer 0.23, num-dual and its own
//! proc macros to a 2-core payload computer, and it solves in batch only:
//! there is no incremental (iSAM-like) solver in it to gain. Here the
//! states are translations and rates, so every factor is linear and one
//! Gauss-Newton step is exact: the normal equations are kept as they grow
//! (adding a factor adds its blocks), and each update solves them by
//! conjugate gradients preconditioned by the inverted diagonal blocks,
//! warm-started from the previous solution. That is all the increment
//! there is: every iteration still runs over the whole graph, and nothing
//! is marginalised yet, so an update costs more as the survey grows. Sums
//! run in node order over `BTreeMap`s, so the answer is bit-identical run
//! to run and independent of threads (it runs on one).

use super::params::DriftModel;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use std::collections::BTreeMap;

/// Parameters per node: correction (east, north, up), rate (east, north).
pub const DIM: usize = 5;
pub type Block = SMatrix<f64, DIM, DIM>;
pub type State = SVector<f64, DIM>;

/// What one solve did.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct SolveReport {
    pub iterations: usize,
    pub converged: bool,
    /// Final residual norm relative to the right-hand side's.
    pub relative_residual: f64,
}

#[derive(Debug, Default, Clone)]
pub struct PoseGraph {
    times_ns: Vec<i64>,
    /// Row `i` of the information matrix: column → block (both triangles).
    rows: Vec<BTreeMap<u32, Block>>,
    rhs: Vec<State>,
    estimate: Vec<State>,
    closures: usize,
}

impl PoseGraph {
    pub fn len(&self) -> usize {
        self.times_ns.len()
    }

    pub fn is_empty(&self) -> bool {
        self.times_ns.is_empty()
    }

    pub fn closures(&self) -> usize {
        self.closures
    }

    /// The time of the newest node.
    pub fn last_time_ns(&self) -> Option<i64> {
        self.times_ns.last().copied()
    }

    /// Adds the next submap's node at `time_ns` (after the previous one's),
    /// tied to the previous node by the drift model; the first is anchored.
    pub fn add_node(&mut self, time_ns: i64, drift: &DriftModel) -> u32 {
        let k = self.len() as u32;
        let guess = match (self.times_ns.last(), self.estimate.last()) {
            (Some(&t0), Some(x)) => {
                let dt = (time_ns.saturating_sub(t0) as f64 * 1e-9).max(1e-3);
                let mut g = *x;
                g[0] += x[3] * dt;
                g[1] += x[4] * dt;
                Some((t0, g, dt))
            }
            _ => None,
        };
        self.times_ns.push(time_ns);
        self.rows.push(BTreeMap::new());
        self.rhs.push(State::zeros());
        match guess {
            None => {
                self.estimate.push(State::zeros());
                let start = drift.start.max(1e-3).powi(-2);
                let rate = drift.rate_prior.max(1e-6).powi(-2);
                // The depth is the pressure sensor's: anchored a little tighter.
                let info = State::from([start, start, 100.0 * start, rate, rate]);
                self.add_block(k, k, &Block::from_diagonal(&info));
            }
            Some((_, g, dt)) => {
                self.estimate.push(g);
                self.add_odometry(k - 1, k, dt, drift);
            }
        }
        k
    }

    /// `c_k − c_{k−1} − v_{k−1}·dt` and `v_k − v_{k−1}`, both zero-mean with
    /// the drift model's variances over `dt`.
    fn add_odometry(&mut self, a: u32, b: u32, dt: f64, drift: &DriftModel) {
        // Residual r = J_a x_a + J_b x_b.
        let mut ja = -Block::identity();
        ja[(0, 3)] = -dt;
        ja[(1, 4)] = -dt;
        let jb = Block::identity();
        let pos = (drift.random_walk.powi(2) * dt).max(1e-12).recip();
        let up = (drift.depth_walk.powi(2) * dt).max(1e-12).recip();
        let rate = (drift.rate_walk.powi(2) * dt).max(1e-16).recip();
        let w = Block::from_diagonal(&State::from([pos, pos, up, rate, rate]));
        self.add_block(a, a, &(ja.transpose() * w * ja));
        self.add_block(b, b, &(jb.transpose() * w * jb));
        let ab = ja.transpose() * w * jb;
        self.add_block(a, b, &ab);
        self.add_block(b, a, &ab.transpose());
    }

    /// A loop closure: `c_j − c_i = shift`, with `information` (3 × 3, in
    /// east, north, up; zero in the directions the seabed left unconstrained).
    pub fn add_closure(
        &mut self,
        i: u32,
        j: u32,
        shift: &Vector3<f64>,
        information: &Matrix3<f64>,
    ) {
        if i == j || i as usize >= self.len() || j as usize >= self.len() {
            return;
        }
        let mut w = Block::zeros();
        w.fixed_view_mut::<3, 3>(0, 0).copy_from(information);
        let mut z = State::zeros();
        z.fixed_rows_mut::<3>(0).copy_from(&(information * shift));
        // r = x_j − x_i − shift on the corrections: J_i = −I, J_j = I.
        self.add_block(i, i, &w);
        self.add_block(j, j, &w);
        self.add_block(i, j, &(-w));
        self.add_block(j, i, &(-w));
        if let Some(r) = self.rhs.get_mut(j as usize) {
            *r += z;
        }
        if let Some(r) = self.rhs.get_mut(i as usize) {
            *r -= z;
        }
        self.closures += 1;
    }

    fn add_block(&mut self, i: u32, j: u32, m: &Block) {
        if let Some(row) = self.rows.get_mut(i as usize) {
            *row.entry(j).or_insert_with(Block::zeros) += m;
        }
    }

    fn multiply(&self, x: &[State], out: &mut [State]) {
        for (row, o) in self.rows.iter().zip(out.iter_mut()) {
            let mut acc = State::zeros();
            for (&j, m) in row {
                if let Some(xj) = x.get(j as usize) {
                    acc += m * xj;
                }
            }
            *o = acc;
        }
    }

    /// Solves the normal equations from the current estimate.
    pub fn solve(&mut self, tolerance: f64, max_iterations: usize) -> SolveReport {
        let n = self.len();
        let inverse: Vec<Block> = self
            .rows
            .iter()
            .enumerate()
            .map(|(i, row)| {
                row.get(&(i as u32))
                    .and_then(|d| d.cholesky())
                    .map(|c| c.inverse())
                    .unwrap_or_else(Block::identity)
            })
            .collect();
        let dot = |a: &[State], b: &[State]| a.iter().zip(b).map(|(x, y)| x.dot(y)).sum::<f64>();
        let b_norm = dot(&self.rhs, &self.rhs).sqrt();
        let mut x = std::mem::take(&mut self.estimate);
        let mut hx = vec![State::zeros(); n];
        self.multiply(&x, &mut hx);
        let mut r: Vec<State> = self.rhs.iter().zip(&hx).map(|(b, h)| b - h).collect();
        let mut z: Vec<State> = inverse.iter().zip(&r).map(|(m, v)| m * v).collect();
        let mut p = z.clone();
        let mut rz = dot(&r, &z);
        let mut report = SolveReport::default();
        let scale = b_norm.max(1e-300);
        let mut hp = vec![State::zeros(); n];
        for it in 0..=max_iterations {
            let rel = dot(&r, &r).sqrt() / scale;
            report.relative_residual = rel;
            report.iterations = it;
            if rel <= tolerance || b_norm == 0.0 {
                report.converged = true;
                break;
            }
            if it == max_iterations {
                break;
            }
            self.multiply(&p, &mut hp);
            let php = dot(&p, &hp);
            if php <= 0.0 || !php.is_finite() {
                break;
            }
            let alpha = rz / php;
            for ((xi, pi), (ri, hpi)) in x.iter_mut().zip(&p).zip(r.iter_mut().zip(&hp)) {
                *xi += pi * alpha;
                *ri -= hpi * alpha;
            }
            for ((zi, m), ri) in z.iter_mut().zip(&inverse).zip(&r) {
                *zi = m * ri;
            }
            let rz_next = dot(&r, &z);
            let beta = rz_next / rz;
            rz = rz_next;
            for (pi, zi) in p.iter_mut().zip(&z) {
                *pi = zi + *pi * beta;
            }
        }
        self.estimate = x;
        report
    }

    /// The correction (east, north, up) of node `k`.
    pub fn correction(&self, k: u32) -> Option<Vector3<f64>> {
        self.estimate.get(k as usize).map(|x| Vector3::new(x[0], x[1], x[2]))
    }

    /// The correction at any time: linear between the nodes either side
    /// (the drift is nearly linear in time between submap centres), carried
    /// at the nearest node's rate outside them.
    pub fn correction_at(&self, time_ns: i64) -> Option<Vector3<f64>> {
        let i = self.times_ns.partition_point(|&t| t <= time_ns);
        let at = |k: usize| self.estimate.get(k).zip(self.times_ns.get(k));
        let carried = |k: usize| {
            at(k).map(|(x, &t)| {
                let dt = time_ns.saturating_sub(t) as f64 * 1e-9;
                Vector3::new(x[0] + x[3] * dt, x[1] + x[4] * dt, x[2])
            })
        };
        if i == 0 {
            return carried(0);
        }
        match (at(i - 1), at(i)) {
            (Some((a, &ta)), Some((b, &tb))) if tb > ta => {
                let f = time_ns.saturating_sub(ta) as f64 / tb.saturating_sub(ta) as f64;
                let (ca, cb) = (a.fixed_rows::<3>(0), b.fixed_rows::<3>(0));
                Some((ca + (cb - ca) * f).into_owned())
            }
            _ => carried(i - 1),
        }
    }

    /// Bytes the graph holds (the memory the bench reports).
    pub fn bytes(&self) -> usize {
        let blocks: usize = self.rows.iter().map(BTreeMap::len).sum();
        // A B-tree entry: the key, the block, and about a third more in
        // node overhead and slack.
        blocks * (4 + std::mem::size_of::<Block>()) * 4 / 3
            + self.len() * (8 + 2 * std::mem::size_of::<State>() + 24)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain(n: usize, drift: &DriftModel) -> PoseGraph {
        let mut g = PoseGraph::default();
        for k in 0..n {
            g.add_node(k as i64 * 3_000_000_000, drift);
        }
        g
    }

    #[test]
    fn a_closure_pulls_the_chain_and_the_rate_follows() {
        let drift = DriftModel::default();
        let mut g = chain(40, &drift);
        // The navigation drifted 0.3 m east between node 0 and node 39.
        let info = Matrix3::from_diagonal(&Vector3::new(1e4, 1e4, 1e4));
        g.add_closure(0, 39, &Vector3::new(0.3, 0.0, 0.0), &info);
        let r = g.solve(1e-12, 1000);
        assert!(r.converged, "{r:?}");
        let c0 = g.correction(0).unwrap();
        let c39 = g.correction(39).unwrap();
        assert!(((c39 - c0).x - 0.3).abs() < 0.01, "{c0} {c39}");
        // A constant rate explains it best: the middle node is half way.
        let c20 = g.correction(20).unwrap();
        assert!(((c20 - c0).x - 0.3 * 20.0 / 39.0).abs() < 0.02, "{c20}");
        let half = g.correction_at(20 * 3_000_000_000 + 1_500_000_000).unwrap();
        let c21 = g.correction(21).unwrap();
        assert!((half.x - 0.5 * (c20.x + c21.x)).abs() < 1e-9);
    }

    #[test]
    fn a_closure_without_horizontal_information_moves_nothing_sideways() {
        let drift = DriftModel::default();
        let mut g = chain(10, &drift);
        let info = Matrix3::from_diagonal(&Vector3::new(0.0, 0.0, 1e4));
        g.add_closure(0, 9, &Vector3::new(5.0, -5.0, 0.1), &info);
        assert!(g.solve(1e-12, 1000).converged);
        let c = g.correction(9).unwrap() - g.correction(0).unwrap();
        assert!(c.x.abs() < 1e-9 && c.y.abs() < 1e-9, "{c}");
        // Depth moves, shared between the closure and the depth sensor's walk.
        assert!(c.z > 0.05 && c.z < 0.1, "{c}");
    }

    #[test]
    fn solving_again_from_the_answer_is_immediate_and_bit_identical() {
        let drift = DriftModel::default();
        let build = || {
            let mut g = chain(50, &drift);
            let info = Matrix3::identity() * 1e4;
            g.add_closure(3, 30, &Vector3::new(0.1, 0.2, 0.0), &info);
            g.add_closure(10, 45, &Vector3::new(-0.1, 0.05, 0.01), &info);
            g.solve(1e-12, 2000);
            g
        };
        let (a, mut b) = (build(), build());
        for k in 0..50 {
            assert_eq!(a.correction(k).unwrap(), b.correction(k).unwrap());
        }
        let again = b.solve(1e-6, 2000);
        assert_eq!(again.iterations, 0);
    }
}
