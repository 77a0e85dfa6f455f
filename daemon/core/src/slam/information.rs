//! What a closure's registration constrains, direction by direction: the
//! part of its information the graph may use.
//!
//! The information `H` of a translation-only point-to-plane registration
//! splits exactly in two, with `b = h_zh / h_zz`:
//!
//! `Δᵀ H Δ = Δhᵀ S Δh + h_zz (Δz + bᵀ Δh)²`,  `S = H_hh − h_zh h_zhᵀ / h_zz`.
//!
//! - `S` is the seabed's relief, the depth marginalised out: what the
//!   shapes of the seabed say about the horizontal alone. Its
//!   eigen-directions are kept one by one, those whose standard deviation
//!   is at most `max_sigma`: none on a flat or plain sloping seabed, the
//!   direction across the crests on sand ripples, both at a wreck.
//! - The second term is the mean plane: the offset along its normal,
//!   `(b, 1)`. On a slope that is depth and position along the gradient
//!   together: a depth correction taken from it alone while the
//!   horizontal is wrong turns the horizontal error into a wrong depth.
//!   It is kept whole where the plane leans at least `normal_deg`, if
//!   given.
//!   Leaning less, it is kept as the depth alone, measured at the graph's
//!   guess of the horizontal in the directions the relief left free, so
//!   off by `b` times the guess's error there: `guess_sigma` (1σ, metres)
//!   is added as that much more variance. On a flat seabed `b` is the
//!   normals' noise and the closure gives the graph nothing horizontal
//!   at all.
//!
//! Where the relief constrains both horizontal directions (a wreck), every
//! eigen-direction of `H` with at most `max_sigma` is kept.

use nalgebra::{Matrix2, Matrix3, SymmetricEigen, Vector2, Vector3};

/// The part of a registration's information the graph gets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Constrained {
    /// East, north, up; zero in the directions the seabed leaves free.
    pub information: Matrix3<f64>,
    /// How many directions it constrains (0–3).
    pub directions: usize,
    /// The horizontal information from the seabed's relief alone (east,
    /// north): the directions in which a registration started off its
    /// answer must come back to it.
    pub relief: Matrix2<f64>,
    /// Whether the relief constrains both horizontal directions (a wreck):
    /// then every well-conditioned direction is kept.
    pub whole: bool,
}

impl Constrained {
    fn none() -> Self {
        Constrained {
            information: Matrix3::zeros(),
            directions: 0,
            relief: Matrix2::zeros(),
            whole: false,
        }
    }
}

/// The directions of `information` (a registration's, east, north, up)
/// the seabed constrains to at most `max_sigma` metres; see the module.
/// Without `relief`, the relief's directions are left free too.
pub fn constrained(
    information: &Matrix3<f64>,
    max_sigma: f64,
    guess_sigma: f64,
    normal_deg: Option<f64>,
    relief: bool,
) -> Constrained {
    let use_relief = relief;
    let sym = (information + information.transpose()) * 0.5;
    let floor = max_sigma.max(1e-9).powi(-2);
    let hzz = sym[(2, 2)];
    if !(hzz.is_finite() && hzz > 0.0) || sym.iter().any(|v| !v.is_finite()) {
        return Constrained::none();
    }
    let hh = sym.fixed_view::<2, 2>(0, 0).into_owned();
    let hz = sym.fixed_view::<2, 1>(0, 2).into_owned();
    let slope = hz / hzz;
    let schur = hh - hz * hz.transpose() / hzz;
    let eig = SymmetricEigen::new(schur);
    let strong = |k: usize| eig.eigenvalues.get(k).is_some_and(|l| l.is_finite() && *l >= floor);
    if strong(0) && strong(1) {
        let (information, _, directions) = well_conditioned(&sym, max_sigma);
        let relief = information.fixed_view::<2, 2>(0, 0).into_owned();
        return Constrained { information, directions, relief, whole: true };
    }
    let mut relief = Matrix2::zeros();
    let mut free = Matrix2::identity();
    let mut directions = 0;
    for k in (0..2).filter(|&k| use_relief && strong(k)) {
        let u = eig.eigenvectors.column(k);
        relief += u * u.transpose() * eig.eigenvalues[k];
        free -= u * u.transpose();
        directions += 1;
    }
    let mut information = Matrix3::zeros();
    information.fixed_view_mut::<2, 2>(0, 0).copy_from(&relief);
    // Angles, not their tangents: no level is ever reached by a plane
    // leaning less (a tangent turns negative past 90°).
    let leans = normal_deg.is_some_and(|deg| slope.norm().atan().to_degrees() >= deg);
    if hzz >= floor && leans {
        let normal = Vector3::new(slope[0], slope[1], 1.0);
        information += normal * normal.transpose() * hzz;
        directions += 1;
    } else {
        let leak = (slope.transpose() * free * slope)[0] * guess_sigma.powi(2);
        let variance = hzz.recip() + leak;
        if variance.recip() >= floor {
            information[(2, 2)] += variance.recip();
            directions += 1;
        }
    }
    Constrained { information, directions, relief, whole: false }
}

