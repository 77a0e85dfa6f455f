//! Slope: a sounding too steep to its neighbouring beams.

use super::{FilterCount, flag, has_position, usable};
use crate::sounding::{Flags, Sounding, Swath};
use seafuse_config::SlopeFilterConfig;

/// Flags [`Flags::SLOPE`]. Slopes are measured in the sonar's cross-section
/// (across track against height below the sonar) to the nearest usable
/// beam on either side. By default a sounding is flagged only when both
/// slopes are too steep and it sits above (or below) both neighbours: a
/// one-beam peak or pit. A wreck's wall or a scarp is steep to one side only.
pub struct SlopeFilter {
    tan_max: f32,
    both: bool,
    order: Vec<u32>,
}

impl SlopeFilter {
    pub fn new(config: &SlopeFilterConfig) -> Self {
        Self {
            tan_max: config.max_slope_deg.to_radians().tan() as f32,
            both: config.require_both_sides,
            order: Vec::new(),
        }
    }

    /// Signed height difference to `n` if the slope to it is too steep.
    fn steep(&self, s: &Sounding, n: Option<&Sounding>) -> Option<f32> {
        let n = n?;
        let dz = s.below_sonar - n.below_sonar;
        let dx = s.across - n.across;
        (dz.abs() > self.tan_max * dx.abs()).then_some(dz)
    }

    pub fn apply(&mut self, swath: &mut Swath, count: &mut FilterCount) {
        let soundings = &swath.soundings;
        self.order.clear();
        self.order
            .extend((0..soundings.len() as u32).filter(|&i| has_position(&soundings[i as usize])));
        if !self
            .order
            .windows(2)
            .all(|w| soundings[w[0] as usize].beam <= soundings[w[1] as usize].beam)
        {
            self.order.sort_by_key(|&i| (soundings[i as usize].beam, i));
        }

        let mut to_flag = Vec::new();
        let mut prev: Option<usize> = None;
        for (k, &i) in self.order.iter().enumerate() {
            let i = i as usize;
            let s = &soundings[i];
            let next =
                self.order[k + 1..].iter().map(|&j| j as usize).find(|&j| usable(&soundings[j]));
            let up = self.steep(s, prev.map(|p| &soundings[p]));
            let down = self.steep(s, next.map(|j| &soundings[j]));
            let rejected = match (up, down) {
                (Some(a), Some(b)) => !self.both || (a > 0.0) == (b > 0.0),
                (Some(_), None) | (None, Some(_)) => !self.both,
                (None, None) => false,
            };
            if rejected {
                to_flag.push(i);
            }
            if usable(s) {
                prev = Some(i);
            }
        }

        count.seen += self.order.len() as u64;
        for i in to_flag {
            if let Some(s) = swath.soundings.get_mut(i) {
                flag(s, Flags::SLOPE, count);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filters::testutil::{flagged, flat_swath};

    fn run(swath: &mut Swath, both: bool) -> Vec<u16> {
        let config =
            SlopeFilterConfig { enabled: true, max_slope_deg: 60.0, require_both_sides: both };
        let mut count = FilterCount::default();
        SlopeFilter::new(&config).apply(swath, &mut count);
        flagged(swath, Flags::SLOPE)
    }

    #[test]
    fn a_one_beam_peak_is_flagged_a_step_is_not() {
        // 0.1 m across spacing (set by hand), flat at 6 m below the sonar.
        let mut swath = flat_swath(0, 20, 50.0, 6.0);
        for (k, s) in swath.soundings.iter_mut().enumerate() {
            s.across = k as f32 * 0.1;
            s.below_sonar = 6.0;
        }
        swath.soundings[5].below_sonar = 5.5; // peak: 0.5 m over 0.1 m both sides
        for s in &mut swath.soundings[12..] {
            s.below_sonar = 4.0; // a step up: a wreck wall
        }
        assert_eq!(run(&mut swath.clone(), true), vec![5]);
        // Without the two-sided rule the wall's foot and top go too.
        assert_eq!(run(&mut swath, false), vec![4, 5, 6, 11, 12]);
    }

    #[test]
    fn neighbours_are_the_nearest_usable_beams_in_beam_order() {
        let mut swath = flat_swath(0, 10, 50.0, 6.0);
        for (k, s) in swath.soundings.iter_mut().enumerate() {
            s.across = k as f32 * 0.1;
            s.below_sonar = 6.0;
        }
        swath.soundings[4].below_sonar = 9.0;
        swath.soundings[4].flags.insert(Flags::SPIKE); // rejected earlier: not a neighbour
        swath.soundings[5].below_sonar = 5.0;
        swath.soundings.reverse(); // order in the swath does not matter
        assert_eq!(run(&mut swath, true), vec![5, 4]);
    }
}
