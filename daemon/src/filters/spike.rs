//! Spike / median: a sounding that deviates from the median of its
//! neighbours across beams and along the previous and next pings.
//!
//! Like MB-System mbclean's median-deviation check, with one addition that
//! keeps wrecks whole: a sounding that deviates from the median of its
//! window by more than the threshold is flagged only if fewer than
//! `min_support` of its neighbours lie within the threshold of *it*. The
//! corner of a wreck standing metres proud disagrees with a window that is
//! mostly seabed, but its neighbours on the wreck back it up; a spike, a
//! water-column echo or a short nadir burst has no such backing.
//!
//! Latency: a ping is judged once its `along_pings` successors have
//! arrived. Neighbour pings further than `2 × along_pings` ping numbers away
//! (dropped pings) are not used.

use super::{FilterCount, flag, has_position, median, usable};
use crate::sounding::{Flags, Swath};
use seafuse_config::SpikeFilterConfig;
use std::collections::VecDeque;

/// Depths of one ping indexed by beam number, NaN where not usable.
struct PingDepths {
    ping: u32,
    depth: Vec<f32>,
}

impl PingDepths {
    fn of(swath: &Swath) -> Self {
        let len = swath.soundings.iter().map(|s| usize::from(s.beam) + 1).max().unwrap_or(0);
        let mut depth = vec![f32::NAN; len];
        for s in swath.soundings.iter().filter(|s| usable(s)) {
            if let Some(d) = depth.get_mut(usize::from(s.beam)) {
                *d = s.depth as f32;
            }
        }
        Self { ping: swath.ping, depth }
    }
}

/// Ping numbers apart, allowing for the counter wrapping.
fn ping_gap(a: u32, b: u32) -> u32 {
    a.wrapping_sub(b).min(b.wrapping_sub(a))
}

/// Flags [`Flags::SPIKE`]. Holds `along_pings` swaths and the depths of
/// the `along_pings` previous pings.
pub struct SpikeFilter {
    across: usize,
    along: usize,
    threshold: f32,
    fraction: f32,
    min_support: usize,
    full_window: usize,
    past: VecDeque<PingDepths>,
    pending: VecDeque<(Swath, PingDepths)>,
    neighbours: Vec<f32>,
    sorted: Vec<f32>,
}

impl SpikeFilter {
    pub fn new(config: &SpikeFilterConfig) -> Self {
        let across = config.across_beams as usize;
        let along = config.along_pings as usize;
        Self {
            across,
            along,
            threshold: config.threshold_m as f32,
            fraction: config.threshold_fraction as f32,
            min_support: config.min_support as usize,
            full_window: (2 * across + 1) * (2 * along + 1) - 1,
            past: VecDeque::with_capacity(along + 1),
            pending: VecDeque::with_capacity(along + 1),
            neighbours: Vec::new(),
            sorted: Vec::new(),
        }
    }

    /// Takes the next ping; returns the ping `along_pings` before it, judged.
    pub fn push(&mut self, swath: Swath, count: &mut FilterCount) -> Option<Swath> {
        let depths = PingDepths::of(&swath);
        self.pending.push_back((swath, depths));
        if self.pending.len() > self.along { self.judge_oldest(count) } else { None }
    }

    /// Judges and returns every held ping, oldest first.
    pub fn flush_into(&mut self, out: &mut Vec<Swath>, count: &mut FilterCount) {
        while let Some(swath) = self.judge_oldest(count) {
            out.push(swath);
        }
    }

    fn judge_oldest(&mut self, count: &mut FilterCount) -> Option<Swath> {
        let (mut swath, depths) = self.pending.pop_front()?;
        self.judge(&mut swath, &depths, count);
        self.past.push_back(depths);
        while self.past.len() > self.along {
            self.past.pop_front();
        }
        Some(swath)
    }

