//! `[registration]`: registration against the photogrammetry model.
//!
//! Every numeric setting is an optional override: left out, it is derived
//! from the data (the model's point spacing and extent), which is what the
//! defaults are designed for.

use crate::Validator;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Which coarse search runs before the fine ICP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CoarseSearch {
    /// Gravity-aligned 4-DOF search for a z-up model, the 6-DOF global
    /// search for one that is not or when the 4-DOF answer is not confident.
    #[default]
    Auto,
    /// Only the 4-DOF search (x, y, z, yaw; roll and pitch from the INS).
    Gravity,
    /// Only the 6-DOF global search (FPFH features + RANSAC).
    Global,
}

/// Where the photogrammetry model sits: the one placement every consumer
/// uses (the offline registration's prior, the on-board tracker, coverage,
/// the demo). Either `origin`, `heading_deg` and `scale`:
/// `world = origin + scale · Rz(−heading) · local`, i.e. the model's +y axis
/// points `heading_deg` clockwise from grid north; or, for any other
/// rigid placement (a survey-control fit, a tilted frame), the full
/// `matrix` instead.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelPlacement {
    /// Where the model's local origin lies: easting, northing, height
    /// (metres, same CRS as the soundings). Required unless `matrix` is
    /// given: left out, it reads as unset (NaN), never as (0, 0, 0).
    #[serde(default = "unset_origin")]
    pub origin: [f64; 3],
    /// Grid heading of the model's +y axis, degrees clockwise from north.
    #[serde(default)]
    pub heading_deg: f64,
    /// Metres in the world per model unit (a PG model of uncertain scale: about 1).
    #[serde(default = "one")]
    pub scale: f64,
    /// Model frame → world (easting, northing, z up), 16 numbers row-major,
    /// last row `0 0 0 1`; given, it replaces `origin`, `heading_deg` and `scale`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub matrix: Option<[f64; 16]>,
}

fn one() -> f64 {
    1.0
}

fn unset_origin() -> [f64; 3] {
    [f64::NAN; 3]
}

impl ModelPlacement {
    /// The simple placement: origin, heading, scale.
    pub fn new(origin: [f64; 3], heading_deg: f64, scale: f64) -> Self {
        ModelPlacement { origin, heading_deg, scale, matrix: None }
    }

    /// A full model → world matrix (row-major 4×4).
    pub fn from_matrix(m: [[f64; 4]; 4]) -> Self {
        ModelPlacement {
            origin: [0.0; 3],
            heading_deg: 0.0,
            scale: 1.0,
            matrix: Some(std::array::from_fn(|k| m[k / 4][k % 4])),
        }
    }

