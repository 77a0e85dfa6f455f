//! Robust point-to-plane ICP: Gauss-Newton with a Geman-McClure kernel, an
//! adaptive correspondence distance, and updates confined to the directions
//! the geometry constrains (so a flat seabed cannot drag the answer sideways).
//!
//! Sums run in one fixed order in f64, so results are bit-for-bit repeatable.

use super::kdtree::{ColumnIndex, Tree};
use nalgebra::{Matrix3, Rotation3, SMatrix, SVector, SymmetricEigen, Vector3};

type Mat7 = SMatrix<f64, 7, 7>;
type Vec7 = SVector<f64, 7>;

/// `x' = scale · R · x + t`, from one local frame into another.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
    pub scale: f64,
}

impl Default for Pose {
    fn default() -> Self {
        Pose { rotation: Matrix3::identity(), translation: Vector3::zeros(), scale: 1.0 }
    }
}

impl Pose {
    /// Rotation about z by `yaw` radians, then a translation.
    pub fn from_yaw(yaw: f64, t: Vector3<f64>) -> Self {
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
        Pose { rotation: *r.matrix(), translation: t, scale: 1.0 }
    }

    #[inline]
    pub fn apply(&self, p: &[f32; 3]) -> Vector3<f64> {
        let v = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        self.rotation * v * self.scale + self.translation
    }
}

/// The six rigid directions, in the order the Hessian uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Dof {
    Roll,
    Pitch,
    Yaw,
    X,
    Y,
    Z,
}

impl Dof {
    const ALL: [Dof; 6] = [Dof::Roll, Dof::Pitch, Dof::Yaw, Dof::X, Dof::Y, Dof::Z];
    pub fn name(self) -> &'static str {
        match self {
            Dof::Roll => "roll",
            Dof::Pitch => "pitch",
            Dof::Yaw => "yaw",
            Dof::X => "x",
            Dof::Y => "y",
            Dof::Z => "z",
        }
    }
}

/// The model side of ICP: surface points with normals and their tree.
pub struct Target<'a> {
    pub points: &'a [[f32; 3]],
    pub normals: &'a [[f32; 3]],
    pub tree: &'a Tree,
    /// The same points by column: the fast lookup, used when present.
    pub columns: Option<&'a ColumnIndex>,
    /// The model's horizontal footprint, to skip the tree search for points off it.
    pub footprint: Option<&'a super::coarse::HeightMap>,
}

impl Target<'_> {
    #[inline]
    pub fn nearest(&self, p: &Vector3<f64>) -> Option<(usize, f32)> {
        if let Some(c) = self.columns {
            return c.nearest(&[p.x as f32, p.y as f32, p.z as f32]);
        }
        if let Some(f) = self.footprint
            && !f.near(p.x, p.y)
        {
            return None;
        }
        self.tree.nearest(&[p.x as f32, p.y as f32, p.z as f32])
    }
}

#[derive(Debug, Clone, Copy)]
pub struct IcpParams {
    pub max_iterations: usize,
    /// Starting correspondence distance, metres.
    pub max_distance: f64,
    /// The distance never shrinks below this (about the voxel size: a
    /// correct match may sit that far from the nearest model centroid).
    pub min_distance: f64,
    pub estimate_scale: bool,
    /// Eigenvalue ratio (to the largest) below which a direction counts as unconstrained.
    pub degenerate_ratio: f64,
}

#[derive(Debug, Clone)]
pub struct IcpOutcome {
    pub pose: Pose,
    pub iterations: usize,
    pub converged: bool,
    /// Final correspondence distance.
    pub max_distance: f64,
    /// Robust scale of the point-to-plane residuals (1.4826 · MAD).
    pub sigma: f64,
    pub correspondences: usize,
    pub degenerate: Vec<Dof>,
    /// Normalised eigenvalues of the final Hessian (ascending), for reports.
    pub eigen_ratios: [f64; 6],
}

