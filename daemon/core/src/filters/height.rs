//! Height: soundings too far above or below a running seabed estimate.
//!
//! The estimate is kept per across-track bin: each ping contributes the
//! median depth of its usable soundings in the bin, and the estimate is the
//! median of the last `window_pings` contributions (this ping included).
//! It follows a sloping seabed and an AUV whose altitude swings by metres,
//! because it is built from depths, not from the vehicle's height. Over a
//! wreck it turns to the wreck top within half a window; at the wreck's
//! leading and trailing faces it lags by the wreck's full height, which is
//! why the default limits (6 m) exceed the tallest wreck expected.

use super::{FilterCount, flag, has_position, median, usable};
use crate::sounding::{Flags, Swath};
use seafuse_config::HeightFilterConfig;

/// Bins cover ±this across track, metres; soundings further out (no MB2250
/// reaches them) fall into the outermost bins.
const ACROSS_EXTENT_M: f32 = 16.0;

/// Flags [`Flags::HEIGHT`]. State: `window_pings` × bins of f32.
pub struct HeightFilter {
    max_above: f32,
    max_below: f32,
    bin_width: f32,
    bins: usize,
    window: usize,
    min_pings: usize,
    /// `window` rows of per-bin ping medians (NaN: no usable sounding).
    ring: Vec<f32>,
    slot: usize,
    bin_of: Vec<u32>,
    occupied: Vec<bool>,
    starts: Vec<u32>,
    fill: Vec<u32>,
    values: Vec<f32>,
    estimate: Vec<f32>,
    scratch: Vec<f32>,
}

impl HeightFilter {
    pub fn new(config: &HeightFilterConfig) -> Self {
        // Validation keeps bins ≥ 1 cm; the floor also bounds the state if
        // a caller skips it.
        let bin_width = (config.bin_width_m as f32).max(0.01);
        let bins = ((2.0 * ACROSS_EXTENT_M / bin_width).ceil() as usize).max(1);
        let window = config.window_pings.max(1) as usize;
        Self {
            max_above: config.max_above_m as f32,
            max_below: config.max_below_m as f32,
            bin_width,
            bins,
            window,
            min_pings: config.min_pings.max(1) as usize,
            ring: vec![f32::NAN; window * bins],
            slot: 0,
            bin_of: Vec::new(),
            occupied: vec![false; bins],
            starts: vec![0; bins + 1],
            fill: Vec::with_capacity(bins),
            values: Vec::new(),
            estimate: vec![f32::NAN; bins],
            scratch: Vec::with_capacity(window),
        }
    }

    fn bin(&self, across: f32) -> u32 {
        let b = ((across + ACROSS_EXTENT_M) / self.bin_width).floor();
        b.clamp(0.0, (self.bins - 1) as f32) as u32
    }

    /// The estimate for the bin holding `across` at the last ping, NaN if
    /// untrusted or that ping had no sounding there.
    pub fn estimate_at(&self, across: f32) -> f32 {
        self.estimate.get(self.bin(across) as usize).copied().unwrap_or(f32::NAN)
    }

