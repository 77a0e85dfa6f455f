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

/// Depths of one ping indexed by beam number, NaN where not usable, and
/// the depths of the reference bands either side of the nadir band.
struct PingDepths {
    ping: u32,
    depth: Vec<f32>,
    nadir_port: Vec<f32>,
    nadir_starboard: Vec<f32>,
}

impl PingDepths {
    fn of(swath: &Swath, nadir: (f32, f32)) -> Self {
        let len = swath.soundings.iter().map(|s| usize::from(s.beam) + 1).max().unwrap_or(0);
        let mut depth = vec![f32::NAN; len];
        let (mut nadir_port, mut nadir_starboard) = (Vec::new(), Vec::new());
        for s in swath.soundings.iter().filter(|s| usable(s)) {
            if let Some(d) = depth.get_mut(usize::from(s.beam)) {
                *d = s.depth as f32;
            }
            let a = s.angle.abs();
            if a >= nadir.0 && a < nadir.1 {
                let side = if s.angle < 0.0 { &mut nadir_port } else { &mut nadir_starboard };
                side.push(s.depth as f32);
            }
        }
        Self { ping: swath.ping, depth, nadir_port, nadir_starboard }
    }
}

/// Ping numbers apart, allowing for the counter wrapping.
fn ping_gap(a: u32, b: u32) -> u32 {
    a.wrapping_sub(b).min(b.wrapping_sub(a))
}

/// The seabed under the nadir band: the median of the reference bands
/// either side, if both sides have soundings and agree within `threshold`.
fn nadir_reference(
    centre: &PingDepths,
    others: &[&PingDepths],
    threshold: f32,
    scratch: &mut Vec<f32>,
) -> Option<f32> {
    let mut side = |pick: fn(&PingDepths) -> &[f32]| {
        scratch.clear();
        scratch.extend_from_slice(pick(centre));
        others.iter().for_each(|p| scratch.extend_from_slice(pick(p)));
        median(scratch)
    };
    let port = side(|p| &p.nadir_port);
    let starboard = side(|p| &p.nadir_starboard);
    (port.is_finite() && starboard.is_finite() && (port - starboard).abs() <= threshold)
        .then_some(0.5 * (port + starboard))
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
    /// Nadir band half angle and outer edge of its reference bands, rad.
    nadir: (f32, f32),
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
            nadir: (
                config.nadir_half_angle_deg.to_radians() as f32,
                (config.nadir_half_angle_deg + config.nadir_reference_deg).to_radians() as f32,
            ),
            past: VecDeque::with_capacity(along + 1),
            pending: VecDeque::with_capacity(along + 1),
            neighbours: Vec::new(),
            sorted: Vec::new(),
        }
    }

    /// Takes the next ping; returns the ping `along_pings` before it, judged.
    pub fn push(&mut self, swath: Swath, count: &mut FilterCount) -> Option<Swath> {
        let depths = PingDepths::of(&swath, self.nadir);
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
        let others: Vec<&PingDepths> = self
            .past
            .iter()
            .chain(self.pending.iter().take(self.along).map(|(_, d)| d))
            .filter(|p| near(p))
            .collect();
        let nadir_reference = if self.nadir.0 > 0.0 {
            nadir_reference(centre, &others, self.threshold, &mut self.sorted)
        } else {
            None
        };
        let others: Vec<&[f32]> = others.iter().map(|p| p.depth.as_slice()).collect();

        for s in swath.soundings.iter_mut() {
            if !has_position(s) {
                continue;
            }
            count.seen += 1;
            let d = s.depth as f32;
            let threshold = self.threshold.max(self.fraction * s.below_sonar);
            if let Some(reference) = nadir_reference.filter(|_| s.angle.abs() < self.nadir.0) {
                if (d - reference).abs() > threshold {
                    flag(s, Flags::SPIKE, count);
                }
                continue;
            }
            let b = usize::from(s.beam);
            let lo = b.saturating_sub(self.across);
            let window = |row: &'_ [f32]| -> std::ops::Range<usize> {
                let hi = (b + self.across + 1).min(row.len());
                lo.min(hi)..hi
            };

            // Most soundings lie on a surface their neighbours share: once
            // `min_support` of them agree it is no spike, whatever the
            // median, so the median is only needed for the few that remain.
            if self.min_support > 0 {
                let mut support = 0;
                let agree = |v: &f32| (v - d).abs() <= threshold;
                for row in &others {
                    support += row[window(row)].iter().filter(|v| agree(v)).count();
                }
                let r = window(&centre.depth);
                let start = r.start;
                // The sounding itself is in the centre row: it does not back itself.
                support += centre.depth[r]
                    .iter()
                    .enumerate()
                    .filter(|(k, v)| start + k != b && agree(v))
                    .count();
                if support >= self.min_support {
                    continue;
                }
            }

            self.neighbours.clear();
            for row in &others {
                self.neighbours.extend(row[window(row)].iter().copied().filter(|v| v.is_finite()));
            }
            let r = window(&centre.depth);
            for (k, v) in centre.depth[r.clone()].iter().enumerate() {
                if r.start + k != b && v.is_finite() {
                    self.neighbours.push(*v);
                }
            }
            let n = self.neighbours.len();
            if n < 3 {
                continue; // too isolated to judge
            }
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
            if support < needed || self.min_support == 0 {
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

    #[test]
    fn a_nadir_artefact_repeated_over_pings_is_flagged_but_not_a_wreck_under_nadir() {
        // Pings 0..6: 5 beams at nadir (±1.2° with 101 beams) 0.5 m shallow
        // in every ping. Pings 6..12: a block 3.5 m proud across beams 30..70.
        let mut swaths: Vec<Swath> = (0..12).map(|p| flat_swath(p, 101, 50.0, 6.0)).collect();
        for swath in &mut swaths[..6] {
            for beam in 48..53 {
                move_along_beam(swath, beam, -0.5);
            }
        }
        for swath in &mut swaths[6..] {
            for beam in 30..71 {
                let s = swath.soundings[beam];
                move_along_beam(swath, beam, -3.5 / f64::from(s.angle).cos());
            }
        }
        let flags = run(&mut filter(), swaths.clone());
        for (ping, f) in flags.iter().enumerate() {
            let expect: Vec<u16> = if ping < 6 { (48..53).collect() } else { vec![] };
            assert_eq!(f, &expect, "ping {ping}");
        }
        // Without the nadir rule the repeated artefact backs itself up.
        let config =
            SpikeFilterConfig { nadir_half_angle_deg: 0.0, ..SpikeFilterConfig::default() };
        let flags = run(&mut SpikeFilter::new(&config), swaths);
        assert!(flags[2].is_empty(), "{:?}", flags[2]);
    }
}
