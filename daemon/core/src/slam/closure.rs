//! Loop closures: a new submap registered to an older one it overlaps,
//! gated on quality and degeneracy, with a covariance.
//!
//! The registration is robust point-to-plane (Geman-McClure kernel, the
//! sums of the project's ICP pass, [`icp::translation_pass`]) for the
//! translation alone, warm-started from the graph's current estimate of
//! the two submaps' relative drift. Translation alone: the graph's states
//! are the navigation's translation error, a DVL-aided INS's heading error
//! is a few hundredths of a degree, and a closure that also turned would
//! report a shift the graph cannot hold.
//!
//! Each Gauss-Newton step moves only along the directions the seabed
//! constrains (Zhang, Kaess and Singh, "On degeneracy of optimization-based
//! state estimation problems", ICRA 2016: the solution is remapped onto the
//! well-conditioned subspace). A full step on a rippled or sloping seabed
//! lets the answer random-walk a metre or two along the crests on the
//! normals' noise, and there the overlap, and so the constraint, is no
//! longer the one the warm start chose. Held, the unconstrained directions
//! stay at the navigation's guess and the constraint is dropped in them.

use super::params::SlamParams;
use super::submap::Submap;
use crate::registration::icp::{self, Target};
use crate::registration::kdtree::Tree;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// Why a pair of submaps gave no constraint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Rejection {
    TooFewMatches,
    NotConverged,
    Noisy,
    TooFar,
    /// The seabed shared constrains no direction well enough (flat, featureless).
    Degenerate,
    /// It seemed to constrain the horizontal, but a registration started
    /// off the answer did not come back to it.
    NoBasin,
}

/// An accepted constraint: `c_new − c_old = shift`, with `information`
/// (inverse covariance; zero in the directions it does not constrain).
#[derive(Debug, Clone, PartialEq)]
pub struct Closure {
    pub old: u32,
    pub new: u32,
    pub shift: Vector3<f64>,
    pub information: Matrix3<f64>,
    /// How many eigen-directions of the information were kept (0–3).
    pub constrained: usize,
    pub sigma: f64,
    pub matched: usize,
}

/// Gauss-Newton iterations of one closure: the correspondence distance
/// shrinks by at most 30 % an iteration from 1 m to the voxel, ten
/// iterations, and the robust kernel settles in a few more.
const MAX_ITERATIONS: usize = 40;

/// Registers `new` to `old` from `guess` (the graph's `c_new − c_old`).
pub fn register(
    old: &Submap,
    new: &Submap,
    guess: &Vector3<f64>,
    params: &SlamParams,
) -> Result<Closure, Rejection> {
    let tree = Tree::new(&old.points);
    let target = Target {
        points: &old.points,
        normals: &old.normals,
        tree: &tree,
        columns: None,
        footprint: None,
    };
    // The new submap's points in the old one's frame, as navigated.
    let d = [0, 1, 2].map(|k| (new.origin[k] - old.origin[k]) as f32);
    let source: Vec<[f32; 3]> =
        new.points.iter().map(|p| [p[0] + d[0], p[1] + d[1], p[2] + d[2]]).collect();
    let (shift, sigma, tau) = solve(&source, &target, guess, params)?;
    if sigma > params.max_sigma_m {
        return Err(Rejection::Noisy);
    }
    if (shift - guess).norm() > params.max_shift_m {
        return Err(Rejection::TooFar);
    }
    // The information at the answer, with the kernel of the last step.
    let pass = icp::translation_pass(&source, &target, &shift, tau, 3.0 * sigma);
    let raw = pass.h / (sigma * sigma * params.inflation.max(1.0));
    let (information, constrained) =
        keep_constrained(&raw, params.max_direction_sigma_m, params.guess_sigma_m);
    if constrained == 0 {
        return Err(Rejection::Degenerate);
    }
    let horizontal = information.fixed_view::<2, 3>(0, 0).iter().any(|v| *v != 0.0);
    if horizontal && !returns(&source, &target, &shift, &information, params) {
        return Err(Rejection::NoBasin);
    }
    Ok(Closure {
        old: old.index,
        new: new.index,
        shift,
        information,
        constrained,
        sigma,
        matched: pass.count,
    })
}

