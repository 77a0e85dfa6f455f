//! A swath with its soundings corrected by the on-board registration and
//! what fusion with the model found for each: what `/mbes/fused` carries.

use crate::fusion::{Fused, FusionModel, FusionParams};
use crate::sounding::Swath;
use crate::transform::{Mat4, apply};
use seafuse_config::RegistrationConfig;
use std::sync::Arc;

/// One swath with corrected coordinates and what fusion found.
#[derive(Debug, Clone)]
pub struct FusedSwath {
    pub swath: Arc<Swath>,
    /// The accepted update the correction came from: the one after the ping
    /// carried back to it (the latest within `fused_lag_s`, or
    /// `fused_return_wait_s` after a gap); else the latest at or before the
    /// ping.
    pub correction_time_utc_ns: i64,
    /// That update carried to the ping at its drift rate
    /// ([`super::timeline::smoothed`]).
    pub correction: Mat4,
    /// Corrected (easting, northing, z up) per sounding, in swath order.
    pub corrected: Vec<[f64; 3]>,
    /// What [`crate::fusion`] found per sounding (`None`: no model point
    /// within `fusion.max_distance`).
    pub fused: Vec<Option<Fused>>,
    /// Each corrected sounding in the model's frame, where its `fused`
    /// distance was measured (the tracker's placement, anchored or configured).
    pub in_model: Vec<[f64; 3]>,
}

/// Fusion settings from `[registration.onboard]`: the colour within
/// `colour_max_distance_m`; the signed distance out to the library's
/// default reach (wider, so a changed wreck still shows).
pub fn fusion_params(c: &RegistrationConfig) -> FusionParams {
    let colour_distance = c.onboard.colour_max_distance_m;
    let max_distance = FusionParams::default().max_distance.max(colour_distance);
    FusionParams { colour_distance, max_distance }
}

/// Corrected coordinates and fusion for one swath under `correction`
/// (the time of the update it came from, and the matrix at the ping);
/// `to_model`: the inverse of the tracker's placement (UTM → model frame).
pub fn fuse(
    (time, correction): (i64, Mat4),
    fusion: &FusionModel,
    to_model: &Mat4,
    swath: Arc<Swath>,
) -> FusedSwath {
    let mut corrected = Vec::with_capacity(swath.soundings.len());
    let mut fused = Vec::with_capacity(swath.soundings.len());
    let mut in_model = Vec::with_capacity(swath.soundings.len());
    for s in &swath.soundings {
        let c = apply(&correction, [s.easting, s.northing, -s.depth]);
        corrected.push(c);
        let m = apply(to_model, c);
        in_model.push(m);
        fused.push(fusion.fuse(m));
    }
    FusedSwath { swath, correction_time_utc_ns: time, correction, corrected, fused, in_model }
}
