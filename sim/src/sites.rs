//! Sites drawn at random from a seed, so tests score sites nobody tuned to.
//!
//! Each draw is a whole [`Scenario`] (the same types a TOML scenario
//! fills): depth 20–100 m, slope 0–6° towards any heading, sand ripples of
//! any orientation, altitude 4–8 m, a crosshatch at any line heading with
//! lines close enough that neighbouring swaths overlap, an INS whose
//! current drift is up to 4 cm/s in any direction, a model at any yaw, and
//! missions of 150 s and longer. The wreck is an aircraft from 0.5× to 1.5×
//! the JU88's size, or none (a bare seabed or a slope). Ship hulls and
//! debris fields need their own geometry in [`crate::world`] and are not
//! drawn yet.

use crate::scenario::{Scenario, WreckKind};
use crate::testscene::Rng;

/// What lies on the drawn site.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum SiteKind {
    /// A procedural aircraft, 0.5–1.5× the JU88, any heading and list.
    Aircraft,
    /// Bare sand ripples on a seabed of at most 1.5° slope.
    Rippled,
    /// A bare seabed sloping 3–6°, with faint ripples.
    Slope,
}

/// The strongest current drift the INS is drawn with, m/s.
pub const MAX_CURRENT_DRIFT_MPS: f64 = 0.04;

/// A site of `kind` drawn from `seed`: the same seed gives the same site.
pub fn draw(kind: SiteKind, seed: u64) -> Scenario {
    let mut r = Rng::new(crate::derive_seed(seed, "site"));
    let mut s = Scenario { name: format!("drawn-{kind:?}-{seed}"), seed, ..Scenario::default() };
    let altitude = r.range(4.0, 8.0);
    s.seabed.depth_m = r.range(20.0, 100.0);
    s.seabed.downslope_heading_deg = r.range(0.0, 360.0);
    s.seabed.ripple_crest_heading_deg = r.range(0.0, 360.0);
    s.seabed.ripple_wavelength_m = r.range(0.6, 1.5);
    match kind {
        SiteKind::Aircraft => {
            s.seabed.slope_deg = r.range(0.0, 6.0);
            s.seabed.ripple_amplitude_m = r.range(0.01, 0.05);
            s.wreck.kind = WreckKind::Aircraft;
            s.wreck.scale = r.range(0.5, 1.5);
            s.wreck.heading_deg = r.range(0.0, 360.0);
            s.wreck.roll_deg = r.range(-10.0, 10.0);
            s.wreck.burial_m = r.range(0.1, 0.5) * s.wreck.scale;
        }
        SiteKind::Rippled => {
            s.seabed.slope_deg = r.range(0.0, 1.5);
            s.seabed.ripple_amplitude_m = r.range(0.02, 0.06);
            s.wreck.kind = WreckKind::None;
        }
        SiteKind::Slope => {
            s.seabed.slope_deg = r.range(3.0, 6.0);
            s.seabed.ripple_amplitude_m = r.range(0.01, 0.03);
            s.wreck.kind = WreckKind::None;
        }
    }
    s.mission.altitude_m = altitude;
    s.mission.line_heading_deg = r.range(0.0, 360.0);
    // A 120° swath is 3.5 altitudes wide: lines two thirds of an altitude
    // apart overlap their neighbours by most of a swath, as the surveys do
    // that this automates.
    s.mission.line_spacing_m = 0.67 * altitude;
    s.mission.line_length_m = r.range(35.0, 50.0);
    s.mission.wobble_amplitude_m = r.range(0.0, 1.0);
    // The outer beams at 60° on a 6° slope reach 2.3 altitudes.
    s.sonar.max_range_m = (2.5 * altitude).max(10.0);
    let (sd, cd) = r.range(0.0, std::f64::consts::TAU).sin_cos();
    let drift = r.range(0.0, MAX_CURRENT_DRIFT_MPS);
    s.ins.current_bias_mps = [drift * sd, drift * cd];
    let (sw, cw) = r.range(0.0, std::f64::consts::TAU).sin_cos();
    let current = r.range(0.0, 0.3);
    s.ins.water_current_mps = [current * sw, current * cw];
    s.photogrammetry.yaw_deg = r.range(0.0, 360.0);
    s.max_duration_s = Some(r.range(150.0, 240.0));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_valid_repeatable_and_cover_the_ranges() {
        let mut depth = (f64::MAX, f64::MIN);
        let mut scale = (f64::MAX, f64::MIN);
        for seed in 0..60 {
            for kind in [SiteKind::Aircraft, SiteKind::Rippled, SiteKind::Slope] {
                let s = draw(kind, seed);
                assert_eq!(s, draw(kind, seed));
                assert!(s.validate().is_empty(), "{kind:?} {seed}: {:?}", s.validate());
                assert!((20.0..=100.0).contains(&s.seabed.depth_m));
                assert!((0.0..=6.0).contains(&s.seabed.slope_deg));
                assert!((4.0..=8.0).contains(&s.mission.altitude_m));
                let [e, n] = s.ins.current_bias_mps;
                assert!(e.hypot(n) <= MAX_CURRENT_DRIFT_MPS);
                assert!(s.max_duration_s.is_some_and(|d| d >= 150.0));
                depth = (depth.0.min(s.seabed.depth_m), depth.1.max(s.seabed.depth_m));
                if kind == SiteKind::Aircraft {
                    assert!((0.5..=1.5).contains(&s.wreck.scale));
                    scale = (scale.0.min(s.wreck.scale), scale.1.max(s.wreck.scale));
                }
            }
        }
        // Sixty draws spread over the ranges, not bunched at one end.
        assert!(depth.0 < 35.0 && depth.1 > 85.0, "{depth:?}");
        assert!(scale.0 < 0.7 && scale.1 > 1.3, "{scale:?}");
        assert_ne!(draw(SiteKind::Slope, 1), draw(SiteKind::Slope, 2));
    }
}