/// Whether the registration, started `guess_sigma_m` off its answer along
/// each horizontal direction of `information` either way, comes back to
/// it. One closure that constrains the horizontal is, on a bare stretch,
/// the graph's only word on the drift there, and a wrong one sets the
/// drift's rate for the whole survey. Relief that only seems to constrain
/// the horizontal (noise, the edge of the overlap) gives no pull back: the
/// registration stays about where it was started.
fn returns(
    source: &[[f32; 3]],
    target: &Target,
    answer: &Vector3<f64>,
    information: &Matrix3<f64>,
    params: &SlamParams,
) -> bool {
    let hh = information.fixed_view::<2, 2>(0, 0).into_owned();
    let eig = SymmetricEigen::new(hh);
    for k in 0..2 {
        let w = eig.eigenvectors.column(k);
        let w = Vector3::new(w[0], w[1], 0.0);
        let sigma = eig.eigenvalues[k].max(1e-12).powf(-0.5);
        let tolerance = (3.0 * sigma).max(0.3 * params.guess_sigma_m);
        for sign in [-1.0, 1.0] {
            let start = answer + w * (sign * params.guess_sigma_m);
            match solve(source, target, &start, params) {
                Ok((s, _, _)) if w.dot(&(s - answer)).abs() <= tolerance => {}
                _ => return false,
            }
        }
    }
    true
}

/// The robust point-to-plane Gauss-Newton of one closure from `start`:
/// the shift, the residuals' robust sigma and the final correspondence
/// distance.
fn solve(
    source: &[[f32; 3]],
    target: &Target,
    start: &Vector3<f64>,
    params: &SlamParams,
) -> Result<(Vector3<f64>, f64, f64), Rejection> {
    let floor = params.voxel_m;
    let inflation = params.inflation.max(1.0);
    let min_matched = (params.min_matched_share * source.len() as f64).max(50.0) as usize;
    // The graph's shift moves the new seabed onto the old: p_new + shift = p_old.
    let mut shift = *start;
    let mut tau = params.max_distance_m.max(floor);
    let mut sigma = f64::NAN;
    let mut settled = false;
    for _ in 0..MAX_ITERATIONS {
        // As in the project's ICP: the kernel is never narrower than a
        // third of the distance while it shrinks, three sigmas once settled.
        let width = if settled { 3.0 } else { 1.0 };
        let kappa = if sigma.is_finite() { (width * sigma).max(tau / 3.0) } else { tau / 3.0 };
        let pass = icp::translation_pass(source, target, &shift, tau, kappa);
        if pass.count < min_matched {
            return Err(Rejection::TooFewMatches);
        }
        sigma = (1.4826 * pass.median_abs).max(floor * 0.05);
        if !sigma.is_finite() {
            return Err(Rejection::Noisy);
        }
        let scale = 1.0 / (sigma * sigma * inflation);
        // The step moves along every direction the seabed constrains well
        // (across the crests of ripples too, so they line up and the depth
        // is measured between matching ripples); what the graph gets is
        // decided at the end.
        let (_, covariance, n) = well_conditioned(&(pass.h * scale), params.max_direction_sigma_m);
        if n == 0 {
            return Err(Rejection::Degenerate);
        }
        // The Gauss-Newton step in the kept directions alone.
        let step = -covariance * (pass.g * scale);
        shift += step;
        let next = (4.0 * sigma).clamp((0.7 * tau).max(floor), tau.max(floor));
        let was_settled = settled;
        settled = settled || next >= tau * 0.99;
        tau = next;
        if step.norm() < 2e-3 * floor && was_settled {
            return Ok((shift, sigma, tau));
        }
    }
    Err(Rejection::NotConverged)
}

