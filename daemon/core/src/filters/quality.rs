//! Sonar quality: detections the sonar itself marked absent or poor.

use super::{FilterCount, flag};
use crate::sounding::{Flags, Swath};
use seafuse_config::{QualityFilterConfig, QualityRequirement};

const BRIGHTNESS: u32 = 1 << 0;
const COLINEARITY: u32 = 1 << 1;

/// Flags [`Flags::NO_DETECTION`] for quality 0 (7027: no detection) and
/// [`Flags::QUALITY`] for detections that failed the required 7027 quality
/// bits or report too large an uncertainty.
pub struct QualityFilter {
    require: QualityRequirement,
    zero_is_no_detection: bool,
    /// `f32::INFINITY` when off.
    max_uncertainty: f32,
}

impl QualityFilter {
    pub fn new(config: &QualityFilterConfig) -> Self {
        let max_uncertainty = if config.max_uncertainty_m > 0.0 {
            config.max_uncertainty_m as f32
        } else {
            f32::INFINITY
        };
        Self {
            require: config.require,
            zero_is_no_detection: config.zero_is_no_detection,
            max_uncertainty,
        }
    }

    /// Whether the sonar's quality word passes the requirement. Quality 0
    /// with `zero_is_no_detection = false` means "not reported" and passes.
    fn passes(&self, quality: u32) -> bool {
        if quality == 0 {
            return true;
        }
        let brightness = quality & BRIGHTNESS != 0;
        let colinearity = quality & COLINEARITY != 0;
        match self.require {
            QualityRequirement::None => true,
            QualityRequirement::Brightness => brightness,
            QualityRequirement::Colinearity => colinearity,
            QualityRequirement::Either => brightness || colinearity,
            QualityRequirement::Both => brightness && colinearity,
        }
    }

    pub fn apply(&mut self, swath: &mut Swath, count: &mut FilterCount) {
        for s in &mut swath.soundings {
            count.seen += 1;
            if self.zero_is_no_detection && s.quality == 0 {
                let already = s.flags.contains(Flags::NO_DETECTION);
                s.flags.insert(Flags::NO_DETECTION);
                if !already {
                    count.flagged += 1;
                }
            } else if !self.passes(s.quality) || s.uncertainty > self.max_uncertainty {
                flag(s, Flags::QUALITY, count);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filters::testutil::{flagged, flat_swath};

    fn run(config: &QualityFilterConfig, qualities: &[u32]) -> (Vec<u16>, Vec<u16>) {
        let mut swath = flat_swath(0, qualities.len() as u16, 50.0, 6.0);
        for (s, q) in swath.soundings.iter_mut().zip(qualities) {
            s.quality = *q;
        }
        let mut count = FilterCount::default();
        QualityFilter::new(config).apply(&mut swath, &mut count);
        (flagged(&swath, Flags::NO_DETECTION), flagged(&swath, Flags::QUALITY))
    }

    #[test]
    fn the_7027_quality_bits_are_read_as_documented() {
        let q = [0, 1, 2, 3];
        let mut c = QualityFilterConfig::default();
        assert_eq!(run(&c, &q), (vec![0], vec![1, 2]));
        c.require = QualityRequirement::Either;
        assert_eq!(run(&c, &q), (vec![0], vec![]));
        c.require = QualityRequirement::Brightness;
        assert_eq!(run(&c, &q), (vec![0], vec![2]));
        c.require = QualityRequirement::Colinearity;
        assert_eq!(run(&c, &q), (vec![0], vec![1]));
        c.require = QualityRequirement::Both;
        assert_eq!(run(&c, &q), (vec![0], vec![1, 2]));
        c.require = QualityRequirement::None;
        assert_eq!(run(&c, &q), (vec![0], vec![]));
        c.zero_is_no_detection = false;
        c.require = QualityRequirement::Both;
        assert_eq!(run(&c, &q), (vec![], vec![1, 2]));
    }

    #[test]
    fn large_uncertainty_is_flagged_when_asked() {
        let config =
            QualityFilterConfig { max_uncertainty_m: 0.1, ..QualityFilterConfig::default() };
        let mut swath = flat_swath(0, 4, 50.0, 6.0);
        swath.soundings[2].uncertainty = 0.5;
        let mut count = FilterCount::default();
        QualityFilter::new(&config).apply(&mut swath, &mut count);
        assert_eq!(flagged(&swath, Flags::QUALITY), vec![2]);
        assert_eq!(count, FilterCount { seen: 4, flagged: 1 });
    }
}
