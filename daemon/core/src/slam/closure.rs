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

use super::information::{align, constrained, well_conditioned};
use super::params::SlamParams;
use super::submap::Submap;
use crate::registration::icp::{self, Target};
use crate::registration::kdtree::Tree;
use nalgebra::{Matrix2, Matrix3, SymmetricEigen, Vector2, Vector3};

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
    /// It constrained the horizontal only in a direction other than the
    /// one the site's closures hold to (see [`align`]), and no depth.
    OffSiteDirection,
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

impl Closure {
    /// The closure held to the site's one horizontal direction (see
    /// [`align`]), with its count of constrained directions to match: one
    /// that [`align`] left constraining nothing is no constraint at all.
    pub fn aligned(
        mut self,
        site: &mut Option<Vector2<f64>>,
        params: &SlamParams,
    ) -> Result<Closure, Rejection> {
        let (information, directions) = align(
            &self.information,
            site,
            params.align_deg,
            params.guess_sigma_m,
            params.max_direction_sigma_m,
        );
        if directions == 0 {
            return Err(Rejection::OffSiteDirection);
        }
        self.information = information;
        self.constrained = directions;
        Ok(self)
    }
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
    let keep = |relief| {
        constrained(
            &raw,
            params.max_direction_sigma_m,
            params.guess_sigma_m,
            params.slope_normal_deg,
            relief,
        )
    };
    let mut kept = keep(true);
    let relief = kept.relief.iter().any(|v| *v != 0.0);
    if relief && !returns(&source, &target, &shift, &kept.relief, params) {
        if kept.whole {
            return Err(Rejection::NoBasin);
        }
        // Ripples the registration may have laid a crest off: the depth
        // (or the slope's normal) still holds, the relief does not.
        kept = keep(false);
    }
    if kept.directions == 0 {
        return Err(Rejection::Degenerate);
    }
    Ok(Closure {
        old: old.index,
        new: new.index,
        shift,
        information: kept.information,
        constrained: kept.directions,
        sigma,
        matched: pass.count,
    })
}