    /// 4×4 row-major, model frame → world.
    pub fn model_to_world(&self) -> [[f64; 4]; 4] {
        if let Some(m) = &self.matrix {
            return std::array::from_fn(|i| std::array::from_fn(|j| m[i * 4 + j]));
        }
        let (s, c) = (-self.heading_deg.to_radians()).sin_cos();
        let k = self.scale;
        [
            [k * c, -k * s, 0.0, self.origin[0]],
            [k * s, k * c, 0.0, self.origin[1]],
            [0.0, 0.0, k, self.origin[2]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    /// 4×4 row-major, world → model frame (the registration's initial guess).
    pub fn world_to_model(&self) -> [[f64; 4]; 4] {
        if self.matrix.is_some() {
            return invert_affine(&self.model_to_world()).unwrap_or(IDENTITY);
        }
        let (s, c) = (-self.heading_deg.to_radians()).sin_cos();
        let k = 1.0 / self.scale;
        let o = self.origin;
        // Rᵀ (w − o) / scale
        let r = [[k * c, k * s, 0.0], [-k * s, k * c, 0.0], [0.0, 0.0, k]];
        let t = [0, 1, 2].map(|i| -(r[i][0] * o[0] + r[i][1] * o[1] + r[i][2] * o[2]));
        [
            [r[0][0], r[0][1], r[0][2], t[0]],
            [r[1][0], r[1][1], r[1][2], t[1]],
            [r[2][0], r[2][1], r[2][2], t[2]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    fn validate(&self, v: &mut Validator) {
        let unset = self.origin.iter().all(|x| x.is_nan());
        if self.matrix.is_none() && unset {
            v.check(
                false,
                "registration.placement.origin",
                "(not given)",
                "required: where the model's local origin lies (easting, northing, height), unless matrix is given",
            );
        } else if self.matrix.is_none() {
            for (k, x) in self.origin.iter().enumerate() {
                v.check(
                    x.is_finite() && x.abs() < 1e8,
                    &format!("registration.placement.origin[{k}]"),
                    x,
                    "must be a finite coordinate",
                );
            }
        }
        v.range("registration.placement.heading_deg", self.heading_deg, -360.0, 360.0);
        v.range("registration.placement.scale", self.scale, 0.5, 2.0);
        let Some(m) = &self.matrix else { return };
        let simple =
            (unset || self.origin == [0.0; 3]) && self.heading_deg == 0.0 && self.scale == 1.0;
        v.check(
            simple,
            "registration.placement.matrix",
            "(given)",
            "give either matrix or origin/heading_deg/scale, not both",
        );
        let finite = m.iter().all(|x| x.is_finite() && x.abs() < 1e8);
        let last_row = m[12] == 0.0 && m[13] == 0.0 && m[14] == 0.0 && m[15] == 1.0;
        v.check(
            finite && last_row && invert_affine(&self.model_to_world()).is_some(),
            "registration.placement.matrix",
            format!("{m:?}"),
            "must be 16 finite numbers, row-major, last row 0 0 0 1, invertible",
        );
    }
}

const IDENTITY: [[f64; 4]; 4] =
    [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];

/// Inverse of `[A t; 0 1]`, `None` when `A` is (nearly) singular.
fn invert_affine(m: &[[f64; 4]; 4]) -> Option<[[f64; 4]; 4]> {
    let a = |i: usize, j: usize| m[i][j];
    let cof = |i: usize, j: usize| {
        let (r0, r1) = ([1, 0, 0][i], [2, 2, 1][i]);
        let (c0, c1) = ([1, 0, 0][j], [2, 2, 1][j]);
        a(r0, c0) * a(r1, c1) - a(r0, c1) * a(r1, c0)
    };
    let det = a(0, 0) * cof(0, 0) - a(0, 1) * cof(0, 1) + a(0, 2) * cof(0, 2);
    let scale = (0..3).flat_map(|i| (0..3).map(move |j| a(i, j).abs())).fold(0.0, f64::max);
    if !(det.is_finite() && det.abs() > 1e-9 * scale.powi(3)) {
        return None;
    }
    // inv(A)[i][j] = (-1)^(i+j) cof(j, i) / det
    let sign = |i: usize, j: usize| if (i + j).is_multiple_of(2) { 1.0 } else { -1.0 };
    let r: [[f64; 3]; 3] =
        std::array::from_fn(|i| std::array::from_fn(|j| sign(i, j) * cof(j, i) / det));
    let t = [0, 1, 2].map(|i| -(r[i][0] * m[0][3] + r[i][1] * m[1][3] + r[i][2] * m[2][3]));
    Some([
        [r[0][0], r[0][1], r[0][2], t[0]],
        [r[1][0], r[1][1], r[1][2], t[1]],
        [r[2][0], r[2][1], r[2][2], t[2]],
        [0.0, 0.0, 0.0, 1.0],
    ])
}

/// A key that has moved: still parsed, so validation can name where it went.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Moved;

impl<'de> Deserialize<'de> for Moved {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        serde::de::IgnoredAny::deserialize(d).map(|_| Moved)
    }
}

impl Serialize for Moved {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_none()
    }
}

/// Records the problem of a retired placement key, if it was given.
pub(crate) fn moved_to_placement(v: &mut Validator, key: &str, given: Option<Moved>) {
    v.check(
        given.is_none(),
        key,
        "(given)",
        "was removed: the model's placement is registration.placement \
         (origin, heading_deg, scale, or matrix = 16 numbers model frame -> UTM)",
    );
}

/// Records the problem of a renamed key, if it was given under its old name.
pub(crate) fn renamed(v: &mut Validator, key: &str, new: &str, given: Option<Moved>) {
    v.check(given.is_none(), key, "(given)", &format!("was renamed: the key is now {new}"));
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RegistrationConfig {
    /// The photogrammetry model (PLY, XYZ, LAS/LAZ); none disables registration.
    pub model: Option<PathBuf>,
    /// Fine working resolution, metres (default: from the model's spacing).
    pub voxel_m: Option<f64>,
    /// Coarse search height-map cell, metres (default: model diagonal / 48).
    pub coarse_cell_m: Option<f64>,
    /// Yaw sweep step, degrees (default: what the coarse cell resolves).
    pub yaw_step_deg: Option<f64>,
    /// Estimate a scale factor (PG models of uncertain scale).
    pub estimate_scale: bool,
    /// Least fraction of soundings over the model that must fit it (0..1).
    pub min_fitness: f64,
    /// Least number of soundings over the model before an answer is given.
    pub min_overlap: usize,
    /// Hessian eigenvalue ratio below which a direction is reported as unconstrained.
    pub degenerate_ratio: f64,
    /// On-board incremental registration (`[registration.onboard]`).
    pub onboard: OnboardConfig,
    /// Which coarse search runs.
    pub coarse: CoarseSearch,
    /// Seabed inclination difference (model vs soundings) above which the
    /// model counts as not z-up, degrees.
    pub max_tilt_deg: f64,
    /// Global search voxel, metres (default: model horizontal diagonal / 100).
    pub global_voxel_m: Option<f64>,
    /// RANSAC triples drawn by the global search.
    pub global_iterations: usize,
    /// Seed of the global search's sampler (same seed, same answer).
    pub seed: u64,
    /// Where the model sits (`[registration.placement]`), the one key every
    /// consumer reads. Left out: the model is taken as georeferenced (same
    /// CRS as the soundings) by the offline registration and coverage, and
    /// the on-board tracker anchors it at its first acquisition (its
    /// corrections then track the drift since that moment).
    pub placement: Option<ModelPlacement>,
}

impl Default for RegistrationConfig {
    fn default() -> Self {
        RegistrationConfig {
            model: None,
            voxel_m: None,
            coarse_cell_m: None,
            yaw_step_deg: None,
            estimate_scale: false,
            min_fitness: 0.7,
            min_overlap: 200,
            degenerate_ratio: 1e-4,
            onboard: OnboardConfig::default(),
            coarse: CoarseSearch::Auto,
            max_tilt_deg: 5.0,
            global_voxel_m: None,
            global_iterations: 60_000,
            seed: 0x05EA_F05E,
            placement: None,
        }
    }
}

impl RegistrationConfig {
    /// This section's problems alone (for tools that take only `[registration]`).
    pub fn problems(&self) -> Vec<crate::Problem> {
        let mut v = Validator::default();
        self.validate(&mut v);
        v.into_problems()
    }

    pub(crate) fn validate(&self, v: &mut Validator) {
        if let Some(x) = self.voxel_m {
            v.range("registration.voxel_m", x, 0.001, 10.0);
        }
        if let Some(x) = self.coarse_cell_m {
            v.range("registration.coarse_cell_m", x, 0.01, 50.0);
        }
        if let Some(x) = self.yaw_step_deg {
            v.range("registration.yaw_step_deg", x, 0.05, 30.0);
        }
        v.range("registration.min_fitness", self.min_fitness, 0.0, 1.0);
        v.range("registration.degenerate_ratio", self.degenerate_ratio, 0.0, 0.5);
        v.at_least("registration.min_overlap", self.min_overlap, 10);
        v.range("registration.max_tilt_deg", self.max_tilt_deg, 0.0, 90.0);
        if let Some(x) = self.global_voxel_m {
            v.range("registration.global_voxel_m", x, 0.005, 20.0);
        }
        v.int_range("registration.global_iterations", self.global_iterations, 1_000, 10_000_000);
        if let Some(p) = &self.placement {
            p.validate(v);
        }
        self.onboard.validate(v);
    }
}

// ---------------------------------------------------------------------------
// On-board incremental registration (`[registration.onboard]`, owned by the
// on-board tracker; kept apart from the library's keys above).

/// `[registration.onboard]`: the drift tracker that runs while the survey does.
///
/// Times are data time (ping time), never the host clock, so a replay
/// decides exactly as the live run did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OnboardConfig {
    /// Run the tracker when a model is configured.
    pub enabled: bool,
    /// Registration attempts per second of data time while over the model.
    pub rate_hz: f64,
    /// Voxel of the map of recent soundings, metres.
    pub map_voxel_m: f64,
    /// Soundings kept per map voxel.
    pub map_points_per_voxel: usize,
    /// Most voxels the map holds (the oldest go first).
    pub map_max_voxels: usize,
    /// Soundings older than this (data time) leave the map, seconds.
    pub map_max_age_s: f64,
    /// Map soundings over the model footprint needed before an attempt.
    pub min_overlap_soundings: usize,
    /// Map soundings registered per update at most (a fixed-stride subset).
    pub max_update_soundings: usize,
    /// Quality gate: least fitness (correspondences / soundings registered).
    pub min_fitness: f64,
    /// Quality gate: largest inlier RMSE, metres.
    pub max_inlier_rmse_m: f64,
    /// Quality gate: least correspondences.
    pub min_correspondences: usize,
    /// Jump gate: largest Mahalanobis distance of a change from the last
    /// accepted correction (covariances of both plus the allowed drift).
    pub jump_gate_sigma: f64,
    /// Factor on the ICP covariance (σ² H⁻¹ ignores correlated residuals)
    /// before it weighs an update against the held correction.
    pub measurement_inflation: f64,
    /// How fast the navigation error may grow, m/s (the jump gate's process noise).
    pub drift_mps: f64,
    /// How fast the heading error may grow, degrees/s.
    pub drift_deg_per_s: f64,
    /// Eigenvalue ratio (of the scaled Hessian) below which a direction gets no correction.
    pub degenerate_ratio: f64,
    /// Tracking turns `lost` after this long without an accepted update, seconds.
    pub lost_after_s: f64,
    /// Or after this many rejected updates in a row.
    pub lost_after_rejections: usize,
    /// Correct rotation too (roll, pitch, yaw). Off by default: the INS
    /// attitude is better than what one pass over a wreck constrains, and
    /// the drift to correct is the position's.
    pub estimate_rotation: bool,
    /// Undo the estimated drift rate across the map's time span before registering.
    pub deskew: bool,
    /// Fit the drift rate with every update (translation and rate together
    /// over the map); off, the rate is the trend of the accepted corrections.
    /// Either way the rate is estimated only with `deskew` on (without it
    /// corrections are held, not carried forward).
    pub fit_drift_rate: bool,
    /// Random walk of the drift rate, m/s per √s (the fitted rate's prior
    /// grows by it between updates).
    pub drift_rate_sigma_mps: f64,
    /// Soundings after the latest accepted update get its correction
    /// carried forward at the drift rate for at most this long, seconds
    /// (between passes over the model the rate is all there is).
    pub max_extrapolation_s: f64,
    /// How long `/mbes/fused` holds a swath, seconds of data time, to take
    /// the latest accepted update within that time after its ping carried
    /// back to it (`seafuse_core::onboard::lag`); 0 = the causal carry-forward.
    /// Only `/mbes/fused` waits.
    pub fused_lag_s: f64,
    /// How long `/mbes/fused` holds a swath whose latest accepted update is
    /// older than `fused_lag_s` (the first pings back over the model after a
    /// turn or a loss), seconds of data time, and so how far back such a
    /// swath may take an update; never less than `fused_lag_s`, at most
    /// `map_max_age_s`.
    pub fused_return_wait_s: f64,
    /// Retired: the placement is `registration.placement` (validation says so).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_to_utm: Option<Moved>,
    /// Swaths queued for the tracker before new ones are dropped (live only;
    /// a replay waits instead, so it is decided by data alone).
    pub queue_swaths: usize,
    /// Fused soundings: nearest model colour within this distance, metres.
    pub colour_max_distance_m: f64,
    /// Retired: renamed `colour_max_distance_m`, what it sets (validation
    /// says so).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fusion_max_distance_m: Option<Moved>,
    /// Scheduling niceness of the tracker's thread (0 to 19): it takes
    /// only the CPU the ping path leaves.
    pub worker_nice: i32,
}

impl Default for OnboardConfig {
    fn default() -> Self {
        OnboardConfig {
            enabled: true,
            rate_hz: 2.0,
            map_voxel_m: 0.05,
            map_points_per_voxel: 2,
            map_max_voxels: 150_000,
            map_max_age_s: 12.0,
            min_overlap_soundings: 8000,
            max_update_soundings: 20_000,
            min_fitness: 0.5,
            max_inlier_rmse_m: 0.04,
            min_correspondences: 2000,
            jump_gate_sigma: 5.0,
            measurement_inflation: 100.0,
            drift_mps: 0.1,
            drift_deg_per_s: 0.005,
            degenerate_ratio: 1e-3,
            lost_after_s: 10.0,
            lost_after_rejections: 6,
            estimate_rotation: false,
            deskew: true,
            fit_drift_rate: true,
            drift_rate_sigma_mps: 0.003,
            max_extrapolation_s: 60.0,
            fused_lag_s: 3.0,
            fused_return_wait_s: 6.0,
            model_to_utm: None,
            queue_swaths: 200,
            colour_max_distance_m: 0.1,
            fusion_max_distance_m: None,
            worker_nice: 10,
        }
    }
}

/// The on-board map's bound on soundings held (at 32 bytes each, 1 GiB).
const MAX_MAP_SOUNDINGS: usize = 1 << 25;

impl OnboardConfig {
    pub(crate) fn validate(&self, v: &mut Validator) {
        let k = |s: &str| format!("registration.onboard.{s}");
        v.range(&k("rate_hz"), self.rate_hz, 0.01, 50.0);
        v.range(&k("map_voxel_m"), self.map_voxel_m, 0.005, 2.0);
        v.int_range(&k("map_points_per_voxel"), self.map_points_per_voxel, 1, 64);
        v.int_range(&k("map_max_voxels"), self.map_max_voxels, 1000, 10_000_000);
        // Every voxel reserves room for its full quota (32 bytes a sounding),
        // so the product is the map's memory; 1 GiB is far past any payload
        // computer's share for it.
        let map_soundings = self.map_points_per_voxel.saturating_mul(self.map_max_voxels);
        v.check(
            map_soundings <= MAX_MAP_SOUNDINGS,
            &k("map_max_voxels"),
            self.map_max_voxels,
            &format!(
                "times map_points_per_voxel ({}) must stay at or under {MAX_MAP_SOUNDINGS} soundings (1 GiB)",
                self.map_points_per_voxel
            ),
        );
        v.range(&k("map_max_age_s"), self.map_max_age_s, 0.5, 600.0);
        v.at_least(&k("min_overlap_soundings"), self.min_overlap_soundings, 50);
        v.at_least(&k("max_update_soundings"), self.max_update_soundings, 100);
        v.range(&k("min_fitness"), self.min_fitness, 0.0, 1.0);
        v.range(&k("max_inlier_rmse_m"), self.max_inlier_rmse_m, 0.001, 5.0);
        v.at_least(&k("min_correspondences"), self.min_correspondences, 50);
        v.range(&k("jump_gate_sigma"), self.jump_gate_sigma, 1.0, 100.0);
        v.range(&k("measurement_inflation"), self.measurement_inflation, 1.0, 1e6);
        v.range(&k("drift_mps"), self.drift_mps, 0.0, 10.0);
        v.range(&k("drift_deg_per_s"), self.drift_deg_per_s, 0.0, 10.0);
        v.range(&k("drift_rate_sigma_mps"), self.drift_rate_sigma_mps, 1e-5, 1.0);
        v.range(&k("max_extrapolation_s"), self.max_extrapolation_s, 0.0, 3600.0);
        v.range(&k("fused_lag_s"), self.fused_lag_s, 0.0, 10.0);
        v.range(&k("fused_return_wait_s"), self.fused_return_wait_s, 0.0, 60.0);
        // A swath takes an update up to this long after its ping carried
        // back: the ping must still be in that update's map.
        let wait = self.fused_return_wait_s.max(self.fused_lag_s);
        // Out-of-range values are reported above, once.
        let reported = !(0.0..=60.0).contains(&wait);
        v.check(
            reported || wait <= self.map_max_age_s,
            &k("fused_return_wait_s"),
            self.fused_return_wait_s,
            &format!(
                "and fused_lag_s ({}) must not exceed map_max_age_s ({}): an update carried back further than its map reaches measured nothing there",
                self.fused_lag_s, self.map_max_age_s
            ),
        );
        v.range(&k("degenerate_ratio"), self.degenerate_ratio, 0.0, 0.5);
        v.range(&k("lost_after_s"), self.lost_after_s, 0.1, 3600.0);
        v.at_least(&k("lost_after_rejections"), self.lost_after_rejections, 1);
        moved_to_placement(v, &k("model_to_utm"), self.model_to_utm);
        v.int_range(&k("queue_swaths"), self.queue_swaths, 1, 100_000);
        v.range(&k("colour_max_distance_m"), self.colour_max_distance_m, 0.0, 10.0);
        renamed(
            v,
            &k("fusion_max_distance_m"),
            &k("colour_max_distance_m"),
            self.fusion_max_distance_m,
        );
        v.int_range(&k("worker_nice"), self.worker_nice, 0, 19);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_bad_values_are_named() {
        let mut v = Validator::default();
        RegistrationConfig::default().validate(&mut v);
        assert!(v.into_problems().is_empty());
        let c = RegistrationConfig { min_fitness: 1.5, voxel_m: Some(-1.0), ..Default::default() };
        let keys = problem_keys(&c);
        assert_eq!(keys, vec!["registration.voxel_m", "registration.min_fitness"]);
    }

    #[test]
    fn onboard_keys_parse_and_bad_values_are_named() {
        let c: RegistrationConfig =
            toml::from_str("[onboard]\nrate_hz = 4.0\nmap_voxel_m = 0.1\n").unwrap();
        assert_eq!(c.onboard.rate_hz, 4.0);
        assert!(toml::from_str::<RegistrationConfig>("[onboard]\nrate = 4.0").is_err());
        let mut c = RegistrationConfig::default();
        c.onboard.rate_hz = 0.0;
        c.onboard.min_correspondences = 3;
        c.onboard.model_to_utm = Some(Moved);
        let keys = problem_keys(&c);
        assert_eq!(
            keys,
            vec![
                "registration.onboard.rate_hz",
                "registration.onboard.min_correspondences",
                "registration.onboard.model_to_utm"
            ]
        );
    }

    /// The keys validation names for `c`, in order.
    fn problem_keys(c: &RegistrationConfig) -> Vec<String> {
        let mut v = Validator::default();
        c.validate(&mut v);
        v.into_problems().into_iter().map(|p| p.key).collect()
    }

    #[test]
    fn fused_lag_and_return_wait_default_and_are_bounded() {
        let d = OnboardConfig::default();
        assert_eq!((d.fused_lag_s, d.fused_return_wait_s), (3.0, 6.0));
        type Set = fn(&mut OnboardConfig, f64);
        let keys: [(&str, Set, [f64; 3]); 2] = [
            ("fused_lag_s", |c, x| c.fused_lag_s = x, [-0.5, f64::NAN, 11.0]),
            ("fused_return_wait_s", |c, x| c.fused_return_wait_s = x, [-1.0, f64::NAN, 61.0]),
        ];
        for (key, set, bad) in keys {
            let c: RegistrationConfig =
                toml::from_str(&format!("[onboard]\n{key} = 0.0\n")).unwrap();
            let mut zero = OnboardConfig::default();
            set(&mut zero, 0.0);
            assert_eq!(
                (c.onboard.fused_lag_s, c.onboard.fused_return_wait_s),
                (zero.fused_lag_s, zero.fused_return_wait_s),
                "{key}"
            );
            for x in bad {
                let mut c = RegistrationConfig::default();
                set(&mut c.onboard, x);
                assert_eq!(
                    problem_keys(&c),
                    vec![format!("registration.onboard.{key}")],
                    "{key} {x}"
                );
            }
        }
        // Carried back no further than the map reaches.
        let mut c = RegistrationConfig::default();
        c.onboard.map_max_age_s = 4.0;
        assert_eq!(problem_keys(&c), vec!["registration.onboard.fused_return_wait_s".to_string()]);
        c.onboard.fused_return_wait_s = 4.0;
        assert!(problem_keys(&c).is_empty());
        c.onboard.fused_lag_s = 5.0;
        assert_eq!(problem_keys(&c), vec!["registration.onboard.fused_return_wait_s".to_string()]);
    }

    #[test]
    fn parses_from_toml() {
        let c: RegistrationConfig =
            toml::from_str("model = \"wreck.ply\"\nvoxel_m = 0.1\n").unwrap();
        assert_eq!(c.voxel_m, Some(0.1));
        assert!(toml::from_str::<RegistrationConfig>("voxle_m = 0.1").is_err());
        let c: RegistrationConfig = toml::from_str(
            "coarse = \"global\"\n[placement]\norigin = [456000.0, 3980000.0, -60.0]\nheading_deg = 90\n",
        )
        .unwrap();
        assert_eq!(c.coarse, CoarseSearch::Global);
        let p = c.placement.unwrap();
        assert_eq!(p.scale, 1.0);
        assert!(toml::from_str::<RegistrationConfig>("coarse = \"sideways\"").is_err());
    }

    #[test]
    fn placement_maps_model_to_world_and_back() {
        let p = ModelPlacement::new([456_000.0, 3_980_000.0, -60.0], 90.0, 1.02);
        let (f, b) = (p.model_to_world(), p.world_to_model());
        let apply = |m: &[[f64; 4]; 4], q: [f64; 3]| {
            [0, 1, 2].map(|i| m[i][0] * q[0] + m[i][1] * q[1] + m[i][2] * q[2] + m[i][3])
        };
        // Heading 90°: the model's +y points east.
        let w = apply(&f, [0.0, 10.0, 0.0]);
        assert!((w[0] - 456_010.2).abs() < 1e-6 && (w[1] - 3_980_000.0).abs() < 1e-6, "{w:?}");
        let back = apply(&b, w);
        assert!(back.iter().zip([0.0, 10.0, 0.0]).all(|(a, e)| (a - e).abs() < 1e-6), "{back:?}");
    }

    #[test]
    fn bad_placement_and_global_settings_are_named() {
        let c = RegistrationConfig {
            global_iterations: 5,
            max_tilt_deg: 120.0,
            placement: Some(ModelPlacement::new([f64::NAN, 0.0, 0.0], 0.0, 3.0)),
            ..Default::default()
        };
        let keys = problem_keys(&c);
        assert_eq!(
            keys,
            vec![
                "registration.max_tilt_deg",
                "registration.global_iterations",
                "registration.placement.origin[0]",
                "registration.placement.scale"
            ]
        );
    }

    #[test]
    fn a_map_bound_beyond_a_gibibyte_is_refused_naming_both_keys() {
        let mut c = RegistrationConfig::default();
        c.onboard.map_points_per_voxel = 64;
        c.onboard.map_max_voxels = 10_000_000;
        let mut v = Validator::default();
        c.validate(&mut v);
        let problems = v.into_problems();
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert_eq!(problems[0].key, "registration.onboard.map_max_voxels");
        assert!(problems[0].reason.contains("map_points_per_voxel (64)"), "{problems:?}");
        c.onboard.map_max_voxels = 500_000;
        let mut v = Validator::default();
        c.validate(&mut v);
        assert!(v.into_problems().is_empty());
    }

    #[test]
    fn a_placement_without_origin_is_refused_not_put_at_utm_zero() {
        let c: RegistrationConfig = toml::from_str("[placement]\nheading_deg = 30.0\n").unwrap();
        let mut v = Validator::default();
        c.validate(&mut v);
        let problems = v.into_problems();
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert_eq!(problems[0].key, "registration.placement.origin");
        let c: RegistrationConfig =
            toml::from_str("[placement]\norigin = [461000.0, 3964000.0, -50.0]\n").unwrap();
        let mut v = Validator::default();
        c.validate(&mut v);
        assert!(v.into_problems().is_empty());
    }

    #[test]
    fn a_full_matrix_places_the_model_and_round_trips() {
        // 180° about z plus a UTM offset: what the demo's photogrammetry sits on.
        let m = [
            [-1.0, 0.0, 0.0, 461_610.5],
            [0.0, -1.0, 0.0, 3_964_177.25],
            [0.0, 0.0, 1.0, -57.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let text = format!(
            "[placement]\nmatrix = [{}]\n",
            m.iter().flatten().map(|x| x.to_string()).collect::<Vec<_>>().join(", ")
        );
        let c: RegistrationConfig = toml::from_str(&text).unwrap();
        let p = c.placement.unwrap();
        assert_eq!(p.model_to_world(), m);
        let back = p.world_to_model();
        let w = [461_612.5, 3_964_180.25, -55.0];
        let l = [0, 1, 2]
            .map(|i| back[i][0] * w[0] + back[i][1] * w[1] + back[i][2] * w[2] + back[i][3]);
        assert!(
            (l[0] + 2.0).abs() < 1e-9 && (l[1] + 3.0).abs() < 1e-9 && (l[2] - 2.0).abs() < 1e-9
        );
        assert!(c.problems().is_empty(), "{:?}", c.problems());
    }

    #[test]
    fn a_bad_or_doubled_matrix_is_named() {
        let mut singular = ModelPlacement::from_matrix([[0.0; 4]; 4]);
        singular.matrix = singular.matrix.map(|mut m| {
            m[15] = 1.0;
            m
        });
        let doubled = ModelPlacement { heading_deg: 30.0, ..ModelPlacement::from_matrix(IDENTITY) };
        for p in [singular, doubled] {
            let c = RegistrationConfig { placement: Some(p), ..Default::default() };
            let keys: Vec<String> = c.problems().into_iter().map(|p| p.key).collect();
            assert_eq!(keys, vec!["registration.placement.matrix"], "{p:?}");
        }
    }

    #[test]
    fn the_renamed_colour_distance_names_its_new_key() {
        let c: RegistrationConfig =
            toml::from_str("[onboard]\nfusion_max_distance_m = 0.2\n").unwrap();
        let problems = c.problems();
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert_eq!(problems[0].key, "registration.onboard.fusion_max_distance_m");
        assert!(
            problems[0].reason.contains("registration.onboard.colour_max_distance_m"),
            "{problems:?}"
        );
        let c: RegistrationConfig =
            toml::from_str("[onboard]\ncolour_max_distance_m = 0.2\n").unwrap();
        assert_eq!(c.onboard.colour_max_distance_m, 0.2);
        assert!(c.problems().is_empty());
    }

    #[test]
    fn the_retired_onboard_placement_names_the_new_key() {
        let c: RegistrationConfig =
            toml::from_str("[onboard]\nmodel_to_utm = [1, 0, 0, 0]\n").unwrap();
        let problems = c.problems();
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert_eq!(problems[0].key, "registration.onboard.model_to_utm");
        assert!(problems[0].reason.contains("registration.placement"), "{problems:?}");
    }
}
