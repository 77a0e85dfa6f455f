//! Scoring flags against ground truth: how many injected outliers a chain
//! caught and how many good soundings it threw away. Generator-free, so
//! the simulator's truth can be scored the same way as crafted swaths.

use crate::sounding::Flags;
use serde::{Deserialize, Serialize};

/// What a sounding really is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Truth {
    /// A detection of the seabed or the wreck.
    Good,
    /// A range spike (too long or too short) on an otherwise good beam.
    Spike,
    /// An echo from the water column between the sonar and the seabed.
    WaterColumn,
    /// A false detection near nadir.
    Nadir,
    /// No detection at all (beyond range, dropped): neither good nor outlier.
    NoDetection,
}

impl Truth {
    pub const fn is_outlier(self) -> bool {
        matches!(self, Truth::Spike | Truth::WaterColumn | Truth::Nadir)
    }
}

/// How many of one kind there were and how many got flagged.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Tally {
    pub total: u64,
    pub flagged: u64,
}

impl Tally {
    /// Flagged fraction; 1 for an empty tally (nothing was missed).
    pub fn fraction(&self) -> f64 {
        if self.total == 0 { 1.0 } else { self.flagged as f64 / self.total as f64 }
    }

    fn add(&mut self, flagged: bool) {
        self.total += 1;
        self.flagged += u64::from(flagged);
    }

    fn merge(&mut self, other: &Tally) {
        self.total += other.total;
        self.flagged += other.flagged;
    }
}

/// Precision / recall of a set of flags. A sounding counts as flagged when
/// any bit is set.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Score {
    pub good: Tally,
    pub spike: Tally,
    pub water_column: Tally,
    pub nadir: Tally,
    pub no_detection: Tally,
}

/// Flags and truth of different lengths cannot be scored.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{flags} flags but {truth} truth labels")]
pub struct ScoreError {
    pub flags: usize,
    pub truth: usize,
}

/// Scores `flags[i]` against `truth[i]`.
pub fn score(flags: &[Flags], truth: &[Truth]) -> Result<Score, ScoreError> {
    if flags.len() != truth.len() {
        return Err(ScoreError { flags: flags.len(), truth: truth.len() });
    }
    let mut s = Score::default();
    for (f, t) in flags.iter().zip(truth) {
        s.add(*f, *t);
    }
    Ok(s)
}

impl Score {
    pub fn add(&mut self, flags: Flags, truth: Truth) {
        let flagged = !flags.accepted();
        match truth {
            Truth::Good => self.good.add(flagged),
            Truth::Spike => self.spike.add(flagged),
            Truth::WaterColumn => self.water_column.add(flagged),
            Truth::Nadir => self.nadir.add(flagged),
            Truth::NoDetection => self.no_detection.add(flagged),
        }
    }

    pub fn merge(&mut self, other: &Score) {
        self.good.merge(&other.good);
        self.spike.merge(&other.spike);
        self.water_column.merge(&other.water_column);
        self.nadir.merge(&other.nadir);
        self.no_detection.merge(&other.no_detection);
    }

    /// All injected outliers together.
    pub fn outliers(&self) -> Tally {
        let mut t = self.spike;
        t.merge(&self.water_column);
        t.merge(&self.nadir);
        t
    }

    /// Flagged outliers / all outliers.
    pub fn recall(&self) -> f64 {
        self.outliers().fraction()
    }

    /// Flagged outliers / all flagged soundings that are good or outliers
    /// (no-detection beams are left out: flagging them is not a choice).
    pub fn precision(&self) -> f64 {
        let hit = self.outliers().flagged;
        let all = hit + self.good.flagged;
        if all == 0 { 1.0 } else { hit as f64 / all as f64 }
    }

    /// Flagged good / all good.
    pub fn good_flagged(&self) -> f64 {
        if self.good.total == 0 { 0.0 } else { self.good.flagged as f64 / self.good.total as f64 }
    }
}

impl std::fmt::Display for Score {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let o = self.outliers();
        writeln!(
            f,
            "good {:>9}  flagged {:>7} ({:.3} %)",
            self.good.total,
            self.good.flagged,
            100.0 * self.good_flagged()
        )?;
        for (name, t) in
            [("spike", self.spike), ("water column", self.water_column), ("nadir", self.nadir)]
        {
            writeln!(
                f,
                "{name:<12} {:>6}  flagged {:>7} (recall {:.4})",
                t.total,
                t.flagged,
                t.fraction()
            )?;
        }
        write!(
            f,
            "outliers {:>6}  flagged {:>7}  recall {:.4}  precision {:.4}",
            o.total,
            o.flagged,
            self.recall(),
            self.precision()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_hits_misses_and_false_alarms() {
        let flags = [
            Flags::SPIKE,
            Flags::default(),
            Flags::DENSITY,
            Flags::default(),
            Flags::NO_DETECTION,
            Flags::NADIR,
        ];
        let truth = [
            Truth::Spike,
            Truth::WaterColumn,
            Truth::Good,
            Truth::Good,
            Truth::NoDetection,
            Truth::Nadir,
        ];
        let s = score(&flags, &truth).unwrap();
        assert_eq!(s.outliers(), Tally { total: 3, flagged: 2 });
        assert_eq!(s.good, Tally { total: 2, flagged: 1 });
        assert!((s.recall() - 2.0 / 3.0).abs() < 1e-12);
        assert!((s.precision() - 2.0 / 3.0).abs() < 1e-12);
        assert!((s.good_flagged() - 0.5).abs() < 1e-12);
        assert_eq!(s.no_detection, Tally { total: 1, flagged: 1 });
    }

    #[test]
    fn different_lengths_are_an_error() {
        assert_eq!(score(&[Flags::default()], &[]), Err(ScoreError { flags: 1, truth: 0 }));
    }
}
