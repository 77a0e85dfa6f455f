//! Sample density: soundings in sparsely populated bins of the swath's
//! cross-section.
//!
//! Equiangular bins are beam angle × slant range; equidistant bins are
//! across track × height below the sonar. A fixed grid cuts smooth seabed
//! at bin edges and can leave one sounding alone in a bin; so the counts
//! are taken on four grids, offset by half a bin in each direction, and a
//! sounding is sparse only if it is sparse on all four.

use super::{FilterCount, flag, has_position, usable};
use crate::sounding::{Flags, Sounding, Swath};
use seafuse_config::{DensityBinning, DensityFilterConfig};

/// A sounding's position in bin units: (primary, secondary).
fn coords(binning: DensityBinning, size: (f32, f32), s: &Sounding) -> (f32, f32) {
    match binning {
        DensityBinning::Equiangular => (s.angle / size.0, s.range / size.1),
        DensityBinning::Equidistant => (s.across / size.0, s.below_sonar / size.1),
    }
}

/// Flags [`Flags::DENSITY`].
pub struct DensityFilter {
    binning: DensityBinning,
    /// Bin sizes in the primary (angle rad / across m) and secondary (range / vertical m) axes.
    size: (f32, f32),
    min_samples: u32,
    /// Positioned soundings: (primary, secondary) in bin units, index, usable.
    points: Vec<(f32, f32, u32, bool)>,
    /// Indices into `points` not yet dense enough on any grid.
    sparse: Vec<u32>,
}

impl DensityFilter {
    pub fn new(config: &DensityFilterConfig) -> Self {
        let size = match config.binning {
            DensityBinning::Equiangular => {
                (config.angle_bin_deg.to_radians() as f32, config.range_bin_m as f32)
            }
            DensityBinning::Equidistant => {
                (config.across_bin_m as f32, config.vertical_bin_m as f32)
            }
        };
        Self {
            binning: config.binning,
            size,
            min_samples: config.min_samples,
            points: Vec::new(),
            sparse: Vec::new(),
        }
    }

    pub fn apply(&mut self, swath: &mut Swath, count: &mut FilterCount) {
        let (binning, size) = (self.binning, self.size);
        self.points.clear();
        for (i, s) in swath.soundings.iter().enumerate() {
            if has_position(s) {
                let (p, q) = coords(binning, size, s);
                self.points.push((p, q, i as u32, usable(s)));
            }
        }
        // Beams usually come in angle order already; sorting is then a check.
        if !self.points.windows(2).all(|w| w[0].0 <= w[1].0) {
            self.points.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.2.cmp(&b.2)));
        }
        count.seen += self.points.len() as u64;

        self.sparse.clear();
        self.sparse.extend(0..self.points.len() as u32);
        let points = &self.points;
        for (off_p, off_q) in [(0.0, 0.0), (0.5, 0.0), (0.0, 0.5), (0.5, 0.5)] {
            let min = self.min_samples;
            self.sparse.retain(|&k| {
                let k = k as usize;
                let (p, q, _, _) = points[k];
                let (bp, bq) = ((p + off_p).floor(), (q + off_q).floor());
                let same = |o: &&(f32, f32, u32, bool)| o.3 && (o.1 + off_q).floor() == bq;
                let in_bin = |o: &&(f32, f32, u32, bool)| (o.0 + off_p).floor() == bp;
                // Points are sorted by primary coordinate: the bin's members
                // are a contiguous run either side of this one. A sounding
                // counts itself even if an earlier filter rejected it, so it
                // needs `min - 1` usable others; stop looking once found.
                let need = min.saturating_sub(1) as usize;
                let left =
                    points[..k].iter().rev().take_while(in_bin).filter(same).take(need).count();
                let right = points[k + 1..]
                    .iter()
                    .take_while(in_bin)
                    .filter(same)
                    .take(need - left)
                    .count();
                let n = (left + right) as u32 + 1;
                n < min
            });
            if self.sparse.is_empty() {
                break;
            }
        }
        for &k in &self.sparse {
            let i = self.points[k as usize].2 as usize;
            if let Some(s) = swath.soundings.get_mut(i) {
                flag(s, Flags::DENSITY, count);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filters::testutil::{flagged, flat_swath, move_along_beam, sounding};

    /// A flat seabed with beams a third of a degree off whole degrees, so no
    /// beam sits exactly on a bin edge.
    fn swath(n: u16, altitude: f64) -> Swath {
        let mut swath = flat_swath(0, n, 50.0, altitude);
        for s in &mut swath.soundings {
            let angle = f64::from(s.angle) + 0.33f64.to_radians();
            *s = sounding(0, s.beam, angle, altitude / angle.cos(), 50.0 - altitude);
        }
        swath
    }

    fn run(config: &DensityFilterConfig, swath: &mut Swath) -> Vec<u16> {
        let mut count = FilterCount::default();
        DensityFilter::new(config).apply(swath, &mut count);
        flagged(swath, Flags::DENSITY)
    }

    #[test]
    fn equiangular_flags_a_lone_echo_and_keeps_the_seabed() {
        // 121 beams, one per degree, flat seabed: 2° × 0.5 m bins hold 2+ each.
        let config = DensityFilterConfig {
            angle_bin_deg: 2.0,
            range_bin_m: 0.5,
            min_samples: 2,
            ..DensityFilterConfig::default()
        };
        let mut swath = swath(121, 3.0);
        move_along_beam(&mut swath, 60, -2.0);
        move_along_beam(&mut swath, 30, -1.5);
        assert_eq!(run(&config, &mut swath), vec![30, 60]);
    }

    #[test]
    fn equidistant_flags_a_sparse_pair_only_below_its_count() {
        let config = DensityFilterConfig {
            binning: DensityBinning::Equidistant,
            across_bin_m: 1.0,
            vertical_bin_m: 0.5,
            min_samples: 3,
            ..DensityFilterConfig::default()
        };
        let mut swath = swath(121, 3.0);
        // Two neighbouring echoes 2 m up: a pair, below min_samples = 3.
        move_along_beam(&mut swath, 60, -2.0);
        move_along_beam(&mut swath, 61, -2.0);
        let flags = run(&config, &mut swath);
        assert_eq!(flags, vec![60, 61]);
    }

    #[test]
    fn a_sounding_rejected_earlier_does_not_count_for_others() {
        let config = DensityFilterConfig {
            angle_bin_deg: 2.0,
            range_bin_m: 0.5,
            ..DensityFilterConfig::default()
        };
        let mut swath = swath(121, 3.0);
        move_along_beam(&mut swath, 60, -2.0);
        move_along_beam(&mut swath, 61, -2.0);
        assert!(run(&config, &mut swath.clone()).is_empty());
        // 61 still counts itself and 60, so it is not sparse; 60 is alone.
        swath.soundings[61].flags.insert(Flags::SPIKE);
        assert_eq!(run(&config, &mut swath), vec![60]);
    }
}
