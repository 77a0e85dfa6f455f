//! 6-DOF global search for models in an arbitrary frame (tilted, any
//! rotation): FPFH correspondences, then RANSAC on triples of them with the
//! cheap rejections first (edge lengths must agree, as rigid or similarity
//! motions keep them; the triple must map onto itself), scored by how many
//! correspondences the hypothesis carries within a distance. The best
//! distinct hypotheses are polished by a least-squares fit (Umeyama) on
//! their inliers and handed to the caller for ICP verification.
//!
//! The sampler is SplitMix64 from a fixed seed, so a run is repeatable bit for bit.

use super::features::{self, FeatureCloud};
use super::icp::Pose;
use nalgebra::{Matrix3, Vector3};

/// SplitMix64: a seeded sampler with no dependency whose sequence can never
/// change under a crate upgrade (that would change answers).
struct Sampler(u64);

impl Sampler {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `0..n` (n > 0), by multiply-shift.
    fn below(&mut self, n: usize) -> usize {
        ((self.next() >> 32).wrapping_mul(n as u64) >> 32) as usize
    }
}

#[derive(Debug, Clone, Copy)]
pub struct RansacParams {
    pub iterations: usize,
    pub seed: u64,
    /// A correspondence is an inlier within this distance, metres.
    pub inlier_distance: f64,
    /// Edge lengths of a sampled triple must agree to this ratio (Open3D: 0.9).
    pub edge_ratio: f64,
    /// Triples with an edge shorter than this are too small to fix a rotation.
    pub min_edge: f64,
    /// Allow a scale factor within `[1/max_scale, max_scale]`.
    pub estimate_scale: bool,
    pub max_scale: f64,
    /// Distinct hypotheses returned.
    pub hypotheses: usize,
}

/// What a search drew from: the matched pairs, and the draws that passed
/// the cheap tests and were scored, which is what chance has to beat.
#[derive(Debug, Clone, Default)]
pub struct Search {
    /// Distinct poses, best first.
    pub hypotheses: Vec<Hypothesis>,
    pub pairs: usize,
    pub scored: usize,
}

#[derive(Debug, Clone, Copy)]
pub struct Hypothesis {
    pub pose: Pose,
    /// Correspondences within the inlier distance.
    pub inliers: usize,
}