/// How a run ends and how wide its kernel gets once the correspondence
/// distance has shrunk to its floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Schedule {
    /// Converged once a step moves the cloud (at its own radius) less than
    /// this many floor distances.
    pub tolerance: f64,
    /// Kernel width at the floor, in robust sigmas of the residuals. One
    /// sigma rejects hard but keeps only 44 % of least squares' efficiency on
    /// Gaussian noise; three keep 91 % and still silence gross outliers
    /// (weight 0.04 at six sigmas).
    pub final_kernel: f64,
    /// Robust sigma of a previous run on the same soundings: starts settled,
    /// with the final kernel (NaN: none).
    pub prior_sigma: f64,
    /// Solve for the translation alone, rotation and scale held (a settle
    /// after a converged run; degeneracy is then that run's to report).
    pub translation_only: bool,
}

impl Schedule {
    /// Hypothesis checks and intermediate levels: robust, and tight enough.
    pub const COARSE: Schedule = Schedule {
        tolerance: 1e-3,
        final_kernel: 1.0,
        prior_sigma: f64::NAN,
        translation_only: false,
    };
    /// An intermediate level on the way to the finest: only needs to land
    /// well inside the next level's basin.
    pub const PASS: Schedule = Schedule {
        tolerance: 2e-2,
        final_kernel: 1.0,
        prior_sigma: f64::NAN,
        translation_only: false,
    };
    /// The finest level: efficient near the solution, converged to a fifth
    /// of a millimetre per voxel metre (below that correspondences only flicker).
    pub const FINAL: Schedule = Schedule {
        tolerance: 2e-3,
        final_kernel: 3.0,
        prior_sigma: f64::NAN,
        translation_only: false,
    };
    /// The last iterations on every sounding, from a converged answer: the
    /// distance floor at two voxels and the kernel at six sigmas, nearly least
    /// squares on the good matches (gross outliers are beyond the gate). A
    /// gate of one voxel on soundings whose noise is half a voxel cuts the
    /// residual distribution unevenly where the beams meet slopes obliquely,
    /// and that shifts the answer in proportion to the noise.
    pub const POLISH: Schedule = Schedule {
        tolerance: 2e-3,
        final_kernel: 6.0,
        prior_sigma: f64::NAN,
        translation_only: false,
    };
    /// After [`Schedule::POLISH`] in a cold registration (offline, or an
    /// on-board acquisition; never the warm refine): the translation alone, at two
    /// sigmas. The wide polish kernel still lets the tails of the residuals
    /// on the wreck's oblique faces pull the translation by a few tenths of a
    /// millimetre on full-coverage surveys; a tight kernel on the rotation
    /// too would cost rotation on half-coverage, noisy ones.
    /// It comes to rest at a tenth of the other schedules' step: a
    /// translation-only step is cheap and half a million soundings still
    /// resolve it, in two or three more passes.
    pub const SETTLE: Schedule = Schedule {
        tolerance: 2e-4,
        final_kernel: 2.0,
        prior_sigma: f64::NAN,
        translation_only: true,
    };
}

/// Runs ICP from `init`; `source` points are in their own local frame.
pub fn icp(source: &[[f32; 3]], target: &Target, init: Pose, params: &IcpParams) -> IcpOutcome {
    icp_scheduled(source, target, init, params, &Schedule::COARSE)
}

/// Sums of one pass over the correspondences.
struct Pass {
    /// Upper triangle of Jᵀ W J, row by row, and Jᵀ W r.
    h: [f64; 28],
    g: [f64; 7],
    count: usize,
    /// Sum of matched points, and of their squared distances to the linearisation centre.
    sum: Vector3<f64>,
    spread: f64,
}