/// The eigen-directions of `information` whose standard deviation is at
/// most `max_sigma`: the information in them, its inverse there (what a
/// Gauss-Newton step that moves only along them needs), and how many.
pub fn well_conditioned(
    information: &Matrix3<f64>,
    max_sigma: f64,
) -> (Matrix3<f64>, Matrix3<f64>, usize) {
    let floor = max_sigma.max(1e-9).powi(-2);
    let eig = SymmetricEigen::new((information + information.transpose()) * 0.5);
    let mut kept = Matrix3::zeros();
    let mut covariance = Matrix3::zeros();
    let mut n = 0;
    for k in 0..3 {
        let lambda = eig.eigenvalues[k];
        if lambda.is_finite() && lambda >= floor {
            let v = eig.eigenvectors.column(k);
            kept += v * v.transpose() * lambda;
            covariance += v * v.transpose() / lambda;
            n += 1;
        }
    }
    (kept, covariance, n)
}

/// `information` with its horizontal held to the survey's one horizontal
/// direction `site` (the first a closure gave, east and north, unit): each
/// of its directions that leans horizontal within `max_angle_deg` of it is
/// turned onto it, keeping its lean; one further off keeps its depth alone
/// (see below). A closure constraining all three directions (relief both
/// ways) is left as it is. Returns the information and how many of its
/// eigen-directions are constrained to at most `max_sigma` metres (a
/// closure left with none constrains nothing the site allows).
///
/// A rippled or sloping seabed constrains the same horizontal direction all
/// over a site, across the crests or down the slope, and each closure
/// estimates it to a degree or two. Kept as estimated, the nearly parallel
/// constraints tell the graph, by their differences alone, a position
/// along the crests or the contour that none measured, and the drift's rate
/// there with it for the rest of the survey; so does a closure whose
/// ripples run otherwise than the slope. Held to one direction, the
/// position across it stays the navigation's, and every closure was
/// registered with the graph's guess there, which then does not move.
///
/// A direction too far off the site's still measures the depth where it
/// leans (a slope's normal): the offset along it, `v·Δ`, is the depth
/// `vz Δz` plus `vh·Δh`, and with `Δh` the graph's guess, off by
/// `guess_sigma` (1σ, metres), the depth alone carries `|vh|² guess_sigma²`
/// more variance, as in [`constrained`]. A horizontal one has no depth to
/// keep and is dropped.
pub fn align(
    information: &Matrix3<f64>,
    site: &mut Option<Vector2<f64>>,
    max_angle_deg: f64,
    guess_sigma: f64,
    max_sigma: f64,
) -> (Matrix3<f64>, usize) {
    let eig = SymmetricEigen::new((information + information.transpose()) * 0.5);
    // Rounding leaves the directions a closure dropped a few parts in 10¹⁶.
    let largest = eig.eigenvalues.iter().fold(0.0f64, |m, l| m.max(*l));
    let held = |l: f64| l.is_finite() && l > largest * 1e-9;
    let rank = eig.eigenvalues.iter().filter(|l| held(**l)).count();
    let depth_only = information.iter().enumerate().all(|(i, v)| i == 8 || *v == 0.0);
    let floor = max_sigma.max(1e-9).powi(-2);
    if depth_only || rank >= 3 {
        let n = eig.eigenvalues.iter().filter(|l| l.is_finite() && **l >= floor).count();
        return (*information, n);
    }
    let close = max_angle_deg.to_radians().cos();
    let mut aligned = Matrix3::zeros();
    let mut depth = 0.0;
    for k in (0..3).filter(|&k| held(eig.eigenvalues[k])) {
        let lambda = eig.eigenvalues[k];
        let v = eig.eigenvectors.column(k).into_owned();
        let lean = v.xy().norm();
        let d = if lean < 1e-9 {
            v
        } else {
            let along = v.xy() / lean;
            let w = *site.get_or_insert(along);
            let cos = along.dot(&w);
            if cos.abs() < close {
                depth += v.z * v.z / (lambda.recip() + (lean * guess_sigma).powi(2));
                continue;
            }
            let w = w * (lean * cos.signum());
            Vector3::new(w.x, w.y, v.z)
        };
        aligned += d * d.transpose() * lambda;
    }
    if depth >= floor {
        aligned[(2, 2)] += depth;
    }
    let (kept, _, n) = well_conditioned(&aligned, max_sigma);
    let all_kept =
        n == SymmetricEigen::new(aligned).eigenvalues.iter().filter(|l| held(**l)).count();
    (if all_kept { aligned } else { kept }, n)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn along(v: Vector3<f64>, lambda: f64) -> Matrix3<f64> {
        let v = v.normalize();
        v * v.transpose() * lambda
    }

    #[test]
    fn nearly_parallel_closures_are_held_to_the_site_direction() {
        let mut site = None;
        // Across ripples running north-west, and the depth.
        let first = along(Vector3::new(1.0, 1.0, 0.0), 1e4) + along(Vector3::z(), 1e5);
        let (a, n) = align(&first, &mut site, 3.0, 0.2, 0.03);
        assert_eq!(n, 2);
        let w = site.unwrap_or_else(Vector2::zeros);
        assert!((w.x.abs() - w.y.abs()).abs() < 1e-9, "{w}");
        assert!((a - first).norm() < 1e-6 * first.norm(), "{a}");
        // A degree off: turned onto the site's direction, nothing across it.
        let (s, c) = (46f64.to_radians().sin(), 46f64.to_radians().cos());
        let (b, n) = align(&along(Vector3::new(c, s, 0.0), 1e4), &mut site, 3.0, 0.2, 0.03);
        assert_eq!(n, 1);
        let across = Vector3::new(-w.y, w.x, 0.0);
        assert!((b * across).norm() < 1e-9 * b.norm(), "{b}");
        assert!((across.transpose() * b * across)[0].abs() < 1e-9);
        // A slope's normal leaning 20° off it: its depth alone, which
        // carries the guess's error down the slope.
        let (s, c) = (65f64.to_radians().sin(), 65f64.to_radians().cos());
        let lean = 5f64.to_radians().tan();
        let tilted = along(Vector3::new(lean * c, lean * s, 1.0), 1e5);
        let (d, n) = align(&tilted, &mut site, 3.0, 0.2, 0.03);
        assert_eq!(n, 1, "{d}");
        assert!(d.iter().enumerate().all(|(i, v)| i == 8 || *v == 0.0), "{d}");
        let sin = lean / lean.hypot(1.0);
        let expected = (1.0 - sin * sin) / (1e-5 + (sin * 0.2).powi(2));
        assert!((d[(2, 2)] - expected).abs() < 1e-9 * expected, "{d} {expected}");
        // Ripples across another direction, and nothing else: nothing left.
        let (s, c) = (10f64.to_radians().sin(), 10f64.to_radians().cos());
        let off = along(Vector3::new(c, s, 0.0), 1e4);
        assert_eq!(align(&off, &mut site, 3.0, 0.2, 0.03), (Matrix3::zeros(), 0));
        // The depth alone, and a wreck's all three directions, stay as they are.
        let depth = along(Vector3::z(), 1e5);
        assert_eq!(align(&depth, &mut site, 3.0, 0.2, 0.03), (depth, 1));
        let wreck = Matrix3::from_diagonal(&Vector3::new(1e4, 2e4, 1e5));
        assert_eq!(align(&wreck, &mut site, 3.0, 0.2, 0.03), (wreck, 3));
    }

    #[test]
    fn a_level_no_slope_reaches_takes_the_depth_alone() {
        // A flat seabed's registration: the normals' noise leans the mean
        // plane a little east.
        let h = Matrix3::new(300.0, 0.0, 5e3, 0.0, 300.0, 0.0, 5e3, 0.0, 1e6);
        for level in [None, Some(90.0), Some(100.0), Some(270.0), Some(f64::NAN)] {
            let c = constrained(&h, 0.03, 0.2, level, true);
            assert_eq!(c.directions, 1, "{level:?}");
            let i = c.information;
            assert!(i.iter().enumerate().all(|(k, v)| k == 8 || *v == 0.0), "{level:?}: {i}");
        }
        // A level it does reach: the mean plane's normal, east with the depth.
        let c = constrained(&h, 0.03, 0.2, Some(0.1), true);
        assert_eq!(c.directions, 1);
        assert!(c.information[(0, 2)] > 0.0, "{}", c.information);
    }
}
