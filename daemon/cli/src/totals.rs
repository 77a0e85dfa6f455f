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
    pub files: Vec<FileTotals>,
    /// The corrections of all files, in log order.
    pub updates: Vec<Update>,
}

impl Known {
    /// The totals of every file of `logs`; none when a file has none (or
    /// they do not read: the passes without them will say what is wrong).
    pub fn read(logs: &[PathBuf]) -> Option<Known> {
        let mut files = Vec::with_capacity(logs.len());
        for log in logs {
            files.push(seafuse_log::read_totals(log).ok().flatten()?);
        }
        let updates = files
            .iter()
            .flat_map(|f| &f.corrections)
            .map(Update::from_json)
            .collect::<Result<Vec<_>, _>>()
            .ok()?;
        Some(Known { files, updates })
    }

    /// The soundings of the whole log (only the accepted ones).
    pub fn soundings(&self, accepted_only: bool) -> u64 {
        self.files.iter().map(|f| if accepted_only { f.accepted } else { f.soundings }).sum()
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

/// One file's messages, counted as they stream, against its totals.
#[derive(Debug)]
pub struct Tally<'a> {
    file: &'a Path,
    claim: &'a FileTotals,
    /// The bounds are checked too (an export that took its LAS offsets
    /// from them).
    bounds: bool,
    seen: FileTotals,
}

impl<'a> Tally<'a> {
    pub fn new(file: &'a Path, claim: &'a FileTotals, bounds: bool) -> Self {
        Tally { file, claim, bounds, seen: FileTotals::default() }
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
            // Swath by swath, then merged, as the writer made them.
            let (mut all, mut accepted) = (Bounds::default(), Bounds::default());
            for x in &s.soundings {
                let p = [x.easting, x.northing, -x.depth];
                all.add(p);
                if x.flags.accepted() {
                    accepted.add(p);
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
        let n = self.seen.corrections.len();
        if self.claim.corrections.get(n) != Some(v) {
            return Err(self.disagree(format!("correction {n} differs")));
        }
        // Only the count is kept: the claim holds the values.
        self.seen.corrections.push(serde_json::Value::Null);
        Ok(())
    }

    /// The file's end: everything it announced came.
    pub fn finish(&self) -> Result<(), TotalsDisagree> {
        let (s, c) = (&self.seen, self.claim);
        let counts = |t: &FileTotals| (t.swaths, t.soundings, t.accepted, t.corrections.len());
        if counts(s) != counts(c) {
            return Err(self.disagree(format!(
                "{:?} swaths, soundings, accepted and corrections, not {:?}",
                counts(s),
                counts(c)
            )));
        }
        if s.utm_zone != c.utm_zone {
            return Err(self.disagree("its swaths' UTM zone"));
        }
        if self.bounds && (s.bounds != c.bounds || s.accepted_bounds != c.accepted_bounds) {
            return Err(self.disagree("its soundings' bounds"));
        }
        Ok(())
    }
}
