//! The tracker's gates and covariances: the quality gate
//! ([`quality_problem`]), the ICP normal equations at an answer
//! ([`information`]), the directions the geometry constrains
//! ([`constrain`]), the Kalman update of the held correction by a measured
//! one within them, whose distance the jump gate judges ([`kalman`]), the
//! confirmation of an untrusted acquisition ([`Pending`]), and how the held
//! correction's uncertainty grows between updates ([`process_noise`]).
//! Every way an answer can fail is one [`Rejection`].
//!
//! Every update is judged against the last accepted correction as a
//! 6-vector (translation of the model centre, then the rotation about it,
//! [`log_about`]), so the gates and the covariance are in metres and
//! radians where the wreck is.

use super::score::plane_utm;
use super::update::TrackerCounts;
use crate::cloud::PointCloud;
use crate::registration::{PreparedModel, RegistrationError, metrics::Metrics};
use crate::transform::{apply_matrix as apply, inverse_or_identity as inverse};
use nalgebra::{DMatrix, Matrix3, Matrix4, Matrix6, Rotation3, SymmetricEigen, Vector3, Vector6};
use seafuse_config::OnboardConfig;

/// The ICP normal equations at the answer, in corrected UTM coordinates.
pub(super) struct Information {
    pub(super) hessian: Matrix6<f64>,
    /// Residual variance (point-to-plane), m².
    pub(super) variance: f64,
    /// RMS distance of the soundings from the centre, metres (rotation scaling).
    pub(super) radius: f64,
}

impl Information {
    /// `σ² H⁻¹` within the constrained subspace.
    pub(super) fn covariance(&self, basis: &DMatrix<f64>) -> Matrix6<f64> {
        let hb = basis.transpose() * self.hessian * basis;
        match hb.try_inverse() {
            Some(inv) => {
                let c = basis * inv * basis.transpose() * self.variance;
                Matrix6::from_fn(|i, j| c[(i, j)])
            }
            None => Matrix6::zeros(),
        }
    }
}

pub(super) fn information(
    model: &PreparedModel,
    placement: &Matrix4<f64>,
    correction: &Matrix4<f64>,
    cloud: &PointCloud,
    centre: Vector3<f64>,
    inlier_rmse: f64,
) -> Information {
    let mut h = Matrix6::zeros();
    let (mut ssr, mut n, mut spread) = (0.0, 0usize, 0.0);
    let Some(level) = model.levels.first() else {
        return Information { hessian: h, variance: 0.0, radius: 1.0 };
    };
    let to_model = inverse(placement);
    let rot = placement.fixed_view::<3, 3>(0, 0).into_owned();
    let o = Vector3::from(model.origin);
    let threshold = (3.0 * inlier_rmse).max(level.voxel);
    let footprint2 = (4.0 * level.voxel).powi(2) as f32;
    // About 20,000 soundings are plenty for a 6×6 and keep this a few milliseconds.
    let stride = (cloud.len() / 20_000).max(1);
    for p in cloud.positions.iter().step_by(stride) {
        let c = apply(correction, &Vector3::from(*p));
        let m = apply(&to_model, &c) - o;
        let q32 = [m.x as f32, m.y as f32, m.z as f32];
        // The column index is exact within a voxel, the residual gate here.
        let Some((i, d2)) = level.columns.nearest(&q32) else { continue };
        if d2 > footprint2 {
            continue;
        }
        let Some((q_utm, nu)) = plane_utm(level, i, placement, &rot, &o) else { continue };
        let r = nu.dot(&(c - q_utm));
        if r.abs() > threshold {
            continue;
        }
        let lever = c - centre;
        let a = lever.cross(&nu);
        let j = Vector6::new(nu.x, nu.y, nu.z, a.x, a.y, a.z);
        h += j * j.transpose();
        ssr += r * r;
        spread += lever.norm_squared();
        n += 1;
    }
    let variance = if n > 6 { ssr / (n - 6) as f64 } else { 0.0 };
    let radius = if n > 0 { (spread / n as f64).sqrt().max(1e-3) } else { 1.0 };
    Information { hessian: h, variance, radius }
}

