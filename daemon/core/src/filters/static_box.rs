//! Static box: a depth window and an across-track window.

use super::{FilterCount, flag, has_position};
use crate::sounding::{Flags, Swath};
use seafuse_config::BoxFilterConfig;

/// Flags [`Flags::BOX`] outside `depth_min_m ..= depth_max_m` or
/// `across_min_m ..= across_max_m`.
pub struct BoxFilter {
    depth: (f64, f64),
    across: (f32, f32),
}

impl BoxFilter {
    pub fn new(config: &BoxFilterConfig) -> Self {
        Self {
            depth: (config.depth_min_m, config.depth_max_m),
            across: (config.across_min_m as f32, config.across_max_m as f32),
        }
    }

    pub fn apply(&mut self, swath: &mut Swath, count: &mut FilterCount) {
        for s in swath.soundings.iter_mut().filter(|s| has_position(s)) {
            count.seen += 1;
            let inside = (self.depth.0..=self.depth.1).contains(&s.depth)
                && (self.across.0..=self.across.1).contains(&s.across);
            if !inside {
                flag(s, Flags::BOX, count);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filters::testutil::{flagged, flat_swath};

    #[test]
    fn flags_outside_the_depth_and_across_windows() {
        // 9 beams over ±60° at 6 m altitude: across = 6 tan(angle).
        let mut swath = flat_swath(0, 9, 50.0, 6.0);
        swath.soundings[4].depth = 40.0; // nadir beam pulled up
        let config = BoxFilterConfig {
            enabled: true,
            depth_min_m: 45.0,
            depth_max_m: 55.0,
            across_min_m: -4.0,
            across_max_m: 4.0,
        };
        let mut count = FilterCount::default();
        BoxFilter::new(&config).apply(&mut swath, &mut count);
        // Beams 0,1 (−60°, −45°: −10.4 m, −6 m) and 7,8 to starboard; 4 too shallow.
        assert_eq!(flagged(&swath, Flags::BOX), vec![0, 1, 4, 7, 8]);
        assert_eq!(count, FilterCount { seen: 9, flagged: 5 });
    }
}