/// [`icp`] with an explicit [`Schedule`].
///
/// One pass over the soundings per iteration: each correspondence is found,
/// weighted and summed at once. The kernel width and the rotation centre
/// come from the previous iteration (any centre gives a valid Gauss-Newton
/// step; the kernel only needs the residuals' scale), so no list of matches
/// is kept, only their absolute residuals for the robust sigma.
pub fn icp_scheduled(
    source: &[[f32; 3]],
    target: &Target,
    init: Pose,
    params: &IcpParams,
    schedule: &Schedule,
) -> IcpOutcome {
    let mut pose = init;
    let floor = params.min_distance;
    let mut tau = params.max_distance.max(floor);
    let mut abs_r: Vec<f64> = Vec::with_capacity(source.len());
    let mut out = IcpOutcome {
        pose,
        iterations: 0,
        converged: false,
        max_distance: tau,
        sigma: f64::NAN,
        correspondences: 0,
        degenerate: Vec::new(),
        eigen_ratios: [0.0; 6],
    };
    if source.is_empty() {
        out.degenerate = Dof::ALL.to_vec();
        return out;
    }
    let mut mean = Vector3::zeros();
    for p in source {
        mean += Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
    }
    mean /= source.len() as f64;
    let mut centre = pose.rotation * mean * pose.scale + pose.translation;
    let mut sigma = schedule.prior_sigma;
    let mut settled = sigma.is_finite();
    for iteration in 0..params.max_iterations {
        // The kernel never gets narrower than a third of the current distance:
        // while misaligned, the seabed fits well and the wreck does not, and a
        // kernel scaled to the seabed alone would silence the wreck.
        let width = if settled { schedule.final_kernel } else { 1.0 };
        let kappa = if sigma.is_finite() { (width * sigma).max(tau / 3.0) } else { tau / 3.0 };
        let pass = accumulate_chunked(
            source,
            target,
            &pose,
            tau,
            kappa,
            &centre,
            params.estimate_scale,
            &mut abs_r,
        );
        out.iterations = iteration + 1;
        out.correspondences = pass.count;
        if pass.count < 12 {
            out.degenerate = Dof::ALL.to_vec();
            break;
        }
        let mid = abs_r.len() / 2;
        abs_r.select_nth_unstable_by(mid, f64::total_cmp);
        sigma = (1.4826 * abs_r.get(mid).copied().unwrap_or(0.0)).max(floor * 0.05);
        out.sigma = sigma;

        let mut h = Mat7::zeros();
        let mut k = 0;
        for i in 0..7 {
            for l in i..7 {
                h[(i, l)] = pass.h[k];
                h[(l, i)] = pass.h[k];
                k += 1;
            }
        }
        let g = Vec7::from_column_slice(&pass.g);
        let c = centre;
        // Rotations scaled to metres at the cloud's own radius so the
        // eigenvalues of rotation and translation compare.
        let radius = (pass.spread / pass.count as f64).sqrt().max(1e-3);
        let mut s = Vec7::from_element(1.0);
        for k in 0..3 {
            s[k] = 1.0 / radius;
        }
        s[6] = 1.0 / radius;
        // Held parameters drop out of the normal equations (the rotation is
        // parameters 0-2, scale 6): their eigenvectors then have zero eigenvalues.
        let held = |i: usize| schedule.translation_only && !(3..6).contains(&i);
        let hs =
            Mat7::from_fn(|i, j| if held(i) || held(j) { 0.0 } else { h[(i, j)] * s[i] * s[j] });
        let gs = Vec7::from_fn(|i, _| if held(i) { 0.0 } else { g[i] * s[i] });
        let n_dof = if params.estimate_scale { 7 } else { 6 };
        let (delta_s, degenerate, ratios) =
            constrained_solve(&hs, &gs, n_dof, params.degenerate_ratio);
        out.degenerate = degenerate;
        out.eigen_ratios = ratios;
        let delta = Vec7::from_fn(|i, _| -delta_s[i] * s[i]);
        let omega = Vector3::new(delta[0], delta[1], delta[2]);
        let v = Vector3::new(delta[3], delta[4], delta[5]);
        let ds = if params.estimate_scale { delta[6] } else { 0.0 };
        let rd = *Rotation3::new(omega).matrix();
        pose = Pose {
            rotation: rd * pose.rotation,
            translation: rd * (pose.translation - c) * (1.0 + ds) + c + v,
            scale: pose.scale * (1.0 + ds),
        };
        // The matched points, moved by this step: next iteration's centre.
        centre = rd * (pass.sum / pass.count as f64 - c) * (1.0 + ds) + c + v;
        out.pose = pose;
        out.max_distance = tau;
        // Shrink the distance to the residual spread, never below the floor.
        // Shrinks by at most 30 % per iteration, so the basin narrows gradually.
        let next = (4.0 * sigma).clamp((0.7 * tau).max(floor), tau.max(floor));
        // Settled: the distance has stopped shrinking, at the floor or at
        // the spread of the residuals (noisy soundings).
        let was_settled = settled;
        settled = settled || next >= tau * 0.99;
        tau = next;
        let step = omega.norm() * radius + v.norm() + ds.abs() * radius;
        if step < schedule.tolerance * floor && was_settled {
            out.converged = true;
            break;
        }
    }
    out
}