/// The information in the directions the seabed constrains, and how many
/// there are (0–3).
///
/// Horizontal position counts only where the seabed's relief constrains
/// both horizontal directions with the depth left free: the Schur
/// complement of the horizontal block (the depth marginalised out) must
/// give each a standard deviation of at most `max_sigma`. Then every
/// eigen-direction of the information with at most `max_sigma` is kept (a
/// wreck: all three). Otherwise the closure constrains the depth alone,
/// with the horizontal held where the graph put it:
/// - a plane, flat or sloping, has one strong direction, its normal;
///   tilted, the normal leans horizontal by the slope, and kept whole it
///   would turn a millimetre of depth into centimetres of position along
///   the slope, from a seabed with no horizontal feature at all;
/// - sand ripples constrain one horizontal direction, across the crests,
///   but each closure estimates that direction to a few degrees, the graph
///   combines many such nearly parallel constraints into a position along
///   the crests that no closure measured, and each is off by its angle
///   times the graph's own error along the crests, which then grows.
///
/// The depth so measured is off by the slope (the depth's sensitivity to a
/// horizontal offset, `−h_zz⁻¹ h_zh`) times the error of the horizontal
/// it was measured at, the graph's guess in the directions the seabed left
/// free: `guess_sigma` (1σ, metres, horizontal) is added as that much more
/// variance.
pub fn keep_constrained(
    information: &Matrix3<f64>,
    max_sigma: f64,
    guess_sigma: f64,
) -> (Matrix3<f64>, usize) {
    let (kept, _, n) = split(information, max_sigma, guess_sigma);
    (kept, n)
}

/// [`keep_constrained`], with the covariance of the kept directions (the
/// inverse in their span, zero outside it): what a Gauss-Newton step that
/// moves only along them needs.
fn split(
    information: &Matrix3<f64>,
    max_sigma: f64,
    guess_sigma: f64,
) -> (Matrix3<f64>, Matrix3<f64>, usize) {
    let sym = (information + information.transpose()) * 0.5;
    let floor = max_sigma.max(1e-9).powi(-2);
    let hzz = sym[(2, 2)];
    let hh = sym.fixed_view::<2, 2>(0, 0).into_owned();
    let hz = sym.fixed_view::<2, 1>(0, 2).into_owned();
    let schur = if hzz > 0.0 { hh - hz * hz.transpose() / hzz } else { hh };
    let horizontal = SymmetricEigen::new(schur);
    let relief = horizontal.eigenvalues.iter().all(|l| l.is_finite() && *l >= floor);
    if !relief {
        let (mut kept, mut covariance, mut n) = (Matrix3::zeros(), Matrix3::zeros(), 0);
        if hzz.is_finite() && hzz > 0.0 {
            let slope = hz / hzz;
            let variance = 1.0 / hzz + slope.norm_squared() * guess_sigma.powi(2);
            if variance.recip() >= floor {
                kept[(2, 2)] = variance.recip();
                covariance[(2, 2)] = variance;
                n = 1;
            }
        }
        return (kept, covariance, n);
    }
    well_conditioned(&sym, max_sigma)
}