    pub fn apply(&mut self, swath: &mut Swath, count: &mut FilterCount) {
        let n = swath.soundings.len();
        let mut bin_of = std::mem::take(&mut self.bin_of);
        bin_of.clear();
        bin_of.extend(swath.soundings.iter().map(|s| self.bin(s.across)));
        self.bin_of = bin_of;
        self.occupied.iter_mut().for_each(|o| *o = false);
        for (s, &b) in swath.soundings.iter().zip(&self.bin_of) {
            if has_position(s) {
                self.occupied[b as usize] = true;
            }
        }

        // Counting sort of usable depths by bin.
        self.starts.iter_mut().for_each(|c| *c = 0);
        for (s, &b) in swath.soundings.iter().zip(&self.bin_of) {
            if usable(s) {
                self.starts[b as usize + 1] += 1;
            }
        }
        for b in 0..self.bins {
            self.starts[b + 1] += self.starts[b];
        }
        self.values.clear();
        self.values.resize(self.starts[self.bins] as usize, 0.0);
        self.fill.clear();
        self.fill.extend_from_slice(&self.starts[..self.bins]);
        for (s, &b) in swath.soundings.iter().zip(&self.bin_of) {
            if usable(s) {
                let at = &mut self.fill[b as usize];
                self.values[*at as usize] = s.depth as f32;
                *at += 1;
            }
        }

        let row = self.slot * self.bins;
        for b in 0..self.bins {
            let (lo, hi) = (self.starts[b] as usize, self.starts[b + 1] as usize);
            self.ring[row + b] = median(&mut self.values[lo..hi]);
        }
        self.slot = (self.slot + 1) % self.window;

        for b in 0..self.bins {
            // Only bins this ping has soundings in need an estimate now.
            if !self.occupied[b] {
                self.estimate[b] = f32::NAN;
                continue;
            }
            self.scratch.clear();
            self.scratch.extend(
                (0..self.window).map(|w| self.ring[w * self.bins + b]).filter(|v| v.is_finite()),
            );
            self.estimate[b] = if self.scratch.len() >= self.min_pings {
                median(&mut self.scratch)
            } else {
                f32::NAN
            };
        }

        for i in 0..n {
            let s = &mut swath.soundings[i];
            if !has_position(s) {
                continue;
            }
            count.seen += 1;
            let est = self.estimate[self.bin_of[i] as usize];
            if !est.is_finite() {
                continue;
            }
            let d = s.depth as f32;
            if d < est - self.max_above || d > est + self.max_below {
                flag(s, Flags::HEIGHT, count);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filters::testutil::{flagged, flat_swath, move_along_beam};

    fn config() -> HeightFilterConfig {
        HeightFilterConfig {
            enabled: true,
            max_above_m: 1.0,
            max_below_m: 0.5,
            bin_width_m: 0.5,
            window_pings: 5,
            min_pings: 3,
        }
    }

    #[test]
    fn flags_far_above_and_below_the_seabed_once_it_is_known() {
        let mut f = HeightFilter::new(&config());
        let mut count = FilterCount::default();
        // The first two pings only teach the estimate (min_pings = 3).
        for ping in 0..3 {
            let mut swath = flat_swath(ping, 101, 50.0, 6.0);
            move_along_beam(&mut swath, 50, -3.0);
            f.apply(&mut swath, &mut count);
            let expect: Vec<u16> = if ping < 2 { vec![] } else { vec![50] };
            assert_eq!(flagged(&swath, Flags::HEIGHT), expect, "ping {ping}");
        }
        let mut swath = flat_swath(3, 101, 50.0, 6.0);
        move_along_beam(&mut swath, 50, 0.8); // 0.8 m below: beyond 0.5
        move_along_beam(&mut swath, 60, 0.3); // within
        f.apply(&mut swath, &mut count);
        assert_eq!(flagged(&swath, Flags::HEIGHT), vec![50]);
        assert!((f.estimate_at(0.0) - 50.0).abs() < 1e-3);
    }

    #[test]
    fn follows_the_vehicle_climbing_and_a_sloping_seabed() {
        // Altitude swings 3..9 m and the seabed deepens 5 cm per ping:
        // nothing is flagged, because the estimate is a depth.
        let mut f = HeightFilter::new(&config());
        let mut count = FilterCount::default();
        for ping in 0..60 {
            let altitude = 6.0 + 3.0 * (f64::from(ping) * 0.2).sin();
            let mut swath = flat_swath(ping, 101, 50.0 + 0.05 * f64::from(ping), altitude);
            f.apply(&mut swath, &mut count);
            assert!(flagged(&swath, Flags::HEIGHT).is_empty(), "ping {ping}");
        }
        assert_eq!(count.flagged, 0);
    }

    #[test]
    fn the_estimate_turns_to_a_raised_surface_within_half_a_window() {
        let mut f = HeightFilter::new(&config());
        let mut count = FilterCount::default();
        for ping in 0..5 {
            f.apply(&mut flat_swath(ping, 101, 50.0, 6.0), &mut count);
        }
        // A 4 m platform under the whole swath: flagged (above > 1 m) while the
        // window still remembers the seabed, then accepted.
        let flagged_pings: Vec<u32> = (5..12)
            .filter(|&ping| {
                let mut swath = flat_swath(ping, 101, 46.0, 6.0);
                f.apply(&mut swath, &mut count);
                !flagged(&swath, Flags::HEIGHT).is_empty()
            })
            .collect();
        assert_eq!(flagged_pings, vec![5, 6]);
    }
}