/// Orthonormal basis (6×k) of the directions the Hessian constrains, with
/// rotations weighed at the soundings' radius; and the axes left free.
pub(super) fn constrained_basis(
    h: &Matrix6<f64>,
    radius: f64,
    ratio: f64,
) -> (DMatrix<f64>, Vec<usize>) {
    let s = Vector6::new(1.0, 1.0, 1.0, 1.0 / radius, 1.0 / radius, 1.0 / radius);
    let hs = Matrix6::from_fn(|i, j| h[(i, j)] * s[i] * s[j]);
    let eig = SymmetricEigen::new(hs);
    let max = eig.eigenvalues.iter().fold(0.0f64, |a, &b| a.max(b));
    let mut cols = Vec::new();
    let mut scaled = Vec::new();
    for k in 0..6 {
        let v = eig.eigenvectors.column(k).into_owned();
        if max > 0.0 && eig.eigenvalues[k] >= ratio * max {
            // Back to unscaled coordinates, then re-orthonormalised below.
            cols.push(Vector6::from_fn(|i, _| v[i] * s[i]));
            scaled.push(v);
        }
    }
    // An axis is free when most of it lies outside the constrained span.
    let free: Vec<usize> =
        (0..6).filter(|&i| scaled.iter().map(|v| v[i] * v[i]).sum::<f64>() < 0.5).collect();
    let mut basis = DMatrix::<f64>::zeros(6, cols.len());
    for (k, c) in cols.iter().enumerate() {
        basis.set_column(k, c);
    }
    // The constrained directions in unscaled coordinates are not orthogonal;
    // an orthonormal basis of their span makes B·Bᵀ the projector.
    let basis = if cols.is_empty() { basis } else { basis.qr().q() };
    (basis, free)
}

/// A correction increment as translation of `centre` and rotation about it.
pub(super) struct Log6 {
    pub(super) vector: Vector6<f64>,
    pub(super) scale: f64,
}

pub(super) fn log_about(d: &Matrix4<f64>, centre: &Vector3<f64>) -> Log6 {
    let m = d.fixed_view::<3, 3>(0, 0).into_owned();
    let scale = m.determinant().abs().cbrt().max(1e-12);
    let r = Rotation3::from_matrix(&(m / scale));
    let t = apply(d, centre) - centre;
    let w = r.scaled_axis();
    Log6 { vector: Vector6::new(t.x, t.y, t.z, w.x, w.y, w.z), scale }
}

pub(super) fn exp_about(v: &Vector6<f64>, scale: f64, centre: &Vector3<f64>) -> Matrix4<f64> {
    let r: Matrix3<f64> = *Rotation3::new(Vector3::new(v[3], v[4], v[5])).matrix() * scale;
    let t = Vector3::new(v[0], v[1], v[2]) + centre - r * centre;
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
    m
}

/// Row-major 6×6, as [`super::Update::covariance`] carries it.
pub(super) fn flat36(m: &Matrix6<f64>) -> Vec<f64> {
    (0..36).map(|k| m[(k / 6, k % 6)]).collect()
}

/// Why an answer is not applied. The tracker's one rejection path counts
/// it ([`Rejection::count`]) and gives it as the update's `reason`.
#[derive(Debug, thiserror::Error)]
pub(super) enum Rejection {
    #[error("quality: fitness {fitness:.3} < {min}")]
    Fitness { fitness: f64, min: f64 },
    #[error("quality: inlier RMSE {rmse:.4} m > {max} m")]
    InlierRmse { rmse: f64, max: f64 },
    #[error("quality: {found} correspondences < {min}")]
    Correspondences { found: usize, min: usize },
    #[error("model not placed")]
    NotPlaced,
    #[error("singular innovation covariance")]
    SingularInnovation,
    #[error("jump: {sigma:.1} sigma from the last accepted correction (gate {gate})")]
    Jump { sigma: f64, gate: f64 },
    /// An acquisition from an untrusted prediction that the attempt before
    /// did not find.
    #[error(
        "acquisition: {sigma:.1} sigma from the previous attempt's answer (gate {gate}); awaiting a second consistent answer"
    )]
    Inconsistent { sigma: f64, gate: f64 },
    /// An acquisition from an untrusted prediction with no answer before it to compare.
    #[error("acquisition: awaiting a second consistent answer")]
    Unconfirmed,
    /// The registration itself failed.
    #[error("{0}")]
    Registration(#[from] RegistrationError),
}

impl Rejection {
    /// Counts it under its heading.
    pub(super) fn count(&self, counts: &mut TrackerCounts) {
        match self {
            Rejection::Fitness { .. }
            | Rejection::InlierRmse { .. }
            | Rejection::Correspondences { .. } => counts.rejected_quality += 1,
            Rejection::Jump { .. } => counts.rejected_jump += 1,
            Rejection::Inconsistent { .. } | Rejection::Unconfirmed => counts.unconfirmed += 1,
            Rejection::NotPlaced | Rejection::SingularInnovation | Rejection::Registration(_) => {
                counts.failed += 1
            }
        }
    }
}

