//! One pass over a well-closed log: each file's `seafuse.totals` record
//! (its soundings, their bounds, its corrections; see `seafuse_log`)
//! tells an export what its files' headers need before the first point,
//! and the one pass that writes checks every file against its record as
//! it streams. A file that disagrees stops the pass with
//! [`TotalsDisagree`], and the export starts again the way it reads a log
//! without totals (a crashed one, `recover`'s output, an older log).

use seafuse_core::cloud::Bounds;
use seafuse_core::onboard::Update;
use seafuse_core::sounding::Swath;
use seafuse_log::{FileTotals, TOTALS_METADATA};
use std::path::{Path, PathBuf};

/// A file's messages are not what its totals record says.
#[derive(Debug, thiserror::Error)]
#[error("{file}: its {TOTALS_METADATA} record disagrees with its messages ({what})")]
pub struct TotalsDisagree {
    pub file: String,
    pub what: String,
}

/// Every file's totals, and what they add up to.
pub struct Known {
    /// Each file's totals, their corrections moved to `updates`.
    pub files: Vec<FileTotals>,
    /// The corrections of all files, in log order.
    pub updates: Vec<Update>,
    /// How many of `updates` each file holds.
    pub per_file: Vec<usize>,
    /// The files' soundings, all and accepted, summed.
    soundings: u64,
    accepted: u64,
}

impl Known {
    /// The totals of every file of `logs`; none when a file has none (a
    /// crashed log, an older one). An error, which names the file, when
    /// its totals do not read or claim what no log can hold: counts whose
    /// sum overflows, more accepted soundings than soundings.
    pub fn read(logs: &[PathBuf]) -> Result<Option<Known>, String> {
        let mut k = Known {
            files: Vec::with_capacity(logs.len()),
            updates: Vec::new(),
            per_file: Vec::with_capacity(logs.len()),
            soundings: 0,
            accepted: 0,
        };
        for log in logs {
            let Some(mut f) = seafuse_log::read_totals(log).map_err(|e| e.to_string())? else {
                return Ok(None);
            };
            let file = log.display();
            if f.accepted > f.soundings {
                return Err(format!(
                    "{file}: its totals claim more accepted soundings than soundings"
                ));
            }
            let overflow = || format!("{file}: its totals' soundings overflow a count");
            k.soundings = k.soundings.checked_add(f.soundings).ok_or_else(overflow)?;
            k.accepted = k.accepted.checked_add(f.accepted).ok_or_else(overflow)?;
            k.per_file.push(f.corrections.len());
            k.updates.append(&mut f.corrections);
            k.files.push(f);
        }
        Ok(Some(k))
    }

    /// The soundings of the whole log (only the accepted ones).
    pub fn soundings(&self, accepted_only: bool) -> u64 {
        if accepted_only { self.accepted } else { self.soundings }
    }

    /// The bounds of the soundings' positions as logged.
    pub fn bounds(&self, accepted_only: bool) -> Bounds {
        let mut b = Bounds::default();
        for f in &self.files {
            b.merge(if accepted_only { &f.accepted_bounds } else { &f.bounds });
        }
        b
    }

    /// The zone of the log's first swath.
    pub fn utm_zone(&self) -> Option<i8> {
        self.files.iter().find_map(|f| f.utm_zone)
    }
}

/// The same box, bit for bit (an axis that is NaN throughout equals itself).
fn same_bits(a: &Bounds, b: &Bounds) -> bool {
    let bits = |b: &Bounds| (b.lo.map(f64::to_bits), b.hi.map(f64::to_bits), b.points);
    bits(a) == bits(b)
}

/// The first axis on which `p` lies outside `b` (a NaN lies nowhere: as
/// the writer's bounds skip it, so does this check).
fn outside(b: &Bounds, p: [f64; 3]) -> Option<usize> {
    (0..3).find(|&i| b.points == 0 || p[i] < b.lo[i] || p[i] > b.hi[i])
}

/// One file's messages, counted as they stream, against its totals.
#[derive(Debug)]
pub struct Tally<'a> {
    file: &'a Path,
    claim: &'a FileTotals,
    /// The file's corrections, as its totals hold them.
    corrections: &'a [Update],
    /// Of them, how many its messages brought so far.
    corrections_seen: usize,
    /// The bounds are checked too (an export that took its LAS offsets
    /// from them).
    bounds: bool,
    seen: FileTotals,
}

impl<'a> Tally<'a> {
    pub fn new(
        file: &'a Path,
        claim: &'a FileTotals,
        corrections: &'a [Update],
        bounds: bool,
    ) -> Self {
        Tally { file, claim, corrections, corrections_seen: 0, bounds, seen: FileTotals::default() }
    }

