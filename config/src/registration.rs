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

/// Approximate placement of a model kept in a local frame:
/// `world = origin + scale · Rz(−heading) · local`, i.e. the model's +y axis
/// points `heading_deg` clockwise from grid north.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelPlacement {
    /// Where the model's local origin lies: easting, northing, height (metres, same CRS as the soundings).
    pub origin: [f64; 3],
    /// Grid heading of the model's +y axis, degrees clockwise from north.
    #[serde(default)]
    pub heading_deg: f64,
    /// Metres in the world per model unit (a PG model of uncertain scale: about 1).
    #[serde(default = "one")]
    pub scale: f64,
}

fn one() -> f64 {
    1.0
}

impl ModelPlacement {
    /// 4×4 row-major, model frame → world.
    pub fn model_to_world(&self) -> [[f64; 4]; 4] {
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
    /// Approximate placement of a model in a local frame; none for a
    /// georeferenced model (same CRS as the soundings).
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
        v.check(
            self.min_overlap >= 10,
            "registration.min_overlap",
            self.min_overlap,
            "must be at least 10",
        );
        v.range("registration.max_tilt_deg", self.max_tilt_deg, 0.0, 90.0);
        if let Some(x) = self.global_voxel_m {
            v.range("registration.global_voxel_m", x, 0.005, 20.0);
        }
        v.check(
            (1_000..=10_000_000).contains(&self.global_iterations),
            "registration.global_iterations",
            self.global_iterations,
            "must be between 1000 and 10000000",
        );
        if let Some(p) = &self.placement {
            for (k, x) in p.origin.iter().enumerate() {
                v.check(
                    x.is_finite() && x.abs() < 1e8,
                    &format!("registration.placement.origin[{k}]"),
                    x,
                    "must be a finite coordinate",
                );
            }
            v.range("registration.placement.heading_deg", p.heading_deg, -360.0, 360.0);
            v.range("registration.placement.scale", p.scale, 0.5, 2.0);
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
    pub fit_drift_rate: bool,
    /// Random walk of the drift rate, m/s per √s (the fitted rate's prior
    /// grows by it between updates).
    pub drift_rate_sigma_mps: f64,
    /// Soundings after the latest accepted update get its correction
    /// carried forward at the drift rate for at most this long, seconds
    /// (between passes over the model the rate is all there is).
    pub max_extrapolation_s: f64,
    /// Model local frame to UTM (easting, northing, z up), row-major 4x4:
    /// where the photogrammetry model sits. Left out, the first acquisition
    /// anchors it (corrections then track drift since that moment).
    pub model_to_utm: Option<[f64; 16]>,
    /// Swaths queued for the tracker before new ones are dropped (live only;
    /// a replay waits instead, so it is decided by data alone).
    pub queue_swaths: usize,
    /// Fused soundings: nearest model colour within this distance, metres.
    pub fusion_max_distance_m: f64,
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
            model_to_utm: None,
            queue_swaths: 200,
            fusion_max_distance_m: 0.1,
        }
    }
}

impl OnboardConfig {
    pub(crate) fn validate(&self, v: &mut Validator) {
        let k = |s: &str| format!("registration.onboard.{s}");
        v.range(&k("rate_hz"), self.rate_hz, 0.01, 50.0);
        v.range(&k("map_voxel_m"), self.map_voxel_m, 0.005, 2.0);
        v.check(
            (1..=64).contains(&self.map_points_per_voxel),
            &k("map_points_per_voxel"),
            self.map_points_per_voxel,
            "must be between 1 and 64",
        );
        v.check(
            (1000..=10_000_000).contains(&self.map_max_voxels),
            &k("map_max_voxels"),
            self.map_max_voxels,
            "must be between 1000 and 10000000",
        );
        v.range(&k("map_max_age_s"), self.map_max_age_s, 0.5, 600.0);
        v.check(
            self.min_overlap_soundings >= 50,
            &k("min_overlap_soundings"),
            self.min_overlap_soundings,
            "must be at least 50",
        );
        v.check(
            self.max_update_soundings >= 100,
            &k("max_update_soundings"),
            self.max_update_soundings,
            "must be at least 100",
        );
        v.range(&k("min_fitness"), self.min_fitness, 0.0, 1.0);
        v.range(&k("max_inlier_rmse_m"), self.max_inlier_rmse_m, 0.001, 5.0);
        v.check(
            self.min_correspondences >= 50,
            &k("min_correspondences"),
            self.min_correspondences,
            "must be at least 50",
        );
        v.range(&k("jump_gate_sigma"), self.jump_gate_sigma, 1.0, 100.0);
        v.range(&k("measurement_inflation"), self.measurement_inflation, 1.0, 1e6);
        v.range(&k("drift_mps"), self.drift_mps, 0.0, 10.0);
        v.range(&k("drift_deg_per_s"), self.drift_deg_per_s, 0.0, 10.0);
        v.range(&k("drift_rate_sigma_mps"), self.drift_rate_sigma_mps, 1e-5, 1.0);
        v.range(&k("max_extrapolation_s"), self.max_extrapolation_s, 0.0, 3600.0);
        v.range(&k("degenerate_ratio"), self.degenerate_ratio, 0.0, 0.5);
        v.range(&k("lost_after_s"), self.lost_after_s, 0.1, 3600.0);
        v.check(
            self.lost_after_rejections >= 1,
            &k("lost_after_rejections"),
            self.lost_after_rejections,
            "must be at least 1",
        );
        if let Some(m) = &self.model_to_utm {
            let finite = m.iter().all(|x| x.is_finite());
            let last_row = m[12] == 0.0 && m[13] == 0.0 && m[14] == 0.0 && m[15] == 1.0;
            v.check(
                finite && last_row,
                &k("model_to_utm"),
                format!("{m:?}"),
                "must be 16 finite numbers, row-major, last row 0 0 0 1",
            );
        }
        v.check(
            (1..=100_000).contains(&self.queue_swaths),
            &k("queue_swaths"),
            self.queue_swaths,
            "must be between 1 and 100000",
        );
        v.range(&k("fusion_max_distance_m"), self.fusion_max_distance_m, 0.0, 10.0);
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
        let mut v = Validator::default();
        c.validate(&mut v);
        let keys: Vec<String> = v.into_problems().into_iter().map(|p| p.key).collect();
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
        c.onboard.model_to_utm = Some([1.0; 16]);
        let mut v = Validator::default();
        c.validate(&mut v);
        let keys: Vec<String> = v.into_problems().into_iter().map(|p| p.key).collect();
        assert_eq!(
            keys,
            vec![
                "registration.onboard.rate_hz",
                "registration.onboard.min_correspondences",
                "registration.onboard.model_to_utm"
            ]
        );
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
        let p = ModelPlacement {
            origin: [456_000.0, 3_980_000.0, -60.0],
            heading_deg: 90.0,
            scale: 1.02,
        };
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
            placement: Some(ModelPlacement {
                origin: [f64::NAN, 0.0, 0.0],
                heading_deg: 0.0,
                scale: 3.0,
            }),
            ..Default::default()
        };
        let mut v = Validator::default();
        c.validate(&mut v);
        let keys: Vec<String> = v.into_problems().into_iter().map(|p| p.key).collect();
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
}
