//! Cutoff angle: the nadir region and the outer beams.

use super::{FilterCount, has_position};
use crate::sounding::{Flags, Swath};
use seafuse_config::CutoffFilterConfig;

/// Flags [`Flags::NADIR`] for `inner_min < angle < inner_max` and
/// [`Flags::OUTER`] for `angle < outer_min` or `angle > outer_max`, angles
/// in the sonar frame.
pub struct CutoffFilter {
    inner: (f32, f32),
    outer: (f32, f32),
}

impl CutoffFilter {
    pub fn new(config: &CutoffFilterConfig) -> Self {
        let rad = |deg: f64| deg.to_radians() as f32;
        Self {
            inner: (rad(config.inner_min_deg), rad(config.inner_max_deg)),
            outer: (rad(config.outer_min_deg), rad(config.outer_max_deg)),
        }
    }

    pub fn apply(&mut self, swath: &mut Swath, count: &mut FilterCount) {
        for s in swath.soundings.iter_mut().filter(|s| has_position(s)) {
            count.seen += 1;
            let a = s.angle;
            let nadir = a > self.inner.0 && a < self.inner.1;
            let outer = a < self.outer.0 || a > self.outer.1;
            if nadir {
                s.flags.insert(Flags::NADIR);
            }
            if outer {
                s.flags.insert(Flags::OUTER);
            }
            if nadir || outer {
                count.flagged += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filters::testutil::{flagged, flat_swath};

    #[test]
    fn flags_the_nadir_region_and_the_outer_beams() {
        // 121 beams: one per degree from −60° to +60°.
        let mut swath = flat_swath(0, 121, 50.0, 6.0);
        let config = CutoffFilterConfig {
            enabled: true,
            inner_min_deg: -2.5,
            inner_max_deg: 2.5,
            outer_min_deg: -57.5,
            outer_max_deg: 55.5,
        };
        let mut count = FilterCount::default();
        CutoffFilter::new(&config).apply(&mut swath, &mut count);
        assert_eq!(flagged(&swath, Flags::NADIR), vec![58, 59, 60, 61, 62]);
        assert_eq!(flagged(&swath, Flags::OUTER), vec![0, 1, 2, 116, 117, 118, 119, 120]);
        assert_eq!(count, FilterCount { seen: 121, flagged: 13 });
    }

    #[test]
    fn equal_inner_limits_switch_the_nadir_cutoff_off() {
        let mut swath = flat_swath(0, 121, 50.0, 6.0);
        let mut count = FilterCount::default();
        CutoffFilter::new(&CutoffFilterConfig::default()).apply(&mut swath, &mut count);
        assert!(flagged(&swath, Flags::NADIR).is_empty());
        assert!(flagged(&swath, Flags::OUTER).is_empty());
    }
}
