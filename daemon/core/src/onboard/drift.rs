//! The drift fit: the navigation drifts at a nearly constant rate (a
//! current the DVL does not see), so each update fits the translation and
//! that rate together over the map ([`fit_drift`], a constant-velocity
//! state with a random-walk prior on the rate, refined where the geometry
//! constrains it by [`refit`]), and the map is deskewed with the rate
//! ([`deskewed`]) before it is registered.

use super::gate::{Information, constrained_basis, information};
use super::score::plane_utm;
use crate::cloud::PointCloud;
use crate::registration::PreparedModel;
use crate::transform::apply_matrix as apply;
use nalgebra::{Matrix3, Matrix4, Matrix6, Vector3};

/// A map sounding as if the whole map had been navigated with the drift at
/// `now`, with its age (seconds, negative).
pub(super) fn deskewed(
    p: &[f64; 3],
    time_utc_ns: i64,
    rate: &Vector3<f64>,
    now: i64,
) -> ([f64; 3], f64) {
    let age = seconds_between(time_utc_ns, now);
    ([p[0] + rate.x * age, p[1] + rate.y * age, p[2] + rate.z * age], age)
}

/// `a − b` in seconds. Ping times come from the sensors: a corrupt one
/// saturates instead of overflowing.
pub(super) fn seconds_between(a: i64, b: i64) -> f64 {
    a.saturating_sub(b) as f64 * 1e-9
}

pub(super) fn clamp_rate(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    if v.norm() > max { v * (max / v.norm()) } else { v }
}

/// How much the drift rate may change between updates, and the factor on
/// the residuals' variance (correlated residuals) in [`fit_drift`].
pub(super) struct DriftPrior {
    pub(super) rate_sigma: f64,
    pub(super) inflation: f64,
}

struct DriftFit {
    /// Added to the correction's translation, metres.
    shift: Vector3<f64>,
    /// Added to the drift rate (easting, northing), m/s.
    rate: nalgebra::Vector2<f64>,
    /// The rate's posterior variance (the larger axis), (m/s)².
    rate_var: f64,
}

/// Translation and horizontal drift rate fitted together, point to plane,
/// over the map: a sounding `age` seconds old (negative) moves by
/// `shift + rate · age`. The navigation drifts nearly at a constant rate
/// (a current the DVL does not see), so a map spanning seconds of it is
/// sheared: a translation alone fits its middle, seconds behind the
/// vehicle; the rate makes the fit hold at the newest ping. The rate is
/// weakly observed by one pass, so it has a prior (no change, with
/// `rate_sigma`), and the data's weight is divided by the inflation.
/// `None` when too few soundings match.
fn fit_drift(
    model: &PreparedModel,
    placement: &Matrix4<f64>,
    correction: &Matrix4<f64>,
    cloud: &PointCloud,
    ages: &[f64],
    inlier_rmse: f64,
    prior: &DriftPrior,
) -> Option<DriftFit> {
    type M5 = nalgebra::Matrix5<f64>;
    type V5 = nalgebra::Vector5<f64>;
    let level = model.levels.first()?;
    let to_model = placement.try_inverse()?;
    let rot = placement.fixed_view::<3, 3>(0, 0).into_owned();
    let o = Vector3::from(model.origin);
    let sigma = inlier_rmse.max(0.2 * level.voxel);
    let kappa2 = (3.0 * sigma).powi(2);
    let data_weight = 1.0 / (sigma * sigma * prior.inflation.max(1.0));
    let rate_info = 1.0 / prior.rate_sigma.max(1e-6).powi(2);
    // A weak prior on the translation (half a metre) keeps directions the
    // geometry does not constrain from wandering; the judge drops them anyway.
    let shift_info = 4.0;
    // Five parameters: 10,000 soundings are plenty, and keep this a few milliseconds.
    let stride = cloud.len().div_ceil(10_000).max(1);
    let mut x = V5::zeros();
    let mut matched = 0;
    let mut rate_var = prior.rate_sigma.powi(2);
    // From a converged refinement: the gate at two voxels catches the
    // shear of a wrong rate, then the finest level's one.
    for gate in [2.0, 1.0, 1.0, 1.0] {
        let gate2 = ((gate * level.voxel).powi(2)) as f32;
        let mut h = M5::zeros();
        let mut g = V5::zeros();
        matched = 0;
        for (p, &age) in cloud.positions.iter().zip(ages).step_by(stride) {
            let c = apply(correction, &Vector3::from(*p))
                + Vector3::new(x[0] + x[3] * age, x[1] + x[4] * age, x[2]);
            let m = apply(&to_model, &c) - o;
            let Some((i, d2)) = level.columns.nearest(&[m.x as f32, m.y as f32, m.z as f32]) else {
                continue;
            };
            if d2 > gate2 {
                continue;
            }
            let Some((q_utm, n)) = plane_utm(level, i, placement, &rot, &o) else { continue };
            let r = n.dot(&(c - q_utm));
            let w = kappa2 / (kappa2 + r * r);
            let w = w * w * data_weight;
            let j = V5::new(n.x, n.y, n.z, n.x * age, n.y * age);
            h += j * j.transpose() * w;
            g += j * (w * r);
            matched += 1;
        }
        if matched < 50 {
            return None;
        }
        // Priors pull the total (x), not the step, back to zero.
        let p = V5::new(shift_info, shift_info, shift_info, rate_info, rate_info);
        let hp = h + M5::from_diagonal(&p);
        let gp = g + p.component_mul(&x);
        let chol = hp.cholesky()?;
        let step = chol.solve(&(-gp));
        let cov = chol.inverse();
        rate_var = cov[(3, 3)].max(cov[(4, 4)]);
        x += step;
        if step.norm() < 1e-4 {
            break;
        }
    }
    (matched >= 50).then(|| DriftFit {
        shift: Vector3::new(x[0], x[1], x[2]),
        rate: nalgebra::Vector2::new(x[3], x[4]),
        rate_var,
    })
}