/// The eigen-directions of `information` whose standard deviation is at
/// most `max_sigma`: the information in them, its inverse there, and how
/// many.
fn well_conditioned(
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slam::submap::SubmapBuilder;
    use crate::sounding::{Sounding, Swath, VehiclePose};

    /// A 12 m stretch of seabed `height(x, y)` swept by a line of swaths
    /// north at `east`, its soundings offset by `nav` (the navigation's
    /// error), with 5 mm of depth noise.
    fn submap(height: &dyn Fn(f64, f64) -> f64, east: f64, nav: [f64; 3]) -> Submap {
        noisy_submap(height, east, nav, 0.005, 7)
    }

    /// [`submap`] with `noise` metres of depth noise, drawn from `seed`.
    fn noisy_submap(
        height: &dyn Fn(f64, f64) -> f64,
        east: f64,
        nav: [f64; 3],
        noise: f64,
        seed: u64,
    ) -> Submap {
        let params = SlamParams { submap_length_m: 100.0, ..Default::default() };
        let mut b = SubmapBuilder::default();
        let mut r = seafuse_sim::testscene::Rng::new(seed);
        for i in 0..160 {
            let north = i as f64 * 0.075;
            let soundings = (0..160)
                .map(|k| {
                    let x = east + (k as f64 - 80.0) * 0.1 + r.range(-0.02, 0.02);
                    let y = north + r.range(-0.02, 0.02);
                    Sounding::at(
                        i,
                        k,
                        1000.0 + x - nav[0],
                        2000.0 + y - nav[1],
                        -(height(x, y) - nav[2]) + noise * r.normal(),
                    )
                })
                .collect();
            let pose = VehiclePose {
                easting: 1000.0 + east,
                northing: 2000.0 + north,
                ..Default::default()
            };
            let swath = Swath {
                ping: i,
                time_utc_ns: i as i64 * 50_000_000,
                pose,
                utm_zone: 33,
                soundings,
            };
            assert!(b.push(&swath, &params).is_none());
        }
        b.finish(&params).unwrap()
    }

    #[test]
    fn a_feature_gives_all_three_directions_and_the_right_shift() {
        let bump =
            |x: f64, y: f64| -40.0 + 1.5 * (-((x - 1.0).powi(2) + (y - 6.0).powi(2)) / 4.0).exp();
        let old = submap(&bump, 0.0, [0.0, 0.0, 0.0]);
        let new = submap(&bump, 1.0, [0.20, -0.15, 0.03]);
        let c = register(&old, &new, &Vector3::zeros(), &SlamParams::default()).unwrap();
        assert_eq!(c.constrained, 3);
        // c_new − c_old: the new pass's error.
        assert!((c.shift - Vector3::new(0.20, -0.15, 0.03)).norm() < 0.02, "{}", c.shift);
    }

    /// A patch that constrains the depth alone, registered from a guess a
    /// decimetre off horizontally: the closure measures the
    /// depth and gives the graph no horizontal information, not even
    /// through the depth; with no horizontal feature at all (`wander`) the
    /// registration also stays at the guess horizontally.
    fn assert_depth_only(height: &dyn Fn(f64, f64) -> f64, noise: f64, wander: bool, what: &str) {
        let nav = [0.3, 0.2, 0.04];
        let old = noisy_submap(height, 0.0, [0.0; 3], noise, 7);
        let new = noisy_submap(height, 1.0, nav, noise, 8);
        // The graph's guess, a decimetre off horizontally.
        let guess = Vector3::new(nav[0] + 0.08, nav[1] - 0.05, 0.0);
        let c = register(&old, &new, &guess, &SlamParams::default())
            .unwrap_or_else(|e| panic!("{what}: {e:?}"));
        assert_eq!(c.constrained, 1, "{what}");
        let h = c.information;
        assert!(h[(2, 2)] > 1e3, "{what}: {h}");
        for (i, j) in [(0, 0), (0, 1), (1, 1), (0, 2), (1, 2)] {
            assert_eq!(h[(i, j)], 0.0, "{what}: {h}");
            assert_eq!(h[(j, i)], 0.0, "{what}: {h}");
        }
        // On a slope the depth is measured at the guess: off by the slope
        // times the guess's error, which its variance holds.
        let sigma = h[(2, 2)].powf(-0.5);
        assert!((c.shift.z - nav[2]).abs() < 3.0 * sigma, "{what}: {} {sigma}", c.shift);
        if wander {
            // Nothing horizontal to go by: the registration stayed put.
            assert!((c.shift.xy() - guess.xy()).norm() < 0.02, "{what}: {}", c.shift);
        }
    }

    #[test]
    fn a_flat_patch_adds_no_horizontal_constraint() {
        let flat = |_: f64, _: f64| -40.0;
        assert_depth_only(&flat, 0.005, true, "flat");
        // The survey's own noise: the normals tilt at random by a degree
        // or two, a little horizontal information that is not there.
        assert_depth_only(&flat, 0.02, true, "flat, noisy");
    }

    #[test]
    fn a_plain_slope_adds_no_horizontal_constraint() {
        // 5° down to the east-north-east.
        let (s, c) = (0.4f64.sin(), 0.4f64.cos());
        let slope = move |x: f64, y: f64| -40.0 - 5f64.to_radians().tan() * (x * c + y * s);
        assert_depth_only(&slope, 0.005, true, "slope");
        assert_depth_only(&slope, 0.02, true, "slope, noisy");
    }

    #[test]
    fn sand_ripples_alone_constrain_the_depth_only() {
        // 4 cm ripples, 0.9 m apart, crests north-west: across them the
        // seabed is constrained, along them not at all.
        let ripples = |x: f64, y: f64| {
            -40.0 + 0.04 * (std::f64::consts::TAU * (x + y) / (0.9 * 2f64.sqrt())).sin()
        };
        assert_depth_only(&ripples, 0.005, false, "ripples");
    }
}