fn v3(p: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

/// Least-squares similarity (or rigid, `with_scale` false) taking `src` onto
/// `dst` (Umeyama 1991). `None` for fewer than three pairs or a degenerate set.
pub fn umeyama(src: &[Vector3<f64>], dst: &[Vector3<f64>], with_scale: bool) -> Option<Pose> {
    let n = src.len().min(dst.len());
    if n < 3 {
        return None;
    }
    let ms = src.iter().take(n).sum::<Vector3<f64>>() / n as f64;
    let md = dst.iter().take(n).sum::<Vector3<f64>>() / n as f64;
    let mut cov = Matrix3::zeros();
    let mut var = 0.0;
    for (s, d) in src.iter().zip(dst).take(n) {
        let (a, b) = (s - ms, d - md);
        cov += b * a.transpose();
        var += a.norm_squared();
    }
    cov /= n as f64;
    var /= n as f64;
    if var <= 0.0 {
        return None;
    }
    let svd = cov.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut s = Matrix3::identity();
    if (u.determinant() * vt.determinant()) < 0.0 {
        s[(2, 2)] = -1.0;
    }
    let rotation = u * s * vt;
    let d = svd.singular_values;
    let scale = if with_scale {
        (d[0] * s[(0, 0)] + d[1] * s[(1, 1)] + d[2] * s[(2, 2)]) / var
    } else {
        1.0
    };
    if !(scale.is_finite() && scale > 0.0) {
        return None;
    }
    let translation = md - rotation * ms * scale;
    Some(Pose { rotation, translation, scale })
}

fn apply(pose: &Pose, p: &Vector3<f64>) -> Vector3<f64> {
    pose.rotation * p * pose.scale + pose.translation
}

fn inliers(pose: &Pose, pairs: &[(Vector3<f64>, Vector3<f64>)], d2: f64) -> usize {
    pairs.iter().filter(|(s, t)| (apply(pose, s) - t).norm_squared() <= d2).count()
}

/// Whether two poses are the same hypothesis: within `angle` radians and `dist` metres at `at`.
fn same(a: &Pose, b: &Pose, at: &Vector3<f64>, angle: f64, dist: f64) -> bool {
    let r = a.rotation * b.rotation.transpose();
    let cos = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    cos.acos() < angle && (apply(a, at) - apply(b, at)).norm() < dist
}

/// Correspondences a hypothesis is drawn from: its own inliers before any
/// other pair supports it.
pub const SAMPLE: usize = 3;

/// Searches poses taking `source` onto `target`; best first.
pub fn ransac(source: &FeatureCloud, target: &FeatureCloud, p: &RansacParams) -> Search {
    let corr = features::correspond(&source.features, &target.features, 30);
    let pairs: Vec<(Vector3<f64>, Vector3<f64>)> = corr
        .iter()
        .filter_map(|&(i, j)| {
            let s = source.points.get(*source.keypoints.get(i as usize)? as usize)?;
            let t = target.points.get(*target.keypoints.get(j as usize)? as usize)?;
            Some((v3(s), v3(t)))
        })
        .collect();
    if pairs.len() < 3 {
        return Search { pairs: pairs.len(), ..Search::default() };
    }
    let d2 = p.inlier_distance * p.inlier_distance;
    let mut rng = Sampler(p.seed);
    let n = pairs.len();
    let (lo, hi) = if p.estimate_scale { (1.0 / p.max_scale, p.max_scale) } else { (1.0, 1.0) };
    // (inliers, iteration, pose) of every triple that passed the cheap tests.
    let mut found: Vec<(usize, usize, Pose)> = Vec::new();
    let mut scored = 0usize;
    for iteration in 0..p.iterations {
        let a = rng.below(n);
        let b = rng.below(n);
        let c = rng.below(n);
        if a == b || b == c || a == c {
            continue;
        }
        let (Some(pa), Some(pb), Some(pc)) = (pairs.get(a), pairs.get(b), pairs.get(c)) else {
            continue;
        };
        let mut ok = true;
        let mut ratios = [0.0f64; 3];
        for (k, (x, y)) in [(pa, pb), (pb, pc), (pa, pc)].into_iter().enumerate() {
            let ls = (x.0 - y.0).norm();
            let lt = (x.1 - y.1).norm();
            if ls < p.min_edge || lt < p.min_edge * lo {
                ok = false;
                break;
            }
            ratios[k] = lt / ls;
        }
        if !ok {
            continue;
        }
        let (rmin, rmax) =
            ratios.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &r| (a.min(r), b.max(r)));
        // Rigid: each edge keeps its length; similar: all edges share one ratio.
        if rmin < p.edge_ratio * rmax || rmax < p.edge_ratio * lo || rmin * p.edge_ratio > hi {
            continue;
        }
        let src = [pa.0, pb.0, pc.0];
        let dst = [pa.1, pb.1, pc.1];
        let Some(pose) = umeyama(&src, &dst, p.estimate_scale) else { continue };
        if src.iter().zip(&dst).any(|(s, t)| (apply(&pose, s) - t).norm_squared() > d2) {
            continue;
        }
        scored += 1;
        let count = inliers(&pose, &pairs, d2);
        if count >= 3 {
            found.push((count, iteration, pose));
        }
    }
    found.sort_by(|x, y| y.0.cmp(&x.0).then(x.1.cmp(&y.1)));

    let centre = pairs.iter().map(|(s, _)| *s).sum::<Vector3<f64>>() / n as f64;
    let mut out: Vec<Hypothesis> = Vec::new();
    // Most survivors are near-copies of a few answers: polish a bounded number.
    for (_, _, pose) in found.into_iter().take(50 * p.hypotheses.max(1)) {
        if out.len() >= p.hypotheses {
            break;
        }
        let mut pose = pose;
        // Polish on the inliers twice: the set grows as the fit improves.
        for _ in 0..2 {
            let (s, t): (Vec<_>, Vec<_>) = pairs
                .iter()
                .filter(|(s, t)| (apply(&pose, s) - t).norm_squared() <= d2)
                .map(|(s, t)| (*s, *t))
                .unzip();
            match umeyama(&s, &t, p.estimate_scale) {
                Some(q) if (lo * 0.999..=hi * 1.001).contains(&q.scale) => pose = q,
                _ => break,
            }
        }
        let count = inliers(&pose, &pairs, d2);
        let duplicate = out
            .iter()
            .any(|h| same(&h.pose, &pose, &centre, 10f64.to_radians(), 4.0 * p.inlier_distance));
        if !duplicate {
            out.push(Hypothesis { pose, inliers: count });
        }
    }
    out.sort_by_key(|h| std::cmp::Reverse(h.inliers));
    Search { hypotheses: out, pairs: n, scored }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn umeyama_recovers_a_similarity() {
        let r = *Rotation3::from_euler_angles(0.3, -0.5, 2.0).matrix();
        let t = Vector3::new(4.0, -2.0, 7.0);
        let src: Vec<Vector3<f64>> = (0..20)
            .map(|i| {
                let f = i as f64;
                Vector3::new(f.sin() * 3.0, (f * 0.7).cos() * 2.0, f * 0.1)
            })
            .collect();
        let dst: Vec<Vector3<f64>> = src.iter().map(|s| r * s * 1.04 + t).collect();
        let pose = umeyama(&src, &dst, true).unwrap();
        assert!((pose.scale - 1.04).abs() < 1e-9);
        assert!((pose.rotation - r).norm() < 1e-9);
        assert!((pose.translation - t).norm() < 1e-9);
        let rigid =
            umeyama(&src, &src.iter().map(|s| r * s + t).collect::<Vec<_>>(), false).unwrap();
        assert_eq!(rigid.scale, 1.0);
        assert!((rigid.rotation - r).norm() < 1e-9);
    }
}