/// Soundings per task of a pass. A cloud no larger than this (an on-board
/// update's) is summed on the calling thread alone, exactly as [`accumulate`]
/// sums it; a larger one (an offline survey) goes to the cores in runs of
/// this length, summed in run order, so the answer depends on this length
/// only and is bit-identical on any number of cores.
const PASS_CHUNK: usize = 65_536;

#[allow(clippy::too_many_arguments)]
fn accumulate_chunked(
    source: &[[f32; 3]],
    target: &Target,
    pose: &Pose,
    tau: f64,
    kappa: f64,
    centre: &Vector3<f64>,
    estimate_scale: bool,
    abs_r: &mut Vec<f64>,
) -> Pass {
    if source.len() <= PASS_CHUNK {
        return accumulate(source, target, pose, tau, kappa, centre, estimate_scale, abs_r);
    }
    let parts = super::par::map_chunks(source, PASS_CHUNK, |run| {
        let mut abs = Vec::with_capacity(run.len());
        let pass = accumulate(run, target, pose, tau, kappa, centre, estimate_scale, &mut abs);
        (pass, abs)
    });
    abs_r.clear();
    let mut total =
        Pass { h: [0.0; 28], g: [0.0; 7], count: 0, sum: Vector3::zeros(), spread: 0.0 };
    for (p, abs) in parts {
        for (t, v) in total.h.iter_mut().zip(p.h) {
            *t += v;
        }
        for (t, v) in total.g.iter_mut().zip(p.g) {
            *t += v;
        }
        total.count += p.count;
        total.sum += p.sum;
        total.spread += p.spread;
        abs_r.extend(abs);
    }
    total
}

#[allow(clippy::too_many_arguments)]
fn accumulate(
    source: &[[f32; 3]],
    target: &Target,
    pose: &Pose,
    tau: f64,
    kappa: f64,
    centre: &Vector3<f64>,
    estimate_scale: bool,
    abs_r: &mut Vec<f64>,
) -> Pass {
    abs_r.clear();
    let mut pass = Pass { h: [0.0; 28], g: [0.0; 7], count: 0, sum: Vector3::zeros(), spread: 0.0 };
    let tau2 = (tau * tau) as f32;
    let kappa2 = kappa * kappa;
    let rot = pose.rotation * pose.scale;
    let t = pose.translation;
    for sp in source {
        let p = rot * Vector3::new(sp[0] as f64, sp[1] as f64, sp[2] as f64) + t;
        let Some((i, d2)) = target.nearest(&p) else { continue };
        if d2 > tau2 {
            continue;
        }
        let (Some(q), Some(n)) = (target.points.get(i), target.normals.get(i)) else { continue };
        let n = Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64);
        let q = Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64);
        let r = n.dot(&(p - q));
        abs_r.push(r.abs());
        let d = p - centre;
        pass.count += 1;
        pass.sum += p;
        pass.spread += d.norm_squared();
        let w = kappa2 / (kappa2 + r * r);
        let w = w * w;
        let a = d.cross(&n);
        let dscale = if estimate_scale { n.dot(&d) } else { 0.0 };
        let j = [a.x, a.y, a.z, n.x, n.y, n.z, dscale];
        let mut k = 0;
        for (row, &ji) in j.iter().enumerate() {
            let wi = w * ji;
            pass.g[row] += wi * r;
            for &jl in &j[row..] {
                pass.h[k] += wi * jl;
                k += 1;
            }
        }
    }
    pass
}

