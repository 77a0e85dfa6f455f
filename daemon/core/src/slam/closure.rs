//! Loop closures: a new submap registered to an older one it overlaps,
//! gated on quality and degeneracy, with a covariance.
//!
//! The registration is the project's robust point-to-plane ICP
//! ([`crate::registration::icp`], Geman-McClure kernel), warm-started from
//! the graph's current estimate of the two submaps' relative drift. It
//! solves for the translation alone: the graph's states are the
//! navigation's translation error, a DVL-aided INS's heading error is a few
//! hundredths of a degree, and a closure that also turned would report a
//! shift the graph cannot hold.

use super::params::SlamParams;
use super::submap::Submap;
use crate::registration::icp::{self, IcpParams, Pose, Schedule, Target};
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
    let icp_params = IcpParams {
        max_iterations: 40,
        max_distance: params.max_distance_m,
        min_distance: params.voxel_m,
        estimate_scale: false,
        degenerate_ratio: 1e-3,
    };
    let schedule = Schedule {
        tolerance: 2e-3,
        final_kernel: 3.0,
        prior_sigma: f64::NAN,
        translation_only: true,
    };
    // The graph's shift moves the old seabed onto the new: p_new + shift = p_old.
    let init = Pose { translation: *guess, ..Pose::default() };
    let out = icp::icp_scheduled(&source, &target, init, &icp_params, &schedule);
    let min_matched = (params.min_matched_share * source.len() as f64).max(50.0) as usize;
    if out.correspondences < min_matched {
        return Err(Rejection::TooFewMatches);
    }
    if !out.converged {
        return Err(Rejection::NotConverged);
    }
    if out.sigma.is_nan() || out.sigma > params.max_sigma_m {
        return Err(Rejection::Noisy);
    }
    let shift = out.pose.translation;
    if (shift - guess).norm() > params.max_shift_m {
        return Err(Rejection::TooFar);
    }
    // ICP's sigma has a floor of its own (a twentieth of the voxel).
    let sigma = out.sigma;
    let kappa = 3.0 * sigma;
    let centre = Vector3::zeros();
    let (h, matched) =
        icp::information(&source, &target, &out.pose, out.max_distance, kappa, &centre);
    // The translation block: the rotation is held, as in the registration.
    let raw = h.fixed_view::<3, 3>(3, 3).into_owned() / (sigma * sigma * params.inflation.max(1.0));
    let (information, constrained) = keep_constrained(&raw, params.max_direction_sigma_m);
    if constrained == 0 {
        return Err(Rejection::Degenerate);
    }
    Ok(Closure {
        old: old.index,
        new: new.index,
        shift,
        information,
        constrained,
        sigma: out.sigma,
        matched,
    })
}

/// The information in the eigen-directions whose standard deviation is at
/// most `max_sigma`, and how many there are. A flat patch leaves the two
/// horizontal directions with next to no information; kept, their tiny
/// eigenvalues would still pull the graph by whatever the registration
/// wandered to along the seabed.
pub fn keep_constrained(information: &Matrix3<f64>, max_sigma: f64) -> (Matrix3<f64>, usize) {
    let sym = (information + information.transpose()) * 0.5;
    let eig = SymmetricEigen::new(sym);
    let floor = max_sigma.max(1e-9).powi(-2);
    let mut kept = Matrix3::zeros();
    let mut n = 0;
    for k in 0..3 {
        let lambda = eig.eigenvalues[k];
        if lambda.is_finite() && lambda >= floor {
            let v = eig.eigenvectors.column(k);
            kept += v * v.transpose() * lambda;
            n += 1;
        }
    }
    (kept, n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slam::submap::SubmapBuilder;
    use crate::sounding::{Flags, Sounding, Swath, VehiclePose};

    /// A 12 m stretch of seabed `height(x, y)` swept by a line of swaths
    /// north at `east`, its soundings offset by `nav` (the navigation's error).
    fn submap(height: &dyn Fn(f64, f64) -> f64, east: f64, nav: [f64; 3]) -> Submap {
        let params = SlamParams { submap_length_m: 100.0, ..Default::default() };
        let mut b = SubmapBuilder::default();
        let mut r = seafuse_sim::testscene::Rng::new(7);
        for i in 0..160 {
            let north = i as f64 * 0.075;
            let soundings = (0..160)
                .map(|k| {
                    let x = east + (k as f64 - 80.0) * 0.1 + r.range(-0.02, 0.02);
                    let y = north + r.range(-0.02, 0.02);
                    Sounding {
                        ping: i,
                        beam: k,
                        easting: 1000.0 + x - nav[0],
                        northing: 2000.0 + y - nav[1],
                        depth: -(height(x, y) - nav[2]) + 0.005 * r.normal(),
                        angle: 0.0,
                        range: 0.0,
                        across: 0.0,
                        along: 0.0,
                        below_sonar: 0.0,
                        quality: 0,
                        uncertainty: 0.0,
                        flags: Flags::default(),
                    }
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

    #[test]
    fn a_flat_patch_adds_no_horizontal_constraint() {
        let flat = |_: f64, _: f64| -40.0;
        let old = submap(&flat, 0.0, [0.0, 0.0, 0.0]);
        let new = submap(&flat, 1.0, [0.3, 0.2, 0.04]);
        let c = register(&old, &new, &Vector3::zeros(), &SlamParams::default()).unwrap();
        assert_eq!(c.constrained, 1);
        let h = c.information;
        // Depth is constrained; along the seabed, any direction carries a
        // millionth of it or less (a metre's sigma where depth has millimetres).
        assert!(h[(2, 2)] > 1e4, "{h}");
        for a in 0..8 {
            let (s, c) = (a as f64 * std::f64::consts::FRAC_PI_4).sin_cos();
            let v = Vector3::new(c, s, 0.0);
            assert!((v.transpose() * h * v)[0] < 1e-6 * h[(2, 2)], "{h}");
        }
        assert!((c.shift.z - 0.04).abs() < 0.005, "{}", c.shift);
    }
}