    fn judge(&mut self, swath: &mut Swath, centre: &PingDepths, count: &mut FilterCount) {
        let near = |p: &PingDepths| ping_gap(p.ping, centre.ping) as usize <= 2 * self.along;
        let others: Vec<&[f32]> = self
            .past
            .iter()
            .chain(self.pending.iter().take(self.along).map(|(_, d)| d))
            .filter(|p| near(p))
            .map(|p| p.depth.as_slice())
            .collect();

        for s in swath.soundings.iter_mut() {
            if !has_position(s) {
                continue;
            }
            count.seen += 1;
            let b = usize::from(s.beam);
            let lo = b.saturating_sub(self.across);
            self.neighbours.clear();
            for row in &others {
                let hi = (b + self.across + 1).min(row.len());
                if lo < hi {
                    self.neighbours.extend(row[lo..hi].iter().copied().filter(|v| v.is_finite()));
                }
            }
            let hi = (b + self.across + 1).min(centre.depth.len());
            for (k, v) in centre.depth.get(lo..hi).unwrap_or(&[]).iter().enumerate() {
                if lo + k != b && v.is_finite() {
                    self.neighbours.push(*v);
                }
            }
            let n = self.neighbours.len();
            if n < 3 {
                continue; // too isolated to judge
            }
            let d = s.depth as f32;
            let threshold = self.threshold.max(self.fraction * s.below_sonar);
            self.sorted.clear();
            self.sorted.extend_from_slice(&self.neighbours);
            let m = median(&mut self.sorted);
            if (d - m).abs() <= threshold {
                continue;
            }
            let support = self.neighbours.iter().filter(|v| (*v - d).abs() <= threshold).count();
            // A window cut short (swath edge, first ping) asks for
            // proportionally less backing.
            let needed = (self.min_support * n).div_ceil(self.full_window);
            if support < needed {
                flag(s, Flags::SPIKE, count);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filters::testutil::{flagged, flat_swath, move_along_beam};

    fn filter() -> SpikeFilter {
        SpikeFilter::new(&SpikeFilterConfig::default())
    }

    /// Runs pings through the filter; returns the spike-flagged beams per ping.
    fn run(f: &mut SpikeFilter, swaths: Vec<Swath>) -> Vec<Vec<u16>> {
        let mut count = FilterCount::default();
        let mut out: Vec<Swath> =
            swaths.into_iter().filter_map(|s| f.push(s, &mut count)).collect();
        f.flush_into(&mut out, &mut count);
        out.iter().map(|s| flagged(s, Flags::SPIKE)).collect()
    }

    #[test]
    fn an_isolated_spike_and_a_water_column_echo_are_flagged() {
        let mut swaths: Vec<Swath> = (0..3).map(|p| flat_swath(p, 101, 50.0, 6.0)).collect();
        move_along_beam(&mut swaths[1], 30, 0.6); // deeper spike
        move_along_beam(&mut swaths[1], 70, -4.0); // echo in the water column
        move_along_beam(&mut swaths[1], 71, -0.1); // within noise: kept
        let flags = run(&mut filter(), swaths);
        assert_eq!(flags, vec![vec![], vec![30, 70], vec![]]);
    }

    #[test]
    fn a_short_burst_is_flagged_but_a_raised_block_is_not() {
        // Ping 2 has a 5-beam burst 0.8 m shallow; pings 4.. stand on a
        // block 3.5 m proud over beams 60..90 (a wreck), corners included.
        let mut swaths: Vec<Swath> = (0..8).map(|p| flat_swath(p, 101, 50.0, 6.0)).collect();
        for beam in 20..25 {
            move_along_beam(&mut swaths[2], beam, -0.8);
        }
        for swath in &mut swaths[4..] {
            for beam in 60..90 {
                let s = swath.soundings[beam];
                let shorten = 3.5 / f64::from(s.angle).cos();
                move_along_beam(swath, beam, -shorten);
            }
        }
        let flags = run(&mut filter(), swaths);
        assert_eq!(flags[2], vec![20, 21, 22, 23, 24]);
        for (ping, f) in flags.iter().enumerate() {
            if ping != 2 {
                assert!(f.is_empty(), "ping {ping}: {f:?}");
            }
        }
    }

    #[test]
    fn the_threshold_can_be_a_fraction_of_height_below_the_sonar() {
        let config = SpikeFilterConfig {
            threshold_m: 0.01,
            threshold_fraction: 0.1,
            ..SpikeFilterConfig::default()
        };
        let mut swaths: Vec<Swath> = (0..3).map(|p| flat_swath(p, 101, 50.0, 6.0)).collect();
        move_along_beam(&mut swaths[1], 50, 0.5); // < 10 % of 6 m: kept
        move_along_beam(&mut swaths[1], 40, 0.8); // > 0.6 m: flagged
        let flags = run(&mut SpikeFilter::new(&config), swaths);
        assert_eq!(flags[1], vec![40]);
    }

    #[test]
    fn pings_far_apart_are_not_neighbours() {
        // Ping "1" keeps only beam 50, 2 m shallow: judged against its
        // neighbour pings it is a spike; 100 pings away they are not neighbours
        // and a lone sounding is not judged.
        let mut lone = flat_swath(100, 101, 48.0, 6.0);
        lone.soundings.retain(|s| s.beam == 50);
        let mut swaths = vec![flat_swath(0, 101, 50.0, 6.0), lone, flat_swath(200, 101, 50.0, 6.0)];
        let flags = run(&mut filter(), swaths.clone());
        assert!(flags.iter().all(|f| f.is_empty()), "{flags:?}");
        swaths[1].ping = 1;
        swaths[2].ping = 2;
        let flags = run(&mut filter(), swaths);
        assert_eq!(flags[1], vec![50]);
        assert_eq!(ping_gap(u32::MAX, 1), 2);
    }
}