/// The quality gate: what, if anything, `m` fails.
pub(super) fn quality_problem(c: &OnboardConfig, m: &Metrics) -> Option<Rejection> {
    if m.fitness < c.min_fitness {
        return Some(Rejection::Fitness { fitness: m.fitness, min: c.min_fitness });
    }
    if m.inlier_rmse > c.max_inlier_rmse_m {
        return Some(Rejection::InlierRmse { rmse: m.inlier_rmse, max: c.max_inlier_rmse_m });
    }
    if m.correspondences < c.min_correspondences {
        return Some(Rejection::Correspondences {
            found: m.correspondences,
            min: c.min_correspondences,
        });
    }
    None
}

/// How much the held correction's uncertainty grows in `dt` seconds, held
/// at a fitted drift rate of variance `held_rate_var` ((m/s)², `None`
/// before the first accepted update).
pub(super) fn process_noise(
    c: &OnboardConfig,
    held_rate_var: Option<f64>,
    dt: f64,
) -> Matrix6<f64> {
    // Never less than one update period of drift: the ICP covariance
    // alone ignores correlated residuals and is optimistic.
    let dt = dt.max(1.0 / c.rate_hz);
    let floor = (c.drift_mps / c.rate_hz).powi(2);
    let most = (c.drift_mps * dt).powi(2);
    // Held at a fitted rate, the correction errs by the rate's error
    // times the time carried plus the rate's random walk integrated;
    // past `max_extrapolation_s` it is held still while the drift goes
    // on, at up to `drift_mps`. Never more than `drift_mps` the whole time.
    let t = match held_rate_var {
        Some(rate_var) => {
            let carried = dt.min(c.max_extrapolation_s);
            let still = dt - carried;
            let walk = c.drift_rate_sigma_mps.powi(2) * carried.powi(3) / 3.0;
            (rate_var * carried * carried + walk + (c.drift_mps * still).powi(2)).clamp(floor, most)
        }
        None => most,
    };
    let r = (c.drift_deg_per_s.to_radians() * dt).powi(2);
    Matrix6::from_diagonal(&Vector6::new(t, t, t, r, r, r))
}

/// The directions an answer's normal equations constrain.
pub(super) struct Constrained {
    /// Orthonormal basis (6×k) of them.
    pub(super) basis: DMatrix<f64>,
    /// The projector onto them, `B·Bᵀ`.
    pub(super) proj: Matrix6<f64>,
    /// The axes left free (indices into [`super::update::AXES`]).
    pub(super) degenerate: Vec<usize>,
}

/// Directions the geometry does not constrain keep their predicted value.
/// Translation only (`estimate_rotation` false): the rotation stays at its
/// held value, so only the translational block informs (no rotation to
/// trade against), and only translations are reported free.
pub(super) fn constrain(fit: &Information, estimate_rotation: bool, ratio: f64) -> Constrained {
    let mut hessian = fit.hessian;
    if !estimate_rotation {
        for i in 3..6 {
            for j in 0..6 {
                hessian[(i, j)] = 0.0;
                hessian[(j, i)] = 0.0;
            }
        }
    }
    let (basis, mut degenerate) = constrained_basis(&hessian, fit.radius, ratio);
    if !estimate_rotation {
        degenerate.retain(|&i| i < 3);
    }
    let bb = &basis * basis.transpose();
    let proj = Matrix6::from_fn(|i, j| bb[(i, j)]);
    Constrained { basis, proj, degenerate }
}

/// The held correction updated by a measured one.
pub(super) struct Kalman {
    /// The correction to apply.
    pub(super) applied: Matrix4<f64>,
    pub(super) covariance: Matrix6<f64>,
    /// Mahalanobis distance of the measured change from the prediction.
    pub(super) sigma: f64,
}