/// Whether the registration, started `guess_sigma_m` off its answer along
/// each direction of the seabed's horizontal `relief` either way, comes
/// back to it. One closure that constrains the horizontal is, on a bare
/// stretch, the graph's only word on the drift there, and a wrong one sets the
/// drift's rate for the whole survey. Relief that only seems to constrain
/// the horizontal (noise, the edge of the overlap) gives no pull back: the
/// registration stays about where it was started.
fn returns(
    source: &[[f32; 3]],
    target: &Target,
    answer: &Vector3<f64>,
    relief: &Matrix2<f64>,
    params: &SlamParams,
) -> bool {
    let eig = SymmetricEigen::new(*relief);
    let largest = eig.eigenvalues.max();
    for k in 0..2 {
        // Along the crests of ripples the relief holds nothing to return to
        // (rounding leaves a few parts in 10¹⁶ there).
        if eig.eigenvalues[k] <= largest * 1e-9 {
            continue;
        }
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
        let noise = Noise { white: noise, ..Default::default() };
        patch_submap(height, east, nav, noise, seed)
    }

    /// Depth noise, metres (1σ): `white` sounding by sounding, `ping` one
    /// draw a ping (the heave's residual: the seabed striped across the
    /// track), `beam` one draw a beam for the whole submap (the refraction's
    /// residual: streaks along the track).
    #[derive(Debug, Clone, Copy, Default)]
    struct Noise {
        white: f64,
        ping: f64,
        beam: f64,
        /// How much of one ping's striping the next keeps (0: none).
        ping_memory: f64,
    }

    /// [`submap`] with `noise`, drawn from `seed`.
    fn patch_submap(
        height: &dyn Fn(f64, f64) -> f64,
        east: f64,
        nav: [f64; 3],
        noise: Noise,
        seed: u64,
    ) -> Submap {
        let params = SlamParams { submap_length_m: 100.0, ..Default::default() };
        let mut b = SubmapBuilder::default();
        let mut r = seafuse_sim::testscene::Rng::new(seed);
        // The striping's own draws, so the white noise is as without it.
        let mut q = seafuse_sim::testscene::Rng::new(seed + 1000);
        let beams: Vec<f64> = (0..160).map(|_| noise.beam * q.normal()).collect();
        let a = noise.ping_memory;
        let mut heave = noise.ping * q.normal();
        for i in 0..160 {
            let north = i as f64 * 0.075;
            heave = a * heave + (1.0 - a * a).sqrt() * noise.ping * q.normal();
            let soundings = (0..160)
                .map(|k| {
                    let x = east + (k as f64 - 80.0) * 0.1 + r.range(-0.02, 0.02);
                    let y = north + r.range(-0.02, 0.02);
                    let wrong =
                        noise.white * r.normal() + heave + beams.get(k as usize).unwrap_or(&0.0);
                    Sounding::at(
                        i,
                        k,
                        1000.0 + x - nav[0],
                        2000.0 + y - nav[1],
                        -(height(x, y) - nav[2]) + wrong,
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

    /// The navigation's error of the new pass in the tests below, and the
    /// graph's guess of it, a decimetre off horizontally.
    const NAV: [f64; 3] = [0.3, 0.2, 0.04];
    const GUESS: [f64; 3] = [0.38, 0.15, 0.0];

    fn register_patch(height: &dyn Fn(f64, f64) -> f64, noise: f64, what: &str) -> Closure {
        register_with(height, noise, &SlamParams::default(), what)
    }

    fn register_with(
        height: &dyn Fn(f64, f64) -> f64,
        noise: f64,
        params: &SlamParams,
        what: &str,
    ) -> Closure {
        let noise = Noise { white: noise, ..Default::default() };
        register_noisy(height, noise, params, what)
    }

    fn register_noisy(
        height: &dyn Fn(f64, f64) -> f64,
        noise: Noise,
        params: &SlamParams,
        what: &str,
    ) -> Closure {
        let old = patch_submap(height, 0.0, [0.0; 3], noise, 7);
        let new = patch_submap(height, 1.0, NAV, noise, 8);
        let guess = Vector3::from(GUESS);
        register(&old, &new, &guess, params).unwrap_or_else(|e| panic!("{what}: {e:?}"))
    }

    /// A flat patch: the closure measures the depth and gives the graph no
    /// horizontal information, not even through the depth, and with no
    /// horizontal feature at all the registration stays at the guess.
    fn assert_depth_only(height: &dyn Fn(f64, f64) -> f64, noise: f64, what: &str) {
        let c = register_patch(height, noise, what);
        assert_no_horizontal(&c, what);
        let sigma = c.information[(2, 2)].powf(-0.5);
        assert!((c.shift.z - NAV[2]).abs() < 3.0 * sigma, "{what}: {} {sigma}", c.shift);
    }

    fn assert_no_horizontal(c: &Closure, what: &str) {
        assert_eq!(c.constrained, 1, "{what}");
        let h = c.information;
        assert!(h[(2, 2)] > 1e3, "{what}: {h}");
        for (i, j) in [(0, 0), (0, 1), (1, 1), (0, 2), (1, 2)] {
            assert_eq!(h[(i, j)], 0.0, "{what}: {h}");
            assert_eq!(h[(j, i)], 0.0, "{what}: {h}");
        }
        assert!((c.shift.xy() - Vector3::from(GUESS).xy()).norm() < 0.02, "{what}: {}", c.shift);
    }

    /// A closure that constrains `along` (unit, east, north, up) to at
    /// most the gate's sigma, measured right there, and nothing in the
    /// directions `free`.
    fn assert_constrains(c: &Closure, along: Vector3<f64>, free: &[Vector3<f64>], what: &str) {
        let h = c.information;
        let sigma = (along.transpose() * h * along)[0].powf(-0.5);
        assert!(sigma <= SlamParams::default().max_direction_sigma_m, "{what}: {h}");
        let error = along.dot(&(c.shift - Vector3::from(NAV)));
        assert!(error.abs() < 3.0 * sigma.max(1e-3), "{what}: {error} {sigma}");
        for f in free {
            // The information in a free direction, against the strongest:
            // the closure's direction is estimated to within a few degrees.
            let leak = (h * f).norm() / h.norm();
            assert!(leak < 0.06, "{what}: {leak} along {f}: {h}");
        }
    }

    #[test]
    fn a_flat_patch_adds_no_horizontal_constraint() {
        let flat = |_: f64, _: f64| -40.0;
        assert_depth_only(&flat, 0.005, "flat");
        // The survey's own noise: the normals tilt at random by a degree
        // or two, a little horizontal information that is not there.
        assert_depth_only(&flat, 0.02, "flat, noisy");
    }

    #[test]
    fn a_flat_patch_noisier_one_way_adds_no_horizontal_constraint() {
        // Noise that varies more one way than the other tilts the normals
        // about one axis, so the seabed's relief seems to hold the
        // horizontal in one direction: striped across the track by the
        // heave's residual, ping by ping or in a swell over several pings,
        // or streaked along it by the refraction's, beam by beam.
        let flat = |_: f64, _: f64| -40.0;
        let white = 0.005;
        for (noise, what) in [
            (Noise { white, ping: 0.01, ..Default::default() }, "striped"),
            (Noise { white, ping: 0.03, ..Default::default() }, "striped hard"),
            (Noise { white, ping: 0.01, ping_memory: 0.8, ..Default::default() }, "swell"),
            (Noise { white, ping: 0.02, ping_memory: 0.95, ..Default::default() }, "long swell"),
            (Noise { white: 0.002, ping: 0.01, ping_memory: 0.9, beam: 0.0 }, "swell, quiet"),
            (Noise { white, beam: 0.01, ..Default::default() }, "streaked"),
            (Noise { white, beam: 0.03, ..Default::default() }, "streaked hard"),
        ] {
            let c = register_noisy(&flat, noise, &SlamParams::default(), what);
            assert_no_horizontal(&c, what);
        }
    }

    #[test]
    fn a_plain_slope_constrains_its_normal_not_the_depth_alone() {
        // 5° down to the east-north-east: the offset along the slope's
        // normal is measured, which is depth and position down the slope
        // together; along the contour and down the plane nothing.
        let (s, c) = (0.4f64.sin(), 0.4f64.cos());
        let t = 5f64.to_radians().tan();
        let slope = move |x: f64, y: f64| -40.0 - t * (x * c + y * s);
        let normal = Vector3::new(t * c, t * s, 1.0).normalize();
        let contour = Vector3::new(-s, c, 0.0);
        let down = Vector3::new(c, s, -t).normalize();
        let params = SlamParams { slope_normal_deg: Some(2.0), ..Default::default() };
        for (noise, what) in [(0.005, "slope"), (0.02, "slope, noisy")] {
            let closure = register_with(&slope, noise, &params, what);
            assert_eq!(closure.constrained, 1, "{what}");
            assert_constrains(&closure, normal, &[contour, down], what);
            // Without it, the depth alone, its variance holding the slope
            // times the guess's error.
            let depth = register_patch(&slope, noise, what);
            assert_eq!(depth.constrained, 1, "{what}");
            let h = depth.information;
            assert!(h.iter().enumerate().all(|(i, v)| i == 8 || *v == 0.0), "{what}: {h}");
            let sigma = h[(2, 2)].powf(-0.5);
            assert!(sigma > 0.5 * t * SlamParams::default().guess_sigma_m, "{what}: {sigma}");
            assert!((depth.shift.z - NAV[2]).abs() < 3.0 * sigma, "{what}: {}", depth.shift);
        }
    }

    #[test]
    fn sand_ripples_constrain_across_their_crests_and_the_depth() {
        // 4 cm ripples, 0.9 m apart, crests north-west: across them the
        // seabed is constrained, along them not at all.
        let ripples = |x: f64, y: f64| {
            -40.0 + 0.04 * (std::f64::consts::TAU * (x + y) / (0.9 * 2f64.sqrt())).sin()
        };
        let c = register_patch(&ripples, 0.005, "ripples");
        assert_eq!(c.constrained, 2, "{}", c.information);
        let across = Vector3::new(1.0, 1.0, 0.0).normalize();
        let along = Vector3::new(-1.0, 1.0, 0.0).normalize();
        assert_constrains(&c, across, &[along], "ripples");
        assert_constrains(&c, Vector3::z(), &[along], "ripples, depth");
    }

    fn closure(information: Matrix3<f64>, constrained: usize) -> Closure {
        let shift = Vector3::new(0.1, 0.0, 0.02);
        Closure { old: 0, new: 5, shift, information, constrained, sigma: 0.01, matched: 500 }
    }

    #[test]
    fn a_closure_held_to_the_site_direction_counts_what_it_kept() {
        let params = SlamParams::default();
        // The site's direction is east; across ripples running north and
        // the depth: both kept.
        let mut site = Some(Vector2::x());
        let east = Matrix3::from_diagonal(&Vector3::new(1e4, 0.0, 1e5));
        let c = closure(east, 2).aligned(&mut site, &params).unwrap();
        assert_eq!(c.constrained, 2);
        assert!((c.information - east).norm() < 1e-6, "{}", c.information);
        // Ripples running east-west, across the site's direction: the
        // depth is all that is left, one direction.
        let north = Matrix3::from_diagonal(&Vector3::new(0.0, 1e4, 1e5));
        let c = closure(north, 2).aligned(&mut site, &params).unwrap();
        assert_eq!(c.constrained, 1, "{}", c.information);
        let depth = Matrix3::from_diagonal(&Vector3::new(0.0, 0.0, 1e5));
        assert!((c.information - depth).norm() < 1e-6, "{}", c.information);
        // A slope's normal down the north: its depth alone is still a
        // constraint.
        let normal = Vector3::new(0.0, 0.1, 1.0);
        let c = closure(normal * normal.transpose() * 1e5, 1).aligned(&mut site, &params).unwrap();
        assert_eq!(c.constrained, 1, "{}", c.information);
        assert!(c.information[(2, 2)] > 1e3, "{}", c.information);
        assert!(c.information.iter().enumerate().all(|(i, v)| i == 8 || *v == 0.0));
        // The same ripples and no depth: no constraint, and said so.
        let only = Matrix3::from_diagonal(&Vector3::new(0.0, 1e4, 0.0));
        assert_eq!(closure(only, 1).aligned(&mut site, &params), Err(Rejection::OffSiteDirection));
    }
}