    fn disagree(&self, what: impl Into<String>) -> TotalsDisagree {
        TotalsDisagree { file: self.file.display().to_string(), what: what.into() }
    }

    /// A swath, before any of its points is handed on: a file never gives
    /// more soundings than its totals announced to the files' headers.
    pub fn swath(&mut self, s: &Swath) -> Result<(), TotalsDisagree> {
        let seen = &mut self.seen;
        seen.swaths += 1;
        seen.soundings += s.soundings.len() as u64;
        if self.bounds {
            // Swath by swath, then merged, as the writer made them. Every
            // point must lie within the box claimed, before any is handed
            // on: the LAS offsets came from it, and a point off their grid
            // would fail the write instead of starting it again.
            let (mut all, mut accepted) = (Bounds::default(), Bounds::default());
            for x in &s.soundings {
                let p = [x.easting, x.northing, -x.depth];
                all.add(p);
                let mut within = outside(&self.claim.bounds, p).is_none();
                if x.flags.accepted() {
                    accepted.add(p);
                    within &= outside(&self.claim.accepted_bounds, p).is_none();
                }
                if !within {
                    return Err(self.disagree(format!(
                        "ping {} has a sounding at {p:?}, outside the bounds claimed",
                        s.ping
                    )));
                }
            }
            seen.bounds.merge(&all);
            seen.accepted_bounds.merge(&accepted);
            seen.accepted += accepted.points;
        } else {
            seen.accepted += s.soundings.iter().filter(|x| x.flags.accepted()).count() as u64;
        }
        if *seen.utm_zone.get_or_insert(s.utm_zone) != self.claim.utm_zone.unwrap_or(s.utm_zone) {
            return Err(self.disagree(format!("its first swath is in UTM zone {}", s.utm_zone)));
        }
        if self.seen.soundings > self.claim.soundings || self.seen.accepted > self.claim.accepted {
            return Err(self.disagree(format!(
                "more soundings than {} ({} accepted)",
                self.claim.soundings, self.claim.accepted
            )));
        }
        Ok(())
    }

    /// A `/registration/correction` message's JSON.
    pub fn correction(&mut self, v: &serde_json::Value) -> Result<(), TotalsDisagree> {
        let n = self.corrections_seen;
        // Compared as JSON once read: a number the tracker could not give
        // (a NaN covariance, written null) equals itself there.
        let json = |u: &Update| serde_json::to_value(u).ok();
        let same = match (Update::from_json(v), self.corrections.get(n)) {
            (Ok(u), Some(claim)) => json(&u).is_some_and(|u| Some(u) == json(claim)),
            _ => false,
        };
        if !same {
            return Err(self.disagree(format!("correction {n} differs")));
        }
        self.corrections_seen += 1;
        Ok(())
    }

    /// The file's end: everything it announced came.
    pub fn finish(&self) -> Result<(), TotalsDisagree> {
        let (s, c) = (&self.seen, self.claim);
        let counts = (s.swaths, s.soundings, s.accepted, self.corrections_seen);
        let claimed = (c.swaths, c.soundings, c.accepted, self.corrections.len());
        if counts != claimed {
            return Err(self.disagree(format!(
                "{counts:?} swaths, soundings, accepted and corrections, not {claimed:?}"
            )));
        }
        if s.utm_zone != c.utm_zone {
            return Err(self.disagree("its swaths' UTM zone"));
        }
        if self.bounds
            && !(same_bits(&s.bounds, &c.bounds)
                && same_bits(&s.accepted_bounds, &c.accepted_bounds))
        {
            return Err(self.disagree("its soundings' bounds"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_correction_with_numbers_the_tracker_could_not_give_agrees_with_itself() {
        // A rejected attempt with a NaN covariance and jump, written null.
        let v = serde_json::json!({
            "time_utc_ns": 5, "state": "lost", "accepted": false,
            "covariance": [null, 1.0], "fitness": null, "jump_sigma": null,
            "centre_utm": [null, 0.0, 0.0],
        });
        let claim = Update::from_json(&v).unwrap();
        assert!(claim.covariance[0].is_nan() && claim.fitness.is_nan());
        let totals = FileTotals::default();
        let mut t = Tally::new(Path::new("f.mcap"), &totals, std::slice::from_ref(&claim), false);
        t.correction(&v).unwrap();
        let mut other = v.clone();
        other["covariance"][1] = 2.0.into();
        let mut t = Tally::new(Path::new("f.mcap"), &totals, std::slice::from_ref(&claim), false);
        assert!(t.correction(&other).is_err());
    }
}