/// A Kalman update of the prediction `predicted` (covariance `held`) by
/// the measured `correction` (covariance `measured_cov`) within the
/// constrained directions; along the others the correction is the held
/// one, with its uncertainty. `blend` false (anchored on this very answer,
/// nothing to blend with): the measurement as it stands. `None` when the
/// innovation covariance is singular.
pub(super) fn kalman(
    k: &Constrained,
    measured_cov: &Matrix6<f64>,
    held: &Matrix6<f64>,
    correction: &Matrix4<f64>,
    predicted: &Matrix4<f64>,
    centre: &Vector3<f64>,
    blend: bool,
) -> Option<Kalman> {
    let basis = &k.basis;
    let delta = log_about(&(correction * inverse(predicted)), centre);
    let filtered = k.proj * delta.vector;
    let pb = basis.transpose() * held * basis;
    let rb = basis.transpose() * measured_cov * basis;
    let db = basis.transpose() * filtered;
    let innovation = &pb + &rb;
    let s_inv = innovation.clone().try_inverse()?;
    let sigma = (db.transpose() * &s_inv * &db)[(0, 0)].max(0.0).sqrt();
    let (step, post) = if blend {
        let g = &pb * &s_inv;
        let eye = DMatrix::<f64>::identity(g.nrows(), g.ncols());
        (basis * (&g * &db), basis * ((eye - &g) * &pb) * basis.transpose())
    } else {
        (basis * &db, basis * &rb * basis.transpose())
    };
    let step = Vector6::from_fn(|i, _| step[(i, 0)]);
    let applied = exp_about(&step, delta.scale, centre) * predicted;
    let free = Matrix6::identity() - k.proj;
    let covariance = Matrix6::from_fn(|i, j| post[(i, j)]) + free * held * free;
    Some(Kalman { applied, covariance, sigma })
}

/// An acquisition from an untrusted prediction waiting for the next attempt to confirm it.
#[derive(Debug, Clone)]
pub(super) struct Pending {
    pub(super) time_ns: i64,
    /// The candidate as measured (before blending with the held correction).
    pub(super) correction: Matrix4<f64>,
    /// Its measurement covariance (the inflated ICP one).
    pub(super) covariance: Matrix6<f64>,
    pub(super) rate: Vector3<f64>,
    pub(super) rate_var: f64,
}

impl Pending {
    /// How far `correction` (measured with `measured_cov`, `dt` seconds
    /// later) lies from this answer under the constant-velocity model:
    /// this one carried forward at its fitted rate, within both
    /// measurements' covariances and the rate's, in the constrained
    /// directions. `None` when that covariance is singular.
    pub(super) fn sigma_to(
        &self,
        k: &Constrained,
        correction: &Matrix4<f64>,
        measured_cov: &Matrix6<f64>,
        centre: &Vector3<f64>,
        dt: f64,
    ) -> Option<f64> {
        let basis = &k.basis;
        let mut carried = Matrix4::identity();
        carried.fixed_view_mut::<3, 1>(0, 3).copy_from(&(self.rate * dt));
        let d = log_about(&(correction * inverse(&(carried * self.correction))), centre);
        let v = self.rate_var * dt * dt;
        let drift = Matrix6::from_diagonal(&Vector6::new(v, v, 0.0, 0.0, 0.0, 0.0));
        let both = basis.transpose() * (self.covariance + measured_cov + drift) * basis;
        let db = basis.transpose() * (k.proj * d.vector);
        let s = both.try_inverse()?;
        Some((db.transpose() * s * &db)[(0, 0)].max(0.0).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::onboard::update::AXES;

    #[test]
    fn log_and_exp_about_a_centre_round_trip() {
        let centre = Vector3::new(450_000.0, 3_960_000.0, -57.0);
        let v = Vector6::new(0.3, -0.2, 0.05, 0.001, -0.002, 0.01);
        let m = exp_about(&v, 0.9996, &centre);
        let l = log_about(&m, &centre);
        assert!((l.vector - v).norm() < 1e-9, "{:?}", l.vector);
        assert!((l.scale - 0.9996).abs() < 1e-12);
    }

    #[test]
    fn a_flat_hessian_frees_the_lateral_directions() {
        // Normals all up, soundings spread over a plane.
        let mut h = Matrix6::zeros();
        for i in -5..=5 {
            for j in -5..=5 {
                let lever = Vector3::new(i as f64, j as f64, 0.0);
                let n = Vector3::z();
                let a = lever.cross(&n);
                let jv = Vector6::new(n.x, n.y, n.z, a.x, a.y, a.z);
                h += jv * jv.transpose();
            }
        }
        let (basis, free) = constrained_basis(&h, 4.0, 1e-3);
        assert_eq!(free.iter().map(|&i| AXES[i]).collect::<Vec<_>>(), ["x", "y", "yaw"]);
        assert_eq!(basis.ncols(), 3);
        let p = &basis * basis.transpose();
        let lateral = p * Vector6::new(1.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(lateral.norm() < 1e-9, "no lateral part survives: {lateral:?}");
    }
}