/// One robust point-to-plane pass for a translation alone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TranslationPass {
    /// `Jᵀ W J` of the translation (unscaled: the caller divides by the
    /// residuals' variance).
    pub h: Matrix3<f64>,
    /// `Jᵀ W r`: the Gauss-Newton step is `−h⁻¹ g`.
    pub g: Vector3<f64>,
    pub count: usize,
    /// Median absolute point-to-plane residual of the matches (NaN: none).
    pub median_abs: f64,
}

/// The sums of one ICP pass over `source` moved by `translation` alone
/// (correspondences within `tau`, Geman-McClure kernel of width `kappa`),
/// for callers that solve the translation their own way: the SLAM
/// closures, which hold the directions the seabed leaves unconstrained.
pub fn translation_pass(
    source: &[[f32; 3]],
    target: &Target,
    translation: &Vector3<f64>,
    tau: f64,
    kappa: f64,
) -> TranslationPass {
    let mut abs_r = Vec::with_capacity(source.len());
    let pose = Pose { translation: *translation, ..Pose::default() };
    let centre = Vector3::zeros();
    let pass = accumulate(source, target, &pose, tau, kappa, &centre, false, &mut abs_r);
    // Row-major upper triangle of the 7 × 7 sums: the translation rows 3-5
    // start at 18, 22 and 25.
    let at = |i: usize, l: usize| {
        let (i, l) = if i <= l { (i, l) } else { (l, i) };
        let k = 7 * i - i * i.saturating_sub(1) / 2 + (l - i);
        pass.h.get(k).copied().unwrap_or(0.0)
    };
    let h = Matrix3::from_fn(|i, l| at(i + 3, l + 3));
    let g = Vector3::new(pass.g[3], pass.g[4], pass.g[5]);
    let median_abs = if abs_r.is_empty() {
        f64::NAN
    } else {
        let mid = abs_r.len() / 2;
        abs_r.select_nth_unstable_by(mid, f64::total_cmp);
        abs_r.get(mid).copied().unwrap_or(f64::NAN)
    };
    TranslationPass { h, g, count: pass.count, median_abs }
}

/// Solves `H δ = g` only in the eigen-directions whose eigenvalue is at least
/// `ratio` of the largest; the rest are left at zero and named.
fn constrained_solve(h: &Mat7, g: &Vec7, n_dof: usize, ratio: f64) -> (Vec7, Vec<Dof>, [f64; 6]) {
    let eig = SymmetricEigen::new(*h);
    let mut delta = Vec7::zeros();
    let mut degenerate = Vec::new();
    let max = eig.eigenvalues.iter().take(7).fold(0.0f64, |a, &b| a.max(b));
    let mut ratios = [0.0; 6];
    let mut rigid: Vec<f64> = Vec::with_capacity(7);
    for k in 0..7 {
        let v = eig.eigenvectors.column(k);
        let lambda = eig.eigenvalues[k];
        // A direction that is mostly the (fixed) scale axis is left out when scale is not estimated.
        let scale_part = v[6].abs();
        if n_dof == 6 && scale_part > 0.7 {
            continue;
        }
        rigid.push(if max > 0.0 { lambda / max } else { 0.0 });
        if max <= 0.0 || lambda < ratio * max {
            let mut best = 0;
            for i in 1..6 {
                if v[i].abs() > v[best].abs() {
                    best = i;
                }
            }
            if let Some(d) = Dof::ALL.get(best)
                && scale_part <= 0.7
                && !degenerate.contains(d)
            {
                degenerate.push(*d);
            }
            continue;
        }
        let coef = v.dot(g) / lambda;
        delta += v * coef;
    }
    if n_dof == 6 {
        delta[6] = 0.0;
    }
    rigid.sort_by(f64::total_cmp);
    for (slot, r) in ratios.iter_mut().zip(&rigid) {
        *slot = *r;
    }
    degenerate.sort();
    (delta, degenerate, ratios)
}