/// The soundings a refit runs on, and what their residuals are measured against.
pub(super) struct Over<'a> {
    pub(super) model: &'a PreparedModel,
    /// Model frame → UTM.
    pub(super) placement: &'a Matrix4<f64>,
    pub(super) cloud: &'a PointCloud,
    /// Each sounding's age at the update, seconds (negative).
    pub(super) ages: &'a [f64],
    /// Where the rotations are about (the model's centre).
    pub(super) centre: Vector3<f64>,
    pub(super) inlier_rmse: f64,
}

/// A correction refitted for translation and drift rate together.
pub(super) struct Refitted {
    pub(super) correction: Matrix4<f64>,
    /// The drift rate, m/s, and its variance, (m/s)².
    pub(super) rate: (Vector3<f64>, f64),
    /// The normal equations at `start` (a shift this small leaves the
    /// correspondences as they were).
    pub(super) information: Information,
}

/// `start` (its rotation kept) refitted over `on` with [`fit_drift`], the
/// translation and the rate moved only along the directions the geometry
/// constrains: a flat seabed's noisy normals would otherwise invent a
/// lateral drift (the judge drops the translation there; the rate must
/// stay too). `rate`: the rate the soundings were deskewed with. `None`
/// when too few soundings match.
pub(super) fn refit(
    on: &Over,
    start: Matrix4<f64>,
    rate: &Vector3<f64>,
    prior: &DriftPrior,
    degenerate_ratio: f64,
) -> Option<Refitted> {
    let f = fit_drift(on.model, on.placement, &start, on.cloud, on.ages, on.inlier_rmse, prior)?;
    let fit = information(on.model, on.placement, &start, on.cloud, on.centre, on.inlier_rmse);
    let mut hessian = Matrix3::from_fn(|i, j| fit.hessian[(i, j)]);
    let full = Matrix6::from_fn(|i, j| if i < 3 && j < 3 { hessian[(i, j)] } else { 0.0 });
    let (basis, free) = constrained_basis(&full, fit.radius, degenerate_ratio);
    let bb = &basis * basis.transpose();
    hessian = Matrix3::from_fn(|i, j| bb[(i, j)]);
    let shift = hessian * f.shift;
    let dv = hessian * Vector3::new(f.rate.x, f.rate.y, 0.0);
    let rate_var = if free.iter().any(|&i| i < 2) { prior.rate_sigma.powi(2) } else { f.rate_var };
    let mut correction = start;
    let t = correction.fixed_view::<3, 1>(0, 3) + shift;
    correction.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
    Some(Refitted {
        correction,
        rate: (rate + Vector3::new(dv.x, dv.y, 0.0), rate_var),
        information: fit,
    })
}

/// Rate of change of the model-centre displacement over the recent
/// accepted updates (least squares, `(time, displacement)`), clamped to
/// `max`: the rate when it is not fitted with each update. Zero from fewer
/// than three, or over less than a few seconds.
pub(super) fn history_rate(history: &[(i64, Vector3<f64>)], max: f64) -> Vector3<f64> {
    if history.len() < 3 {
        return Vector3::zeros();
    }
    let n = history.len() as f64;
    let t0 = history.first().map_or(0, |h| h.0);
    let ts: Vec<f64> = history.iter().map(|(t, _)| seconds_between(*t, t0)).collect();
    let tm = ts.iter().sum::<f64>() / n;
    let dm = history.iter().fold(Vector3::zeros(), |a, (_, d)| a + d) / n;
    let (mut stt, mut std) = (0.0, Vector3::zeros());
    for (t, (_, d)) in ts.iter().zip(history) {
        stt += (t - tm).powi(2);
        std += (d - dm) * (t - tm);
    }
    if stt < 4.0 {
        return Vector3::zeros();
    }
    // Horizontal only: depth comes from a pressure sensor that does not
    // drift, and a vertical trend fed back through the deskew would
    // reinforce itself.
    clamp_rate(Vector3::new(std.x / stt, std.y / stt, 0.0), max)
}
